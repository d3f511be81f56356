"""Axle detection, pattern matching and the joint passage of several sensors."""
import re

import numpy as np
import pytest

from trackid import passage as P
from trackid import synth
from trackid.record import RecordError


def _peaks(rec, name="deflection"):
    return P.detect_axle_peaks(rec.time, rec.channels[name])


def _match(rec, train, name="deflection", **kw):
    return P.match_axle_pattern(_peaks(rec, name), train.axle_positions_m,
                                record_span_s=(rec.time[0], rec.time[-1]), **kw)


def test_noise_level_is_robust_to_the_basins():
    rng = np.random.default_rng(0)
    t = np.arange(0, 2, 1 / 2400)
    z = 1e-3 * np.exp(-((t - 1) / 0.05) ** 2) + 7e-6 * rng.standard_normal(t.size)
    assert P.noise_level(z) == pytest.approx(7e-6, rel=0.1)


def test_pattern_survives_a_missing_and_a_spurious_peak(catalogue):
    train = catalogue["Re460_EWIV"]
    rec = synth.elastic_line_record(train, speed_m_s=33.0, L_m=0.7, seed=3)
    pk = _peaks(rec)
    assert len(pk.time_s) == train.n_axles
    keep = np.ones(len(pk.time_s), bool)
    keep[7] = False                       # one axle's peak lost
    times = np.sort(np.r_[pk.time_s[keep], 1.234567])   # and a spurious one
    damaged = P.AxlePeaks(times, np.ones(times.size), np.ones(times.size), pk.noise_m)
    p = P.match_axle_pattern(damaged, train.axle_positions_m,
                             record_span_s=(rec.time[0], rec.time[-1]))
    assert p.speed_m_s == pytest.approx(33.0, rel=2e-3)
    assert p.n_matched == train.n_axles - 1 and np.isnan(p.peak_time_s[7])


def test_given_speed_finds_the_time_origin(catalogue):
    train = catalogue["Sgns_freight"]
    rec = synth.elastic_line_record(train, speed_m_s=18.0, L_m=0.75, seed=2)
    p = _match(rec, train, speed_m_s=18.0)
    assert p.speed_source == "given" and p.acceleration_m_s2 == 0.0
    assert p.t_ref_s == pytest.approx(15.0 / 18.0, abs=2e-3)


def test_train_not_entirely_in_the_record_is_refused(catalogue):
    train = catalogue["RBDe560"]
    rec = synth.elastic_line_record(train, speed_m_s=30.0, L_m=0.7, seed=2)
    cut = rec.time < 1.6
    short = rec.__class__(**{**rec.__dict__, "time": rec.time[cut],
                             "channels": {"deflection": rec.channels["deflection"][cut]}})
    with pytest.raises(RecordError, match="not entirely in the record|does not match"):
        _match(short, train)


def _two_sensor_record(train, x_ref=-9.0, **kw):
    return synth.elastic_line_record(
        train, speed_m_s=34.0, acceleration_m_s2=-0.3, seed=5,
        sensors={"void": {"x_m": 0.0, "L_m": 0.78, "z_void_m": 2e-3},
                 "ref": {"x_m": x_ref, "L_m": 0.69}}, **kw)


def test_joint_passage_of_two_sensors(catalogue):
    train = catalogue["RBDe560"]
    rec = _two_sensor_record(train)
    per = {c: _match(rec, train, c) for c in ("void", "ref")}
    joint, consistency, untimed = P.combine_passages(per, rec.sensor_x_m)
    assert untimed == []
    assert joint.speed_m_s == pytest.approx(34.0, rel=1e-3)
    assert joint.acceleration_m_s2 == pytest.approx(-0.3, abs=0.03)
    # the reference sensor, 9 m upstream, sees the first axle 9 m earlier
    assert (per["void"].t_ref_s - per["ref"].t_ref_s) * 34.0 == pytest.approx(9.0, abs=0.1)
    assert max(consistency.values()) < 0.05


def test_joint_passage_refuses_a_wrong_sensor_position(catalogue):
    train = catalogue["RBDe560"]
    rec = _two_sensor_record(train)
    per = {c: _match(rec, train, c) for c in ("void", "ref")}
    with pytest.raises(RecordError, match=r"channel 'ref'.*at -9.0\d m.*sensor_x_m says -5.00 m"):
        P.combine_passages(per, {"void": 0.0, "ref": -5.0}, source="two.csv")
    with pytest.raises(RecordError, match="no sensor position"):
        P.combine_passages(per, {"void": 0.0})


