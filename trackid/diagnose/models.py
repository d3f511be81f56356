"""The base model, Eq. (10) of seeds/000, and one extension per named cause.

A :class:`Model` names its nonlinear parameters, their starts and bounds and
its design: the columns of the wheel loads, of the linear coefficients and
a fixed part at a parameter vector. :data:`EXTENSIONS` maps each cause of
DESIGN.md section 4 to its model; :func:`variable_projection` solves a
model's loads and coefficients at given shape parameters.
"""
from dataclasses import dataclass, replace
from functools import partial
from typing import Callable

import numpy as np
from numpy.polynomial import legendre

from ..passage import MAX_ACCELERATION_M_S2
from .lines import (REACH, bilinear_support_columns, boussinesq_columns, damped_columns,
                    elastic_columns, passage_ringing_columns, void_columns, where_near)

#: An extension lowering the BIC by ``MIN_DELTA_BIC`` is a finding where the RMS
#: it explains, sqrt(rms_before^2 - rms_after^2), is at least
#: its model's share of the noise level (``Model.min_explained``), set from
#: clean records (development seeds 0-99, 5 and 15 um). The static line misses
#: the dynamics of every passage a little (inertia, the small damping, the
#: unsprung masses); the extensions that reshape every basin in time (damping,
#: ground motion, the track grid's ringing) absorb up to 0.36 noise levels of
#: a clean record with a BIC gain: for them this share. (What the damping takes
#: up there is mostly the clean track's own small damping, at most 0.01 MN s/m^2:
#: on 200 clean records of seeds 100-149, 200-249, 400-449 and 500-549 at 5 um
#: its fit lies within two standard errors of that truth in 167;
#: ``DAMPING_NAMED_ABOVE``.)
MIN_EXPLAINED_TO_NOISE = 0.4
#: A foundation damping [MN s/m^2] identified two standard errors above this
#: names the cause whatever RMS it explains (``Model.names_above``): a fifth of
#: seeds/000's 0.25 MN s/m^2 (Table 1), five times the most a clean record of
#: trackid.hidden carries. Of the 37 clean records of seeds 100-149, 200-249,
#: 400-449 and 500-549 at 5 um whose damping lowers the BIC by 10, none has it
#: 2 SE above 0.0072; the damped records whose damping explains less than 0.4
#: noise levels (stiff tracks, damping seeds 107, 120, 140 and 144 at 5 um) have
#: theirs found at 0.10-0.27, 8-13 SE above zero.
DAMPING_NAMED_ABOVE = 0.05
#: Extensions that never lowered a clean record's BIC by ``MIN_DELTA_BIC`` (a
#: void, the stiffening support, an acceleration, the zero line's drift and
#: its step: at best -4 on clean seeds 0-39, 0.15 noise levels; the sleepers'
#: modulation, which did so only where it took up the mains hum, beyond the
#: part of the hum it takes up, :func:`with_steady_line`: on seeds 0-99, 5 and
#: 15 um, at most 0.10 where it gains 10, 0.18 where not) name an effect down
#: to this share. (Counted with the hum, the modulation took up to 0.24 of
#: it at a sleeper-passing frequency of 48 Hz.)
MIN_EXPLAINED_UNMATCHED = 0.2
#: The stiffening support names an effect down to this share: there its BIC
#: test holds clean records. On the 400 clean records of seeds 100-149 and
#: 200-249 (5 and 15 um) it lowered the BIC by ``MIN_DELTA_BIC`` once (0.22
#: noise levels) and explained at most 0.11 without that gain; of the 2400
#: records of all rows, those where it explains 0.15-0.2 with that gain are
#: stiffening records but 8 at 15 um, 7 of them named their own cause still.
#: (Chosen on those records, after the 0.2 left 37 of 100 stiffening records
#: at 5 um unnamed; checked on seeds 400-449, README.)
MIN_EXPLAINED_STIFFENING = 0.15
#: Half-length of the stiffening support about the sensor that the
#: nonlinear_foundation extension models [m]: loads farther off hardly bend the
#: rail at the sensor.
STIFFENING_ZONE_M = 2.5
#: Seconds of passage per order of the zero line's drift (Legendre P1 to P_n,
#: n = T / DRIFT_SECONDS_PER_ORDER for a passage T s long, 2 at least; the BIC
#: chooses among them, :func:`trackid.diagnose.fitting.chosen_variant`).
#: P_n's zeros lie about pi T / (2 n) apart at the passage's middle: the drift
#: follows half-periods down to about 1.6 s, slower than a vehicle passes the
#: sensor (26 m at 20-45 m/s: 0.6-1.3 s). A whole train's passage, 2-23 s in
#: the generator's, turns where a drift of 4-20 s period does; two vehicles,
#: under 3 s in all 1100 records of seeds 500-549, keep P1 and P2.
DRIFT_SECONDS_PER_ORDER = 1.0


