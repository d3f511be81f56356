"""``trackid diagnose``: every extension fitted to one record, and the verdict.

:func:`diagnose` fits the base model and each cause's extension to a
``trackid fit`` result and returns a :class:`Diagnosis` (schema
``trackid.diagnose/1`` of DESIGN.md section 3); :func:`format_diagnosis`
prints its table.
"""
import time
from dataclasses import dataclass, field, replace

import numpy as np
from threadpoolctl import threadpool_limits

from ..identify import MAX_LOAD_TO_NOMINAL
from ..passage import effective_fraction, lag1_correlation
from ..record import json_ready
from .context import ANALYSIS_MARGIN_M, Context, context_from_fit, noise_warnings
from .models import (BASE, BASE_PARAMS, EXTENSIONS, corrected_for_step, drift_across_weights,
                     drift_change_mm, passage_time, passage_time_s, step_cost, variable_projection,
                     void_centre_m)
from .fitting import ExtensionFit, fit_model, holdout_rms
from .verdict import (Finding, MIN_DELTA_BIC, at_sleeper_passing, change_matches_step, delta_bic,
                      explained_threshold_mm, is_candidate, is_unexplained, load_scaling_delta_bic,
                      named_by_value, outside_named_range, pressed_on_bounds, rms_beyond,
                      sides_show, step_confirmed, verdict, with_steady_line)
from .residuals import residual_analysis

#: The named causes of DESIGN.md section 4, in its order.
CAUSES = ("foundation_damping", "void_zone", "discrete_supports", "track_grid_resonance",
          "nonlinear_foundation", "sensor_base_motion", "speed_change", "baseline_drift",
          "zero_line_step")


@dataclass(frozen=True)
class Diagnosis:
    """The diagnosis of one record (``trackid.diagnose/1``)."""

    record: str
    channel: str
    base: ExtensionFit
    findings: tuple
    verdict: str
    noise_mm: float
    context: Context = field(repr=False)
    fits: dict = field(repr=False, default_factory=dict)
    residuals: dict = field(repr=False, default_factory=dict)
    seconds: float = 0.0
    #: the base fit to the record as read, where a step of its zero line was
    #: found and ``base`` includes it (:func:`corrected_for_step`); else None
    base_as_read: ExtensionFit = field(repr=False, default=None)
    #: ``trackid fit``'s warnings (prefixed "trackid fit: ") and :func:`noise_warnings`
    warnings: tuple = ()

    def finding(self, cause):
        return next(f for f in self.findings if f.cause == cause)

    def to_dict(self):
        doc = {"schema": "trackid.diagnose/1", "record": self.record, "channel": self.channel,
               "base_model": "eq10",
               "base": {"description": "Eq. (10): one L, constant offset (z_void), wheel loads at most "
                                       f"{MAX_LOAD_TO_NOMINAL:g} x nominal, constant "
                                       f"speed, samples within {ANALYSIS_MARGIN_M:g} m of an axle"
                                       + ("; with the zero line's step (finding zero_line_step)"
                                          if self.base_as_read is not None else ""),
                        "parameters": self.base.parameters, "rms_mm": self.base.rms_mm},
               "noise_mm": self.noise_mm, "noise_lag1_correlation": self.context.noise_rho,
               "verdict": self.verdict,
               "findings": [{**f.to_dict(),
                             "explained_threshold_mm": explained_threshold_mm(f.cause, self.noise_mm),
                             "explained_threshold_waived_by": list(named_by_value(f, self.noise_mm))}
                            for f in sorted(self.findings, key=lambda f: f.delta_bic)],
               "residual_analysis": self.residuals, "warnings": list(self.warnings),
               "seconds": self.seconds}
        # standard JSON: null where a value is not a number (an axle without samples)
        return json_ready(doc)


def diagnose(fit, *, channel=None, causes=CAUSES, holdout=True, progress=None, blas_threads=1):
    """Diagnose one channel of a fitted record: fit every extension, measure its gain, name the cause.

    Parameters
    ----------
    fit : trackid.identify.FitResult
        The base fit of Eq. (10).
    channel : str, optional
        The channel to diagnose (default the fit's first).
    causes : sequence of str
        Cause ids to try (default all of DESIGN.md section 4).
    holdout : bool
        Also measure the RMS on held-out bogies, for the findings that
        could win the verdict (the others report NaN, null in ``to_dict``).
    progress : callable, optional
        Called with a line of text as each extension is fitted.
    blas_threads : int or None
        BLAS threads while it runs (None: as many as the process has). The
        fits' least squares are products of tall, narrow matrices (samples
        by axles), which one thread does faster than several: on two cores a
        24-axle freight train's diagnosis took 16.4 s with two threads and
        10.1 s with one (``python -m trackid.bench diagnose``).

    Returns
    -------
    Diagnosis
    """
    with threadpool_limits(limits=blas_threads, user_api="blas"):
        return _diagnosis(fit, channel, causes, holdout, progress)


