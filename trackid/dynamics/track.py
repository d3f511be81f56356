"""Track models and their discretisation over a computational window.

A *track model* is a physical description along the whole track (here
:class:`OneBeamTrack`, the one-beam model of Eq. (1)-(2) of ``seeds/000``). It
knows how to turn itself into a :class:`DiscreteTrack` over a window of the
track: the matrices and unilateral supports the integrator steps in time. The
window is a core, where the physics is the model's, flanked by absorbing layers
where graded damping swallows waves that leave the core and where the wheels
are loaded and unloaded smoothly (see ``DiscreteTrack.load_factor``).
"""
from dataclasses import dataclass

import numpy as np
from scipy.linalg import blas

from . import beam
from .foundation import BilinearFoundation, absorbing_damping

#: Peak damping of the absorbing layers as a multiple of the critical
#: damping 2 sqrt(k m) of the foundation mode; checked against reflections in
#: ``tests/test_dynamics_engine.py``.
ABSORBER_CRITICAL_MULTIPLE = 4.0


def general_band(band, kd=None):
    """A symmetric matrix in upper LAPACK band storage ``band`` (kb + 1, n),
    written in the general band storage of :func:`scipy.linalg.solve_banded`
    with ``kd`` (default kb, at least kb) diagonals on either side."""
    kb, n = band.shape[0] - 1, band.shape[1]
    kd = kb if kd is None else kd
    out = np.zeros((2 * kd + 1, n), band.dtype)
    for d in range(kb + 1):           # diagonal d above the main one, and its mirror below
        out[kd - d, d:] = out[kd + d, :n - d] = band[kb - d, d:]
    return out


@dataclass(frozen=True, eq=False)
class DiscreteTrack:
    """A track discretised over a window: everything the integrator needs.

    The degrees of freedom (DOFs) are vertical displacements [m], positive
    downward. The linear part of the track is M u'' + C u' + K u = f with
    lumped (diagonal) mass, dashpots to ground and a banded stiffness (and
    optionally banded dashpots between DOFs); the nonlinear
    part is a set of unilateral supports, each a spring and dashpot from one
    DOF to the ground that acts only while u[dof] > gap (Eq. 1).

    Attributes
    ----------
    x_rail : numpy.ndarray
        Positions of the rail nodes [m], uniform spacing ``dx``.
    dx : float
        Rail node spacing [m].
    rail_dof : numpy.ndarray of int
        DOF of each rail node (wheels and sensors act on these).
    mass : numpy.ndarray
        Lumped mass per DOF [kg].
    damping : numpy.ndarray
        Dashpots to ground per DOF [N s/m], incl. the absorbing layers.
    stiffness_band : numpy.ndarray, shape (kd + 1, n_dof)
        Stiffness of the linear part, upper LAPACK band storage [N/m].
    ground_stiffness, ground_damping : numpy.ndarray
        The physical foundation springs [N/m] and dashpots [N s/m] per DOF that
        are included in ``stiffness_band`` and ``damping`` (reported as
        foundation force; the absorber damping is not).
    support_dof : numpy.ndarray of int
        DOF of each unilateral support.
    support_stiffness, support_damping, support_gap : numpy.ndarray
        Spring [N/m], dashpot [N s/m] and gap [m] of each support.
    reaction_dof, reaction_length : numpy.ndarray
        For each rail node, the DOF whose ground reaction is its foundation
        force and the length of track that reaction carries [m].
    core_m : tuple of float
        The core of the window [m]; outside it are the absorbing layers.
    coupling_damping_band : numpy.ndarray, optional
        Dashpots between DOFs (the rail pads between rail and sleeper) [N s/m],
        in the storage of ``stiffness_band``; None where every dashpot acts
        to ground (``damping``).
    """

    x_rail: np.ndarray
    dx: float
    rail_dof: np.ndarray
    mass: np.ndarray
    damping: np.ndarray
    stiffness_band: np.ndarray
    ground_stiffness: np.ndarray
    ground_damping: np.ndarray
    support_dof: np.ndarray
    support_stiffness: np.ndarray
    support_damping: np.ndarray
    support_gap: np.ndarray
    reaction_dof: np.ndarray
    reaction_length: np.ndarray
    core_m: tuple
    coupling_damping_band: np.ndarray = None

    @property
    def n_dof(self):
        return self.mass.size

    @property
    def coupling_range_m(self):
        """Positions where a wheel's four B-spline nodes lie on the rail [m]."""
        return (self.x_rail[1], self.x_rail[-3])

    def load_factor(self, x):
        """Share of its static load a wheel at ``x`` puts on the rail [-].

        0 at the outer ends of the window, 1 in the core, a smooth (C^1, sin^2)
        ramp across the absorbing layers, so that wheels enter and leave the
        window without a jolt and the transient of loading is absorbed.
        """
        x = np.asarray(x, float)
        a, b = self.coupling_range_m
        lo, hi = self.core_m
        with np.errstate(divide="ignore", invalid="ignore"):
            # no absorbing layer (lo <= a): the wheel is fully loaded on entry
            s = np.minimum(np.where(lo > a, np.clip((x - a) / (lo - a), 0, 1), 1.0),
                           np.where(b > hi, np.clip((b - x) / (b - hi), 0, 1), 1.0))
        return np.sin(0.5 * np.pi * s) ** 2

    def coupling_damping_force(self, velocity):
        """The force of the dashpots between DOFs (``coupling_damping_band``,
        not None) at DOF velocities ``velocity`` [N]."""
        band = self.coupling_damping_band
        return blas.dsbmv(band.shape[0] - 1, 1.0, band, velocity)

    def __post_init__(self):
        support_at = np.full(self.n_dof, -1)
        support_at[self.support_dof] = np.arange(self.support_dof.size)
        if np.unique(self.support_dof).size != self.support_dof.size:
            raise ValueError("at most one unilateral support per DOF")
        object.__setattr__(self, "_support_at", support_at)

    def foundation_force(self, u, v, contact, nodes=slice(None)):
        """Foundation reaction per unit length at rail nodes [N/m], positive in compression.

        Parameters
        ----------
        u, v : numpy.ndarray
            Displacements [m] and velocities [m/s] of the DOFs
            ``reaction_dof[nodes]``, with any leading (e.g. time) axes.
        contact : numpy.ndarray of bool
            Same shape: whether the unilateral support on that DOF (if any) is
            in contact.
        nodes : index, optional
            Rail nodes to evaluate (default all).
        """
        d = self.reaction_dof[nodes]
        f = self.ground_stiffness[d] * u + self.ground_damping[d] * v
        if self.support_dof.size:
            s = self._support_at[d]
            si = np.maximum(s, 0)
            f = f + np.where((s >= 0) & contact, self.support_stiffness[si] * (u - self.support_gap[si])
                             + self.support_damping[si] * v, 0.0)
        return f / self.reaction_length[nodes]

    def support_contact(self, closed, nodes=slice(None)):
        """For rail nodes, whether the support of their reaction DOF is in contact (False if none)."""
        s = self._support_at[self.reaction_dof[nodes]]
        return np.where(s >= 0, closed[np.maximum(s, 0)] if closed.size else False, False)


