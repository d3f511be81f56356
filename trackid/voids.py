"""Void zone from synchronous sensors: loads from the sound track, the void from the forward model.

Over a void the static line of Eq. (10) is close to degenerate (a deeper void
with a shorter L and larger loads fits the top of the basin almost as well as
the truth), and it is also the wrong physics: the rail spans the open void,
the unsprung masses drop into it and ring it, and the basin widens. This
module identifies the void with the forward model of Eq. (1)-(6) itself:
the one-beam track with the bilinear support of Eq. (1) over a void zone of
depth z_void between ``start_m`` and ``end_m``, a foundation modulus
k = 4 EI / L^4 (Eq. 8) for the voided zone, and the wheel loads and passage
of the joint Eq. (10) fit held (they come from the channels the elastic line
describes: the reference zone). Its parameters (L, the depth or, from three
sensors on, a depth at each end, the void's centre and length) are fitted to
every voided channel at once by ``scipy.optimize.least_squares``, one
simulation per evaluation.

What the sensors allow is stated with the answer: the depth and the
voided-zone stiffness come with standard errors from every sensor over the
void, the extent (start, end) only when at least two sensors are over the void
and the standard errors say that they pin both ends down. From a single sensor
the ends would rest on the model's assumed shape alone, with no second
measurement to confirm them. A gap the rail never closes gives a lower bound
on the depth, not a depth.

References
----------
.. [1] seeds/000, Eq. (1)-(6) and (8); Section 4 (case 2: void 3.06 mm, its
   length estimated at 2.5-3.0 m from the wavelength of the basin) and
   conclusion 5 (multi-point measurement for void diagnostics).
"""
from dataclasses import dataclass, field
from functools import partial

import numpy as np
from scipy import optimize

from . import elastic
from .diagnose import parameter_covariance
from .dynamics import void_zone
from .identify import on_bound
from .verify import one_beam_track, simulate_at_sensors
from .workers import available_cores, process_pool

#: Mesh and time step of the forward model inside the fit [m], [s]: coarser than the
#: generators' 0.05 m and 1e-4 s; halving the step moved the fitted depth by < 0.001 mm.
FIT_DX_M = 0.1
FIT_DT_S = 4e-4
#: Track modelled beyond the outermost voided sensors, on each side [m]; the
#: void must lie inside.
WINDOW_MARGIN_M = 3.5
#: Relative step of the forward differences (of max(1, |x|) in the parameters' units).
DIFF_STEP = 1e-2
#: Samples within this distance of an axle enter the fit [m].
SAMPLE_MARGIN_M = 3.0
#: Every k-th sample enters, k the smallest step of at least this much train travel [m].
SAMPLE_SPACING_M = 0.03
#: A standard error below this means the record does not depend on the depth at
#: all (a zero Jacobian column, the rail never reaching the gap) [mm].
SE_FLOOR_MM = 1e-6
#: z_void is reported as identified when its standard error is below this [mm].
DEPTH_SE_LIMIT_MM = 0.1
#: Voided sensors from which a depth profile (linear along the void) is fitted.
MIN_SENSORS_FOR_PROFILE = 3
#: The depth at an end of a linear profile is kept when its standard error is below this [mm].
PROFILE_SE_LIMIT_MM = 0.25
#: An end of the void is reported when its standard error is below this [m].
EXTENT_SE_LIMIT_M = 0.25
#: A channel whose Eq. (10) z_void exceeds this sees a void [m] (the paper's
#: settled reference track shows 0.06-0.1 mm).
VOID_CHANNEL_Z_M = 0.2e-3
#: Bounds of (L [m], depth [mm], centre [m], length [m]).
LOWER = (0.3, 0.0, -np.inf, 0.3)
UPPER = (2.0, 15.0, np.inf, 8.0)


