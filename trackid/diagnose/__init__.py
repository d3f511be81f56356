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
``context.ANALYSIS_MARGIN_M`` of an axle. The causes and their extensions:

======================  =====================================================
``baseline_drift``      zero line + Legendre P1 to P_n of time (n coefficients,
                        2 to one per second of passage: the BIC chooses)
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
refitted with one amplitude for every wheel (``models.UNIFORM_RIPPLE``): a ripple
that follows the wheel loads is the sleepers' (a deflection over discrete
supports scales with the load), one that does not is the track grid's (the
rail's profile drives it through the unsprung masses, whatever the static
load); see :func:`verdict.load_scaling_delta_bic`. A train whose wheels carry about
equal loads leaves the question open.

A step and a drift of the zero line both change it across the train. The
samples far from the train, in neither fit, tell them apart
(:func:`verdict.step_confirmed`): the change must match the step, and the zero line
must be level on both sides of the train where the sides are long and quiet
enough to show a drift's slope (:func:`verdict.sides_show`), else the drift's fit,
extrapolated to them, must predict the change worse than the step does.

Gain is measured three ways: RMS before and after; the Bayesian information
criterion, charged ln(n_eff) per extra parameter, where n_eff is the sample
count of the residual treated as AR(1) noise, n (1 - rho) / (1 + rho) with rho
its lag-1 autocorrelation (the samples of a 2.4 kHz record are not
independent); and the RMS on held-out axles: fitted on every other bogie, the
extension's parameters predict the others, whose loads alone are refitted
(measured for the findings that could win the verdict, :func:`is_candidate`).

The modules, in the order the record passes them: :mod:`.context` (the
analysis samples and the noise), :mod:`.lines` (the elastic lines),
:mod:`.models` (the base and the extensions), :mod:`.fitting` (variable
projection, standard errors, held-out axles), :mod:`.verdict` (findings and
the criteria), :mod:`.residuals` (the base fit's misfit) and
:mod:`.diagnosis` (:func:`diagnose` and its table).

References
----------
.. [1] seeds/000, Eq. (1), (7)-(10), Sections 3-5.
.. [2] Fryba, L. (1999). Vibration of Solids and Structures under Moving Loads, ch. 6.
.. [3] Johnson, K. L. (1985). Contact Mechanics, Eq. (3.19) (Boussinesq).
"""
from .context import Context, context_from_fit
from .models import BASE, EXTENSIONS, Model
from .fitting import ExtensionFit, fit_model, parameter_covariance
from .verdict import Finding, explained_threshold_mm, is_candidate, rms_beyond, verdict
from .residuals import residual_analysis, residual_spectrum
from .diagnosis import CAUSES, Diagnosis, diagnose, format_diagnosis

__all__ = ["BASE", "CAUSES", "Context", "Diagnosis", "EXTENSIONS", "ExtensionFit", "Finding", "Model",
           "context_from_fit", "diagnose", "explained_threshold_mm", "fit_model", "format_diagnosis",
           "is_candidate", "parameter_covariance", "residual_analysis", "residual_spectrum",
           "rms_beyond", "verdict"]