def test_a_ringing_voided_span_does_not_hide_the_train():
    # 2-4 mm voids over 2-4 m ring at 20-40 Hz with peaks as tall as the axles'
    # and as frequent as a bogie's axles: the bogie centres are matched on a
    # record smoothed over 0.05 s (this record was refused before)
    from trackid.hidden import hidden_cause_record
    from trackid.identify import fit_record

    record, train, truth = hidden_cause_record("void_zone", seed=32)
    fit = fit_record(record, train)
    assert fit.passage.speed_m_s == pytest.approx(truth["speed_m_s"], rel=0.01)


def test_merged_peaks_pushed_off_their_bogies_do_not_set_a_wrong_speed():
    # a Sgns wagon at full load and one at 0.3 of it (the stiffening row's
    # seed 100 with the stiffening off, 15 um): each bogie's merged peak sits
    # at its heavier side, up to 1.5 m off its centre. At the lightest
    # smoothing three of the four peaks matched the centres at 22.5 m/s,
    # leaving the tallest peak out and the lines explaining 62 % of the
    # variance near it; the fit placed the train at 19.8 m/s and +1.9 m/s^2.
    # Now the 0.05 s smoothing matches all four, refined to 20.64 m/s
    from trackid.hidden import SWITCHED_OFF, hidden_cause_record

    record, train, truth = hidden_cause_record("nonlinear_foundation", seed=100, noise="15um",
                                               sizes=SWITCHED_OFF["nonlinear_foundation"])
    t, z = record.time, record.channels["deflection"]
    centres, _ = P.merged_bogies(train.axle_positions_m)
    peaks = P.detect_axle_peaks(t, z, None, smoothing_s=P.SMOOTHING_LADDER_S[0])
    tol = 0.25 * np.min(np.diff(centres))                   # find_passage's, 1.385 m
    first = P.match_axle_pattern(peaks, centres, tolerance_m=tol, record_span_s=(t[0], t[-1]))
    assert first.n_matched == 3 and first.speed_m_s > 1.05 * truth["speed_m_s"]
    _, p = P.find_passage(t, z, None, train.axle_positions_m, record_span_s=(t[0], t[-1]))
    assert p.speed_m_s == pytest.approx(truth["speed_m_s"], rel=0.005)
    assert P.template_explained(t, z, None, p) > P.MIN_REFINE_EXPLAINED


def test_a_rail_ringing_as_strongly_as_the_wheels_press_it_is_matched_by_template():
    # a 3 mm void over 3 m (development seed 38): the rail over it rings at
    # +-1.5 mm and 18 Hz between the bogies and after the train, so that no
    # peak pattern matches at any smoothing; the train's elastic lines do
    from trackid.hidden import hidden_cause_record

    record, train, truth = hidden_cause_record("void_zone", seed=38)
    t, z = record.time, record.channels["deflection"]
    with pytest.raises(RecordError):
        _match(record, train)
    _, p = P.find_passage(t, z, None, train.axle_positions_m, record_span_s=(t[0], t[-1]))
    assert p.matched_as == "template" and p.n_matched == 0 and p.direction == "forward"
    assert p.speed_m_s == pytest.approx(truth["speed_m_s"], rel=0.015)


def test_a_peak_match_that_leaves_a_bogie_out_gives_way_to_the_template():
    # 3.5 mm under 5 hanging sleepers at 35 m/s (seed 505 of the hidden
    # hanging-sleeper records): the rail rings at +-1 mm after every bogie, and
    # at 0.008 s smoothing its peaks matched the axles one bogie late, leaving
    # the first bogie's 5 mm basin out; the fit then sat on its bounds and the
    # diagnosis named nothing. The template times the axles as the peaks do
    # on the clean record of the same seed (same train, speed and timing)
    from trackid.hidden import hidden_cause_record

    record, train, truth = hidden_cause_record("hanging_sleepers", seed=505)
    clean, _, _ = hidden_cause_record("clean", seed=505)
    t, z = record.time, record.channels["deflection"]
    span = (t[0], t[-1])
    late = P.match_axle_pattern(P.detect_axle_peaks(t, z, smoothing_s=P.SMOOTHING_LADDER_S[1]),
                                train.axle_positions_m, record_span_s=span)
    right = _match(clean, train)
    assert abs(late.t_ref_s - right.t_ref_s) * right.speed_m_s > 10.0      # a bogie off
    assert P.deflection_outside(t, z, None, late)[0] > P.MAX_TEMPLATE_OUTSIDE
    _, p = P.find_passage(t, z, None, train.axle_positions_m, record_span_s=span)
    assert p.matched_as == "template"
    assert abs(p.t_ref_s - right.t_ref_s) * right.speed_m_s < 0.5
    assert P.deflection_outside(t, z, None, p)[0] < P.MAX_TEMPLATE_OUTSIDE
    assert P.template_explained(t, z, None, p) > P.template_explained(t, z, None, late) + 0.2