@dataclass(frozen=True)
class VoidFit:
    """The void zone identified with the forward model.

    Attributes
    ----------
    record : str
    channels : tuple of str
        The voided channels fitted.
    sensor_x_m : tuple of float
        Their positions [m].
    reference : tuple of str
        Channels the loads and passage came from.
    L_m, L_se_m : float
        Characteristic length of the voided zone's foundation [m].
    depth_m, depth_se_m : float
        Void depth z_void [m], the mean over the extent for a linear profile.
    start_m, start_se_m, end_m, end_se_m : float
        Void extent along the track [m] (positions of ``sensor_x_m``).
    extent_identified : bool
        Whether the sensors pin both ends down (standard errors below
        :data:`EXTENT_SE_LIMIT_M`).
    extent_reason : str
        Why not, in words, or what the extent rests on.
    rms_residual_m : dict
        Per channel, RMS of measured minus simulated [m], fitted samples.
    eq10_rms_residual_m : dict
        Per channel, the same for the Eq. (10) fit.
    n_simulations : int
    profile : str
        ``"constant"`` or ``"linear"`` depth along the void.
    depth_start_m, depth_start_se_m, depth_end_m, depth_end_se_m : float
        Depth at each end of the void [m] (equal for a constant profile).
    depth_identified : bool
        Whether the standard error of the depth is below :data:`DEPTH_SE_LIMIT_MM`.
    depth_lower_bound_m : float
        When the rail never closes the gap: the deepest deflection measured
        over the void, which the depth is at least [m] (NaN otherwise).
    correlation : numpy.ndarray
        Of (L, depth at start, depth at end, mean depth, start, end).
    ei : float
    """

    record: str
    channels: tuple
    sensor_x_m: tuple
    reference: tuple
    L_m: float
    L_se_m: float
    depth_m: float
    depth_se_m: float
    start_m: float
    start_se_m: float
    end_m: float
    end_se_m: float
    extent_identified: bool
    extent_reason: str
    rms_residual_m: dict
    eq10_rms_residual_m: dict
    n_simulations: int
    ei: float
    profile: str = "constant"
    depth_start_m: float = float("nan")
    depth_start_se_m: float = float("nan")
    depth_end_m: float = float("nan")
    depth_end_se_m: float = float("nan")
    depth_identified: bool = True
    depth_lower_bound_m: float = float("nan")
    warnings: tuple = ()
    notes: tuple = ()
    correlation: np.ndarray = field(default=None, repr=False)
    curves: dict = field(default=None, repr=False)

    @property
    def length_m(self):
        return self.end_m - self.start_m

    @property
    def stiffness_N_per_m(self):
        """Rail-level stiffness of the voided zone's foundation, 8 EI / L^3 [N/m]."""
        return float(elastic.rail_stiffness(self.ei, self.L_m))

    def to_dict(self):
        ext = ({"start_m": self.start_m, "start_se_m": self.start_se_m,
                "end_m": self.end_m, "end_se_m": self.end_se_m,
                "length_m": self.length_m}
               if self.extent_identified else None)
        profile = ({"depth_start_mm": self.depth_start_m * 1e3,
                    "depth_start_se_mm": self.depth_start_se_m * 1e3,
                    "depth_end_mm": self.depth_end_m * 1e3,
                    "depth_end_se_mm": self.depth_end_se_m * 1e3}
                   if self.profile == "linear" else None)
        return {"schema": "trackid.void/1", "record": self.record,
                "model": f"one-beam forward model, Eq. (1)-(6), void zone of {self.profile} depth",
                "depth_profile": profile,
                "channels": list(self.channels), "sensor_x_m": list(self.sensor_x_m),
                "loads_from": list(self.reference),
                "z_void_mm": self.depth_m * 1e3 if self.depth_identified else None,
                "z_void_se_mm": self.depth_se_m * 1e3 if self.depth_identified else None,
                "z_void_identified": self.depth_identified,
                "z_void_lower_bound_mm": (None if np.isnan(self.depth_lower_bound_m)
                                          else self.depth_lower_bound_m * 1e3),
                "L_m": self.L_m, "L_se_m": self.L_se_m,
                "stiffness_kN_per_mm": self.stiffness_N_per_m * 1e-6,
                "extent": ext, "extent_reason": self.extent_reason,
                "rms_residual_mm": {k: v * 1e3 for k, v in self.rms_residual_m.items()},
                "eq10_rms_residual_mm": {k: v * 1e3 for k, v in self.eq10_rms_residual_m.items()},
                "n_simulations": self.n_simulations, "warnings": list(self.warnings),
                "notes": list(self.notes)}


def voided_channels(fit):
    """Channels of a fit that see a void, and those the loads came from.

    A channel sees a void when the elastic line does not describe it (its
    Eq. (10) residual exceeds the noise several times; a joint fit then took
    the loads from other channels) or when its Eq. (10) z_void exceeds
    :data:`VOID_CHANNEL_Z_M`.

    Returns
    -------
    voided, reference : list of str
    """
    voided = [c.name for c in fit.channels if c.name not in fit.loads_from
              or not c.describes_record or c.summary.z_void_m > VOID_CHANNEL_Z_M]
    return voided, [c for c in fit.loads_from if c not in voided]


