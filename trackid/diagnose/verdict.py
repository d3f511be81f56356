"""When an extension is a finding, and which finding is the verdict.

A :class:`Finding` is one extension's gain on the record: RMS before and
after, the BIC charged for its parameters, the held-out RMS. The criteria
that make it a candidate (:func:`is_candidate`) and the verdict among the
candidates (:func:`verdict`) live here, with the thresholds they use.
"""
from dataclasses import dataclass, field, replace

import numpy as np

from ..identify import on_bound
from ..record import finite_or_none
from .models import EXTENSIONS, MIN_EXPLAINED_TO_NOISE, UNIFORM_RIPPLE
from .fitting import PRESSED_RTOL, delta_bic, fit_model, line_absorbed_mm, rms_beyond, steady_line

#: An extension is a finding when it lowers the BIC by at least this much and
#: explains its model's share of the noise level (``Model.min_explained``,
#: ``MIN_EXPLAINED_TO_NOISE`` and its kin in :mod:`trackid.diagnose.models`).
MIN_DELTA_BIC = 10.0
#: A ringing within this fraction of the sleeper-passing frequency v/a of the
#: discrete-support fit is that modulation (DESIGN.md section 4: the track
#: grid's band is independent of v/a).
SLEEPER_PASSING_TOLERANCE = 0.05
#: A steady line before the train (:func:`steady_line`) this many standard
#: errors strong is the sensor's, and a ringing must explain beyond it.
STEADY_LINE_SE = 4.0
#: A step of the zero line is named only where the zero line after the train
#: differs from the one before by the fitted step, within this share of it
#: (and two standard errors): a jump that the quiet samples do not show is
#: the passage's misfit (over a void, an offset while the loads are near).
#: On development records (seeds 0-11 of the step and drift rows, 200-202 of
#: three rows with a 20 um knock, 5 um) real steps agreed within 11 %; the
#: step fitted to a drift was 40 % or more short of its change.
STEP_CONFIRMATION = 0.25
#: The zero line's slopes on the two sides of the train (:func:`zero_line_slopes`)
#: contradict a slope when their chi-square against it exceeds this (two
#: degrees of freedom, 1 % of level sides would exceed it by chance).
SIDES_CHI2 = 9.21
#: Where no extension qualifies, the base fit leaving more than this many
#: noise levels beyond the noise (in quadrature) does not explain the record
#: within its noise, and the verdict is "unexplained", not "none" (DESIGN.md
#: section 3). Clean records leave at most 0.36 (the README's table, 100 at
#: two noise levels).
UNEXPLAINED_NOISE_LEVELS = 1.0


@dataclass(frozen=True)
class Finding:
    """One extension's gain over the base model."""

    cause: str
    parameters: dict
    se: dict
    rms_before_mm: float
    rms_after_mm: float
    delta_bic: float
    holdout_rms_before_mm: float
    holdout_rms_after_mm: float
    n_params: int
    seconds: float
    beats: dict = field(default_factory=dict)
    notes: tuple = ()
    #: discrete_supports only, where a ringing shares its frequency
    #: (:func:`load_scaling_delta_bic`); NaN otherwise
    load_scaling_delta_bic: float = float("nan")
    #: track_grid_resonance and discrete_supports only: :func:`steady_line` at
    #: the ringing's or the modulation's frequency (``frequency_hz``,
    #: ``amplitude_mm``, ``se_mm``); None otherwise
    steady_line: dict = None
    #: zero_line_step only: ``Context.zero_change`` (the change across the
    #: train, the sides' mean times and slopes) and the change the drift's fit
    #: predicts (``drift_predicts_mm``, :func:`drift_change_mm`) and its BIC
    #: less the step's (``drift_bic_above_step``); None otherwise
    zero_line_change: dict = None

    @property
    def explained_mm(self):
        return rms_beyond(self.rms_before_mm, self.rms_after_mm)

    def to_dict(self):
        return {"cause": self.cause, "parameters": self.parameters,
                "standard_errors": self.se, "n_params": self.n_params,
                "rms_before_mm": self.rms_before_mm, "rms_after_mm": self.rms_after_mm,
                "explained_rms_mm": self.explained_mm, "delta_bic": self.delta_bic,
                # null where not held out (not a candidate for the verdict, or --no-holdout)
                "holdout_rms_before_mm": finite_or_none(self.holdout_rms_before_mm),
                "holdout_rms_after_mm": finite_or_none(self.holdout_rms_after_mm),
                "delta_bic_over_nested": self.beats,
                "load_scaling_delta_bic": finite_or_none(self.load_scaling_delta_bic),
                "steady_line_before_train": (None if self.steady_line is None else
                                             {k: finite_or_none(v) for k, v in self.steady_line.items()}),
                "zero_line_change_across_train": (None if self.zero_line_change is None else
                                                   {k: finite_or_none(v)
                                                    for k, v in self.zero_line_change.items()}),
                "notes": list(self.notes),
                "seconds": self.seconds}


