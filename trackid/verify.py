"""Check a fitted answer against the forward model (``trackid verify``).

The static fit of Eq. (10) gives wheel loads, L, z_void and the passage
kinematics. :func:`verify_fit` runs the dynamic one-beam model of
Eq. (1)-(6) with those parameters (foundation modulus k = 4 EI / L^4 from the
fitted L, the track mass and damping of a named parameter set, a void zone of
the fitted depth where the fit found one), samples it at the sensor like the
LVDT, and compares it with the measurement. The residual says what the
simulation gets wrong; :mod:`trackid.diagnose` explains it.
"""
from dataclasses import dataclass, field

import numpy as np

from . import elastic
from .dynamics import OneBeamTrack, simulate_passage, void_zone
from .params import TRACK_PARAMETERS
from .trains import reversed_train

#: A fitted z_void below this is a settlement of the reference track (the paper
#: finds 0.06-0.1 mm there), not a void to put into the forward model [m].
VOID_THRESHOLD_M = 0.2e-3
#: Void length assumed when the record cannot tell it (seeds/000 Section 4
#: estimates 2.5-3.0 m for its case 2) [m].
VOID_LENGTH_DEFAULT_M = 3.0
#: Track around the axles over which the residual is compared [m].
COMPARE_MARGIN_M = 3.0


@dataclass(frozen=True)
class VerifyResult:
    """Measured against simulated deflection at the sensor.

    Attributes
    ----------
    fit : trackid.identify.FitResult
    time_s, measured_m, simulated_m : numpy.ndarray
        Record times, measured (zero line removed) and simulated deflection [m].
    compared : numpy.ndarray of bool
        Samples within ``COMPARE_MARGIN_M`` of an axle, where the RMS is taken.
    track : dict
        The forward model's parameters (SI).
    worst : list of dict
        The axles whose surroundings the simulation misses most.
    channel : str
        The channel compared.
    """

    fit: object
    time_s: np.ndarray
    measured_m: np.ndarray
    simulated_m: np.ndarray
    compared: np.ndarray
    track: dict
    worst: list = field(default_factory=list)
    channel: str = None

    @property
    def residual_m(self):
        return self.measured_m - self.simulated_m

    @property
    def rms_m(self):
        r = self.residual_m[self.compared]
        return float(np.sqrt(np.nanmean(r ** 2)))

    @property
    def peak_residual(self):
        """(time [s], residual [m]) of the largest residual."""
        r = np.where(self.compared, np.abs(self.residual_m), -np.inf)
        i = int(np.nanargmax(r))
        return float(self.time_s[i]), float(self.residual_m[i])

    def to_dict(self):
        t_peak, r_peak = self.peak_residual
        return {"schema": "trackid.verify/1", "record": self.fit.record,
                "channel": self.channel, "train": self.fit.train,
                "model": "one-beam, Eq. (1)-(6)",
                "track": {"ei_MN_m2": self.track["ei"] * 1e-6,
                          "foundation_modulus_MN_per_m2": self.track["foundation_modulus"] * 1e-6,
                          "foundation_damping_MN_s_per_m2": self.track["foundation_damping"] * 1e-6,
                          "mass_per_length_kg_per_m": self.track["mass_per_length"],
                          "void": self.track["void"]},
                "rms_residual_mm": self.rms_m * 1e3,
                "fit_rms_residual_mm": self.fit.channel_fit(self.channel).rms_residual_m * 1e3,
                "max_residual": {"time_s": t_peak, "residual_mm": r_peak * 1e3},
                "worst_axles": self.worst}