def _diagnosis(fit, channel, causes, holdout, progress):
    t_start = time.perf_counter()
    read = context_from_fit(fit, channel=channel)
    as_read = fit_model(BASE, read)
    ctx, base, found, fits, early = read, as_read, {}, {}, {}
    if "zero_line_step" in causes:
        ctx, base, early = _step_first(read, as_read, causes, found, fits, progress)
    fits["eq10"] = base

    def record(cause, ext, seconds):
        fits[cause] = ext
        found[cause] = new_finding(ctx, base, cause, ext, seconds)

    # nested models after the ones they contain (their starts build on them)
    for cause in sorted([c for c in causes if c != "zero_line_step"],
                        key=lambda c: len(EXTENSIONS[c].nests)):
        t0 = time.perf_counter()
        ext, seconds = early.get(cause) or (fit_model(EXTENSIONS[cause], ctx,
                                                      base_theta=base.theta[:3], fits=fits), None)
        record(cause, ext, time.perf_counter() - t0 if seconds is None else seconds)
        for inner in EXTENSIONS[cause].nests:
            if inner in found:
                _compare_nested(ctx, cause, inner, fits, found, record)
        if progress:
            progress(f"{cause}: rms {found[cause].rms_after_mm:.4f} mm, "
                     f"dBIC {found[cause].delta_bic:+.1f} ({time.perf_counter() - t0:.1f} s)")
    _ripple_and_ringing_told_apart(ctx, found, fits)
    findings = [found[c] for c in causes]
    if holdout:
        findings = _with_holdout(findings, ctx, base, read, as_read, fits, progress)
    out = Diagnosis(fit.record, fit.channel_fit(channel).name, base, tuple(findings),
                    verdict(findings, ctx.noise_mm, base.rms_mm), ctx.noise_mm, ctx, fits,
                    residual_analysis(ctx, base), time.perf_counter() - t_start,
                    base_as_read=None if base is as_read else as_read,
                    warnings=tuple(f"trackid fit: {w}" for w in fit.warnings) + noise_warnings(read))
    # the kept supports serve the fits: a diagnosis does not carry them (23 MB on 56 axles)
    for c in (read, ctx):
        c.void_supports.clear()
        c.contact_states.clear()
    return out


def _step_first(ctx, base, causes, found, fits, progress):
    """Fit the zero line's step (and the drift, which it must beat) before
    the other extensions; where the step is a candidate, the record less the
    step and its base fit are what they are fitted to. Returns the context,
    the base fit and the fits made early for the others (``{cause: (fit,
    seconds)}``); the step's finding and fit go into ``found`` and ``fits``."""
    t0 = time.perf_counter()
    ext = fits["zero_line_step"] = fit_model(EXTENSIONS["zero_line_step"], ctx,
                                             base_theta=base.theta[:3], fits={"eq10": base})
    drift, early = None, {}
    if "baseline_drift" in causes:     # kept for the drift's finding unless the step is fitted out
        t1 = time.perf_counter()
        drift = fit_model(EXTENSIONS["baseline_drift"], ctx, base_theta=base.theta[:3])
        early["baseline_drift"] = (drift, time.perf_counter() - t1)
    found["zero_line_step"] = step_finding(ctx, base, ext, drift, time.perf_counter() - t0)
    if progress:
        progress(f"zero_line_step: rms {ext.rms_mm:.4f} mm, dBIC "
                 f"{found['zero_line_step'].delta_bic:+.1f} ({time.perf_counter() - t0:.1f} s)")
    if is_candidate(found["zero_line_step"], ctx.noise_mm):
        ctx = corrected_for_step(ctx, ext)
        return ctx, fit_model(BASE, ctx), {}
    return ctx, base, early