@dataclass(frozen=True)
class Model:
    """An elastic-line model: nonlinear parameters theta, linear loads and coefficients.

    Attributes
    ----------
    name : str
    params : tuple of str
        Names of the extra nonlinear parameters (the base ones are
        ``L_m, shift_s, speed_m_s``).
    start : callable
        (context, fits) -> list of start vectors of the extra parameters (several:
        a grid); ``fits`` holds the extensions fitted before, by cause.
    L_starts_m : tuple of float
        Further starts of L tried with each of them (besides the base fit's
        L, which a strongly damped or voided record can throw far off).
    bounds : tuple of (lo, hi)
        Per extra parameter.
    design : callable
        (context, theta dict, loads_kN) -> (A [mm/kN] (n, n_axles), E (n, m), f [mm] (n,) or None).
    coefficients : tuple of str
        Names of the extra linear coefficients (columns of E after the offset).
    load_dependent : bool
        The design depends on the loads (contact states, load-dependent L):
        the fit is repeated with the loads of the previous pass.
    kinematics : bool
        Refit the time shift and speed with the shape (else held at the base's).
    nests : tuple of str
        Causes whose models this one contains (it reduces to them at some of
        its parameters, or nearly: a void of depth 0 keeps its zone without
        tension): it is fitted after them and must beat them by the BIC
        margin to take the verdict from them.
    polish : int
        How many of the best starts of the grid are refined (the start's cost
        ranks them poorly where the optimum lies across a change of contact
        states).
    defining : str, optional
        The reported parameter that must differ from zero by two standard
        errors (and a deflection by the noise too) for a finding: a void of
        zero depth still changes the model (the zone's support becomes
        tensionless) but is not a void.
    min_explained : float
        Least RMS the extension must explain for a finding, in noise levels
        (``MIN_EXPLAINED_TO_NOISE`` unless set lower from clean records).
    kinematic_start : callable, optional
        context -> list of whole starts but L, ``(shift_s, speed_m_s, *extra)``,
        tried with each start of L besides the grid (whose kinematics are
        the base fit's).
    alternative_bounds : tuple of (lo, hi), optional
        A wider region of the extra parameters, fitted from the same starts
        besides ``bounds``; the better fit is kept (``bounds``' on a tie).
        From the grid's starts the one fit within the wider region can end in
        a worse minimum than within the narrower.
    beside_bounds : tuple of bounds
        Regions of the extra parameters (each like ``bounds``) that continue
        past a bound of ``bounds``: where the fit within ``bounds`` stops on
        that bound, it is refined on within the region, and the result
        replaces it where it explains ``BESIDE_MARGIN`` noise levels beyond it
        and the base model (:func:`trackid.diagnose.fitting.fit_model`).
    inside : tuple of str
        Extra parameters that must stop inside their ``bounds`` for a
        finding: one pressed against a bound is no value of it found
        (:func:`pressed_on_bounds`).
    names_within : tuple of (str, (lo, hi))
        Extra parameters that name the cause only within (lo, hi), a range
        narrower than their ``bounds``: the fit places them where the record
        wants, and a finding beyond is not of this cause
        (:func:`outside_named_range`).
    names_above : tuple of (str, float)
        Extra parameters that name the cause by their value: a finding with
        one two standard errors above its value needs the BIC gain but not
        ``min_explained`` (:func:`clearly_above`).
    variants : callable, optional
        context -> models of this cause of several sizes (the drift's
        Legendre order, which grows with the passage's duration), of which
        the one with the least BIC at the base fit's shape is fitted
        (:func:`trackid.diagnose.fitting.chosen_variant`).
    """

    name: str
    params: tuple
    start: Callable
    bounds: tuple
    design: Callable
    coefficients: tuple = ()
    load_dependent: bool = False
    kinematics: bool = True
    L_starts_m: tuple = (0.7,)
    nests: tuple = ()
    defining: str = None
    polish: int = 1
    min_explained: float = MIN_EXPLAINED_TO_NOISE
    kinematic_start: Callable = None
    alternative_bounds: tuple = None
    beside_bounds: tuple = ()
    inside: tuple = ()
    names_within: tuple = ()
    names_above: tuple = ()
    variants: Callable = None

    @property
    def n_params(self):
        return len(self.params) + len(self.coefficients)


