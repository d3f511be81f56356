"""What the simulation gets wrong: residual analysis, named causes, extensions, gain.

``trackid diagnose`` takes the static fit of Eq. (10) (seeds/000) as its base
model and asks, for each cause of DESIGN.md section 4, whether an extension of
that model with a few physical parameters explains the record better than the
noise allows by chance. Every model here, base and extensions, is an elastic
line of the passing wheel loads,

.. math:: z(t_j) = \\sum_i F_i\\, g(x_s - x_i(t_j);\\, \\theta) + e(t_j;\\, \\theta)\\,c + f(t_j; \\theta),

linear in the wheel loads F_i and a few coefficients c, nonlinear in a handful
of shape parameters theta. It is fitted by variable projection: for each theta
the loads and coefficients follow by linear least squares, and
``scipy.optimize.least_squares`` searches theta only. One extension costs
a fraction of a second (the void, refined from four starts, a few seconds),
a diagnosis seconds.

The base model is Eq. (10) with one L for the passage, a constant offset
(Eq. 10's z_void) and a train at constant speed, fitted on the samples within
``ANALYSIS_MARGIN_M`` of an axle. The causes and their extensions:

======================  =====================================================
``baseline_drift``      zero line + Legendre P1, P2 of time (2 coefficients)
``zero_line_step``      zero line that jumps once, at a time searched over the
                        samples (2: time, height): a knock on the reference
                        beam; not in DESIGN.md's list, added because the drift
                        and base-motion extensions took such a jump for theirs
``speed_change``        s(t) = v t + a t^2 / 2 (1: a)
``foundation_damping``  steady state of a moving load on a viscoelastic Winkler
                        beam, Fryba (1: eta; track mass of Table 1)
``void_zone``           bilinear support, Eq. (1), solved statically, over a
                        void under the sensor, plus the ringing of the rail
                        that spans and closes it (5: depth, length, the
                        sensor's place in it, frequency, decay time; 2 phase
                        components); it
                        contains ``track_grid_resonance`` and must beat it
``nonlinear_foundation``  a support that stiffens by a ratio r of k beyond
                        the deflection z_e, solved statically like the void
                        (2: r, z_e)
``sensor_base_motion``  rail minus the reference beam's foot on an elastic
                        half-space, Boussinesq (2: amplitude, distance)
``discrete_supports``   elastic line modulated at the sleeper spacing a
                        (3: a, two phase components)
``track_grid_resonance``  an oscillation of the track grid about each passing
                        wheel, the same for every wheel (4: frequency,
                        decay time, two phase components)
======================  =====================================================

At one constant speed a ringing at the sleeper-passing frequency v/a and the
sleepers' ripple are one signal. Where both qualify there, the ripple is
refitted with one amplitude for every wheel (``UNIFORM_RIPPLE``): a ripple
that follows the wheel loads is the sleepers' (a deflection over discrete
supports scales with the load), one that does not is the track grid's (the
rail's profile drives it through the unsprung masses, whatever the static
load); see :func:`load_scaling_delta_bic`. A train whose wheels carry about
equal loads leaves the question open.

A step and a drift of the zero line both change it across the train. The
samples far from the train, in neither fit, tell them apart
(:func:`step_confirmed`): the change must match the step, and the zero line
must be level on both sides of the train where the sides are long and quiet
enough to show a drift's slope (:func:`sides_show`), else the drift's fit,
extrapolated to them, must predict the change worse than the step does.

Gain is measured three ways: RMS before and after; the Bayesian information
criterion, charged ln(n_eff) per extra parameter, where n_eff is the sample
count of the residual treated as AR(1) noise, n (1 - rho) / (1 + rho) with rho
its lag-1 autocorrelation (the samples of a 2.4 kHz record are not
independent); and the RMS on held-out axles: fitted on every other bogie, the
extension's parameters predict the others, whose loads alone are refitted
(measured for the findings that could win the verdict, :func:`is_candidate`).

References
----------
.. [1] seeds/000, Eq. (1), (7)-(10), Sections 3-5.
.. [2] Fryba, L. (1999). Vibration of Solids and Structures under Moving Loads, ch. 6.
.. [3] Johnson, K. L. (1985). Contact Mechanics, Eq. (3.19) (Boussinesq).
"""
import time
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Callable, NamedTuple

import numpy as np
from scipy import optimize

from . import elastic
from .dynamics import decay_length, steady_state_deflection
from .params import TRACK_PARAMETERS
from .identify import MAX_LOAD_TO_NOMINAL, on_bound
from .passage import (MAX_ACCELERATION_M_S2, effective_fraction, lag1_correlation, noise_level,
                      zero_line_change, zero_line_sides, zero_line_slopes)
from .record import finite_or_none

