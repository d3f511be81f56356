"""Hidden-parameter recovery for the Eq. (10) fit, and its refusals and warnings."""
import numpy as np
import pytest

from trackid import synth
from trackid.identify import fit_record
from trackid.params import EI_UIC60
from trackid.record import RecordError

from conftest import perturbed_loads

# (train, speed [m/s], acceleration [m/s2], direction, L [m], z_void [mm], seed)
CASES = [
    ("RBDe560", 34.7, 0.0, "forward", 0.69, 0.0, 1),
    ("ICE1", 30.6, 0.0, "forward", 0.72, 0.05, 2),
    ("Re460_EWIV", 10.0, 0.0, "reverse", 0.70, 2.0, 3),
    ("Sgns_freight", 20.0, -0.4, "forward", 0.80, 1.0, 4),
    ("RBDe560", 60.0, 0.0, "reverse", 0.65, 0.5, 5),
    ("Re460_EWIV", 45.0, 0.25, "forward", 0.76, 3.0, 6),
]


def _fit_case(catalogue, name, v, a, direction, L, zv_mm, seed, noise_m=5e-6, **kw):
    train = catalogue[name]
    rng = np.random.default_rng(100 + seed)
    F = perturbed_loads(train, rng)
    rec = synth.elastic_line_record(train, speed_m_s=v, acceleration_m_s2=a, L_m=L,
                                    wheel_loads_N=F, z_void_m=zv_mm * 1e-3, direction=direction,
                                    noise_m=noise_m, seed=seed)
    return fit_record(rec, train, **kw), F


@pytest.fixture(scope="module")
def recovered(catalogue):
    return {case: _fit_case(catalogue, *case) for case in CASES}


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c[0]}-{c[1]}m/s-{c[3]}")
def test_recovers_hidden_parameters_at_5um(recovered, case):
    name, v, a, direction, L, zv_mm, seed = case
    res, F = recovered[case]
    assert res.converged
    assert res.passage.direction == direction
    assert res.passage.speed_m_s == pytest.approx(v, rel=1e-3)
    assert res.passage.acceleration_m_s2 == pytest.approx(a, abs=0.02)
    fitted = np.array([x.wheel_load_N for x in res.axles])
    rms = np.sqrt(np.mean((fitted / F - 1) ** 2))
    # one case at 60 m/s sees ~120 samples per axle: its statistical limit
    # (from the standard errors) is 0.75 %, so a single seed may exceed 1 %
    assert rms < 0.015, f"wheel loads RMS error {100 * rms:.2f} %"
    for g in res.groups:
        assert g.L_m == pytest.approx(L, rel=0.01)
        assert g.z_void_m * 1e3 == pytest.approx(zv_mm, abs=0.02)
    assert res.summary.L_m == pytest.approx(L, rel=0.01)
    # the standard errors are honest: the truth lies within 3 se for nearly all axles
    se = np.array([x.wheel_load_se_N for x in res.axles])
    assert np.mean(np.abs(fitted - F) < 3 * se) > 0.9


def test_wheel_loads_within_1_percent_rms_over_all_cases(recovered):
    err = np.concatenate([np.array([x.wheel_load_N for x in res.axles]) / F - 1
                          for res, F in recovered.values()])
    assert np.sqrt(np.mean(err ** 2)) < 0.01