def test_ringing_peaks_are_not_taken_for_axles_of_an_accelerating_train():
    # a track grid ringing at +-0.2 mm (development seed 29, a Sgns at 44.7 m/s):
    # at the lightest smoothing its peaks matched the axles at 34 m/s and
    # +23 m/s^2, and the fit placed the train at 31 m/s (the ringing still
    # pulls the fitted acceleration to -0.67 m/s^2 against the true 0)
    from trackid.hidden import hidden_cause_record
    from trackid.identify import fit_record

    record, train, truth = hidden_cause_record("track_grid_resonance", seed=29)
    t, z = record.time, record.channels["deflection"]
    peaks = P.detect_axle_peaks(t, z, smoothing_s=P.SMOOTHING_LADDER_S[0])
    with pytest.raises(RecordError, match="m/s\\^2; expected at most 3 m/s\\^2"):
        P.match_axle_pattern(peaks, train.axle_positions_m, record_span_s=(t[0], t[-1]))
    fit = fit_record(record, train)
    assert fit.passage.speed_m_s == pytest.approx(truth["speed_m_s"], rel=0.01)
    assert abs(fit.passage.acceleration_m_s2) < 1.0


def test_the_template_matches_basins_as_deep_as_four_noise_levels(catalogue):
    # a Re 460 with coaches on a stiff track (L = 0.5 m, basins 0.1-0.2 mm) under
    # 50 um of noise: no peak stands 8 noise levels out, and the noise is 40 %
    # of the record's mean square; the template explains 80 % of what is left
    from trackid.identify import fit_record

    train = catalogue["Re460_EWIV"]
    for seed in (0, 1):
        rec = synth.elastic_line_record(train, speed_m_s=25.0, L_m=0.5, seed=seed,
                                        noise_m=50e-6, hum_m=17e-6, quantum_m=2e-6)
        fit = fit_record(rec, train)
        assert fit.passage.matched_as == "template"
        assert fit.passage.speed_m_s == pytest.approx(25.0, rel=0.01)
        assert fit.summary.L_m == pytest.approx(0.5, rel=0.05)
        t, z = rec.time, rec.channels["deflection"]
        with pytest.raises(RecordError, match="deflection above its noise"):
            P.match_train_template(t, z, None, catalogue["RBDe560"].axle_positions_m,
                                   record_span_s=(t[0], t[-1]))


def test_peaks_within_eight_noise_levels_are_matched_where_nothing_else_is(monkeypatch):
    # a Re 460 with five coaches on a stiff track (L = 0.57 m) under 30 um of
    # noise, the reference beam's ground sinking under every bogie: 7 of the
    # 20 axles stand 8 noise levels out, all 20 stand 5 out, and the template
    # (no ground motion in it) explains 37 % of the deflection
    from trackid.hidden import hidden_cause_record
    from trackid.identify import fit_record

    rec, train, truth = hidden_cause_record(
        "sensor_base_motion", seed=31109, noise={"white_m": 30e-6, "hum_m": 10e-6, "quantum_m": 5e-6},
        sizes={"speed_m_s": 18.8, "L_m": 0.57, "vehicles": 99})
    fit = fit_record(rec, train)
    assert fit.passage.n_matched == 20
    assert fit.passage.speed_m_s == pytest.approx(18.8, rel=0.005)
    monkeypatch.setattr(P, "FALLBACK_PEAK_OPTIONS", P.FALLBACK_PEAK_OPTIONS[:1])
    with pytest.raises(RecordError, match="7 axle peaks"):
        fit_record(rec, train)