def fit_void(fit, record, train, *, channels=None, profile=None, params="paper-table1",
             dt=FIT_DT_S, dx=FIT_DX_M, workers=None, progress=None):
    """Identify the void zone under ``channels`` with the forward model, loads held.

    Parameters
    ----------
    fit : trackid.identify.FitResult
        The joint Eq. (10) fit of ``record`` (loads, passage, zero lines).
    record : trackid.record.Record
    train : trackid.trains.Train
    channels : list of str, optional
        Voided channels to fit; default :func:`voided_channels`.
    profile : {"constant", "linear"}, optional
        Depth along the void: one depth, or a depth at each end varying
        linearly between them; default linear from
        :data:`MIN_SENSORS_FOR_PROFILE` voided sensors on, else constant.
    params : str or dict
        Track mass and damping of the forward model.
    dt, dx : float
        Time step [s] and mesh size [m] of the forward model.
    workers : int, optional
        Processes running the simulations of a finite-difference Jacobian side
        by side; default one per core, 1 to run them in this process.
    progress : callable, optional
        Called with a short line after each simulation.

    Returns
    -------
    VoidFit

    Raises
    ------
    ValueError
        When the record has no channel over a void.
    """
    voided, reference = voided_channels(fit)
    names = list(channels) if channels else voided
    if not names:
        raise ValueError(f"{record.source}: no channel sees a void (every Eq. (10) z_void is below "
                         f"{VOID_CHANNEL_Z_M * 1e3:g} mm and the elastic line describes every channel)")
    by_name = {c.name: c for c in fit.channels}
    xs = np.array([by_name[c].sensor_x_m for c in names])
    samples, measured = _samples(fit.passage, record, [by_name[c] for c in names])
    loads = np.array([a.wheel_load_N for a in fit.axles])
    window = (xs.min() - WINDOW_MARGIN_M, xs.max() + WINDOW_MARGIN_M)
    profile = profile or ("linear" if len(names) >= MIN_SENSORS_FOR_PROFILE else "constant")
    linear = profile == "linear"
    count = [0]
    run = partial(_simulate_void, ei=fit.ei, params=params, train=train, passage=fit.passage,
                  loads=loads, sensor_x_m=xs, times=[record.time[i] for i in samples],
                  dt=dt, dx=dx, window_m=window)

    def void_of(theta):
        """(depth at start [m], start [m], end [m], depth at end [m]) of a parameter vector,
        as :func:`trackid.verify.one_beam_track` takes a void."""
        d0, d1 = (theta[1], theta[2]) if linear else (theta[1], theta[1])
        centre, length = theta[-2:]
        start, end = np.clip([centre - length / 2, centre + length / 2], *window)
        return d0 * 1e-3, start, end, d1 * 1e-3

    def residuals_mm(thetas):
        """Measured minus simulated [mm], one simulation per parameter vector (in parallel)."""
        voids = [void_of(th) for th in thetas]
        args = ([th[0] for th in thetas], voids)
        outs = list(pool.map(run, *args)) if pool else list(map(run, *args))
        for th, (d0, a, b, d1) in zip(thetas, voids):
            count[0] += 1
            if progress:
                progress(f"simulation {count[0]}: L {th[0]:.3f} m, z_void {d0 * 1e3:.2f}"
                         + (f"..{d1 * 1e3:.2f}" if linear else "") + f" mm, void {a:+.2f}..{b:+.2f} m")
        return [np.concatenate([(z - m) * 1e3 for z, m in zip(measured, out)]) for out in outs]

    last = {}

    def residual_mm(theta):
        last["x"], last["r"] = np.array(theta), residuals_mm([theta])[0]
        return last["r"]

    def jacobian(theta, lower, upper):
        """Forward differences, the perturbed simulations run side by side (steps as
        scipy's 2-point scheme: 1 % of max(1, |x|), turned back inside the bounds)."""
        f0 = last["r"] if np.array_equal(last.get("x"), theta) else residual_mm(theta)
        h = DIFF_STEP * np.maximum(1.0, np.abs(theta))
        h = np.where(theta + h > upper, -h, h)
        shifted = [theta + np.eye(theta.size)[k] * h[k] for k in range(theta.size)]
        return np.column_stack([(f - f0) / hk for f, hk in zip(residuals_mm(shifted), h)])

    def solve(starts):
        """Least squares from the best of ``starts`` (L, depth, centre, length); the
        solution, its bounds, and the map T to (L, depth at start, at end, mean, start, end)."""
        pick = [0, 1, 1, 2, 3] if linear else [0, 1, 2, 3]
        lower, upper = np.array(LOWER, float)[pick], np.array(UPPER, float)[pick]
        lower[-2], upper[-2] = window[0] + 0.15, window[1] - 0.15
        starts = [np.clip(np.asarray(t)[pick], lower + 1e-9, upper - 1e-9) for t in starts]
        costs = [float(r @ r) for r in residuals_mm(starts)]
        theta0 = starts[int(np.argmin(costs))]
        sol = optimize.least_squares(residual_mm, theta0, bounds=(lower, upper),
                                     jac=lambda t: jacobian(t, lower, upper),
                                     x_scale=np.array([0.05, 0.3, 0.2, 0.2])[pick],
                                     xtol=1e-3, ftol=1e-4, max_nfev=40)
        T = np.zeros((6, sol.x.size))
        T[0, 0] = 1
        T[1, 1], T[2, 2 if linear else 1] = 1, 1
        T[3] = 0.5 * (T[1] + T[2])
        T[4, -2:], T[5, -2:] = (1, -0.5), (1, 0.5)
        cov = T @ parameter_covariance(sol.jac, sol.fun) @ T.T
        return sol, lower, upper, T @ sol.x, cov

    pool = _pool(workers)
    try:
        # a few void lengths, one simulation each: from too short a void the rail
        # never closes the gap and the depth has no gradient to follow
        sol, lower, upper, est, cov = solve(_starts(fit, names, measured, xs))
        notes = []
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))
        if linear and not all(SE_FLOOR_MM < e <= PROFILE_SE_LIMIT_MM for e in se[1:3]):
            notes.append(f"depth profile not identified (standard errors {se[1]:.2g} and {se[2]:.2g} mm "
                         "at the ends): one depth fitted")
            linear, profile = False, "constant"
            sol, lower, upper, est, cov = solve([[est[0], est[3], 0.5 * (est[4] + est[5]),
                                                  est[5] - est[4]]])
            se = np.sqrt(np.maximum(np.diag(cov), 0.0))
        best = run(est[0], void_of(sol.x))
    finally:
        if pool:
            pool.shutdown()
    L, d0, d1, depth_mm, start, end = est
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov / np.outer(se, se)
    curves = dict(zip(names, zip(samples, measured, best)))
    per = np.cumsum([0] + [len(m) for m in measured])
    rms = {c: float(np.sqrt(np.mean(sol.fun[per[k]:per[k + 1]] ** 2))) * 1e-3
           for k, c in enumerate(names)}
    eq10 = {c: by_name[c].summary.rms_residual_m for c in names}
    identified, reason = extent_identifiability(se[4], se[5], xs)
    warnings = []
    # the simulated rail must close the fitted gap by more than the depth's tolerance
    # somewhere at the sensors: a rail that only touches it leaves the same record as
    # one that never reaches it, and then any deeper gap fits as well
    gap_mm = void_zone(start_m=start, end_m=end, depth_m=d0, depth_end_m=d1).depth_at(xs)
    closes = any(np.any(sim > (g + DEPTH_SE_LIMIT_MM) * 1e-3)
                 for (_, _, sim), g in zip(curves.values(), gap_mm))
    depth_identified = bool(closes and SE_FLOOR_MM < se[3] <= DEPTH_SE_LIMIT_MM)
    bound = float("nan")
    if not closes:
        bound = max(float(np.max(m)) for m in measured)
        warnings.append(f"z_void is not identified: the rail does not close the gap at the sensors "
                        f"under these loads, so any depth of at least {bound * 1e3:.2f} mm (the "
                        "deepest deflection measured over the void) fits")
    elif not depth_identified:
        warnings.append(f"z_void is not identified (standard error {se[3]:.2g} mm): the depth "
                        "trades against the extent; more sensors along the void would separate them")
    if not reference:
        warnings.append("no channel outside the void: the loads come from the voided channel(s) "
                        "themselves, where loads, L and z_void trade off; add a sensor in sound track "
                        "8-10 m away (the paper's reference zone)")
    if not sol.success:
        warnings.append(f"the forward-model fit stopped without converging: {sol.message}")
    names_p = ["L", "z_void"] + (["z_void at the end"] if linear else []) + ["centre", "void length"]
    for k, name in enumerate(names_p):
        if name != "centre" and on_bound(sol.x[k], lower[k], upper[k]):
            warnings.append(f"{name} at its bound {sol.x[k]:.3g}: outside what the model allows")
    return VoidFit(record.source, tuple(names), tuple(map(float, xs)), tuple(reference),
                   float(L), float(se[0]), float(depth_mm) * 1e-3, float(se[3]) * 1e-3,
                   float(start), float(se[4]), float(end), float(se[5]), identified, reason,
                   rms, eq10, count[0], fit.ei, profile, float(d0) * 1e-3, float(se[1]) * 1e-3,
                   float(d1) * 1e-3, float(se[2]) * 1e-3, depth_identified, bound,
                   tuple(warnings), tuple(notes), corr, curves)