BASE_PARAMS = ("L_m", "shift_s", "speed_m_s")


def _offset(ctx):
    return np.ones((ctx.n, 1))


def _base_design(ctx, th, loads):
    rel = ctx.relative_m(th["shift_s"], th["speed_m_s"], th.get("acceleration_m_s2", 0.0))
    return elastic_columns(rel, th["L_m"], ctx.ei), _offset(ctx), None


def passage_time(ctx, t_s=None):
    """Time within the passage, -1 at the first axle's passing and 1 at the last's [-]
    (at the analysis samples, or at ``t_s``)."""
    lo, hi = ctx.span_s
    return (2 * (ctx.t_s if t_s is None else t_s) - lo - hi) / max(hi - lo, 1e-9)


def passage_time_s(ctx, x):
    """The record time [s] of passage time ``x`` (:func:`passage_time`)."""
    lo, hi = ctx.span_s
    return 0.5 * (lo + hi + x * (hi - lo))


def _legendre(x, order=2):
    """Legendre P1 to P_order of passage time ``x``: P1 and P2 held beyond 1.5
    from the passage's middle, the higher ones (which grow fast out there) beyond 1."""
    x2 = np.clip(x, -1.5, 1.5)
    columns = [x2, 1.5 * x2 * x2 - 0.5]
    if order > 2:
        columns.append(legendre.legvander(np.clip(x, -1.0, 1.0), order)[:, 3:])
    return np.column_stack(columns)


def drift_change_mm(ctx, drift):
    """The change of the zero line that the drift fit ``drift`` (an
    ExtensionFit of ``baseline_drift``) predicts between the mean times of
    the two sides of the record (``Context.zero_change``) [mm]."""
    z = ctx.zero_change
    P = _legendre(passage_time(ctx, np.array([z.get("before_s", np.nan), z.get("after_s", np.nan)])),
                  len(drift.model.coefficients))
    return float(np.diff(P @ drift.coefficients[1:])[0])


def drift_across_weights(order):
    """Weights of the drift's coefficients P1 to P_order that give its change
    from the first axle's passing to the last's, P(1) - P(-1) [-]."""
    return np.diff(_legendre(np.array([-1.0, 1.0]), order), axis=0)[0]


def _drift_design(ctx, th, loads, order=2):
    a, e, _ = _base_design(ctx, th, loads)
    return a, np.hstack([e, _legendre(passage_time(ctx), order)]), None


def drift_model(order):
    """The zero line's drift as Legendre P1 to P_order of passage time (``order`` coefficients)."""
    return Model("baseline_drift", (), _no_start, (), partial(_drift_design, order=order),
                 coefficients=tuple(f"drift_P{k}_mm" for k in range(1, order + 1)),
                 min_explained=MIN_EXPLAINED_UNMATCHED)


def drift_orders(ctx):
    """The drift models of a passage T s long (first to last axle): orders 2
    to T / ``DRIFT_SECONDS_PER_ORDER``."""
    lo, hi = ctx.span_s
    return [drift_model(n) for n in range(2, max(2, int((hi - lo) / DRIFT_SECONDS_PER_ORDER)) + 1)]


