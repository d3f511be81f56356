"""Generated records with known parameters, for tests, examples and benchmarks.

:func:`elastic_line_record` superposes the static elastic lines of Eq. (7)-(9)
under a moving train and adds realistic measurement noise (white noise, mains
hum, quantisation). A void of depth z_void is added as a settlement that is
fully closed within the elastic line length of the nearest axle and relaxes
smoothly outside it, which is the picture Eq. (10) fits. Records from the
dynamic model of Eq. (1)-(6) are made by :mod:`trackid.dynamics`.
"""
from dataclasses import replace

import numpy as np

from . import elastic
from .params import EI_UIC60
from .passage import WINDOW_DEFAULT
from .record import Record


#: Named LVDT noise levels of the generated benchmarks [m]: white, mains hum
#: amplitude, ADC step (keywords of :func:`with_lvdt_noise`).
NOISE_LEVELS = {"5um": {"white_m": 5e-6, "hum_m": 2e-6, "quantum_m": 1e-6},
                "15um": {"white_m": 15e-6, "hum_m": 5e-6, "quantum_m": 2e-6}}


def with_lvdt_noise(z, sampling_rate_hz, *, rng, white_m=5e-6, hum_m=0.0, hum_hz=50.0,
                    quantum_m=0.0):
    """A deflection signal as an LVDT channel records it: plus white noise and
    mains hum, rounded to the ADC step [m].

    Parameters
    ----------
    z : numpy.ndarray
        Deflection, sampled at ``sampling_rate_hz`` [m].
    sampling_rate_hz : float
    rng : numpy.random.Generator
        Explicit source of randomness.
    white_m : float
        Standard deviation of the white noise [m].
    hum_m : float
        Amplitude of the mains hum [m], random phase.
    hum_hz : float
        Mains frequency [Hz].
    quantum_m : float
        ADC step [m]; 0 for none.
    """
    n = len(z)
    t = np.arange(n) / sampling_rate_hz
    noisy = (z + white_m * rng.standard_normal(n)
             + hum_m * np.sin(2 * np.pi * hum_hz * t + rng.uniform(0, 2 * np.pi)))
    return noisy if quantum_m <= 0 else np.round(noisy / quantum_m) * quantum_m


def record_with_lvdt_noise(record, *, rng, **levels):
    """The record with every channel as an LVDT records it (:func:`with_lvdt_noise`
    with ``levels``, one draw per channel in channel order)."""
    return replace(record, channels={k: with_lvdt_noise(z, record.sampling_rate_hz, rng=rng, **levels)
                                     for k, z in record.channels.items()})