#: Samples within this distance of an axle enter the diagnosis [m].
ANALYSIS_MARGIN_M = 3.0
#: Analysis samples are at least this far apart in train travel [m].
ANALYSIS_SPACING_M = 0.02
#: Track mass per length assumed by the damped line [kg/m] (Table 1 of seeds/000).
MASS_PER_LENGTH = TRACK_PARAMETERS["paper-table1"]["mass_per_length"]
#: An extension is a finding when it lowers the BIC by at least this much ...
MIN_DELTA_BIC = 10.0
#: ... and the RMS it explains, sqrt(rms_before^2 - rms_after^2), is at least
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
#: A ringing within this fraction of the sleeper-passing frequency v/a of the
#: discrete-support fit is that modulation (DESIGN.md section 4: the track
#: grid's band is independent of v/a).
SLEEPER_PASSING_TOLERANCE = 0.05
#: An ``inside`` parameter (``Model.inside``) within this share of a bound
#: (at least 1 in its unit, :func:`trackid.identify.on_bound`) is pressed on
#: it: 0.015 Hz above the track grid's 15 Hz lies far within the frequency's
#: standard error (at least the 0.8 Hz half-width of the longest decay, 0.2 s),
#: and least_squares stopped 1e-4 Hz above it on hanging seed 124 at 15 um.
PRESSED_RTOL = 1e-3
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
#: A load-dependent model (contact states solved at every sample) refines the
#: starts its grid picks on the samples of at most this many axles, evenly
#: spread bogies, where the record has more (:func:`spread_bogies`), and only
#: the best of them on all samples: every axle crosses the same support, and
#: a whole train's 56 axles cost a void fit about 1000 evaluations of 60 ms.
COARSE_AXLES = 16
#: The named causes of DESIGN.md section 4, in its order.
CAUSES = ("foundation_damping", "void_zone", "discrete_supports", "track_grid_resonance",
          "nonlinear_foundation", "sensor_base_motion", "speed_change", "baseline_drift",
          "zero_line_step")


# --------------------------------------------------------------------------- context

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
        model (``states`` of :func:`bilinear_support_columns`); not copied by
        ``replace``.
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


# --------------------------------------------------------------------------- elastic lines

def where_near(x, reach, f, *args):
    """``f(x, *args)`` where ``|x| < reach``, 0 elsewhere, without evaluating ``f`` there.

    A whole train puts 50 axles and more in every sample's row of the design,
    of which a handful are near the sensor: the elastic line and the wave
    packets decay as e^(-|x|/L) and e^(-|tau|/T), and beyond ``REACH`` of
    those lengths an axle's share is below e^-32 (1e-14) of its peak.

    Parameters
    ----------
    x : numpy.ndarray
    reach : float or numpy.ndarray
        Broadcast against ``x``.
    f : callable
        Elementwise, called on the near entries of ``x`` and of ``args``.
    args : numpy.ndarray
        Broadcast against ``x``.
    """
    near = np.abs(x) < reach
    values = f(x[near], *(np.broadcast_to(a, x.shape)[near] for a in args))
    out = np.zeros(x.shape, dtype=values.dtype)
    out[near] = values
    return out


#: Distance, in decay lengths, beyond which an axle's share is dropped (:func:`where_near`).
REACH = elastic.NEGLIGIBLE_DECAY_LENGTHS


def elastic_columns(rel_m, L_m, ei):
    """Deflection per unit wheel load of each axle, Eq. (7)-(9) [mm/kN], shape of ``rel_m``.

    ``L_m`` is one value or one per axle.
    """
    L = np.broadcast_to(np.asarray(L_m, float), rel_m.shape[1:])
    eta = where_near(rel_m, REACH * L, elastic.shape_function, L)
    return eta * elastic.peak_deflection(1e3, ei, L) * 1e3


def damped_columns(rel_m, L_m, ei, speed_m_s, damping, mass_per_length=MASS_PER_LENGTH):
    """Steady-state deflection per unit load on a viscoelastic Winkler beam [mm/kN].

    Fryba's moving-load solution (``trackid.dynamics.steady_state_deflection``)
    with the foundation modulus k = 4 EI / L^4 of the fitted L; at zero damping
    and speed it is the elastic line of Eq. (7)-(9).
    """
    beam = dict(speed=speed_m_s, ei=ei, mass_per_length=mass_per_length,
                modulus=float(elastic.foundation_modulus(ei, L_m)), damping=damping)
    return where_near(rel_m, REACH * decay_length(**beam),
                      lambda xi: steady_state_deflection(xi, force=1e3, **beam)) * 1e3


def boussinesq_columns(rel_m, distance_m):
    """Surface deflection of an elastic half-space at lateral distance d, relative to x = 0.

    w(x) / w(0) = d / sqrt(d^2 + x^2), the shape of Boussinesq's 1/r for a
    point load at distance sqrt(d^2 + x^2) (Johnson Eq. 3.19) [-].
    """
    return distance_m / np.sqrt(distance_m ** 2 + rel_m ** 2)