def explained_threshold_mm(cause, noise_mm):
    """The RMS [mm] the extension of ``cause`` must explain to be named (``Model.min_explained``)."""
    return EXTENSIONS[cause].min_explained * noise_mm


def beyond_steady_line_mm(finding):
    """RMS the finding explains beyond the sensor's steady line [mm].

    Where :func:`steady_line` finds a line before the train arrives
    (:func:`is_strong`), it runs on through the passage, and the
    extension explains of it what its columns take up
    (:func:`line_absorbed_mm`), whatever the track does: the finding's
    explained RMS less that, in quadrature. Else the explained RMS.
    """
    line = finding.steady_line
    if not is_strong(line):
        return finding.explained_mm
    return rms_beyond(finding.explained_mm, line["absorbed_mm"])


def with_steady_line(ctx, finding, fitted, frequency_hz, half_width_hz):
    """``finding`` with the record's :func:`steady_line` near its frequency
    [Hz] and what the extension's fit ``fitted`` takes up of it
    (:func:`line_absorbed_mm`), and a note where the finding is mostly that
    line (:func:`is_steady`).

    A ringing and the sleepers' modulation are oscillations of the track,
    there only while wheels pass; a line at their frequency already there
    before the train is the sensor's.
    """
    line = steady_line(ctx, frequency_hz, half_width_hz)
    line["absorbed_mm"] = (line_absorbed_mm(ctx, fitted, line)
                           if is_strong(line) else float("nan"))
    finding = replace(finding, steady_line=line)
    if not is_steady(finding, ctx.noise_mm):
        return finding
    return replace(finding, notes=finding.notes + (
        f"a steady {line['frequency_hz']:.1f} Hz line of {line['amplitude_mm'] * 1e3:.1f} um "
        "amplitude is in the record before the train arrives: the sensor's (mains hum, an "
        "amplifier's ripple), not the track, which moves at this frequency only while wheels "
        f"pass; the fit takes up {line['absorbed_mm'] * 1e3:.1f} um RMS of it, and beyond it "
        f"explains {beyond_steady_line_mm(finding) * 1e3:.1f} um RMS, under its threshold",))


def is_strong(line):
    """The :func:`steady_line` is ``STEADY_LINE_SE`` standard errors strong: the sensor's."""
    return bool(line is not None and line["amplitude_mm"] > STEADY_LINE_SE * line["se_mm"])


def is_steady(finding, noise_mm):
    """The finding's oscillation is mostly the sensor's steady line: beyond it
    (:func:`beyond_steady_line_mm`) it explains less than its threshold,
    which it explains in all."""
    return bool(finding.explained_mm >= explained_threshold_mm(finding.cause, noise_mm)
                > beyond_steady_line_mm(finding))