def _simulate_void(L_m, void, *, ei, params, train, passage, loads, sensor_x_m, times, dt, dx,
                   window_m):
    """The voided track's deflection at the sensors (module level: worker processes run it)."""
    track = one_beam_track(L_m, ei=ei, params=params, void=void)[0]
    return simulate_at_sensors(track, train, passage, loads, sensor_x_m, times, dt=dt, dx=dx,
                               window_m=window_m, margin_m=WINDOW_MARGIN_M)


def _pool(workers):
    """A process pool of ``workers`` (default: the cores), or None to run in this process
    (also where processes cannot be started, e.g. inside a daemonic worker)."""
    n = available_cores() if workers is None else int(workers)
    if n <= 1:
        return None
    try:
        return process_pool(n)
    except (OSError, ValueError):
        return None


def extent_identifiability(start_se_m, end_se_m, sensor_x_m, *, limit_m=EXTENT_SE_LIMIT_M):
    """Whether the void's ends are pinned down, and why (not).

    Parameters
    ----------
    start_se_m, end_se_m : float
        Standard errors of the fitted ends [m].
    sensor_x_m : array_like
        Positions of the voided sensors [m].

    Returns
    -------
    identified : bool
    reason : str
    """
    n = len(sensor_x_m)
    worst = max(start_se_m, end_se_m)
    if n < 2:
        return False, ("one sensor over the void: where the void starts and ends would rest only on the "
                       "shape the model assumes (constant depth, uniform foundation, Table 1 mass and "
                       "damping), with no second measurement to confirm it (on hanging-sleeper records "
                       "the single sensor's ends were 0.17 m off while their standard errors said "
                       "0.03 m); place three or more sensors along the void, about 1 m apart, to bound it")
    if not worst <= limit_m:
        return False, (f"the {n} sensors over the void leave its ends uncertain (standard error "
                       f"{worst:.2f} m > {limit_m:g} m); add sensors towards the ends")
    return True, f"both ends bounded by {n} sensors over the void (standard errors <= {worst:.2f} m)"


