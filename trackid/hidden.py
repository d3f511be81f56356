"""Records with one hidden cause, for testing ``trackid diagnose``.

Each record is a passage simulated with the dynamic models of
:mod:`trackid.dynamics` (never with the static line that the diagnosis fits),
with one cause of DESIGN.md section 4 switched on and its parameters drawn at
random within the ranges met on ballasted track, plus LVDT-like noise: white
noise, mains hum and quantisation. The truth travels with the record.

The train is the first two vehicles (``sizes={"vehicles": n}``: n) of a random catalogue entry, loads
scattered +-10 % about the nominal ones, speed 15-45 m/s; the track is the
one-beam model with a random stiffness (L 0.6-0.9 m) and the small foundation
damping of a clean record (at most 0.01 MN s/m^2; a clean record's truth
gives it as ``background_damping_MN_s_per_m2``) unless the hidden cause is
``foundation_damping``. At that stiffness 5 um of noise shows it without
naming it: the damping's fit finds it within two standard errors in 167 of
200 clean records (README), but it explains less than the damping's
threshold there and lies below ``trackid.diagnose.models.DAMPING_NAMED_ABOVE``; a
softer track, L = 1.1 m, has it named. The causes:

``foundation_damping``
    0.1-0.6 MN s/m^2 at 25-45 m/s.
``ballast_damping``
    the foundation's damping as the two-layer track has it: a dashpot of
    0.1-0.6 MN s/m^2 times a in the ballast under each sleeper, in series
    with the damped pad, at 25-45 m/s; pads and ballast as for
    ``discrete_supports``. The verdict to give is ``foundation_damping``,
    with the damping the rail feels at low frequency (:func:`series_damping`).
    The record shows the sleepers' ripple too (the effect that
    ``discrete_supports`` hides): where that is the larger, the verdict names
    it and the damping is a second finding. ``sizes={"spacing_m": 0}``
    smears the supports along the rail, on which the table measures the
    damping's effect (``MEASURED_ON``).
``void_zone``
    0.5-4 mm deep, 1.2-4 m long, centred within 0.5 m of the sensor. With
    ``sizes={"z_void_end_mm": e}`` the gap tapers linearly along the zone
    from its depth at the zone's start (its lower x) to ``e`` at the
    end (a wedge where ``e = 0``); the truth's ``z_void_mm`` stays the start's.
``hanging_sleepers``
    a void as the two-layer track has it (seeds/001): 2-5 consecutive
    sleepers, the sensor over one of them, hang from the rail above a gap of
    0.5-4 mm in the ballast; pads and ballast as for ``discrete_supports``.
    The verdict to give is ``void_zone``, with the gap as its depth: the
    diagnosis' void is the one-beam line's (Eq. 1), so this row tests it on
    a model other than its own.
``nonlinear_foundation``
    a heavy vehicle and a light one (0.25-0.7 of its loads: an empty and a
    loaded wagon, a coach behind a locomotive) on a foundation that stiffens
    by 0.5-2 times its modulus (ballast once seated) beyond 0.3-0.6 of the
    heavy wheel's static deflection, along the whole rail (over a zone, the
    wheels crossing its ends set the rail ringing: a stiffness transition,
    another effect than the one hidden).
``discrete_supports``
    the two-layer track at sleeper spacing 0.55-0.75 m, pads 60-300 MN/m
    with 40-100 kN s/m of damping. ``sizes={"spacing_m": a}`` sets the
    same track per metre on sleepers a apart
    (:meth:`~trackid.dynamics.discrete.DiscreteSupportTrack.at_spacing`);
    a = 0 is the record's twin, the supports smeared along the rail
    (:meth:`~trackid.dynamics.discrete.DiscreteSupportTrack.equivalent_one_beam`).
``track_grid_resonance``
    the two-layer track whose sleepers carry the ballast that moves with
    them (:func:`track_grid`), set ringing by the wheels rolling over a random
    short-wave rail profile (US track level 5 or 6 of seeds/004, wavelengths
    0.5-10 m) at 25-45 m/s. The truth is the frequency of the track grid
    under a wheel (:func:`track_grid_frequency_hz`), 20-70 Hz over the drawn
    range (seeds/000 measured about 28 Hz).
``dipped_joint``
    the track grid of ``track_grid_resonance`` on a smooth rail but for one
    dip in it (a dipped joint or weld: a cosine trough 0.3-1.5 mm deep and
    0.3-1.0 m long, angle pi d / l of 1-16 mrad, centred within 2 m of the
    sensor), at 25-45 m/s: every wheel strikes the dip at the same place and
    sets the track grid ringing at its own frequency (crossing the dip, it
    also forces the rail at about v / l). The verdict to give is
    ``track_grid_resonance``, with the same truth.
``sensor_base_motion``
    the reference beam's foot 1.2-3 m from the rail on ground of 60-250 MPa,
    50-100 % of its motion reaching the sensor. With ``sizes={"beam_span_m": s}``
    the beam stands on two feet s apart along the track, at that distance from
    the rail, and the sensor between them follows their mean (a shape the
    diagnosis' single point does not have).
``speed_change``
    0.2-1 m/s^2 of acceleration or braking.
``baseline_drift``
    a sinusoid of 4-20 s period that changes the zero line by 10-60 um
    across the passage.
``zero_line_step``
    the zero line jumps by 10-60 um (either way) at a random time between
    the first and the last axle's passing: a knock on the reference beam,
    the LVDT's tip slipping on the rail foot.

Not every draw is detectable: where the effect's RMS over the record,
sqrt(rms_base^2 - noise^2) after the Eq. (10) fit, is a fraction of the
noise (a stiffening that barely engages, or engages under light and heavy
wheels alike; a stiff track with little damping; pads stiff enough to smear
the sleepers out) the correct verdict of a cautious diagnosis is ``none``.
Below the threshold of the cause's extension (``Model.min_explained``: 0.15
noise levels for the stiffening, 0.2 for the sleepers, 0.4 for damping) in
the README's 50-case table (seeds 100-149), measured against the record's
twin without the cause (``SWITCHED_OFF``) where it has one: 14 of 50
stiffening and 4 of 50 damped records at 5 um, 35 and 18 at 15 um, and 2
and 25 of 50 discrete-support records (against the noise: 4 and 18). A stiffening moves its
record by 2.9-52 noise levels RMS, and the base fit's free loads and L take
up all but 0-5.5 of them. The ranges are kept
as they are met on track rather than narrowed to the detectable part; the
table counts these records as misses where they are not named. (A damping
is also named below its threshold where its fitted value is clear,
``trackid.diagnose.models.DAMPING_NAMED_ABOVE``: all 4 at 5 um, 15 of the 18 at
15 um.)

The forward model is integrated by default at ``dt = 4e-4 s`` (over 30 steps
a period of a 70 Hz track grid) on a 0.05 m rail grid: against dt = 2e-4 s a
record changes by 0.05-1.3 um RMS (seed 1 of clean, void and stiffening
records), against a 0.1 m rail grid by 8-64 um, so the grid stays fine.
"""
from dataclasses import replace