def one_beam_track(L_m, *, ei, params="paper-table1", void=None):
    """One-beam track of Eq. (1)-(6), optionally with a void zone.

    Parameters
    ----------
    L_m : float
        Characteristic length of the foundation, Eq. (8): k = 4 EI / L^4 [m].
    ei : float
        Rail bending stiffness [N m^2].
    params : str or dict
        Named set of :data:`trackid.params.TRACK_PARAMETERS` (or a dict) giving
        the track mass and foundation damping (SI).
    void : tuple of float, optional
        (depth, start, end[, depth at the end]) of a void zone: z_void of
        Eq. (1) [m] between two track positions [m], constant or varying
        linearly to the depth at the end [m].

    Returns
    -------
    track : trackid.dynamics.OneBeamTrack
    params : dict
        Its parameters (SI).
    """
    p = dict(TRACK_PARAMETERS[params] if isinstance(params, str) else params)
    p["ei"] = ei
    p["foundation_modulus"] = float(elastic.foundation_modulus(ei, L_m))
    gap = None
    if void is not None and max(void[0], void[-1]) > 0:
        gap = void_zone(start_m=void[1], end_m=void[2], depth_m=void[0],
                        depth_end_m=void[3] if len(void) > 3 else None)
    return OneBeamTrack.from_parameters(p, void_depth=gap), p


def forward_track(fit, *, channel=None, params="paper-table1", void_length_m=VOID_LENGTH_DEFAULT_M):
    """The one-beam track with a channel's fitted foundation and, if found, a void zone.

    Parameters
    ----------
    fit : trackid.identify.FitResult
    channel : str, optional
        The channel whose L and z_void set the track (default the fit's first).
    params : str or dict
        Named set or dict supplying the track mass and damping (SI).
    void_length_m : float
        Length of the void zone centred on the channel's sensor [m].

    Returns
    -------
    track : trackid.dynamics.OneBeamTrack
    described : dict
        Its parameters (SI), for reports; the void's ends are track positions [m].
    """
    c = fit.channel_fit(channel)
    depth = c.summary.z_void_m
    void = None
    if depth > VOID_THRESHOLD_M:
        void = {"start_m": c.sensor_x_m - 0.5 * void_length_m,
                "end_m": c.sensor_x_m + 0.5 * void_length_m,
                "depth_mm": depth * 1e3, "length_assumed": True}
    track, p = one_beam_track(c.summary.L_m, ei=fit.ei, params=params,
                              void=None if void is None else (depth, void["start_m"], void["end_m"]))
    return track, {**p, "void": void}


def verify_fit(fit, train, *, channel=None, params="paper-table1",
               void_length_m=VOID_LENGTH_DEFAULT_M, dt=2e-4, dx=0.05):
    """Simulate one channel of a fit with its fitted parameters and compare.

    The forward model runs with the channel's L and z_void and the shared
    loads and passage, sampled at the channel's own sensor position.

    Parameters
    ----------
    fit : trackid.identify.FitResult
    train : trackid.trains.Train
    channel : str, optional
        Default the fit's first.
    params : str or dict
        Track mass and damping of the forward model.
    void_length_m : float
        Void zone length when the fit finds a void [m].
    dt, dx : float
        Time step [s] and mesh size [m] of the forward model.

    Returns
    -------
    VerifyResult
    """
    c = fit.channel_fit(channel)
    track, described = forward_track(fit, channel=c.name, params=params,
                                     void_length_m=void_length_m)
    p = fit.passage
    t = fit.time_s
    simulated = simulate_at_sensors(track, train, p, [a.wheel_load_N for a in fit.axles],
                                    (c.sensor_x_m,), t, dt=dt, dx=dx)[0]
    rel = p.relative_positions(t, c.sensor_x_m)
    compared = (np.min(np.abs(rel), axis=1) <= COMPARE_MARGIN_M) & c.usable
    return VerifyResult(fit, t, c.measured_m, simulated, compared, described,
                        _worst_axles(fit, rel, c.measured_m - simulated, compared), c.name)


