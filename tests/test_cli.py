"""The command line end to end on the bundled examples, and its refusals."""
import json
from pathlib import Path

import numpy as np
import pytest

from trackid import synth
from trackid.cli import main
from trackid.io import read_record, write_record

EXAMPLES = Path(__file__).resolve().parent.parent / "data" / "examples"


@pytest.mark.parametrize("zone", ["reference", "voided"])
def test_fit_examples_end_to_end_writes_valid_json_and_plot(tmp_path, capsys, zone):
    """The examples come from the dynamic model (data/examples/make_examples.py).
    The reference zone is an elastic line and must come out as simulated; over
    the 2.75 m void the rail spans an open gap, which Eq. (10) cannot describe,
    and the fit must say so rather than present its numbers as measurements."""
    record = EXAMPLES / f"domino_{zone}.csv"
    truth = json.loads((EXAMPLES / f"domino_{zone}.truth.json").read_text())
    out, png = tmp_path / "fit.json", tmp_path / "fit.png"
    assert main(["fit", str(record), "--json", str(out), "--plot", str(png)]) == 0
    table = capsys.readouterr().out
    assert "wheel load [kN]" in table and "k_r [kN/mm]" in table
    doc = json.loads(out.read_text())
    # the solver's line says first what the JSON's flag says
    said = "solver   converged in" if doc["solver"]["converged"] else "solver   NOT converged in"
    assert said in table and doc["solver"]["status"] in table
    assert doc["schema"] == "trackid.fit/1" and doc["train"] == "RBDe560"
    assert {"speed_m_s", "acceleration_m_s2", "direction", "axles", "groups", "summary"} <= set(doc)
    assert len(doc["axles"]) == 12 and len(doc["groups"]) == 3
    for key in ("L_m", "L_se_m", "stiffness_kN_per_mm", "z_void_mm", "z_void_se_mm",
                "rms_residual_mm"):
        assert key in doc["groups"][0] and key in doc["summary"]
    # over the void the misfitting basin drags the refined speed by 0.2 %
    assert doc["speed_m_s"] == pytest.approx(truth["speed_m_s"],
                                             rel=2e-3 if zone == "reference" else 5e-3)
    assert png.stat().st_size > 10_000
    zone_truth = truth["channels"]["deflection"]
    misfit = [w for w in doc["warnings"] if "does not describe this record" in w]
    if zone == "reference":
        assert doc["summary"]["stiffness_kN_per_mm"] == pytest.approx(
            zone_truth["stiffness_kN_per_mm"], rel=0.01)
        assert abs(doc["summary"]["z_void_mm"]) < 0.02
        err = np.array([a["wheel_load_kN"] for a in doc["axles"]]) / truth["wheel_load_kN"] - 1
        # at 125 km/h the dynamic basin is not the static line: 1 % RMS, 3 % at worst
        assert np.sqrt(np.mean(err ** 2)) < 0.01 and np.abs(err).max() < 0.03, err
        assert not misfit
    else:
        assert misfit


def test_fit_plot_draws_each_channel_with_its_own_axles(tmp_path, capsys):
    """A joint fit of two sensors draws one figure per sensor; the second's
    axle marks are where the passage puts them at its position (9 m on)."""
    import matplotlib

    matplotlib.use("Agg")
    from trackid.identify import fit_record
    from trackid.plotting import plot_fit
    from trackid.trains import load_train

    png = tmp_path / "fit.png"
    assert main(["fit", str(EXAMPLES / "domino_two_sensors.csv"), "--plot", str(png)]) == 0
    printed = capsys.readouterr().out
    assert not png.exists()
    for name in ("fit-ref.png", "fit-void.png"):
        assert (tmp_path / name).stat().st_size > 10_000 and f"wrote {tmp_path / name}" in printed
    fit = fit_record(read_record(EXAMPLES / "domino_two_sensors.csv"), load_train("RBDe560"))
    marks = {}
    for name in ("ref", "void"):
        ax = plot_fit(fit, channel=name).axes[0]
        marks[name] = np.sort([line.get_xdata()[0] for line in ax.lines[2:]])
        assert f"[{name}]" in ax.get_title()
    assert np.allclose(marks["void"] - marks["ref"], 9.0 / fit.passage.speed_m_s, atol=2e-3)