import numpy as np
from scipy import linalg

from . import elastic
from .dynamics import OneBeamTrack, simulate_passage, void_zone
from .dynamics.discrete import (DISCRETE_TRACK_PARAMETERS, DiscreteSupportTrack,
                                StiffeningFoundationTrack, series_damping)
from .dynamics.irregularity import dipped_joint, random_profile
from .dynamics.track import general_band
from .params import EI_UIC60, TRACK_PARAMETERS
from .synth import NOISE_LEVELS, with_lvdt_noise
from .trains import Train, catalogue, load_train

#: Causes the generator can hide ("clean" hides none).
HIDDEN = ("clean", "foundation_damping", "ballast_damping", "void_zone", "hanging_sleepers", "nonlinear_foundation",
          "sensor_base_motion", "speed_change", "baseline_drift", "discrete_supports",
          "track_grid_resonance", "dipped_joint", "zero_line_step")
#: The verdict a record of each hidden cause should get, where it is not the cause's name.
VERDICTS = {"clean": "none", "ballast_damping": "foundation_damping", "hanging_sleepers": "void_zone",
            "dipped_joint": "track_grid_resonance"}
SAMPLING_RATE_HZ = 2400.0
#: Unsprung mass per wheel of the simulated vehicles [kg] (Table 1 of seeds/000).
UNSPRUNG_MASS_KG = TRACK_PARAMETERS["paper-table1"]["unsprung_mass"]

