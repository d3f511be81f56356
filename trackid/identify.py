"""Identification of wheel loads, characteristic length and void depth, Eq. (10).

For each group of axles (one vehicle by default) Eq. (10) of seeds/000 is
solved with casadi:

.. math::
    \\min_{F_i, L, z_{void}} \\sum_j \\Big[-z_m(x_j) + z_{void}
        + \\sum_i \\hat z(F_i, L)\\, \\eta(x_j - x_i)\\Big]^2

over the samples within the elastic line length around the loads, with
:math:`\\hat z = F L^3 / (8 EI)` (Eq. 7, 8). For fixed L the problem is linear
in F and z_void; that linear solution on a grid of L is the start, and the
cross-check, of the nonlinear solve.

The casadi problem is built once per problem shape (padded number of axles,
samples per axle, groups) and reused with the record's data as parameters.
Each sample's model sums the elastic lines of its own axle and of
``NEIGHBOURS`` axles each side, so a window that a neighbouring vehicle's
basin reaches is modelled with that vehicle's loads.
"""
from dataclasses import dataclass, field, replace
from functools import lru_cache
import re

import casadi as ca
import numpy as np

from . import elastic
from .params import EI_UIC60
from .passage import (MAX_ACCELERATION_M_S2, SPIKE_NOISE_LEVELS, WINDOW_DEFAULT,
                      check_downward_positive, find_passage, group_axles, isolated_spikes,
                      sensor_noise_level, window_assignment, zero_line_change)
from .record import RecordError, finite_or_none

#: Axles each side of a window's own axle whose elastic line enters its model.
NEIGHBOURS = 2
#: Bounds of the unknowns: wheel load [kN], L [m], z_void [mm].
BOUNDS = {"wheel_load_kN": (0.0, 500.0), "L_m": (0.25, 4.0), "z_void_mm": (-2.0, 40.0)}
#: Far-away position that makes a missing neighbour's eta vanish [m].
_FAR_M = 1e3
#: Default sleeper spacing for the support stiffness per sleeper [m].
SLEEPER_SPACING_DEFAULT_M = 0.6
#: Identifiability thresholds for warnings.
MAX_REL_SE_L = 0.02
MAX_SE_Z_VOID_MM = 0.05
MAX_REL_SE_LOAD = 0.05
MAX_ABS_CORRELATION = 0.98


@dataclass(frozen=True)
class Windows:
    """The samples of a record that enter Eq. (10), laid out per axle.

    Block ``b = c n_axles_pad + i`` holds the samples of channel ``c`` nearest
    to axle ``i`` (passage order), padded to ``n_points`` with zero weight.
    Positions are kept as times and axle offsets (plus the sensor's position)
    so that the fit can refine the kinematics of the passage.
    """

    sample: np.ndarray       # (n_blocks, n_points) sample index, -1 = padding
    tau_s: np.ndarray        # (n_blocks * n_points,) time after the passage's t_ref [s]
    offsets_m: np.ndarray    # (n_blocks, 2 N + 1) sensor x + offsets of the axles seen [m]
    z_mm: np.ndarray         # (n_blocks * n_points,) measured deflection [mm]
    weight: np.ndarray       # (n_blocks * n_points,) of the residual; 0 = padding
    n_axles: int
    n_points: int
    n_channels: int = 1

    @property
    def n_blocks(self):
        return self.sample.shape[0]

    @property
    def n_axles_pad(self):
        return self.n_blocks // self.n_channels

    def real_blocks(self):
        """Padded block index of each real (channel, axle), channel-major."""
        return (np.arange(self.n_channels)[:, None] * self.n_axles_pad
                + np.arange(self.n_axles)[None, :]).ravel()

    def rel_m(self, kinematics):
        """Sensor minus axle position per row and seen axle [m].

        ``kinematics`` = (shift of t_ref [s], speed [m/s], acceleration [m/s^2]).
        """
        shift, v, a = kinematics
        tau = self.tau_s - shift
        s = v * tau + 0.5 * a * tau ** 2
        return np.repeat(self.offsets_m, self.n_points, axis=0) - s[:, None]


def _pad(n, step):
    return int(step * np.ceil(max(n, 1) / step))


def build_windows(t, channels, passage, L_per_block, multiple):
    """Select the samples within ``multiple * L`` of their nearest axle.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s].
    channels : list of tuple
        Per channel: deflection [m], samples that may be fitted (valid, not
        clipped), sensor position [m], and optionally a weight of its residual
        (default 1: channels whose model fits worse count less in a joint fit).
    passage : trackid.passage.Passage
    L_per_block : numpy.ndarray
        Characteristic length per channel and axle (passage order), shape
        (n_channels * n_axles,), channel-major [m].
    multiple : float
        Window half-width in multiples of L.

    Returns
    -------
    Windows
    """
    n = len(passage.axle_order)
    L_per_block = np.asarray(L_per_block, float).reshape(len(channels), n)
    per_block = []
    for (z_m, usable, x_m, *_), L in zip(channels, L_per_block):
        nearest, inside = window_assignment(passage.relative_positions(t, x_m), L, multiple)
        take = inside & usable
        per_block.append([np.flatnonzero(take & (nearest == i)) for i in range(n)])
    n_pad = _pad(n, 4)
    p_pad = _pad(max(len(s) for blocks in per_block for s in blocks), 64)
    n_ch = len(channels)
    sample = np.full((n_ch * n_pad, p_pad), -1)
    z_b = np.zeros((n_ch * n_pad, p_pad))
    w_b = np.zeros((n_ch * n_pad, p_pad))
    offsets = np.full((n_ch * n_pad, 2 * NEIGHBOURS + 1), _FAR_M)
    for c, ((z_m, _, x_m, *w), blocks) in enumerate(zip(channels, per_block)):
        for i, s in enumerate(blocks):
            sample[c * n_pad + i, :len(s)] = s
            z_b[c * n_pad + i, :len(s)] = z_m[s] * 1e3
            w_b[c * n_pad + i, :len(s)] = w[0] if w else 1.0
        offsets[c * n_pad:(c + 1) * n_pad] = _seen_offsets(passage.offsets_m + x_m, n_pad,
                                                           np.arange(n))
    used = sample >= 0
    tau = np.where(used, t[np.maximum(sample, 0)] - passage.t_ref_s, 0.0)
    return Windows(sample, tau.ravel(), offsets, z_b.ravel(), w_b.ravel(), n, p_pad, n_ch)


def _seen_offsets(offsets, n_pad, axles):
    """Offsets of the 2N+1 axles around each of ``axles`` (consecutive indices
    into ``offsets``); far away where the neighbour is not among ``axles``."""
    k = 2 * NEIGHBOURS + 1
    out = np.full((n_pad, k), _FAR_M)
    lo, hi = axles[0], axles[-1]
    for row, i in enumerate(axles):
        for c in range(k):
            j = i - NEIGHBOURS + c
            if lo <= j <= hi:
                out[row, c] = offsets[j]
    return out