def _samples(passage, record, channel_fits):
    """Per channel, the sample indices fitted and the measured deflection there,
    its zero line removed [m]."""
    step = max(1, int(np.ceil(SAMPLE_SPACING_M * record.sampling_rate_hz / passage.speed_m_s)))
    samples, measured = [], []
    for c in channel_fits:
        z = record.channels[c.name]
        near = (np.min(np.abs(passage.relative_positions(record.time, c.sensor_x_m)), axis=1)
                <= SAMPLE_MARGIN_M)
        # the fit's usable samples: valid, finite and no isolated spike
        rows = np.flatnonzero(near & c.usable)[::step]
        samples.append(rows)
        measured.append(z[rows] - c.zero_offset_m)
    return samples, measured


def _starts(fit, names, measured, xs):
    """Starts of (L, depth [mm], centre, length) from the Eq. (10) results.

    The depth is the voided channels' excess peak deflection over what the
    sound zone's line gives with the same loads; the void is centred on the
    sensors weighted by that excess and spans them plus one, two or four
    sleeper bays.
    """
    sound = [c.summary.L_m for c in fit.channels if c.name in fit.loads_from and c.name not in names]
    L = float(np.median(sound)) if sound else 0.7
    peak_load = max(a.wheel_load_N for a in fit.axles)
    line_peak = float(elastic.peak_deflection(peak_load, fit.ei, L))
    excess = np.array([max(np.percentile(m, 99.5) - line_peak, 1e-5) for m in measured])
    centre = float(np.average(xs, weights=excess))
    return [np.array([L, float(excess.max()) * 1e3, centre, float(np.ptp(xs)) + extra])
            for extra in (0.6, 1.2, 2.4)]


