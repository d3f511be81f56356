"""``trackid diagnose`` finds an effect hidden in a simulated record, and none in a clean one.

Each record is simulated with the dynamic models (trackid.hidden), never with
the static line the diagnosis fits, with white noise, mains hum and
quantisation. A handful of cases keeps this fast; the statistics over many
cases are in ``python -m trackid.diagnose_table`` (README).
"""
import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from trackid import diagnose_cli
from trackid.cli import format_fit
from trackid.diagnose import (Diagnosis, EXTENSIONS, ExtensionFit, Finding, context_from_fit, diagnose,
                              explained_threshold_mm, format_diagnosis, is_candidate, rms_beyond,
                              verdict)
from trackid.diagnose.context import MAX_QUIET_TO_DIFFERENCE_NOISE, noise_warnings
from trackid.diagnose.fitting import BESIDE_MARGIN
from trackid.diagnose.models import SLEEPER_SPACING_M, _bounded_loads, _linear
from trackid.hidden import SAMPLING_RATE_HZ, hidden_cause_record
from trackid.identify import fit_record
from trackid.passage import noise_level
from trackid.record import RecordError

#: Hidden cause, seed, the parameter compared and its relative tolerance.
CASES = [
    ("speed_change", 1, "acceleration_m_s2", "acceleration_m_s2", 0.05),
    ("baseline_drift", 1, "drift_across_passage_mm", "drift_across_passage_mm", 0.35),
    ("foundation_damping", 1, "damping_MN_s_per_m2", "damping_MN_s_per_m2", 0.15),
    ("sensor_base_motion", 1, "ground_mm_per_100kN", "ground_mm_per_100kN", 0.5),
    # seed 1 hides a ripple below the noise (verdict none); see the README table
    ("discrete_supports", 0, "spacing_m", "spacing_m", 0.03),
    ("void_zone", 1, "z_void_mm", "z_void_mm", 0.3),
    ("nonlinear_foundation", 2, "stiffening_ratio", "stiffening_ratio", 0.35),
    # the frequency of the track grid under a wheel (trackid.hidden.track_grid_frequency_hz)
    ("track_grid_resonance", 2, "frequency_hz", "frequency_hz", 0.25),
    ("zero_line_step", 2, "step_mm", "step_mm", 0.05),
]


def diagnosed(cause, seed):
    record, train, truth = hidden_cause_record(cause, seed=seed)
    return diagnose(fit_record(record, train), holdout=False), truth


@pytest.mark.parametrize("cause, seed, name, truth_name, tol", CASES,
                         ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_hidden_cause_is_named_and_its_parameter_found(cause, seed, name, truth_name, tol):
    d, truth = diagnosed(cause, seed)
    assert d.verdict == cause, [(f.cause, f.delta_bic, f.explained_mm) for f in d.findings]
    assert not any(n.startswith("fits worse than no void") for n in d.finding(cause).notes)
    assert d.finding(cause).parameters[name] == pytest.approx(truth[truth_name], rel=tol)


def test_clean_record_has_no_cause():
    d, _ = diagnosed("clean", 1)
    assert d.verdict == "none"
    assert d.base.rms_mm < 1.3 * d.noise_mm
    # the void was fitted, and the supports kept for its fit are not carried
    void = d.finding("void_zone")
    assert void.seconds > 0 and d.context.void_supports == {}
    # its zone carries no tension at depth 0: it fits worse than no void, and says why
    assert void.rms_after_mm > void.rms_before_mm and void.delta_bic > 0
    assert any(n.startswith("fits worse than no void") for n in void.notes)


def blas_threads():
    from threadpoolctl import threadpool_info

    return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}


def test_the_fits_run_on_one_blas_thread_and_leave_the_process_as_it_was():
    from threadpoolctl import threadpool_limits

    record, train, _ = hidden_cause_record("speed_change", seed=1)
    fit = fit_record(record, train)
    during = []
    # two threads, whatever share of the cores this test process keeps
    with threadpool_limits(limits=2, user_api="blas"):
        diagnose(fit, causes=("speed_change",), holdout=False,
                 progress=lambda line: during.append(blas_threads()))
        assert blas_threads() == {2}
        diagnose(fit, causes=("speed_change",), holdout=False, blas_threads=None,
                 progress=lambda line: during.append(blas_threads()))
    assert during == [{1}, {2}]


def test_a_finding_beats_the_base_in_rms_bic_and_held_out_bogies():
    record, train, truth = hidden_cause_record("speed_change", seed=2)
    d = diagnose(fit_record(record, train), causes=("speed_change", "baseline_drift"))
    f = d.finding("speed_change")
    assert d.verdict == "speed_change"
    assert f.rms_after_mm < 0.5 * f.rms_before_mm and f.delta_bic < -100
    assert f.holdout_rms_after_mm < f.holdout_rms_before_mm


def test_the_document_is_standard_json():
    # NaN (an axle without samples, a finding not held out) is null: strict parsers refuse NaN
    record, train, _ = hidden_cause_record("speed_change", seed=2)
    d = diagnose(fit_record(record, train), causes=("speed_change",), holdout=False)
    d = replace(d, residuals={**d.residuals, "rms_per_axle_mm": [0.1, float("nan")]})
    doc = d.to_dict()
    json.dumps(doc, allow_nan=False)
    assert doc["residual_analysis"]["rms_per_axle_mm"] == [0.1, None]
    assert doc["findings"][0]["holdout_rms_after_mm"] is None


def test_cli_writes_the_diagnose_schema(tmp_path, capsys):
    from trackid.io import write_record

    record, _, _ = hidden_cause_record("speed_change", seed=3)
    path = tmp_path / "rec.csv"
    write_record(path, record)
    parser = argparse.ArgumentParser(prog="trackid")
    diagnose_cli.add_command(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["diagnose", str(path), "--json", "--no-holdout",
                              "--causes", "speed_change,baseline_drift", "--train-file",
                              str(tmp_path / "t.toml")])
    _, train, _ = hidden_cause_record("speed_change", seed=3)
    (tmp_path / "t.toml").write_text(_train_toml(train))
    assert args.func(args) == 0
    out = capsys.readouterr().out
    doc = json.loads(out)
    assert doc["schema"] == "trackid.diagnose/1" and doc["base_model"] == "eq10"
    # standard JSON: what was not held out is null, not NaN (which strict parsers refuse)
    assert "NaN" not in out and "Infinity" not in out
    assert all(f["holdout_rms_before_mm"] is None and f["holdout_rms_after_mm"] is None
               for f in doc["findings"])
    assert doc["verdict"] == "speed_change"
    keys = {"cause", "parameters", "rms_before_mm", "rms_after_mm", "delta_bic",
            "holdout_rms_before_mm", "holdout_rms_after_mm"}
    assert all(keys <= set(f) for f in doc["findings"])
    # the speed change must explain a fifth of the noise, the drift too
    assert all(f["explained_threshold_mm"] == pytest.approx(0.2 * doc["noise_mm"])
               for f in doc["findings"])


def test_a_ringing_frequency_is_uncertain_by_its_spectral_half_width():
    """One passage shows a damped track's resonance anywhere within its
    half-power band: the least-squares fit alone leaves the frequency 0.7 Hz
    uncertain, the fitted one lies 3.6 Hz (5 of those) from the receptance peak."""
    d, truth = diagnosed("track_grid_resonance", 2)
    f = d.finding("track_grid_resonance")
    fit_se = d.fits["track_grid_resonance"].se["frequency_hz"]
    half_width = 1.0 / (2.0 * np.pi * f.parameters["decay_s"])
    assert f.se["frequency_hz"] == pytest.approx(np.hypot(fit_se, half_width))
    assert abs(f.parameters["frequency_hz"] - truth["frequency_hz"]) > 4 * fit_se
    assert abs(f.parameters["frequency_hz"] - truth["frequency_hz"]) < 2 * f.se["frequency_hz"]


EXAMPLES = Path(__file__).resolve().parents[1] / "data" / "examples"


@pytest.fixture(scope="module")
def two_sensor_fit():
    """The joint fit of the bundled example: a sensor 9 m before the void and one over it."""
    from trackid.io import read_record
    from trackid.trains import load_train

    record = read_record(EXAMPLES / "domino_two_sensors.csv")
    truth = json.loads((EXAMPLES / "domino_two_sensors.truth.json").read_text())
    return record, fit_record(record, load_train(truth["train"])), truth


def test_each_sensor_of_a_joint_fit_is_diagnosed_at_its_own_position(two_sensor_fit):
    """The reference sensor sits at x = -9 m: its axles pass 0.26 s before those
    at x = 0, so its quiet lead-in, its basins and the shift's bounds are its own.
    Read at x = 0, its 'lead-in' held the first basins (noise 0.115 mm, 11 times the
    sensor's) and the base fitted the quiet samples between them."""
    record, fit, truth = two_sensor_fit
    ref = diagnose(fit, channel="ref", holdout=False)
    assert ref.channel == "ref"
    sensor_noise_mm = noise_level(record.channels["ref"]) * 1e3
    assert 0.8 < ref.noise_mm / sensor_noise_mm < 1.3
    assert ref.base.rms_mm < 1.3 * ref.noise_mm
    # the simulated track's damping (0.25 MN s/m^2) is in the record and is found
    damping = truth["channels"]["ref"]["foundation_damping_MN_s_per_m2"]
    assert ref.verdict == "foundation_damping"
    assert ref.finding("foundation_damping").parameters["damping_MN_s_per_m2"] == pytest.approx(
        damping, rel=0.15)
    void = diagnose(fit, channel="void", causes=("foundation_damping", "void_zone"), holdout=False)
    assert void.verdict == "void_zone"
    assert void.finding("void_zone").parameters["z_void_mm"] == pytest.approx(
        truth["channels"]["void"]["void"]["depth_mm"], rel=0.15)
    with pytest.raises(RecordError, match="no channel 'left'.*ref, void"):
        diagnose(fit, channel="left")


def test_cli_diagnoses_every_channel_of_a_record(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="trackid")
    diagnose_cli.add_command(parser.add_subparsers(dest="command"))
    out = tmp_path / "diag.png"
    args = parser.parse_args(["diagnose", str(EXAMPLES / "domino_two_sensors.csv"), "--json",
                              str(tmp_path / "d.json"), "--plot", str(out), "--no-holdout",
                              "--causes", "speed_change,baseline_drift"])
    assert args.func(args) == 0
    printed, progress = capsys.readouterr()
    # a line per extension and channel as it is fitted
    assert progress.count("speed_change: rms") == progress.count("baseline_drift: rms") == 2
    doc = json.loads((tmp_path / "d.json").read_text())
    assert [d["channel"] for d in doc] == ["ref", "void"]
    assert all(d["schema"] == "trackid.diagnose/1" for d in doc)
    assert "[channel ref]" in printed and "[channel void]" in printed
    for name in ("diag-ref.png", "diag-void.png"):
        assert (tmp_path / name).stat().st_size > 10_000 and f"wrote {tmp_path / name}" in printed
    assert not out.exists()


def _train_toml(train):
    out = [f'id = "{train.id}"', f'name = "{train.name}"', 'source = "test"']
    for v in train.vehicles:
        out += ["[[vehicles]]", f'name = "{v.name}"', f"axles_m = {list(v.axles_m)}",
                f"length_m = {v.length_m}",
                f"nominal_wheel_load_kN = {list(v.nominal_wheel_load_kN)}"]
    return "\n".join(out) + "\n"


def _finding(cause, delta_bic, explained_mm, **kw):
    nan = float("nan")
    return Finding(cause, kw.pop("parameters", {}), kw.pop("se", {}), 1.0,
                   float(np.sqrt(1.0 - explained_mm ** 2)), delta_bic, nan, nan, 3, 0.0, **kw)