def bilinear_support_columns(rel_m, L_m, ei, *, depth_m, start_m, end_m, loads_kN, below=-1.0,
                             above=0.0, spacing_m=0.15, step_m=0.08, max_iterations=20,
                             states=None):
    """Static deflection at the sensor where the support is bilinear, Eq. (1) solved exactly.

    The rail is the infinite Winkler beam of Eq. (7)-(9) (modulus k of L_m)
    except over [start_m, end_m] (sensor at x = 0), where the support reacts
    k (1 + below) u up to the deflection ``depth_m`` and k (1 + above) beyond
    it, continuously: a void is below = -1, above = 0 (no support until the
    gap is closed); a stiffening foundation is below = 0, above > 0. The
    change of support is discretised into point reactions at ``spacing_m``:
    with G the elastic line's Green's function and beta the change per point
    (``below`` or ``above`` by its contact state D, over where u_v > depth),
    (I + G k h beta) u_v = u_0 + G k h D (above - below) depth, u_0 the
    deflection of the uniform rail under the loads; the states are found by
    an active set per sample. Given the states, the deflection is linear in
    the loads. The support law is monotone, so the states are unique: the
    active set may start anywhere (``states``) and ends at the same ones.

    Parameters
    ----------
    rel_m : numpy.ndarray
        Sensor minus axle position (n, n_axles) [m].
    L_m, ei : float
        Characteristic length [m], bending stiffness [N m^2].
    depth_m, start_m, end_m : float
        Deflection where the support changes [m] and the extent of the
        bilinear support relative to the sensor [m].
    loads_kN : numpy.ndarray
        Wheel loads that set the contact states [kN].
    below, above : float
        Support modulus minus k, relative to k, below and beyond ``depth_m`` [-].
    spacing_m : float
        Spacing of the point reactions that discretise the zone [m].
    step_m : float
        The solve is made at samples this far apart in train travel and
        interpolated linearly between them [m].
    max_iterations : int
        Passes of the active set at most.
    states : dict, optional
        Contact states of earlier solves by the shape (samples, points) of
        the discretised zone: where this solve's shape is there, its active
        set starts from them (a fit's next evaluation closes nearly the
        same points), and it is updated with the states found. The
        columns do not depend on it unless the active set fails to settle
        from there: then it starts again from the uniform rail's states.

    Returns
    -------
    columns : numpy.ndarray
        Deflection per unit load (n, n_axles) [mm/kN], at the contact states of ``loads_kN``.
    gap_term : numpy.ndarray
        Deflection due to the bend of the support law at ``depth_m``, (n,) [mm].
    """
    travel = -rel_m[:, 0]
    keep = _thinned(travel, step_m)
    if keep.size < travel.size:
        cols, gap = bilinear_support_columns(
            rel_m[keep], L_m, ei, depth_m=depth_m, start_m=start_m, end_m=end_m, loads_kN=loads_kN,
            below=below, above=above, spacing_m=spacing_m, step_m=0.0, max_iterations=max_iterations,
            states=states)
        # linear interpolation, the weights shared by every column
        kept = travel[keep]
        j = np.clip(np.searchsorted(kept, travel, side="right") - 1, 0, keep.size - 2)
        w = ((travel - kept[j]) / (kept[j + 1] - kept[j]))[:, None]
        both = np.column_stack([cols, gap])
        both = both[j] + w * (both[j + 1] - both[j])
        return both[:, :-1], both[:, -1]
    length = end_m - start_m
    nv = max(3, int(np.ceil(length / spacing_m)))
    h = length / nv
    xv = start_m + h * (np.arange(nv) + 0.5)
    k = float(elastic.foundation_modulus(ei, L_m))
    peak = float(elastic.peak_deflection(1.0, ei, L_m))               # m/N
    green = lambda d: elastic.shape_function(d, L_m) * peak
    # only the axles within REACH * L of the zone change its support; each
    # sample's are gathered first (m of them at most), the others' elastic
    # line is the plain one (where_near)
    x_axle = -rel_m                                                    # axle positions [m]
    reach = REACH * L_m
    near = (x_axle > start_m - reach) & (x_axle < end_m + reach)
    m = max(1, int(near.sum(axis=1).max()))
    idx = np.argsort(~near, axis=1, kind="stable")[:, :m]              # (n, m) axle numbers
    gathered = np.take_along_axis(near, idx, axis=1)
    # the others stand 1000 L off: their elastic line underflows to exactly 0
    x_near = np.where(gathered, np.take_along_axis(x_axle, idx, axis=1), end_m + 1e3 * L_m)
    loads_near = np.where(gathered, np.asarray(loads_kN, float)[idx], 0.0)
    gvv = green(xv[:, None] - xv[None, :]) * k * h                    # (nv, nv)
    gsv = green(xv) * k * h                                            # (nv,)
    u0 = line_sums_at_points(xv, x_near, loads_near * 1e3, L_m) * peak  # (n, nv) m
    # the support law's bend at the depth, per set of states
    bend = lambda over, inverse: ((above - below) * depth_m
                                  * (over[inverse.first] @ gvv.T)[inverse.which])[..., None]

    def settle(over):
        # the active set from ``over``: the states it settles at and their
        # inverse, or the states of its last pass and None
        for _ in range(max_iterations):
            inverse = _support_inverse(gvv, over, below, above)
            new = _support_apply(inverse, u0[..., None] + bend(over, inverse))[..., 0] > depth_m
            if np.array_equal(new, over):
                return over, inverse
            over = new
        return over, None

    cold = u0 > depth_m
    kept = None if states is None else states.get(cold.shape)
    over, inverse = settle(cold if kept is None else kept)
    if inverse is None and kept is not None:       # the kept states did not settle
        over, inverse = settle(cold)
    if inverse is None:        # the last pass moved the states: solve at the new ones
        inverse = _support_inverse(gvv, over, below, above)
    if states is not None:
        states[over.shape] = over
    beta = np.where(over, above, below)
    # sensor: u_s = u_0,s - gsv (beta u_v - D (above - below) depth), with
    # u_v = (I + G beta)^-1 rhs: the sensor's row y = (gsv beta) (I + G beta)^-1
    # once per set of states, then a dot product per axle (not a solve)
    y = np.einsum("uv,uvw->uw", gsv * beta[inverse.first], inverse.inverses)[inverse.which]  # (n, nv)
    change = line_sums_at_axles(xv, x_near, y, L_m) * peak              # (n, m) m/N
    cols = elastic_columns(rel_m, L_m, ei) * 1e-6                      # m/N
    rows = np.nonzero(gathered)
    cols[rows[0], idx[rows]] -= change[rows]
    gap = -np.einsum("nv,nv->n", y, bend(over, inverse)[..., 0]) + (above - below) * (over * depth_m) @ gsv
    return cols * 1e6, gap * 1e3