def test_json_to_stdout(capsys):
    assert main(["fit", str(EXAMPLES / "domino_reference.csv"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["schema"] == "trackid.fit/1"


def test_wrong_train_is_an_error_naming_the_file(capsys):
    assert main(["fit", str(EXAMPLES / "domino_reference.csv"), "--train", "ICE1"]) == 2
    err = capsys.readouterr().err
    assert "domino_reference.csv" in err and "56 axles" in err


def test_train_file_works_like_the_catalogue_entry(tmp_path, capsys):
    from trackid.trains import CATALOGUE_DIR

    own = tmp_path / "my_domino.toml"
    own.write_text((CATALOGUE_DIR / "RBDe560.toml").read_text())
    rec = str(EXAMPLES / "domino_reference.csv")
    assert main(["fit", rec, "--json"]) == 0
    a = json.loads(capsys.readouterr().out)
    assert main(["fit", rec, "--train-file", str(own), "--json"]) == 0
    b = json.loads(capsys.readouterr().out)
    assert a["summary"] == b["summary"] and a["axles"] == b["axles"]


def test_record_without_train_header_needs_train_option(tmp_path, capsys, catalogue):
    rec = synth.elastic_line_record(catalogue["RBDe560"], speed_m_s=30, L_m=0.7, seed=1)
    path = write_record(tmp_path / "r.csv", rec.__class__(**{**rec.__dict__, "metadata": {}}))
    assert main(["fit", str(path)]) == 2
    assert "--train" in capsys.readouterr().err
    assert main(["fit", str(path), "--train", "RBDe560"]) == 0


def test_multichannel_record_with_contradicting_positions(tmp_path, capsys, catalogue):
    """Two channels that saw the train at the same moment but claim to be 9 m
    apart are refused with the reason; --channel still fits one of them."""
    train = catalogue["RBDe560"]
    a = synth.elastic_line_record(train, speed_m_s=30, L_m=0.7, seed=1)
    b = synth.elastic_line_record(train, speed_m_s=30, L_m=0.8, z_void_m=1e-3, seed=2)
    two = a.__class__(**{**a.__dict__, "channels": {"ref": a.channels["deflection"],
                                                     "void": b.channels["deflection"]},
                         "valid": {"ref": a.valid["deflection"], "void": b.valid["deflection"]},
                         "sensor_x_m": {"ref": -9.0, "void": 0.0}})
    path = write_record(tmp_path / "two.csv", two)
    assert main(["fit", str(path)]) == 2
    err = capsys.readouterr().err
    assert "two.csv" in err and "sensor_x_m says" in err
    assert main(["fit", str(path), "--channel", "void_mm", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["channel"] == "void" and "channels" not in doc
    assert doc["summary"]["L_m"] == pytest.approx(0.8, rel=0.01)
    assert doc["summary"]["z_void_mm"] == pytest.approx(1.0, abs=0.02)


def test_clipped_samples_are_kept_out_of_the_fit(tmp_path, catalogue):
    """A sensor whose range ends at 85 % of the deepest basin: the flat tops are
    flagged and masked, and the loads still come out."""
    from trackid.identify import fit_record

    train = catalogue["Re460_EWIV"]
    rec = synth.elastic_line_record(train, speed_m_s=25, L_m=0.7, noise_m=3e-6, seed=4)
    z = rec.channels["deflection"]
    limit = 0.85 * z.max()
    clipped = np.minimum(z, limit)
    path = write_record(tmp_path / "clip.csv", rec.__class__(
        **{**rec.__dict__, "channels": {"deflection": clipped}}))
    back = read_record(path)
    assert any("clip" in n for n in back.notes)
    res = fit_record(back, train)
    at_limit = np.isclose(back.channels["deflection"], limit, atol=2e-9)
    assert at_limit.sum() > 20 and not res.fitted[at_limit].any()
    loads = np.array([a.wheel_load_N for a in res.axles])
    np.testing.assert_allclose(loads, train.nominal_wheel_loads_N, rtol=0.03)


def test_a_gap_near_an_axle_is_fitted_around_and_flagged(tmp_path, catalogue):
    from trackid.identify import fit_record
    from trackid.record import RecordError

    train = catalogue["RBDe560"]
    rec = synth.elastic_line_record(train, speed_m_s=30, L_m=0.7, seed=4)
    z = rec.channels["deflection"].copy()
    t = rec.time
    t_axle = 15.0 / 30.0 + (train.axle_positions_m[5] - train.axle_positions_m[0]) / 30.0
    z[np.abs(t - t_axle) < 0.02] = np.nan           # the basin's bottom, +-0.6 m of travel
    path = write_record(tmp_path / "gap.csv", rec.__class__(
        **{**rec.__dict__, "channels": {"deflection": z}}))
    res = fit_record(read_record(path), train)
    lost = np.array([a.missing_fraction for a in res.axles])
    assert lost[5] > 0.2 and np.all(np.delete(lost, 5) == 0.0)
    [gap] = [w for w in res.warnings if "missing or invalid" in w]
    assert gap.startswith(f"axle 5 at {t_axle:.2f}")
    loads = np.array([a.wheel_load_N for a in res.axles])
    se = np.array([a.wheel_load_se_N for a in res.axles])
    nominal = train.nominal_wheel_loads_N
    np.testing.assert_allclose(np.delete(loads, 5), np.delete(nominal, 5), rtol=0.03)
    # the gappy axle's load from its flanks: honest, and dearer than the others'
    assert abs(loads[5] - nominal[5]) < 3 * se[5]
    assert se[5] > 1.2 * np.median(np.delete(se, 5))
    assert res.to_dict()["axles"][5]["missing_fraction"] == lost[5]
    # no axle left with its basin: nothing to fit
    z_all = rec.channels["deflection"].copy()
    for x_m in train.axle_positions_m:
        z_all[np.abs(t - 0.5 - (x_m - train.axle_positions_m[0]) / 30.0) < 0.03] = np.nan
    path = write_record(tmp_path / "gaps.csv", rec.__class__(
        **{**rec.__dict__, "channels": {"deflection": z_all}}))
    with pytest.raises(RecordError, match=r"gaps.csv.*every axle time"):
        fit_record(read_record(path), train)
    # a short dropout between vehicles is masked and reported, not refused
    z2 = rec.channels["deflection"].copy()
    z2[np.abs(t - 0.25) < 0.01] = np.nan
    path2 = write_record(tmp_path / "dropout.csv", rec.__class__(
        **{**rec.__dict__, "channels": {"deflection": z2}}))
    back = read_record(path2)
    assert any("NaN" in n or "missing" in n for n in back.notes), back.notes
    res = fit_record(back, train)
    assert res.converged and not res.fitted[np.isnan(z2)].any()


def test_isolated_spikes_are_left_out_of_the_fit_and_the_diagnosis(tmp_path, catalogue):
    from trackid.diagnose import context_from_fit
    from trackid.identify import fit_record
    from trackid.passage import isolated_spikes

    train = catalogue["RBDe560"]
    rec = synth.elastic_line_record(train, speed_m_s=30, L_m=0.7, seed=4)
    rng = np.random.default_rng(7)
    z = rec.channels["deflection"].copy()
    at = np.sort(rng.choice(np.arange(10, z.size - 10), 10, replace=False))
    z[at] += rng.choice([-1.0, 1.0], 10) * rng.uniform(0.1e-3, 0.5e-3, 10)   # 20-100 noise levels
    z[at[0] + 1] = z[at[0]]                                                  # one spike two samples long
    path = write_record(tmp_path / "spikes.csv", rec.__class__(
        **{**rec.__dict__, "channels": {"deflection": z}}))
    back = read_record(path)
    res, clean = fit_record(back, train), fit_record(rec, train)
    [note] = [n for n in res.notes if "spike" in n]
    assert note.startswith("deflection: 11 isolated spike(s)")
    assert not res.channels[0].usable[at].any() and res.channels[0].usable.sum() == z.size - 11
    loads = np.array([a.wheel_load_N for a in res.axles])
    np.testing.assert_allclose(loads, [a.wheel_load_N for a in clean.axles], rtol=0.005)
    # the noise the diagnosis measures its findings against is the sensor's, not the spikes'
    assert context_from_fit(res).noise_mm == pytest.approx(context_from_fit(clean).noise_mm, rel=0.05)
    assert back.channels["deflection"][at[3]] == pytest.approx(z[at[3]], abs=1e-9)   # kept as read
    # a coarsely sampled fast passage over a void has cusps, not spikes
    coarse = synth.elastic_line_record(train, speed_m_s=45, L_m=0.6, z_void_m=3e-3, seed=3,
                                       sampling_rate_hz=500.0)
    zc = coarse.channels["deflection"]
    assert not isolated_spikes(zc, np.isfinite(zc)).any()


def test_upward_positive_sensor_is_refused_and_invert_fits_it(tmp_path, capsys, catalogue):
    rec = synth.elastic_line_record(catalogue["RBDe560"], speed_m_s=30, L_m=0.7, seed=1)
    flipped = rec.__class__(**{**rec.__dict__, "channels": {"deflection": -rec.channels["deflection"]}})
    path = write_record(tmp_path / "up.csv", flipped)
    assert main(["fit", str(path)]) == 2
    err = capsys.readouterr().err
    assert "up.csv" in err and "upward" in err and "--invert" in err
    assert main(["fit", str(path), "--invert", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["summary"]["L_m"] == pytest.approx(0.7, rel=0.01)
    assert any("inverted" in n for n in doc["notes"])
