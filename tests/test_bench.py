"""The benchmark scripts run (their figures go to the README, not into assertions)."""
from unittest import mock

from trackid import bench
from trackid.diagnose import fitting


def test_fit_benchmark_runs_and_agrees_with_scipy(capsys):
    bench.bench_fit(repeat=1)
    out = capsys.readouterr().out
    for row in ("read_record", "linear solve at final L", "casadi Eq. (10) solve",
                "scipy least_squares", "ratio casadi / linear"):
        assert row in out
    # the two solvers of the same residual land on the same loads (to 1 N)
    diff = float(out.split("max load difference to casadi")[1].split("N")[0])
    assert diff < 1.0


def test_diagnose_benchmark_runs_against_all_samples(capsys):
    # 3 vehicles, 12 axles: more than COARSE_AXLES patched down to 8, so the
    # spread bogies are used (on 5 vehicles and 16 this test took 183 s)
    with mock.patch.object(fitting, "COARSE_AXLES", 8):
        bench.bench_diagnose(vehicles=3)
    out = capsys.readouterr().out
    assert "ICE1-3: 12 axles" in out and "ratio all samples / spread bogies" in out
    assert out.split("same verdict")[1].split()[0] == "True"


def test_the_void_support_benchmark_keeps_the_findings(capsys):
    # clean seed 1 (2 vehicles): the void is fitted on every record
    bench.bench_void_support(cause="clean", seed=1)
    out = capsys.readouterr().out
    assert "active sets started cold (baseline)" in out and "no void support kept" in out
    assert out.split("same findings")[1].split()[0] == "True"


def test_the_designs_benchmark_compares_each_piece_with_its_dense_form(capsys):
    bench.bench_designs(repeat=1)
    out = capsys.readouterr().out
    assert "48 axles at 30 m/s" in out
    diffs = [float(line.split("largest difference")[1].split()[0]) for line in out.splitlines()[1:]]
    assert len(diffs) == 4 and max(diffs) < 1e-12