def elastic_line_record(train, *, speed_m_s, L_m=0.7, wheel_loads_N=None,
                        acceleration_m_s2=0.0, z_void_m=0.0, ei=EI_UIC60,
                        direction="forward", sampling_rate_hz=2400.0, lead_m=15.0,
                        noise_m=5e-6, hum_m=0.0, quantum_m=0.0, seed=0,
                        sensors=None, metadata=None):
    """A record of ``train`` passing one or more sensors, Eq. (7)-(9).

    Parameters
    ----------
    train : trackid.trains.Train
    speed_m_s : float
        Speed when the first axle passes x = 0 [m/s].
    L_m : float or array_like
        Characteristic length [m], one value or one per axle (catalogue order);
        for a per-axle value the sensor sees each axle's own elastic line.
    wheel_loads_N : array_like, optional
        Per axle in catalogue order [N]; default: the catalogue's nominal loads.
    acceleration_m_s2 : float
        Constant acceleration [m/s^2].
    z_void_m : float
        Void depth closed under the loads [m].
    ei : float
        Rail bending stiffness [N m^2].
    direction : {"forward", "reverse"}
    sampling_rate_hz : float
    lead_m : float
        Track length before the first and after the last axle [m].
    noise_m, hum_m, quantum_m : float
        Noise levels, see :func:`with_lvdt_noise` [m]; independent per channel.
    seed : int
        Seed of the noise.
    sensors : dict, optional
        Several synchronous sensors: ``{name: {"x_m": .., "L_m": .., "z_void_m": ..}}``
        (position positive in the direction of travel; L and z_void default to
        the arguments above). Default: one channel ``deflection`` at x = 0.
    metadata : dict, optional
        Extra header keys.

    Returns
    -------
    Record
        The truth in ``metadata`` under ``truth_*`` keys.
    """
    if sensors is None:
        sensors = {"deflection": {"x_m": 0.0}}
    sensors = {name: {"x_m": float(spec.get("x_m", 0.0)), "L_m": spec.get("L_m", L_m),
                      "z_void_m": float(spec.get("z_void_m", z_void_m))}
               for name, spec in sensors.items()}
    pos = train.axle_positions_m
    order = np.arange(len(pos)) if direction == "forward" else np.arange(len(pos))[::-1]
    offsets = np.abs(pos[order] - pos[order[0]])
    F = (train.nominal_wheel_loads_N if wheel_loads_N is None
         else np.asarray(wheel_loads_N, float))[order]
    v, a = speed_m_s, acceleration_m_s2
    xs = [spec["x_m"] for spec in sensors.values()]
    s_start, s_end = min(xs) - lead_m, offsets[-1] + max(xs) + lead_m
    # time runs from the first axle at s_start: speed there from v^2 = v0^2 + 2 a s
    v_start = np.sqrt(max(v * v + 2 * a * s_start, 1e-6))
    t_ref = _time_to(-s_start, v_start, a)
    t = np.arange(0.0, t_ref + _time_to(s_end, v, a), 1.0 / sampling_rate_hz)
    dt = t - t_ref
    s = v * dt + 0.5 * a * dt ** 2
    rng = np.random.default_rng(seed)
    channels = {}
    for name, spec in sensors.items():
        rel = offsets[None, :] + spec["x_m"] - s[:, None]
        z = elastic_line_with_void(rel, F, np.broadcast_to(
            np.asarray(spec["L_m"], float), pos.shape)[order], ei, spec["z_void_m"])
        channels[name] = with_lvdt_noise(z, sampling_rate_hz, rng=rng, white_m=noise_m,
                                         hum_m=hum_m, quantum_m=quantum_m)
    meta = {"train": train.id, "sampling_rate_hz": sampling_rate_hz,
            "generator": "trackid.synth.elastic_line_record",
            "truth_speed_m_s": v, "truth_acceleration_m_s2": a,
            "truth_direction": direction, "truth_ei_MN_m2": ei * 1e-6,
            "truth_noise_mm": noise_m * 1e3, "seed": seed}
    if len(sensors) == 1:
        meta["truth_z_void_mm"] = next(iter(sensors.values()))["z_void_m"] * 1e3
    meta.update(metadata or {})
    x_m = {name: spec["x_m"] for name, spec in sensors.items()} if len(sensors) > 1 else {}
    return Record(time=t, channels=channels,
                  valid={name: np.ones(len(t), bool) for name in channels},
                  sampling_rate_hz=sampling_rate_hz, metadata=meta, sensor_x_m=x_m,
                  source=f"<synthetic {train.id}>")


def elastic_line_with_void(rel, loads_N, L_m, ei, z_void_m):
    """Superposed elastic lines on a settlement closed near the loads [m].

    Parameters
    ----------
    rel : numpy.ndarray
        Sensor minus axle position, shape (n_samples, n_axles) [m].
    loads_N, L_m : numpy.ndarray
        Wheel load [N] and characteristic length [m] per axle.
    ei : float
    z_void_m : float
        The settlement is z_void within the elastic line length of the nearest
        axle (3 pi L / 4) and relaxes over one L beyond it.
    """
    z = (elastic.shape_function(rel, L_m[None, :]) * elastic.peak_deflection(loads_N, ei, L_m)).sum(1)
    if z_void_m:
        d = np.abs(rel)
        near = np.argmin(d, axis=1)
        dn = d[np.arange(len(d)), near]
        reach = WINDOW_DEFAULT * L_m[near]
        z = z + z_void_m * np.where(dn <= reach, 1.0, np.exp(-((dn - reach) / L_m[near]) ** 2))
    return z


def _time_to(s, v, a):
    """Time to travel s at initial speed v and acceleration a [s]."""
    if abs(a) < 1e-12:
        return s / v
    return 2 * s / (v + np.sqrt(max(v * v + 2 * a * s, 0.0)))