def _ripple_and_ringing_told_apart(ctx, found, fits):
    """Where the ringing sits at the sleeper-passing frequency, the ripple's
    load scaling (:func:`load_scaling_delta_bic`); each of the two counted
    beyond the steady line the record shows before the train
    (:func:`with_steady_line`). Replaces their findings in ``found``."""
    sleepers, ringing = found.get("discrete_supports"), found.get("track_grid_resonance")
    if None not in (sleepers, ringing) and at_sleeper_passing(ringing, sleepers):
        t0 = time.perf_counter()
        found["discrete_supports"] = replace(
            sleepers, load_scaling_delta_bic=load_scaling_delta_bic(ctx, fits["discrete_supports"]),
            seconds=sleepers.seconds + time.perf_counter() - t0)
    if ringing is not None:
        th = fits["track_grid_resonance"].parameters
        found["track_grid_resonance"] = with_steady_line(
            ctx, found["track_grid_resonance"], fits["track_grid_resonance"], th["frequency_hz"],
            spectral_half_width_hz(th["decay_s"]))
    if sleepers is not None:
        # the modulation runs at the sleeper-passing frequency v / a in time,
        # under the basin's envelope exp(-|x| / L): a decay time of L / v
        th = fits["discrete_supports"].parameters
        found["discrete_supports"] = with_steady_line(
            ctx, found["discrete_supports"], fits["discrete_supports"],
            th["speed_m_s"] / th["spacing_m"], spectral_half_width_hz(th["L_m"] / th["speed_m_s"]))


def _with_holdout(findings, ctx, base, read, as_read, fits, progress):
    """The findings with their RMS on held-out bogies (:func:`holdout_rms`),
    measured for the candidates only: the others cannot win the verdict. The
    step is held out against the record as read (``read``, ``as_read``)."""
    candidates = [i for i, f in enumerate(findings) if is_candidate(f, ctx.noise_mm)]
    if not candidates:
        return findings
    if progress:
        progress(f"held-out bogies for {', '.join(findings[i].cause for i in candidates)}")
    findings, ho_base = list(findings), holdout_rms(ctx, base)
    for i in candidates:
        f = findings[i]
        t0 = time.perf_counter()
        if f.cause == "zero_line_step":
            before = holdout_rms(read, as_read)
            ho = holdout_rms(read, fits[f.cause])
        else:
            before, ho = ho_base, holdout_rms(ctx, fits[f.cause])
        findings[i] = replace(f, holdout_rms_before_mm=before, holdout_rms_after_mm=ho,
                              seconds=f.seconds + time.perf_counter() - t0)
    return findings


def new_finding(ctx, base, cause, ext, seconds):
    """The Finding of extension fit ``ext`` of ``cause`` against the base fit ``base``."""
    model = ext.model
    reported, notes = _reported(ctx, model, ext)
    se = _reported_se(ctx, model, ext)
    if cause == "void_zone" and ext.rms_mm > base.rms_mm:
        # in 1244 of the 2860 diagnoses logged in sessions 34-35, most of them without a void
        shortest = model.bounds[model.params.index("length_m")][0]
        notes += (f"fits worse than no void (rms {ext.rms_mm:.4f} against {base.rms_mm:.4f} mm): "
                  f"its zone, {shortest:g} m long at least, carries no tension "
                  "even at depth 0 (Eq. 1), and the base's line, held down where the rail lifts "
                  "between the axles, fits the record better",)
    nan = float("nan")
    f = Finding(cause, reported, se, base.rms_mm, ext.rms_mm,
                delta_bic(ctx.z_mm - base.prediction_mm, ctx.z_mm - ext.prediction_mm,
                          model.n_params, ctx.noise_rho),
                nan, nan, model.n_params, seconds, notes=notes)
    return replace(f, notes=notes + tuple(
        f"{p} = {reported[p]:.3g} +- {se[p]:.2g} lies more than two standard errors above "
        f"{dict(model.names_above)[p]:g}: the value counts for naming the cause, not the RMS explained"
        for p in named_by_value(f, ctx.noise_mm)))