#: The hidden parameters that ``hidden_cause_record(sizes=...)`` sets, per
#: cause, besides ``speed_m_s`` and ``L_m``.
SIZES = {"foundation_damping": ("damping_MN_s_per_m2",),
         "ballast_damping": ("ballast_damping_MN_s_per_m2", "spacing_m"),
         "void_zone": ("z_void_mm", "length_m", "centre_m", "z_void_end_mm"),
         "sensor_base_motion": ("beam_span_m",),
         "hanging_sleepers": ("z_void_mm", "sleepers_hanging"),
         "nonlinear_foundation": ("stiffening_ratio",),
         "discrete_supports": ("spacing_m",),
         "speed_change": ("acceleration_m_s2",),
         "baseline_drift": ("drift_across_passage_mm",),
         "dipped_joint": ("dip_mm",),
         "zero_line_step": ("step_mm",)}

#: Sizes that switch a cause off (``sizes=SWITCHED_OFF[cause]``): every draw,
#: the noise's included, stays the seed's, so the record less its twin is the
#: hidden effect alone. Where the twin's record is longer or shorter (an
#: acceleration changes the passage's duration, the smeared sleepers the
#: simulated window) the white noise is the same sample by sample and the
#: hum's phase another draw. The void is left out: a zone of depth 0 is still
#: tensionless (Eq. 1), not the plain track; so are the hanging sleepers.
SWITCHED_OFF = {"foundation_damping": {"damping_MN_s_per_m2": 0.0},
                "nonlinear_foundation": {"stiffening_ratio": 0.0},
                "speed_change": {"acceleration_m_s2": 0.0},
                "baseline_drift": {"drift_across_passage_mm": 0.0},
                "zero_line_step": {"step_mm": 0.0},
                "discrete_supports": {"spacing_m": 0.0},
                "ballast_damping": {"ballast_damping_MN_s_per_m2": 0.0}}

#: Sizes of the pair of records on which a cause's effect is measured
#: (``sizes=MEASURED_ON[cause]`` against that with ``SWITCHED_OFF[cause]``),
#: where the record itself shows a second effect that the cause changes: the
#: ballast's dashpots also damp the sleepers' ripple (in 42 of the 100 records
#: of seeds 100-149 and 200-249 at 5 um the base fit leaves less of the record
#: than of its twin without them), so their effect is measured on the track
#: with its supports smeared along the rail, where it is the damping alone.
MEASURED_ON = {"ballast_damping": {"spacing_m": 0.0}}
#: The verdict that names such a record's second effect, whose size is the
#: record's own against the first of its pair (the sleepers' ripple on the
#: damped track).
ALSO_SHOWS = {"ballast_damping": "discrete_supports"}


def expected_verdict(cause):
    """The verdict of ``trackid diagnose`` that names what a ``cause`` record hides."""
    return VERDICTS.get(cause, cause)


def size_names(cause):
    """The names that ``hidden_cause_record(cause, sizes=...)`` takes:
    ``speed_m_s``, ``L_m``, ``vehicles`` and the cause's ``SIZES``."""
    return ("speed_m_s", "L_m", "vehicles", *SIZES.get(cause, ()))


