"""Elastic lines of the passing wheel loads: the columns every model is built of.

Each function returns the deflection under the sensor per unit wheel load
[mm/kN] at the sensor-to-axle distances ``rel_m`` (samples x axles): the
static line of Eq. (10) (seeds/000), the steady state of a moving load on a
damped Winkler beam (Fryba), the Boussinesq settlement of the reference
beam's foot, the bilinear support of Eq. (1) over a void or a stiffening
zone, and the ringing of the rail about each passing wheel.

References
----------
.. [1] seeds/000, Eq. (1), (7)-(10).
.. [2] Fryba, L. (1999). Vibration of Solids and Structures under Moving Loads, ch. 6.
.. [3] Johnson, K. L. (1985). Contact Mechanics, Eq. (3.19) (Boussinesq).
"""
from typing import NamedTuple

import numpy as np

from .. import elastic
from ..dynamics import decay_length, steady_state_deflection
from ..params import TRACK_PARAMETERS

#: Track mass per length assumed by the damped line [kg/m] (Table 1 of seeds/000).
MASS_PER_LENGTH = TRACK_PARAMETERS["paper-table1"]["mass_per_length"]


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
        It also keeps the inverses of the last support matrix solved
        (:func:`_known_inverses`).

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

    known = _known_inverses(states, gvv, below, above)

    def settle(over):
        # the active set from ``over``: the states it settles at and their
        # inverse, or the states of its last pass and None
        for _ in range(max_iterations):
            inverse = _support_inverse(gvv, over, below, above, known)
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
        inverse = _support_inverse(gvv, over, below, above, known)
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


def _known_inverses(states, gvv, below, above):
    """The inverses by set of contact states kept in ``states`` for the
    support ``gvv``, ``below``, ``above`` (:func:`_support_inverse`); a new
    empty dict, kept instead, where the support is another or ``states`` None.

    Every pass of the active set and every evaluation of a fit that leaves
    L and the zone as they were (the void's depth, the loads' second pass)
    meets mostly sets of states met before.
    """
    if states is None:
        return {}
    kept = states.get("inverses")
    if kept is None or kept[1:3] != (below, above) or not np.array_equal(kept[0], gvv):
        kept = states["inverses"] = (gvv.copy(), below, above, {})
    return kept[3]


def _support_inverse(gvv, over, below, above, known=None):
    """(I + G beta)^-1 of every distinct set of contact states ``over`` (n, nv),
    which of them each sample has, and the first sample of each
    (:class:`SupportInverse`).

    The matrix depends on the sample only through its contact states, and
    few samples differ in them (a wheel closes the gap over a handful of
    points at a time): one inverse per distinct set, those not in ``known``
    (state bytes -> inverse, updated) in one call.
    """
    # rows of states as bytes (np.unique along an axis of booleans is 100 times slower)
    packed = np.ascontiguousarray(np.packbits(over, axis=1))
    _, first, which = np.unique(packed.view(np.dtype((np.void, packed.shape[1])))[:, 0],
                                return_index=True, return_inverse=True)
    known = {} if known is None else known
    keys = [row.tobytes() for row in packed[first]]
    new = [i for i, key in enumerate(keys) if key not in known]
    if new:
        beta = np.where(over[first[new]], above, below)                # (new, nv)
        solved = np.linalg.inv(np.eye(gvv.shape[0])[None] + gvv[None] * beta[:, None, :])
        if len(new) == len(keys):
            known.update(zip(keys, solved))
            return SupportInverse(solved, which, first)
        known.update(zip((keys[i] for i in new), solved))
    return SupportInverse(np.stack([known[key] for key in keys]), which, first)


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


def passage_ringing_columns(ctx, th):
    """:func:`ringing_columns` at the samples of ``ctx`` for the passage and ringing of ``th``."""
    return ringing_columns(ctx.t_s - ctx.t_ref_s - th["shift_s"], ctx.offsets_m / th["speed_m_s"],
                           th["frequency_hz"], th["decay_s"])