def step_confirmed(finding):
    """The zero line after the train differs from the one before, by two
    standard errors, and by the finding's step, within ``STEP_CONFIRMATION``
    of it and two standard errors (:func:`zero_line_change`), and it is a
    step, not a drift (:func:`sides_show`): level on both sides of the train
    where they tell, else the step predicts that change better than the
    drift's fit does (where it was fitted, :func:`drift_change_mm`). The
    samples far from the train are in neither fit: they test both. False
    where the record does not show both sides (a voided rail still ringing
    after the train leaves its zero line uncertain by tens of micrometres)."""
    z = finding.zero_line_change or {}
    sides = sides_show(z)
    return bool(change_matches_step(finding) and sides != "moving"
                and (sides == "level" or not drift_predicts_as_well(finding)))


def change_matches_step(finding):
    """The zero line's change across the train (``Finding.zero_line_change``)
    is two standard errors from zero and within ``STEP_CONFIRMATION`` of the
    finding's step and two standard errors of it."""
    z = finding.zero_line_change or {}
    step = finding.parameters["step_mm"]
    d, se = z.get("change_mm", np.nan), z.get("se_mm", np.nan)
    return bool(abs(d) > 2 * se and abs(d - step) <= STEP_CONFIRMATION * abs(step) + 2 * se)


def sides_show(z):
    """What the zero line's slopes on the two sides of the train say (``z`` as
    ``Finding.zero_line_change``): ``"moving"`` where they are not level (their
    chi-square against 0 exceeds ``SIDES_CHI2``: a drift), ``"level"`` where
    they are and a drift at the change's mean rate between the sides would
    not be (a step of the sensor), else ``"undecided"`` (sides too short or
    too noisy for the drift's rate to show)."""
    slopes = np.array([z.get("slope_before_mm_s", np.nan), z.get("slope_after_mm_s", np.nan)])
    se = np.array([z.get("slope_before_se_mm_s", np.nan), z.get("slope_after_se_mm_s", np.nan)])
    rate = z.get("change_mm", np.nan) / (z.get("after_s", np.nan) - z.get("before_s", np.nan))
    if not np.all(np.isfinite(slopes) & (se > 0)) or not np.isfinite(rate):
        return "undecided"
    if np.sum((slopes / se) ** 2) > SIDES_CHI2:
        return "moving"
    return "level" if np.sum(((slopes - rate) / se) ** 2) > SIDES_CHI2 else "undecided"


def drift_predicts_as_well(finding):
    """The drift's fit predicts the zero line's change across the train at
    least as well as the step of ``finding`` does, and fits the passage
    within ``MIN_DELTA_BIC`` of the step's BIC (False where it was not
    fitted). A drift of many orders (a whole train's) bends through a step
    and predicts its change, yet fits the jump itself clearly worse: ICE 1
    step seeds 502 and 524 at 15 um, 137 and 172 worse."""
    z = finding.zero_line_change or {}
    d = z.get("change_mm", np.nan)
    return bool(abs(d - z.get("drift_predicts_mm", np.nan)) <= abs(d - finding.parameters["step_mm"])
                and not z.get("drift_bic_above_step", np.nan) > MIN_DELTA_BIC)


def is_candidate(finding, noise_mm):
    """The finding lowers the BIC by ``MIN_DELTA_BIC``, none of its model's
    ``inside`` parameters stopped on a bound (:func:`pressed_on_bounds`) and
    none of its ``names_within`` lies outside the range where it names the
    cause (:func:`outside_named_range`), it explains at least its model's
    ``min_explained`` noise levels of RMS or has a ``names_above`` parameter
    clearly above its value (:func:`clearly_above`), its model's defining parameter
    (``Model.defining``) is two standard errors from zero and, if a
    deflection [mm], beyond the noise; a ringing's or the sleepers'
    modulation's explained RMS is counted beyond the steady line the record
    shows before the train (:func:`beyond_steady_line_mm`); a step of the
    zero line shows across the train (:func:`step_confirmed`)."""
    model = EXTENSIONS[finding.cause]
    name = model.defining
    floor = 0.0 if name is None else max(2 * finding.se[name], noise_mm if name.endswith("_mm") else 0.0)
    return (finding.delta_bic <= -MIN_DELTA_BIC
            and not pressed_on_bounds(model, finding.parameters)
            and not outside_named_range(model, finding.parameters)
            and (beyond_steady_line_mm(finding) >= explained_threshold_mm(finding.cause, noise_mm)
                 or bool(named_by_value(finding, noise_mm)))
            and (name is None or abs(finding.parameters[name]) > floor)
            and (finding.cause != "zero_line_step" or step_confirmed(finding)))