#: c of the elastic line's complex form: eta(d) = Re w + Im w, w = exp(C_LINE |d| / L) (Eq. 9).
C_LINE = complex(-1.0, 1.0)


def line_sums_at_points(points_m, axles_m, weights, L_m):
    """Sum over the axles of weight times the shape function of Eq. (9) at each point [-].

    sum_m weights[n, m] eta(p_v - x[n, m]): (n, nv), for points p (nv,)
    ascending and axles x (n, m). On either side of an axle eta is the real
    plus imaginary part of a product, exp(c p) exp(-c x) or exp(-c p)
    exp(c x) (c = (-1 + i) / L), so the axles are summed into bins between
    the points and the bins cumulated: O(n (nv + m)) instead of n nv m
    evaluations of exp, cos and sin. The exponentials are taken on the side
    where they are used only (clipped to the points' range), so that far
    axles neither overflow nor count.
    """
    c = C_LINE / L_m
    n, nv = axles_m.shape[0], points_m.size
    j = np.searchsorted(points_m, axles_m, side="left")      # points below each axle
    # axles at or below p_v (j <= v) bring exp(-c x), those above exp(c x)
    low, high = (np.zeros((n, nv + 1), complex) for _ in range(2))
    lw = weights * np.exp(-c * np.minimum(axles_m, points_m[-1]))
    hw = weights * np.exp(c * np.maximum(axles_m, points_m[0]))
    rows = np.arange(n)
    for col in range(axles_m.shape[1]):        # one axle per row at a time: no repeated bins
        low[rows, j[:, col]] += lw[:, col]
        high[rows, j[:, col]] += hw[:, col]
    below = np.cumsum(low, axis=1)[:, :nv]
    above = np.cumsum(high[:, :0:-1], axis=1)[:, ::-1]            # bins v + 1 onward
    out = np.exp(c * points_m) * below + np.exp(-c * points_m) * above
    return out.real + out.imag


def line_sums_at_axles(points_m, axles_m, weights, L_m):
    """Sum over the points of weight times the shape function of Eq. (9) at each axle [-].

    sum_v weights[n, v] eta(p_v - x[n, m]): (n, m), for points p (nv,)
    ascending and axles x (n, m), by the same factors as
    :func:`line_sums_at_points`, cumulated over the points.
    """
    c = C_LINE / L_m
    n, nv = weights.shape
    k = np.searchsorted(points_m, axles_m, side="right")     # points at or below each axle
    below = np.zeros((n, nv + 1), complex)
    np.cumsum(weights * np.exp(-c * points_m), axis=1, out=below[:, 1:])
    above = np.zeros((n, nv + 1), complex)
    above[:, :nv] = np.cumsum((weights * np.exp(c * points_m))[:, ::-1], axis=1)[:, ::-1]
    out = (np.exp(c * np.maximum(axles_m, points_m[0])) * np.take_along_axis(below, k, axis=1)
           + np.exp(-c * np.minimum(axles_m, points_m[-1])) * np.take_along_axis(above, k, axis=1))
    return out.real + out.imag


def void_columns(rel_m, L_m, ei, **kwargs):
    """Static deflection at the sensor over a void zone, Eq. (1): :func:`bilinear_support_columns`
    with no support until the rail has closed the gap ``depth_m``."""
    return bilinear_support_columns(rel_m, L_m, ei, below=-1.0, above=0.0, **kwargs)


def _thinned(travel, step_m):
    """Indices of samples at least ``step_m`` of travel apart, first and last included."""
    if step_m <= 0 or travel.size < 3:
        return np.arange(travel.size)
    cell = np.floor((travel - travel[0]) / step_m)
    keep = np.flatnonzero(np.r_[True, np.diff(cell) != 0])
    return np.unique(np.r_[keep, travel.size - 1])


#: Samples whose support solutions are applied at once (:func:`_support_apply`).
SUPPORT_CHUNK = 256


class SupportInverse(NamedTuple):
    """(I + G beta)^-1 per distinct set of contact states (:func:`_support_inverse`)."""

    inverses: np.ndarray    # (u, nv, nv)
    which: np.ndarray       # (n,): each sample's set
    first: np.ndarray       # (u,): the first sample of each set


def _support_inverse(gvv, over, below, above):
    """(I + G beta)^-1 of every distinct set of contact states ``over`` (n, nv),
    which of them each sample has, and the first sample of each
    (:class:`SupportInverse`).

    The matrix depends on the sample only through its contact states, and
    few samples differ in them (a wheel closes the gap over a handful of
    points at a time): one inverse per distinct set, all in one call.
    """
    # rows of states as bytes (np.unique along an axis of booleans is 100 times slower)
    packed = np.ascontiguousarray(np.packbits(over, axis=1))
    _, first, which = np.unique(packed.view(np.dtype((np.void, packed.shape[1])))[:, 0],
                                return_index=True, return_inverse=True)
    beta = np.where(over[first], above, below)                         # (u, nv)
    return SupportInverse(np.linalg.inv(np.eye(gvv.shape[0])[None] + gvv[None] * beta[:, None, :]),
                          which, first)


def _support_apply(inverse, rhs):
    """X = (I + G beta)^-1 rhs for every sample, rhs (n, nv, k), with
    ``inverse`` from :func:`_support_inverse`."""
    inverses, which = inverse.inverses, inverse.which
    out = np.empty_like(rhs)
    # in chunks of samples: the gathered inverses of a whole train would take
    # n nv^2 doubles
    for lo in range(0, rhs.shape[0], SUPPORT_CHUNK):
        rows = slice(lo, lo + SUPPORT_CHUNK)
        out[rows] = inverses[which[rows]] @ rhs[rows]
    return out