def hidden_cause_record(cause, *, seed, noise="5um", dt=4e-4, dx=0.05, sizes=None):
    """Simulate one passage with ``cause`` hidden in it.

    Parameters
    ----------
    cause : str
        One of ``HIDDEN``.
    seed : int
        Seed of every random draw (train, track, cause, noise).
    noise : str or dict
        A key of ``NOISE_LEVELS`` or a dict like its values.
    dt, dx : float
        Time step [s] and rail node spacing [m] of the forward model.
    sizes : dict, optional
        Hidden parameters set instead of drawn, by their names in ``truth``:
        ``speed_m_s``, ``L_m`` and ``vehicles`` (the train's first 2 by
        default; more than it has: the whole train) for every cause, those
        of ``SIZES`` for theirs. For effects beyond the ranges above; every draw is still
        made, so the record's other parameters and its noise are ``seed``'s.

    Returns
    -------
    record : trackid.record.Record
    train : trackid.trains.Train
    truth : dict
        ``cause`` and the hidden parameters under the names the diagnosis reports.
    """
    if cause not in HIDDEN:
        raise ValueError(f"cause must be one of {HIDDEN}, got {cause!r}")
    sizes = dict(sizes or {})
    unknown = set(sizes) - set(size_names(cause))
    if unknown:
        raise ValueError(f"sizes {sorted(unknown)} are not parameters of {cause!r} records; "
                         f"expected some of {list(size_names(cause))}")

    def given(name, drawn, scale=1.0):
        # the drawn value [SI], or the given one (in the units of truth[name] = value * scale)
        return float(sizes[name]) / scale if name in sizes else drawn

    rng = np.random.default_rng(seed)
    # the pads' damping has a stream of its own: a seed's other draws (train,
    # track, noise) do not depend on whether the pads are damped
    pad_rng = np.random.default_rng([seed, 1])
    full = load_train(str(rng.choice(catalogue())))
    train = leading_vehicles(full, int(given("vehicles", 2)))
    # the first two vehicles' scatter from the seed's stream, the rest's from
    # their own: a longer train leaves every other draw as it was
    scatter = rng.uniform(0.9, 1.1, leading_vehicles(full, 2).n_axles)
    more = np.random.default_rng([seed, 2]).uniform(0.9, 1.1, train.n_axles)[scatter.size:]
    loads = train.nominal_wheel_loads_N * np.concatenate([scatter, more])[:train.n_axles]
    speed = given("speed_m_s", rng.uniform(15.0, 45.0))
    L = given("L_m", rng.uniform(0.6, 0.9))
    p = dict(TRACK_PARAMETERS["paper-table1"], ei=EI_UIC60,
             foundation_modulus=float(elastic.foundation_modulus(EI_UIC60, L)),
             foundation_damping=rng.uniform(0.0, 0.01e6))
    truth = {"cause": cause, "L_m": L, "speed_m_s": speed, "train": train.id, "seed": seed}
    if cause == "clean":
        truth["background_damping_MN_s_per_m2"] = p["foundation_damping"] * 1e-6
    track = OneBeamTrack.from_parameters(p)
    accel, irregularity = 0.0, None
    if cause == "foundation_damping":
        p["foundation_damping"] = given("damping_MN_s_per_m2", rng.uniform(0.1e6, 0.6e6), 1e-6)
        speed = truth["speed_m_s"] = given("speed_m_s", rng.uniform(25.0, 45.0))
        track = OneBeamTrack.from_parameters(p)
        truth["damping_MN_s_per_m2"] = p["foundation_damping"] * 1e-6
    elif cause == "void_zone":
        depth = given("z_void_mm", rng.uniform(0.5e-3, 4e-3), 1e3)
        length, centre = given("length_m", rng.uniform(1.2, 4.0)), given("centre_m", rng.uniform(-0.5, 0.5))
        # z_void_end_mm: a gap that changes linearly along the zone to its far end
        end = given("z_void_end_mm", depth, 1e3)
        track = OneBeamTrack.from_parameters(p, void_depth=void_zone(
            start_m=centre - length / 2, end_m=centre + length / 2, depth_m=depth,
            depth_end_m=None if end == depth else end))
        truth.update(z_void_mm=depth * 1e3, length_m=length, centre_m=centre)
        if end != depth:
            truth["z_void_end_mm"] = end * 1e3
    elif cause == "ballast_damping":
        a, kp, kb, cp = sleeper_supports(rng, p["foundation_modulus"], pad_rng)
        eta = given("ballast_damping_MN_s_per_m2", rng.uniform(0.1e6, 0.6e6), 1e-6)
        speed = truth["speed_m_s"] = given("speed_m_s", rng.uniform(25.0, 45.0))
        track = sleeper_track(a, kp, kb, cp, ballast_damping=eta * a, sleeper_x0_m=rng.uniform(0.0, a))
        track = at_spacing(track, given("spacing_m", a))
        truth.update(ballast_damping_MN_s_per_m2=eta * 1e-6, spacing_m=given("spacing_m", a),
                     L_m=track.characteristic_length_m(),
                     damping_MN_s_per_m2=series_damping(kp, cp, kb, eta * a) / a * 1e-6)
    elif cause == "hanging_sleepers":
        a, kp, kb, cp = sleeper_supports(rng, p["foundation_modulus"], pad_rng)
        x0 = rng.uniform(0.0, a)
        n = int(given("sleepers_hanging", rng.integers(2, 6)))
        depth = given("z_void_mm", rng.uniform(0.5e-3, 4e-3), 1e3)
        # the sleeper nearest the sensor and up to n - 1 before it hang
        first = x0 + a * (np.round(-x0 / a) - rng.integers(0, n))
        gap = void_zone(start_m=first - a / 2, end_m=first + (n - 0.5) * a, depth_m=depth)
        track = sleeper_track(a, kp, kb, cp, ballast_damping=p["foundation_damping"] * a,
                              sleeper_x0_m=x0, sleeper_gap=gap)
        truth.update(z_void_mm=depth * 1e3, sleepers_hanging=n, length_m=n * a,
                     centre_m=float(first + (n - 1) * a / 2), spacing_m=a, L_m=track.characteristic_length_m())
    elif cause == "nonlinear_foundation":
        # a heavy and a light vehicle (loaded and empty wagon, locomotive and coach)
        # on ballast that stiffens once seated: the extra modulus engages at a
        # share of the heaviest wheel's static deflection
        loads = np.where(train.axle_vehicle == 0, 1.0, rng.uniform(0.25, 0.7)) * loads
        z_heavy = float(elastic.peak_deflection(loads.max(), EI_UIC60, L))
        ratio, share = given("stiffening_ratio", rng.uniform(0.5, 2.0)), rng.uniform(0.3, 0.6)
        track = StiffeningFoundationTrack(track, ratio * p["foundation_modulus"], share * z_heavy)
        truth.update(stiffening_ratio=ratio, engage_mm=share * z_heavy * 1e3)
    elif cause == "speed_change":
        accel = given("acceleration_m_s2", rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 1.0))
        truth["acceleration_m_s2"] = accel
    elif cause == "discrete_supports":
        a, kp, kb, cp = sleeper_supports(rng, p["foundation_modulus"], pad_rng)
        track = sleeper_track(a, kp, kb, cp, ballast_damping=p["foundation_damping"] * a,
                              sleeper_x0_m=rng.uniform(0.0, a))
        spacing = given("spacing_m", a)
        track = at_spacing(track, spacing)
        per_seat = spacing / a      # exactly 1 at the drawn spacing: the truth as before
        truth.update(spacing_m=spacing, pad_stiffness_MN_per_m=kp * per_seat * 1e-6,
                     pad_damping_kN_s_per_m=cp * per_seat * 1e-3, L_m=track.characteristic_length_m())
    elif cause in ("track_grid_resonance", "dipped_joint"):
        # the wheels' rolling over the rail's short-wave profile, or their
        # striking one dip in a smooth rail, sets the track grid ringing
        speed = truth["speed_m_s"] = given("speed_m_s", rng.uniform(25.0, 45.0))
        track = track_grid(rng, p["foundation_modulus"], pad_rng)
        truth.update(frequency_hz=track_grid_frequency_hz(track), L_m=track.characteristic_length_m())
        if cause == "track_grid_resonance":
            level = int(rng.choice([5, 6]))
            irregularity = random_profile(level, start_m=-12.0, end_m=12.0, seed=rng,
                                          wavelength_m=(0.5, 10.0))
            truth["track_level"] = level
        else:
            depth = given("dip_mm", rng.uniform(0.3e-3, 1.5e-3), 1e3)
            length, centre = rng.uniform(0.3, 1.0), rng.uniform(-2.0, 2.0)
            irregularity = dipped_joint(centre_m=centre, depth_m=depth, length_m=length)
            truth.update(dip_mm=depth * 1e3, dip_length_m=length, dip_centre_m=centre)
    sim = simulate_passage(track, train, speed_m_s=speed, acceleration_m_s2=accel,
                           wheel_loads_N=loads, unsprung_mass_kg=UNSPRUNG_MASS_KG,
                           sampling_rate_hz=SAMPLING_RATE_HZ, dt=dt, dx=dx,
                           irregularity=irregularity)
    z = sim.deflection_m[:, 0]
    t = sim.time_s
    if cause == "sensor_base_motion":
        e_soil, d, beta = rng.uniform(60e6, 250e6), rng.uniform(1.2, 3.0), rng.uniform(0.5, 1.0)
        # the beam's feet along the track: one where they coincide
        feet = np.unique(0.5 * given("beam_span_m", 0.0) * np.array([-1.0, 1.0]))

        def ground(wheel_x_m, loads_N):
            # the mean motion of the beam's feet
            return np.mean([boussinesq_ground(wheel_x_m - f, loads_N, distance_m=d, modulus=e_soil)
                            for f in feet], axis=0)
        z = z - beta * ground(sim.wheel_x_m, loads)
        truth.update(ground_mm_per_100kN=beta * ground(np.zeros((1, 1)), [1e5])[0] * 1e3, distance_m=d)
        if feet.size > 1:
            truth["beam_span_m"] = float(feet[1] - feet[0])
    elif cause == "baseline_drift":
        # a slow sinusoid (thermal drift of the reference beam), not the fit's
        # polynomial, scaled to change by 10-60 um while the train passes; the
        # passage lies on a flank (within 45 degrees of a zero crossing), where
        # such a change does not take a sinusoid of millimetres
        period = rng.uniform(4.0, 20.0)
        passes = sim.axle_time_s[[0, -1], 0]
        phase = rng.uniform(-np.pi / 4, np.pi / 4) + np.pi * rng.integers(2)
        drift = np.sin(2 * np.pi * (t - passes.mean()) / period + phase)
        change = float(np.diff(np.interp(passes, t, drift))[0])
        factor = rng.choice([-1.0, 1.0]) * rng.uniform(10e-6, 60e-6) / abs(change)
        if "drift_across_passage_mm" in sizes:     # the change itself, signed
            factor = given("drift_across_passage_mm", None, 1e3) / change
        drift *= factor
        z = z + drift - drift[0]
        truth.update(drift_period_s=period,
                     drift_across_passage_mm=float(np.diff(np.interp(passes, t, drift))[0]) * 1e3)
    elif cause == "zero_line_step":
        at = rng.uniform(*sim.axle_time_s[[0, -1], 0])
        step = given("step_mm", rng.choice([-1.0, 1.0]) * rng.uniform(10e-6, 60e-6), 1e3)
        z = z + np.where(t >= at, step, 0.0)
        truth.update(step_mm=step * 1e3, step_time_s=float(at))
    level = NOISE_LEVELS[noise] if isinstance(noise, str) else noise
    z = with_lvdt_noise(z, SAMPLING_RATE_HZ, rng=rng, **level)
    record = sim.to_record(metadata={"generator": f"trackid.hidden ({cause})", "seed": seed})
    record = replace(record, channels={"deflection": z}, source=f"<hidden {cause} seed {seed}>")
    return record, train, truth


