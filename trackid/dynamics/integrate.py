"""Implicit time integration of track and wheels: Newmark's average acceleration.

The semi-discrete track of Eq. (6), M u'' + C(S) u' + K(S) u = f(S) + N P, is
stepped with Newmark's average-acceleration rule (beta = 1/4, gamma = 1/2:
unconditionally stable, second order, no numerical damping). Each step solves

    A(S) u_{n+1} = r_n(S) + N_{n+1} P_{n+1},    A(S) = K(S) + (2/dt) C(S) + (4/dt^2) M,

where S is the contact state of the unilateral supports (Eq. 1: which voided
sleepers rest on the ballast) *at the end of the step*, N the B-spline coupling
of the wheels and P their contact forces.

How the work is organised:

* **Contact state within the step.** S is found by an active-set iteration: solve
  with the state of the previous step, re-read S from u_{n+1} (u > z_void), and
  repeat until S no longer changes. A state that would alternate (a support
  closing exactly at its gap, where Eq. 1 jumps by the dashpot force) is
  settled in favour of contact and counted in ``stats["settled_cycles"]``.
* **One factorisation per contact state.** A(S) is banded and symmetric positive
  definite; its Cholesky factor is computed once per state that occurs and kept
  in a cache (``stats["factorisations"]``), never once per step.
* **Wheels by a Schur complement.** The wheels move every step, so they are not
  put into A. With G = A^{-1} N (four columns of A^{-1} per wheel, cached per
  state and node) the step reduces to a small system for the contact forces:
  linear for rigid contact (Eq. 3), Newton iterations for Hertz contact.
* **Rigid contact as a moving mass.** A rigidly coupled wheel has no state of
  its own: its acceleration is that of the rail surface along its path,
  d^2/dt^2 [N(x(t))^T u(t)] - d^2 z_E/dt^2 = N^T u'' + 2 x' N'^T u' + (x'^2 N'' + x'' N')^T u - z_E'',
  written with the track's Newmark variables at the end of the step. (Giving
  the wheel its own Newmark variables and a position constraint, the
  index-3 form, is unstable for a moving contact point.)
* **Outputs** are interpolated between steps (cubic Hermite in time for
  displacements and velocities, linear for accelerations and forces), so the
  time step need not divide the sampling interval.
"""
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import lapack

from .beam import bspline_weights, linear_weights

_CHUNK = 2048


@dataclass(frozen=True)
class Response:
    """Time histories at the output times.

    Attributes
    ----------
    time : numpy.ndarray
        Output times [s].
    deflection, velocity, acceleration : numpy.ndarray, shape (n_out, n_sensors)
        Rail at the sensors [m], [m/s], [m/s^2], positive downward.
    foundation_force : numpy.ndarray, shape (n_out, n_sensors)
        Foundation reaction per unit length at the sensors [N/m], positive in compression.
    wheel_x, wheel_z, wheel_acceleration, contact_force : numpy.ndarray, shape (n_out, n_wheels)
        Wheel positions [m], vertical displacements [m] (positive downward),
        vertical accelerations [m/s^2] and contact forces [N] (compression
        positive); NaN while a wheel is outside the computed window.
    stats : dict
        Counts of steps, factorisations, active-set iterations and settled cycles.
    """

    time: np.ndarray
    deflection: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    foundation_force: np.ndarray
    wheel_x: np.ndarray
    wheel_z: np.ndarray
    wheel_acceleration: np.ndarray
    contact_force: np.ndarray
    stats: dict = field(default_factory=dict)