def step_finding(ctx, base, ext, drift, seconds):
    """The Finding of the zero line's step ``ext``, with what must confirm it:
    the change of the zero line across the train (:func:`zero_line_change`)
    and the change the drift's fit ``drift`` predicts (None: not fitted), and its BIC less the step's."""
    z = ctx.zero_change
    change, se = z.get("change_mm", np.nan), z.get("se_mm", np.nan)
    predicted, worse = np.nan, np.nan
    if drift is not None:
        predicted = drift_change_mm(ctx, drift)
        worse = delta_bic(ctx.z_mm - ext.prediction_mm, ctx.z_mm - drift.prediction_mm,
                          drift.n_params - ext.n_params, ctx.noise_rho)
    f = replace(new_finding(ctx, base, "zero_line_step", ext, seconds),
                zero_line_change={**z, "drift_predicts_mm": predicted, "drift_bic_above_step": worse})
    step_um = f.parameters["step_mm"] * 1e3
    across = f"the zero line moves by {change * 1e3:+.1f} +- {se * 1e3:.1f} um across the train"
    sides = sides_show(f.zero_line_change)
    slopes = " and ".join(f"{z.get(f'slope_{s}_mm_s', np.nan) * 1e3:+.1f} +- "
                          f"{z.get(f'slope_{s}_se_mm_s', np.nan) * 1e3:.1f}" for s in ("before", "after"))
    slopes += " um/s"
    if step_confirmed(f):
        note = (f"the zero line jumps by {step_um:+.1f} um at {f.parameters['step_time_s']:.4f} s and by "
                f"{change * 1e3:+.1f} +- {se * 1e3:.1f} um across the train"
                + (f", level before and after it ({slopes})" if sides == "level" else "")
                + ": the sensor's (a knock on the reference beam, the tip slipping on the rail foot); "
                "the other extensions are fitted to the record less this step")
    elif not np.isfinite(change):
        note = "the record has too few samples before or after the train to show a step of its zero line"
    elif not change_matches_step(f):
        note = f"{across}, not by the step's {step_um:+.1f} um: no step of the sensor"
    elif sides == "moving":
        note = f"{across} and keeps moving before and after it ({slopes}): a drift, no step of the sensor"
    else:
        note = (f"{across}, which the drift's fit ({predicted * 1e3:+.1f} um) predicts as well as a step "
                f"of {step_um:+.1f} um does, fitting the passage within {MIN_DELTA_BIC:g} of the step's "
                "BIC: no step of the sensor")
    return replace(f, notes=f.notes + (note,))


def _compare_nested(ctx, outer, inner, fits, found, record):
    """Set ``found[outer].beats[inner]``: the BIC of ``outer`` minus that of ``inner``.

    The inner model is first refitted from the outer fit's shared
    parameters and kept if that fits better (its own start grid may have
    missed the optimum the outer fit found).
    """
    t0 = time.perf_counter()
    o, i = fits[outer], fits[inner]
    model = i.model
    shared = dict(zip(BASE_PARAMS + EXTENSIONS[outer].params, o.theta))
    again = fit_model(model, ctx, theta0=[shared[k] for k in BASE_PARAMS + model.params])
    if again.rms_mm < i.rms_mm:
        record(inner, again, found[inner].seconds + time.perf_counter() - t0)
        i = again
    gain = delta_bic(ctx.z_mm - i.prediction_mm, ctx.z_mm - o.prediction_mm,
                     o.n_params - i.n_params, ctx.noise_rho)
    found[outer] = replace(found[outer], beats={**found[outer].beats, inner: gain})


def _void_reach(ctx, model, ext):
    """Whether the wheels close the void's gap in the fitted model, and the
    deepest static deflection at the sensor there [mm] (the loads' lines and
    the gap term; without the offset and the ringing).

    The gap is closed where some wheel closes it (the gap term is not zero)
    and the fit beats the same parameters with the gap left open (the depth
    at its bound, loads refitted) by ``MIN_DELTA_BIC``; else the record tells
    only that the void is deeper than the open gap's deepest deflection (a
    fit that touches the bottom by a hair is no measured depth: void seed 24,
    3.8 mm deep, was fitted 2.28 +- 0.02 mm deep, 0.2 % below the open gap's
    RMS).
    """
    names = BASE_PARAMS + model.params
    A, _, gap = model.design(ctx, dict(zip(names, ext.theta)), ext.loads_kN)
    closed, deepest = bool(np.any(gap != 0.0)), float(np.max(A @ ext.loads_kN + gap))
    if closed:
        theta = ext.theta.copy()
        theta[names.index("depth_mm")] = model.bounds[model.params.index("depth_mm")][1]
        r_open, loads, _, _ = variable_projection(model, ctx, theta, ext.loads_kN)
        if delta_bic(r_open, ctx.z_mm - ext.prediction_mm, 0, ctx.noise_rho) > -MIN_DELTA_BIC:
            A, _, gap = model.design(ctx, dict(zip(names, theta)), loads)
            return False, float(np.max(A @ loads + gap))
    return closed, deepest


