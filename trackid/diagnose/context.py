"""The record as the diagnosis' models see it, and its noise.

:class:`Context` holds the analysis samples of one channel (those within
``ANALYSIS_MARGIN_M`` of an axle), the train's axles and the base fit's
kinematics; :func:`context_from_fit` builds it from a ``trackid fit`` result.
The noise level and its lag-1 correlation are read from the quiet samples
before and after the train (:func:`trackid.passage.quiet_samples`,
:func:`trackid.passage.noise_model`).
"""
from dataclasses import dataclass, field, replace

import numpy as np

from ..identify import MAX_LOAD_TO_NOMINAL
from ..passage import (MAX_QUIET_TO_DIFFERENCE_NOISE, noise_level, noise_model, quiet_samples,
                       zero_line_change, zero_line_sides, zero_line_slopes)

#: Samples within this distance of an axle enter the diagnosis [m].
ANALYSIS_MARGIN_M = 3.0
#: Analysis samples are at least this far apart in train travel [m].
ANALYSIS_SPACING_M = 0.02


@dataclass(frozen=True, eq=False)
class Context:
    """The record as the models see it: the analysis samples and the base kinematics.

    Attributes
    ----------
    t_s : numpy.ndarray
        Times of the analysis samples [s].
    z_mm : numpy.ndarray
        Measured deflection there, zero line removed [mm].
    t_ref_s : float
        Time origin of the kinematics [s].
    offsets_m : numpy.ndarray
        Axle distances behind the first axle, passage order [m].
    fold : numpy.ndarray of int
        Hold-out fold (0 or 1) of each sample: the parity of its nearest axle's bogie.
    noise_mm, noise_rho : float
        Noise level of the record [mm] and its lag-1 autocorrelation (see :func:`noise_model`).
    ei : float
        Rail bending stiffness [N m^2].
    start : dict
        Start values: ``L_m``, ``shift_s``, ``speed_m_s``, ``loads_kN`` (passage order);
        ``sensor_shift_s``, the time shift of the sensor's position (zero at x = 0) [s],
        about which the shift is bounded; ``passage``, the shift [s], speed
        [m/s] and acceleration [m/s^2] of ``trackid fit``'s passage;
        ``state_loads_kN``, the loads that set the contact states of a
        load-dependent model's first pass: the fit's, and the catalogue's
        nominal ones where the fit's are held at their bound (over a deep
        void the static line's loads come out two or three times too large,
        and states set by them close every gap).
    span_s : tuple
        (first, last) axle passing time [s], for the drift polynomials.
    sampling_rate_hz : float
    nearest : numpy.ndarray of int
        Nearest axle of each sample (base kinematics).
    max_loads_kN : numpy.ndarray
        Upper bound of each wheel load (passage order) [kN]:
        ``MAX_LOAD_TO_NOMINAL`` times the catalogue's nominal load, inf where
        it gives none.
    known_loads_kN : numpy.ndarray, optional
        Loads of the axles with no samples of their own (held-out folds): their
        basins' tails still reach the samples and are modelled with these loads.
    quiet_t_s, quiet_z_mm : numpy.ndarray
        The record's :func:`quiet_samples` at the full rate: times [s] and
        deflection, each part's straight line removed [mm].
    zero_change : dict
        :func:`zero_line_change` of the record, ``change_mm`` and ``se_mm``
        [mm], the mean times of the two sides, ``before_s`` and ``after_s``
        [s], and their :func:`zero_line_slopes`, ``slope_before_mm_s``,
        ``slope_after_mm_s`` and their ``..._se_mm_s`` [mm/s] (NaN where the
        record lacks them).
    zero_step_mm : numpy.ndarray, optional
        A step of the zero line found in the record (:func:`corrected_for_step`),
        part of every model's prediction [mm].
    difference_noise_mm : float
        The record's sample-to-sample noise level
        (:func:`trackid.passage.noise_level`), against which ``noise_mm`` is
        checked (:func:`noise_warnings`) [mm].
    void_supports : dict
        The last :data:`VOID_SUPPORTS_KEPT` void supports computed on these
        samples (:func:`void_support`), by their parameters; not copied by
        ``replace``.
    contact_states : dict
        The bilinear supports' last contact states on these samples, by
        model, and the inverses of their last support (``states`` of
        :func:`bilinear_support_columns`); not copied by ``replace``.
    """

    t_s: np.ndarray
    z_mm: np.ndarray
    t_ref_s: float
    offsets_m: np.ndarray
    fold: np.ndarray
    noise_mm: float
    noise_rho: float
    ei: float
    start: dict
    span_s: tuple
    sampling_rate_hz: float
    nearest: np.ndarray
    max_loads_kN: np.ndarray
    known_loads_kN: np.ndarray = None
    quiet_t_s: np.ndarray = field(default_factory=lambda: np.empty(0))
    quiet_z_mm: np.ndarray = field(default_factory=lambda: np.empty(0))
    zero_change: dict = field(default_factory=dict)
    zero_step_mm: np.ndarray = None
    difference_noise_mm: float = float("nan")
    void_supports: dict = field(default_factory=dict, init=False, repr=False)
    contact_states: dict = field(default_factory=dict, init=False, repr=False)

    @property
    def active(self):
        """Axles nearest to at least 20 of the samples: their loads can be fitted."""
        return np.bincount(self.nearest, minlength=self.offsets_m.size) >= 20

    @property
    def n(self):
        return self.t_s.size

    def subset(self, rows):
        """The context restricted to samples ``rows``."""
        return replace(self, t_s=self.t_s[rows], z_mm=self.z_mm[rows], fold=self.fold[rows],
                       nearest=self.nearest[rows],
                       zero_step_mm=None if self.zero_step_mm is None else self.zero_step_mm[rows])

    def relative_m(self, shift_s, speed_m_s, acceleration_m_s2=0.0):
        """Sensor minus axle position, (n, n_axles) [m], positive while the axle approaches."""
        tau = self.t_s - self.t_ref_s - shift_s
        s = speed_m_s * tau + 0.5 * acceleration_m_s2 * tau ** 2
        return self.offsets_m[None, :] - s[:, None]


