"""Track models beside the one-beam model: discrete supports and a stiffening foundation.

:class:`DiscreteSupportTrack` is the two-layer track of papers 001, 003 and
004: the rail (Euler-Bernoulli, on the finite-difference grid of
:mod:`~trackid.dynamics.beam`) rests on rail pads at sleeper spacing a; each
rail seat carries half a sleeper (a lumped mass) on a ballast spring and
dashpot. A voided sleeper hangs from the rail: its ballast is a unilateral
support of Eq. (1) with that sleeper's gap. Optionally the ballast stiffens
with its compression (a second spring that engages at ``stiffening_depth_m``),
a bilinear form of the stiffening laws of granular layers. Rail nodes and
sleeper DOFs are interleaved by position, so the stiffness stays banded, and
the model discretises into the :class:`~trackid.dynamics.track.DiscreteTrack`
that the integrator, wheels and sensors already use.

Rail pads are a spring and a dashpot between rail and sleeper; the pads'
dashpots are the discretised track's ``coupling_damping_band`` (off the
diagonal, like the pads' springs in the stiffness), the ballast dashpots act
to ground.

:class:`StiffeningFoundationTrack` is the one-beam model with the same
stiffening law on its continuous foundation, along the whole rail or over a
zone.

References
----------
.. [1] He & Yang, seeds/001: discretely supported rail, voided sleepers.
.. [2] Zakeri & Xia, seeds/003, Table 1: track parameters.
.. [3] Daoud, Xie & Liu, seeds/004: lumped ballast model.
"""
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from . import beam
from .foundation import BilinearFoundation, absorbing_damping
from .track import ABSORBER_CRITICAL_MULTIPLE, DiscreteTrack, OneBeamTrack

#: Half-bandwidth of the interleaved rail/sleeper stiffness: a sleeper DOF may
#: sit between rail nodes two apart.
BANDWIDTH = 3

#: A discretely supported track after seeds/003 Table 1 (per rail seat; the
#: sleeper mass is half a concrete sleeper) with the ballast stiffness of a
#: track of about 150 kN/mm.
DISCRETE_TRACK_PARAMETERS = {
    "ei": 6.4e6,                        # UIC60 [N m^2]
    "rail_mass_per_length": 60.0,       # [kg/m]
    "sleeper_spacing": 0.6,             # a [m]
    "pad_stiffness": 200e6,             # [N/m]
    "sleeper_mass": 150.0,              # half sleeper [kg]
    "ballast_stiffness": 100e6,         # [N/m] per rail seat
    "ballast_damping": 60e3,            # [N s/m] per rail seat
}