@pytest.mark.parametrize("given, record_of, words", [
    # the template covers 20 of the freight train's 24 axles: a wagon is left out
    ("Re460_EWIV", "Sgns_freight", "unexplained"),
    ("RBDe560", "Sgns_freight", "explain at best"),
])
def test_the_template_refuses_a_wrong_train(catalogue, given, record_of, words):
    rec = synth.elastic_line_record(catalogue[record_of], speed_m_s=30.0, L_m=0.7, seed=2)
    t, z = rec.time, rec.channels["deflection"]
    right = P.match_train_template(t, z, None, catalogue[record_of].axle_positions_m,
                                   record_span_s=(t[0], t[-1]))
    assert right.speed_m_s == pytest.approx(30.0, rel=0.01)
    # the freight train is symmetric: reported as listed, like the peak match does
    assert right.ambiguous_direction and right.direction == "forward"
    with pytest.raises(RecordError, match=words):
        P.match_train_template(t, z, None, catalogue[given].axle_positions_m,
                               record_span_s=(t[0], t[-1]), source="survey/x.csv")
    with pytest.raises(RecordError, match="survey/x.csv"):
        P.find_passage(t, z, None, catalogue[given].axle_positions_m, record_span_s=(t[0], t[-1]),
                       source="survey/x.csv")


def test_a_channel_matched_by_template_does_not_time_the_joint_passage(catalogue):
    train = catalogue["RBDe560"]
    rec = _two_sensor_record(train)
    span = (rec.time[0], rec.time[-1])
    per = {"ref": _match(rec, train, "ref"),
           "void": P.match_train_template(rec.time, rec.channels["void"], None,
                                          train.axle_positions_m, record_span_s=span)}
    joint, consistency, untimed = P.combine_passages(per, rec.sensor_x_m)
    assert untimed == ["void"] and np.isnan(consistency["void"])
    assert joint.t_ref_s == pytest.approx(per["ref"].t_ref_s + 9.0 / 34.0, abs=0.01)
    with pytest.raises(RecordError, match="all matched by template"):
        P.combine_passages({"void": per["void"]}, rec.sensor_x_m)


def test_a_record_without_usable_samples_is_refused_not_crashed():
    t = np.arange(0.0, 2.0, 1 / 2400)
    with pytest.raises(RecordError, match="x.csv: no axle found"):
        P.find_passage(t, np.full(t.size, np.nan), None, np.array([0.0, 2.5, 20.0, 22.5]),
                       record_span_s=(0.0, 2.0), source="x.csv")


def test_merged_freight_bogies_are_timed_by_the_trains_elastic_lines():
    # Sgns bogies (1.8 m) at 44 m/s on L 0.85 m: at 15 um each bogie shows one
    # peak, at its taller axle rather than its centre; the bogie match alone
    # gave 1.07 m/s2 and the fit of Eq. (10) ten times the noise
    from trackid.hidden import hidden_cause_record
    from trackid.identify import fit_record

    record, train, truth = hidden_cause_record("clean", seed=10, noise="15um")
    fit = fit_record(record, train)
    assert fit.passage.matched_as == "bogies"
    assert fit.passage.speed_m_s == pytest.approx(truth["speed_m_s"], rel=0.002)
    assert abs(fit.passage.acceleration_m_s2) < 0.05
    assert fit.warnings == ()


def test_the_template_line_of_a_train_is_the_sum_of_its_axles_lines():
    from trackid.elastic import shape_function
    from trackid.passage import train_line
    rng = np.random.default_rng(3)
    offsets = np.sort(rng.uniform(0.0, 400.0, 56))
    s = np.arange(30000) * 0.0132 - 2.25
    dense = shape_function(s[:, None] - offsets[None, :], 0.75).sum(axis=1)
    assert np.abs(train_line(s, offsets, 0.75) - dense).max() < 1e-12
    # within 3 L only, the tails are missing: the reach is what makes it exact
    assert np.abs(train_line(s, offsets, 0.75, reach=3.0) - dense).max() > 1e-3