def _reported(ctx, model, ext):
    """The finding's parameters (a void's depth as ``z_void_mm``, its centre) and notes."""
    keys = model.params + model.coefficients
    out, notes = {k: ext.parameters[k] for k in keys}, ()
    if model.name == "void_zone":
        out["z_void_mm"] = out.pop("depth_mm")
        out["centre_m"] = void_centre_m(ext.parameters)
        beside = abs(out["centre_m"]) - 0.5 * out["length_m"]
        if beside > 0:
            notes += (f"the sensor lies beside the zone, {beside:.2f} m from its nearer end: the "
                      "void reaches it through the rail only",)
        closed, deepest = _void_reach(ctx, model, ext)
        if not closed:
            out["z_void_lower_bound_mm"] = deepest
            notes += ("the wheels never close the gap in the fitted model, or closing it explains no "
                     "more than leaving it open: the depth is not identified, only that it exceeds "
                     "the deepest static deflection at the sensor, z_void_lower_bound_mm",)
    for p in pressed_on_bounds(model, out):
        lo, hi = model.bounds[model.params.index(p)]
        notes += (f"{p} stops on its bound ({lo:g} to {hi:g}): the fit wants a value outside "
                  "the cause's range, so it names nothing",)
    for p in outside_named_range(model, out):
        lo, hi = dict(model.names_within)[p]
        notes += (f"{p} = {out[p]:.3g} lies outside {lo:g} to {hi:g}, where it names "
                  "the cause: it names nothing",)
    if model.name == "zero_line_step":
        out["step_time_s"] = passage_time_s(ctx, out.pop("step_at"))
    if model.name == "baseline_drift":
        out["drift_across_passage_mm"] = float(drift_across_weights(len(model.coefficients))
                                               @ ext.coefficients[1:])
    out["L_m"], out["speed_m_s"] = ext.parameters["L_m"], ext.parameters["speed_m_s"]
    return out, notes


def _reported_se(ctx, model, ext):
    """The finding's standard errors; a ringing's frequency's include its spectral
    half-width, a step's time's come from its cost's profile (:func:`step_time_se`)."""
    out = {k: ext.se[k] for k in model.params + model.coefficients}
    if "depth_mm" in out:
        out["z_void_mm"] = out.pop("depth_mm")
    if "step_at" in out:
        del out["step_at"]
        out["step_time_s"] = step_time_se(ctx, ext)
    if "frequency_hz" in out:
        out["frequency_hz"] = float(np.hypot(out["frequency_hz"],
                                             spectral_half_width_hz(ext.parameters["decay_s"])))
    if model.name == "baseline_drift":
        w = drift_across_weights(len(model.coefficients))
        out["drift_across_passage_mm"] = float(np.sqrt(max(w @ ext.coefficient_covariance @ w, 0.0)))
    return out


def step_time_se(ctx, ext, reach=50):
    """Standard error of the step's time [s] from the profile of its cost.

    Half the span of the splits (within ``reach`` samples of the fitted one)
    whose cost (:func:`step_cost`) lies within one residual variance, per
    effective sample as in :func:`parameter_covariance`, of the least: the
    interval of plus and minus one standard error. At least the gap between
    the two samples about the step over sqrt(12), for it lies anywhere in it.
    """
    t = ctx.t_s
    k0 = int(np.clip(np.searchsorted(t, passage_time_s(ctx, ext.parameters["step_at"])) - 1,
                     0, t.size - 2))
    r = ctx.z_mm - ext.prediction_mm
    one_sigma = float(r @ r) / max(r.size - ext.n_params, 1) / effective_fraction(lag1_correlation(r))
    ks = np.arange(max(k0 - reach, 0), min(k0 + reach, t.size - 2) + 1)
    split = 0.5 * (t[ks] + t[ks + 1])
    cost = np.array([step_cost(ctx, ext.theta[:3], x) for x in passage_time(ctx, split)])
    inside = split[cost <= cost.min() + one_sigma]
    return float(max(0.5 * np.ptp(inside), (t[k0 + 1] - t[k0]) / np.sqrt(12.0)))


