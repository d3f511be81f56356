"""Fitting a model to the record by variable projection, and what its fit explains.

:func:`fit_model` searches the shape parameters with
``scipy.optimize.least_squares`` while the loads and coefficients follow by
linear least squares; it returns an :class:`ExtensionFit` with standard
errors. Also here: the steady line the sensor shows before the train
(:func:`steady_line`) and how much of it a fit absorbs, and the RMS on
held-out axles (:func:`holdout_rms`).
"""
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import optimize

from ..identify import on_bound
from ..passage import effective_fraction, lag1_correlation
from .context import spread_bogies
from .models import BASE_PARAMS, Model, variable_projection

#: A load-dependent model (contact states solved at every sample) refines the
#: starts its grid picks on the samples of at most this many axles, evenly
#: spread bogies, where the record has more (:func:`spread_bogies`), and only
#: the best of them on all samples: every axle crosses the same support, and
#: a whole train's 56 axles cost a void fit about 1000 evaluations of 60 ms.
COARSE_AXLES = 16
#: A fit within one of a model's ``beside_bounds`` replaces the fit within its
#: ``bounds`` only where it explains this many noise levels of RMS beyond it
#: and beyond the base model (in quadrature). A void 1-2 m on the side the
#: basins lag towards looks much like a damped foundation: on the damping and
#: ballast rows of seeds 100-149 at 5 um (margin 1) such a void was fitted in
#: 53 of 100 records and explained within 0.5 noise levels of the damping in
#: 43; it was named once (ballast seed 148, 1.9 noise levels), at 2 in none,
#: while the voids beside the sensor it names explain 6-38.
BESIDE_MARGIN = 2.0
#: A parameter within this share of a bound (at least 1 in its unit,
#: :func:`trackid.identify.on_bound`) stopped on it (an ``inside`` one is then
#: pressed on it, ``trackid.diagnose.verdict.pressed_on_bounds``): 0.015 Hz
#: above the track grid's 15 Hz lies far within the frequency's standard error
#: (at least the 0.8 Hz half-width of the longest decay, 0.2 s), and
#: least_squares stopped 1e-4 Hz above it on hanging seed 124 at 15 um.
PRESSED_RTOL = 1e-3


@dataclass(frozen=True)
class ExtensionFit:
    """A model fitted to a record.

    Attributes
    ----------
    name : str
    parameters : dict
        Extra parameters of the model and the base ones (``L_m`` ...), SI or
        as named.
    se : dict
        Their standard errors from the residual (inflated by sqrt(n / n_eff)
        for the residual's own lag-1 correlation).
    loads_kN : numpy.ndarray
        Wheel loads, passage order [kN].
    prediction_mm : numpy.ndarray
        Model at the analysis samples [mm].
    rms_mm : float
        RMS residual [mm].
    n_params : int
        Parameters charged in the BIC beyond the base model's.
    model : Model
        The model fitted: within ``bounds`` or ``alternative_bounds`` (then
        its ``bounds``), of the size its ``variants`` chose.
    coefficient_covariance : numpy.ndarray
        Covariance of the extra linear coefficients, in ``model.coefficients``'
        order (k, k) [mm^2]; (0, 0) without them.
    """

    name: str
    parameters: dict
    se: dict
    loads_kN: np.ndarray
    prediction_mm: np.ndarray
    rms_mm: float
    n_params: int
    theta: np.ndarray = field(repr=False, default=None)
    coefficients: np.ndarray = field(repr=False, default=None)
    model: Model = field(repr=False, default=None)
    coefficient_covariance: np.ndarray = field(repr=False, default=None)