def test_error_grows_smoothly_with_noise(catalogue):
    """RMS load and L errors over seeds scale with the noise and never break."""
    levels = [2e-6, 5e-6, 10e-6, 20e-6]
    load_err, L_err = [], []
    for noise in levels:
        e_F, e_L = [], []
        for seed in range(3):
            res, F = _fit_case(catalogue, "Re460_EWIV", 30.0, 0.0, "forward", 0.72, 1.0,
                               seed, noise_m=noise)
            assert res.converged
            fitted = np.array([x.wheel_load_N for x in res.axles])
            e_F.append(np.sqrt(np.mean((fitted / F - 1) ** 2)))
            e_L.append(np.sqrt(np.mean([(g.L_m / 0.72 - 1) ** 2 for g in res.groups])))
        load_err.append(np.sqrt(np.mean(np.square(e_F))))
        L_err.append(np.sqrt(np.mean(np.square(e_L))))
    load_err, L_err = np.array(load_err), np.array(L_err)
    assert np.all(np.diff(load_err) > 0), load_err
    per_um = load_err / (np.array(levels) * 1e6)
    assert per_um.max() / per_um.min() < 2.0, per_um      # linear in the noise
    assert load_err[-1] < 0.05 and L_err[-1] < 0.03


def test_paper_magnitudes_come_out_where_the_paper_puts_them(catalogue):
    """seeds/000 Section 4, case 2: 153 kN/mm and small settlement in the reference
    zone, 136 kN/mm and z_void 3.06 mm in the voided zone; car axle loads 95-134 kN
    (wheel loads half of that), locomotive axle loads 204/215 kN."""
    train = catalogue["Re460_EWIV"]
    rng = np.random.default_rng(7)
    wheel = np.r_[[102.0, 102.0, 107.5, 107.5], rng.uniform(47.5, 67.0, train.n_axles - 4)] * 1e3
    for k_kN_mm, zv_mm in ((153.0, 0.08), (136.0, 3.06)):
        L = (8 * EI_UIC60 / (k_kN_mm * 1e6)) ** (1 / 3)
        rec = synth.elastic_line_record(train, speed_m_s=125 / 3.6, L_m=L, wheel_loads_N=wheel,
                                        z_void_m=zv_mm * 1e-3, noise_m=10e-6, hum_m=3e-6,
                                        quantum_m=1e-6, seed=11)
        res = fit_record(rec, train)
        assert res.summary.stiffness_N_per_m * 1e-6 == pytest.approx(k_kN_mm, rel=0.02)
        assert res.summary.z_void_m * 1e3 == pytest.approx(zv_mm, abs=0.03)
        loco = [2e-3 * a.wheel_load_N for a in res.axles[:4]]   # axle loads [kN]
        np.testing.assert_allclose(loco, [204, 204, 215, 215], rtol=0.02)


def test_speed_override_and_groupings(catalogue):
    train = catalogue["RBDe560"]
    rec = synth.elastic_line_record(train, speed_m_s=25.0, L_m=0.7, noise_m=5e-6, seed=3)
    res = fit_record(rec, train, speed_m_s=25.0, grouping="bogie")
    assert res.passage.speed_source == "given" and res.passage.speed_m_s == 25.0
    assert len(res.groups) == 6 and all(len(g.axles) == 2 for g in res.groups)
    res = fit_record(rec, train, grouping="train")
    assert len(res.groups) == 1 and res.groups[0].L_m == pytest.approx(0.7, rel=0.01)


def test_wrong_train_is_refused_with_what_was_detected(catalogue):
    rec = synth.elastic_line_record(catalogue["RBDe560"], speed_m_s=30.0, L_m=0.7, seed=1)
    with pytest.raises(RecordError) as err:
        fit_record(rec, catalogue["ICE1"])
    msg = str(err.value)
    assert "synthetic RBDe560" in msg and "12 axle peaks" in msg and "56 axles" in msg


def test_record_without_train_is_refused(catalogue):
    rec = synth.elastic_line_record(catalogue["RBDe560"], speed_m_s=30.0, L_m=0.7, seed=1,
                                    wheel_loads_N=np.zeros(12), noise_m=5e-6)
    with pytest.raises(RecordError, match="no axle found"):
        fit_record(rec, catalogue["RBDe560"])