def test_a_model_must_beat_the_model_it_contains():
    # the void extension contains the track-grid one: explaining a little more is not enough
    void = dict(parameters={"z_void_mm": 2.0}, se={"z_void_mm": 0.1})
    ring = _finding("track_grid_resonance", -500.0, 0.50, parameters={"frequency_hz": 28.0})
    assert verdict([ring, _finding("void_zone", -505.0, 0.51, beats={"track_grid_resonance": -5.0},
                                   **void)], 0.01) == "track_grid_resonance"
    assert verdict([ring, _finding("void_zone", -600.0, 0.51, beats={"track_grid_resonance": -100.0},
                                   **void)], 0.01) == "void_zone"


def test_each_extension_is_named_above_its_own_threshold():
    # a stiffening support and the sleepers' modulation (beyond the mains
    # hum) never lower a clean record's BIC; damping absorbs up to 0.36
    # noise levels of one
    noise = 0.01
    assert verdict([_finding("nonlinear_foundation", -50.0, 0.003)], noise) == "nonlinear_foundation"
    # the stiffening's BIC test alone holds clean records down to 0.15
    assert verdict([_finding("nonlinear_foundation", -20.0, 0.0017)], noise) == "nonlinear_foundation"
    assert verdict([_finding("nonlinear_foundation", -20.0, 0.0013)], noise) == "none"
    assert verdict([_finding("void_zone", -20.0, 0.0017, parameters={"z_void_mm": 2.0},
                             se={"z_void_mm": 0.1})], noise) == "none"
    clean_track = {"parameters": {"damping_MN_s_per_m2": 0.008}, "se": {"damping_MN_s_per_m2": 0.002}}
    assert verdict([_finding("foundation_damping", -50.0, 0.003, **clean_track)], noise) == "none"
    assert verdict([_finding("foundation_damping", -50.0, 0.0045)], noise) == "foundation_damping"
    sleepers = {"parameters": {"spacing_m": 0.6}}
    assert verdict([_finding("discrete_supports", -50.0, 0.0015, **sleepers)], noise) == "none"
    assert verdict([_finding("discrete_supports", -50.0, 0.0025, **sleepers)], noise) == "discrete_supports"
    # the threshold does not replace the BIC's charge for the parameters
    assert verdict([_finding("nonlinear_foundation", -5.0, 0.003)], noise) == "none"


def test_a_damping_found_well_above_a_clean_track_s_is_named_below_its_rms_threshold():
    noise = 0.01

    def damping(value, se, delta_bic=-50.0, explained_mm=0.003):
        return _finding("foundation_damping", delta_bic, explained_mm,
                        parameters={"damping_MN_s_per_m2": value}, se={"damping_MN_s_per_m2": se})

    assert verdict([damping(0.12, 0.01)], noise) == "foundation_damping"
    assert verdict([damping(0.06, 0.01)], noise) == "none"            # 2 SE reach down to 0.04
    assert verdict([damping(0.12, 0.01, delta_bic=-5.0)], noise) == "none"
    # it waives the RMS threshold, not the comparison: what explains more wins
    stiffening = _finding("nonlinear_foundation", -80.0, 0.0035)
    assert verdict([damping(0.12, 0.01), stiffening], noise) == "nonlinear_foundation"


def test_a_damped_stiff_track_is_named_by_its_damping():
    # damping seed 107 at 5 um: 0.12 MN s/m^2 on a stiff track (L = 0.67 m)
    # at 27 m/s explains only 0.32 noise levels, short of the 0.4 that the
    # damping must explain on the strength of its RMS, but is found 11 SE
    # above zero; before DAMPING_NAMED_ABOVE it was "none"
    record, train, truth = hidden_cause_record("foundation_damping", seed=107)
    d = diagnose(fit_record(record, train), holdout=False)
    f = d.finding("foundation_damping")
    assert f.explained_mm < explained_threshold_mm("foundation_damping", d.noise_mm)
    assert d.verdict == "foundation_damping"
    found, se = f.parameters["damping_MN_s_per_m2"], f.se["damping_MN_s_per_m2"]
    assert abs(found - truth["damping_MN_s_per_m2"]) < min(2 * se, 0.1 * truth["damping_MN_s_per_m2"])
    assert any("the value counts for naming the cause" in n for n in f.notes)
    # the table's "needs" and the JSON say the threshold was waived, and by what
    row = next(r for r in format_diagnosis(d).splitlines() if r.startswith("foundation_damping"))
    assert row.split()[4] == "value"
    doc = next(g for g in d.to_dict()["findings"] if g["cause"] == "foundation_damping")
    assert doc["explained_threshold_waived_by"] == ["damping_MN_s_per_m2"]
    assert all(g["explained_threshold_waived_by"] == [] for g in d.to_dict()["findings"]
               if g["cause"] != "foundation_damping")


def test_a_small_stiffening_is_named():
    # the power car's and the coach's basins differ by 0.31 noise levels of
    # RMS, which the 0.4 of the dynamic extensions left unnamed
    d, truth = diagnosed("nonlinear_foundation", 42)
    f = d.finding("nonlinear_foundation")
    assert 0.2 * d.noise_mm < f.explained_mm < 0.4 * d.noise_mm
    assert d.verdict == "nonlinear_foundation"
    assert f.parameters["stiffening_ratio"] == pytest.approx(truth["stiffening_ratio"], rel=0.35)
    assert f.parameters["engage_mm"] == pytest.approx(truth["engage_mm"], rel=0.15)


def test_a_stiffening_foundation_does_not_ring():
    # at 44 m/s; with the stiffening over 12 m about the sensor, the wheels
    # crossing the zone's ends set the rail ringing (0.78 noise levels, named
    # track_grid_resonance); along the whole rail there is no transition
    d, truth = diagnosed("nonlinear_foundation", 34)
    assert truth["speed_m_s"] > 40.0
    assert not is_candidate(d.finding("track_grid_resonance"), d.noise_mm)
    assert d.verdict == "nonlinear_foundation"


def test_a_void_of_no_depth_is_no_finding():
    # depth 0 still changes the model (a tensionless zone): it must not name a void
    flat = _finding("void_zone", -500.0, 0.5, parameters={"z_void_mm": 1e-17}, se={"z_void_mm": 0.0})
    assert not is_candidate(flat, 0.005)
    assert is_candidate(replace(flat, parameters={"z_void_mm": 0.5}), 0.005)


def test_samples_the_fit_could_not_use_are_not_analysed():
    # a clipped range limit leaves finite values that are marked invalid: the
    # diagnosis and the verification must skip them as the fit did
    from trackid import synth
    from trackid.diagnose import context_from_fit
    from trackid.trains import load_train
    from trackid.verify import verify_fit

    train = load_train("RBDe560")
    rec = synth.elastic_line_record(train, speed_m_s=30, L_m=0.7, seed=4)
    z = rec.channels["deflection"]
    held = z > 0.9 * z.max()
    rec = replace(rec, valid={"deflection": rec.valid["deflection"] & ~held})
    fit = fit_record(rec, train)
    ctx = context_from_fit(fit)
    assert held.sum() > 50 and not np.isin(ctx.t_s, rec.time[held]).any()
    assert not verify_fit(fit, train).compared[held].any()


def test_a_kept_void_support_is_the_one_its_parameters_give():
    # the void's support is kept per context for the finite differences that
    # step only its ringing; every parameter that moves it must be in the key
    from trackid import synth
    from trackid.diagnose.models import VOID_SUPPORTS_KEPT, void_support
    from trackid.trains import load_train

    train = load_train("RBDe560")
    ctx = context_from_fit(fit_record(synth.elastic_line_record(train, speed_m_s=30, L_m=0.7, seed=4),
                                      train))
    th = dict(L_m=0.7, shift_s=ctx.start["shift_s"], speed_m_s=ctx.start["speed_m_s"], depth_mm=0.5,
              length_m=2.5, position=0.2)
    loads = np.asarray(ctx.start["state_loads_kN"], float)
    first = void_support(ctx, th, loads)
    assert void_support(ctx, th, loads) is first
    steps = dict(L_m=0.02, shift_s=2e-3, speed_m_s=0.3, depth_mm=0.2, length_m=0.3, position=0.2)
    for name, step in steps.items():
        moved = {**th, name: th[name] + step}
        kept, fresh = void_support(ctx, moved, loads), void_support(replace(ctx), moved, loads)
        assert not np.allclose(kept[0], first[0]), name
        np.testing.assert_array_equal(kept[0], fresh[0])
        np.testing.assert_array_equal(kept[1], fresh[1])
    heavier = void_support(ctx, th, 1.5 * loads)
    np.testing.assert_array_equal(heavier[0], void_support(replace(ctx), th, 1.5 * loads)[0])
    assert not np.allclose(heavier[0], first[0])
    assert len(ctx.void_supports) == VOID_SUPPORTS_KEPT


@pytest.mark.parametrize("cause, seed", [("clean", 201), ("track_grid_resonance", 2)])
def test_a_steady_hum_is_the_sensors_not_the_track_grids(cause, seed):
    # 5 um of 60 Hz mains hum (the generator's is 2 um at 50 Hz): a ringing
    # with a long decay fits it as well as a track grid's, but it is there
    # before the train arrives; a real track grid ringing is still named
    from trackid.diagnose.verdict import is_steady

    record, train, _ = hidden_cause_record(cause, seed=seed)
    z = record.channels["deflection"] + 5e-6 * np.sin(2 * np.pi * 60.0 * record.time + 1.0)
    d = diagnose(fit_record(replace(record, channels={"deflection": z}), train))
    ringing = d.finding("track_grid_resonance")
    line = ringing.steady_line
    if cause == "clean":
        assert d.verdict == "none" and is_steady(ringing, d.noise_mm)
        assert line["frequency_hz"] == pytest.approx(60.0, abs=0.3)
        assert line["amplitude_mm"] == pytest.approx(0.005, rel=0.2)
        assert "steady 60.0 Hz line" in ringing.notes[-1]
        assert ringing.to_dict()["steady_line_before_train"]["amplitude_mm"] == line["amplitude_mm"]
    else:
        assert d.verdict == "track_grid_resonance" and not is_steady(ringing, d.noise_mm)
        assert line["amplitude_mm"] < 4 * line["se_mm"]


def test_the_mains_hum_at_the_sleeper_passing_frequency_is_not_the_sleepers():
    # clean development seed 50: a freight train at 23 m/s; at a = 0.48 m the
    # sleepers pass at 48 Hz, and the modulation takes up the generator's
    # 2 um of 50 Hz hum (0.24 noise levels, BIC -31): beyond the line that is
    # there before the train it explains nothing
    from trackid.diagnose import explained_threshold_mm
    from trackid.diagnose.verdict import beyond_steady_line_mm, is_steady

    d, _ = diagnosed("clean", 50)
    sleepers = d.finding("discrete_supports")
    line = sleepers.steady_line
    passing_hz = sleepers.parameters["speed_m_s"] / sleepers.parameters["spacing_m"]
    assert sleepers.delta_bic < -10 and sleepers.explained_mm > explained_threshold_mm(
        "discrete_supports", d.noise_mm)
    assert abs(passing_hz - 50.0) < 4.0 and line["frequency_hz"] == pytest.approx(50.0, abs=0.5)
    assert line["amplitude_mm"] == pytest.approx(0.002, rel=0.25)
    assert beyond_steady_line_mm(sleepers) < 0.5 * sleepers.explained_mm
    assert is_steady(sleepers, d.noise_mm) and "steady 49.8 Hz line" in sleepers.notes[-1]
    assert d.verdict == "none"