def voided_zone_record(train, *, speed_m_s, void, sensors, reference_x_m=-9.0,
                       L_reference_m=0.69, L_void_m=0.72, wheel_loads_N=None, support="one-beam",
                       sleeper_spacing_m=0.6, foundation_damping=0.25e6, noise="5um", seed=0,
                       dt=1e-4, dx=0.05):
    """A reference-zone sensor and sensors over a void, simulated with the dynamic models.

    The data come from the forward models of :mod:`trackid.dynamics`, never
    from Eq. (10): either the one-beam track of Eq. (1)-(6) (the reference
    zone's foundation stiffer than the voided zone's, the boundary halfway
    between them, as in ``data/examples/make_examples.py``) or the rail on
    discrete sleepers (pads, sleeper masses, ballast; seeds/001, 003) whose
    sleepers inside the void hang from the rail with the given gap.

    Parameters
    ----------
    train : trackid.trains.Train
    speed_m_s : float
        Speed at the reference sensor [m/s].
    void : dict
        ``start_m``, ``end_m``, ``depth_m`` [m]; for ``support="sleepers"`` the
        sleepers with their seat inside [start, end) are voided.
    sensors : sequence of float
        Positions of the sensors in the voided zone [m], channels ``v0``, ``v1``...
    reference_x_m : float
        Position of the reference sensor [m], channel ``ref``.
    L_reference_m, L_void_m : float
        Characteristic lengths of the two zones' foundations [m] (one-beam
        track; the sleeper track has one L set by its pads and ballast).
    wheel_loads_N : array_like, optional
        Default: nominal.
    support : {"one-beam", "sleepers"}
    sleeper_spacing_m : float
        a of the sleeper track [m]; a sleeper sits at x = 0.
    foundation_damping : float
        eta of the one-beam track [N s/m^2].
    noise : dict or str
        White, hum and quantum [m] as keys ``white_m``, ``hum_m``, ``quantum_m``,
        or a key of :data:`NOISE_LEVELS`.
    seed : int
    dt, dx : float
        Time step [s] and mesh [m] of the simulation.

    Returns
    -------
    record : trackid.record.Record
    truth : dict
        Loads [N], L and rail-level stiffness of the reference zone, the void.
    """
    from .dynamics import BilinearFoundation, OneBeamTrack, simulate_passage, void_zone
    from .dynamics.discrete import DISCRETE_TRACK_PARAMETERS, DiscreteSupportTrack
    from .params import TRACK_PARAMETERS

    level = NOISE_LEVELS[noise] if isinstance(noise, str) else noise
    gap = void_zone(**void)
    if support == "one-beam":
        p = TRACK_PARAMETERS["paper-table1"]
        k_ref, k_void = (float(elastic.foundation_modulus(p["ei"], L))
                         for L in (L_reference_m, L_void_m))
        boundary = 0.5 * (reference_x_m + min(sensors))
        modulus = lambda x: np.where(np.asarray(x) > boundary, k_void, k_ref)
        track = OneBeamTrack(p["ei"], p["mass_per_length"],
                             BilinearFoundation(modulus, foundation_damping, gap))
        L_ref = L_reference_m
    elif support == "sleepers":
        track = DiscreteSupportTrack.from_parameters(
            DISCRETE_TRACK_PARAMETERS, sleeper_spacing=sleeper_spacing_m, sleeper_gap=gap)
        L_ref = L_void_m = track.characteristic_length_m()
    else:
        raise ValueError(f"support must be 'one-beam' or 'sleepers', got {support!r}")
    xs = (float(reference_x_m),) + tuple(map(float, sensors))
    names = ["ref"] + [f"v{i}" for i in range(len(sensors))]
    sim = simulate_passage(track, train, speed_m_s=speed_m_s, wheel_loads_N=wheel_loads_N,
                           sensor_x_m=xs, dt=dt, dx=dx)
    rec = sim.to_record(names=names, metadata={"generator": f"trackid.synth.voided_zone_record "
                                                            f"({support})", "seed": seed})
    rec = record_with_lvdt_noise(rec, rng=np.random.default_rng(seed), **level)
    ei = TRACK_PARAMETERS["paper-table1"]["ei"]
    truth = {"wheel_loads_N": np.asarray(sim.inputs["wheel_loads_N"]), "L_reference_m": L_ref,
             "stiffness_reference_N_per_m": float(elastic.rail_stiffness(ei, L_ref)),
             "L_void_m": L_void_m, **void, "support": support}
    return replace(rec, source=f"<voided zone, {support}, seed {seed}>"), truth