class _States:
    """Factorised Newmark matrices per contact state, built on first use."""

    def __init__(self, track, dt):
        self.track = track
        self.a0, self.a1, self.a2 = 4 / dt**2, 2 / dt, 4 / dt
        self.base = track.stiffness_band.copy()
        self.base[-1] += self.a1 * track.damping + self.a0 * track.mass
        if track.coupling_damping_band is not None:
            self.base += self.a1 * track.coupling_damping_band
        self.cache = {}
        self.factorisations = 0

    def get(self, closed):
        key = closed.tobytes()
        state = self.cache.get(key)
        if state is None:
            state = self.cache[key] = self._build(closed)
        return state

    def _build(self, closed):
        tr, a0, a1, a2 = self.track, self.a0, self.a1, self.a2
        ab = self.base.copy()
        c = tr.damping.copy()
        f_gap = np.zeros(tr.n_dof)
        d = tr.support_dof[closed]
        np.add.at(ab[-1], d, tr.support_stiffness[closed] + a1 * tr.support_damping[closed])
        np.add.at(c, d, tr.support_damping[closed])
        np.add.at(f_gap, d, tr.support_stiffness[closed] * tr.support_gap[closed])
        factor, info = lapack.dpbtrf(ab)
        if info != 0:
            raise np.linalg.LinAlgError(f"Newmark matrix not positive definite (dpbtrf info {info})")
        self.factorisations += 1
        m = tr.mass
        # r_n = M (a0 u + a2 v + a) + C(S) (a1 u + v) + K_gap z_void, one row per u, v, a
        coef = np.array([a0 * m + a1 * c, a2 * m + c, m])
        return _State(factor, coef, f_gap if d.size else None, tr.rail_dof)


class _State:
    __slots__ = ("factor", "coef", "f_gap", "rail_dof", "blocks")

    def __init__(self, factor, coef, f_gap, rail_dof):
        self.factor, self.coef, self.f_gap, self.rail_dof = factor, coef, f_gap, rail_dof
        self.blocks = {}

    def solve(self, rhs):
        return lapack.dpbtrs(self.factor, rhs)[0]

    def block(self, first):
        """A^{-1} columns of the four rail DOFs from node ``first``: (dofs, cols (n, 4), cols[dofs])."""
        b = self.blocks.get(first)
        if b is None:
            index = self.rail_dof[first:first + 4]
            e = np.zeros((self.coef.shape[1], 4), order="F")
            e[index, np.arange(4)] = 1.0
            cols = np.asfortranarray(self.solve(e))
            dofs = _as_slice(index)
            b = self.blocks[first] = (dofs, cols, cols[dofs])
        return b


def _as_slice(index):
    """A slice for consecutive indices (a view, cheaper to take every step), else the indices."""
    if np.all(np.diff(index) == 1):
        return slice(int(index[0]), int(index[-1]) + 1)
    return index


def _kinematics(track, wheels, times, irregularity, dt):
    """Coupling data of the wheels that are on the window at ``times``, flattened over (step, wheel).

    Returns the per-step bounds into the flat arrays and a dict of them: wheel
    index, first coupled node, B-spline weights ``n0`` and the rigid-contact
    weights ``c`` (acceleration of the rail surface along the path from
    u_{n+1}) and ``hw`` (its part from the Newmark history), the wheel load,
    mass, and z_E with its second time derivative along the path.
    """
    a0, a1, a2 = 4 / dt**2, 2 / dt, 4 / dt
    x = wheels.positions(times)
    lo, hi = track.coupling_range_m
    step, wheel = np.nonzero((x >= lo) & (x < hi))
    xw = x[step, wheel]
    xd = wheels.motion.speed(times)[step][:, None]
    acc = wheels.motion.acceleration_m_s2
    grid = {"x0": track.x_rail[0], "dx": track.dx}
    first, n0 = bspline_weights(xw, **grid)
    n1 = bspline_weights(xw, derivative=1, **grid)[1]
    n2 = bspline_weights(xw, derivative=2, **grid)[1]
    if irregularity is None:
        ze = ze_acc = np.zeros_like(xw)
    else:
        ze, ze1, ze2 = (irregularity(xw, nu) for nu in (0, 1, 2))
        ze_acc = ze2 * xd[:, 0] ** 2 + ze1 * acc
    # d^2/dt^2 N(x(t))^T u = N^T u'' + 2 x' N'^T u' + (x'^2 N'' + x'' N')^T u with
    # u'' = a0 u_{n+1} - (a0 u + a2 v + a) and u' = a1 u_{n+1} - (a1 u + v):
    c = a0 * n0 + 2 * a1 * xd * n1 + xd**2 * n2 + acc * n1
    hw = np.stack([a0 * n0 + 2 * a1 * xd * n1, a2 * n0 + 2 * xd * n1, n0], axis=1)
    bounds = np.searchsorted(step, np.arange(times.size + 1)).tolist()
    kin = {"wheel": wheel.tolist(), "first": first.tolist(), "n0": n0, "c": c, "hw": hw,
           "load": (wheels.static_load_N[wheel] * track.load_factor(xw)).tolist(),
           "mass": wheels.unsprung_mass_kg[wheel].tolist(), "ze": ze.tolist(),
           "ze_acc": ze_acc.tolist()}
    return bounds, kin