def _step_column(ctx, step_at):
    return (passage_time(ctx) >= step_at).astype(float)


def _step_design(ctx, th, loads):
    a, e, _ = _base_design(ctx, th, loads)
    return a, np.hstack([e, _step_column(ctx, th["step_at"])[:, None]]), None


def corrected_for_step(ctx, step):
    """The context with the fitted step of the zero line ``step`` (an
    ExtensionFit of ``zero_line_step``) made part of every model: a knock on
    the reference beam is the sensor's, and the track's causes are sought in
    the record less it."""
    return replace(ctx, zero_step_mm=_step_column(ctx, step.parameters["step_at"])
                   * step.parameters["step_mm"])


def _damped_design(ctx, th, loads):
    rel = ctx.relative_m(th["shift_s"], th["speed_m_s"])
    return (damped_columns(rel, th["L_m"], ctx.ei, th["speed_m_s"], th["damping_MN_s_per_m2"] * 1e6),
            _offset(ctx), None)


#: Void supports a Context keeps (:func:`void_support`): least_squares'
#: finite differences step the ringing's frequency and decay, which leave the
#: support as it was, after the four parameters that move it.
VOID_SUPPORTS_KEPT = 6


def void_support(ctx, th, loads):
    """:func:`void_columns` at the samples of ``ctx`` for the void of ``th``
    (``L_m``, ``shift_s``, ``speed_m_s``, ``depth_mm``, ``length_m``,
    ``position``) under the contact states of ``loads`` [kN].

    The result is kept in ``ctx.void_supports`` and returned again (the same
    arrays, not to be written to) for the same parameters and loads.
    """
    key = tuple(float(th[n]) for n in ("L_m", "shift_s", "speed_m_s", "depth_mm", "length_m",
                                       "position")) + (np.asarray(loads, float).tobytes(),)
    kept = ctx.void_supports
    support = kept.pop(key, None)
    if support is None:
        rel = ctx.relative_m(th["shift_s"], th["speed_m_s"])
        centre, half = void_centre_m(th), 0.5 * th["length_m"]
        support = void_columns(rel, th["L_m"], ctx.ei, depth_m=th["depth_mm"] * 1e-3,
                               start_m=centre - half, end_m=centre + half, loads_kN=loads,
                               states=ctx.contact_states.setdefault("void_zone", {}))
    kept[key] = support                    # the most recently used last
    while len(kept) > VOID_SUPPORTS_KEPT:
        kept.pop(next(iter(kept)))
    return support


def _void_design(ctx, th, loads):
    cols, gap = void_support(ctx, th, loads)
    # a rail that spans the void and closes it rings at the span's frequency
    # (seeds/000 Fig. 6-7): the same wave packets as a ringing track grid
    return cols, np.hstack([_offset(ctx), passage_ringing_columns(ctx, th)]), gap


def void_centre_m(th):
    """Centre of the void relative to the sensor [m], from its length and the
    sensor's place in it (``position``: -1 and 1 are the ends)."""
    return -th["position"] * 0.5 * th["length_m"]


def _nonlinear_design(ctx, th, loads):
    rel = ctx.relative_m(th["shift_s"], th["speed_m_s"])
    cols, bend = bilinear_support_columns(
        rel, th["L_m"], ctx.ei, depth_m=th["engage_mm"] * 1e-3, start_m=-STIFFENING_ZONE_M,
        end_m=STIFFENING_ZONE_M, loads_kN=loads, below=0.0, above=th["stiffening_ratio"],
        spacing_m=0.25, states=ctx.contact_states.setdefault("nonlinear_foundation", {}))
    return cols, _offset(ctx), bend


def _base_motion_design(ctx, th, loads):
    rel = ctx.relative_m(th["shift_s"], th["speed_m_s"])
    ground = th["ground_mm_per_100kN"] * 1e-2 * boussinesq_columns(rel, th["distance_m"])
    return elastic_columns(rel, th["L_m"], ctx.ei) - ground, _offset(ctx), None