def leading_vehicles(train, n):
    """The first ``n`` vehicles of ``train`` (all of them where it has fewer), as a train."""
    if n < 1:
        raise ValueError(f"a train needs at least one vehicle, got vehicles={n}")
    n = min(n, len(train.vehicles))
    return Train(f"{train.id}-{n}", f"first {n} vehicles of {train.name}", train.source,
                 train.vehicles[:n])


def boussinesq_ground(wheel_x_m, loads_N, *, distance_m, modulus, poisson=0.3):
    """Surface deflection of an elastic half-space beside the track [m], positive downward.

    w = F (1 - nu^2) / (pi E r) per wheel (Boussinesq; Johnson Eq. 3.19) at
    r = sqrt(d^2 + x^2) from the point x = 0, d beside the rail.

    Parameters
    ----------
    wheel_x_m : numpy.ndarray
        Wheel positions (n_samples, n_wheels) [m], NaN when off the track.
    loads_N : array_like
        Per wheel [N].
    distance_m : float
        Lateral distance of the point from the rail [m].
    modulus : float
        Young's modulus of the ground [Pa].
    """
    x = np.nan_to_num(np.asarray(wheel_x_m, float), nan=1e6)
    r = np.sqrt(distance_m ** 2 + x ** 2)
    return (np.asarray(loads_N, float) * (1 - poisson ** 2) / (np.pi * modulus * r)).sum(axis=1)