def format_void(v):
    """The void fit as readable lines (units in the text)."""
    lines = [f"record   {v.record}",
             f"model    one-beam forward model, Eq. (1)-(6), void of {v.profile} depth; wheel loads "
             f"and passage from {', '.join(v.reference) or 'the voided channels (no reference)'}",
             f"sensors  {', '.join(f'{c} at {x:+.2f} m' for c, x in zip(v.channels, v.sensor_x_m))}",
             (f"z_void   {v.depth_m * 1e3:.3f} +- {v.depth_se_m * 1e3:.3f} mm"
              + (f" (mean; {v.depth_start_m * 1e3:.2f} +- {v.depth_start_se_m * 1e3:.2f} mm at the "
                 f"start, {v.depth_end_m * 1e3:.2f} +- {v.depth_end_se_m * 1e3:.2f} mm at the end)"
                 if v.profile == "linear" else
                 f" (one depth: a profile needs {MIN_SENSORS_FOR_PROFILE} or more sensors along "
                 "the void)") if v.depth_identified else
              "z_void   not identified" + (f": at least {v.depth_lower_bound_m * 1e3:.2f} mm"
                                           if np.isfinite(v.depth_lower_bound_m) else "")),
             f"L        {v.L_m:.3f} +- {v.L_se_m:.3f} m  (voided zone: "
             f"{v.stiffness_N_per_m * 1e-6:.1f} kN/mm)"]
    if v.extent_identified:
        lines.append(f"extent   {v.start_m:+.2f} +- {v.start_se_m:.2f} m .. {v.end_m:+.2f} +- "
                     f"{v.end_se_m:.2f} m  (length {v.length_m:.2f} m)")
    else:
        lines.append("extent   not reported: " + v.extent_reason)
    lines.append("residual " + ", ".join(
        f"{c} {v.rms_residual_m[c] * 1e3:.4f} mm (Eq. 10: {v.eq10_rms_residual_m[c] * 1e3:.4f} mm)"
        for c in v.channels) + f"  [{v.n_simulations} simulations]")
    lines += [f"note     {n}" for n in v.notes] + [f"warning  {w}" for w in v.warnings]
    return "\n".join(lines)


def plot_void(v, record, path=None):
    """Measured and simulated deflection per voided sensor, and the void along the track."""
    import matplotlib.pyplot as plt

    from .plotting import finish

    n = len(v.channels)
    fig, axes = plt.subplots(n + 1, 1, figsize=(9, 2.2 * (n + 1)), squeeze=False)
    axes = axes[:, 0]
    for ax, c in zip(axes, v.channels):
        rows, measured, simulated = v.curves[c]
        t = record.time[rows]
        ax.plot(t, measured * 1e3, ".", ms=1.5, color="0.5", label="measured")
        ax.plot(t, simulated * 1e3, ".", ms=1.0, color="C2", label="forward model, fitted void")
        ax.invert_yaxis()
        ax.set_ylabel(f"{c} [mm]")
        ax.set_title(f"{c} at {v.sensor_x_m[v.channels.index(c)]:+.2f} m: residual RMS "
                     f"{v.rms_residual_m[c] * 1e3:.3f} mm", fontsize=8)
    axes[0].legend(loc="lower right", fontsize=7, markerscale=6)
    axes[n - 1].set_xlabel("time [s]")
    ax = axes[-1]
    depth = np.array([v.depth_start_m, v.depth_end_m]) * 1e3
    if v.extent_identified:
        ax.fill_between([v.start_m, v.end_m], 0, depth, color="C3", alpha=0.3,
                        label=f"void, mean {v.depth_m * 1e3:.2f} mm")
        for x, se in ((v.start_m, v.start_se_m), (v.end_m, v.end_se_m)):
            ax.axvspan(x - 2 * se, x + 2 * se, color="C3", alpha=0.15)
    else:   # the model's extent, drawn as an outline: the sensors do not confirm it
        ax.plot([v.start_m, v.start_m, v.end_m, v.end_m], [0, depth[0], depth[1], 0],
                color="C3", ls="--", label=f"void {v.depth_m * 1e3:.2f} mm (extent not identified)")
    for x in v.sensor_x_m:
        ax.axvline(x, color="k", lw=0.8, ls=":")
    ax.invert_yaxis()
    ax.set_xlabel("track position [m] (sensors dotted" + ("" if v.extent_identified else
                                                           "; extent not identified") + ")")
    ax.set_ylabel("z_void [mm]")
    ax.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    return finish(fig, path)