@pytest.mark.parametrize("train_id, light", [("Re460_EWIV", 0.25), ("Sgns_freight", 0.12)])
def test_light_vehicles_behind_a_heavy_one_are_matched(catalogue, train_id, light):
    # a Re 460 with four EW IV coaches at 0.25 of their load (0.15 of the
    # locomotive's wheel), a loaded Sgns wagon and five at 0.12 (an empty
    # wagon's 24.5 kN is 0.22): at the default height only the heavy
    # vehicle's peaks are axles, and its four basins alone match nothing
    train = catalogue[train_id]
    loads = train.nominal_wheel_loads_N * np.where(train.axle_vehicle == 0, 1.0, light)
    rec = synth.elastic_line_record(train, speed_m_s=25.0, L_m=0.75, wheel_loads_N=loads, seed=4)
    t, z = rec.time, rec.channels["deflection"]
    heights = _peaks(rec).height_m
    assert heights.min() > 0.5 * heights.max() and heights.size <= 4
    _, p = P.find_passage(t, z, None, train.axle_positions_m, record_span_s=(t[0], t[-1]))
    assert p.speed_m_s == pytest.approx(25.0, rel=2e-3)
    # the first axle passes x = 0 after the record's lead of 15 m
    assert p.axle_times()[0] == pytest.approx(15.0 / 25.0, abs=2e-3)


def test_the_peaks_of_light_vehicles_win_over_a_template_that_turns_the_train(catalogue):
    # an RBDe 560 with its cars at 0.73, 0.38 and 0.21 of their loads on a
    # soft track (L = 0.88 m): at the default height the control car's peaks
    # are no axles, and the template, one scale for every axle, explains the
    # record a little better reversed (the unit's axle spacings differ by
    # 0.2 m end to end), putting the motor car's loads on the control car.
    # The peaks down to 0.1 of the tall ones match it forward and explain more
    train = catalogue["RBDe560"]
    loads = train.nominal_wheel_loads_N * np.array([0.728, 0.382, 0.209])[train.axle_vehicle]
    rec = synth.elastic_line_record(train, speed_m_s=21.33, L_m=0.879, wheel_loads_N=loads, seed=27)
    t, z, span = rec.time, rec.channels["deflection"], (rec.time[0], rec.time[-1])
    template = P.match_train_template(t, z, None, train.axle_positions_m, record_span_s=span)
    assert template.direction == "reverse"
    _, p = P.find_passage(t, z, None, train.axle_positions_m, record_span_s=span)
    assert p.direction == "forward" and p.matched_as == "axles"
    assert P.template_explained(t, z, None, p) > P.template_explained(t, z, None, template)
    assert p.axle_times()[0] == pytest.approx(15.0 / 21.33, abs=2e-3)


def test_a_record_refused_for_its_ringing_says_so_and_what_to_do():
    # hunt case 291: a 2.2 mm dip under a whole Re 460 train rings at 74 Hz,
    # three or four maxima per wheel; no pattern matches, but the known speed does
    from trackid.hidden import hidden_cause_record
    from trackid.identify import fit_record
    rec, train, truth = hidden_cause_record("dipped_joint", seed=83140, noise="5um",
                                            sizes={"L_m": 0.55, "vehicles": 99, "dip_mm": 2.2})
    with pytest.raises(RecordError) as refused:
        fit_record(rec, train)
    ringing = re.search(r"(\d+) peaks for 20 axles, \d+ ms apart at the median: "
                        r"a ringing near (\d+) Hz", str(refused.value))
    assert int(ringing[1]) > 40 and float(ringing[2]) == pytest.approx(truth["frequency_hz"], rel=0.1)
    assert "give it (trackid fit --speed M/S)" in str(refused.value)
    fit = fit_record(rec, train, speed_m_s=truth["speed_m_s"])
    assert fit.passage.speed_source == "given"
    assert any("does not describe this record" in w for w in fit.warnings)


def test_refusal_hints_name_a_ringing_only_where_peaks_outnumber_axles():
    one = lambda t: P.AxlePeaks(np.asarray(t, float), np.ones(len(t)), np.ones(len(t)), 1e-6)
    axles = np.arange(8) * 0.1
    assert P.refusal_hints(one(axles), 8, speed_given=True) == []
    assert len(P.refusal_hints(one(axles), 8, speed_given=False)) == 1
    ringing = np.sort(np.r_[axles, axles + 0.02, axles + 0.04])      # 50 Hz after each axle
    hint, = P.refusal_hints(one(ringing), 8, speed_given=True)
    assert "24 peaks for 8 axles" in hint and "ringing near 50 Hz" in hint