def sleeper_supports(rng, foundation_modulus, pad_rng):
    """Sleeper spacing [m], pad and ballast stiffness per rail seat [N/m] and
    the pad's dashpot [N s/m], drawn at random.

    a = 0.55-0.75 m; pads 60-300 MN/m, at least 1.5 times the stiffness of
    pad and ballast in series, which is ``foundation_modulus`` times a (the
    drawn L, Eq. 8), with 40-100 kN s/m of damping (seeds/002: 43 kN s/m for
    a soft pad, 93 for a stiff one) drawn by ``pad_rng``.

    Parameters
    ----------
    rng, pad_rng : numpy.random.Generator
    foundation_modulus : float
        Equivalent modulus k of Eq. (8) [N/m^2].
    """
    a = rng.uniform(0.55, 0.75)
    k_series = foundation_modulus * a
    kp = max(rng.uniform(60e6, 300e6), 1.5 * k_series)
    return a, kp, 1.0 / (1.0 / k_series - 1.0 / kp), pad_rng.uniform(40e3, 100e3)


def sleeper_track(spacing, pad_stiffness, ballast_stiffness, pad_damping, **kwargs):
    """The two-layer track of ``DISCRETE_TRACK_PARAMETERS`` on the supports of
    :func:`sleeper_supports` (its four values, in its order), with ``kwargs``
    (ballast damping, sleeper position and mass, gaps) as for
    :class:`~trackid.dynamics.discrete.DiscreteSupportTrack`."""
    return DiscreteSupportTrack.from_parameters(
        DISCRETE_TRACK_PARAMETERS, sleeper_spacing=spacing, pad_stiffness=pad_stiffness,
        ballast_stiffness=ballast_stiffness, pad_damping=pad_damping, **kwargs)


