"""Finite-difference Euler-Bernoulli beam: the left-hand side of Eq. (2).

The rail is discretised on a uniform grid of nodes (as in the paper's own
finite-difference model, ref. [30] of ``seeds/000``). The bending term
EI w'''' comes from the discrete bending energy
``1/2 sum_r EI_r h (w_{r-1} - 2 w_r + w_{r+1})^2 / h^4``, which gives the
familiar 5-point stencil ``EI/h^4 [1, -4, 6, -4, 1]`` inside the beam and free
ends (zero moment and shear) at both ends without ghost nodes, and keeps the
stiffness matrix symmetric positive semi-definite. Mass, foundation springs and
dashpots are lumped on the nodes with their tributary lengths.

Finite differences rather than Hermite elements: the system then has one
unknown per node and half-bandwidth 2, and its banded Cholesky solve is the
largest cost of a time step (measured 7.8 us against 14.5 us per solve for
Hermite elements on the same 20 m, 5 cm grid).

Moving loads are coupled to the nodes through uniform cubic B-splines, so that
the rail under a wheel, w(x_c(t)), is twice continuously differentiable along
its path: with a piecewise-linear coupling every node crossing would kick a
rigidly coupled wheel mass (a slope jump of h w'' at speed v is a velocity
jump of v h w'').

All functions are pure; lengths in m, forces in N.
"""
import numpy as np

#: Half-bandwidth of the bending stiffness matrix (5-point stencil).
BANDWIDTH = 2


def tributary_lengths(n_nodes, dx):
    """Length of rail each node represents [m]: dx inside, dx/2 at the ends."""
    h = np.full(n_nodes, float(dx))
    h[[0, -1]] *= 0.5
    return h


def bending_stiffness_band(n_nodes, dx, ei):
    """Bending stiffness matrix of the rail, EI d^4/dx^4 of Eq. (2), banded.

    Parameters
    ----------
    n_nodes : int
        Number of grid nodes (>= 3).
    dx : float
        Node spacing h [m].
    ei : float or array_like
        Bending stiffness EI [N m^2], scalar or one value per interior node
        (where the curvature is evaluated).

    Returns
    -------
    numpy.ndarray, shape (3, n_nodes)
        Upper band in LAPACK storage (``ab[2 + i - j, j] = K[i, j]``) [N/m],
        the form :func:`scipy.linalg.lapack.dpbtrf` takes.
    """
    if n_nodes < 3:
        raise ValueError(f"a beam needs at least 3 nodes, got {n_nodes}")
    c = np.broadcast_to(np.asarray(ei, float) / dx**3, (n_nodes - 2,))
    ab = np.zeros((BANDWIDTH + 1, n_nodes))
    # K = D2^T diag(c) D2 with D2 the second difference (1, -2, 1) at node r:
    # each curvature point r couples nodes r-1, r, r+1.
    stencil = np.array([1.0, -2.0, 1.0])
    for a in range(3):
        for b in range(a, 3):
            d = b - a  # superdiagonal index
            cols = np.arange(n_nodes - 2) + b  # column index j = r - 1 + b
            np.add.at(ab[BANDWIDTH - d], cols, c * stencil[a] * stencil[b])
    return ab


def band_to_dense(ab):
    """Dense symmetric matrix from upper LAPACK band storage (for tests and checks)."""
    kd, n = ab.shape[0] - 1, ab.shape[1]
    a = np.zeros((n, n))
    for d in range(kd + 1):
        i = np.arange(n - d)
        a[i, i + d] = ab[kd - d, d:]
        a[i + d, i] = ab[kd - d, d:]
    return a


def bspline_weights(x, *, x0, dx, derivative=0):
    """Cubic B-spline coupling of points ``x`` to the grid nodes.

    A point at x in [x_j, x_{j+1}) couples to nodes j-1 .. j+2 with the four
    uniform cubic B-spline values (or their derivatives) at t = (x - x_j)/h;
    the weights sum to one, are non-negative and reproduce linear functions.

    Parameters
    ----------
    x : array_like
        Positions along the rail [m].
    x0 : float
        Position of node 0 [m].
    dx : float
        Node spacing [m].
    derivative : {0, 1, 2}
        Return the weights of d^k/dx^k of the interpolant [1/m^k].

    Returns
    -------
    first : numpy.ndarray of int
        Index j - 1 of the first of the four nodes.
    weights : numpy.ndarray, shape x.shape + (4,)
    """
    s = (np.asarray(x, float) - x0) / dx
    # a point on a node is on it: x0 + k dx less x0, over dx, can round to
    # k - 5e-15, and the floor would then couple it to a node before the
    # grid's first (a wheel entering the window at x_rail[1])
    s = np.where(np.abs(s - np.rint(s)) < 1e-9, np.rint(s), s)
    j = np.floor(s).astype(int)
    t = (s - j)[..., None]
    if derivative == 0:
        w = np.concatenate([(1 - t) ** 3, 3 * t**3 - 6 * t**2 + 4,
                            -3 * t**3 + 3 * t**2 + 3 * t + 1, t**3], axis=-1) / 6.0
    elif derivative == 1:
        w = np.concatenate([-3 * (1 - t) ** 2, 9 * t**2 - 12 * t,
                            -9 * t**2 + 6 * t + 3, 3 * t**2], axis=-1) / (6.0 * dx)
    elif derivative == 2:
        w = np.concatenate([6 * (1 - t), 18 * t - 12, -18 * t + 6, 6 * t],
                           axis=-1) / (6.0 * dx**2)
    else:
        raise ValueError(f"derivative must be 0, 1 or 2, got {derivative}")
    return j - 1, w


def linear_weights(x, *, x0, dx, n_nodes):
    """Linear interpolation of nodal values at ``x``: (first node index, (..., 2) weights)."""
    s = (np.asarray(x, float) - x0) / dx
    # snap points within round-off of a node onto it, so a sensor placed on a
    # node reads that node alone
    s = np.where(np.abs(s - np.round(s)) < 1e-9, np.round(s), s)
    j = np.clip(np.floor(s).astype(int), 0, n_nodes - 2)
    t = (s - j)[..., None]
    return j, np.concatenate([1 - t, t], axis=-1)