@dataclass(frozen=True)
class DiscreteSupportTrack:
    """Rail on pads, sleeper masses and ballast with a gap per sleeper (seeds/001, 003, 004).

    Parameters
    ----------
    ei : float
        Rail bending stiffness [N m^2].
    rail_mass_per_length : float
        Rail mass [kg/m].
    sleeper_spacing : float
        a [m]; sleepers at ``sleeper_x0_m + j a``.
    pad_stiffness : float
        Rail pad stiffness per rail seat [N/m].
    pad_damping : float
        Rail pad dashpot per rail seat [N s/m], between rail and sleeper
        (seeds/002: 43 and 93 kN s/m for a soft and a stiff pad; seeds/003
        Table 1: 248 kN s/m).
    sleeper_mass : float
        Sleeper mass per rail seat [kg] (half a sleeper).
    ballast_stiffness, ballast_damping : float
        Ballast spring [N/m] and dashpot [N s/m] per rail seat.
    sleeper_gap : callable, optional
        Gap under the sleeper at x [m] (e.g. a :class:`~trackid.dynamics.VoidZone`).
    stiffening_stiffness, stiffening_depth_m : float
        Extra ballast spring [N/m] that engages once the sleeper has
        compressed the ballast by ``stiffening_depth_m`` [m] (0: linear ballast).
    sleeper_x0_m : float
        Position of one sleeper [m].
    """

    ei: float
    rail_mass_per_length: float
    sleeper_spacing: float
    pad_stiffness: float
    sleeper_mass: float
    ballast_stiffness: float
    ballast_damping: float
    sleeper_gap: Callable | None = None
    stiffening_stiffness: float = 0.0
    stiffening_depth_m: float = 0.0
    sleeper_x0_m: float = 0.0
    pad_damping: float = 0.0

    @classmethod
    def from_parameters(cls, params, **kwargs):
        """The track of a parameter dict such as ``DISCRETE_TRACK_PARAMETERS``."""
        return cls(**{**params, **kwargs})

    @property
    def support_modulus(self):
        """Equivalent foundation modulus k = (pad and ballast in series) / a [N/m^2]."""
        kp, kb = self.pad_stiffness, self.ballast_stiffness
        return kp * kb / (kp + kb) / self.sleeper_spacing

    def characteristic_length_m(self, x=0.0):
        """L of the equivalent continuous foundation, Eq. (8) [m]."""
        return float((4 * self.ei / self.support_modulus) ** 0.25)

    @property
    def extent_m(self):
        return getattr(self.sleeper_gap, "extent_m", None)

    @property
    def support_damping(self):
        """Equivalent foundation damping = (pad and ballast dashpots in series) / a [N s/m^2],
        to first order in frequency (:func:`series_damping`)."""
        return series_damping(self.pad_stiffness, self.pad_damping, self.ballast_stiffness,
                              self.ballast_damping) / self.sleeper_spacing

    def equivalent_one_beam(self):
        """The one-beam track with the supports smeared along the rail (the limit a -> 0).

        Rail plus sleeper mass per metre on a foundation of ``support_modulus``
        and ``support_damping``: the same track per metre without its
        discreteness. The damping is the series pair's to first order in
        frequency, as a passage's low frequencies see it (the pads' dashpot in
        series with the ballast spring is no viscous foundation of Eq. (2) at
        the sleepers' bounce).
        """
        a = self.sleeper_spacing
        return OneBeamTrack(self.ei, self.rail_mass_per_length + self.sleeper_mass / a,
                            BilinearFoundation(self.support_modulus, self.support_damping))

    def at_spacing(self, spacing_m):
        """The same track per metre (stiffness, damping and sleeper mass) on
        sleepers ``spacing_m`` [m] apart (> 0; :meth:`equivalent_one_beam` is
        the limit at 0)."""
        if not spacing_m > 0:
            raise ValueError(f"sleeper spacing must be positive, got {spacing_m!r} m")
        r = spacing_m / self.sleeper_spacing
        return replace(self, sleeper_spacing=spacing_m, pad_stiffness=self.pad_stiffness * r,
                       pad_damping=self.pad_damping * r, sleeper_mass=self.sleeper_mass * r,
                       ballast_stiffness=self.ballast_stiffness * r,
                       ballast_damping=self.ballast_damping * r,
                       stiffening_stiffness=self.stiffening_stiffness * r)

    def discretise(self, *, core_m, dx_m, absorbing_length_m, x_align_m=None):
        """The track over ``core_m`` plus absorbing layers (see :class:`DiscreteTrack`).

        The rail node spacing is ``dx_m`` rounded so that a sleeper falls on a
        node every ``a / dx`` nodes; each sleeper DOF follows its rail node.
        """
        a = self.sleeper_spacing
        per = max(2, int(round(a / dx_m)))
        dx = a / per
        lo, hi = map(float, core_m)
        x0 = self.sleeper_x0_m if x_align_m is None else float(x_align_m)
        i0 = np.floor((lo - absorbing_length_m - x0) / dx)
        i1 = np.ceil((hi + absorbing_length_m - x0) / dx)
        x = x0 + dx * np.arange(i0, i1 + 1)
        n = x.size
        phase = np.rint((x - self.sleeper_x0_m) / dx).astype(int) % per
        seat = np.flatnonzero(phase == 0)[1:-1]          # sleepers under interior nodes
        xs = x[seat]
        # DOF numbering: rail node r, then its sleeper if it has one
        has = np.zeros(n, int)
        has[seat] = 1
        rail_dof = np.arange(n) + np.concatenate([[0], np.cumsum(has)[:-1]])
        sleeper_dof = rail_dof[seat] + 1
        n_dof = n + seat.size
        h = beam.tributary_lengths(n, dx)
        K = np.zeros((BANDWIDTH + 1, n_dof))
        rail_band = beam.bending_stiffness_band(n, dx, self.ei)
        for d in range(beam.BANDWIDTH + 1):
            j = np.arange(d, n)
            i = j - d
            rows = BANDWIDTH + rail_dof[i] - rail_dof[j]
            K[rows, rail_dof[j]] += rail_band[beam.BANDWIDTH - d, j]
        kp = self.pad_stiffness
        K[BANDWIDTH, rail_dof[seat]] += kp
        K[BANDWIDTH, sleeper_dof] += kp
        K[BANDWIDTH - 1, sleeper_dof] += -kp                 # rail node just above its sleeper
        pads = None
        if self.pad_damping:
            pads = np.zeros_like(K)
            pads[BANDWIDTH, rail_dof[seat]] = pads[BANDWIDTH, sleeper_dof] = self.pad_damping
            pads[BANDWIDTH - 1, sleeper_dof] = -self.pad_damping
        gap = np.zeros(seat.size) if self.sleeper_gap is None else np.asarray(self.sleeper_gap(xs), float)
        if np.any((gap > 0) & ((xs < lo) | (xs > hi))):
            raise ValueError(f"voided sleepers must lie inside the core {core_m} m of the window")
        voided = gap > 0
        stiffening = (self.stiffening_stiffness > 0) & ~voided
        k_ground = np.zeros(n_dof)
        c_ground = np.zeros(n_dof)
        k_ground[sleeper_dof[~voided]] = self.ballast_stiffness
        c_ground[sleeper_dof[~voided]] = self.ballast_damping
        K[BANDWIDTH] += k_ground
        mass = np.zeros(n_dof)
        mass[rail_dof] = self.rail_mass_per_length * h
        mass[sleeper_dof] = self.sleeper_mass
        k_eq = self.support_modulus
        m_eq = self.rail_mass_per_length + self.sleeper_mass / a
        peak = ABSORBER_CRITICAL_MULTIPLE * 2 * np.sqrt(k_eq * m_eq)
        c_abs = np.zeros(n_dof)
        c_abs[rail_dof] = absorbing_damping(x, core_start_m=lo, core_end_m=hi,
                                            length_m=absorbing_length_m, peak=peak) * h
        support_dof = np.concatenate([sleeper_dof[voided], sleeper_dof[stiffening]])
        order = np.argsort(support_dof)
        s_k = np.concatenate([np.full(voided.sum(), self.ballast_stiffness),
                              np.full(stiffening.sum(), self.stiffening_stiffness)])
        s_c = np.concatenate([np.full(voided.sum(), self.ballast_damping), np.zeros(stiffening.sum())])
        s_gap = np.concatenate([gap[voided], np.full(stiffening.sum(), self.stiffening_depth_m)])
        # each rail node reports the reaction of its nearest sleeper, carrying a of track
        nearest = np.argmin(np.abs(x[:, None] - xs[None, :]), axis=1)
        return DiscreteTrack(
            x_rail=x, dx=float(dx), rail_dof=rail_dof, mass=mass, damping=c_ground + c_abs,
            stiffness_band=K, ground_stiffness=k_ground, ground_damping=c_ground,
            support_dof=support_dof[order], support_stiffness=s_k[order],
            support_damping=s_c[order], support_gap=s_gap[order],
            reaction_dof=sleeper_dof[nearest], reaction_length=np.full(n, a), core_m=(lo, hi),
            coupling_damping_band=pads)