def at_spacing(track, spacing_m):
    """``track`` on sleepers ``spacing_m`` [m] apart, the same per metre; at 0
    its supports smeared along the rail (the one-beam track, the record's twin
    without the sleepers)."""
    return track.equivalent_one_beam() if spacing_m == 0 else track.at_spacing(spacing_m)


def track_grid(rng, foundation_modulus, pad_rng):
    """A two-layer track whose track grid rings on the ballast, parameters drawn by ``rng``.

    Rail (60 kg/m) on pads and ballast of :func:`sleeper_supports`; each rail
    seat carries half a sleeper (120-160 kg) and the ballast mass that moves
    with it (300-1600 kg; seeds/003 Table 1 lumps 1400 kg), and a dashpot of
    3-15 % of critical damping of that mass on the ballast spring.

    Parameters
    ----------
    rng, pad_rng : numpy.random.Generator
        As for :func:`sleeper_supports`.
    foundation_modulus : float
        Equivalent modulus k of Eq. (8) [N/m^2].

    Returns
    -------
    trackid.dynamics.discrete.DiscreteSupportTrack
    """
    a, kp, kb, cp = sleeper_supports(rng, foundation_modulus, pad_rng)
    mass = rng.uniform(120.0, 160.0) + rng.uniform(300.0, 1600.0)
    zeta = rng.uniform(0.03, 0.15)
    rail = DISCRETE_TRACK_PARAMETERS["rail_mass_per_length"] * a
    return sleeper_track(a, kp, kb, cp, sleeper_mass=mass,
                         ballast_damping=2 * zeta * np.sqrt(kb * (mass + rail)),
                         sleeper_x0_m=rng.uniform(0.0, a))


def track_grid_frequency_hz(track, *, wheel_mass_kg=UNSPRUNG_MASS_KG, f_min_hz=5.0,
                            f_max_hz=200.0, step_hz=0.25):
    """Frequency of the track grid under a wheel: the lowest peak of the point receptance [Hz].

    |u(omega)| at x = 0 under a unit harmonic force there, from
    (K - omega^2 M + i omega C) u = f of the discretised track with the
    wheel's unsprung mass resting on the rail at x = 0 (the wheel and the
    track grid bounce together on the ballast, the P2 mode), searched upward
    from ``f_min_hz``; the rail's own resonance on the pads lies higher.

    Parameters
    ----------
    track : trackid.dynamics.discrete.DiscreteSupportTrack
    wheel_mass_kg : float
        Unsprung mass on the rail [kg] (Table 1 of seeds/000: 1000 kg).
    """
    d = track.discretise(core_m=(-10.0, 10.0), dx_m=0.1, absorbing_length_m=10.0)
    sensor = d.rail_dof[np.argmin(np.abs(d.x_rail))]
    mass = d.mass.copy()
    mass[sensor] += wheel_mass_kg
    kd = d.stiffness_band.shape[0] - 1
    stiffness = general_band(d.stiffness_band)
    pads = 0.0 if d.coupling_damping_band is None else general_band(d.coupling_damping_band)
    force = np.zeros(d.n_dof)
    force[sensor] = 1.0
    freqs = np.arange(f_min_hz, f_max_hz, step_hz)
    amp = []
    for w in 2 * np.pi * freqs:
        a = stiffness + 1j * w * pads
        a[kd] += -w * w * mass + 1j * w * d.damping
        amp.append(abs(linalg.solve_banded((kd, kd), a, force)[sensor]))
    amp = np.array(amp)
    peaks = np.flatnonzero((amp[1:-1] > amp[:-2]) & (amp[1:-1] >= amp[2:])) + 1
    return float(freqs[peaks[0] if peaks.size else np.argmax(amp)])