def test_narrow_windows_warn_that_void_and_L_are_not_identifiable(catalogue):
    """With windows of +-0.4 L only the tops of the basins are seen: a constant
    offset and the basin curvature trade off, and the fit must say so."""
    train = catalogue["RBDe560"]
    rec = synth.elastic_line_record(train, speed_m_s=30.0, L_m=0.7, z_void_m=2e-3,
                                    noise_m=20e-6, seed=2)
    res = fit_record(rec, train, window=0.4)
    assert any("z_void" in w and ("not identifiable" in w or "not separately" in w)
               for w in res.warnings), res.warnings
    ok = fit_record(rec, train)
    assert not any("z_void" in w for w in ok.warnings), ok.warnings


def test_merged_bogie_peaks_over_soft_track(catalogue):
    """Y25 bogies (1.8 m) on soft track (L = 1.1 m) give one peak per bogie: the
    passage is matched on the bogie centres and the axles placed by the
    geometry, and the fit still separates the two loads of each bogie."""
    train = catalogue["Sgns_freight"]
    F = perturbed_loads(train, np.random.default_rng(8))
    rec = synth.elastic_line_record(train, speed_m_s=20.0, L_m=1.1, wheel_loads_N=F,
                                    z_void_m=1e-3, noise_m=5e-6, seed=8)
    res = fit_record(rec, train)
    assert res.passage.matched_as == "bogies"
    assert res.to_dict()["pattern_match"]["matched_as"] == "bogies"
    loads = np.array([a.wheel_load_N for a in res.axles])
    assert np.sqrt(np.mean((loads / F - 1) ** 2)) < 0.01
    assert res.summary.L_m == pytest.approx(1.1, rel=0.01)
    assert res.summary.z_void_m == pytest.approx(1e-3, abs=0.02e-3)


def test_a_solver_that_steps_into_nan_reports_the_start_unconverged():
    """A dynamic 1.6 mm void under a freight wagon (hidden-cause seed 50) once led
    the SQP into NaN and the fit crashed in the standard errors; it must return
    the linear start marked unconverged, with the warning."""
    from trackid.hidden import hidden_cause_record

    rec, train, _ = hidden_cause_record("void_zone", seed=50, noise="5um")
    fit = fit_record(rec, train)
    assert np.isfinite(fit.summary.L_m) and all(np.isfinite(a.wheel_load_N) for a in fit.axles)
    if not fit.converged:
        assert any("did not converge" in w for w in fit.warnings)


def test_a_zero_line_that_moves_across_the_train_is_warned_about():
    # a knock on the reference beam while the train passes: the fit subtracts
    # one zero line, so the axles after the jump sit on a shifted one
    from trackid.hidden import hidden_cause_record

    record, train, truth = hidden_cause_record("zero_line_step", seed=2)
    [w] = [w for w in fit_record(record, train).warnings if "zero line after the train" in w]
    change, se = (float(v) for v in w.split("by ")[1].split(" mm")[0].split(" +- "))
    assert abs(change - truth["step_mm"]) < max(3 * se, 0.001)
    clean, train, _ = hidden_cause_record("clean", seed=2)
    assert not any("zero line after the train" in w for w in fit_record(clean, train).warnings)


def test_a_value_a_hair_inside_its_bound_is_on_it():
    from trackid.identify import on_bound
    assert on_bound(0.7999999999, 0.45, 0.8) and on_bound(0.45 + 1e-10, 0.45, 0.8)
    assert not on_bound(0.799, 0.45, 0.8)
    # at least 1e-6 in the value's unit about a bound of zero, relative beyond 1
    assert on_bound(5e-7, 0.0, 15.0) and not on_bound(5e-6, 0.0, 15.0)
    assert on_bound(40.0 - 2e-5, 40.0) and not on_bound(40.0 - 1e-4, 40.0)