def test_a_line_off_the_sleeper_passing_frequency_is_not_taken_from_the_sleepers():
    # discrete-support seed 135: the sleepers pass at 57 Hz, the 50 Hz hum
    # lies in the line's search window (its half-width about v/a), but the
    # modulation's packets take up a third of the RMS of a line 7 Hz off:
    # subtracting the line's whole RMS left 0.17 noise levels and no verdict
    from trackid.diagnose.verdict import beyond_steady_line_mm, is_steady

    d, _ = diagnosed("discrete_supports", 135)
    sleepers = d.finding("discrete_supports")
    line = sleepers.steady_line
    passing_hz = sleepers.parameters["speed_m_s"] / sleepers.parameters["spacing_m"]
    assert abs(passing_hz - 57.0) < 1.5 and line["frequency_hz"] == pytest.approx(50.0, abs=0.5)
    assert line["absorbed_mm"] < 0.5 * line["amplitude_mm"] / np.sqrt(2)
    assert beyond_steady_line_mm(sleepers) > 0.9 * sleepers.explained_mm
    assert not is_steady(sleepers, d.noise_mm) and d.verdict == "discrete_supports"


def test_a_line_is_taken_up_by_the_columns_at_its_own_frequency_only():
    from types import SimpleNamespace
    from trackid.diagnose import Model
    from trackid.diagnose.fitting import line_absorbed_mm

    t = np.arange(2400) / 2400.0
    tone = lambda f: np.column_stack([np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t)])
    basin = np.exp(-((t - 0.5) / 0.05) ** 2)[:, None]
    model = Model("tone", ("frequency_hz",), None, ((15.0, 200.0),), lambda ctx, th, loads: (
        basin, np.hstack([np.ones((t.size, 1)), tone(th["frequency_hz"])]), None))
    ctx = SimpleNamespace(t_s=t, n=t.size, active=np.ones(1, bool))
    fitted = SimpleNamespace(model=model, theta=np.array([0.7, 0.0, 30.0, 40.0]), loads_kN=np.ones(1))
    taken = lambda f, se: line_absorbed_mm(ctx, fitted, {
        "frequency_hz": f, "amplitude_mm": 0.002, "frequency_se_hz": se})
    # a whole number of periods: the tone's own columns take up its RMS, A / sqrt 2
    assert taken(40.0, 0.0) == pytest.approx(0.002 / np.sqrt(2), rel=1e-3)
    assert taken(47.0, 0.0) < 1e-3 * 0.002
    # a line whose frequency is uncertain is taken up as much as anywhere within 3 of its errors
    assert taken(43.0, 0.2) < 0.2 * 0.002
    assert taken(43.0, 1.0) == pytest.approx(0.002 / np.sqrt(2), rel=1e-3)


def test_a_steady_line_is_measured_in_the_quiet_samples():
    from types import SimpleNamespace
    from trackid.diagnose.fitting import steady_line

    rng = np.random.default_rng(3)
    t = np.arange(720) / 2400.0                      # a 0.3 s lead-in
    hum = 0.004 * np.cos(2 * np.pi * 59.6 * t + 0.7)
    errors = []
    for _ in range(20):
        line = steady_line(SimpleNamespace(quiet_t_s=t, quiet_z_mm=hum + rng.normal(0.0, 0.005, t.size)),
                           58.0, 1.0)
        errors.append((line["frequency_hz"] - 59.6) / line["frequency_se_hz"])
    assert line["se_mm"] == pytest.approx(0.005 * np.sqrt(2 / 720), rel=0.15)
    assert line["amplitude_mm"] == pytest.approx(0.004, abs=3 * line["se_mm"])
    # the frequency refined off the grid (0.26 Hz steps), within its Cramer-Rao bound
    assert line["frequency_se_hz"] == pytest.approx(0.11, rel=0.3)
    assert np.max(np.abs(errors)) < 3.5 and 0.5 < np.std(errors) < 1.6
    # noise alone: the strongest line of the window is a few standard errors
    line = steady_line(SimpleNamespace(quiet_t_s=t, quiet_z_mm=rng.normal(0.0, 0.005, t.size)), 58.0, 1.0)
    assert line["amplitude_mm"] < 4 * line["se_mm"]
    assert np.isnan(steady_line(SimpleNamespace(quiet_t_s=t[:100], quiet_z_mm=hum[:100]), 58.0, 1.0)
                    ["amplitude_mm"])


def test_a_step_of_the_zero_line_is_found_where_it_happened():
    d, truth = diagnosed("zero_line_step", 2)
    f = d.finding("zero_line_step")
    assert abs(f.parameters["step_time_s"] - truth["step_time_s"]) < 3 * f.se["step_time_s"] < 1e-3
    assert abs(f.parameters["step_mm"] - truth["step_mm"]) < 3 * f.se["step_mm"]
    # the quiet samples before and after the train show the same jump
    change = f.to_dict()["zero_line_change_across_train"]
    assert change["change_mm"] == pytest.approx(truth["step_mm"], abs=max(3 * change["se_mm"], 0.001))