def newmark(track, wheels, *, dt, n_steps, output_times, sensor_x_m, irregularity=None,
            max_iterations=50, newton_tol_N=1e-6):
    """Step a discretised track and its wheels from rest through ``n_steps`` steps.

    Parameters
    ----------
    track : trackid.dynamics.track.DiscreteTrack
        The track over the computational window, at rest at t = 0.
    wheels : trackid.dynamics.vehicle.Wheels
        Wheels and their motion (t = 0 is the start of integration).
    dt : float
        Time step [s].
    n_steps : int
        Number of steps.
    output_times : array_like
        Increasing times within [0, n_steps dt] at which to record [s].
    sensor_x_m : array_like
        Rail positions of the virtual sensors, inside the window [m].
    irregularity : callable, optional
        z_E(x, nu=0) [m] and its x-derivatives (a
        :class:`~trackid.dynamics.irregularity.Profile`); None for a perfect rail.
    max_iterations : int
        Limit of active-set (and Newton) iterations per step.
    newton_tol_N : float
        Convergence tolerance on Hertz contact forces [N].

    Returns
    -------
    Response
    """
    tr = track
    n = tr.n_dof
    states = _States(tr, dt)
    a0, a1, a2 = states.a0, states.a1, states.a2
    hertz = wheels.contact

    n_sup = tr.support_dof.size
    pads = tr.coupling_damping_band is not None
    sup_dof, sup_gap = tr.support_dof, tr.support_gap
    closed = np.zeros(n_sup, bool)
    state = states.get(closed)

    rec = _Recorder(tr, wheels, irregularity, output_times, sensor_x_m, dt)
    out_t = rec.time

    # Double-buffered track state, rows [u_{n+1} (filled in the step), u, v, a],
    # so that the Newmark update of v and a is one (2 x 4) @ (4 x n) product.
    X, X_next = np.zeros((4, n)), np.zeros((4, n))
    update = np.array([[a1, -a1, -1.0, 0.0], [a0, -a0, -a2, -1.0]])
    ones = np.ones(3)
    dpbtrs = lapack.dpbtrs
    wheel_state = {}  # Hertz wheels: (z, z', z'', P)
    iterations = settled = 0
    k_out = 0
    out_list = out_t.tolist() + [np.inf]
    next_out = out_list[0]
    t_eps = 1e-9 * dt

    for c0 in range(0, n_steps, _CHUNK):
        c1 = min(c0 + _CHUNK, n_steps)
        times = dt * np.arange(c0 + 1, c1 + 1)
        bounds, kin = _kinematics(tr, wheels, times, irregularity, dt)
        for i, t1 in enumerate(times.tolist()):
            b0, b1 = bounds[i], bounds[i + 1]
            S = X[1:]
            # the pads' dashpots, C_p (a1 u + v): the same in every contact state
            coupled = tr.coupling_damping_force(a1 * S[0] + S[1]) if pads else None
            if hertz is not None and b1 > b0:
                ids = kin["wheel"][b0:b1]
                prev = np.array([wheel_state.get(j) or _entering(j, t1 - dt, wheels, irregularity)
                                 for j in ids]).T
            history, final = [], False
            while True:
                iterations += 1
                rhs = ones @ (state.coef * S)
                if pads:
                    rhs += coupled
                if state.f_gap is not None:
                    rhs += state.f_gap
                y = dpbtrs(state.factor, rhs)[0]
                if b1 == b0:
                    u1 = y
                elif hertz is None:
                    u1 = _rigid_contact(state, y, S, kin, b0, b1)
                else:
                    u1, new_w = _hertz_contact(state, y, kin, b0, b1, prev, hertz, dt,
                                               max_iterations, newton_tol_N)
                if not n_sup or final:
                    break
                new = u1[sup_dof] > sup_gap
                if np.array_equal(new, closed):
                    break
                if len(history) >= max_iterations or any(np.array_equal(new, h) for h in history):
                    # alternating states: a support sits at its gap, where the
                    # dashpot force of Eq. (1) jumps; let it touch and accept
                    new = closed | new
                    final = True
                    settled += 1
                history.append(closed)
                closed = new
                state = states.get(closed)
            # Newmark update of the track
            X[0] = u1
            X_next[1] = u1
            np.matmul(update, X, out=X_next[2:])
            # outputs between t1 - dt and t1
            while t1 + t_eps >= next_out:
                rec.sample(k_out, S, X_next[1:], 1.0 - (t1 - next_out) / dt, closed,
                           (ids, prev, new_w) if hertz is not None and b1 > b0 else None)
                k_out += 1
                next_out = out_list[k_out]
            if hertz is not None:
                wheel_state = dict(zip(ids, new_w.T.tolist())) if b1 > b0 else {}
            X, X_next = X_next, X

    stats = {"steps": n_steps, "factorisations": states.factorisations,
             "contact_states": len(states.cache), "active_set_iterations": iterations,
             "settled_cycles": settled}
    return rec.response(stats)


