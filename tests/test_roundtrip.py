"""simulate -> fit: the forward model's records through the Eq. (10) fit.

The records come from the dynamic one-beam model (Eq. 1-6, Table 1), never from
Eq. (10) itself, so they carry what the static line leaves out: the moving
basin lags the load and is asymmetric under the foundation damping.
"""
import json

import numpy as np
import pytest

from trackid import elastic
from trackid.cli import main
from trackid.dynamics import OneBeamTrack, simulate_passage, void_zone
from trackid.identify import fit_record
from trackid.io import read_record
from trackid.params import TRACK_PARAMETERS
from trackid.synth import with_lvdt_noise

T1 = TRACK_PARAMETERS["paper-table1"]
K_R = elastic.rail_stiffness(T1["ei"], elastic.characteristic_length(T1["ei"], T1["foundation_modulus"]))


def _simulated_record(train, speed, *, void=None, noise_m=5e-6, seed=0):
    track = OneBeamTrack.from_parameters(
        T1, void_depth=None if void is None else void_zone(**void))
    sim = simulate_passage(track, train, speed_m_s=speed, dt=2e-4)
    rec = sim.to_record()
    z = rec.channels["deflection"]
    noisy = with_lvdt_noise(z, rec.sampling_rate_hz, rng=np.random.default_rng(seed),
                            white_m=noise_m)
    return rec.__class__(**{**rec.__dict__, "channels": {"deflection": noisy}}), sim


@pytest.fixture(scope="module")
def speed_sweep(catalogue):
    train = catalogue["RBDe560"]
    out = {}
    for v in (10.0, 20.0, 30.0):
        rec, sim = _simulated_record(train, v, seed=int(v))
        out[v] = (fit_record(rec, train), np.asarray(sim.inputs["wheel_loads_N"]))
    return out


def _errors(res, loads):
    fitted = np.array([a.wheel_load_N for a in res.axles])
    return (np.sqrt(np.mean((fitted / loads - 1) ** 2)),
            res.summary.stiffness_N_per_m / K_R - 1)


def test_round_trip_at_10_m_s_within_2_percent(speed_sweep):
    load_err, k_err = _errors(*speed_sweep[10.0])
    assert load_err < 0.02, f"wheel loads RMS {100 * load_err:.2f} %"
    assert abs(k_err) < 0.02, f"stiffness {100 * k_err:+.2f} %"


def test_round_trip_errors_at_higher_speed_are_stated_and_bounded(speed_sweep):
    """At 20 and 30 m/s the damped basin lags the load: the static line misses
    its asymmetry. Measured here: loads RMS 0.41 / 0.65 % (0.24 % at 10 m/s),
    stiffness 0.00 / 0.00 %: the lag is absorbed by the passage kinematics the
    fit refines, the asymmetry shows as a larger residual; bound 5 %."""
    for v in (20.0, 30.0):
        load_err, k_err = _errors(*speed_sweep[v])
        assert load_err < 0.05 and abs(k_err) < 0.05, (v, load_err, k_err)


def test_void_zone_round_trip_states_why_z_void_is_not_recovered(catalogue):
    """A 3 mm void over 3 m under the sensor: the rail spans the open void and
    rings when the bogie leaves, a shape Eq. (10) cannot take. The fit must not
    present its z_void as a measurement: it warns that the elastic line does
    not describe the record."""
    train = catalogue["RBDe560"]
    rec, _ = _simulated_record(train, 34.7, void={"start_m": -1.5, "end_m": 1.5,
                                                  "depth_m": 3e-3}, noise_m=10e-6)
    res = fit_record(rec, train)
    if abs(res.summary.z_void_m - 3e-3) > 0.15e-3:
        assert any("does not describe this record" in w for w in res.warnings), res.warnings


def test_simulate_cli_writes_a_record_fit_reads(tmp_path, capsys):
    out = tmp_path / "sim.csv"
    assert main(["simulate", "--train", "RBDe560", "--speed", "15", "--dt", "2e-4",
                 "--sensor", "void=0.0", "--sensor", "ref=-9.0", "--void=-1:1:0.5",
                 "--seed", "3", "--out", str(out)]) == 0
    capsys.readouterr()
    rec = read_record(out)
    assert set(rec.channels) == {"void", "ref"} and rec.sensor_x_m == {"void": 0.0, "ref": -9.0}
    assert rec.metadata["sim_speed_m_s"] == 15 and rec.metadata["train"] == "RBDe560"
    assert main(["fit", str(out), "--channel", "ref", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["speed_m_s"] == pytest.approx(15.0, rel=2e-3)
    assert doc["summary"]["stiffness_kN_per_mm"] == pytest.approx(K_R * 1e-6, rel=0.02)


def test_verify_reports_a_small_residual_for_a_consistent_record(tmp_path, capsys):
    out = tmp_path / "ref.csv"
    assert main(["simulate", "--train", "RBDe560", "--speed", "20", "--dt", "2e-4",
                 "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["verify", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["schema"] == "trackid.verify/1"
    # the forward model with the fitted parameters reproduces its own record to
    # within a few noise levels (5 um)
    assert doc["rms_residual_mm"] < 0.02
    assert doc["track"]["void"] is None


def test_verify_simulates_each_sensor_of_a_record_at_its_own_position(tmp_path, capsys):
    """The bundled two-sensor example: a reference sensor 9 m before x = 0 and
    one over a void. Simulated at x = 0, the reference sensor's comparison left
    0.22 mm (its basins against a passage 0.26 s later); at its own position
    the forward model reproduces it as it does the one-sensor reference record."""
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "data" / "examples" / "domino_two_sensors.csv"
    plot = tmp_path / "v.png"
    assert main(["verify", str(example), "--json", str(tmp_path / "v.json"),
                 "--plot", str(plot)]) == 0
    printed = capsys.readouterr().out
    ref, void = json.loads((tmp_path / "v.json").read_text())
    assert (ref["channel"], void["channel"]) == ("ref", "void")
    assert ref["schema"] == void["schema"] == "trackid.verify/1"
    assert ref["rms_residual_mm"] < 0.02
    # the static fit's L and z_void of the voided sensor do not make a void's
    # dynamics: what the simulation gets wrong there is for trackid diagnose
    assert void["rms_residual_mm"] > 10 * ref["rms_residual_mm"]
    assert "[channel ref]" in printed and "[channel void]" in printed
    assert all((tmp_path / f"v-{c}.png").stat().st_size > 10_000 for c in ("ref", "void"))


def test_wheel_bounce_on_a_rough_track_still_gives_the_passage(catalogue):
    """Hertz contact on a US level-4 profile: the wheels bounce and split each
    basin into several peaks; the passage must still be found (by heavier
    smoothing) and the loads come out within the dynamic scatter."""
    from trackid.dynamics.irregularity import random_profile

    train = catalogue["RBDe560"]
    track = OneBeamTrack.from_parameters(T1)
    sim = simulate_passage(track, train, speed_m_s=30.0, dt=2e-4, contact="hertz",
                           irregularity=random_profile(4, start_m=-150, end_m=150, seed=2))
    rec = sim.to_record()
    res = fit_record(rec, train)
    assert res.passage.n_matched == train.n_axles
    assert res.passage.speed_m_s == pytest.approx(30.0, rel=2e-3)
    loads = np.array([a.wheel_load_N for a in res.axles])
    assert np.sqrt(np.mean((loads / np.asarray(sim.inputs["wheel_loads_N"]) - 1) ** 2)) < 0.1