def _discrete_design(ctx, th, loads, *, per_wheel=True):
    # the basin modulated by (1 + cos c + sin s) at the wheel's place among the
    # sleepers; c and s enter linearly with the loads of the previous pass, so
    # that each spacing of the start grid is judged with its best modulation.
    # per_wheel=False gives every wheel the mean load's ripple (UNIFORM_RIPPLE)
    rel = ctx.relative_m(th["shift_s"], th["speed_m_s"])
    basin = elastic_columns(rel, th["L_m"], ctx.ei)
    weight = loads if per_wheel else np.full_like(loads, np.mean(loads[ctx.active]))
    loaded = basin * np.where(ctx.active, weight, 0.0)[None, :]
    # the phase only where the basin is not zero
    turn = where_near(rel, REACH * th["L_m"], lambda x: np.exp(2j * np.pi * x / th["spacing_m"]))
    ripple = (loaded * turn).sum(axis=1)
    return basin, np.hstack([_offset(ctx), np.column_stack([ripple.real, ripple.imag])]), None


def _resonance_design(ctx, th, loads):
    rel = ctx.relative_m(th["shift_s"], th["speed_m_s"])
    ringing = passage_ringing_columns(ctx, th)
    return elastic_columns(rel, th["L_m"], ctx.ei), np.hstack([_offset(ctx), ringing]), None


def uniform_time_grid(ctx):
    """The uniform time grid from the first to the last analysis sample, and where the samples sit."""
    dt = 1.0 / ctx.sampling_rate_hz
    lead = 0.2   # s of zeros ahead of the first sample (pads the residual's spectrum)
    t0 = ctx.t_s[0] - lead
    idx = np.rint((ctx.t_s - t0) / dt).astype(int)
    return t0 + dt * np.arange(idx[-1] + 1), idx


def _void_start(ctx, fits):
    peak = np.percentile(ctx.z_mm, 99.5)
    # the ringing starts where the track grid's ringing was fitted, else at the span's ~30 Hz
    ring = fits.get("track_grid_resonance")
    f, T = (ring.parameters["frequency_hz"], ring.parameters["decay_s"]) if ring else (30.0, 0.03)
    # depth 0 is a zone without tension (Eq. 1), not the base's line: the fit
    # can end worse than no void (new_finding's note); a depth beyond the
    # deepest basin is a zone the wheels never close
    return [[0.0, 1.2, 0.0, f, T]] + [[d * peak, length, 0.0, f, T]
                                      for d in (0.3, 0.7, 1.5) for length in (1.2, 2.5, 4.0)]


def _stiffening_start(ctx, fits):
    peak = np.percentile(ctx.z_mm, 99.5)
    # ratio 0 is the base model; else the stiffer support engages at a share of the deepest basin
    return [[0.0, 0.5 * peak]] + [[r, f * peak] for r in (0.5, 1.5) for f in (0.3, 0.6)]


#: The sleeper spacings searched [m], wider than those that name sleepers
#: (``SLEEPER_SPACING_M``) so that the fit stops where the record puts it: a
#: search that stopped at 0.8 m left the fits of spacings of 0.74-0.75 m on
#: that bound (discrete seeds 106, 121 and 124 at 5 um), and the ringing of
#: track-grid records that wants a wider spacing pressed against it.
SPACING_RANGE_M = (0.45, 1.0)
#: The fitted spacings [m] at which the modulation names sleepers. Track is
#: laid 0.55-0.75 m apart (the generator's range, trackid.hidden), and the
#: fit runs up to 13 % above the truth on slow passages (discrete seeds 102,
#: 106 and 121 at 5 um; on the median +8.5 % at 16 m/s, -4 % at 40 m/s,
#: a = 0.65 m): the modulated basin is the L >> a limit of the rail bent over
#: the sleepers, which at L / a of 1-2 reads the spacing long. Hence up to
#: 0.85 m. A ripple fitted wider is a ringing near v/a that the sleepers do
#: not explain (track-grid seeds 230, 232, 444 and 449 at 5 um: 0.92-1.0 m).
SLEEPER_SPACING_M = (0.45, 0.85)