def series_damping(pad_stiffness, pad_damping, ballast_stiffness, ballast_damping):
    """Damping of a damped pad in series with damped ballast, at low frequency [N s/m].

    1/Z = 1/(k_p + i w c_p) + 1/(k_b + i w c_b) is, to first order in w,
    k + i w c with k = k_p k_b / (k_p + k_b) and
    c = (c_p k_b^2 + c_b k_p^2) / (k_p + k_b)^2: each dashpot counts by the
    square of the other spring's share of the pair (the sleeper's inertia
    neglected: its bounce on the ballast, about 100 Hz, lies far above a
    passage's frequencies).

    Parameters
    ----------
    pad_stiffness, pad_damping, ballast_stiffness, ballast_damping : float
        Per rail seat [N/m], [N s/m].
    """
    kp, kb = pad_stiffness, ballast_stiffness
    return (pad_damping * kb ** 2 + ballast_damping * kp ** 2) / (kp + kb) ** 2


def sleeper_forces_static(track, discrete, *, load_x_m, loads_N):
    """Static ballast force under each sleeper [N] and the sleepers' positions [m].

    In statics a sleeper is in equilibrium between pad and ballast, so with the
    rail deflection u_r above it the force is k_p k_b / (k_p + k_b) (u_r - gap)
    while the sleeper rests on the ballast, and 0 while it hangs from the rail.

    Parameters
    ----------
    track : DiscreteSupportTrack
    discrete : trackid.dynamics.track.DiscreteTrack
        ``track`` discretised (without stiffening).
    load_x_m, loads_N : array_like
        Load positions [m] and loads [N].
    """
    from .integrate import static_deflection

    u = static_deflection(discrete, load_x_m=load_x_m, loads_N=loads_N)
    seat = np.flatnonzero(np.isin(discrete.rail_dof + 1, discrete.reaction_dof))
    xs = discrete.x_rail[seat]
    gap = np.zeros(xs.size) if track.sleeper_gap is None else np.asarray(track.sleeper_gap(xs), float)
    kp, kb = track.pad_stiffness, track.ballast_stiffness
    return xs, kp * kb / (kp + kb) * np.maximum(u[seat] - gap, 0.0)