def ringing_columns(t_s, passing_s, frequency_hz, decay_s):
    """The track grid ringing as each wheel passes: two columns of wave packets [-].

    Sum over the axles of exp(-|tau| / T) (cos, sin)(2 pi f tau), tau = t -
    t_j the time since axle j passed the sensor: an oscillation at the track
    grid's frequency f, excited while a wheel rolls over the track near the
    sensor and dying away within T on either side, with the same phase for
    every wheel (they roll over the same rail).

    The sum is exact and costs O(n + n_axles): with the passing times sorted,
    the packets of the axles passed by sample t are P_k exp(a (t - t_k)),
    a = -1/T + 2 pi i f and t_k the latest passing, where P_k = 1 + P_(k-1)
    exp(a (t_k - t_(k-1))); those still to come likewise backwards. On a
    whole train (48 axles, 28 516 samples) that is 12 times as fast as the
    packets summed within 32 T of each axle (``python -m trackid.bench designs``).

    Parameters
    ----------
    t_s : numpy.ndarray
        Sample times, (n,) [s].
    passing_s : numpy.ndarray
        Times the axles pass the sensor, on the clock of ``t_s``, (n_axles,) [s].
    frequency_hz, decay_s : float
        f [Hz] and T [s].

    Returns
    -------
    numpy.ndarray, shape (n, 2)
    """
    c = np.sort(np.asarray(passing_s, float))
    omega = 2 * np.pi * frequency_hz
    past, ahead = complex(-1.0 / decay_s, omega), complex(1.0 / decay_s, omega)
    behind, before = np.ones(c.size, complex), np.ones(c.size, complex)
    for k in range(1, c.size):
        behind[k] += behind[k - 1] * np.exp(past * (c[k] - c[k - 1]))
        before[-1 - k] += before[-k] * np.exp(ahead * (c[-1 - k] - c[-k]))
    k = np.searchsorted(c, t_s, side="right")          # axles passed by each sample
    packets = np.zeros(t_s.shape, complex)
    passed, coming = k > 0, k < c.size
    packets[passed] = behind[k[passed] - 1] * np.exp(past * (t_s[passed] - c[k[passed] - 1]))
    packets[coming] += before[k[coming]] * np.exp(ahead * (t_s[coming] - c[k[coming]]))
    return np.column_stack([packets.real, packets.imag])


def _ringing(ctx, th):
    """:func:`ringing_columns` at the samples of ``ctx`` for the passage and ringing of ``th``."""
    return ringing_columns(ctx.t_s - ctx.t_ref_s - th["shift_s"], ctx.offsets_m / th["speed_m_s"],
                           th["frequency_hz"], th["decay_s"])


# --------------------------------------------------------------------------- models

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
    inside: tuple = ()
    names_within: tuple = ()
    names_above: tuple = ()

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


def _legendre(x):
    """Legendre P1, P2 of passage time ``x``, held beyond 1.5 from the passage's middle."""
    x = np.clip(x, -1.5, 1.5)
    return np.column_stack([x, 1.5 * x * x - 0.5])


def _legendre_time(ctx):
    return _legendre(passage_time(ctx))


def drift_change_mm(ctx, drift):
    """The change of the zero line that the drift fit ``drift`` (an
    ExtensionFit of ``baseline_drift``) predicts between the mean times of
    the two sides of the record (``Context.zero_change``) [mm]."""
    z = ctx.zero_change
    P = _legendre(passage_time(ctx, np.array([z.get("before_s", np.nan), z.get("after_s", np.nan)])))
    c = np.array([drift.parameters["drift_P1_mm"], drift.parameters["drift_P2_mm"]])
    return float(np.diff(P @ c)[0])


def _drift_design(ctx, th, loads):
    a, e, _ = _base_design(ctx, th, loads)
    return a, np.hstack([e, _legendre_time(ctx)]), None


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
        centre, half = _void_centre(th), 0.5 * th["length_m"]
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
    return cols, np.hstack([_offset(ctx), _ringing(ctx, th)]), gap


def _void_centre(th):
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
    return elastic_columns(rel, th["L_m"], ctx.ei), np.hstack([_offset(ctx), _ringing(ctx, th)]), None