def test_maxima_that_swing_through_the_rest_line_are_ringing_not_axles():
    # an axle's basin lifts the rail by 4.3 % of its depth at most (Eq. 9);
    # a ringing rail swings as far above its rest as below it
    t = np.linspace(0.0, 2.0, 4001)
    basin = lambda t0: np.exp(-((t - t0) / 0.02) ** 2) * 1e-3
    ring = np.where(t > 1.2, 0.6e-3 * np.cos(2 * np.pi * 8.0 * (t - 1.2)), 0.0)
    two = lambda t0: P.Passage("forward", np.arange(2), np.array([0.0, 4.0]), t0, 20.0, 0.0,
                               np.full(2, np.nan), 0.0, "pattern")
    peaks = P.detect_axle_peaks(t, 0.2e-3 + basin(0.5) + basin(0.7) + ring)  # an offset rest
    rings = peaks.rings(two(0.5))
    at = lambda t0: rings[np.argmin(np.abs(peaks.time_s - t0))]
    assert not at(0.5)        # (the last wheel's, the ringing right after it, says rings)
    assert all(at(1.2 + k / 8.0) for k in range(1, 6))
    # where the record holds no rest before the train, nothing is said to ring
    assert not peaks.rings(two(0.41)).any()


def test_a_rail_that_rings_on_after_the_train_is_fitted_at_its_known_speed():
    # hunt case 486: a 4.7 mm void 5.4 m long rings at +-5 mm and 10 Hz after
    # the last wheel, five maxima as tall as the axles' that no axle explains;
    # refused, with its speed given too, until they were taken for a ringing
    # (only where nothing else matches: void seed 32 keeps its speed, above)
    from trackid.hidden import hidden_cause_record
    from trackid.hunt import hunt_case
    from trackid.identify import fit_record
    cause, seed, noise, sizes = hunt_case(486)
    rec, train, truth = hidden_cause_record(cause, seed=seed, noise=noise, sizes=sizes)
    with pytest.raises(RecordError, match="give it"):
        fit_record(rec, train)
    fit = fit_record(rec, train, speed_m_s=truth["speed_m_s"])
    assert fit.passage.n_matched == train.n_axles and fit.passage.ringing_peaks >= 4
    assert any("taken for a ringing rail" in n for n in fit.notes)
    assert fit.to_dict()["pattern_match"]["ringing_peaks_left_out"] == fit.passage.ringing_peaks
    peaks = P.detect_axle_peaks(rec.time, rec.channels["deflection"])
    after = peaks.time_s > fit.passage.axle_times().max() + 0.05
    assert after.sum() >= 4 and peaks.rings(fit.passage)[after].all()


def quiet_then_axle(noise, fs=2400.0, speed=30.0, pass_s=2.0, seconds=3.0):
    """Samples of ``noise(n)`` [m] and the sensor's position relative to one axle passing at ``pass_s``."""
    t = np.arange(int(seconds * fs)) / fs
    return t, noise(t.size), (speed * (pass_s - t))[:, None]


@pytest.mark.parametrize("colour", ["white", "low-passed", "hum"])
def test_the_sensor_noise_level_is_its_scatter_whatever_its_colour(colour):
    from scipy import signal

    rng = np.random.default_rng(3)
    white = lambda n: 5e-6 * rng.standard_normal(n)
    b, a = signal.butter(2, 100.0, fs=2400.0)
    make = {"white": white,
            "low-passed": lambda n: (lambda x: 5e-6 * x / x.std())(signal.lfilter(b, a, white(n))),
            "hum": lambda n: white(n) + 5e-6 * np.sqrt(2) * np.sin(2 * np.pi * 50 * np.arange(n) / 2400.0)}
    t, z, rel = quiet_then_axle(make[colour])
    expected = 7.07e-6 if colour == "hum" else 5e-6
    assert P.sensor_noise_level(t, z, rel) == pytest.approx(expected, rel=0.08)
    if colour == "low-passed":      # what the sample-to-sample level misses
        assert P.noise_level(z) < 0.3 * expected


def test_quiet_samples_that_carry_a_deflection_leave_the_sample_to_sample_level():
    rng = np.random.default_rng(4)
    t, z, rel = quiet_then_axle(lambda n: 5e-6 * rng.standard_normal(n))
    # a basin before the axle the passage knows of: the train was timed too late
    z = z + 1e-3 * np.exp(-((t - 0.8) / 0.05) ** 2)
    assert P.sensor_noise_level(t, z, rel) == pytest.approx(P.noise_level(z))
    assert P.noise_level(z) == pytest.approx(5e-6, rel=0.1)