def outside_named_range(model, parameters):
    """The parameters of ``model.names_within`` outside the range in which they name the cause, by name."""
    return tuple(p for p, (lo, hi) in model.names_within if not lo <= parameters[p] <= hi)


def clearly_above(model, parameters, se):
    """The parameters of ``model.names_above`` two standard errors ``se`` above their value, by name."""
    return tuple(p for p, value in model.names_above if parameters[p] - 2 * se[p] > value)


def named_by_value(finding, noise_mm):
    """The parameters that name the finding's cause in place of the RMS it
    explains: where it explains (beyond the steady line,
    :func:`beyond_steady_line_mm`) less than its threshold, those of its
    model's ``names_above`` that are :func:`clearly_above` their value; empty
    otherwise, and where the threshold is met."""
    if beyond_steady_line_mm(finding) >= explained_threshold_mm(finding.cause, noise_mm):
        return ()
    return clearly_above(EXTENSIONS[finding.cause], finding.parameters, finding.se)


def pressed_on_bounds(model, parameters):
    """The parameters of ``model.inside`` that stopped on a bound of ``model.bounds``
    (within ``PRESSED_RTOL``), by name; empty where none did."""
    return tuple(p for p in model.inside
                 if on_bound(parameters[p], *model.bounds[model.params.index(p)], rtol=PRESSED_RTOL))


def at_sleeper_passing(ringing, discrete):
    """The ringing's frequency is the sleeper-passing frequency v/a of the
    discrete-support finding (within ``SLEEPER_PASSING_TOLERANCE``), at a
    spacing inside its range (one on a bound is no sleeper spacing found)."""
    a = discrete.parameters["spacing_m"]
    lo, hi = EXTENSIONS["discrete_supports"].bounds[0]
    passing_hz = discrete.parameters["speed_m_s"] / a
    return (not on_bound(a, lo, hi)
            and abs(ringing.parameters["frequency_hz"] / passing_hz - 1.0) <= SLEEPER_PASSING_TOLERANCE)


def load_scaling_delta_bic(ctx, sleepers):
    """How the ripple of the discrete-support fit scales with the wheel loads: a BIC difference.

    BIC of the fitted ripple, scaled by each wheel's load, minus that of the
    same ripple at one amplitude for every wheel (``UNIFORM_RIPPLE``, refitted
    from the discrete-support fit; both have the same parameters). Negative:
    the modulation follows the static loads, as the deflection over discrete
    supports does. Positive: it does not, as a track grid ringing driven by
    the rail's profile through the unsprung masses does not (its dynamic force
    is independent of the static load). Near zero where the wheels carry
    about equal loads: there the two are one signal.

    Parameters
    ----------
    ctx : Context
    sleepers : ExtensionFit
        The discrete-support fit.
    """
    uniform = fit_model(UNIFORM_RIPPLE, ctx, theta0=sleepers.theta)
    return delta_bic(ctx.z_mm - uniform.prediction_mm, ctx.z_mm - sleepers.prediction_mm, 0,
                     ctx.noise_rho)


