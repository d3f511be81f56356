"""``trackid diagnose`` finds an effect hidden in a simulated record, and none in a clean one.

Each record is simulated with the dynamic models (trackid.hidden), never with
the static line the diagnosis fits, with white noise, mains hum and
quantisation. A handful of cases keeps this fast; the statistics over many
cases are in ``python -m trackid.diagnose_table`` (README).
"""
import argparse
import json

import pytest

from trackid import diagnose_cli
from trackid.diagnose import diagnose
from trackid.hidden import hidden_cause_record
from trackid.identify import fit_record

#: Hidden cause, seed, the parameter compared and its relative tolerance.
CASES = [
    ("speed_change", 1, "acceleration_m_s2", "acceleration_m_s2", 0.05),
    ("baseline_drift", 1, "drift_P1_mm", "drift_across_passage_mm", 0.35),
    ("foundation_damping", 1, "damping_MN_s_per_m2", "damping_MN_s_per_m2", 0.15),
    ("sensor_base_motion", 1, "ground_mm_per_100kN", "ground_mm_per_100kN", 0.5),
    # seed 1 hides a ripple below the noise (verdict none); see the README table
    ("discrete_supports", 0, "spacing_m", "spacing_m", 0.03),
    ("void_zone", 1, "z_void_mm", "z_void_mm", 0.3),
    ("nonlinear_foundation", 2, "stiffening_ratio", "stiffening_ratio", 0.35),
    # the frequency of the track grid under a wheel (trackid.hidden.track_grid_frequency_hz)
    ("track_grid_resonance", 2, "frequency_hz", "frequency_hz", 0.25),
]


def diagnosed(cause, seed):
    record, train, truth = hidden_cause_record(cause, seed=seed)
    return diagnose(fit_record(record, train), holdout=False), truth


@pytest.mark.parametrize("cause, seed, name, truth_name, tol", CASES, ids=[c[0] for c in CASES])
def test_hidden_cause_is_named_and_its_parameter_found(cause, seed, name, truth_name, tol):
    d, truth = diagnosed(cause, seed)
    assert d.verdict == cause, [(f.cause, f.delta_bic, f.explained_mm) for f in d.findings]
    found = d.finding(cause).parameters[name] * (2.0 if name == "drift_P1_mm" else 1.0)
    assert found == pytest.approx(truth[truth_name], rel=tol)


def test_clean_record_has_no_cause():
    d, _ = diagnosed("clean", 1)
    assert d.verdict == "none"
    assert d.base.rms_mm < 1.3 * d.noise_mm


def test_a_finding_beats_the_base_in_rms_bic_and_held_out_bogies():
    record, train, truth = hidden_cause_record("speed_change", seed=2)
    d = diagnose(fit_record(record, train), causes=("speed_change", "baseline_drift"))
    f = d.finding("speed_change")
    assert d.verdict == "speed_change"
    assert f.rms_after_mm < 0.5 * f.rms_before_mm and f.delta_bic < -100
    assert f.holdout_rms_after_mm < f.holdout_rms_before_mm
    assert d.seconds < 20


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
    doc = json.loads(capsys.readouterr().out)
    assert doc["schema"] == "trackid.diagnose/1" and doc["base_model"] == "eq10"
    assert doc["verdict"] == "speed_change"
    keys = {"cause", "parameters", "rms_before_mm", "rms_after_mm", "delta_bic",
            "holdout_rms_before_mm", "holdout_rms_after_mm"}
    assert all(keys <= set(f) for f in doc["findings"])


def _train_toml(train):
    out = [f'id = "{train.id}"', f'name = "{train.name}"', 'source = "test"']
    for v in train.vehicles:
        out += ["[[vehicles]]", f'name = "{v.name}"', f"axles_m = {list(v.axles_m)}",
                f"length_m = {v.length_m}",
                f"nominal_wheel_load_kN = {list(v.nominal_wheel_load_kN)}"]
    return "\n".join(out) + "\n"