def _spacing_start(ctx, fits):
    # the ripple's phase drifts by half a period over the basin for a 0.03 m
    # change of a: a grid of 0.01 m steps
    lo, hi = SPACING_RANGE_M
    return [[a] for a in np.arange(lo, hi + 1e-4, 0.01)]


def _resonance_start(ctx, fits):
    # the track grid's band (seeds/000: 28 Hz; seeds/003: about 25 Hz) and beyond;
    # the bounds stop at 15 Hz: slower is the vehicle's bogies and body, and a
    # packet that slow only reshapes the basin
    return [[f, T] for f in (15.0, 22.0, 30.0, 40.0, 55.0, 75.0, 100.0) for T in (0.01, 0.03)]


def _step_start(ctx, fits, best=3):
    # the step's time moves the model only when it crosses a sample, so it is
    # searched, not optimised: the least-squares step at every split with the
    # loads and the offset refitted (step_scan, at the base fit's kinematics;
    # loads unbounded), then the full model's cost (loads within their bounds)
    # at its ``best`` splits
    x = passage_time(ctx)
    theta = list(fits["eq10"].theta[:3])
    A, E, f = _linear_system(BASE, ctx, theta, ctx.start["loads_kN"])
    gain = step_scan(ctx.z_mm - f, orthonormal_columns(np.hstack([A, E])))
    k = min(np.argsort(-gain, kind="stable")[:best],
            key=lambda k: step_cost(ctx, theta, 0.5 * (x[k] + x[k + 1])))
    return [[0.5 * (x[k] + x[k + 1])]]


def step_cost(ctx, theta, step_at):
    """Sum of squared residuals [mm^2] of the zero-line step at passage time
    ``step_at`` (:func:`passage_time`) and the base parameters ``theta``."""
    r = variable_projection(EXTENSIONS["zero_line_step"], ctx, list(theta) + [step_at],
                  ctx.start["loads_kN"])[0]
    return float(r @ r)


def orthonormal_columns(M, rtol=1e-10):
    """An orthonormal basis (n, rank) of the columns of ``M`` (singular values
    below ``rtol`` of the largest dropped: an axle without samples has a zero column)."""
    U, sv, _ = np.linalg.svd(M, full_matrices=False)
    return U[:, sv > rtol * sv[0]]


def step_scan(r, basis=None):
    """Sum of squares that a step after each sample explains in ``r``, beyond the columns ``basis``.

    Element k is what the least-squares step between samples k and k + 1,
    fitted together with the orthonormal columns ``basis`` (n, p) (default
    a free offset), takes out of ``r``: (s_k . r0)^2 / |s_k - U U^T s_k|^2,
    s_k the indicator of the m = n - k - 1 samples after k, U the basis and
    r0 = r - U U^T r. Both follow from sums over the samples after k, so
    every split costs O(p) (with the offset alone, S_k^2 n / (m (n - m)),
    S_k the sum of the demeaned residual after k). Length n - 1 [as r^2].
    """
    n = r.size
    U = np.full((n, 1), 1.0 / np.sqrt(n)) if basis is None else basis
    r0 = r - U @ (U.T @ r)
    tail = np.cumsum(r0[::-1])[::-1][1:]
    tail_u = np.cumsum(U[::-1], axis=0)[::-1][1:]
    den = np.arange(n - 1, 0, -1) - np.sum(tail_u ** 2, axis=1)
    # a split the basis already spans (den 0: a step the loads' columns make) gains nothing
    return np.where(den > 1e-9, tail ** 2 / np.where(den > 1e-9, den, 1.0), 0.0)


def _no_start(ctx, fits):
    return [[]]


BASE = Model("eq10", (), _no_start, (), _base_design)


def _void_bounds(f_min_hz, position=(-0.9, 0.9)):
    """Bounds of the void's depth [mm], length [m], the sensor's place in it
    (``position``; beyond -1 or 1 it lies beside the zone) [-], its ringing's
    frequency (from ``f_min_hz``) [Hz] and decay time [s]."""
    return (0.0, 15.0), (1.1, 9.0), position, (f_min_hz, 200.0), (0.003, 0.2)