def spectral_half_width_hz(decay_s):
    """Half-width of a ringing's spectrum, 1 / (2 pi T) [Hz], for a decay time T [s].

    A damped oscillator that rings down as exp(-t / T) has the half-power
    half-bandwidth zeta f = 1 / (2 pi T). Driven by a broadband rail profile
    through the unsprung masses, the track answers over that band, and the
    frequency one passage shows scatters about the resonance by about as
    much: on 23 development records (seeds 0-24, 5 um) the fitted frequency
    lay within two half-widths of the receptance peak in 78 %, within two
    least-squares standard errors in 0 (noise's correlation) to 4 (the
    residual's). It is therefore part of the frequency's standard error.
    """
    return 1.0 / (2.0 * np.pi * decay_s)


def format_diagnosis(d):
    """The findings as a table for the terminal."""
    lines = [f"record   {d.record}  [channel {d.channel}]",
             f"base     Eq. (10), one L = {d.base.parameters['L_m']:.3f} m, constant speed "
             f"{d.base.parameters['speed_m_s']:.2f} m/s: rms {d.base.rms_mm:.4f} mm, "
             f"noise {d.noise_mm:.4f} mm"]
    if d.base_as_read is not None:
        lines += ["         with the zero line's step (zero_line_step), which the other extensions "
                  f"keep; without it rms {d.base_as_read.rms_mm:.4f} mm"]
    lines += ["", f"{'cause':<22} {'k':>2} {'rms after':>10} {'explained':>10} {'needs':>7} "
                  f"{'dBIC':>10} {'holdout':>16}  parameters"]
    for f in sorted(d.findings, key=lambda f: f.delta_bic):
        # the drift by its change across the passage, not its many Legendre coefficients
        par = ", ".join(f"{k}={v:.4g}" for k, v in f.parameters.items()
                        if k != "L_m" and not k.startswith("drift_P"))
        needs = ("value" if named_by_value(f, d.noise_mm)
                 else f"{explained_threshold_mm(f.cause, d.noise_mm):.4f}")
        lines.append(f"{f.cause:<22} {f.n_params:>2} {f.rms_after_mm:>10.4f} {f.explained_mm:>10.4f} "
                     f"{needs:>7} {f.delta_bic:>10.1f} "
                     f"{f.holdout_rms_before_mm:>7.4f}->{f.holdout_rms_after_mm:<7.4f}  {par}")
    scaling = next((f.load_scaling_delta_bic for f in d.findings if f.cause == "discrete_supports"),
                   float("nan"))
    if np.isfinite(scaling):
        lines += ["", f"loads    the ripple at the sleeper-passing frequency, scaled by each wheel's load "
                      f"against one amplitude for all: dBIC {scaling:.1f} (< -{MIN_DELTA_BIC:g}: sleepers, "
                      f"> {MIN_DELTA_BIC:g}: track grid)"]
    lines += ["", f"verdict  {d.verdict}"]
    named = next((f for f in d.findings if f.cause == d.verdict), None)
    if named is not None and is_unexplained(named.rms_after_mm, d.noise_mm):
        # the same test as "unexplained": a named cause need not be the whole story
        lines.append(f"         it leaves {named.rms_after_mm:.4f} mm against {d.noise_mm:.4f} mm of noise, "
                     f"{rms_beyond(named.rms_after_mm, d.noise_mm) / d.noise_mm:.1f} noise levels "
                     "beyond it: the record shows more than this cause (a second cause, or dynamics "
                     "that a static line cannot carry: trackid verify compares the forward model, "
                     "trackid void fits a void with it)")
    if d.verdict == "unexplained":
        lines.append(f"         the base fit leaves {d.base.rms_mm:.4f} mm against {d.noise_mm:.4f} mm of "
                     "noise and no extension explains it clearly: a cause outside the catalogue, or a "
                     "failed fit (read trackid fit's warnings: axles, speed)")
    lines += [f"note     {f.cause}: {n}" for f in d.findings for n in f.notes]
    lines += [f"WARNING  {w}" for w in d.warnings]
    lines += [f"cost     {d.seconds:.1f} s",
              "  rms in mm; needs: the rms an extension must explain to be named (its share of the "
              "noise; value: named by a parameter's value instead, see its note); dBIC < 0 favours "
              "the extension (AR(1) effective sample count); holdout: rms on held-out bogies before "
              "-> after"]
    return "\n".join(lines)