def _uniform_grid(ctx):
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
    r = _evaluate(EXTENSIONS["zero_line_step"], ctx, list(theta) + [step_at],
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


def _void_bounds(f_min_hz):
    """Bounds of the void's depth [mm], length [m], the sensor's place in it
    [-], its ringing's frequency (from ``f_min_hz``) [Hz] and decay time [s]."""
    return (0.0, 15.0), (1.1, 9.0), (-0.9, 0.9), (f_min_hz, 200.0), (0.003, 0.2)


EXTENSIONS = {
    "baseline_drift": Model("baseline_drift", (), _no_start, (), _drift_design,
                            coefficients=("drift_P1_mm", "drift_P2_mm"),
                            min_explained=MIN_EXPLAINED_UNMATCHED),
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
    # the void named is one under the sensor, at least two sleeper bays long
    # (a hanging sleeper leaves the rail unsupported between its sound
    # neighbours); shorter unsupported rail is the span between sleepers.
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
                       alternative_bounds=_void_bounds(6.0)),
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


# --------------------------------------------------------------------------- fitting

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
    bounds : tuple of (lo, hi)
        The bounds of the extra parameters it was fitted within (the model's
        ``bounds`` or ``alternative_bounds``).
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
    bounds: tuple = field(repr=False, default=None)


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


def _evaluate(model, ctx, theta, state_loads, *, fixed_coefficients=None):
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
    the better kept; from ``theta0`` within ``bounds`` only.
    """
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
            return _evaluate(model, on, full, state_loads)[0]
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
            cost = [float(np.sum(_evaluate(model, ctx, z, loads)[0] ** 2)) for z in starts]
            starts = [starts[i] for i in polished_starts(cost, [z[0] for z in starts], model.polish)]
        on = coarse if k == 0 and coarse is not None else ctx
        x0, res = min(((x0, refine(x0, on, nfev, loads)) for x0 in starts), key=lambda p: p[1].cost)
        x = x0.copy()
        x[free] = res.x
        if on is not ctx:     # from the best refinement on part of a long train, on all of it
            res = refine(x, ctx, nfev, loads)
            x[free] = res.x
        r, loads, coef, pred = _evaluate(model, ctx, x, loads)
    names = BASE_PARAMS + model.params
    se = np.zeros(x.size)
    se[free] = np.sqrt(np.maximum(np.diag(parameter_covariance(res.jac, r)), 0.0))
    params = dict(zip(names, map(float, x)))
    params.update(zip(model.coefficients, map(float, coef[1:])))
    params["offset_mm"] = float(coef[0])
    se = dict(zip(names, se))
    if model.coefficients:
        se.update(zip(model.coefficients, _coefficient_se(model, ctx, x, loads, r)))
    return ExtensionFit(model.name, params, se, loads, pred,
                        float(np.sqrt(np.mean(r ** 2))), model.n_params, x, coef, model.bounds)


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


def _coefficient_se(model, ctx, theta, loads, r):
    """Standard errors of the extra linear coefficients at the fitted shape ``theta``
    (the loads and coefficients as a linear least-squares fit, :func:`parameter_covariance`)."""
    A, E, _ = model.design(ctx, dict(zip(BASE_PARAMS + model.params, theta)), loads)
    X = np.hstack([A[:, ctx.active], E])
    return np.sqrt(np.maximum(np.diag(parameter_covariance(X, r)), 0.0))[-len(model.coefficients):]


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


def quiet_samples(t, z, rel, *, clearance_m=8.0):
    """The samples that carry only the sensor's noise, each part with its straight line removed.

    The samples before the first axle comes within ``clearance_m`` carry only
    the sensor's noise (white, mains hum, quantisation); between and after the
    axles a voided rail may still ring. A straight line is removed so that a
    slow drift does not count as noise. With fewer than 200 such samples the
    tail after the train is used as well.

    Returns
    -------
    list of (numpy.ndarray, numpy.ndarray)
        (times [s], detrended deflection [as z]) per part of at least 200 samples.
    """
    ok = np.isfinite(z)
    lead = ok & (rel[:, 0] > clearance_m)
    tail = ok & (rel[:, -1] < -clearance_m)
    parts = [np.flatnonzero(lead)] + ([np.flatnonzero(tail)] if lead.sum() < 200 else [])
    return [(t[i], z[i] - np.polyval(np.polyfit(t[i], z[i], 1), t[i])) for i in parts if i.size >= 200]


def noise_model(quiet, *, lag=1, fallback_m=0.0):
    """Noise level [as z] and lag-``lag`` autocorrelation of a record, from its
    :func:`quiet_samples` ``quiet``; ``fallback_m`` with no correlation where it has none."""
    res = [q for _, q in quiet]
    if not res:
        return fallback_m, 0.0
    rho = float(np.mean([q[lag:] @ q[:-lag] / max(q @ q, 1e-300) for q in res]))
    return float(np.std(np.concatenate(res))), rho


#: Largest ratio of the noise read from the quiet samples to the record's
#: sample-to-sample noise level for the quiet samples to count as quiet [-]:
#: 0.18-2.0 on 324 hidden-cause records of seeds 500-524 at 5 um (median
#: 0.97; the highest where the ground moves before the train, in base-motion
#: records); 72 where a fit timed the train a bogie late and the samples
#: before its first axle carried the real first bogie (hanging-sleeper seed
#: 505 before session 27's passage check: 1.59 mm against 0.022 mm).
MAX_QUIET_TO_DIFFERENCE_NOISE = 10.0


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


def line_absorbed_mm(model, ctx, fitted, line, *, spread=3.0):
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
    model : Model
    ctx : Context
    fitted : ExtensionFit
        The extension's fit: its parameters and loads set the columns.
    line : dict
        :func:`steady_line`.
    """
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


def holdout_rms(model, ctx, fitted):
    """RMS on held-out bogies [mm]: fitted on one fold, predicted on the other, both ways.

    The model's parameters and coefficients come from the fit to one fold;
    on the other only the wheel loads are refitted (they are the axles' own).
    The tails of the other fold's basins are modelled with the loads of the
    fit to all samples.
    """
    sq = 0.0
    # within the bounds the fit to all samples kept (Model.alternative_bounds)
    model = replace(model, bounds=fitted.bounds or model.bounds)
    known = replace(ctx, known_loads_kN=fitted.loads_kN)
    for k in (0, 1):
        train, test = known.subset(ctx.fold == k), known.subset(ctx.fold != k)
        if train.n < 50 or test.n < 50:
            return float("nan")
        f = fit_model(model, train, theta0=fitted.theta, max_nfev=10)
        r = _evaluate(model, test, f.theta, fitted.loads_kN, fixed_coefficients=f.coefficients)[0]
        sq += float(r @ r)
    return float(np.sqrt(sq / ctx.n))


# --------------------------------------------------------------------------- diagnosis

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
    #: predicts (``drift_predicts_mm``, :func:`drift_change_mm`); None otherwise
    zero_line_change: dict = None

    @property
    def explained_mm(self):
        return rms_beyond(self.rms_before_mm, self.rms_after_mm)

    def to_dict(self):
        return {"cause": self.cause, "parameters": self.parameters,
                "standard_errors": self.se, "n_params": self.n_params,
                "rms_before_mm": self.rms_before_mm, "rms_after_mm": self.rms_after_mm,
                "explained_rms_mm": self.explained_mm, "delta_bic": self.delta_bic,
                "holdout_rms_before_mm": self.holdout_rms_before_mm,
                "holdout_rms_after_mm": self.holdout_rms_after_mm,
                "delta_bic_over_nested": self.beats,
                "load_scaling_delta_bic": finite_or_none(self.load_scaling_delta_bic),
                "steady_line_before_train": (None if self.steady_line is None else
                                             {k: finite_or_none(v) for k, v in self.steady_line.items()}),
                "zero_line_change_across_train": (None if self.zero_line_change is None else
                                                   {k: finite_or_none(v)
                                                    for k, v in self.zero_line_change.items()}),
                "notes": list(self.notes),
                "seconds": self.seconds}


def delta_bic(r_before, r_after, n_params, noise_rho):
    """BIC of the extension minus the base's, for AR(1) noise.

    BIC = n_eff ln(RSS / n) + k ln(n_eff), with the effective sample count
    n_eff = n (1 - rho) / (1 + rho) of the record's noise (lag-1
    autocorrelation rho of its quiet samples, :func:`noise_model`).
    """
    n_eff = r_after.size * effective_fraction(noise_rho)
    ratio = max(float(r_after @ r_after), 1e-300) / max(float(r_before @ r_before), 1e-300)
    return float(n_eff * np.log(ratio) + n_params * np.log(n_eff))


def explained_threshold_mm(cause, noise_mm):
    """The RMS [mm] the extension of ``cause`` must explain to be named (``Model.min_explained``)."""
    return EXTENSIONS[cause].min_explained * noise_mm


def rms_beyond(rms, part):
    """What an RMS ``rms`` carries beyond a part ``part`` of it, in quadrature:
    sqrt(rms^2 - part^2), 0 where ``part`` is the larger [as rms]."""
    return float(np.sqrt(max(rms ** 2 - part ** 2, 0.0)))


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
    line["absorbed_mm"] = (line_absorbed_mm(EXTENSIONS[finding.cause], ctx, fitted, line)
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
    least as well as the step of ``finding`` does (False where it was not fitted)."""
    z = finding.zero_line_change or {}
    d = z.get("change_mm", np.nan)
    return bool(abs(d - z.get("drift_predicts_mm", np.nan)) <= abs(d - finding.parameters["step_mm"]))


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
        return {"schema": "trackid.diagnose/1", "record": self.record, "channel": self.channel,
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


def diagnose(fit, *, channel=None, causes=CAUSES, holdout=True, progress=None):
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
        could win the verdict (the others report NaN).
    progress : callable, optional
        Called with a line of text as each extension is fitted.

    Returns
    -------
    Diagnosis
    """
    t_start = time.perf_counter()
    ctx = read = context_from_fit(fit, channel=channel)
    base = as_read = fit_model(BASE, ctx)
    found, fits, early = {}, {}, {}
    if "zero_line_step" in causes:
        t0 = time.perf_counter()
        ext = fits["zero_line_step"] = fit_model(EXTENSIONS["zero_line_step"], ctx,
                                                 base_theta=base.theta[:3], fits={"eq10": base})
        drift = None
        if "baseline_drift" in causes:     # kept for the drift's finding unless the step is fitted out
            t1 = time.perf_counter()
            drift = fit_model(EXTENSIONS["baseline_drift"], ctx, base_theta=base.theta[:3])
            early["baseline_drift"] = (drift, time.perf_counter() - t1)
        found["zero_line_step"] = step_finding(ctx, base, ext, drift, time.perf_counter() - t0)
        if progress:
            progress(f"zero_line_step: rms {ext.rms_mm:.4f} mm, dBIC "
                     f"{found['zero_line_step'].delta_bic:+.1f} ({time.perf_counter() - t0:.1f} s)")
        if is_candidate(found["zero_line_step"], ctx.noise_mm):
            ctx, early = corrected_for_step(ctx, ext), {}
            base = fit_model(BASE, ctx)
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
    findings = [found[c] for c in causes]
    # held-out axles only for the candidates: the others cannot win the verdict
    candidates = [i for i, f in enumerate(findings) if is_candidate(f, ctx.noise_mm)]
    if holdout and candidates:
        if progress:
            progress(f"held-out bogies for {', '.join(findings[i].cause for i in candidates)}")
        ho_base = holdout_rms(BASE, ctx, base)
        for i in candidates:
            f = findings[i]
            t0 = time.perf_counter()
            if f.cause == "zero_line_step":      # the step against the record as read
                before = holdout_rms(BASE, read, as_read)
                ho = holdout_rms(EXTENSIONS[f.cause], read, fits[f.cause])
            else:
                before, ho = ho_base, holdout_rms(EXTENSIONS[f.cause], ctx, fits[f.cause])
            findings[i] = replace(f, holdout_rms_before_mm=before, holdout_rms_after_mm=ho,
                                  seconds=f.seconds + time.perf_counter() - t0)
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


def new_finding(ctx, base, cause, ext, seconds):
    """The Finding of extension fit ``ext`` of ``cause`` against the base fit ``base``."""
    model = EXTENSIONS[cause]
    reported, notes = _reported(ctx, model, ext)
    se = _reported_se(ctx, model, ext)
    if cause == "void_zone" and ext.rms_mm > base.rms_mm:
        # in 1244 of the 2860 diagnoses logged in sessions 34-35, most of them without a void
        notes += (f"fits worse than no void (rms {ext.rms_mm:.4f} against {base.rms_mm:.4f} mm): "
                  f"its zone, {EXTENSIONS[cause].bounds[1][0]:g} m long at least, carries no tension "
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
    and the change the drift's fit ``drift`` predicts (None: not fitted)."""
    z = ctx.zero_change
    change, se = z.get("change_mm", np.nan), z.get("se_mm", np.nan)
    predicted = np.nan if drift is None else drift_change_mm(ctx, drift)
    f = replace(new_finding(ctx, base, "zero_line_step", ext, seconds),
                zero_line_change={**z, "drift_predicts_mm": predicted})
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
                f"of {step_um:+.1f} um does: no step of the sensor")
    return replace(f, notes=f.notes + (note,))


def _compare_nested(ctx, outer, inner, fits, found, record):
    """Set ``found[outer].beats[inner]``: the BIC of ``outer`` minus that of ``inner``.

    The inner model is first refitted from the outer fit's shared
    parameters and kept if that fits better (its own start grid may have
    missed the optimum the outer fit found).
    """
    t0 = time.perf_counter()
    o, i = fits[outer], fits[inner]
    model = EXTENSIONS[inner]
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
        r_open, loads, _, _ = _evaluate(model, ctx, theta, ext.loads_kN)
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
        out["centre_m"] = _void_centre(ext.parameters)
        closed, deepest = _void_reach(ctx, model, ext)
        if not closed:
            out["z_void_lower_bound_mm"] = deepest
            notes = ("the wheels never close the gap in the fitted model, or closing it explains no "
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


# --------------------------------------------------------------------------- residual analysis

def residual_analysis(ctx, base):
    """The base fit's misfit, summarised the ways the causes show up.

    Returns a dict (mm, s, Hz): RMS per axle; loading (axle approaching)
    against unloading flank; light against heavy axles; the zero line (mean
    residual far from the axles) at the start and end of the passage; the
    spread of the axle times about the constant-speed pattern, read from the
    residual's correlation with the basin slope; the residual spectrum's
    peak and the sleeper-passing frequency v / 0.6 m.
    """
    th = dict(zip(BASE_PARAMS, base.theta))
    rel = ctx.relative_m(th["shift_s"], th["speed_m_s"])
    r = ctx.z_mm - base.prediction_mm
    nearest = np.argmin(np.abs(rel), axis=1)
    d = rel[np.arange(ctx.n), nearest]
    rms = lambda x: float(np.sqrt(np.mean(x ** 2))) if x.size else float("nan")
    per_axle = [rms(r[nearest == i]) for i in range(rel.shape[1])]
    loads = base.loads_kN
    heavy = loads >= np.median(loads)
    # timing: residual ~ dz/dx * dx per axle (slope of the fitted basin)
    cols = elastic_columns(rel, th["L_m"], ctx.ei) * loads
    slope = np.gradient(cols, axis=0) / np.gradient(ctx.t_s)[:, None] / th["speed_m_s"]
    shifts = []
    for i in range(rel.shape[1]):
        sel = (nearest == i) & (np.abs(d) < 1.5)
        g = slope[sel, i]
        shifts.append(float(g @ r[sel] / max(g @ g, 1e-300)) if sel.any() else float("nan"))
    freqs, spec = residual_spectrum(ctx, r)
    quiet = np.abs(d) > 2.0
    half = ctx.t_s < np.mean(ctx.span_s)
    return {"rms_per_axle_mm": per_axle,
            "loading_flank_mean_mm": float(np.mean(r[(d > 0) & (d < 1.5)])),
            "unloading_flank_mean_mm": float(np.mean(r[(d < 0) & (d > -1.5)])),
            "light_axles_rms_mm": rms(r[~heavy[nearest]]), "heavy_axles_rms_mm": rms(r[heavy[nearest]]),
            "zero_line_first_half_mm": float(np.mean(r[quiet & half])) if (quiet & half).any() else None,
            "zero_line_second_half_mm": float(np.mean(r[quiet & ~half])) if (quiet & ~half).any() else None,
            "axle_position_error_m": shifts,
            "spectrum_peak_hz": float(freqs[np.argmax(spec[1:]) + 1]),
            "sleeper_passing_hz_at_0.6m": th["speed_m_s"] / 0.6}


def residual_spectrum(ctx, r):
    """One-sided amplitude spectrum of the residual on the uniform grid (gaps zero) [Hz, mm]."""
    grid, idx = _uniform_grid(ctx)
    x = np.zeros(grid.size)
    x[idx] = r
    amp = np.abs(np.fft.rfft(x * np.hanning(x.size))) * 2 / max(len(r), 1)
    return np.fft.rfftfreq(x.size, 1 / ctx.sampling_rate_hz), amp


# --------------------------------------------------------------------------- output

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
        par = ", ".join(f"{k}={v:.4g}" for k, v in f.parameters.items() if k != "L_m")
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
              "noise; value: named by a parameter's value instead, see its note); dBIC < 0 favours the extension (AR(1) effective sample count); "
              "holdout: rms on held-out bogies before -> after"]
    return "\n".join(lines)