def test_a_variable_held_by_its_bound_does_not_stop_the_convergence_check():
    from trackid.identify import step_within_errors
    lo, hi = np.array([0.0, 0.25, -2.0]), np.array([500.0, 4.0, 40.0])
    se = np.array([0.1, 1e-3, 0.01])
    # the void depth pressed on its lower bound keeps a large step: ignored
    x = np.array([95.0, 0.8, -2.0])
    assert step_within_errors(x, np.array([1e-5, 1e-7, 5.0]), se, lo, hi)
    # 1e-3 mm inside it, the same step is a fit that has not converged
    x[2] = -2.0 + 1e-3
    assert not step_within_errors(x, np.array([1e-5, 1e-7, 5.0]), se, lo, hi)
    # an inner variable whose step exceeds a thousandth of its error
    assert not step_within_errors(np.array([95.0, 0.8, 1.0]), np.array([1e-3, 0.0, 0.0]), se, lo, hi)


def test_a_known_direction_puts_a_symmetric_train_s_loads_on_their_wagons(catalogue):
    # six identical Sgns wagons, loaded unequally, running reverse: the axle
    # pattern is the same either way round, the fit reports "forward" and its
    # loads belong to the wagons in the other order; --direction settles it
    train = catalogue["Sgns_freight"]
    loads = train.nominal_wheel_loads_N * np.array([1.0, 0.3, 1.0, 0.8, 0.3, 0.6])[train.axle_vehicle]
    rec = synth.elastic_line_record(train, speed_m_s=20.0, L_m=0.75, wheel_loads_N=loads,
                                    direction="reverse", seed=1)

    def worst_load_error(direction):
        fit = fit_record(rec, train, direction=direction)
        est = np.array([a["wheel_load_kN"] for a in fit.to_dict()["axles"]]) * 1e3
        return fit, np.abs(est / loads - 1).max()

    found, error = worst_load_error(None)
    assert found.passage.direction == "forward" and found.passage.ambiguous_direction
    assert error > 0.5
    given, error = worst_load_error("reverse")
    assert given.passage.direction == "reverse" and not given.passage.ambiguous_direction
    assert error < 0.01
    # a symmetric train's pattern does not contradict the direction given
    assert not [w for w in given.warnings if "direction" in w]


@pytest.mark.parametrize("name, fitted", [("RBDe560", True), ("Re460_EWIV", False)])
def test_a_direction_the_peaks_contradict_is_warned_of_or_refused(catalogue, name, fitted):
    # forward records given reverse: the RBDe 560's pattern matches both ways
    # (worse reverse) and is fitted as given, with a warning; the Re 460 does
    # not fit the record reverse, and the refusal says which way it does
    train = catalogue[name]
    rec = synth.elastic_line_record(train, speed_m_s=25.0, L_m=0.75, seed=1)
    assert not [w for w in fit_record(rec, train, direction="forward").warnings
                if "direction" in w]
    if fitted:
        fit = fit_record(rec, train, direction="reverse")
        assert fit.passage.direction == "reverse"
        assert any("running forward (12 of 12 axles" in w and "check the direction" in w
                   for w in fit.warnings)
    else:
        with pytest.raises(RecordError, match=r"running forward the peaks match \(20 of 20 axles"
                                              r".*check the direction given \(reverse\)"):
            fit_record(rec, train, direction="reverse")


def test_a_record_a_conditioner_low_passed_is_described_within_its_noise():
    # the sample-to-sample differences of a record filtered at 100 Hz hold a
    # fifth of its noise: measured against them, the bundled reference record
    # was "7 times the noise" off the elastic line
    from dataclasses import replace
    from pathlib import Path

    from scipy import signal

    from trackid.io import read_record
    from trackid.trains import load_train

    record = read_record(Path(__file__).resolve().parents[1] / "data" / "examples" / "domino_reference.csv")
    train = load_train(record.metadata["train"])
    b, a = signal.butter(2, 100.0, fs=record.sampling_rate_hz)
    name = record.channel_names[0]
    filtered = replace(record, channels={name: signal.lfilter(b, a, record.channels[name])})
    for rec in (record, filtered):
        fit = fit_record(rec, train)
        assert fit.channel_fit().describes_record, fit.warnings
        assert not any("does not describe this record" in w for w in fit.warnings)