class _Recorder:
    """Samples the sensors and wheels at the output times, interpolating within a step.

    While stepping it only copies the track state at the DOFs it needs (the two
    ends of the step and the interpolation fraction); the interpolation and
    everything derived from it is done for all samples at once at the end.
    Rigidly coupled wheels have no state of their own: their displacement,
    acceleration and contact force are evaluated from the rail at the output time.
    """

    def __init__(self, track, wheels, irregularity, output_times, sensor_x_m, dt):
        tr = self.track = track
        self.wheels, self.time, self.dt = wheels, np.asarray(output_times, float), dt
        n_out, nw = self.time.size, wheels.n_wheels
        sx = np.asarray(sensor_x_m, float)
        lo, hi = tr.x_rail[0], tr.x_rail[-1]
        if np.any((sx < lo) | (sx > hi)):
            raise ValueError(f"sensors {sx.tolist()} m must lie within the window {lo:.2f}..{hi:.2f} m")
        node, self.s_w = linear_weights(sx, x0=tr.x_rail[0], dx=tr.dx, n_nodes=tr.x_rail.size)
        self.s_node = node[:, None] + np.arange(2)
        # DOFs sampled for the sensors: rail deflection, and foundation reaction
        self.s_dof = np.concatenate([tr.rail_dof[self.s_node].ravel(),
                                     tr.reaction_dof[self.s_node].ravel()])
        self.s_has_support = bool(tr.support_contact(np.ones(tr.support_dof.size, bool), self.s_node).any())
        self.frac = np.zeros(n_out)
        self.ends = np.zeros((2, 3, n_out, self.s_dof.size))
        self.contact = np.zeros((n_out,) + self.s_node.shape, bool)
        x = wheels.positions(self.time)
        c_lo, c_hi = tr.coupling_range_m
        on = (x >= c_lo) & (x < c_hi)
        self.wheel_out = {"x": np.where(on, x, np.nan),
                          **{k: np.full((n_out, nw), np.nan) for k in ("z", "zdd", "p")}}
        self.rigid = wheels.contact is None
        if self.rigid:
            k, j = np.nonzero(on)
            self.pairs = (k, j)
            self.bounds = np.searchsorted(k, np.arange(n_out + 1)).tolist()
            xw = x[k, j]
            xd, xdd = wheels.motion.speed(self.time)[k][:, None], wheels.motion.acceleration_m_s2
            grid = {"x0": tr.x_rail[0], "dx": tr.dx}
            first, self.n0 = bspline_weights(xw, **grid)
            n1 = bspline_weights(xw, derivative=1, **grid)[1]
            self.n_v = 2 * xd * n1
            self.n_u = xd**2 * bspline_weights(xw, derivative=2, **grid)[1] + xdd * n1
            self.dofs = tr.rail_dof[first[:, None] + np.arange(4)]
            if irregularity is None:
                self.ze = self.ze_acc = 0.0
            else:
                self.ze = irregularity(xw)
                self.ze_acc = irregularity(xw, 2) * xd[:, 0] ** 2 + irregularity(xw, 1) * xdd
            self.load = wheels.static_load_N[j] * tr.load_factor(xw)
            self.rail_ends = np.zeros((2, 3, k.size, 4))

    def sample(self, k, S0, S1, s, closed, own_state=None):
        """Keep what output ``k`` needs: states S0, S1 ([u; v; a] rows) at the ends of its step.

        ``own_state`` is (wheel ids, state before, state after) of wheels with
        a state of their own (Hertz contact).
        """
        self.frac[k] = s
        d = self.s_dof
        if self.rigid:
            r0, r1 = self.bounds[k], self.bounds[k + 1]
            if r1 > r0:
                d = np.concatenate([d, self.dofs[r0:r1].ravel()])
        e0, e1 = S0[:, d], S1[:, d]
        ns = self.s_dof.size
        self.ends[0, :, k], self.ends[1, :, k] = e0[:, :ns], e1[:, :ns]
        if self.s_has_support:
            self.contact[k] = self.track.support_contact(closed, self.s_node)
        if self.rigid and r1 > r0:
            shape = (3, r1 - r0, 4)
            self.rail_ends[0, :, r0:r1] = e0[:, ns:].reshape(shape)
            self.rail_ends[1, :, r0:r1] = e1[:, ns:].reshape(shape)
        elif own_state is not None:
            ids, prev, new = own_state
            self.wheel_out["z"][k, ids] = _hermite(prev[0], prev[1], new[0], new[1], s, self.dt)[0]
            self.wheel_out["zdd"][k, ids] = (1 - s) * prev[2] + s * new[2]
            self.wheel_out["p"][k, ids] = (1 - s) * prev[3] + s * new[3]

    @staticmethod
    def _interpolate(ends, s, dt):
        (u0, v0, a0), (u1, v1, a1) = ends
        u, v = _hermite(u0, v0, u1, v1, s, dt)
        return u, v, (1 - s) * a0 + s * a1

    def response(self, stats):
        tr, w, ns = self.track, self.s_w, self.s_w.size
        u, v, a = self._interpolate(self.ends, self.frac[:, None], self.dt)
        shape = (-1,) + w.shape
        q = tr.foundation_force(u[:, ns:].reshape(shape), v[:, ns:].reshape(shape),
                                self.contact, self.s_node)
        track = [(x[:, :ns].reshape(shape) * w).sum(-1) for x in (u, v, a)]
        wo = self.wheel_out
        if self.rigid:
            s = self.frac[self.pairs[0]][:, None]
            ru, rv, ra = self._interpolate(self.rail_ends, s, self.dt)
            z_acc = (self.n0 * ra + self.n_v * rv + self.n_u * ru).sum(1) - self.ze_acc
            wo["z"][self.pairs] = (self.n0 * ru).sum(1) - self.ze
            wo["zdd"][self.pairs] = z_acc
            wo["p"][self.pairs] = self.load - self.wheels.unsprung_mass_kg[self.pairs[1]] * z_acc
        return Response(self.time, *track, (q * w).sum(-1), wo["x"], wo["z"], wo["zdd"], wo["p"],
                        stats)


