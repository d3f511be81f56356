"""The benchmark scripts run (their figures go to the README, not into assertions)."""
from trackid import bench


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
    # 5 vehicles, 20 axles: more than COARSE_AXLES, so the spread bogies are used
    bench.bench_diagnose(vehicles=5)
    out = capsys.readouterr().out
    assert "ICE1-5: 20 axles" in out and "ratio all samples / spread bogies" in out
    assert out.split("same verdict")[1].split()[0] == "True"