def beats_clearly(finding, other, noise_mm):
    """``finding`` explains beyond ``other`` as a candidate explains beyond the
    base model: ``MIN_EXPLAINED_TO_NOISE`` noise levels of RMS and a BIC lower
    by ``MIN_DELTA_BIC`` (both findings' BIC are relative to the same base)."""
    return (rms_beyond(other.rms_after_mm, finding.rms_after_mm) >= MIN_EXPLAINED_TO_NOISE * noise_mm
            and finding.delta_bic - other.delta_bic <= -MIN_DELTA_BIC)


def verdict(findings, noise_mm, base_rms_mm=float("nan")):
    """The cause whose extension wins clearly, or ``"none"``, or ``"unexplained"``.

    ``"none"`` where no finding qualifies and the base fit's RMS
    ``base_rms_mm`` lies within its noise (:func:`is_unexplained`); where it
    does not, no named cause explains what the base model misses:
    ``"unexplained"`` (a cause outside the catalogue, or a fit that failed).

    A finding qualifies when it is a candidate (:func:`is_candidate`) and
    does not make the held-out axles worse; the verdict is the qualifying
    finding that explains most, unless its model contains a qualifying one
    (``Model.nests``) whose BIC it does not beat by ``MIN_DELTA_BIC``
    (``Finding.beats``): then the contained, simpler one. Where the verdict
    is the track grid or the sleepers and both qualify with the ringing at
    the sleeper-passing frequency (:func:`at_sleeper_passing`), the two may
    be one signal: a ringing that beats the modulation clearly
    (:func:`beats_clearly`) is named, and so is one where the modulation
    clearly does not scale with the wheel loads (:func:`load_scaling_delta_bic`
    at least ``MIN_DELTA_BIC``); else the modulation (``discrete_supports``),
    whether it clearly follows the loads or the scaling is undecided. A
    modulation that beats the ringing does not overrule a scaling that names
    the ringing: a lightly damped ringing that the rail's profile keeps
    driving is nearly a steady ripple. A step of the zero line is the
    sensor's: the other findings are measured against the record less it
    (:func:`corrected_for_step`), and it is the verdict only where none of
    them qualifies.
    """
    ok = {f.cause: f for f in findings if is_candidate(f, noise_mm)
          and not f.holdout_rms_after_mm > f.holdout_rms_before_mm}
    sensor = ok.pop("zero_line_step", None)
    if not ok:
        if sensor is not None:
            return "zero_line_step"
        return "unexplained" if is_unexplained(base_rms_mm, noise_mm) else "none"
    best = max(ok.values(), key=lambda f: f.explained_mm)
    name = best.cause
    # a model that contains a qualifying one must beat it, not only match it
    for inner in EXTENSIONS[best.cause].nests:
        if inner in ok and best.beats.get(inner, 0.0) > -MIN_DELTA_BIC:
            name = inner
    # at one constant speed a ringing at the sleeper-passing frequency and the
    # sleepers' modulation can be one signal: it is the ringing where that fits
    # clearly better or the signal clearly does not scale with the loads, else
    # the sleepers' (a load-scaled ripple or an undecided one alike)
    discrete, ringing = ok.get("discrete_supports"), ok.get("track_grid_resonance")
    if name in ("discrete_supports", "track_grid_resonance") and None not in (discrete, ringing) \
            and at_sleeper_passing(ringing, discrete):
        # packets that fit clearly better than a ripple locked to the sleepers
        # are not that ripple, however their amplitudes scale
        ringing_named = (beats_clearly(ringing, discrete, noise_mm)
                         or discrete.load_scaling_delta_bic >= MIN_DELTA_BIC)
        name = "track_grid_resonance" if ringing_named else "discrete_supports"
    return name


def is_unexplained(base_rms_mm, noise_mm):
    """The base fit leaves more than ``UNEXPLAINED_NOISE_LEVELS`` noise levels
    beyond the noise, sqrt(rms^2 - noise^2): it does not explain the record
    within its noise."""
    return rms_beyond(base_rms_mm, noise_mm) > UNEXPLAINED_NOISE_LEVELS * noise_mm