def simulate_at_sensors(track, train, passage, loads_N, sensor_x_m, times_s, *,
                        dt=2e-4, dx=0.05, window_m=None, margin_m=None):
    """Deflection the forward model gives at the sensors, on the record's clock [m].

    The train runs as fitted: in passage order (reversed when it ran rear end
    first), at the passage's speed and acceleration, its first axle passing
    each sensor when the fitted passage says.

    Parameters
    ----------
    track : track model
    train : trackid.trains.Train
    passage : trackid.passage.Passage
    loads_N : numpy.ndarray
        Wheel loads, catalogue order [N].
    sensor_x_m : sequence of float
        Sensor positions, positive in the direction of travel [m].
    times_s : numpy.ndarray or sequence of numpy.ndarray
        Record times [s], one array for all sensors or one per sensor.
    dt, dx : float
        Time step [s] and mesh size [m] of the forward model.
    window_m, margin_m : optional
        Passed to :func:`trackid.dynamics.simulate_passage`.

    Returns
    -------
    list of numpy.ndarray
        Simulated deflection per sensor at its times [m], 0 outside the simulation.
    """
    run, loads = train, np.asarray(loads_N, float)
    if passage.direction == "reverse":
        run, loads = reversed_train(train), loads[::-1]
    xs = np.asarray(sensor_x_m, float)
    first = int(np.argmin(xs))
    t_first = passage.axle_times(xs[first])[0]
    speed = passage.speed_m_s + passage.acceleration_m_s2 * (t_first - passage.t_ref_s)
    extra = {} if margin_m is None else {"margin_m": margin_m, "absorbing_length_m": margin_m}
    sim = simulate_passage(track, run, speed_m_s=speed, acceleration_m_s2=passage.acceleration_m_s2,
                           wheel_loads_N=loads, sensor_x_m=tuple(xs), dt=dt, dx=dx,
                           window_m=window_m, **extra)
    shift = t_first - sim.axle_time_s[0, first]
    times = [times_s] * xs.size if isinstance(times_s, np.ndarray) else list(times_s)
    return [np.interp(tk, sim.time_s + shift, sim.deflection_m[:, k], left=0.0, right=0.0)
            for k, tk in enumerate(times)]


def _worst_axles(fit, rel, resid, compared, n=3):
    """Axles with the largest residual RMS within the elastic line length."""
    nearest = np.argmin(np.abs(rel), axis=1)
    out = []
    for i in range(rel.shape[1]):
        sel = compared & (nearest == i)
        if sel.any():
            r = resid[sel]
            k = int(np.argmax(np.abs(r)))
            out.append({"axle": int(fit.passage.axle_order[i]),
                        "rms_mm": float(np.sqrt(np.mean(r ** 2)) * 1e3),
                        "max_mm": float(r[k] * 1e3),
                        "max_at_m_from_axle": float(rel[np.flatnonzero(sel)[k], i])})
    return sorted(out, key=lambda d: -d["rms_mm"])[:n]


def plot_verify(result, path=None):
    """Measured and simulated deflection at the sensor, residual below."""
    from .plotting import deflection_figure, finish

    t = result.time_s
    fig, ax, axr = deflection_figure()
    ax.plot(t, result.measured_m * 1e3, color="0.55", lw=0.8, label="measured")
    ax.plot(t, result.simulated_m * 1e3, color="C2", lw=1.1,
            label="forward model with the fitted parameters")
    ax.legend(loc="lower right", fontsize=8)
    t_peak, r_peak = result.peak_residual
    ax.set_title(f"{result.fit.record}: residual RMS {result.rms_m * 1e3:.3f} mm, "
                 f"largest {r_peak * 1e3:+.3f} mm at t = {t_peak:.3f} s", fontsize=9)
    axr.plot(t, np.where(result.compared, result.residual_m * 1e3, np.nan), color="k", lw=0.6)
    axr.axvline(t_peak, color="C3", lw=0.8, ls="--")
    axr.set_ylabel("measured - simulated [mm]")
    axr.set_xlabel("time [s]")
    return finish(fig, path)