def _entering(j, t, wheels, irregularity):
    """State (z, z', z'', P) of wheel ``j`` at time ``t``, unloaded on the still rail at the window's end.

    It follows the profile exactly (z = -z_E and its time derivatives along
    the path), so that it starts without a kick: average acceleration would
    carry such an error on undamped.
    """
    x = float(wheels.motion.position(t)) + wheels.offset_m[j]
    v, acc = float(wheels.motion.speed(t)), wheels.motion.acceleration_m_s2
    if irregularity is None:
        return [0.0, 0.0, 0.0, 0.0]
    ze, ze1, ze2 = (float(irregularity(x, nu)) for nu in (0, 1, 2))
    return [-ze, -ze1 * v, -(ze2 * v * v + ze1 * acc), 0.0]


def _rigid_contact(state, y, S, kin, b0, b1):
    """Track displacements after a step with rigidly coupled wheels (Eq. 3), by the Schur complement.

    A wheel's acceleration is c^T u_{n+1} - h (see :func:`_kinematics`: c from
    u_{n+1}, h from the Newmark history and z_E''), the track solution is
    u = y + G P with G = A^{-1} N, and P = F - m (c^T u - h): a linear system
    of the size of the number of wheels on the window.
    """
    if b1 - b0 == 1:
        # one wheel on the window, the common case: scalars, no small dense solve
        first = kin["first"][b0]
        d, cols, _ = state.blocks.get(first) or state.block(first)
        c, m = kin["c"][b0], kin["mass"][b0]
        g = np.dot(cols, kin["n0"][b0])  # A^{-1} N
        h = float(np.vdot(kin["hw"][b0], S[:, d])) + kin["ze_acc"][b0]
        p = (kin["load"][b0] - m * (float(np.dot(c, y[d])) - h)) / (1.0 + m * float(np.dot(c, g[d])))
        g *= p
        g += y
        return g
    blocks = [state.block(f) for f in kin["first"][b0:b1]]
    n0, c, hw = kin["n0"][b0:b1], kin["c"][b0:b1], kin["hw"][b0:b1]
    m = np.asarray(kin["mass"][b0:b1])
    h = np.array([(hw_k * S[:, d]).sum() for hw_k, (d, _, _) in zip(hw, blocks)]) + kin["ze_acc"][b0:b1]
    cy = np.array([ck @ y[d] for ck, (d, _, _) in zip(c, blocks)])
    nk = len(blocks)
    coupling = np.array([[c[k] @ (blocks[l][1][blocks[k][0]] @ n0[l]) for l in range(nk)]
                         for k in range(nk)])
    p = np.linalg.solve(np.eye(nk) + m[:, None] * coupling, np.asarray(kin["load"][b0:b1]) - m * (cy - h))
    u = y
    for (_, cols, _), w, pk in zip(blocks, n0, p):
        u = u + cols @ (pk * w)
    return u


