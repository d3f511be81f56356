"""Void depth and extent from synchronous sensors with the forward model (trackid.voids).

The records come from the dynamic models (one-beam track of Eq. 1-6, or rail
on discrete sleepers that hang over the void), never from the fitted
equation; the fit runs the one-beam model on a coarser mesh and time step.
"""
import json

import numpy as np
import pytest

from trackid import synth
from trackid.cli import main
from trackid.dynamics import void_zone
from trackid.identify import fit_record
from trackid.trains import Train, load_train
from trackid.voids import fit_void


def _first_vehicle(name):
    full = load_train(name)
    return Train(f"{full.id}-1", f"first vehicle of {full.name}", full.source, full.vehicles[:1])


def _case(name, *, support, void, sensors, speed, seed, L_void=0.75):
    train = _first_vehicle(name)
    F = train.nominal_wheel_loads_N * np.random.default_rng(seed).uniform(0.92, 1.08, train.n_axles)
    rec, truth = synth.voided_zone_record(train, speed_m_s=speed, void=void, sensors=sensors,
                                          wheel_loads_N=F, support=support, L_void_m=L_void,
                                          seed=seed)
    return rec, train, truth


def _load_error(fit, truth):
    got = np.array([a.wheel_load_N for a in fit.axles])
    return float(np.sqrt(np.mean((got / truth["wheel_loads_N"] - 1) ** 2)))


@pytest.mark.parametrize("name, support, void, speed", [
    ("RBDe560", "one-beam", {"start_m": -1.2, "end_m": 1.5, "depth_m": 2.5e-3}, 30.0),
    # model mismatch: three hanging sleepers of a discretely supported rail
    ("Re460_EWIV", "sleepers", {"start_m": -0.9, "end_m": 0.9, "depth_m": 1.2e-3}, 22.0),
])
def test_three_sensors_give_depth_extent_loads_and_reference_stiffness(name, support, void, speed):
    centre, third = 0.5 * (void["start_m"] + void["end_m"]), (void["end_m"] - void["start_m"]) / 3
    rec, train, truth = _case(name, support=support, void=void, speed=speed, seed=7,
                              sensors=[centre - third, centre, centre + third])
    fit = fit_record(rec, train)
    assert fit.loads_from == ("ref",)
    assert _load_error(fit, truth) < 0.02
    ref = next(c for c in fit.channels if c.name == "ref")
    assert ref.summary.stiffness_N_per_m == pytest.approx(truth["stiffness_reference_N_per_m"], rel=0.03)
    v = fit_void(fit, rec, train)
    assert v.channels == ("v0", "v1", "v2")
    assert v.depth_m == pytest.approx(void["depth_m"], abs=0.1e-3)
    assert v.extent_identified, v.extent_reason
    assert abs(v.start_m - void["start_m"]) < 0.5 and abs(v.end_m - void["end_m"]) < 0.5
    # the forward model describes the voided channels far better than the static line
    for c in v.channels:
        assert v.rms_residual_m[c] < 0.25 * v.eq10_rms_residual_m[c]
    doc = v.to_dict()
    assert doc["schema"] == "trackid.void/1" and doc["extent"]["length_m"] == pytest.approx(v.length_m)


def test_one_sensor_gives_the_depth_and_refuses_the_extent():
    void = {"start_m": -0.9, "end_m": 0.9, "depth_m": 2e-3}
    rec, train, truth = _case("RBDe560", support="sleepers", void=void, sensors=[0.0],
                              speed=30.0, seed=3)
    fit = fit_record(rec, train)
    assert fit.loads_from == ("ref",)
    v = fit_void(fit, rec, train)
    assert v.depth_m == pytest.approx(void["depth_m"], abs=0.1e-3)
    assert not v.extent_identified
    assert "one sensor" in v.extent_reason and "three or more sensors" in v.extent_reason
    assert v.to_dict()["extent"] is None


def test_a_record_without_a_void_is_refused_with_its_name(catalogue):
    train = catalogue["RBDe560"]
    rec = synth.elastic_line_record(train, speed_m_s=30.0, noise_m=5e-6, seed=1,
                                    sensors={"a": {"x_m": 0.0, "L_m": 0.7, "z_void_m": 0.0},
                                             "b": {"x_m": -9.0, "L_m": 0.7, "z_void_m": 0.0}})
    fit = fit_record(rec, train)
    with pytest.raises(ValueError, match=r"<synthetic RBDe560>: no channel sees a void"):
        fit_void(fit, rec, train)