@pytest.mark.parametrize("cause, seed", [("clean", 201), ("foundation_damping", 200)])
def test_a_knock_on_the_reference_beam_neither_fakes_nor_hides_a_track_cause(cause, seed):
    # a 20 um jump of the zero line two thirds into the record, between the
    # second vehicle's bogies: before the step extension both records were
    # named sensor_base_motion
    record, train, truth = hidden_cause_record(cause, seed=seed)
    z = record.channels["deflection"].copy()
    z[2 * z.size // 3:] += 20e-6
    d = diagnose(fit_record(replace(record, channels={"deflection": z}), train), holdout=False)
    step = d.finding("zero_line_step")
    assert step.parameters["step_mm"] == pytest.approx(0.020, abs=max(3 * step.se["step_mm"], 0.002))
    assert d.base_as_read is not None and "the sensor's" in step.notes[-1]
    if cause == "clean":
        assert d.verdict == "zero_line_step"
    else:
        assert d.verdict == cause
        assert d.finding(cause).parameters["damping_MN_s_per_m2"] == pytest.approx(
            truth["damping_MN_s_per_m2"], rel=0.15)


def test_none_only_where_the_base_model_explains_the_record_within_its_noise():
    # DESIGN section 3: "none" when the base model explains the record within
    # its noise; a misfit that no extension takes up is "unexplained"
    weak = _finding("foundation_damping", -50.0, 0.001, parameters={"damping_MN_s_per_m2": 0.008},
                    se={"damping_MN_s_per_m2": 0.002})
    assert verdict([weak], 0.01, base_rms_mm=0.0105) == "none"       # 0.32 noise levels beyond it
    assert verdict([weak], 0.01, base_rms_mm=0.03) == "unexplained"
    assert verdict([weak, _finding("void_zone", -900.0, 0.025, parameters={"z_void_mm": 2.0},
                                   se={"z_void_mm": 0.1})], 0.01, base_rms_mm=0.03) == "void_zone"
    # a cause outside the catalogue: an 8 Hz oscillation of 30 um while the
    # train passes (slower than the track grid's 15 Hz bound, and not in the
    # quiet lead-in, so not the sensor's noise) on clean seed 200
    record, train, _ = hidden_cause_record("clean", seed=200)
    t, times = record.time, fit_record(record, train).passage.axle_times()
    on = (t > times.min() - 0.1) & (t < times.max() + 0.1)
    z = record.channels["deflection"] + np.where(on, 30e-6 * np.sin(2 * np.pi * 8.0 * t), 0.0)
    d = diagnose(fit_record(replace(record, channels={"deflection": z}), train))
    assert d.verdict == "unexplained" and d.base.rms_mm > 3 * d.noise_mm
    assert "no extension explains it clearly" in format_diagnosis(d)


def test_the_terminal_says_when_the_named_cause_leaves_more_than_the_noise():
    # a void named over a rail that still rings beyond the static void line:
    # the verdict stands, and the table says how much it leaves unexplained
    base = ExtensionFit("eq10", {"L_m": 0.7, "speed_m_s": 30.0}, {}, np.ones(4), np.zeros(10), 0.05, 0)
    for rms_after, shown in ((0.025, True), (0.0105, False)):
        void = replace(_finding("void_zone", -900.0, 0.0, parameters={"z_void_mm": 2.0}),
                       rms_before_mm=0.05, rms_after_mm=rms_after)
        d = Diagnosis("rec.csv", "deflection", base, (void,), "void_zone", 0.01, context=None)
        text = format_diagnosis(d)
        assert ("2.3 noise levels beyond it" in text) is shown, text
        assert ("the record shows more than this cause" in text) is shown


def test_quiet_samples_that_are_not_quiet_are_warned_of():
    # a swing of up to 0.3 mm (part of a 12 Hz cycle, 0.05-0.11 s) before
    # clean seed 200's first axle, where a passage timed too late leaves a
    # whole bogie: the noise read there is 0.110 mm, 21 times the
    # sample-to-sample level, and the diagnosis says so beside trackid fit's
    # own warnings
    record, train, _ = hidden_cause_record("clean", seed=200)
    fit = fit_record(record, train)
    assert noise_warnings(context_from_fit(fit)) == ()
    t, first = record.time, fit.passage.axle_times().min()
    lead = (t > t[0] + 0.05) & (t < first - 12.0 / fit.passage.speed_m_s)
    z = record.channels["deflection"] + np.where(lead, 0.3e-3 * np.sin(2 * np.pi * 12.0 * t), 0.0)
    fit = fit_record(replace(record, channels={"deflection": z}), train)
    d = diagnose(fit, causes=("speed_change",), holdout=False)
    warned = noise_warnings(d.context)
    assert len(warned) == 1 and d.noise_mm > MAX_QUIET_TO_DIFFERENCE_NOISE * d.context.difference_noise_mm
    assert d.warnings == tuple(f"trackid fit: {w}" for w in fit.warnings) + warned
    assert d.to_dict()["warnings"] == list(d.warnings)
    assert f"WARNING  {warned[0]}" in format_diagnosis(d)


def test_a_step_is_named_only_where_the_zero_line_moves_across_the_train():
    from trackid.diagnose.verdict import step_confirmed

    def step(change_mm, se_mm, step_mm=0.02, drift_mm=0.03):
        return _finding("zero_line_step", -500.0, 0.5, parameters={"step_mm": step_mm},
                        zero_line_change={"change_mm": change_mm, "se_mm": se_mm,
                                          "drift_predicts_mm": drift_mm})
    assert step_confirmed(step(0.021, 0.0005))
    assert verdict([step(0.021, 0.0005)], 0.01) == "zero_line_step"
    # over a void the step fits the offset while the loads are near; the zero line does not move,
    # and where the rail still rings after the train the change is not known well enough
    assert not step_confirmed(step(0.0002, 0.0005))
    assert not step_confirmed(step(-0.003, 0.08, step_mm=0.25))
    assert verdict([step(0.0002, 0.0005)], 0.01) == "none"
    # a drift keeps moving the zero line before and after the passage: where its
    # fit predicts the change as well as the step, the step is not the sensor's
    assert not step_confirmed(step(0.045, 0.0005))
    assert not step_confirmed(step(0.021, 0.0005, drift_mm=0.0212))
    assert step_confirmed(step(0.021, 0.0005, drift_mm=float("nan")))
    assert not step_confirmed(step(float("nan"), float("nan")))


def test_the_zero_line_slopes_on_either_side_tell_a_step_from_a_drift():
    from trackid.diagnose.verdict import sides_show, step_confirmed

    def step(slopes_um_s, se_um_s, drift_mm=0.0212, drift_worse=5.0):
        sides = {f"slope_{k}_mm_s": s * 1e-3 for k, s in zip(("before", "after"), slopes_um_s)}
        sides.update({f"slope_{k}_se_mm_s": se_um_s * 1e-3 for k in ("before", "after")})
        return _finding("zero_line_step", -500.0, 0.5, parameters={"step_mm": 0.02},
                        zero_line_change={"change_mm": 0.021, "se_mm": 0.0005, "before_s": 0.3,
                                          "after_s": 2.3, "drift_predicts_mm": drift_mm,
                                          "drift_bic_above_step": drift_worse, **sides})
    # a change of 21 um over the 2 s between the sides: a drift would move them by 10.5 um/s
    level, moving, unclear = step((0.5, -1.0), 2.0), step((9.0, 12.0), 2.0), step((0.5, -1.0), 8.0)
    assert [sides_show(f.zero_line_change) for f in (level, moving, unclear)] == [
        "level", "moving", "undecided"]
    # level sides confirm the step that the drift's extrapolation predicts as
    # well; moving ones refuse it even where the drift's fit predicts worse
    assert step_confirmed(level) and not step_confirmed(unclear)
    assert not step_confirmed(moving) and not step_confirmed(step((9.0, 12.0), 2.0, drift_mm=0.05))
    assert step_confirmed(step((0.5, -1.0), 8.0, drift_mm=0.05))
    # a drift that predicts the change yet fits the passage worse than the
    # step by the BIC's margin (10) does not explain it; moving sides still refuse
    assert step_confirmed(step((0.5, -1.0), 8.0, drift_worse=10.5))
    assert not step_confirmed(step((9.0, 12.0), 2.0, drift_worse=150.0))


def test_a_step_that_the_drift_predicts_but_fits_clearly_worse_is_named():
    # the RBDe 560's 3 vehicles at 15 um, a step of -13.8 um: the sides are
    # too noisy to tell, and the drift's fit predicts the change across the
    # train (-13.0 um of -13.8) better than the step's -17.9 um does, yet fits
    # the passage 45 worse in BIC. Until session 38 the verdict was none
    from trackid.diagnose.verdict import MIN_DELTA_BIC, sides_show

    record, train, truth = hidden_cause_record("zero_line_step", seed=503, noise="15um",
                                               sizes={"vehicles": 99})
    d = diagnose(fit_record(record, train), causes=("zero_line_step", "baseline_drift"), holdout=False)
    step = d.finding("zero_line_step")
    z = step.zero_line_change
    assert sides_show(z) == "undecided"
    assert abs(z["change_mm"] - z["drift_predicts_mm"]) < abs(z["change_mm"] - step.parameters["step_mm"])
    assert z["drift_bic_above_step"] > MIN_DELTA_BIC
    assert d.verdict == "zero_line_step"
    assert step.parameters["step_mm"] == pytest.approx(truth["step_mm"], rel=0.35)


@pytest.mark.parametrize("cause, seed, sides", [("zero_line_step", 23, "level"),
                                                 ("baseline_drift", 17, "moving")])
def test_the_sides_of_the_train_name_a_step_the_drift_fits_as_well_and_refuse_a_drift(cause, seed, sides):
    # dev step seed 23: the drift's fit, extrapolated, predicts the change
    # (+31.8 um) as well as the step (+33.1 um against +32.4 um); dev drift
    # seed 17 (a 5.3 s period): a step of -8.5 um matches the change and the
    # drift's fit predicts -16.4 um. Without the slopes, both went the wrong way
    from trackid.diagnose.verdict import sides_show, step_confirmed

    record, train, truth = hidden_cause_record(cause, seed=seed)
    d = diagnose(fit_record(record, train), causes=("zero_line_step", "baseline_drift"), holdout=False)
    step = d.finding("zero_line_step")
    assert sides_show(step.zero_line_change) == sides
    assert step_confirmed(step) == (cause == "zero_line_step")
    if cause == "zero_line_step":
        assert d.verdict == cause
        assert step.parameters["step_mm"] == pytest.approx(truth["step_mm"], rel=0.05)
    else:
        assert d.verdict != "zero_line_step" and "keeps moving" in step.notes[-1]


def test_the_drifts_order_grows_with_the_passage_and_the_bic_chooses_it():
    from types import SimpleNamespace
    from trackid.diagnose.models import _legendre, drift_across_weights, drift_orders

    orders = lambda span: [len(m.coefficients) for m in drift_orders(SimpleNamespace(span_s=span))]
    assert orders((0.5, 2.4)) == [2] and orders((0.8, 6.4)) == [2, 3, 4, 5]
    # P1, P2 held beyond 1.5 from the passage's middle, the higher ones beyond 1
    x = np.array([-2.0, -1.0, 0.3, 1.0, 1.2, 2.0])
    P = _legendre(x, 4)
    assert np.allclose(P[:, :2], [[-1.5, 2.875], [-1, 1], [0.3, -0.365], [1, 1], [1.2, 1.66], [1.5, 2.875]])
    assert np.allclose(P[[1, 3, 4, 5], 2:], [[-1, 1], [1, 1], [1, 1], [1, 1]])
    assert np.allclose(drift_across_weights(4), [2, 0, 2, 0])
    # whole train (Re 460 with its coaches, 5.6 s from the first axle to the
    # last) on a drift of 4.1 s period: P1 and P2 took -4.5 um of the
    # -25.8 um across the passage (explaining 0.22 noise levels), P1 to P5 the
    # BIC chose -23.3 um (1.26)
    record, train, truth = hidden_cause_record("baseline_drift", seed=507, sizes={"vehicles": 99})
    d = diagnose(fit_record(record, train), causes=("baseline_drift", "zero_line_step"), holdout=False)
    drift = d.finding("baseline_drift")
    assert d.verdict == "baseline_drift" and drift.n_params >= 4
    assert d.fits["baseline_drift"].model.coefficients[-1] == f"drift_P{drift.n_params}_mm"
    assert drift.parameters["drift_across_passage_mm"] == pytest.approx(
        truth["drift_across_passage_mm"], rel=0.15)


def test_the_zero_line_slopes_are_read_before_and_after_the_train():
    from trackid.passage import zero_line_slopes

    rng = np.random.default_rng(4)
    n = 3000
    t = np.arange(n) / 2400.0
    rel = np.linspace(20.0, -20.0, n)[:, None] + np.array([0.0, -5.0])[None, :]
    z = rng.normal(0.0, 5e-6, n) + np.where(t < 0.6, 12e-6 * t, -30e-6 * t)
    (before, se0), (after, se1) = zero_line_slopes(t, z, rel)
    side = t[rel[:, 0] > 8.0]
    assert se0 == pytest.approx(5e-6 / np.sqrt(np.sum((side - side.mean()) ** 2)), rel=0.15)
    assert abs(before - 12e-6) < 3 * se0 and abs(after + 30e-6) < 3 * se1
    assert np.isnan(zero_line_slopes(t[:1000], z[:1000], rel[:1000])[1][0])


def test_the_step_scan_is_the_least_squares_step_at_every_split():
    from trackid.diagnose.models import step_scan

    rng = np.random.default_rng(5)
    r = rng.normal(0.0, 0.3, 60) + np.where(np.arange(60) > 40, 1.5, 0.0)
    gain = step_scan(r)
    for k in (0, 17, 40, 58):
        X = np.column_stack([np.ones(60), np.arange(60) > k])
        rss = np.sum((r - X @ np.linalg.lstsq(X, r, rcond=None)[0]) ** 2)
        assert gain[k] == pytest.approx(np.sum((r - r.mean()) ** 2) - rss)
    assert np.argmax(gain) == 40


def test_the_step_search_finds_a_step_under_an_axle():
    # step seed 523: the step falls 8 ms after the first axle's passage; the
    # search of session 30 (every 50th split and the offset-only scan's best)
    # put it 45 ms early, and the record less it showed an acceleration
    from trackid.diagnose import BASE, fit_model
    from trackid.diagnose.models import (_linear_system, orthonormal_columns, passage_time, step_cost,
                                         step_scan)

    record, train, truth = hidden_cause_record("zero_line_step", seed=523)
    fit = fit_record(record, train)
    ctx = context_from_fit(fit)
    theta = list(fit_model(BASE, ctx).theta[:3])
    A, E, f = _linear_system(BASE, ctx, theta, ctx.start["loads_kN"])
    U = orthonormal_columns(np.hstack([A, E]))
    gain = step_scan(ctx.z_mm - f, U)
    r0 = ctx.z_mm - f - U @ (U.T @ (ctx.z_mm - f))
    x = passage_time(ctx)
    for k in (0, 400, int(np.argmax(gain)), ctx.n - 2):
        assert r0 @ r0 - gain[k] == pytest.approx(step_cost(ctx, theta, 0.5 * (x[k] + x[k + 1])), rel=1e-9)
    d = diagnose(fit, causes=("zero_line_step", "speed_change"), holdout=False)
    f = d.finding("zero_line_step")
    assert abs(f.parameters["step_time_s"] - truth["step_time_s"]) < 2e-3
    assert f.parameters["step_mm"] == pytest.approx(truth["step_mm"], rel=0.05)
    assert d.verdict == "zero_line_step"


def test_the_zero_line_change_is_read_before_and_after_the_train():
    from trackid.passage import zero_line_change

    rng = np.random.default_rng(2)
    n = 3000
    rel = np.linspace(20.0, -20.0, n)[:, None] + np.array([0.0, -5.0])[None, :]
    z = rng.normal(0.0, 5e-6, n) + np.where(np.arange(n) > n // 2, 20e-6, 0.0)
    change, se = zero_line_change(z, rel)
    assert se == pytest.approx(5e-6 * np.sqrt(1 / 900 + 1 / 1275), rel=0.15)
    assert abs(change - 20e-6) < 3 * se
    assert np.isnan(zero_line_change(z[:1000], rel[:1000])[0])


def test_wheel_loads_are_held_at_their_bound():
    rng = np.random.default_rng(0)
    A, E = rng.normal(size=(200, 3)), np.ones((200, 1))
    b = A @ np.array([1.0, 3.0, 1.0]) + 0.2
    loads, coef = _bounded_loads(A, E, b, np.array([2.0, 2.0, 2.0]))
    assert loads[1] == 2.0 and np.all(loads <= 2.0)
    free, _ = _bounded_loads(A, E, b, np.full(3, np.inf))
    assert free == pytest.approx([1.0, 3.0, 1.0]) and loads[0] != pytest.approx(1.0)


def test_loads_of_a_rank_deficient_design_are_its_minimum_norm_solution():
    # two axles with the same column (one basin), and one without samples
    rng = np.random.default_rng(1)
    a = rng.normal(size=50)
    A = np.column_stack([a, a, np.zeros(50), rng.normal(size=50)])
    b = A @ np.array([1.0, 3.0, 5.0, -1.0])
    x = _linear(A, b)
    assert x == pytest.approx(np.linalg.lstsq(A, b, rcond=None)[0])
    assert x == pytest.approx([2.0, 2.0, 0.0, -1.0])


def test_a_void_the_wheels_never_close_is_named_with_a_lower_bound():
    # 3.8 mm under 1.3 m at 40 m/s: the rail spans the void and rings at 27 Hz
    # (without the ringing in the void extension this was named
    # track_grid_resonance); the wheels never reach the bottom of the gap
    d, truth = diagnosed("void_zone", 24)
    f = d.finding("void_zone")
    assert d.verdict == "void_zone"
    assert f.notes and 0.5 * truth["z_void_mm"] < f.parameters["z_void_lower_bound_mm"] < truth["z_void_mm"]


def test_a_tapered_void_is_named_with_a_depth_within_its_gap():
    # the gap runs down from 1.65 mm to nothing along the zone: not the
    # constant depth of the extension's zone (nor of the generator's draws)
    record, train, truth = hidden_cause_record("void_zone", seed=1, sizes={"z_void_end_mm": 0.0})
    d = diagnose(fit_record(record, train), holdout=False)
    assert d.verdict == "void_zone"
    assert 0.2 * truth["z_void_mm"] < d.finding("void_zone").parameters["z_void_mm"] < truth["z_void_mm"]


def test_a_void_beside_the_sensor_is_named_on_its_side():
    # 1.4 mm under 2.45 m centred 1.5 m ahead of the sensor: the sensor stands
    # on sound track 0.28 m from the zone's end (the first such draw of seeds 1-8)
    record, train, truth = hidden_cause_record("void_zone", seed=7, sizes={"centre_m": 1.5})
    assert truth["length_m"] / 2 < truth["centre_m"] - 0.25
    d = diagnose(fit_record(record, train), holdout=False)
    f = d.finding("void_zone")
    assert d.verdict == "void_zone"
    assert abs(f.parameters["position"]) > 1.0                  # fitted beside the sensor too
    assert f.parameters["centre_m"] == pytest.approx(truth["centre_m"], abs=0.5)
    assert any(n.startswith("the sensor lies beside the zone") for n in f.notes)


def test_a_void_beside_the_sensor_must_explain_its_margin_beyond_the_base():
    # stiffening seed 113 (the base fit 1.0 noise levels from the record): a
    # void 0.26 mm deep 2.1 m beside the sensor took 0.28 noise levels, and
    # the verdict, while it only had to beat the void under the sensor (which
    # fits worse than none); the base leaves it no noise level to explain
    record, train, truth = hidden_cause_record("nonlinear_foundation", seed=113)
    d = diagnose(fit_record(record, train), holdout=False)
    assert rms_beyond(d.base.rms_mm, d.noise_mm) < BESIDE_MARGIN * d.noise_mm
    assert abs(d.finding("void_zone").parameters["position"]) <= 0.9
    assert d.verdict == "nonlinear_foundation"


def test_a_reference_beam_on_two_feet_is_named_sensor_base_motion():
    # the beam stands on two feet 4 m apart, the diagnosis' ground is one point
    record, train, truth = hidden_cause_record("sensor_base_motion", seed=1, sizes={"beam_span_m": 4.0})
    d = diagnose(fit_record(record, train), holdout=False)
    assert truth["beam_span_m"] == 4.0 and d.verdict == "sensor_base_motion"
    found = d.finding("sensor_base_motion").parameters["ground_mm_per_100kN"]
    assert 0.5 * truth["ground_mm_per_100kN"] < found < 3 * truth["ground_mm_per_100kN"]


def test_a_void_whose_ringing_hides_the_axles_is_named_and_its_depth_found():
    # 3.1 mm under 3.1 m: the rail rings at +-1.5 mm, no peak pattern matches
    # and the passage comes from the train's template (refused before)
    record, train, truth = hidden_cause_record("void_zone", seed=38)
    fit = fit_record(record, train)
    assert fit.passage.matched_as == "template"
    assert "no peak pattern matched" in format_fit(fit)
    match = fit.to_dict()["pattern_match"]
    assert match["matched_as"] == "template" and match["timing_rms_m"] is None
    json.dumps(match, allow_nan=False)
    d = diagnose(fit, holdout=False)
    assert d.verdict == "void_zone"
    assert d.finding("void_zone").parameters["z_void_mm"] == pytest.approx(truth["z_void_mm"], rel=0.1)


QUIET = {"white_m": 0.0, "hum_m": 0.0, "quantum_m": 0.0}


def test_hanging_sleepers_hang_over_the_gap_under_the_sensor():
    # the same seed with no gap and with a 1 mm gap under its 3 hanging
    # sleepers (the two-layer track of discrete-support seed 2): the wheels
    # close the gap, so the rail at the sensor goes down by about the gap
    def peak(depth_mm):
        record, _, truth = hidden_cause_record("hanging_sleepers", seed=2, noise=QUIET,
                                               sizes={"z_void_mm": depth_mm})
        return record.channels["deflection"].max(), truth

    sound, truth = peak(0.0)
    hanging, _ = peak(1.0)
    assert truth["sleepers_hanging"] == 3
    assert truth["length_m"] == pytest.approx(3 * truth["spacing_m"])
    assert abs(truth["centre_m"]) < truth["length_m"] / 2        # the sensor is over the zone
    assert 0.8e-3 < hanging - sound < 1.0e-3


def test_hanging_sleepers_are_named_a_void_zone_with_their_gap():
    # four sleepers hang 2.1 mm above the ballast (the two-layer track, pads
    # and sleeper masses: not the one-beam line the void extension fits)
    d, truth = diagnosed("hanging_sleepers", 1)
    f = d.finding("void_zone")
    assert truth["sleepers_hanging"] == 4
    assert d.verdict == "void_zone"
    assert f.parameters["z_void_mm"] == pytest.approx(truth["z_void_mm"], rel=0.2)
    assert f.parameters["length_m"] == pytest.approx(truth["length_m"], rel=0.25)


def test_a_ringing_pressed_on_the_track_grids_band_is_no_finding(monkeypatch):
    # a ringing that stops on the band's 15 Hz wants to be slower: it is no
    # track-grid frequency found, and the misfit it takes up stays unexplained
    # (least_squares stops a hair inside a bound it runs into: 15.0001 Hz)
    for f_hz, named in ((15.0, "unexplained"), (15.0001, "unexplained"), (15.5, "track_grid_resonance")):
        ring = _finding("track_grid_resonance", -300.0, 0.05, parameters={"frequency_hz": f_hz})
        assert is_candidate(ring, 0.01) is (named != "unexplained")
        assert verdict([ring], 0.01, base_rms_mm=0.05) == named
    # five sleepers hang 2.4 mm over 3.4 m at 20.7 m/s (hanging seed 100):
    # no static void line under the sensor carries it (the void's depth is
    # 1.6 +- 4.9 mm) and the track grid's ringing took the verdict on its
    # 15 Hz bound (with the held-out bogies, which turn an acceleration away).
    # (A void beside the sensor, 4.6 mm deep 2 m away, takes half of it since
    # session 44 and the verdict with it, though the sleepers hang under the
    # sensor: the void is held under the sensor here.)
    void = EXTENSIONS["void_zone"]
    monkeypatch.setitem(EXTENSIONS, "void_zone", replace(void, beside_bounds=()))
    record, train, truth = hidden_cause_record("hanging_sleepers", seed=100)
    d = diagnose(fit_record(record, train))
    ring = d.finding("track_grid_resonance")
    assert truth["sleepers_hanging"] == 5 and ring.parameters["frequency_hz"] == pytest.approx(15.0)
    assert d.verdict == "unexplained" and any("stops on its bound" in n for n in ring.notes)
    model = EXTENSIONS["track_grid_resonance"]
    monkeypatch.setitem(EXTENSIONS, "track_grid_resonance", replace(model, inside=()))
    assert verdict(d.findings, d.noise_mm, d.base.rms_mm) == "track_grid_resonance"


def test_a_long_hanging_zone_rings_below_the_track_grids_band(monkeypatch):
    # five sleepers hang 2.2 mm over 3 m at 15 m/s (seed 517 of the hidden
    # hanging-sleeper records): the rail bridging them carries each wheel's
    # unsprung mass on a soft span and rings below 15 Hz. With the void's
    # ringing held at 15 Hz or more, as the track grid's is, a foundation
    # damping explained more and was named; the void's ringing is now also
    # fitted down to 6 Hz (Model.alternative_bounds)
    record, train, truth = hidden_cause_record("hanging_sleepers", seed=517)
    fit = fit_record(record, train)
    d = diagnose(fit, holdout=False)
    void, damping = d.finding("void_zone"), d.finding("foundation_damping")
    assert truth["sleepers_hanging"] == 5 and d.verdict == "void_zone"
    assert void.parameters["frequency_hz"] < 15.0 and void.delta_bic < damping.delta_bic - 100
    model = EXTENSIONS["void_zone"]
    assert d.fits["void_zone"].model.bounds == model.alternative_bounds
    monkeypatch.setitem(EXTENSIONS, "void_zone", replace(model, alternative_bounds=None))
    assert diagnose(fit, holdout=False).verdict == "foundation_damping"


def test_the_voids_ringing_is_fitted_within_and_below_the_track_grids_band_and_the_better_kept():
    # a 0.78 mm void over 3.1 m at 40.5 m/s (void seed 536) has several
    # minima: until session 33 the fit with the ringing free down to 6 Hz
    # ended on that bound from the grid's starts (0.151 mm RMS) and lost the
    # verdict to its nested ringing, while within the track grid's band (15 Hz
    # and more) it left 0.135 mm; the designs' rounding since moves both
    # minima. Both regions are fitted from the grid and the better is kept
    from trackid.diagnose import fit_model

    record, train, truth = hidden_cause_record("void_zone", seed=536)
    d = diagnose(fit_record(record, train), holdout=False)
    model = EXTENSIONS["void_zone"]
    assert d.verdict == "void_zone"
    fits = {k: v for k, v in d.fits.items() if k != "void_zone"}
    each = [fit_model(replace(model, bounds=b, alternative_bounds=None), d.context,
                      base_theta=d.base.theta[:3], fits=fits)
            for b in (model.bounds, model.alternative_bounds)]
    kept = fit_model(model, d.context, base_theta=d.base.theta[:3], fits=fits)
    assert abs(each[0].rms_mm - each[1].rms_mm) > 0.01 * kept.rms_mm      # two minima apart
    assert kept.rms_mm == min(f.rms_mm for f in each)
    assert kept.model.bounds == min(each, key=lambda f: f.rms_mm).model.bounds


def test_a_track_grid_struck_by_a_dipped_joint_is_named_at_its_frequency():
    # the track-grid row's track on a smooth rail but for one dip (0.61 mm
    # over 0.83 m, 0.88 m from the sensor): every wheel strikes it at the
    # same place, and the track grid rings at its own frequency (35.75 Hz),
    # not at the profile's v / wavelength
    d, truth = diagnosed("dipped_joint", 1)
    assert d.verdict == "track_grid_resonance"
    assert d.finding("track_grid_resonance").parameters["frequency_hz"] == pytest.approx(
        truth["frequency_hz"], rel=0.1)


def test_the_series_damping_of_pad_and_ballast_is_the_impedance_at_low_frequency():
    from trackid.dynamics.discrete import series_damping
    kp, cp, kb, cb = 150e6, 60e3, 60e6, 250e3
    w = 2 * np.pi * 0.5          # rad/s, far below the pad's and the ballast's corners
    z = 1.0 / (1.0 / (kp + 1j * w * cp) + 1.0 / (kb + 1j * w * cb))
    assert series_damping(kp, cp, kb, cb) == pytest.approx(z.imag / w, rel=1e-4)
    # a rigid ballast leaves the pad's dashpot, a rigid pad the ballast's
    assert series_damping(kp, cp, 1e15, cb) == pytest.approx(cp, rel=1e-6)
    assert series_damping(1e15, cp, kb, cb) == pytest.approx(cb, rel=1e-6)


def test_damped_ballast_is_named_foundation_damping_at_the_rail_s_damping():
    # the two-layer track with 0.25 MN s/m^2 in the ballast under sleepers
    # 0.62 m apart, in series with damped pads: the rail feels 0.19 MN s/m^2
    d, truth = diagnosed("ballast_damping", 1)
    assert d.verdict == "foundation_damping"
    assert truth["damping_MN_s_per_m2"] < 0.8 * truth["ballast_damping_MN_s_per_m2"]
    assert d.finding("foundation_damping").parameters["damping_MN_s_per_m2"] == pytest.approx(
        truth["damping_MN_s_per_m2"], rel=0.1)


def test_the_ballast_s_damping_is_measured_on_the_smeared_track():
    # ballast seed 1 (0.25 MN s/m^2 under sleepers 0.62 m apart): the table
    # measures the damping's effect on the track with its supports smeared
    # along the rail, with the dashpots and without, where the sleepers'
    # ripple, which the dashpots also damp, is absent from both
    from trackid.diagnose_table import base_rms_mm
    from trackid.hidden import MEASURED_ON, SWITCHED_OFF
    rec, train, truth = hidden_cause_record("ballast_damping", seed=1)
    on, _, on_truth = hidden_cause_record("ballast_damping", seed=1, sizes=MEASURED_ON["ballast_damping"])
    off, _, off_truth = hidden_cause_record("ballast_damping", seed=1, sizes={
        **MEASURED_ON["ballast_damping"], **SWITCHED_OFF["ballast_damping"]})
    assert on_truth == {**truth, "spacing_m": 0.0}
    assert off_truth["ballast_damping_MN_s_per_m2"] == 0.0
    # the pads' dashpot is left: 0.002 of the 0.19 MN s/m^2 the rail feels
    assert 0 < off_truth["damping_MN_s_per_m2"] < 0.1 * truth["damping_MN_s_per_m2"]
    undamped = lambda t: {k: v for k, v in t.items() if "damping" not in k}
    assert undamped(off_truth) == undamped(on_truth)
    base = {name: base_rms_mm(r, train) for name, r in (("record", rec), ("on", on), ("off", off))}
    noise = diagnose(fit_record(rec, train), causes=(), holdout=False).noise_mm
    # the sleepers' ripple (0.26 noise levels) is gone from the pair, the
    # damping's effect (2.2, its threshold 0.4) is not
    assert 0.1 * noise < np.sqrt(base["record"] ** 2 - base["on"] ** 2) < 0.5 * noise
    assert 1.5 * noise < np.sqrt(base["on"] ** 2 - base["off"] ** 2) < 3 * noise


def test_the_refined_starts_include_the_best_of_each_start_of_L():
    from trackid.diagnose.fitting import polished_starts
    # costs of six grid points at three starts of L
    cost, L = [5.0, 1.0, 2.0, 3.0, 0.5, 4.0], [0.7, 2.5, 2.5, 0.7, 2.5, 0.9]
    assert list(polished_starts(cost, L, 4)) == [4, 3, 5, 1]
    assert list(polished_starts(cost, L, 1)) == [4]


def test_a_deep_void_whose_base_fit_runs_off_is_still_named():
    # 2.7 mm under 2.8 m below a Sgns at 20.7 m/s (seed 100 of the table):
    # the base fit's L runs to 2.5 m with -2.4 mm of offset, every start of
    # the void grid there is cheaper than at a track's L, and the void
    # refined from it ends at 0.32 mm RMS (named discrete_supports); refined
    # also from L = 0.7 m it ends at 0.24 mm, 3.09 m long and 3.75 mm deep
    # (39 % too deep at L = 1.34 m: the base's timing holds the passage 0.4 m off).
    # This path is sensitive to rounding: since session 15's evaluation of the
    # packets and the grouped support solve (changes of 1e-14) it ends at
    # 0.261 mm, 3.19 m long and 3.79 mm deep, at L = 1.23 m
    record, train, truth = hidden_cause_record("void_zone", seed=100)
    d = diagnose(fit_record(record, train), causes=("track_grid_resonance", "void_zone"),
                 holdout=False)
    assert d.fits["eq10"].parameters["L_m"] > 2.0
    assert d.verdict == "void_zone" and d.fits["void_zone"].rms_mm < 0.27
    f = d.finding("void_zone")
    assert f.parameters["length_m"] == pytest.approx(truth["length_m"], rel=0.25)
    assert f.parameters["z_void_mm"] == pytest.approx(truth["z_void_mm"], rel=0.5)


def test_a_void_deeper_than_the_generators_range_is_named():
    # 4.9 mm under 2.1 m below a Sgns at 16 m/s (the generator draws 0.5-4 mm):
    # the static line's loads come out at the 1.5-times-nominal bound, and
    # contact states set by them closed every start's gap; the fit went to
    # depth 0 and the verdict was sensor_base_motion. The first pass's states
    # now use the nominal loads where the fit's sit at their bound.
    record, train, truth = hidden_cause_record("void_zone", seed=304,
                                               sizes={"z_void_mm": 4.9, "length_m": 2.1})
    d = diagnose(fit_record(record, train), holdout=False)
    assert d.verdict == "void_zone"
    f = d.finding("void_zone")
    assert f.rms_after_mm < 0.35 * d.base.rms_mm
    assert f.parameters["L_m"] == pytest.approx(truth["L_m"], rel=0.05)
    assert f.parameters["length_m"] == pytest.approx(truth["length_m"], rel=0.2)
    # the heaviest wheels barely close the gap: the fit ends either with the gap
    # closed and its depth measured (session 30, on an AMD EPYC: 4.78 mm, BIC
    # 36 below the open gap) or with it open and the depth known only from
    # below (sessions before); which one moves with the machine's rounding.
    # Either way the depth is the void's
    closed = "z_void_lower_bound_mm" not in f.parameters
    depth = f.parameters["z_void_mm" if closed else "z_void_lower_bound_mm"]
    assert depth == pytest.approx(truth["z_void_mm"], rel=0.1)


def test_a_soft_tracks_background_damping_is_found_in_a_clean_record():
    # L = 1.1 m (the generator draws 0.6-0.9 m): on the softer foundation the
    # clean record's own damping of 0.0085 MN s/m^2 explains 1.1 noise levels
    # (at L 0.6-0.9 m it stays below the threshold): it is named and measured
    record, train, truth = hidden_cause_record("clean", seed=501, sizes={"L_m": 1.1})
    d = diagnose(fit_record(record, train), holdout=False)
    assert d.verdict == "foundation_damping"
    assert d.finding("foundation_damping").parameters["damping_MN_s_per_m2"] == pytest.approx(
        truth["background_damping_MN_s_per_m2"], rel=0.15)


def test_a_slow_train_braking_hard_is_named_speed_change():
    # 1.35 m/s^2 at 15.5 m/s (the generator draws 0.2-1 m/s^2): over the two
    # vehicles' 2.3 s the basins' timing moves by several L, and from a
    # constant speed the fit found -0.12 m/s^2 (verdict sensor_base_motion);
    # it now starts also from trackid fit's own passage
    record, train, truth = hidden_cause_record("speed_change", seed=310,
                                               sizes={"acceleration_m_s2": 1.35})
    d = diagnose(fit_record(record, train), holdout=False)
    assert d.verdict == "speed_change"
    f = d.finding("speed_change")
    assert f.parameters["acceleration_m_s2"] == pytest.approx(1.35, rel=0.02)
    assert f.rms_after_mm < 1.1 * d.noise_mm


def test_sizes_beyond_the_drawn_ranges_change_only_what_they_name():
    drawn = hidden_cause_record("zero_line_step", seed=3)
    given = hidden_cause_record("zero_line_step", seed=3, sizes={"step_mm": -0.2})
    assert given[2]["step_mm"] == -0.2
    assert {k: v for k, v in given[2].items() if k != "step_mm"} == \
        {k: v for k, v in drawn[2].items() if k != "step_mm"}
    # the same noise, quantised to 1 um after the step is added
    jump = given[0].channels["deflection"] - drawn[0].channels["deflection"]
    at = given[0].time >= given[2]["step_time_s"]
    assert np.allclose(jump[at], -0.2e-3 - drawn[2]["step_mm"] * 1e-3, atol=1.01e-6)
    assert np.allclose(jump[~at], 0.0, atol=1e-12)
    with pytest.raises(ValueError, match=r"\['z_void_mm'\] are not parameters of 'clean'"):
        hidden_cause_record("clean", seed=1, sizes={"z_void_mm": 3.0})


def test_the_shapes_beside_the_draws_leave_the_drawn_records_as_they_were():
    # a taper to the zone's own depth and a beam whose feet coincide are the
    # drawn records, to the sample
    void = hidden_cause_record("void_zone", seed=2)
    ground = hidden_cause_record("sensor_base_motion", seed=2)
    for (rec, _, truth), same in ((void, {"z_void_end_mm": void[2]["z_void_mm"]}),
                                  (ground, {"beam_span_m": 0.0})):
        kept = hidden_cause_record(truth["cause"], seed=2, sizes=same)
        assert np.array_equal(kept[0].channels["deflection"], rec.channels["deflection"])
        assert kept[2] == truth
    # a wedge: the same zone, its gap thinning to nothing, the rail held up more
    wedge = hidden_cause_record("void_zone", seed=2, sizes={"z_void_end_mm": 0.0})
    assert wedge[2] == {**void[2], "z_void_end_mm": 0.0}
    assert wedge[0].channels["deflection"].max() < void[0].channels["deflection"].max() - 0.1e-3
    # feet 4 m apart move less under a wheel at the sensor than one foot beside it
    two = hidden_cause_record("sensor_base_motion", seed=2, sizes={"beam_span_m": 4.0})
    assert {k: v for k, v in two[2].items() if k not in ("beam_span_m", "ground_mm_per_100kN")} == \
        {k: v for k, v in ground[2].items() if k != "ground_mm_per_100kN"}
    assert 0.2 * ground[2]["ground_mm_per_100kN"] < two[2]["ground_mm_per_100kN"] < ground[2]["ground_mm_per_100kN"]
    assert two[0].channels["deflection"].max() > ground[0].channels["deflection"].max()


def test_the_base_fit_takes_up_nearly_all_of_a_stiffening():
    # stiffening seed 101 (r 0.55 beyond 0.64 mm under an RBDe560 and its
    # coach): the stiffening moves the record by 5.8 noise levels RMS, yet the
    # base fit's loads and L take up all but 0.13 noise levels of it, under
    # the 0.15 its extension must explain: the table counts such records
    # against the twin without the cause
    from trackid.diagnose_table import base_rms_mm
    from trackid.hidden import SWITCHED_OFF
    rec, train, truth = hidden_cause_record("nonlinear_foundation", seed=101)
    twin, _, twin_truth = hidden_cause_record("nonlinear_foundation", seed=101,
                                              sizes=SWITCHED_OFF["nonlinear_foundation"])
    assert twin_truth == {**truth, "stiffening_ratio": 0.0}
    z, z0 = rec.channels["deflection"], twin.channels["deflection"]
    quiet = rec.time < rec.time[0] + 0.3                 # before the first wheel: the same noise
    assert np.array_equal(z[quiet], z0[quiet])
    d = diagnose(fit_record(rec, train), causes=(), holdout=False)
    passage = np.abs(z0) > 0.02 * np.abs(z0).max()
    hidden = np.sqrt(np.mean((z - z0)[passage] ** 2))
    # the table's twin_base_rms_mm, on the twin already simulated here
    left = np.sqrt(d.base.rms_mm ** 2 - base_rms_mm(twin, train) ** 2)
    assert hidden * 1e3 > 5 * d.noise_mm
    assert 0.05 * d.noise_mm < left < 0.15 * d.noise_mm


# the drift's sinusoid runs through the lead-in
@pytest.mark.parametrize("cause", ["foundation_damping", "nonlinear_foundation", "speed_change",
                                   "zero_line_step", "discrete_supports"])
def test_a_twin_switches_off_its_cause_and_keeps_the_noise(cause):
    from trackid.hidden import SWITCHED_OFF
    rec, _, truth = hidden_cause_record(cause, seed=3)
    twin, _, twin_truth = hidden_cause_record(cause, seed=3, sizes=SWITCHED_OFF[cause])
    assert all(twin_truth[k] == 0.0 != truth[k] for k in SWITCHED_OFF[cause])
    assert twin_truth["train"] == truth["train"] and twin_truth["speed_m_s"] == truth["speed_m_s"]
    n = int(0.2 * SAMPLING_RATE_HZ)          # the lead-in, before any wheel is near
    lead, twin_lead = rec.channels["deflection"][:n], twin.channels["deflection"][:n]
    if rec.time.size == twin.time.size:      # the same noise, to the ADC's step
        assert np.abs(lead - twin_lead).max() <= 1e-6 < np.abs(lead).max()
    else:                                    # the same white noise, the hum's phase another draw
        assert np.std(twin_lead) == pytest.approx(np.std(lead), rel=0.1)


def test_the_twin_of_a_discrete_support_record_smears_its_sleepers():
    # discrete seed 0 (sleepers 0.72 m apart): its twin runs the same train
    # over the same supports per metre, pads' damping included, without the
    # sleepers; the base fit leaves 1.3 noise levels beyond the twin's RMS,
    # less than the 1.5 beyond the noise, which also counts the passage's
    # dynamics and the pads' damping
    from trackid.diagnose_table import base_rms_mm
    from trackid.hidden import SWITCHED_OFF
    rec, train, truth = hidden_cause_record("discrete_supports", seed=0)
    twin, _, twin_truth = hidden_cause_record("discrete_supports", seed=0,
                                              sizes=SWITCHED_OFF["discrete_supports"])
    assert twin_truth == {**truth, "spacing_m": 0.0, "pad_stiffness_MN_per_m": 0.0,
                          "pad_damping_kN_s_per_m": 0.0}
    quiet = rec.time < rec.time[0] + 0.3
    assert np.array_equal(rec.channels["deflection"][quiet], twin.channels["deflection"][quiet])
    d = diagnose(fit_record(rec, train), causes=(), holdout=False)
    # the table's twin_base_rms_mm, on the twin already simulated here
    beyond_twin = np.sqrt(d.base.rms_mm ** 2 - base_rms_mm(twin, train) ** 2)
    beyond_noise = np.sqrt(d.base.rms_mm ** 2 - d.noise_mm ** 2)
    assert 1.0 * d.noise_mm < beyond_twin < 0.9 * beyond_noise


def test_a_longer_train_changes_only_the_train():
    from trackid.hidden import leading_vehicles
    short = hidden_cause_record("clean", seed=101, noise=QUIET)       # an RBDe560's first two
    whole = hidden_cause_record("clean", seed=101, noise=QUIET, sizes={"vehicles": 99})
    assert short[1].n_axles == 8 and whole[1].n_axles == 12
    assert whole[2]["train"] == "RBDe560-3"
    assert {k: v for k, v in whole[2].items() if k != "train"} == \
        {k: v for k, v in short[2].items() if k != "train"}
    # the same passage of the first two vehicles: until the third comes near
    # the sensor the two records are one, then it bends the rail
    z_short, z = short[0].channels["deflection"], whole[0].channels["deflection"]
    half = z_short.size // 2
    assert np.array_equal(z[:half], z_short[:half])
    assert np.abs(z[:z_short.size] - z_short).max() > 0.3e-3
    with pytest.raises(ValueError, match="at least one vehicle"):
        leading_vehicles(short[1], 0)


def test_a_void_fit_that_touches_the_bottom_by_a_hair_gives_a_lower_bound():
    from trackid.diagnose import BASE, EXTENSIONS, context_from_fit, fit_model
    from trackid.diagnose.diagnosis import _void_reach
    from trackid.diagnose.models import BASE_PARAMS
    # seed 24: 3.8 mm under 1.3 m at 40 m/s; one step from 2.3 mm the fit
    # closes the gap at 2.30 mm, 0.2 % below the RMS of the gap left open
    # (until session 15 the full refinement ended there, at 2.27 mm; since the
    # changes of 1e-14 in the evaluation it goes on to open the gap)
    model = EXTENSIONS["void_zone"]
    record, train, truth = hidden_cause_record("void_zone", seed=24)
    ctx = context_from_fit(fit_record(record, train))
    _, shift, speed = fit_model(BASE, ctx).theta[:3]
    ext = fit_model(model, ctx, theta0=[0.777, shift, speed, 2.3, 1.1, 0.055, 26.6, 0.057], max_nfev=1)
    gap = model.design(ctx, dict(zip(BASE_PARAMS + model.params, ext.theta)), ext.loads_kN)[2]
    assert np.any(gap != 0.0)
    closed, deepest = _void_reach(ctx, model, ext)
    assert not closed and ext.parameters["depth_mm"] < deepest < truth["z_void_mm"]
    # a void the wheels close clearly (seed 1, 1.65 mm) keeps its depth
    record, train, truth = hidden_cause_record("void_zone", seed=1)
    ctx = context_from_fit(fit_record(record, train))
    base = fit_model(BASE, ctx)
    ext = fit_model(model, ctx, base_theta=base.theta[:3])
    assert _void_reach(ctx, model, ext)[0]
    assert ext.parameters["depth_mm"] == pytest.approx(truth["z_void_mm"], rel=0.3)


def test_a_ringing_at_the_sleeper_passing_frequency_is_named_discrete_supports():
    # 30 m/s over sleepers 0.6 m apart pass at 50 Hz: a ringing there is the same signal
    sleepers = _finding("discrete_supports", -800.0, 0.5, parameters={"spacing_m": 0.6, "speed_m_s": 30.0})
    ring = _finding("track_grid_resonance", -805.0, 0.5005, parameters={"frequency_hz": 51.0})
    assert verdict([sleepers, ring], 0.01) == "discrete_supports"
    # a BIC clearly lower, but less than 0.4 noise levels explained beyond the sleepers
    assert verdict([sleepers, replace(ring, delta_bic=-900.0)], 0.1) == "discrete_supports"
    # off the sleeper-passing frequency, or explaining clearly more, it is the track grid
    assert verdict([sleepers, replace(ring, parameters={"frequency_hz": 40.0})], 0.01) \
        == "track_grid_resonance"
    assert verdict([sleepers, replace(ring, delta_bic=-900.0)], 0.01) == "track_grid_resonance"
    # a spacing on the bound of its range is no sleeper spacing found
    # where least_squares leaves it too: a hair inside
    lo, hi = EXTENSIONS["discrete_supports"].bounds[0]
    for spacing in (lo, lo + 1e-10 * lo):
        at_bound = {"spacing_m": spacing, "speed_m_s": 51.0 * spacing}
        assert verdict([replace(sleepers, parameters=at_bound), ring], 0.01) == "track_grid_resonance"
    # a spacing a millimetre inside is one found
    inside = {"spacing_m": lo + 0.001, "speed_m_s": 51.0 * (lo + 0.001)}
    assert verdict([replace(sleepers, parameters=inside), ring], 0.01) == "discrete_supports"


def test_a_ripple_fitted_wider_than_sleepers_are_laid_names_no_sleepers():
    # the search reaches beyond the spacings that name sleepers, so that the
    # fit of a spacing of 0.75 m stops where the record puts it
    lo, hi = EXTENSIONS["discrete_supports"].bounds[0]
    named_lo, named_hi = SLEEPER_SPACING_M
    assert lo == named_lo and hi > named_hi >= 0.75 * 1.13
    ring = _finding("track_grid_resonance", -805.0, 0.5, parameters={"frequency_hz": 40.0})
    for spacing, name in [(named_hi - 0.001, "discrete_supports"), (named_hi + 0.001, "track_grid_resonance"),
                          (hi, "track_grid_resonance")]:
        sleepers = _finding("discrete_supports", -900.0, 0.6,
                            parameters={"spacing_m": spacing, "speed_m_s": 30.0})
        assert is_candidate(sleepers, 0.01) == (name == "discrete_supports")
        assert verdict([sleepers, ring], 0.01) == name
    # alone, it names nothing
    assert verdict([sleepers], 0.01) == "none"


def test_sleepers_laid_wide_are_found_inside_the_search_and_a_wider_ripple_is_a_ringing(monkeypatch):
    # sleepers 0.745 m apart at 16.7 m/s (discrete seed 106): the fit reads
    # them 10 % long, beyond the 0.8 m where the search used to stop
    d, truth = diagnosed("discrete_supports", 106)
    sleepers = d.finding("discrete_supports")
    lo, hi = EXTENSIONS["discrete_supports"].bounds[0]
    assert truth["spacing_m"] == pytest.approx(0.745, abs=1e-3) and d.verdict == "discrete_supports"
    assert 0.8 < sleepers.parameters["spacing_m"] < SLEEPER_SPACING_M[1]
    # a ringing at 40 Hz (track-grid seed 232, 31.6 m/s) that the modulation
    # fits at 0.91 m, explaining more than the ringing: no sleepers are laid so wide
    record, train, _ = hidden_cause_record("track_grid_resonance", seed=232)
    d = diagnose(fit_record(record, train))
    sleepers = d.finding("discrete_supports")
    assert SLEEPER_SPACING_M[1] < sleepers.parameters["spacing_m"] < 0.99 * hi
    assert sleepers.explained_mm > d.finding("track_grid_resonance").explained_mm
    assert not is_candidate(sleepers, d.noise_mm)
    assert any("where it names the cause" in n for n in sleepers.notes)
    assert d.verdict == "track_grid_resonance"
    monkeypatch.setitem(EXTENSIONS, "discrete_supports", replace(EXTENSIONS["discrete_supports"], names_within=()))
    assert verdict(d.findings, d.noise_mm, d.base.rms_mm) == "discrete_supports"


def test_how_the_modulation_scales_with_the_loads_names_sleepers_or_track_grid():
    sleepers = _finding("discrete_supports", -800.0, 0.5, parameters={"spacing_m": 0.6, "speed_m_s": 30.0})
    ring = _finding("track_grid_resonance", -805.0, 0.5005, parameters={"frequency_hz": 51.0})
    # a ripple that follows the wheel loads is the sleepers', unless a ringing
    # explains clearly more (track-grid seeds 201 and 400 of the table)
    for scaling, ringing_bic, name in [(-12.0, -805.0, "discrete_supports"),
                                       (-12.0, -900.0, "track_grid_resonance"),
                                       (12.0, -805.0, "track_grid_resonance"),
                                       (12.0, -700.0, "track_grid_resonance"),
                                       # unclear: the sleeper-passing rule decides
                                       (5.0, -805.0, "discrete_supports"),
                                       (-5.0, -900.0, "track_grid_resonance")]:
        found = [replace(sleepers, load_scaling_delta_bic=scaling), replace(ring, delta_bic=ringing_bic)]
        assert verdict(found, 0.01) == name, (scaling, ringing_bic)
    # off the sleeper-passing frequency the scaling is not asked
    found = [replace(sleepers, load_scaling_delta_bic=-50.0), replace(ring, parameters={"frequency_hz": 40.0})]
    assert verdict(found, 0.01) == "track_grid_resonance"


@pytest.mark.parametrize("cause, seed, sign", [("track_grid_resonance", 38, 1.0),
                                               ("discrete_supports", 14, -1.0)])
def test_a_ringing_and_a_ripple_at_one_frequency_are_told_apart_by_the_loads(cause, seed, sign):
    # a locomotive (or power car) and a coach of 0.6-0.7 its wheel loads; the
    # ringing's frequency is the sleeper-passing one of the discrete-support
    # fit. The track grid's ringing, driven by the rail's profile through
    # equal unsprung masses, rings as much under the coach (TG seed 38, named
    # discrete_supports without the scaling test); the sleepers' ripple
    # follows the loads (discrete seed 14)
    d, truth = diagnosed(cause, seed)
    sleepers = d.finding("discrete_supports")
    assert sign * sleepers.load_scaling_delta_bic >= 10.0
    assert d.verdict == cause
    # reported in the JSON (null where not computed) and on the terminal
    found = {f["cause"]: f for f in json.loads(json.dumps(d.to_dict()))["findings"]}
    assert found["discrete_supports"]["load_scaling_delta_bic"] == pytest.approx(
        sleepers.load_scaling_delta_bic)
    assert found["void_zone"]["load_scaling_delta_bic"] is None
    assert f"dBIC {sleepers.load_scaling_delta_bic:.1f}" in format_diagnosis(d)
    if cause == "track_grid_resonance":
        f = d.finding(cause).parameters["frequency_hz"]
        assert f == pytest.approx(truth["frequency_hz"], rel=0.1)
    else:
        assert sleepers.parameters["spacing_m"] == pytest.approx(truth["spacing_m"], rel=0.03)


def test_a_sleeper_ripple_that_a_ringing_fits_as_well_is_named_discrete_supports():
    # 45 m/s over sleepers 0.637 m apart: the track-grid ringing fits the
    # ripple at 76 Hz a little better than the modulated basin, and how it
    # scales with the loads does not decide
    d, truth = diagnosed("discrete_supports", 5)
    ring, sleepers = d.finding("track_grid_resonance"), d.finding("discrete_supports")
    assert ring.explained_mm > sleepers.explained_mm
    assert abs(sleepers.load_scaling_delta_bic) < 10.0
    assert d.verdict == "discrete_supports"
    assert sleepers.parameters["spacing_m"] == pytest.approx(truth["spacing_m"], rel=0.1)


def test_a_track_grid_ringing_is_not_taken_for_a_shallow_void():
    # dev seed 19: a locomotive and a coach at 33 m/s over a track grid at
    # 25 Hz. With the passage's timing held at the static line's, the ringing
    # packets left a mismatch that a 0.5 mm "void" 1.1 m long reshaped better
    # (named void_zone); refitted with the ringing, the timing takes it back
    d, truth = diagnosed("track_grid_resonance", 19)
    ring = d.finding("track_grid_resonance")
    assert d.verdict == "track_grid_resonance"
    assert d.finding("void_zone").beats["track_grid_resonance"] > -10.0
    assert ring.parameters["frequency_hz"] == pytest.approx(truth["frequency_hz"], rel=0.25)
    assert ring.parameters["speed_m_s"] == pytest.approx(truth["speed_m_s"], rel=0.005)


def test_the_table_script_refuses_sizes_that_its_causes_lack(capsys):
    from trackid.diagnose_table import main
    with pytest.raises(SystemExit):
        main(["--causes", "void_zone,clean", "--sizes", "z_void_mm=5", "--cases", "1"])
    assert "z_void_mm not a parameter of clean records" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--causes", "void_zone", "--sizes", "z_void_mm", "--cases", "1"])
    assert "'z_void_mm' is not NAME=VALUE" in capsys.readouterr().err


def test_the_table_logs_every_findings_parameters_wrong_verdicts_too():
    from trackid.diagnose_table import logged_diagnosis
    record, train, _ = hidden_cause_record("speed_change", seed=2)
    d = diagnose(fit_record(record, train), causes=("speed_change", "baseline_drift"), holdout=False)
    # logged as a record hiding a drift: the verdict is wrong, the drift's fit is logged all the same
    log = json.loads(json.dumps(logged_diagnosis(d, "baseline_drift"), default=float))
    assert log["verdict"] == "speed_change"
    for g in d.findings:
        logged = log["findings"][g.cause]
        assert logged["parameters"] == pytest.approx(g.parameters)
        assert logged["se"].keys() == g.se.keys()
    assert log["found"] == pytest.approx(d.finding("baseline_drift").parameters)


def test_the_table_leaves_out_sizes_a_train_cannot_take():
    from trackid.diagnose_table import run_case, summarise
    # braking at 2.5 m/s^2 from 15.6 m/s the train stops inside the passage
    case = run_case("speed_change", 307, "5um", {"acceleration_m_s2": -2.5})
    assert case["verdict"] == "not generated" and "at rest" in case["error"]
    table = summarise([case])
    assert "Not generated (left out): 1 cases" in table and "| speed_change |" not in table


def test_the_table_logs_a_twin_that_the_fit_refuses(monkeypatch):
    # the twin of a whole-train stiffening record (seed 507: Re 460 and coaches
    # at 0.14 of its wheel load) was refused before find_passage's light
    # vehicles, and its RecordError ended the table's run
    from trackid import diagnose_table
    from trackid.record import RecordError

    def refused(*args, **kwargs):
        raise RecordError("<twin>: record does not match the train")
    monkeypatch.setattr(diagnose_table, "twin_base_rms_mm", refused)
    case = diagnose_table.run_case("speed_change", 3, "5um")
    assert case["verdict"] == "speed_change" and "does not match" in case["twin_error"]
    assert "twin_base_rms_mm" not in case and not diagnose_table.below_noise(case)


def test_the_table_counts_each_cause_against_its_own_threshold():
    from trackid.diagnose_table import below_noise, summarise

    def case(cause, verdict, effect, found=None, truth=None, se=None):
        # a base fit whose RMS exceeds the noise (0.01 mm) by ``effect`` noise levels in quadrature
        return {"cause": cause, "noise": "5um", "verdict": verdict, "noise_mm": 0.01,
                "base_rms_mm": 0.01 * np.sqrt(1 + effect ** 2), "found": found or {},
                "truth": truth or {}, "diagnose_s": 1.0, "found_se": se or {}}

    assert not below_noise(case("nonlinear_foundation", "none", 0.3))     # its threshold is 0.15
    assert below_noise(case("foundation_damping", "none", 0.3))           # its threshold is 0.4
    # where the twin without the cause is logged, the effect is measured beyond it
    twinned = dict(case("nonlinear_foundation", "none", 0.3), twin_base_rms_mm=0.01 * np.sqrt(1 + 0.27 ** 2))
    assert below_noise(twinned)                                           # sqrt(0.3^2 - 0.27^2) = 0.13
    cases = [case("nonlinear_foundation", "nonlinear_foundation", 1.0,
                  {"stiffening_ratio": 1.1}, {"stiffening_ratio": 1.0}, {"stiffening_ratio": 0.04}),
             case("nonlinear_foundation", "none", 0.1), case("nonlinear_foundation", "void_zone", 0.5),
             case("clean", "none", 0.0),
             # the drift by its change across the passage, reported with its SE
             # (logs before session 38 have P1 of P1, P2: the change is 2 P1)
             case("baseline_drift", "baseline_drift", 1.0, {"drift_P1_mm": 0.011},
                  {"drift_across_passage_mm": 0.02}, {"drift_P1_mm": 0.0006}),
             case("baseline_drift", "baseline_drift", 1.0, {"drift_across_passage_mm": 0.022},
                  {"drift_across_passage_mm": 0.02}, {"drift_across_passage_mm": 0.0008}),
             # hanging sleepers are to be named void_zone, the gap its depth
             case("hanging_sleepers", "void_zone", 1.0, {"z_void_mm": 1.8}, {"z_void_mm": 2.0},
                  {"z_void_mm": 0.05}),
             case("hanging_sleepers", "discrete_supports", 1.0),
             case("hanging_sleepers", "void_zone", 1.0, {"z_void_mm": 9.0, "z_void_lower_bound_mm": 1.5},
                  {"z_void_mm": 2.0})]
    rows = summarise(cases).splitlines()
    # one of three named, r 10 % off and 2.5 SE, a tie of wrong verdicts named
    # alphabetically, one below 0.15
    assert "| nonlinear_foundation | 5um | 3 | 1/3 (33 %) | 10 % | 0/1 | none | 1 |" in rows
    assert ("nonlinear_foundation at 5um: 1 of the 2 records above the threshold named, "
            "0 of the 1 below." in rows)
    assert "| clean (false discoveries) | 5um | 1 | 1/1 (100 %) | - | - | - | - |" in rows
    # 0.002 mm off: within 2 SE of 0.0012 mm, not of 0.0008 mm
    assert "| baseline_drift | 5um | 2 | 2/2 (100 %) | 10 % | 1/2 | - | 0 |" in rows
    # the void's threshold (0.2) and its lower bound, in the hanging sleepers' own line
    assert ("| hanging_sleepers (void_zone) | 5um | 3 | 2/3 (67 %) | 10 % | 0/1 | discrete_supports | 0 |"
            in rows)
    assert not any("list void_zone" in r for r in rows)
    cases[-2]["findings"] = {"void_zone": {"candidate": True}}
    rows = summarise(cases).splitlines()
    assert ("hanging_sleepers at 5um: 1 of the other verdicts (discrete_supports) list void_zone "
            "among their candidate findings." in rows)
    assert any(r.startswith("hanging_sleepers at 5um: in 1 correct verdicts") for r in rows)


def test_the_table_counts_a_ballast_record_by_the_larger_of_its_two_effects():
    from trackid.diagnose_table import below_noise, larger_effect, summarise

    def ballast(verdict, damping, ripple):
        # noise 0.01 mm; the damping's effect on the smeared pair and the
        # ripple beyond the smeared record, in noise levels
        twin = 0.01 * np.sqrt(1.2)
        reference = np.sqrt(twin ** 2 + (0.01 * damping) ** 2)
        return {"cause": "ballast_damping", "noise": "5um", "verdict": verdict, "noise_mm": 0.01,
                "base_rms_mm": np.sqrt(reference ** 2 + (0.01 * ripple) ** 2),
                "reference_base_rms_mm": reference, "twin_base_rms_mm": twin,
                "found": {"damping_MN_s_per_m2": 0.2}, "truth": {"damping_MN_s_per_m2": 0.2},
                "diagnose_s": 1.0}

    # the damping's threshold is 0.4 noise levels, the sleepers' 0.2
    assert larger_effect(ballast("foundation_damping", 0.9, 0.5)) == "foundation_damping"
    assert larger_effect(ballast("discrete_supports", 0.5, 0.9)) == "discrete_supports"
    assert larger_effect(ballast("discrete_supports", 0.3, 0.25)) == "discrete_supports"
    assert larger_effect(ballast("none", 0.3, 0.1)) == "none"
    # the damping is measured on the pair, not against the record's own base fit
    assert below_noise(ballast("discrete_supports", 0.3, 2.0))
    assert not below_noise(ballast("foundation_damping", 0.5, 0.0))
    assert larger_effect({"cause": "foundation_damping"}) is None
    cases = [ballast("foundation_damping", 0.9, 0.5), ballast("discrete_supports", 0.9, 0.5),
             ballast("discrete_supports", 0.5, 0.9), ballast("none", 0.3, 0.1)]
    assert ("ballast_damping at 5um: 3 of the 4 verdicts name the larger of the record's two effects "
            "above its threshold (discrete_supports 1 of 1, foundation_damping 1 of 2, none 1 of 1)."
            in summarise(cases).splitlines())


def test_a_long_train_picks_its_starts_on_spread_bogies():
    from trackid.diagnose import context_from_fit
    from trackid.diagnose.context import _bogie_index, spread_bogies
    rec, train, _ = hidden_cause_record("clean", seed=300, noise=QUIET, sizes={"vehicles": 5})
    ctx = context_from_fit(fit_record(rec, train))
    loads = np.full(ctx.offsets_m.size, 80.0)
    assert ctx.active.sum() == 20
    assert spread_bogies(ctx, loads, 20) is None
    sub = spread_bogies(ctx, loads, 16)
    bogie = _bogie_index(ctx.offsets_m)
    kept = np.unique(bogie[sub.active])
    # at most 16 axles, whole bogies, the first and the last among them
    assert sub.active.sum() <= 16 and kept[0] == 0 and kept[-1] == bogie.max()
    assert set(np.flatnonzero(sub.active)) == set(np.flatnonzero(np.isin(bogie, kept)))
    per_axle = lambda c: np.bincount(c.nearest, minlength=ctx.offsets_m.size)
    assert np.array_equal(per_axle(sub)[sub.active], per_axle(ctx)[sub.active])
    assert per_axle(sub)[~sub.active].sum() == 0
    # the axles left out enter with the loads given
    assert np.array_equal(sub.known_loads_kN, loads) and ctx.known_loads_kN is None