def fit_model(model, ctx, *, base_theta=None, theta0=None, fits=None, max_nfev=60):
    """Fit ``model`` to the analysis samples of ``ctx`` by variable projection.

    Parameters
    ----------
    model : Model
    ctx : Context
    base_theta : sequence, optional
        Start of ``L_m, shift_s, speed_m_s``: the base model's fit. Without
        it (the base model itself) the start is that of ``trackid fit``,
        tried also one axle spacing earlier and later.
    theta0 : sequence, optional
        The whole start (base and extra parameters): no grid of starts.
    fits : dict, optional
        Extensions fitted before (cause -> ExtensionFit), for ``model.start``.
    max_nfev : int
        Function evaluations per pass of ``least_squares``.

    Returns
    -------
    ExtensionFit

    Notes
    -----
    A load-dependent model on a record of more than ``COARSE_AXLES`` active
    axles refines the starts that its grid picks on the samples of
    :func:`spread_bogies` only, and the best of them on all samples. A model
    with ``alternative_bounds`` is fitted from its grid within both regions,
    the better kept; from ``theta0`` within ``bounds`` only. A model with
    ``variants`` is fitted at the size :func:`chosen_variant` picks.
    """
    if model.variants is not None and theta0 is None:
        return fit_model(chosen_variant(model, ctx, base_theta), ctx, base_theta=base_theta,
                         fits=fits, max_nfev=max_nfev)
    if model.beside_bounds and theta0 is None:
        within = fit_model(replace(model, beside_bounds=()), ctx, base_theta=base_theta,
                           fits=fits, max_nfev=max_nfev)
        onward = [b for b in model.beside_bounds if continues_past(b, within)]
        # against the better of it and the base model (a void's zone can fit
        # worse than none); where that leaves no margin beyond the noise, no
        # region beside can explain the margin
        margin = BESIDE_MARGIN * ctx.noise_mm
        best = min(within.rms_mm, (fits or {}).get("eq10", within).rms_mm)
        if not onward or rms_beyond(best, ctx.noise_mm) < margin:
            return within
        beside = fit_model(replace(model, bounds=onward[0], alternative_bounds=None, beside_bounds=()),
                           ctx, theta0=within.theta, fits=fits, max_nfev=max_nfev)
        return beside if rms_beyond(best, beside.rms_mm) >= margin else within
    if model.alternative_bounds is not None and theta0 is None:
        fitted = [fit_model(replace(model, bounds=b, alternative_bounds=None), ctx,
                            base_theta=base_theta, fits=fits, max_nfev=max_nfev)
                  for b in (model.bounds, model.alternative_bounds)]
        return min(fitted, key=lambda f: f.rms_mm)
    s = ctx.start
    fits = fits or {}
    if theta0 is not None:
        base = list(theta0[:3])
    elif base_theta is not None:
        base = list(base_theta)
    else:
        base = [s["L_m"], s["shift_s"], s["speed_m_s"]]
    v = base[2]
    kinematic = [] if model.kinematic_start is None or theta0 is not None else model.kinematic_start(ctx)
    speeds = [v] + [k[1] for k in kinematic]
    # a static line fitted to a lagging (damped) record can take each axle for
    # its neighbour: the shift may move by one axle spacing
    hop = float(np.min(np.diff(ctx.offsets_m)[np.diff(ctx.offsets_m) > 0])) / v
    # the shift about the time the train takes to reach the sensor from x = 0
    lo = np.array([0.25, s["sensor_shift_s"] - 0.05 - hop, 0.9 * min(speeds)] + [b[0] for b in model.bounds])
    hi = np.array([4.0, s["sensor_shift_s"] + 0.05 + hop, 1.1 * max(speeds)] + [b[1] for b in model.bounds])
    free = np.ones(lo.size, bool)
    free[1:3] = model.kinematics
    shifts = [base[1]] + ([base[1] - hop, base[1] + hop] if base_theta is None and theta0 is None else [])
    loads = s["state_loads_kN"]
    # the L of the models this one contains, so that it starts where they ended
    nested_L = tuple(fits[c].parameters["L_m"] for c in model.nests if c in fits)
    coarse = (None if theta0 is not None or not model.load_dependent
              else spread_bogies(ctx, loads, COARSE_AXLES))

    def refine(x0, on, nfev, state_loads):
        def fun(y):
            full = x0.copy()
            full[free] = y
            return variable_projection(model, on, full, state_loads)[0]
        return optimize.least_squares(fun, x0[free], bounds=(lo[free], hi[free]), x_scale="jac",
                                      diff_step=1e-4, method="trf", max_nfev=nfev)

    x = None
    # a load-dependent design is refitted once with the loads of the first pass
    for k in range(2 if model.load_dependent else 1):
        nfev = max_nfev if k == 0 else max(max_nfev // 2, 5)
        if x is not None:
            starts = [x]
        elif theta0 is not None:
            starts = [np.clip(np.asarray(theta0, float), lo, hi)]
        else:
            Ls = (base[0],) + model.L_starts_m + nested_L
            starts = [np.clip(np.array([L, shift] + base[2:] + list(e), float), lo, hi)
                      for L in Ls for shift in shifts for e in model.start(ctx, fits)]
            starts += [np.clip(np.array([L, *k], float), lo, hi) for L in Ls for k in kinematic]
        if len(starts) > 1:   # a coarse grid of the extra parameters picks the starts
            cost = [float(np.sum(variable_projection(model, ctx, z, loads)[0] ** 2)) for z in starts]
            starts = [starts[i] for i in polished_starts(cost, [z[0] for z in starts], model.polish)]
        on = coarse if k == 0 and coarse is not None else ctx
        x0, res = min(((x0, refine(x0, on, nfev, loads)) for x0 in starts), key=lambda p: p[1].cost)
        x = x0.copy()
        x[free] = res.x
        if on is not ctx:     # from the best refinement on part of a long train, on all of it
            res = refine(x, ctx, nfev, loads)
            x[free] = res.x
        r, loads, coef, pred = variable_projection(model, ctx, x, loads)
    names = BASE_PARAMS + model.params
    se = np.zeros(x.size)
    se[free] = np.sqrt(np.maximum(np.diag(parameter_covariance(res.jac, r)), 0.0))
    params = dict(zip(names, map(float, x)))
    params.update(zip(model.coefficients, map(float, coef[1:])))
    params["offset_mm"] = float(coef[0])
    se = dict(zip(names, se))
    cov = _coefficient_covariance(model, ctx, x, loads, r)
    se.update(zip(model.coefficients, np.sqrt(np.maximum(np.diag(cov), 0.0))))
    return ExtensionFit(model.name, params, se, loads, pred,
                        float(np.sqrt(np.mean(r ** 2))), model.n_params, x, coef, model, cov)


def continues_past(region, fitted):
    """Whether ``fitted`` stopped (within ``PRESSED_RTOL``, :func:`trackid.identify.on_bound`)
    on a bound of its model's ``bounds`` beyond which ``region`` (bounds of the
    same extra parameters) lies."""
    x = fitted.theta[len(BASE_PARAMS):]
    return any((r_lo >= hi and on_bound(v, hi, rtol=PRESSED_RTOL))
               or (r_hi <= lo and on_bound(v, lo, rtol=PRESSED_RTOL))
               for v, (lo, hi), (r_lo, r_hi) in zip(x, fitted.model.bounds, region))


def chosen_variant(model, ctx, base_theta=None):
    """The variant of ``model`` (``Model.variants``) with the least BIC
    (:func:`delta_bic`, against the first variant) at the base fit's shape
    ``base_theta`` (``trackid fit``'s without it) and the variant's first
    start, its loads and coefficients solved."""
    variants = model.variants(ctx)
    if len(variants) == 1:
        return variants[0]
    s = ctx.start
    base = list(base_theta) if base_theta is not None else [s["L_m"], s["shift_s"], s["speed_m_s"]]
    r = [variable_projection(m, ctx, base + list(m.start(ctx, {})[0]), s["state_loads_kN"])[0]
         for m in variants]
    k0 = variants[0].n_params
    bic = [delta_bic(r[0], ri, m.n_params - k0, ctx.noise_rho) for m, ri in zip(variants, r)]
    return variants[int(np.argmin(bic))]


def rms_beyond(rms, part):
    """What an RMS ``rms`` carries beyond a part ``part`` of it, in quadrature:
    sqrt(rms^2 - part^2), 0 where ``part`` is the larger [as rms]."""
    return float(np.sqrt(max(rms ** 2 - part ** 2, 0.0)))


def delta_bic(r_before, r_after, n_params, noise_rho):
    """BIC of the extension minus the base's, for AR(1) noise.

    BIC = n_eff ln(RSS / n) + k ln(n_eff), with the effective sample count
    n_eff = n (1 - rho) / (1 + rho) of the record's noise (lag-1
    autocorrelation rho of its quiet samples, :func:`noise_model`).
    """
    n_eff = r_after.size * effective_fraction(noise_rho)
    ratio = max(float(r_after @ r_after), 1e-300) / max(float(r_before @ r_before), 1e-300)
    return float(n_eff * np.log(ratio) + n_params * np.log(n_eff))



def polished_starts(cost, L_m, n):
    """Indices of the ``n`` starts to refine: the cheapest of each start of L
    first (in the order of their costs), then the cheapest of the rest.

    Over a deep void the base fit's L runs to 2-4 m with a millimetre of
    offset, and at the start every grid point there is cheaper than at a
    track's L: void seed 100 of the table (L 0.89 m) cost 122 at the base's
    2.5 m and 241 at 0.75 m, yet refined from there it ends at 0.24 mm RMS
    against 0.32 mm.
    """
    order = np.argsort(cost, kind="stable")
    firsts = list(dict.fromkeys(float(L_m[i]) for i in order))
    best = [next(i for i in order if L_m[i] == L) for L in firsts]
    return (best + [i for i in order if i not in best])[:n]


def _coefficient_covariance(model, ctx, theta, loads, r):
    """Covariance of the extra linear coefficients at the fitted shape ``theta``
    (the loads and coefficients as a linear least-squares fit, :func:`parameter_covariance`)."""
    k = len(model.coefficients)
    if k == 0:
        return np.zeros((0, 0))
    A, E, _ = model.design(ctx, dict(zip(BASE_PARAMS + model.params, theta)), loads)
    X = np.hstack([A[:, ctx.active], E])
    return parameter_covariance(X, r)[-k:, -k:]


def parameter_covariance(jac, r):
    """Covariance of least-squares parameters from the Jacobian of the residual.

    The residual's variance (over n - p degrees of freedom) is scaled by
    n / n_eff for the residual's own lag-1 correlation, not the noise's:
    where the model misses the record, its smooth misfit leaves fewer
    independent samples than the noise alone would.

    Parameters
    ----------
    jac : numpy.ndarray
        Jacobian of the residual, (n, p).
    r : numpy.ndarray
        Residual at the optimum, (n,).
    """
    s2 = float(r @ r) / max(r.size - jac.shape[1], 1)
    return np.linalg.pinv(jac.T @ jac) * s2 / effective_fraction(lag1_correlation(r))


def steady_line(ctx, frequency_hz, half_width_hz):
    """The strongest steady sinusoid near ``frequency_hz`` in the record's quiet samples.

    A track rings only while wheels roll near the sensor; an oscillation
    already there before the train arrives is the sensor's (mains hum, a
    carrier amplifier's ripple), not the track's. The amplitude is fitted by
    least squares over the quiet samples (:func:`quiet_samples`) at
    frequencies within ``half_width_hz`` plus the quiet samples' own
    resolution, 1 / duration, of ``frequency_hz``; the strongest of that
    grid is refined between its neighbours.

    Returns
    -------
    dict
        ``frequency_hz`` [Hz] and ``amplitude_mm`` [mm] of the line; the
        amplitude's standard error under white noise, noise sqrt(2 / n)
        (``se_mm``) [mm], and the frequency's, the Cramer-Rao bound
        sqrt(6) se / (2 pi A T) over the quiet samples' duration T
        (``frequency_se_hz``) [Hz]; NaN without quiet samples.
    """
    t, z = ctx.quiet_t_s, ctx.quiet_z_mm
    if t.size < 200:
        return dict.fromkeys(("frequency_hz", "amplitude_mm", "se_mm", "frequency_se_hz"), float("nan"))

    def amplitude(f):
        X = np.column_stack([np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t)])
        return float(np.hypot(*np.linalg.lstsq(X, z, rcond=None)[0]))

    width = half_width_hz + 1.0 / max(np.ptp(t), 1e-3)
    grid = np.linspace(frequency_hz - width, frequency_hz + width, 41)
    k = int(np.argmax([amplitude(f) for f in grid]))
    step = grid[1] - grid[0]
    f = optimize.minimize_scalar(lambda f: -amplitude(f), bounds=(grid[k] - step, grid[k] + step),
                                 method="bounded", options={"xatol": 1e-3}).x
    amp, se = amplitude(f), float(np.std(z) * np.sqrt(2.0 / t.size))
    return {"frequency_hz": float(f), "amplitude_mm": amp, "se_mm": se,
            "frequency_se_hz": float(np.sqrt(6.0) * se / (2 * np.pi * amp * np.ptp(t)))}