@dataclass(frozen=True)
class OneBeamTrack:
    """Euler-Bernoulli rail on a viscoelastic foundation with voids, Eq. (1)-(2).

    Parameters
    ----------
    ei : float
        Bending stiffness EI of the rail [N m^2].
    mass_per_length : float
        Track mass per metre m (rail, fastenings, share of sleepers) [kg/m].
    foundation : BilinearFoundation
        The foundation law, Eq. (1).
    """

    ei: float
    mass_per_length: float
    foundation: BilinearFoundation

    @classmethod
    def from_parameters(cls, params, *, void_depth=None, tensionless=False):
        """The track of a named parameter set, e.g. ``TRACK_PARAMETERS['paper-table1']``.

        Parameters
        ----------
        params : dict
            Keys ``ei``, ``mass_per_length``, ``foundation_modulus``,
            ``foundation_damping`` (SI), as in :mod:`trackid.params`.
        void_depth : callable, optional
            z_void(x) [m], e.g. :func:`~trackid.dynamics.foundation.void_zone`.
        tensionless : bool
            See :class:`BilinearFoundation`.
        """
        return cls(ei=params["ei"], mass_per_length=params["mass_per_length"],
                   foundation=BilinearFoundation(params["foundation_modulus"],
                                                 params["foundation_damping"],
                                                 void_depth, tensionless))

    def characteristic_length_m(self, x=0.0):
        """L = (4 EI / k)^{1/4} [m], Eq. (8), the largest over positions ``x``."""
        return float(np.max((4 * self.ei / self.foundation.modulus_at(x)) ** 0.25))

    @property
    def extent_m(self):
        """(start, end) of the non-uniform part of the track [m], or None."""
        return self.foundation.extent_m

    def discretise(self, *, core_m, dx_m, absorbing_length_m, x_align_m=None):
        """The track over ``core_m`` plus absorbing layers, on a grid of spacing ``dx_m``.

        Parameters
        ----------
        core_m : tuple of float
            (start, end) of the core [m].
        dx_m : float
            Node spacing [m].
        absorbing_length_m : float
            Length of each absorbing layer [m].
        x_align_m : float, optional
            A position that falls on a node (e.g. a sensor) [m].

        Returns
        -------
        DiscreteTrack
        """
        lo, hi = map(float, core_m)
        x_align = lo if x_align_m is None else float(x_align_m)
        i0 = np.floor((lo - absorbing_length_m - x_align) / dx_m)
        i1 = np.ceil((hi + absorbing_length_m - x_align) / dx_m)
        x = x_align + dx_m * np.arange(i0, i1 + 1)
        n = x.size
        h = beam.tributary_lengths(n, dx_m)
        f = self.foundation
        k = f.modulus_at(x) * h
        c = f.damping_at(x) * h
        # a cell at a void's edge is partly voided: its support splits into a
        # bonded share and a unilateral share of Eq. (1) with the gap
        share, gap = f.void_cells(x, h)
        if f.tensionless:
            share = np.ones(n)
        if np.any((gap > 0) & ((x < lo) | (x > hi))):
            raise ValueError(f"voids must lie inside the core {core_m} m of the window")
        unilateral = share > 0
        k_ground = (1 - share) * k
        c_ground = (1 - share) * c
        peak = ABSORBER_CRITICAL_MULTIPLE * 2 * np.sqrt(f.modulus_at(x) * self.mass_per_length)
        c_abs = absorbing_damping(x, core_start_m=lo, core_end_m=hi,
                                  length_m=absorbing_length_m, peak=peak) * h
        band = beam.bending_stiffness_band(n, dx_m, self.ei)
        band[-1] += k_ground
        support = np.flatnonzero(unilateral)
        return DiscreteTrack(
            x_rail=x, dx=float(dx_m), rail_dof=np.arange(n),
            mass=self.mass_per_length * h, damping=c_ground + c_abs, stiffness_band=band,
            ground_stiffness=k_ground, ground_damping=c_ground,
            support_dof=support, support_stiffness=(share * k)[support],
            support_damping=(share * c)[support],
            support_gap=gap[support], reaction_dof=np.arange(n), reaction_length=h,
            core_m=(lo, hi))