def _hertz_contact(state, y, kin, b0, b1, prev, hertz, dt, max_iterations, tol):
    """Track and wheels after a step with Hertz contact (seeds/004 Eq. 4.51), Newton in P.

    Each wheel is a Newmark DOF of its own: with predictor z~ it satisfies
    m a0 (z - z~) = F - P, the rail under it is N^T u = N^T y + (N^T G) P, and
    P = C_H (z - N^T u + z_E)^{3/2}.

    Returns
    -------
    u : numpy.ndarray
    wheel : numpy.ndarray, shape (4, n_wheels)
        z, z', z'' and P of the wheels.
    """
    a0 = 4 / dt**2
    blocks = [state.block(f) for f in kin["first"][b0:b1]]
    n0, nk = kin["n0"][b0:b1], len(blocks)
    b = np.array([w @ y[d] for w, (d, _, _) in zip(n0, blocks)])
    s = np.array([[n0[k] @ (blocks[l][1][blocks[k][0]] @ n0[l]) for l in range(nk)]
                  for k in range(nk)])
    z0, zd0, zdd0, p = prev
    zt = z0 + dt * zd0 + 0.25 * dt * dt * zdd0
    ma0 = np.asarray(kin["mass"][b0:b1]) * a0
    load, ze = np.asarray(kin["load"][b0:b1]), np.asarray(kin["ze"][b0:b1])
    for _ in range(max_iterations):
        f, slope = hertz.force(zt + (load - p) / ma0 - b - s @ p + ze)
        step = np.linalg.solve(np.eye(nk) + slope[:, None] * (np.diag(1 / ma0) + s), p - f)
        p = p - step
        if np.max(np.abs(step)) < tol:
            break
    else:
        raise RuntimeError(f"Hertz contact did not converge in {max_iterations} iterations")
    u = y
    for (_, cols, _), w, pk in zip(blocks, n0, p):
        u = u + cols @ (pk * w)
    z = zt + (load - p) / ma0
    zdd = a0 * (z - zt)
    return u, np.array([z, zd0 + 0.5 * dt * (zdd0 + zdd), zdd, p])


