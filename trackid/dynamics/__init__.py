"""Forward dynamic model of the track under a passing train, Eq. (1)-(6) of ``seeds/000``.

The one-beam model of the paper: an Euler-Bernoulli rail on a viscoelastic
Winkler foundation whose sleepers may hang over voids (Eq. 1-2), loaded by the
unsprung masses of a train's wheels (Eq. 3-6), integrated with Newmark's
average-acceleration rule and read by virtual track-side sensors. Deflections
are positive downward, SI units throughout.

>>> from trackid.params import TRACK_PARAMETERS
>>> from trackid.dynamics import OneBeamTrack, simulate_passage, single_wheel_train, void_zone
>>> track = OneBeamTrack.from_parameters(TRACK_PARAMETERS["paper-table1"],
...                                      void_depth=void_zone(start_m=9, end_m=11, depth_m=3e-3))
>>> res = simulate_passage(track, single_wheel_train(), speed_m_s=100 / 3.6,
...                        wheel_loads_N=[100e3], sensor_x_m=[9.0, 9.4])  # doctest: +SKIP

Modules, one concern each:

=================  ==========================================================
``beam``           finite-difference rail: bending stiffness band, B-spline
                   coupling of moving points to the nodes
``foundation``     foundation laws (Eq. 1), void zones, absorbing damping
``track``          track models and their :class:`DiscreteTrack` over a window
``vehicle``        wheels (unsprung masses), motion, rigid / Hertz contact
``irregularity``   geometry excitation z_E(x), US PSD random profiles, dipped joints
``integrate``      Newmark integration with contact states and wheel Schur
                   complement; static solve
``sensors``        accelerations derived from deflection like the paper's LVDT
``moving_load``    closed-form steady state of a moving load (Fryba), v_cr
``features``       measures of a simulated passage (line length, disturbance, closing point)
``simulate``       :func:`simulate_passage` and :class:`PassageResult`
``benchmark``      wall time per simulated second against baselines
=================  ==========================================================

Plugging in another track model
-------------------------------
Vehicles, integrator and sensors see a track only through two small interfaces.

A **track model** (e.g. :class:`OneBeamTrack`) is a frozen description along the
whole track with

* ``characteristic_length_m(x) -> float``: a length that sets the window
  margins (the elastic line's L);
* ``extent_m -> (start, end) or None``: where the track is not uniform (voids),
  to be covered by the window;
* ``discretise(*, core_m, dx_m, absorbing_length_m, x_align_m) -> DiscreteTrack``.

A :class:`DiscreteTrack` is plain data over the window: lumped ``mass`` and
``damping`` (dashpots to ground) per DOF, optionally dashpots between DOFs
(``coupling_damping_band``, the rail pads'), the linear stiffness as a symmetric positive band
``stiffness_band`` (LAPACK upper storage, any half-bandwidth), the rail nodes
``x_rail`` (uniform spacing ``dx``) and their DOFs ``rail_dof`` (wheels and
sensors act there), and the **unilateral supports** of Eq. (1): for each, a DOF,
a spring, a dashpot and a gap, acting only while u[dof] > gap. The physical
ground springs (``ground_stiffness``, ``ground_damping``) and ``reaction_dof`` /
``reaction_length`` say what a sensor reports as foundation force.

A discretely supported two-layer track (rail on pads on sleeper masses on
ballast springs, each sleeper with its own gap, papers 001/003/004) is one more
track model: its rail nodes and sleeper DOFs interleaved by position keep the
stiffness banded, pads are off-diagonal stiffness and damping, the ballast under each
sleeper is a unilateral support on the sleeper DOF with that sleeper's gap, and
``reaction_dof`` points at the sleeper. Wheels, contact laws, the Newmark
integrator with its contact states and factor cache, the sensors and
:func:`simulate_passage` are shared unchanged; the integrator adds the pads'
dashpots to its matrix and their force C_p (2/dt u + v) to each step's history
product.

The **vehicle** is :class:`Wheels`: per-wheel offsets, static loads, unsprung
masses, one :class:`Motion` and a contact law (None = rigid, or
:class:`HertzContact`).
"""
from .foundation import BilinearFoundation, VoidZone, bilinear_reaction, void_zone
from .irregularity import Profile, dipped_joint, random_profile, us_psd
from .moving_load import critical_speed, decay_length, steady_state_deflection
from .sensors import acceleration_from_deflection
from .simulate import PassageResult, simulate_passage, single_wheel_train
from .track import DiscreteTrack, OneBeamTrack
from .vehicle import HertzContact, Motion, Wheels, hertz_coefficient, wheels_from_train

__all__ = [
    "BilinearFoundation", "DiscreteTrack", "HertzContact", "Motion", "OneBeamTrack",
    "PassageResult", "Profile", "VoidZone", "Wheels", "acceleration_from_deflection",
    "bilinear_reaction", "critical_speed", "decay_length", "dipped_joint", "hertz_coefficient",
    "random_profile", "simulate_passage", "single_wheel_train", "steady_state_deflection", "us_psd",
    "void_zone", "wheels_from_train",
]