def _per_block(D, n_points):
    """D spread into a sparse matrix whose product with any (n_rows, m) matrix Y
    is the per-block sums of D[:, a] * Y[:, b] (block i in row a n + i, column b).

    One sparse product then gives the sums of all blocks and column pairs at
    once, much cheaper than gathering the pairs of columns one by one.

    Parameters
    ----------
    D : casadi.MX
        (n n_points, M), rows in n consecutive blocks of ``n_points``.
    n_points : int
        Rows per block.

    Returns
    -------
    casadi.MX
        (M n, n n_points), with the M n n_points values of D as its nonzeros.
    """
    n_rows, m = D.shape
    n = n_rows // n_points
    rows = np.arange(n_rows)
    # column j holds row j of D at rows a n + block(j): column-major nonzeros are vec(D^T)
    sp = ca.Sparsity.triplet(m * n, n_rows, (np.arange(m)[None, :] * n
                                             + (rows // n_points)[:, None]).ravel().tolist(),
                             np.repeat(rows, m).tolist())
    return ca.MX(sp, ca.vec(D.T))


def _band_placement(n_axles_pad, n_channels=1):
    """Constant matrices that move per-block sums onto the loads F.

    Block ``b = c n + i`` (channel c, axle i) sees the loads F_{i-N..i+N}: its
    local load ``l`` is F_{i-N+l}, absent near the ends (the model's zero
    padding, not an unknown). Every channel's blocks see the same loads.

    Parameters
    ----------
    n_axles_pad : int
        Number n of loads (axles, padded).
    n_channels : int
        Channels; there are B = n_channels n blocks.

    Returns
    -------
    shift : casadi.DM
        (n, K B): sums rows l B + b (local load l of block b) onto F_{i-N+l}.
    band : casadi.DM
        (n^2, K^2 B): maps the column-major vec of the (K B, K) per-block sums
        of local loads l (row l B + b) times l' (column) onto vec of the banded
        F-F block of J^T J.
    """
    n, k = n_axles_pad, 2 * NEIGHBOURS + 1
    nb = n * n_channels
    blocks = np.arange(nb)
    centre = blocks % n
    s_row, s_col, b_row, b_col = [], [], [], []
    for c in range(k):
        ok = (centre - NEIGHBOURS + c >= 0) & (centre - NEIGHBOURS + c < n)
        b, i = blocks[ok], centre[ok]
        s_row += (i - NEIGHBOURS + c).tolist()
        s_col += (c * nb + b).tolist()
        for c2 in range(k):
            ok2 = (i - NEIGHBOURS + c2 >= 0) & (i - NEIGHBOURS + c2 < n)
            b2, i2 = b[ok2], i[ok2]
            b_row += (i2 - NEIGHBOURS + c + n * (i2 - NEIGHBOURS + c2)).tolist()
            b_col += (c * nb + b2 + k * nb * c2).tolist()
    shift = ca.DM(ca.Sparsity.triplet(n, k * nb, s_row, s_col), 1.0)
    band = ca.DM(ca.Sparsity.triplet(n * n, k * k * nb, b_row, b_col), 1.0)
    return shift, band


def _gauss_newton(D, onehot, n_points, n_channels=1):
    """J^T J of Eq. (10) from the analytic row derivatives.

    Parameters
    ----------
    D : casadi.MX
        (n_rows, K + 5) row derivatives of the residual: K local loads, L and
        z_void of the row's group, shift, speed, acceleration.
    onehot : casadi.MX
        (n_blocks, n_groups_pad) group of each block.
    n_points : int
        Rows per block.
    n_channels : int
        Channels sharing the loads.

    Returns
    -------
    casadi.MX
        (n_x, n_x) J^T J, banded in the loads and exactly symmetric.
    """
    k = 2 * NEIGHBOURS + 1
    n, g = onehot.shape                   # n blocks here
    n_loads = n // n_channels
    shift, band = _band_placement(n_loads, n_channels)
    # sums over block i of D[:, a] * D[:, b] in row a n + i, column b
    gram = ca.mtimes(_per_block(D, n_points), D)
    blk = lambda a, b: gram[a * n:(a + 1) * n, b]
    lo, zo, kin = k, k + 1, list(range(k + 2, k + 5))
    loads = gram[:k * n, :]
    ff = ca.reshape(ca.mtimes(band, ca.vec(loads[:, :k])), n_loads, n_loads)
    oh_k = ca.repmat(onehot, k, 1)
    # L and z_void columns of block i sit at its group: scale the one-hot rows
    fr = ca.mtimes(shift, ca.horzcat(ca.repmat(loads[:, lo], 1, g) * oh_k,
                                     ca.repmat(loads[:, zo], 1, g) * oh_k, loads[:, kin]))
    per_group = lambda a, b: ca.repmat(blk(a, b), 1, g) * onehot
    gg = ca.mtimes(onehot.T, ca.horzcat(per_group(lo, lo), per_group(lo, zo), per_group(zo, zo),
                                        blk(lo, kin), blk(zo, kin)))
    ll, lz, zz = gg[:, :g], gg[:, g:2 * g], gg[:, 2 * g:3 * g]
    lk, zk = gg[:, 3 * g:3 * g + 3], gg[:, 3 * g + 3:]
    kk = ca.vertcat(*[ca.sum1(blk(a, kin)) for a in kin])
    return ca.blockcat([[ff, fr],
                        [fr.T, ca.blockcat([[ll, lz, lk], [lz.T, zz, zk], [lk.T, zk.T, kk]])]])


def _gradient(D, r, onehot, n_points, n_channels=1):
    """J^T r of Eq. (10) from the analytic row derivatives.

    Parameters
    ----------
    D, onehot, n_points
        As for `_gauss_newton`.
    r : casadi.MX
        (n_rows, 1) residual.

    Returns
    -------
    casadi.MX
        (n_x, 1) J^T r, the gradient of r^T r / 2.
    """
    k = 2 * NEIGHBOURS + 1
    n = onehot.shape[0]                   # blocks
    shift, _ = _band_placement(n // n_channels, n_channels)
    sums = ca.mtimes(_per_block(D, n_points), r)     # block i, column a of D: row a n + i
    blk = lambda a: sums[a * n:(a + 1) * n]
    return ca.vertcat(ca.mtimes(shift, sums[:k * n]), ca.mtimes(onehot.T, blk(k)),
                      ca.mtimes(onehot.T, blk(k + 1)),
                      *[ca.sum1(blk(a)) for a in range(k + 2, k + 5)])


def on_bound(value, *bounds, rtol=1e-6):
    """Whether a fitted ``value`` stopped on one of its ``bounds``.

    Within ``rtol`` of the bound's size (at least 1 in the value's unit) is on
    it: solvers end a hair inside a bound they run into (least_squares at
    0.7999999999 m for a bound of 0.8 m). Elementwise for arrays of values
    and bounds.
    """
    value = np.asarray(value, dtype=float)
    return np.any([np.abs(value - b) <= rtol * np.maximum(np.abs(b), 1.0) for b in bounds], axis=0)


@lru_cache(maxsize=16)
def eq10_problem(n_axles_pad, n_points, n_groups_pad, n_channels=1):
    """The casadi problem of Eq. (10) for one shape, built once and cached.

    Unknowns x = [F (kN, per axle), L (m, per group), z_void (mm, per group),
    shift of t_ref (s), speed (m/s), acceleration (m/s^2)]; parameters p =
    [sample times, axle offsets, measured deflection, weights, block-to-group
    one-hot matrix, EI, prior weights, prior loads]. With several channels the
    loads are shared (the same wheels pass every sensor) and L, z_void belong
    to (channel, group) pairs. An optional Gaussian prior pulls the loads
    toward nominal values: + sum w_i (F_i - F_nom,i)^2 / 2. The kinematics are refined with the loads because the
    peak times that first gave them are pulled by neighbouring axles. Solved by SQP with the Gauss-Newton
    Hessian J^T J of the exact Jacobian, which is the natural Newton method for
    least squares and converges in a few iterations from the linear start.

    J^T J and the gradient J^T r are assembled from analytic row derivatives:
    each row depends only on its axle's 2N+1 loads, its group's L and z_void
    and the kinematics, so per-block sums of products of these few columns
    give all of J^T J. This is exact and far cheaper than J by AD (graph
    colouring) and its product over all rows.

    Returns
    -------
    solver : casadi.Function
        ``nlpsol`` taking x0, p, lbx, ubx.
    residual_jacobian : casadi.Function
        (x, p) -> (r [mm], dr/dx) by AD, for cross-checks against other solvers.
    residual_normal : casadi.Function
        (x, p) -> (r [mm], J^T J, J^T r), for the standard errors and the
        convergence check.
    """
    k = 2 * NEIGHBOURS + 1
    n_blocks = n_axles_pad * n_channels
    n_rows = n_blocks * n_points
    F = ca.MX.sym("F_kN", n_axles_pad)
    L = ca.MX.sym("L_m", n_groups_pad)
    zv = ca.MX.sym("z_void_mm", n_groups_pad)
    kin = ca.MX.sym("kinematics", 3)
    tau = ca.MX.sym("tau_s", n_rows)
    offsets = ca.MX.sym("offsets_m", n_blocks, k)
    zm = ca.MX.sym("z_mm", n_rows)
    w = ca.MX.sym("weight", n_rows)
    onehot = ca.MX.sym("group_of_block", n_blocks, n_groups_pad)
    ei = ca.MX.sym("ei_Nm2")
    prior_w = ca.MX.sym("prior_weight", n_axles_pad)
    prior_F = ca.MX.sym("prior_F_kN", n_axles_pad)
    # loads of the 2N+1 axles seen from each axle's window, then per sample
    f_ext = ca.vertcat(ca.MX.zeros(NEIGHBOURS), F, ca.MX.zeros(NEIGHBOURS))
    f_axle = ca.repmat(ca.horzcat(*[f_ext[c:c + n_axles_pad] for c in range(k)]), n_channels, 1)
    rows = np.arange(n_rows)
    expand = ca.DM(ca.Sparsity.triplet(n_rows, n_blocks, rows.tolist(),
                                       (rows // n_points).tolist()), 1.0)
    f_pt = ca.mtimes(expand, f_axle)
    L_pt = ca.mtimes(expand, ca.mtimes(onehot, L))
    zv_pt = ca.mtimes(expand, ca.mtimes(onehot, zv))
    tt = tau - kin[0]
    travelled = kin[1] * tt + 0.5 * kin[2] * tt ** 2
    rel = ca.mtimes(expand, offsets) - ca.repmat(travelled, 1, k)
    u = ca.fabs(rel) / ca.repmat(L_pt, 1, k)
    decay, sin_u = ca.exp(-u), ca.sin(u)
    eta = decay * (ca.cos(u) + sin_u)                                 # Eq. (9)
    zhat_per_kN = 1e6 * L_pt ** 3 / (8.0 * ei)                        # Eq. (7), mm/kN
    basin = ca.sum2(eta * f_pt)
    model = zv_pt + basin * zhat_per_kN                               # Eq. (10)
    r = w * (model - zm)
    # analytic row derivatives: d eta/du = -2 exp(-u) sin u, du/dL = -u/L,
    # du/ds = -sign(rel)/L (sign(0) = 0 as casadi's d|x|/dx, and eta'(0) = 0),
    # d zhat/dL = 3 zhat/L
    f_deta = f_pt * (-2.0 * decay * sin_u)
    scale = w * zhat_per_kN
    dr_dL = scale / L_pt * (3.0 * basin - ca.sum2(f_deta * u))
    dr_ds = -scale / L_pt * ca.sum2(f_deta * ca.sign(rel))
    ds_dkin = ca.horzcat(-(kin[1] + kin[2] * tt), tt, 0.5 * tt ** 2)
    D = ca.horzcat(ca.repmat(scale, 1, k) * eta, dr_dL, w, ca.repmat(dr_ds, 1, 3) * ds_dkin)
    x = ca.vertcat(F, L, zv, kin)
    p = ca.vertcat(tau, ca.vec(offsets), zm, w, ca.vec(onehot), ei, prior_w, prior_F)
    n_x = x.numel()
    prior = ca.vertcat(prior_w, ca.DM.zeros(n_x - n_axles_pad))
    jtj = _gauss_newton(D, onehot, n_points, n_channels) + ca.diag(prior)
    jtr = (_gradient(D, r, onehot, n_points, n_channels)
           + ca.vertcat(prior_w * (F - prior_F), ca.DM.zeros(n_x - n_axles_pad)))
    lam_f = ca.MX.sym("lam_f")
    hess = ca.Function("nlp_hess_l", [x, p, lam_f, ca.MX.sym("lam_g", 0)], [lam_f * jtj],
                       ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
    f = 0.5 * ca.sumsqr(r) + 0.5 * ca.sum1(prior_w * (F - prior_F) ** 2)
    jac_fg = ca.Function("nlp_jac_fg", [x, p], [f, jtr, ca.MX(0, 1), ca.MX(0, x.numel())],
                         ["x", "p"], ["f", "grad_f_x", "g", "jac_g_x"])
    opts = {"hess_lag": hess, "jac_fg": jac_fg, "qpsol": "qrqp", "max_iter": 50,
            "qpsol_options": {"print_iter": False, "print_header": False,
                              "error_on_fail": False},
            "print_iteration": False, "print_header": False, "print_status": False,
            "print_time": False, "tol_pr": 1e-10, "tol_du": 1e-9}
    solver = ca.nlpsol("eq10", "sqpmethod", {"x": x, "p": p, "f": f}, opts)
    residual_jacobian = ca.Function("eq10_rj", [x, p], [r, ca.jacobian(r, x)])
    residual_normal = ca.Function("eq10_rn", [x, p], [r, jtj, jtr])
    return solver, residual_jacobian, residual_normal


def _block_groups(win, groups):
    """Group of every padded block; padding blocks take group 0 (any valid L
    keeps eta finite where the weight is zero)."""
    out = np.zeros(win.n_blocks, int)
    out[win.real_blocks()] = groups
    return out


def _parameters(win, groups, n_groups_pad, ei, prior=None):
    onehot = np.zeros((win.n_blocks, n_groups_pad))
    onehot[np.arange(win.n_blocks), _block_groups(win, groups)] = 1.0
    n_pad = win.n_axles_pad
    w, F = (np.zeros(n_pad), np.zeros(n_pad)) if prior is None else (
        np.pad(prior[0], (0, n_pad - win.n_axles)), np.pad(prior[1], (0, n_pad - win.n_axles)))
    return np.concatenate([win.tau_s, win.offsets_m.ravel(order="F"), win.z_mm, win.weight,
                           onehot.ravel(order="F"), [ei], w, F])


def design_matrix(win, groups, L_groups, ei, kinematics):
    """Linear model of Eq. (10) at fixed L: columns F (kN) per axle, z_void (mm) per group.

    ``groups`` gives the group of every real (channel, axle), channel-major.

    Returns
    -------
    A : numpy.ndarray
        Shape (n_fitted_samples, n_axles + n_groups); rows of padding dropped.
    rows : numpy.ndarray of bool
        Which rows of the padded layout are fitted.
    """
    n, k = win.n_axles, 2 * NEIGHBOURS + 1
    n_groups = int(groups.max()) + 1
    rows = win.weight > 0
    block_of_row = np.repeat(np.arange(win.n_blocks), win.n_points)[rows]
    axle_of_row = block_of_row % win.n_axles_pad
    group_of_row = _block_groups(win, groups)[block_of_row]
    L_row = np.asarray(L_groups)[group_of_row]
    eta = elastic.shape_function(win.rel_m(kinematics)[rows], L_row[:, None])
    coef = eta * (1e6 * L_row ** 3 / (8.0 * ei))[:, None]
    A = np.zeros((rows.sum(), n + n_groups))
    cols = axle_of_row[:, None] + np.arange(k)[None, :] - NEIGHBOURS
    ok = (cols >= 0) & (cols < n)
    r_idx = np.broadcast_to(np.arange(len(A))[:, None], cols.shape)
    np.add.at(A, (r_idx[ok], cols[ok]), coef[ok])
    A[np.arange(len(A)), n + group_of_row] = 1.0
    return A * win.weight[rows][:, None], rows


def linear_solution(win, groups, L_groups, ei, kinematics):
    """F [kN] and z_void [mm] at fixed L and kinematics by linear least squares,
    and the residuals [mm]."""
    A, rows = design_matrix(win, groups, L_groups, ei, kinematics)
    b = win.z_mm[rows] * win.weight[rows]
    try:   # normal equations: A is tall and well scaled (kN and mm)
        theta = np.linalg.solve(A.T @ A, A.T @ b)
    except np.linalg.LinAlgError:
        theta, *_ = np.linalg.lstsq(A, b, rcond=None)
    n = win.n_axles
    r = (A @ theta - b) / win.weight[rows]
    return theta[:n], theta[n:], r


def grid_start(win, groups, ei, kinematics, L_grid=None):
    """Per-group L minimising the linear residual on a grid, refined by a parabola.

    Each group's windows are solved on their own (neighbouring groups' basins
    ignored), which is cheap and good enough for a start.
    """
    L_grid = np.geomspace(0.3, 3.0, 21) if L_grid is None else L_grid
    n_groups = int(groups.max()) + 1
    best = np.empty(n_groups)
    real = win.real_blocks()
    for g in range(n_groups):
        blocks = real[groups == g]
        sub = _subset_windows(win, blocks)
        local = np.zeros(len(blocks), int)
        rss = np.array([np.sum(linear_solution(sub, local, [L], ei, kinematics)[2] ** 2)
                        for L in L_grid])
        i = int(np.argmin(rss))
        if 0 < i < len(L_grid) - 1:
            y0, y1, y2 = np.log(rss[i - 1:i + 2] + 1e-300)
            h = np.log(L_grid[i + 1] / L_grid[i])
            den = y0 - 2 * y1 + y2
            step = 0.5 * h * (y0 - y2) / den if den > 0 else 0.0
            best[g] = L_grid[i] * np.exp(np.clip(step, -h, h))
        else:
            best[g] = L_grid[i]
    return best


def _subset_windows(win, blocks):
    """The windows of some consecutive blocks of one channel only, as a
    single-channel problem; neighbours outside them dropped."""
    offs = win.offsets_m[blocks].copy()
    for c in range(offs.shape[1]):
        j = np.arange(len(blocks)) - NEIGHBOURS + c
        offs[(j < 0) | (j >= len(blocks)), c] = _FAR_M
    sl = lambda a: a.reshape(win.n_blocks, win.n_points)[blocks].ravel()
    return Windows(win.sample[blocks], sl(win.tau_s), offs, sl(win.z_mm), sl(win.weight),
                   len(blocks), win.n_points)


@dataclass(frozen=True)
class AxleFit:
    """Identified load of one axle (one wheel on the measured rail)."""

    index: int
    vehicle: int
    time_s: float
    wheel_load_N: float
    wheel_load_se_N: float
    peak_found: bool
    nominal_wheel_load_N: float = float("nan")   # the catalogue's, NaN where it gives none
    missing_fraction: float = 0.0   # of the samples near it (fit window, L = 0.7 m), best channel


@dataclass(frozen=True)
class GroupFit:
    """One axle set fitted with one L and one z_void."""

    axles: tuple
    L_m: float
    L_se_m: float
    z_void_m: float
    z_void_se_m: float
    rms_residual_m: float
    n_samples: int
    ei: float
    alone: object = None     # the same group fitted from its channel alone (joint fits)

    @property
    def stiffness_N_per_m(self):
        """Rail-level track stiffness 8 EI / L^3 [N/m]."""
        return float(elastic.rail_stiffness(self.ei, self.L_m))

    @property
    def stiffness_se_N_per_m(self):
        return 3.0 * self.stiffness_N_per_m * self.L_se_m / self.L_m

    @property
    def foundation_modulus_N_per_m2(self):
        return float(elastic.foundation_modulus(self.ei, self.L_m))


@dataclass(frozen=True)
class ChannelFit:
    """What one sensor of a (joint) fit identified: L and z_void per group."""

    name: str
    sensor_x_m: float
    groups: tuple
    summary: GroupFit
    zero_offset_m: float
    consistency_m: float
    measured_m: np.ndarray = field(default=None, repr=False)
    model_m: np.ndarray = field(default=None, repr=False)
    fitted: np.ndarray = field(default=None, repr=False)
    noise_m: float = float("nan")
    usable: np.ndarray = field(default=None, repr=False)   # valid and finite samples

    @property
    def rms_residual_m(self):
        """RMS of measured minus fitted deflection over the fitted samples [m]."""
        return float(np.sqrt(np.mean((self.measured_m - self.model_m)[self.fitted] ** 2)))

    @property
    def describes_record(self):
        """Whether the elastic line fits this channel within its noise (see
        :data:`MAX_RESIDUAL_TO_NOISE`)."""
        return bool(self.summary.rms_residual_m <= MAX_RESIDUAL_TO_NOISE * self.noise_m)


@dataclass(frozen=True)
class FitResult:
    """Result of fitting Eq. (10) to one channel of a record.

    Values are SI; :meth:`to_dict` gives the ``trackid.fit/1`` JSON with units
    at the edges. ``warnings`` say what is not identifiable or did not converge.
    """

    record: str
    channel: str
    train: str
    passage: object
    axles: tuple
    groups: tuple
    summary: GroupFit
    grouping: str
    window_multiple: float
    ei: float
    sleeper_spacing_m: float
    zero_offset_m: float
    converged: bool
    solver_status: str
    iterations: int
    warnings: tuple = ()
    notes: tuple = ()
    correlation: np.ndarray = field(default=None, repr=False)
    time_s: np.ndarray = field(default=None, repr=False)
    measured_m: np.ndarray = field(default=None, repr=False)
    model_m: np.ndarray = field(default=None, repr=False)
    fitted: np.ndarray = field(default=None, repr=False)
    channels: tuple = ()
    loads_from: tuple = ()

    @property
    def rms_residual_m(self):
        """The first channel's :attr:`ChannelFit.rms_residual_m` [m]."""
        return self.channels[0].rms_residual_m

    def channel_fit(self, name=None):
        """The :class:`ChannelFit` of channel ``name`` (default the first)."""
        if name is None:
            return self.channels[0]
        for c in self.channels:
            if c.name == name:
                return c
        raise RecordError(f"{self.record}: no channel {name!r} in the fit; it has "
                          f"{', '.join(c.name for c in self.channels)}")

    def to_dict(self):
        """The result in the ``trackid.fit/1`` schema (DESIGN.md section 3)."""
        p = self.passage
        a = self.sleeper_spacing_m

        def group(g):
            return {
                "axles": list(g.axles), "L_m": g.L_m, "L_se_m": g.L_se_m,
                "stiffness_kN_per_mm": g.stiffness_N_per_m * 1e-6,
                "stiffness_se_kN_per_mm": g.stiffness_se_N_per_m * 1e-6,
                "foundation_modulus_MN_per_m2": g.foundation_modulus_N_per_m2 * 1e-6,
                "support_stiffness_kN_per_mm": g.foundation_modulus_N_per_m2 * a * 1e-6,
                "z_void_mm": g.z_void_m * 1e3, "z_void_se_mm": g.z_void_se_m * 1e3,
                "rms_residual_mm": g.rms_residual_m * 1e3, "n_samples": g.n_samples,
                **({"alone": {"L_m": g.alone.L_m, "L_se_m": g.alone.L_se_m,
                              "z_void_mm": g.alone.z_void_m * 1e3,
                              "z_void_se_mm": g.alone.z_void_se_m * 1e3}}
                   if g.alone is not None else {}),
            }

        return {
            "schema": "trackid.fit/1",
            "record": self.record,
            "channel": self.channel,
            "train": self.train,
            "speed_m_s": p.speed_m_s,
            "acceleration_m_s2": p.acceleration_m_s2,
            "direction": p.direction,
            "speed_source": p.speed_source,
            "pattern_match": {"axles_matched": p.n_matched, "axles": len(p.axle_order),
                              # none for a template match: no peak is timed
                              "timing_rms_m": finite_or_none(p.timing_rms_m),
                              "direction_ambiguous": bool(p.ambiguous_direction),
                              "matched_as": p.matched_as,
                              # maxima of a rail ringing on after the train (passage.AxlePeaks.rings)
                              "ringing_peaks_left_out": p.ringing_peaks},
            "axles": [{"index": x.index, "vehicle": x.vehicle, "time_s": x.time_s,
                       "wheel_load_kN": x.wheel_load_N * 1e-3,
                       "wheel_load_se_kN": x.wheel_load_se_N * 1e-3,
                       "axle_load_if_symmetric_kN": 2e-3 * x.wheel_load_N,
                       "peak_found": x.peak_found,
                       "missing_fraction": x.missing_fraction} for x in self.axles],
            "groups": [group(g) for g in self.groups],
            "summary": group(self.summary),
            **({"channels": [{"name": c.name, "sensor_x_m": c.sensor_x_m,
                              "axle_timing_rms_m": finite_or_none(c.consistency_m),
                              "zero_offset_mm": c.zero_offset_m * 1e3,
                              "groups": [group(g) for g in c.groups],
                              "summary": group(c.summary)} for c in self.channels]}
               if len(self.channels) > 1 else {}),
            **({"loads_from": list(self.loads_from)} if len(self.channels) > 1 else {}),
            "grouping": self.grouping,
            "window_half_width_L": self.window_multiple,
            "ei_MN_m2": self.ei / 1e6,
            "sleeper_spacing_m": a,
            "zero_offset_mm": self.zero_offset_m * 1e3,
            "solver": {"converged": self.converged, "status": self.solver_status,
                       "iterations": self.iterations},
            "warnings": list(self.warnings),
            "notes": list(self.notes),
        }


@dataclass(frozen=True)
class _Solution:
    F_kN: np.ndarray
    L_m: np.ndarray
    zv_mm: np.ndarray
    passage: object          # with the refined kinematics
    cov: np.ndarray          # of the unknowns F, L, z_void, kinematics (zero where held)
    residual_mm: np.ndarray
    windows: Windows
    status: str
    success: bool
    iterations: int


#: Bounds of the kinematic refinement: t_ref shift [s], relative speed, acceleration [m/s^2]
#: (the peak match's plausible acceleration, ``passage.MAX_ACCELERATION_M_S2``).
KINEMATIC_BOUNDS = {"shift_s": 0.05, "speed_rel": 0.1, "acceleration_m_s2": MAX_ACCELERATION_M_S2}


def solve_eq10(t, channels, passage, groups, *, ei, multiple, L_start=None,
               fix_kinematics=False, prior=None, loads_kN=None, max_window_updates=3):
    """Solve Eq. (10) for given groups; windows follow the fitted L and kinematics.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s].
    channels : list of (numpy.ndarray, numpy.ndarray, float)
        Per channel: deflection [m], samples that may be fitted, sensor
        position [m]. Several channels share the loads and the kinematics.
    passage : trackid.passage.Passage
        Kinematics from the axle pattern; refined unless ``fix_kinematics`` or
        the speed was given.
    groups : numpy.ndarray of int
        Group of each (channel, axle), channel-major, axles in passage order.
    ei : float
        Rail bending stiffness [N m^2].
    multiple : float
        Window half-width in multiples of L.
    L_start : array_like, optional
        L per group [m]; skips the grid search for the start.
    prior : tuple of numpy.ndarray, optional
        (weight [mm^2/kN^2], nominal load [kN]) per axle (passage order): a
        Gaussian prior on the loads.
    loads_kN : numpy.ndarray, optional
        Known wheel loads per axle (passage order) [kN]: held, not fitted.

    Returns
    -------
    _Solution
    """
    n_groups = int(groups.max()) + 1
    fix = fix_kinematics or passage.speed_source == "given"
    if L_start is None:
        win = build_windows(t, channels, passage, np.full(groups.size, 0.75), multiple)
        L_g = grid_start(win, groups, ei, (0.0, passage.speed_m_s, passage.acceleration_m_s2))
    else:
        L_g = np.asarray(L_start, float)
    for _ in range(max_window_updates + 1):
        win = build_windows(t, channels, passage, L_g[groups], multiple)
        kin = (0.0, passage.speed_m_s, passage.acceleration_m_s2)
        F0, zv0, _ = linear_solution(win, groups, L_g, ei, kin)
        if loads_kN is not None:
            F0 = np.asarray(loads_kN, float)
        sol = _nlp(win, groups, n_groups, F0, L_g, zv0, kin, ei, fix, prior,
                   fix_loads=loads_kN is not None)
        shift, v, a = sol.kinematics
        passage = replace(passage, t_ref_s=passage.t_ref_s + shift, speed_m_s=v,
                          acceleration_m_s2=a)
        # a 3 % change of L moves a window edge by about 5 cm: a few samples
        if np.all(np.abs(sol.L_m / L_g - 1.0) < 0.03) and abs(shift * v) < 0.02:
            break
        L_g = sol.L_m
    return _Solution(sol.F_kN, sol.L_m, sol.zv_mm, passage, sol.cov, sol.residual_mm,
                     sol.windows, sol.status, sol.success, sol.iterations)


@dataclass(frozen=True)
class _NlpOut:
    F_kN: np.ndarray
    L_m: np.ndarray
    zv_mm: np.ndarray
    kinematics: tuple
    cov: np.ndarray
    residual_mm: np.ndarray
    windows: Windows
    status: str
    success: bool
    iterations: int


def _nlp(win, groups, n_groups, F0, L0, zv0, kin0, ei, fix_kinematics, prior=None,
         fix_loads=False):
    n, n_pad = win.n_axles, win.n_axles_pad
    g_pad = _pad(n_groups, 4)
    solver, _, rn = eq10_problem(n_pad, win.n_points, g_pad, win.n_channels)
    p = _parameters(win, groups, g_pad, ei, prior)
    lo, hi = zip(*BOUNDS.values())
    kb = KINEMATIC_BOUNDS
    v0 = kin0[1]
    real = np.concatenate([np.arange(n_pad) < n, np.arange(g_pad) < n_groups,
                           np.arange(g_pad) < n_groups, np.ones(3, bool)])
    free = real & np.concatenate([np.full(n_pad, not fix_loads), np.ones(2 * g_pad, bool),
                                  np.full(3, not fix_kinematics)])
    lbx = np.concatenate([np.full(n_pad, lo[0]), np.full(g_pad, lo[1]), np.full(g_pad, lo[2]),
                          [-kb["shift_s"], v0 * (1 - kb["speed_rel"]), -kb["acceleration_m_s2"]]])
    ubx = np.concatenate([np.full(n_pad, hi[0]), np.full(g_pad, hi[1]), np.full(g_pad, hi[2]),
                          [kb["shift_s"], v0 * (1 + kb["speed_rel"]), kb["acceleration_m_s2"]]])
    x0 = np.concatenate([np.pad(F0, (0, n_pad - n)), np.pad(L0, (0, g_pad - n_groups),
                         constant_values=1.0), np.pad(zv0, (0, g_pad - n_groups)), kin0])
    x0 = np.clip(x0, lbx, ubx)
    lbx = np.where(free, lbx, x0)
    ubx = np.where(free, ubx, x0)
    res = solver(x0=x0, p=p, lbx=lbx, ubx=ubx)
    stats = dict(solver.stats())
    x = np.asarray(res["x"]).ravel()
    r, jtj, jtr = rn(x, p)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(np.asarray(jtj)))):
        # the SQP stepped where the model is not defined: report the start (the
        # linear solution on the L grid), unconverged, rather than NaN
        x = x0
        r, jtj, jtr = rn(x, p)
        stats.update(success=False, return_status="NaN in the SQP iterations; the linear start "
                                                  "is reported")
    r = np.asarray(r).ravel()
    jtj = np.asarray(jtj)[np.ix_(free, free)]
    dof = max(int((win.weight > 0).sum()) - int(free.sum()), 1)
    inv = np.linalg.pinv(jtj)
    cov_free = float(r @ r) / dof * inv
    # covariance over all real unknowns [F, L, z_void, kinematics]; zero for held ones
    on = free[real]
    cov = np.zeros((on.size, on.size))
    cov[np.ix_(on, on)] = cov_free
    # converged also when the remaining Gauss-Newton step is far inside the
    # standard errors: SQP may stop on a tiny step before its own tolerances are met
    step = -inv @ np.asarray(jtr).ravel()[free]
    tiny = step_within_errors(x[free], step, np.sqrt(np.diag(cov_free)), lbx[free], ubx[free])
    g0 = n_pad + g_pad
    status = str(stats.get("return_status", ""))
    return _NlpOut(x[:n], x[n_pad:n_pad + n_groups], x[g0:g0 + n_groups], tuple(x[-3:]),
                   cov, r[win.weight > 0] / win.weight[win.weight > 0], win, status,
                   bool(stats.get("success", False)) or bool(tiny),
                   int(stats.get("iter_count", -1)))


def step_within_errors(x, step, se, lo, hi, share=1e-3):
    """Whether the remaining Gauss-Newton ``step`` is far inside the standard errors.

    Variables on a bound (:func:`on_bound`) are left out: the bound, not the
    cost's minimum, holds them, so their Gauss-Newton step need not vanish.

    Parameters
    ----------
    x, step, se, lo, hi : numpy.ndarray
        The variables, the step, their standard errors and bounds, each in the
        variable's own unit (kN, m, mm, s, m/s, m/s^2).
    share : float
        Largest step as a share of the standard error [-].
    """
    inner = ~on_bound(x, lo, hi)
    return bool(np.all(np.abs(step[inner]) <= share * se[inner]))


def fit_record(record, train, *, channel=None, ei=EI_UIC60, grouping="vehicle",
               window=WINDOW_DEFAULT, speed_m_s=None,
               sleeper_spacing_m=SLEEPER_SPACING_DEFAULT_M, prior_load_sd_N=None, direction=None):
    """Identify wheel loads, L and z_void from a record, Eq. (10).

    A record with several channels is fitted jointly unless ``channel`` picks
    one: the same wheels pass every sensor, so the loads and the passage are
    shared and L and z_void belong to each sensor (and group).

    Parameters
    ----------
    record : trackid.record.Record
    train : trackid.trains.Train
    channel : str, optional
        Fit this channel alone.
    ei : float
        Bending stiffness of the rail [N m^2]; the fit identifies L, not EI.
    grouping : {"vehicle", "bogie", "train"}
        Axle sets that share one L and one z_void.
    window : float
        Half-width of the fit windows in multiples of L.
    speed_m_s : float, optional
        Known train speed [m/s]; by default found from the axle pattern.
    sleeper_spacing_m : float
        For the support stiffness per sleeper [m].
    prior_load_sd_N : float, optional
        Standard deviation [N] of a Gaussian prior pulling each wheel load
        toward the catalogue's nominal load (axles without one are free);
        for a single channel over a void, where loads, L and z_void trade off.
    direction : {"forward", "reverse"}, optional
        Known direction of travel, "forward" where the train's first
        catalogue vehicle passes the sensors first; by default found from the
        axle pattern (a symmetric train's is reported as "forward").

    Returns
    -------
    FitResult
    """
    from .io import check_coverage
    from .passage import DEEP_CHANNEL_CONSISTENCY_M, combine_passages

    names = ([record.channel_name(channel)] if channel is not None or len(record.channels) == 1
             else list(record.channels))
    t = record.time
    span = (float(t[0]), float(t[-1]))
    data, passages = {}, {}

    def match(name, **options):
        z, usable = data[name]
        return find_passage(
            t, z, usable, train.axle_positions_m, record_span_s=span, speed_m_s=speed_m_s,
            source=f"{record.source} [{name}]" if len(names) > 1 else record.source,
            train_name=f"train {train.id}", **{"direction": direction, **options})

    def either_way(name):
        # the passage matched without the direction given; None where refused
        try:
            return match(name, direction=None)[1]
        except RecordError:
            return None

    def match_given(name):
        try:
            return match(name)
        except RecordError as exc:
            # a direction given wrongly makes the other direction's pattern fail
            free = either_way(name) if direction is not None else None
            if free is None or free.direction == direction:
                raise
            raise RecordError(f"{exc}; running {free.direction} the peaks match "
                              f"({passage_matched(free)}): check the direction given "
                              f"({direction})") from None

    spiked = []
    for name in names:
        z = record.channels[name]
        usable = record.valid[name] & np.isfinite(z)
        spikes = isolated_spikes(z, usable)
        if spikes.any():
            usable &= ~spikes
            at = ", ".join(f"{x:.4f}" for x in t[spikes][:5]) + (", ..." if spikes.sum() > 5 else "")
            spiked.append(f"{name}: {int(spikes.sum())} isolated spike(s) more than "
                          f"{SPIKE_NOISE_LEVELS:g} noise levels off their neighbours left out "
                          f"of the fit (at {at} s)")
        check_downward_positive(z, usable, record.source, name)
        data[name] = (z, usable)
        passages[name] = match_given(name)[1]
    contradicted = [] if direction is None else direction_warnings(
        {c: (passages[c], either_way(c)) for c in names}, train.id)
    notes = list(record.notes) + spiked
    notes += [f"{c}: {passages[c].ringing_peaks} maxima as tall as the axles' that no axle "
              "explains swing through the rest line: taken for a ringing rail (a long void's "
              "span), not for axles" for c in names if passages[c].ringing_peaks]
    if len(names) > 1:
        depth = {c: basin_depth(*data[c]) for c in names}
        _agree_on_direction(passages, depth, match, notes)
        x = {c: float(record.sensor_x_m.get(c, np.nan)) for c in names}
        passage, consistency, untimed = combine_passages(passages, record.sensor_x_m,
                                                         source=record.source, basin_depth_m=depth)
        notes += [f"{c}: its peaks may not time the axles ("
                  + ("no peak pattern, matched by template" if passages[c].matched_as == "template"
                     else f"pattern timing {passages[c].timing_rms_m:.2f} m RMS")
                  + f" at {passages[c].speed_m_s:.1f} m/s, basins "
                  f"{depth[c] * 1e3:.2f} mm deep): left out of the joint passage, its position "
                  f"checked only to {DEEP_CHANNEL_CONSISTENCY_M:g} m (not at all when its peaks do "
                  "not form the train's pattern)" for c in untimed]
    else:
        x, passage, consistency = {names[0]: 0.0}, passages[names[0]], {names[0]: 0.0}
    channels, zeros, missing, noise = [], {}, {}, {}
    for name in names:
        z, usable = data[name]
        # "near an axle" is the fit window of a typical track (L = 0.7 m)
        missing[name] = check_coverage(record, name, passage.axle_times(x[name]),
                                       window * 0.7 / max(passage.speed_m_s, 1e-3))
        zeros[name], note = zero_line(t, z, usable, passage, x[name])
        # what the residual is measured against: the sensor's noise whatever its colour
        noise[name] = sensor_noise_level(t, np.where(usable, z, np.nan),
                                         passage.relative_positions(t, x[name]))
        notes.append(note if len(names) == 1 else f"{name}: {note}")
        channels.append((z - zeros[name], usable, x[name]))
    axle_groups = group_axles(train, passage, grouping)
    n_g = int(axle_groups.max()) + 1
    groups = np.concatenate([c * n_g + axle_groups for c in range(len(names))])
    prior = None
    if prior_load_sd_N:
        nominal = train.nominal_wheel_loads_N[passage.axle_order] * 1e-3
        sigma_mm = np.median(list(noise.values())) * 1e3
        weight = np.where(np.isfinite(nominal), (sigma_mm / (prior_load_sd_N * 1e-3)) ** 2, 0.0)
        prior = (weight, np.nan_to_num(nominal))
        notes.append(f"wheel loads regularised toward the catalogue's nominal loads "
                     f"(prior standard deviation {prior_load_sd_N * 1e-3:g} kN)")
    alone, L_start = [None] * len(names), None
    if len(names) > 1:
        # each channel alone first: its own misfit sets its weight in the joint
        # fit (a voided zone the static line cannot describe must not pull the
        # shared loads), and its standard errors show what sharing the loads gains
        alone = [solve_eq10(t, [ch], passage, axle_groups, ei=ei, multiple=window, prior=prior)
                 for ch in channels]
        level = np.array([max(np.sqrt(np.mean(a.residual_mm ** 2)) * 1e-3, noise[c])
                          for a, c in zip(alone, names)])
        weights = level.min() / level
        channels = [ch + (w,) for ch, w in zip(channels, weights)]
        L_start = np.concatenate([a.L_m for a in alone])
        notes.append("joint fit: loads and passage shared by all channels; channel weights "
                     + ", ".join(f"{c} {w:.3f}" for c, w in zip(names, weights))
                     + " (inverse of each channel's residual level fitted alone)")
        sound = level <= MAX_RESIDUAL_TO_NOISE * np.array([noise[c] for c in names])
        sound &= _loads_agree(alone, train.nominal_wheel_loads_N[passage.axle_order], sound)
    loads, loads_from = None, names
    if len(names) > 1 and sound.any() and not sound.all():
        # loads from the sound track, voids from the voided one: channels the
        # elastic line does not describe would bias the shared loads
        keep = np.flatnonzero(sound)
        first = solve_eq10(t, [channels[c] for c in keep], passage,
                           np.concatenate([j * n_g + axle_groups for j in range(len(keep))]),
                           ei=ei, multiple=window, prior=prior,
                           L_start=np.concatenate([alone[c].L_m for c in keep]))
        passage, loads = first.passage, first.F_kN
        loads_from = [names[c] for c in keep]
        notes.append("loads and passage from channel(s) " + ", ".join(names[c] for c in keep)
                     + " (the elastic line describes them and their loads agree); the other "
                     "channel(s) fitted with those loads held")
    sol = solve_eq10(t, channels, passage, groups, ei=ei, multiple=window, prior=prior,
                     L_start=L_start, loads_kN=loads, fix_kinematics=loads is not None)
    if loads is not None:
        n = len(axle_groups)
        cov = sol.cov.copy()
        cov[:n, :n] = first.cov[:n, :n]
        sol = replace(sol, cov=cov)
    per_channel = np.repeat(np.arange(len(names)), len(axle_groups))
    L_ch = [np.median(sol.L_m[groups[per_channel == c]]) for c in range(len(names))]
    whole = solve_eq10(t, channels, sol.passage, per_channel, ei=ei, multiple=window,
                       L_start=L_ch, fix_kinematics=True, prior=prior,
                       loads_kN=None if loads is None else sol.F_kN)
    return _result(record, names, x, train, sol.passage, groups, n_g, grouping, sol, whole,
                   noise, consistency, alone, ei=ei, window=window,
                   sleeper_spacing_m=sleeper_spacing_m, zeros=zeros, notes=notes,
                   channels=channels, loads_from=loads_from, missing=missing,
                   warnings=contradicted)


def direction_warnings(passages, train_id):
    """Warnings for the channels whose axle pattern contradicts the direction given.

    Parameters
    ----------
    passages : dict
        Per channel, (passage matched in the given direction, passage matched
        in either or None where that match was refused).
    train_id : str

    Returns
    -------
    list of str
        One per channel whose free match runs the other way and is not
        ambiguous (a symmetric train's pattern cannot contradict a direction).
    """
    prefix = len(passages) > 1
    return [(f"channel {c}: " if prefix else "")
            + f"the peaks match train {train_id} running {free.direction} "
            f"({passage_matched(free)}) better than {given.direction} as given "
            f"({passage_matched(given)}); the loads are those of the wheels in the order "
            "given: check the direction"
            for c, (given, free) in passages.items()
            if free is not None and free.direction != given.direction
            and not free.ambiguous_direction]


def passage_matched(passage):
    """How ``passage`` was matched, in words: axles matched and their timing, or the template."""
    if passage.matched_as == "template":
        return "by the template of the train's elastic lines"
    return (f"{passage.n_matched} of {len(passage.axle_order)} axles, timing "
            f"{passage.timing_rms_m:.2f} m RMS")


def basin_depth(z, usable):
    """Depth of a channel's basins: the 99.5th percentile of its deflection [m]."""
    return float(np.percentile(z[usable], 99.5))


#: Channels whose loads fitted alone differ by more than this ratio disagree.
LOAD_AGREEMENT = 1.15


def median_load_ratio(loads_N, nominal_N):
    """Median of fitted over nominal wheel loads, over the axles that have a
    nominal load [-]; NaN when none has."""
    ok = np.isfinite(nominal_N) & (nominal_N > 0)
    return float(np.median(np.asarray(loads_N)[ok] / nominal_N[ok])) if ok.any() else float("nan")


def _loads_agree(alone, nominal_N, adequate):
    """Which channels' loads, each fitted alone, agree with the most plausible one's.

    Over a void of a sleeper or two the static line fits the deepened basin
    with the right L and loads two or three times too large, as closely as the
    sound track's basin: the residual cannot tell the channels apart, but the
    loads are the same wheels'. The channel whose loads are nearest the
    catalogue's nominal ones (median ratio nearest 1) anchors; channels whose
    median load ratio to it is within :data:`LOAD_AGREEMENT` agree with it.
    """
    ratio = np.array([median_load_ratio(a.F_kN * 1e3, nominal_N) for a in alone])
    if np.isnan(ratio).all() or not adequate.any():
        return np.ones(len(alone), bool)
    ratio = np.where(ratio > 0, ratio, np.nan)
    anchor = np.nanargmin(np.where(adequate, np.abs(np.log(ratio)), np.inf))
    return np.abs(np.log(ratio / ratio[anchor])) <= np.log(LOAD_AGREEMENT)


def _agree_on_direction(passages, basin_depth_m, match, notes):
    """Re-match the channels whose direction the others contradict, in place.

    Over a void the basins are distorted and a short symmetric train may
    match either way round at that sensor; the direction is the train's, so
    the channels' majority decides; in a tie the channel with the shallowest
    basins (the sound track's: a void deepens and distorts them). ``match``
    (channel, direction=...) -> (peaks, passage) matches one channel again.
    """
    ways = {c: p.direction for c, p in passages.items() if not p.ambiguous_direction}
    if len(set(ways.values())) < 2:
        return
    votes = {w: sum(v == w for v in ways.values()) for w in set(ways.values())}
    best = min(ways, key=lambda c: (-votes[ways[c]], basin_depth_m[c]))
    way = ways[best]
    for c in [c for c, w in ways.items() if w != way]:
        passages[c] = match(c, direction=way)[1]
        notes.append(f"{c}: its basins alone suggested the train ran the other way round; matched "
                     f"{way} as the other channels say")


def zero_line(t, z, usable, passage, sensor_x_m=0.0, clearance_m=8.0):
    """Zero line of the sensor from the samples with no axle within ``clearance_m``.

    Returns
    -------
    zero : float
        Median deflection of the quiet samples [m] (0 when there are too few).
    note : str
    """
    rel = passage.relative_positions(t, sensor_x_m)
    quiet = usable & (np.min(np.abs(rel), axis=1) > clearance_m)
    if quiet.sum() < 50:
        return 0.0, ("zero line not checked: fewer than 50 samples with no axle "
                     f"within {clearance_m:g} m")
    zero = float(np.median(z[quiet]))
    return zero, (f"zero line {zero * 1e3:+.4f} mm (median of {quiet.sum()} samples with no "
                  f"axle within {clearance_m:g} m) subtracted before the fit")


def _groups_out(sol, groups, order, ei, wanted):
    """GroupFit of each of the group indices ``wanted``."""
    n = len(order)
    n_groups = len(sol.L_m)
    se = np.sqrt(np.maximum(np.diag(sol.cov), 0.0))
    win = sol.windows
    block_groups = _block_groups(win, groups)
    group_of_row = np.repeat(block_groups, win.n_points)[win.weight > 0]
    axle_of_block = np.arange(win.n_blocks) % win.n_axles_pad
    real = np.zeros(win.n_blocks, bool)
    real[win.real_blocks()] = True
    out = []
    for g in wanted:
        rows = group_of_row == g
        rms = float(np.sqrt(np.mean(sol.residual_mm[rows] ** 2))) * 1e-3 if rows.any() else np.nan
        axles = order[axle_of_block[real & (block_groups == g)]]
        out.append(GroupFit(tuple(int(i) for i in sorted(axles)),
                            float(sol.L_m[g]), float(se[n + g]),
                            float(sol.zv_mm[g]) * 1e-3, float(se[n + n_groups + g]) * 1e-3,
                            rms, int(rows.sum()), ei))
    return out


def _channel_curves(sol, c, measured):
    """Model and fitted-sample mask of channel ``c`` on the record's samples."""
    win = sol.windows
    model = np.full_like(measured, np.nan)
    fitted = np.zeros(len(measured), bool)
    rows = win.weight > 0
    block_of_row = np.repeat(np.arange(win.n_blocks), win.n_points)[rows]
    mine = block_of_row // win.n_axles_pad == c
    samples = win.sample.ravel()[rows][mine]
    model[samples] = measured[samples] + sol.residual_mm[mine] * 1e-3
    fitted[samples] = True
    return model, fitted


def _result(record, names, x, train, passage, groups, n_g, grouping, sol, whole, noise,
            consistency, alone, *, ei, window, sleeper_spacing_m, zeros, notes, channels,
            loads_from, missing, warnings=()):
    order = passage.axle_order
    n = len(order)
    se = np.sqrt(np.maximum(np.diag(sol.cov), 0.0))
    times = passage.axle_times(x[names[0]])
    vehicle = train.axle_vehicle
    peak = passage.peak_time_s
    nominal = train.nominal_wheel_loads_N
    # a load is as well founded as the best-covered sensor it is fitted from
    lost = np.min([[f for _, f in missing[c][0]] for c in names], axis=0)
    axles = sorted((AxleFit(int(order[i]), int(vehicle[order[i]]), float(times[i]),
                            float(sol.F_kN[i]) * 1e3, float(se[i]) * 1e3,
                            bool(np.isfinite(peak[i])), float(nominal[order[i]]), float(lost[i]))
                    for i in range(n)), key=lambda a: a.index)
    sd = np.sqrt(np.maximum(np.diag(sol.cov), 1e-300))
    corr = sol.cov / np.outer(sd, sd)
    per_channel = []
    warnings = list(warnings) + gap_warnings(names, missing, order, sol.F_kN, se, window)
    for c, name in enumerate(names):
        gfits = _groups_out(sol, groups, order, ei, range(c * n_g, (c + 1) * n_g))
        if alone[c] is not None:
            own = _groups_out(alone[c], groups[:n], order, ei, range(n_g))
            gfits = [replace(g, alone=a) for g, a in zip(gfits, own)]
        summary = _groups_out(whole, np.repeat(np.arange(len(names)), n), order, ei, [c])[0]
        measured = channels[c][0]
        model, fitted = _channel_curves(sol, c, measured)
        per_channel.append(ChannelFit(name, x[name], tuple(gfits), summary, zeros[name],
                                      consistency[name], measured, model, fitted, noise[name],
                                      channels[c][1]))
        prefix = "" if len(names) == 1 else f"channel {name}: "
        warnings += [prefix + w for w in model_adequacy_warnings(summary, noise[name])]
        rel = passage.relative_positions(record.time, x[name])
        warnings += [prefix + w for w in zero_line_warnings(
            np.where(channels[c][1], measured, np.nan), rel, noise[name])]
    warnings += identifiability_warnings(per_channel, axles, corr, sol)
    warnings += load_plausibility_warnings(axles, train, len(names))
    head = per_channel[0]
    return FitResult(record.source, names[0], train.id, passage, tuple(axles), head.groups,
                     head.summary, grouping, window, ei, sleeper_spacing_m, head.zero_offset_m,
                     sol.success, sol.status, sol.iterations, tuple(warnings), tuple(notes),
                     corr, record.time, head.measured_m, head.model_m, head.fitted,
                     tuple(per_channel), tuple(loads_from))


#: A fit whose residual RMS exceeds this many noise levels does not describe the record.
MAX_RESIDUAL_TO_NOISE = 4.0


#: Fitted loads above this multiple of the catalogue's nominal ones are not a train's.
MAX_LOAD_TO_NOMINAL = 1.5


def gap_warnings(names, missing, order, loads_kN, se_kN, window):
    """Say which axles a gap left with less than 80 % of their samples, per channel.

    Their loads are fitted from the samples that remain (their flanks, the
    neighbours' basins), with the standard error that leaves.

    Parameters
    ----------
    names : list of str
        Fitted channels.
    missing : dict
        Per channel, :func:`trackid.io.check_coverage`'s (coverage, short).
    order : numpy.ndarray
        Catalogue index of each axle in passage order.
    loads_kN, se_kN : numpy.ndarray
        Fitted wheel loads and their standard errors, passage order [kN].
    window : float
        Half-width of the fit window in multiples of L [-]; the coverage is
        counted over that window of a typical track (L = 0.7 m).
    """
    out = []
    for name in names:
        coverage, short = missing[name]
        prefix = "" if len(names) == 1 else f"channel {name}: "
        out += [f"{prefix}axle {int(order[i])} at {coverage[i][0]:.3f} s: "
                f"{100 * coverage[i][1]:.0f} % of the samples within ±{window * 0.7:.1f} m of it "
                f"missing or invalid; its load {loads_kN[i]:.1f} kN is fitted from the rest "
                f"(standard error {se_kN[i]:.1f} kN)" for i in short]
    return out


def load_plausibility_warnings(axles, train, n_channels):
    """Say when the fitted wheel loads are far above the catalogue's nominal loads.

    A loaded vehicle is at most its nominal (design) load plus a margin, so a
    median ratio above :data:`MAX_LOAD_TO_NOMINAL` is not a load but the
    static line's trade of loads against a void: over one or two hanging
    sleepers Eq. (10) fits the deeper basin with a normal L and loads two or
    three times too large. Light loads (empty wagons) are not flagged.
    """
    ratio = median_load_ratio([a.wheel_load_N for a in axles],
                              train.nominal_wheel_loads_N[[a.index for a in axles]])
    if not ratio > MAX_LOAD_TO_NOMINAL:     # also NaN: no nominal loads to compare with
        return []
    remedy = ("fit it with a reference-zone channel in the same record, or with --prior-load-sd, "
              "and see trackid void" if n_channels == 1 else
              "every channel may be over the void: add a reference-zone channel")
    return [f"wheel loads {ratio:.1f} times the catalogue's nominal loads (median): not a train's "
            f"loads but the static line trading loads against a void or soft zone; {remedy}"]


#: The zero line may move this many noise levels (and three standard errors)
#: across the train before the fit says so.
MAX_ZERO_LINE_CHANGE_TO_NOISE = 1.0


def zero_line_warnings(z, rel, noise_m):
    """Say when the zero line after the train differs from the one before.

    One zero line is subtracted from the whole record (:func:`zero_line`);
    where the sensor drifted or stepped while the train passed (a knock on
    the reference beam), the axles passing after the change are fitted on a
    shifted zero line, which Eq. (10)'s offset per vehicle takes out only
    between vehicles.

    Parameters
    ----------
    z : numpy.ndarray
        The channel's deflection, NaN where unusable [m].
    rel : numpy.ndarray
        Sensor minus axle position (n, n_axles) [m].
    noise_m : float
        The channel's noise level [m].
    """
    change, se = zero_line_change(z, rel)
    if not (abs(change) > 3 * se and abs(change) > MAX_ZERO_LINE_CHANGE_TO_NOISE * noise_m):
        return []
    return [f"the zero line after the train differs from the one before by {change * 1e3:+.4f} "
            f"+- {se * 1e3:.4f} mm ({abs(change) / noise_m:.1f} noise levels): the sensor drifted "
            "or stepped while the train passed, and the loads of the axles that passed after it "
            "moved may be off (trackid diagnose tells a step, zero_line_step, from a drift)"]


def model_adequacy_warnings(summary, noise_m):
    """Say when the elastic line of Eq. (10) does not describe the record.

    The standard errors assume the residual is the sensor's noise; a residual
    several times the noise level (:func:`trackid.passage.sensor_noise_level`:
    the scatter clear of the train, at least the sample-to-sample level) means
    the basin has a shape the static line cannot take: a void longer than a
    bogie, dynamics, a drifting sensor. The values are then
    a best fit, not measurements, and their standard errors are too small.
    """
    if noise_m <= 0 or summary.rms_residual_m <= MAX_RESIDUAL_TO_NOISE * noise_m:
        return []
    return [f"the elastic line of Eq. (10) does not describe this record: residual RMS "
            f"{summary.rms_residual_m * 1e3:.4f} mm is {summary.rms_residual_m / noise_m:.0f} "
            f"times the noise level ({noise_m * 1e3:.4f} mm); loads, stiffness and z_void are "
            "a best fit, not measurements (see trackid verify; over a void, trackid void fits "
            "the forward model with the loads of a reference-zone channel)"]


def identifiability_warnings(channels, axles, corr, sol):
    """Say which identified values the data do not pin down.

    A parameter is flagged when its standard error exceeds the thresholds of
    this module, when it sits on a bound, or when it is almost perfectly
    correlated with another unknown (then only a combination is identified,
    as over a void, where a deeper void, a shorter L and larger loads fit the
    top of the basin almost as well as the truth).

    Parameters
    ----------
    channels : list of ChannelFit
    axles : list of AxleFit
        Catalogue order; the covariance is in passage order.
    corr : numpy.ndarray
        Correlation matrix of the free unknowns F, L, z_void (, kinematics).
    sol : _Solution
    """
    out = []
    if not sol.success:
        out.append(f"solver did not converge: {sol.status} after {sol.iterations} iterations")
    n_axles = len(axles)
    n_groups = sum(len(ch.groups) for ch in channels)
    order = sol.passage.axle_order
    lo, hi = BOUNDS["L_m"]
    remedy = ("fit a reference-zone channel jointly (several channels in one record) or "
              "regularise the loads (--prior-load-sd)" if len(channels) == 1 else
              "the shared loads do not separate them here: more sensors along the zone, or "
              "--prior-load-sd")
    g = 0
    for ch in channels:
        for local, gf in enumerate(ch.groups):
            who = (f"group {local}" if len(channels) == 1 else f"channel {ch.name} group {local}")
            who += f" (axles {gf.axles[0]}-{gf.axles[-1]})"
            iL, iz = n_axles + g, n_axles + n_groups + g
            loads = [int(np.flatnonzero(order == a)[0]) for a in gf.axles]
            if gf.L_se_m > MAX_REL_SE_L * gf.L_m:
                out.append(f"{who}: L = {gf.L_m:.3f} m is poorly determined "
                           f"(standard error {100 * gf.L_se_m / gf.L_m:.1f} %)")
            if gf.z_void_se_m * 1e3 > MAX_SE_Z_VOID_MM:
                out.append(f"{who}: z_void = {gf.z_void_m * 1e3:.3f} mm is not identifiable "
                           f"from these windows (standard error {gf.z_void_se_m * 1e3:.3f} mm)")
            if abs(corr[iL, iz]) > MAX_ABS_CORRELATION:
                out.append(f"{who}: L and z_void are not separately identifiable "
                           f"(correlation {corr[iL, iz]:+.3f}); {remedy}")
            c_FL = np.max(np.abs(corr[loads, iL]))
            if c_FL > MAX_ABS_CORRELATION:
                out.append(f"{who}: the wheel loads and L are not separately identifiable "
                           f"(correlation up to {c_FL:.3f}); {remedy}")
            if on_bound(gf.L_m, lo, hi):
                out.append(f"{who}: L = {gf.L_m:.3f} m is at its bound {lo}..{hi} m")
            if on_bound(gf.z_void_m * 1e3, BOUNDS["z_void_mm"][1]):
                out.append(f"{who}: z_void is at its upper bound")
            g += 1
    loose = [a for a in axles if a.wheel_load_se_N > MAX_REL_SE_LOAD * max(a.wheel_load_N, 1.0)]
    if len(loose) > 3:      # one line for many, as the terminal shows them
        rel = [a.wheel_load_se_N / max(a.wheel_load_N, 1.0) for a in loose]
        out.append(f"{len(loose)} of {len(axles)} wheel loads are poorly determined "
                   f"(standard errors {100 * min(rel):.0f}-{100 * max(rel):.0f} %)")
    else:
        out += [f"axle {a.index}: wheel load {a.wheel_load_N * 1e-3:.1f} kN is poorly determined "
                f"(standard error {a.wheel_load_se_N * 1e-3:.1f} kN)" for a in loose]
    return _condense(out)


def _condense(warnings, most=4):
    """Group warnings that differ only in their group: more than ``most`` of the
    same kind become one line naming how many groups it concerns."""
    kinds = {}
    for w in warnings:
        key = re.sub(r"^(channel \S+ )?group \d+ \(axles [\d-]+\): ", "", w)
        key = re.sub(r"[-+]?\d+\.?\d*", "#", key)
        kinds.setdefault(key, []).append(w)
    out = []
    for key, same in kinds.items():
        if len(same) > most and key != same[0]:
            out.append(f"{len(same)} groups: {same[0]} (and alike)")
        else:
            out += same
    return out
