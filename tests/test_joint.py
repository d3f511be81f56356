"""Joint identification from several synchronous sensors (shared loads)."""
import numpy as np
import pytest

from trackid import synth
from trackid.identify import fit_record
from trackid.record import RecordError

from conftest import perturbed_loads


def _pair(train, seed, *, L_void=0.78, zv=2e-3, noise=5e-6):
    F = perturbed_loads(train, np.random.default_rng(seed))
    rec = synth.elastic_line_record(
        train, speed_m_s=32.0, wheel_loads_N=F, noise_m=noise, seed=seed,
        sensors={"void": {"x_m": 0.0, "L_m": L_void, "z_void_m": zv},
                 "ref": {"x_m": -9.0, "L_m": 0.69, "z_void_m": 0.0}})
    return rec, F


@pytest.mark.parametrize("name", ["RBDe560", "Re460_EWIV"])
def test_joint_fit_recovers_shared_loads_and_each_zone(catalogue, name):
    train = catalogue[name]
    rec, F = _pair(train, 3)
    res = fit_record(rec, train)
    assert [c.name for c in res.channels] == ["void", "ref"]
    loads = np.array([a.wheel_load_N for a in res.axles])
    assert np.sqrt(np.mean((loads / F - 1) ** 2)) < 0.01
    void, ref = res.channels
    for g in void.groups:
        assert g.L_m == pytest.approx(0.78, rel=0.01)
        assert g.z_void_m == pytest.approx(2e-3, abs=0.02e-3)
    for g in ref.groups:
        assert g.L_m == pytest.approx(0.69, rel=0.01)
        assert abs(g.z_void_m) < 0.02e-3
    doc = res.to_dict()
    assert [c["name"] for c in doc["channels"]] == ["void", "ref"]
    assert doc["channels"][1]["sensor_x_m"] == -9.0


def test_shared_loads_sharpen_each_channels_L_and_z_void(catalogue):
    """The standard errors of L and z_void of the voided channel, fitted jointly,
    against the same channel fitted alone: sharing the loads with the reference
    channel must shrink them. On elastic-line data the channels are well
    conditioned already: measured ratios 0.90 (L) and 0.98 (z_void)."""
    train = catalogue["RBDe560"]
    rec, _ = _pair(train, 4, noise=20e-6)
    res = fit_record(rec, train)
    void = res.channels[0]
    ratio_L = np.mean([g.L_se_m / g.alone.L_se_m for g in void.groups])
    ratio_z = np.mean([g.z_void_se_m / g.alone.z_void_se_m for g in void.groups])
    assert ratio_L < 0.95 and ratio_z < 1.0, (ratio_L, ratio_z)


def test_load_prior_sharpens_a_single_channel(catalogue):
    train = catalogue["RBDe560"]
    rec = synth.elastic_line_record(train, speed_m_s=32.0, L_m=0.78, z_void_m=2e-3,
                                    noise_m=20e-6, seed=5)
    free = fit_record(rec, train)
    tight = fit_record(rec, train, prior_load_sd_N=1e3)
    # measured: 0.72 of the free fit's standard error with a 1 kN prior
    assert np.mean([g.L_se_m for g in tight.groups]) < 0.8 * np.mean(
        [g.L_se_m for g in free.groups])
    assert any("regularised" in n for n in tight.notes)
    assert tight.summary.L_m == pytest.approx(0.78, rel=0.01)


def test_channel_without_position_is_refused(catalogue):
    train = catalogue["RBDe560"]
    rec, _ = _pair(train, 6)
    bad = rec.__class__(**{**rec.__dict__, "sensor_x_m": {"void": 0.0}})
    with pytest.raises(RecordError, match=r"ref.*no sensor position"):
        fit_record(bad, train)


def test_dynamic_two_sensor_example_takes_loads_from_the_sound_track(catalogue):
    """data/examples/domino_two_sensors.csv comes from the dynamic one-beam model
    (reference zone 153 kN/mm, voided zone with a 3.06 mm void over 2.75 m, 9 m
    apart). The voided channel is not an elastic line; fitted jointly with equal
    standing it pulls the shared loads off by 3 % RMS. The joint fit must take
    the loads from the reference channel: loads within 2 % RMS, reference
    stiffness within 3 %, and the voided channel flagged, not hidden."""
    import json
    from pathlib import Path

    from trackid.io import read_record

    ex = Path(__file__).resolve().parent.parent / "data" / "examples"
    truth = json.loads((ex / "domino_two_sensors.truth.json").read_text())
    res = fit_record(read_record(ex / "domino_two_sensors.csv"), catalogue["RBDe560"])
    loads = np.array([a.wheel_load_N for a in res.axles]) * 1e-3
    assert np.sqrt(np.mean((loads / truth["wheel_load_kN"] - 1) ** 2)) < 0.02
    ref = next(c for c in res.channels if c.name == "ref")
    assert ref.summary.stiffness_N_per_m * 1e-6 == pytest.approx(
        truth["channels"]["ref"]["stiffness_kN_per_mm"], rel=0.03)
    assert any(n.startswith("loads and passage from channel(s) ref") for n in res.notes)
    assert any(w.startswith("channel void: the elastic line") for w in res.warnings)


def test_loads_come_from_the_channel_whose_loads_are_plausible():
    """Over two hanging sleepers Eq. (10) fits each voided channel alone with the
    right L and loads two to three times too large, as closely as the reference
    channel: the residual cannot tell them apart, the loads can."""
    from trackid.trains import Train, load_train

    full = load_train("RBDe560")
    train = Train("RBDe560-1", "first vehicle", full.source, full.vehicles[:1])
    F = train.nominal_wheel_loads_N * np.random.default_rng(2).uniform(0.92, 1.08, train.n_axles)
    rec, truth = synth.voided_zone_record(
        train, speed_m_s=33.0, wheel_loads_N=F, support="sleepers", seed=2,
        void={"start_m": -0.9, "end_m": 0.3, "depth_m": 2.4e-3}, sensors=[-0.7, -0.3, 0.1])
    alone = fit_record(rec, train, channel="v1")
    assert np.median([a.wheel_load_N for a in alone.axles] / F) > 1.5     # the trap
    joint = fit_record(rec, train)
    assert joint.loads_from == ("ref",)
    loads = np.array([a.wheel_load_N for a in joint.axles])
    assert np.sqrt(np.mean((loads / F - 1) ** 2)) < 0.02


def test_a_single_channel_over_hanging_sleepers_warns_that_its_loads_are_not_loads():
    """Eq. (10) fits one sensor over two hanging sleepers with loads about 2.5 times
    too large and a residual only a few times the noise: the fit must not return
    that silently."""
    from trackid.trains import Train, load_train

    full = load_train("RBDe560")
    train = Train("RBDe560-1", "first vehicle", full.source, full.vehicles[:1])
    rec, _ = synth.voided_zone_record(
        train, speed_m_s=33.0, support="sleepers", seed=2, sensors=[-0.3],
        void={"start_m": -0.9, "end_m": 0.3, "depth_m": 2.4e-3})
    alone = fit_record(rec, train, channel="v0")
    assert any("times the catalogue's nominal loads" in w and "reference-zone channel" in w
               for w in alone.warnings), alone.warnings
    assert not any("nominal loads" in w for w in fit_record(rec, train, channel="ref").warnings)
