"""Foundation laws: the support of the rail by sleepers, ballast and subgrade.

Eq. (1) of ``seeds/000``: the foundation reacts only once the rail has closed
the void under the sleeper,

.. math::

    F_b = \\begin{cases} -\\bar k (z - z_{void}) - \\bar\\eta \\dot z, & z > z_{void} \\\\
                        0, & z \\le z_{void} \\end{cases}

with the deflection z positive downward. Where there is no void the foundation
is the viscoelastic Winkler layer of Eq. (2), bonded to the rail (it also pulls
when the rail lifts, as the paper's reference case with its negative deflection
waves implies); ``tensionless=True`` applies Eq. (1) literally everywhere, with
z_void = 0 outside the voids.

The laws are plain data here; :mod:`trackid.dynamics.track` turns them into
nodal springs, dashpots and unilateral supports.
"""
from dataclasses import dataclass
from typing import Callable

import numpy as np


def bilinear_reaction(z, z_dot, *, modulus, damping, void_depth):
    """Foundation reaction per unit length, Eq. (1) [N/m].

    Parameters
    ----------
    z : array_like
        Rail deflection [m], positive downward.
    z_dot : array_like
        Rail velocity [m/s].
    modulus : float or array_like
        Foundation modulus k [N/m^2].
    damping : float or array_like
        Foundation damping eta [N s/m^2].
    void_depth : float or array_like
        Gap between sleeper and ballast z_void [m], >= 0.

    Returns
    -------
    numpy.ndarray
        F_b [N/m], negative (upward, on the rail) when in contact, 0 otherwise.
    """
    z = np.asarray(z, float)
    closed = z > void_depth
    return np.where(closed, -modulus * (z - void_depth) - damping * np.asarray(z_dot), 0.0)


@dataclass(frozen=True)
class VoidZone:
    """A void under the sleepers between two track positions.

    Calling it gives z_void(x) [m] for start_m <= x < end_m, else 0: ``depth_m``
    throughout, or, with ``depth_end_m``, varying linearly from ``depth_m`` at
    the start to ``depth_end_m`` at the end (a tapered void). Sum several zones
    (``lambda x: a(x) + b(x)``) for another profile.
    """

    start_m: float
    end_m: float
    depth_m: float
    depth_end_m: float | None = None

    def __post_init__(self):
        if not self.end_m > self.start_m:
            raise ValueError(f"void zone end {self.end_m} m must lie after its start {self.start_m} m")
        if self.depth_m < 0 or (self.depth_end_m is not None and self.depth_end_m < 0):
            raise ValueError(f"void depth must be >= 0, got {self.depth_m} m and {self.depth_end_m} m")

    def depth_at(self, x):
        """Depth of the profile at x, inside the zone or not [m]."""
        x = np.asarray(x, float)
        if self.depth_end_m is None:
            return np.full(x.shape, self.depth_m)
        u = np.clip((x - self.start_m) / (self.end_m - self.start_m), 0.0, 1.0)
        return self.depth_m + (self.depth_end_m - self.depth_m) * u

    def __call__(self, x):
        x = np.asarray(x, float)
        return np.where((x >= self.start_m) & (x < self.end_m), self.depth_at(x), 0.0)

    def cells(self, x, h):
        """Voided share of the cells [x - h/2, x + h/2] [-], and their gap [m].

        A node at the zone's edge carries its cell's share of the void, so the
        response moves continuously with ``start_m`` and ``end_m`` instead of
        jumping from node to node (which a fit of the extent needs).
        """
        x, h = np.asarray(x, float), np.asarray(h, float)
        overlap = np.minimum(x + h / 2, self.end_m) - np.maximum(x - h / 2, self.start_m)
        share = np.clip(overlap / h, 0.0, 1.0)
        return share, np.where(share > 0, self.depth_at(x), 0.0)

    @property
    def extent_m(self):
        """(start, end) of the zone [m]."""
        return (self.start_m, self.end_m)


def void_zone(*, start_m, end_m, depth_m, depth_end_m=None):
    """z_void(x) of one voided zone (see :class:`VoidZone`)."""
    return VoidZone(float(start_m), float(end_m), float(depth_m),
                    None if depth_end_m is None else float(depth_end_m))


@dataclass(frozen=True)
class BilinearFoundation:
    """Viscoelastic Winkler foundation with voids, Eq. (1)-(2).

    Parameters
    ----------
    modulus : float or callable
        k [N/m^2], or k(x) for a stiffness that varies along the track.
    damping : float or callable
        eta [N s/m^2], or eta(x).
    void_depth : callable or None
        z_void(x) [m] (e.g. :func:`void_zone`); None for no voids.
    tensionless : bool
        Apply Eq. (1) everywhere (the rail lifts off the foundation where
        z <= z_void, also where z_void = 0) instead of only where z_void > 0.
    """

    modulus: float | Callable
    damping: float | Callable
    void_depth: Callable | None = None
    tensionless: bool = False

    def modulus_at(self, x):
        """k(x) [N/m^2]."""
        return _along(self.modulus, x)

    def damping_at(self, x):
        """eta(x) [N s/m^2]."""
        return _along(self.damping, x)

    def void_depth_at(self, x):
        """z_void(x) [m]."""
        return _along(0.0 if self.void_depth is None else self.void_depth, x)

    def void_cells(self, x, h):
        """Voided share [-] and gap [m] of the cells of length ``h`` around nodes ``x``.

        A :class:`VoidZone` gives the exact overlap of each cell with the zone;
        any other z_void(x) voids a node's whole cell where z_void(x) > 0.
        """
        cells = getattr(self.void_depth, "cells", None)
        if cells is not None:
            return cells(x, h)
        gap = self.void_depth_at(x)
        return (gap > 0).astype(float), gap

    @property
    def extent_m(self):
        """(start, end) of the non-uniform part of the foundation [m], or None if unknown."""
        return getattr(self.void_depth, "extent_m", None)


def absorbing_damping(x, *, core_start_m, core_end_m, length_m, peak):
    """Graded extra damping of the absorbing layers beyond the computed core [N s/m^2].

    Zero inside [core_start_m, core_end_m], rising as the square of the depth
    into the layer to ``peak`` at ``length_m`` beyond it: waves leaving the core
    enter a medium whose damping grows slowly enough not to reflect them and
    are damped out before they reach the free ends of the window.

    ``length_m = 0`` means no absorbing layer: the extra damping is zero
    everywhere (also at a node that rounding to the grid puts just outside
    the core), so the window ends in free ends of the rail, e.g. the paper's
    finite 20 m beam. A layer shrunk towards zero would instead put the full
    ``peak`` on any such node.

    Raises
    ------
    ValueError
        If ``length_m`` is negative.
    """
    if not length_m >= 0:
        raise ValueError(f"absorbing layer length must be >= 0 m, got {length_m} m")
    x = np.asarray(x, float)
    depth = np.maximum(core_start_m - x, 0.0) + np.maximum(x - core_end_m, 0.0)
    if length_m == 0:
        return np.zeros(np.broadcast_shapes(x.shape, np.shape(peak)))
    return peak * np.clip(depth / length_m, 0.0, 1.0) ** 2


def _along(value, x):
    x = np.asarray(x, float)
    return np.broadcast_to(np.asarray(value(x) if callable(value) else value, float), x.shape)