EXTENSIONS = {
    "baseline_drift": replace(drift_model(2), variants=drift_orders),
    # the step's time is searched over the splits of the samples (_step_start)
    "zero_line_step": Model("zero_line_step", ("step_at",), _step_start, ((-np.inf, np.inf),),
                            _step_design, coefficients=("step_mm",),
                            min_explained=MIN_EXPLAINED_UNMATCHED),
    # from a constant speed and from trackid fit's passage: where a slow train
    # brakes hard the basins' timing moves by more than L and the fit from a
    # constant speed ends in another minimum (1.35 m/s^2 at 15.5 m/s found
    # as -0.12 m/s^2)
    "speed_change": Model("speed_change", ("acceleration_m_s2",), lambda ctx, fits: [[0.0]],
                          ((-MAX_ACCELERATION_M_S2, MAX_ACCELERATION_M_S2),), _base_design,
                          min_explained=MIN_EXPLAINED_UNMATCHED,
                          kinematic_start=lambda ctx: [ctx.start["passage"]]),
    "foundation_damping": Model("foundation_damping", ("damping_MN_s_per_m2",),
                                lambda ctx, fits: [[0.05], [0.3]], ((0.0, 5.0),), _damped_design,
                                names_above=(("damping_MN_s_per_m2", DAMPING_NAMED_ABOVE),)),
    # the void named is at least two sleeper bays long (a hanging sleeper
    # leaves the rail unsupported between its sound neighbours); shorter
    # unsupported rail is the span between sleepers. It lies under the sensor,
    # or beside it (the sensor up to 0.75 of the zone's length from its nearer
    # end) where the fit under it stops on the zone's end and the one beside
    # explains BESIDE_MARGIN beyond: of the voids centred 1.5 m from the
    # sensor and beside it (15 of seeds 500-519) 11 are named, 6 before.
    # Its ringing may go below the track grid's 15 Hz: the rail bridging the
    # void carries the wheel's unsprung mass (1 t) on 48 EI / l^3, 31 Hz over
    # 2 m, 17 Hz over 3 m, 6 Hz over 6 m (the alternative bound). On the
    # 15 Hz bound the void's ringing sat in 24 of the 50 void and
    # hanging-sleeper records of seeds 500-524; fitted down to 6 Hz alone it
    # fell into a worse minimum on void seed 536 (0.151 against 0.135 mm)
    "void_zone": Model("void_zone", ("depth_mm", "length_m", "position", "frequency_hz", "decay_s"),
                       _void_start, _void_bounds(15.0),
                       _void_design, coefficients=("cos_mm", "sin_mm"), load_dependent=True,
                       kinematics=False, nests=("track_grid_resonance",), defining="z_void_mm",
                       polish=4, min_explained=MIN_EXPLAINED_UNMATCHED,
                       alternative_bounds=_void_bounds(6.0),
                       beside_bounds=(_void_bounds(6.0, (1.0, 2.5)), _void_bounds(6.0, (-2.5, -1.0)))),
    "nonlinear_foundation": Model("nonlinear_foundation", ("stiffening_ratio", "engage_mm"),
                                  _stiffening_start, ((0.0, 6.0), (0.01, 10.0)), _nonlinear_design,
                                  load_dependent=True, kinematics=False,
                                  min_explained=MIN_EXPLAINED_STIFFENING),
    "sensor_base_motion": Model("sensor_base_motion", ("ground_mm_per_100kN", "distance_m"),
                                lambda ctx, fits: [[0.02, 1.5], [0.02, 3.0]], ((0.0, 1.0), (0.5, 8.0)),
                                _base_motion_design),
    "discrete_supports": Model("discrete_supports", ("spacing_m",), _spacing_start, (SPACING_RANGE_M,),
                               _discrete_design, coefficients=("cos", "sin"), load_dependent=True,
                               polish=3, min_explained=MIN_EXPLAINED_UNMATCHED,
                               names_within=(("spacing_m", SLEEPER_SPACING_M),)),
    # a ringing pressed against the band's 15 Hz is something slower (the
    # vehicle, a hanging span): of the track-grid verdicts on the 1871 records
    # logged in sessions 30-32, the 7 with it there were all wrong (4 hanging
    # sleepers, 2 ballast, 1 void) and none of the 398 right ones had it there
    "track_grid_resonance": Model("track_grid_resonance", ("frequency_hz", "decay_s"),
                                  _resonance_start, ((15.0, 200.0), (0.003, 0.2)),
                                  _resonance_design, coefficients=("cos_mm", "sin_mm"),
                                  inside=("frequency_hz",)),
}