def context_from_fit(fit, *, channel=None, margin_m=ANALYSIS_MARGIN_M,
                     sample_spacing_m=ANALYSIS_SPACING_M):
    """The analysis samples of one channel of a fitted record and the base model's start values.

    Parameters
    ----------
    fit : trackid.identify.FitResult
    channel : str, optional
        The channel to analyse (default the fit's first). In a joint fit of
        several sensors the passage refers to x = 0: the channel's axle times
        and positions are taken at its own sensor position.
    margin_m : float
        Samples within this distance of an axle are analysed [m].
    sample_spacing_m : float
        Every k-th sample is kept, k the smallest step of at least this much
        train travel: a slow train's basins are not sampled more finely than
        a fast one's, which bounds the cost.
    """
    p = fit.passage
    c = fit.channel_fit(channel)
    # samples the fit could not use (gaps, a clipped range limit) are not analysed either
    t, z = fit.time_s, np.where(c.usable, c.measured_m, np.nan)
    rel = p.relative_positions(t, c.sensor_x_m)
    d = np.abs(rel)
    nearest = np.argmin(d, axis=1)
    fs = float(1.0 / np.median(np.diff(t)))
    step = max(1, int(np.ceil(sample_spacing_m * fs / p.speed_m_s)))
    rows = np.isfinite(z) & (d[np.arange(len(t)), nearest] <= margin_m) & (np.arange(len(t)) % step == 0)
    bogie = _bogie_index(p.offsets_m)
    times = p.axle_times(c.sensor_x_m)
    # constant-speed start: the straight line through the axle passes
    v, t0 = np.polyfit(times - p.t_ref_s, p.offsets_m, 1)
    by_index = {a.index: a for a in fit.axles}
    axles = [by_index[int(i)] for i in p.axle_order]
    nominal = np.array([a.nominal_wheel_load_N * 1e-3 for a in axles])
    upper = np.where(np.isfinite(nominal), MAX_LOAD_TO_NOMINAL * nominal, np.inf)
    # trackid fit's own kinematics, about the first axle's pass over the sensor
    first = float(times[0] - p.t_ref_s)
    loads = np.minimum([a.wheel_load_N * 1e-3 for a in axles], upper)
    start = {"L_m": c.summary.L_m, "shift_s": -t0 / v, "speed_m_s": v,
             "sensor_shift_s": c.sensor_x_m / v, "loads_kN": loads,
             "state_loads_kN": np.where(loads >= upper, nominal, loads),
             "passage": (first, p.speed_m_s + p.acceleration_m_s2 * first, p.acceleration_m_s2)}
    quiet = quiet_samples(t, z, rel)
    noise, rho = noise_model(quiet, lag=step, fallback_m=noise_level(z))
    quiet_t, quiet_z = (np.concatenate(x) for x in zip(*quiet)) if quiet else (np.empty(0),) * 2
    return Context(t[rows], z[rows] * 1e3, p.t_ref_s, p.offsets_m.copy(),
                   bogie[nearest[rows]] % 2, noise * 1e3, rho, fit.ei, start,
                   (float(times.min()), float(times.max())), fs, nearest[rows], upper,
                   quiet_t_s=quiet_t, quiet_z_mm=quiet_z * 1e3,
                   zero_change=_zero_change(t, z, rel), difference_noise_mm=noise_level(z) * 1e3)