def _hermite(u0, v0, u1, v1, s, dt):
    """Cubic Hermite interpolation in time at fraction ``s`` of the step: value and rate."""
    s2, s3 = s * s, s * s * s
    u = ((2 * s3 - 3 * s2 + 1) * u0 + (s3 - 2 * s2 + s) * dt * v0
         + (3 * s2 - 2 * s3) * u1 + (s3 - s2) * dt * v1)
    v = ((6 * s2 - 6 * s) * (u0 - u1) / dt + (3 * s2 - 4 * s + 1) * v0 + (3 * s2 - 2 * s) * v1)
    return u, v


def static_deflection(track, *, load_x_m, loads_N, max_iterations=100):
    """Static deflection of the rail under point loads, with the supports' contact resolved.

    Solves K(S) u = N F + K_S z_void for the contact state S of the unilateral
    supports by the same active-set rule as the dynamic steps (closed where
    u > z_void); without voids this is the discrete counterpart of the elastic
    line of Eq. (7)-(9).

    Parameters
    ----------
    track : trackid.dynamics.track.DiscreteTrack
    load_x_m : array_like
        Load positions [m], inside the window.
    loads_N : array_like
        Loads [N], positive downward.
    max_iterations : int

    Returns
    -------
    numpy.ndarray
        Rail deflection at ``track.x_rail`` [m], positive downward.
    """
    first, w = bspline_weights(np.atleast_1d(load_x_m), x0=track.x_rail[0], dx=track.dx)
    f = np.zeros(track.n_dof)
    dofs = track.rail_dof[first[:, None] + np.arange(4)]
    np.add.at(f, dofs, w * np.atleast_1d(np.asarray(loads_N, float))[:, None])
    # start in contact everywhere: a tensionless track is singular when all open
    closed = np.ones(track.support_dof.size, bool)
    for _ in range(max_iterations):
        ab = track.stiffness_band.copy()
        d = track.support_dof[closed]
        np.add.at(ab[-1], d, track.support_stiffness[closed])
        rhs = f.copy()
        np.add.at(rhs, d, track.support_stiffness[closed] * track.support_gap[closed])
        factor, info = lapack.dpbtrf(ab)
        if info != 0:
            raise np.linalg.LinAlgError("the track is not supported: stiffness matrix singular")
        u = lapack.dpbtrs(factor, rhs)[0]
        new = u[track.support_dof] > track.support_gap
        if np.array_equal(new, closed):
            return u[track.rail_dof]
        closed = new
    raise RuntimeError(f"static contact state not found in {max_iterations} iterations")