def test_void_cells_carry_the_exact_voided_length():
    """A node at the void's edge carries its cell's share: the voided length is exact
    for any position of the ends, and the shares move continuously with them."""
    x = np.arange(-3.0, 3.0001, 0.1)
    h = np.full(x.size, 0.1)
    for end in (1.30, 1.33, 1.37):
        share, gap = void_zone(start_m=-1.22, end_m=end, depth_m=2e-3).cells(x, h)
        assert float(share @ h) == pytest.approx(end + 1.22, abs=1e-12)
        assert set(np.unique(gap[share > 0])) == {2e-3}


def test_cli_void_reproduces_the_papers_case_2_from_the_dynamic_pair(capsys, tmp_path):
    """The example pair (paper's case 2 simulated with the forward model: reference
    zone 153 kN/mm, voided zone 136 kN/mm with 3.06 mm over 2.75 m): the joint fit
    gives the reference loads and stiffness, the void fit a softer voided zone and
    z_void near 3 mm; one voided sensor, so the extent is refused."""
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "data" / "examples" / "domino_two_sensors.csv"
    truth = json.loads(example.with_suffix(".truth.json").read_text())
    assert main(["void", str(example), "--json", "--quiet", "--plot", str(tmp_path / "v.png")]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["schema"] == "trackid.void/1" and doc["loads_from"] == ["ref"]
    loads = np.array([a["wheel_load_kN"] for a in doc["fit"]["axles"]])
    assert np.sqrt(np.mean((loads / truth["wheel_load_kN"] - 1) ** 2)) < 0.02
    ref = next(c for c in doc["fit"]["channels"] if c["name"] == "ref")
    assert ref["summary"]["stiffness_kN_per_mm"] == pytest.approx(153.0, rel=0.03)
    assert doc["z_void_mm"] == pytest.approx(3.06, abs=0.1)
    assert doc["stiffness_kN_per_mm"] == pytest.approx(136.0, rel=0.03)
    assert doc["stiffness_kN_per_mm"] < ref["summary"]["stiffness_kN_per_mm"]
    assert doc["extent"] is None and "one sensor" in doc["extent_reason"]
    assert (tmp_path / "v.png").stat().st_size > 0


def test_three_sensors_give_the_depth_profile_of_a_tapered_void():
    """Hanging sleepers whose gaps grow from 1 mm to 3 mm along the void: the
    linear profile fitted from three sensors finds the taper at both ends."""
    void = {"start_m": -1.5, "end_m": 1.5, "depth_m": 1e-3, "depth_end_m": 3e-3}
    rec, train, truth = _case("RBDe560", support="sleepers", void=void, sensors=[-1.0, 0.0, 1.0],
                              speed=25.0, seed=11)
    v = fit_void(fit_record(rec, train), rec, train)
    assert v.profile == "linear"
    # the sleepers' gaps sample the taper at their seats, 0.3 m inside each end
    assert v.depth_start_m == pytest.approx(1e-3, abs=0.3e-3)
    assert v.depth_end_m == pytest.approx(3e-3, abs=0.3e-3)
    assert v.depth_end_m - v.depth_start_m > 5 * np.hypot(v.depth_start_se_m, v.depth_end_se_m)
    assert v.to_dict()["depth_profile"]["depth_end_mm"] == pytest.approx(v.depth_end_m * 1e3)


@pytest.mark.parametrize("support, void, sensor", [
    ("sleepers", {"start_m": -0.9, "end_m": 0.3, "depth_m": 8e-3}, -0.3),
    ("one-beam", {"start_m": -0.3, "end_m": 0.3, "depth_m": 2.4e-3}, 0.0),
])
def test_a_gap_the_rail_never_closes_gives_a_lower_bound_not_a_depth(support, void, sensor):
    """Two hanging sleepers 8 mm above the ballast, or a 2.4 mm gap under one
    sleeper bay: the rail deflects 1-2 mm and never reaches the ballast, so any
    deeper gap fits the record. The fit must say so and bound the depth from
    below instead of returning a number (for the short void it once returned a
    confident 1.2 mm: the depth at which the rail just touches)."""
    rec, train, truth = _case("RBDe560", support=support, void=void, sensors=[sensor],
                              speed=33.0, seed=5)
    v = fit_void(fit_record(rec, train), rec, train)
    assert not v.depth_identified
    deepest = float(np.max(rec.channels["v0"]))
    assert v.depth_lower_bound_m == pytest.approx(deepest, rel=0.02)
    assert v.depth_lower_bound_m < void["depth_m"]
    doc = v.to_dict()
    assert doc["z_void_mm"] is None and doc["z_void_lower_bound_mm"] == pytest.approx(deepest * 1e3, rel=0.02)
    assert any("at least" in w for w in v.warnings)