def spread_bogies(ctx, loads_kN, max_axles):
    """The context restricted to evenly spread bogies, the first and the last
    among them, with at most ``max_axles`` active axles; None where it has no more.

    Parameters
    ----------
    ctx : Context
    loads_kN : numpy.ndarray
        Loads of every axle, passage order [kN]: the axles left out have no
        samples, and their basins' tails are modelled with these.
    max_axles : int or float
        Active axles to keep at most.
    """
    active = np.flatnonzero(ctx.active)
    if active.size <= max_axles:
        return None
    bogie = _bogie_index(ctx.offsets_m)
    bogies = np.unique(bogie[active])
    n = max(2, bogies.size * max_axles // active.size)
    keep = bogies[np.unique(np.round(np.linspace(0, bogies.size - 1, n)).astype(int))]
    return replace(ctx, known_loads_kN=np.asarray(loads_kN, float)).subset(
        np.isin(bogie[ctx.nearest], keep))


def _zero_change(t, z, rel):
    """The record's :func:`zero_line_change` [mm], the mean times of its sides [s]
    and their :func:`zero_line_slopes` [mm/s]."""
    change, se = zero_line_change(z, rel)
    before, after = (float(np.mean(t[m])) if m.any() else float("nan") for m in zero_line_sides(z, rel))
    (s0, e0), (s1, e1) = zero_line_slopes(t, z, rel)
    return {"change_mm": change * 1e3, "se_mm": se * 1e3, "before_s": before, "after_s": after,
            "slope_before_mm_s": s0 * 1e3, "slope_before_se_mm_s": e0 * 1e3,
            "slope_after_mm_s": s1 * 1e3, "slope_after_se_mm_s": e1 * 1e3}


def _bogie_index(offsets_m, max_spacing_m=3.5):
    """Running bogie number of each axle: axles closer than ``max_spacing_m`` share one."""
    return np.concatenate([[0], np.cumsum(np.diff(offsets_m) > max_spacing_m)])


def noise_warnings(ctx):
    """Warnings on the noise level the diagnosis uses: quiet samples that are not quiet.

    Every threshold of the verdict is a multiple of ``ctx.noise_mm``: read
    from samples that carry a deflection, it lets nothing be named.

    Returns
    -------
    tuple of str
        Empty, or one warning where ``ctx.noise_mm`` exceeds
        :data:`MAX_QUIET_TO_DIFFERENCE_NOISE` times ``ctx.difference_noise_mm``.
    """
    ratio = ctx.noise_mm / ctx.difference_noise_mm if ctx.difference_noise_mm > 0 else float("nan")
    if not ratio > MAX_QUIET_TO_DIFFERENCE_NOISE:
        return ()
    # quiet_samples takes the tail after the train too where the lead-in is short
    return (f"the samples clear of the train scatter by {ctx.noise_mm:.4f} mm, {ratio:.0f} times "
            f"the record's sample-to-sample noise level ({ctx.difference_noise_mm:.4f} mm): they "
            "are not quiet (a passage timed too late, or a disturbance before the train), and every "
            "threshold, a multiple of that noise, is as much too lenient",)