@dataclass(frozen=True)
class StiffeningFoundationTrack:
    """The one-beam track whose foundation stiffens with compression.

    Beyond ``depth_m`` of deflection a second foundation modulus
    ``extra_modulus`` engages (a bilinear stiffening law), over ``zone_m``
    or along the whole modelled rail.

    Parameters
    ----------
    base : OneBeamTrack
    extra_modulus : float
        Added foundation modulus [N/m^2].
    depth_m : float
        Deflection at which it engages [m].
    zone_m : tuple of float, optional
        (start, end) of the stiffening foundation [m]; None (default): the
        whole rail. At a zone's ends the support's stiffness jumps, and a
        wheel crossing them at 40 m/s sets the rail ringing (a transition,
        not the stiffening).
    """

    base: OneBeamTrack
    extra_modulus: float
    depth_m: float
    zone_m: tuple = None

    def characteristic_length_m(self, x=0.0):
        return self.base.characteristic_length_m(x)

    @property
    def extent_m(self):
        return self.zone_m

    def discretise(self, **kwargs):
        d = self.base.discretise(**kwargs)
        if d.support_dof.size:
            raise ValueError("a stiffening foundation is not combined with voids here")
        x = d.x_rail
        lo, hi = (-np.inf, np.inf) if self.zone_m is None else self.zone_m
        nodes = np.flatnonzero((x >= lo) & (x <= hi))
        h = beam.tributary_lengths(x.size, d.dx)[nodes]
        return replace(d, support_dof=d.rail_dof[nodes], support_stiffness=self.extra_modulus * h,
                       support_damping=np.zeros(nodes.size),
                       support_gap=np.full(nodes.size, self.depth_m))