def line_absorbed_mm(ctx, fitted, line, *, spread=3.0):
    """RMS of a steady line [mm] that the extension's own columns take up, over its phase.

    A sinusoid A cos(2 pi f t + phi) through the analysis samples, projected
    onto the columns the extension adds to the base model's (the ringing's
    packets, the sleepers' ripple; made orthogonal to the basins and the
    offset), the square of the projection averaged over phi; the largest
    for f within ``spread`` standard errors of the line's frequency (the
    columns' spectrum has the fine structure of the train's axle pattern, a
    fraction of a hertz). A packet model takes up a line at its own
    frequency whole (A / sqrt 2 over the samples it covers) and one several
    of its half-widths off hardly at all.

    Parameters
    ----------
    ctx : Context
    fitted : ExtensionFit
        The extension's fit: its model, parameters and loads set the columns.
    line : dict
        :func:`steady_line`.
    """
    model = fitted.model
    th = dict(zip(BASE_PARAMS + model.params, fitted.theta))
    A, E, _ = model.design(ctx, th, fitted.loads_kN)
    held = np.hstack([A * ctx.active[None, :], E[:, :1]])
    extra = E[:, 1:] - held @ np.linalg.lstsq(held, E[:, 1:], rcond=None)[0]
    q = np.linalg.qr(extra)[0]
    reach = spread * line["frequency_se_hz"]
    taken = 0.0
    for f in line["frequency_hz"] + np.linspace(-reach, reach, 2 * int(np.ceil(reach / 0.02)) + 1):
        wt = 2 * np.pi * f * ctx.t_s
        taken = max(taken, float(np.sum((q.T @ np.column_stack([np.cos(wt), np.sin(wt)])) ** 2)))
    return float(line["amplitude_mm"] * np.sqrt(taken / (2 * ctx.n)))


def holdout_rms(ctx, fitted):
    """RMS on held-out bogies [mm]: fitted on one fold, predicted on the other, both ways.

    The model's parameters and coefficients come from the fit to one fold;
    on the other only the wheel loads are refitted (they are the axles' own).
    The tails of the other fold's basins are modelled with the loads of the
    fit to all samples.
    """
    sq, model = 0.0, fitted.model
    known = replace(ctx, known_loads_kN=fitted.loads_kN)
    for k in (0, 1):
        train, test = known.subset(ctx.fold == k), known.subset(ctx.fold != k)
        if train.n < 50 or test.n < 50:
            return float("nan")
        f = fit_model(model, train, theta0=fitted.theta, max_nfev=10)
        r = variable_projection(model, test, f.theta, fitted.loads_kN, fixed_coefficients=f.coefficients)[0]
        sq += float(r @ r)
    return float(np.sqrt(sq / ctx.n))