#: The sleepers' ripple at one amplitude for every wheel, whatever its load:
#: the shape of a track grid ringing that the rail's profile drives through
#: the unsprung masses (the dynamic force does not scale with the static
#: load), for :func:`load_scaling_delta_bic`.
UNIFORM_RIPPLE = replace(EXTENSIONS["discrete_supports"], name="uniform_ripple",
                         design=partial(_discrete_design, per_wheel=False))


def _linear(A, b):
    """Least squares A x = b by the normal equations; a column of zeros (an
    axle without samples of its own, as in a fit on some bogies) gets 0, as
    the minimum-norm solution gives it, without an SVD of A."""
    gram = A.T @ A
    used = np.diag(gram) > 0
    x = np.zeros(A.shape[1])
    try:
        x[used] = np.linalg.solve(gram[np.ix_(used, used)], (A.T @ b)[used])
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(A, b, rcond=None)[0]
    return x


def _bounded_loads(A, E, b, upper):
    """Least squares of [A E] [loads; c] = b with loads <= ``upper`` (active set).

    A load above its bound is held at it and the others refitted, until none
    is above: a wheel carries at most ``MAX_LOAD_TO_NOMINAL`` times its
    vehicle's nominal load, so a deeper basin than the train's loads can make
    must be the track's (over a void the free loads of Eq. (10) come out two
    or three times too large).
    """
    held = np.zeros(A.shape[1], bool)
    while True:
        x = _linear(np.hstack([A[:, ~held], E]), b - A[:, held] @ upper[held])
        loads = upper.copy()
        loads[~held] = x[:(~held).sum()]
        over = loads > upper
        if not over.any():
            return loads, x[(~held).sum():]
        held |= over


def _linear_system(model, ctx, theta, state_loads):
    """The columns of the loads A [mm/kN] and of the coefficients E at
    ``theta``, and the fixed part f [mm] of the prediction, as the fit solves
    for them: the loads of axles with no samples of their own are known (f)
    or none (their columns zero)."""
    th = dict(zip(BASE_PARAMS + model.params, theta))
    A, E, f = model.design(ctx, th, state_loads)
    f = np.zeros(ctx.n) if f is None else f
    if ctx.zero_step_mm is not None:
        f = f + ctx.zero_step_mm
    off = ~ctx.active
    if off.any():        # axles with no samples of their own: known loads, or none
        if ctx.known_loads_kN is not None:
            f = f + A[:, off] @ ctx.known_loads_kN[off]
        A = A * ctx.active[None, :]
    return A, E, f


def variable_projection(model, ctx, theta, state_loads, *, fixed_coefficients=None):
    """Variable projection at ``theta``: (residual [mm], loads [kN], coefficients, prediction).

    ``state_loads`` set the design of a load-dependent model. With
    ``fixed_coefficients`` only the loads are solved for.
    """
    A, E, f = _linear_system(model, ctx, theta, state_loads)
    b = ctx.z_mm - f
    if fixed_coefficients is None:
        loads, coef = _bounded_loads(A, E, b, ctx.max_loads_kN)
    else:
        coef = fixed_coefficients
        loads = _bounded_loads(A, E[:, :0], b - E @ coef, ctx.max_loads_kN)[0]
    pred = A @ loads + E @ coef + f
    return ctx.z_mm - pred, loads, coef, pred
