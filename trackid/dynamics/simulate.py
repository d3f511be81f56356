"""A train passing track-side sensors: :func:`simulate_passage`.

Chooses the computational window around the sensors and the track's
non-uniform part, the start and end of the passage (a quiet lead-in before the
first axle arrives, a quiet tail after the last has left), discretises track
and wheels, integrates, and returns a :class:`PassageResult` that carries its
inputs.
"""
from dataclasses import dataclass, field

import numpy as np

from ..record import Record
from ..trains import Train, Vehicle
from . import integrate
from .sensors import DERIVED_ACCELERATION_CUTOFF_HZ, acceleration_from_deflection
from .vehicle import HertzContact, Motion, hertz_coefficient, wheels_from_train

#: Core margin beyond the outermost sensor or void, in characteristic lengths:
#: the elastic line of a load 10 L away is e^-10 of its peak.
MARGIN_CHARACTERISTIC_LENGTHS = 10.0
#: Length of each absorbing layer, in characteristic lengths.
ABSORBING_CHARACTERISTIC_LENGTHS = 10.0
#: A passage whose contact forces reach this many times the largest static
#: wheel load has diverged. Newmark's rule is unconditionally stable for the
#: track alone, not with the moving masses coupled to it: an ICE 1 of 56
#: axles at 38.7 m/s over a 4.9 mm void 2.8 m long (the crash hunt's case 651)
#: grew to +-117 MN at dt = 4e-4 s, while at 2e-4 and 1e-4 s its forces stay
#: within 0-2.0 times the static load and the deflections agree to 1 um;
#: over the hunt's deepest voids (4.6-7.8 mm) they stay within -0.1-1.9 times it.
DIVERGED_FORCE_TO_LOAD = 10.0
#: Halvings of the time step tried where a passage diverged.
MAX_STEP_HALVINGS = 3


@dataclass(frozen=True, eq=False)
class PassageResult:
    """A simulated passage: sensor and wheel time histories with their inputs.

    Attributes
    ----------
    time_s : numpy.ndarray
        Sample times [s] at ``sampling_rate_hz``, from 0.
    sensor_x_m : numpy.ndarray
        Sensor positions [m].
    deflection_m, velocity_m_s, acceleration_m_s2 : numpy.ndarray, shape (n_samples, n_sensors)
        Rail at the sensors, positive downward. ``acceleration_m_s2`` is the
        model's own (Newmark) acceleration: it is not converged in the time
        step where a void closes (a jump in stiffness), e.g. 8.7-18.6 m/s^2
        at dt = 1e-4 s against 10.4-22.3 m/s^2 at 5e-5 s over the 3 mm void
        of notebook 02. For accelerations to compare with measurements use
        :meth:`derived_acceleration_m_s2`, unchanged there when dt is halved.
    foundation_force_N_m : numpy.ndarray, shape (n_samples, n_sensors)
        Foundation reaction per unit length [N/m], positive in compression.
    wheel_x_m, wheel_z_m, wheel_acceleration_m_s2, contact_force_N : numpy.ndarray, shape (n_samples, n_wheels)
        Wheel positions, vertical displacements (positive downward), vertical
        accelerations and contact forces (compression positive); NaN while a
        wheel is outside the computed window.
    axle_time_s : numpy.ndarray, shape (n_wheels, n_sensors)
        Time at which each axle passes each sensor [s].
    sampling_rate_hz : float
    inputs : dict
        Everything the passage was computed from (SI), for metadata.
    stats : dict
        Solver counts (steps, factorisations, contact states, iterations).
    """

    time_s: np.ndarray
    sensor_x_m: np.ndarray
    deflection_m: np.ndarray
    velocity_m_s: np.ndarray
    acceleration_m_s2: np.ndarray
    foundation_force_N_m: np.ndarray
    wheel_x_m: np.ndarray
    wheel_z_m: np.ndarray
    wheel_acceleration_m_s2: np.ndarray
    contact_force_N: np.ndarray
    axle_time_s: np.ndarray
    sampling_rate_hz: float
    inputs: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)

    def derived_acceleration_m_s2(self, *, cutoff_hz=DERIVED_ACCELERATION_CUTOFF_HZ):
        """Accelerations derived from the deflections as from an LVDT record [m/s^2].

        See :func:`trackid.dynamics.sensors.acceleration_from_deflection`.
        """
        return acceleration_from_deflection(self.deflection_m, self.sampling_rate_hz,
                                            cutoff_hz=cutoff_hz)

    def to_record(self, *, names=None, metadata=None):
        """The deflections as a :class:`trackid.record.Record` (one channel per sensor).

        Parameters
        ----------
        names : list of str, optional
            Channel names; default ``s0``, ``s1``, ... (``deflection`` for one sensor).
        metadata : dict, optional
            Extra header keys (``site``, ``rail`` ...).
        """
        n = self.sensor_x_m.size
        names = names or (["deflection"] if n == 1 else [f"s{i}" for i in range(n)])
        meta = {"train": self.inputs["train"], "source": "trackid.dynamics.simulate_passage",
                "speed_m_s": self.inputs["speed_m_s"],
                "acceleration_m_s2": self.inputs["acceleration_m_s2"], **(metadata or {})}
        return Record(time=self.time_s.copy(),
                      channels={k: self.deflection_m[:, i].copy() for i, k in enumerate(names)},
                      valid={k: np.ones(self.time_s.size, bool) for k in names},
                      sampling_rate_hz=self.sampling_rate_hz, metadata=meta,
                      sensor_x_m={k: float(x) for k, x in zip(names, self.sensor_x_m)},
                      source="<simulated>",
                      notes=("simulated by trackid.dynamics.simulate_passage",))


def single_wheel_train(*, name="one wheel"):
    """A train of one axle (the paper's simulation: one wheel at F_0, Table 1)."""
    return Train("single", name, "seeds/000 Section 3 (one wheel)", (Vehicle("wheel", (0.0,), 1.0),))


def simulate_passage(track, train, *, speed_m_s, acceleration_m_s2=0.0, wheel_loads_N=None,
                     unsprung_mass_kg=1000.0, sensor_x_m=(0.0,), sampling_rate_hz=2400.0,
                     dt=1e-4, dx=0.05, contact="rigid", irregularity=None, lead_in_s=0.3,
                     window_m=None, margin_m=None, absorbing_length_m=None):
    """Simulate ``train`` passing sensors on ``track``, Eq. (1)-(6).

    Parameters
    ----------
    track : track model
        E.g. :class:`~trackid.dynamics.track.OneBeamTrack`; anything with
        ``discretise``, ``characteristic_length_m`` and ``extent_m``.
    train : trackid.trains.Train
        Axle geometry, leading axle first; it runs towards +x.
    speed_m_s : float
        Speed when the leading axle passes the first sensor (smallest x) [m/s].
    acceleration_m_s2 : float
        Constant acceleration [m/s^2] (negative when braking).
    wheel_loads_N : array_like, optional
        Static wheel load per axle [N]; default the catalogue's nominal loads.
    unsprung_mass_kg : float or array_like
        m_U per wheel [kg] (Table 1: 1000 kg).
    sensor_x_m : array_like
        Sensor positions [m].
    sampling_rate_hz : float
        Output rate [Hz] (the paper's MGCplus: 2400 Hz).
    dt : float
        Time step [s]; halved (up to ``MAX_STEP_HALVINGS`` times) where the
        passage diverges at it (:func:`diverged`). ``inputs`` holds the step
        used (``dt_s``) and the halvings (``dt_halvings``).
    dx : float
        Rail node spacing [m]; the first sensor lies on a node.
    contact : {"rigid", "hertz"} or HertzContact
        Wheel-rail contact: rigid as in Eq. (3), or Hertzian with
        :func:`~trackid.dynamics.vehicle.hertz_coefficient`.
    irregularity : callable, optional
        z_E(x, nu=0) [m], e.g. :func:`~trackid.dynamics.irregularity.random_profile`.
    lead_in_s : float
        Minimum quiet time [s] before the leading axle comes within
        ``margin_m`` of the first sensor, and after the last axle has gone
        ``margin_m`` beyond the last one.
    window_m : tuple of float, optional
        (start, end) of the track that must be modelled in full [m]; default
        the sensors and the track's non-uniform part (e.g. a void zone).
    margin_m : float, optional
        Core margin around ``window_m`` [m]; default 10 characteristic lengths.
        It is also the run-in of the wheels at full load before they reach the
        window: near the critical speed on a lightly damped track the entry
        transient lasts longer and needs 20 L or more.
    absorbing_length_m : float, optional
        Length of each absorbing layer [m]; default 10 characteristic lengths.
        0 means no absorbing layers: the rail ends free at the core (with
        ``margin_m=0`` and ``window_m``, a finite beam such as the paper's 20 m).

    Returns
    -------
    PassageResult

    Raises
    ------
    ValueError
        Where the passage diverges at every step tried.
    """
    sx = np.atleast_1d(np.asarray(sensor_x_m, float))
    L = track.characteristic_length_m(sx)
    margin = MARGIN_CHARACTERISTIC_LENGTHS * L if margin_m is None else float(margin_m)
    absorbing = ABSORBING_CHARACTERISTIC_LENGTHS * L if absorbing_length_m is None else float(absorbing_length_m)
    if window_m is None:
        ext = track.extent_m
        window_m = (min(sx.min(), ext[0]), max(sx.max(), ext[1])) if ext else (sx.min(), sx.max())
    core = (window_m[0] - margin, window_m[1] + margin)
    disc = track.discretise(core_m=core, dx_m=dx, absorbing_length_m=absorbing, x_align_m=sx[0])
    if contact == "rigid":
        law = None
    elif contact == "hertz":
        law = HertzContact(hertz_coefficient())
    elif isinstance(contact, HertzContact):
        law = contact
    else:
        raise ValueError(f"contact must be 'rigid', 'hertz' or a HertzContact, got {contact!r}")

    # Time origin: the leading axle at the first sensor; then shift to the start.
    at_sensor = Motion(float(sx.min()), float(speed_m_s), float(acceleration_m_s2))
    wheels = wheels_from_train(train, motion=at_sensor, wheel_loads_N=wheel_loads_N,
                               unsprung_mass_kg=unsprung_mass_kg, contact=law)
    enter, leave = disc.coupling_range_m
    x_start = min(enter - dx, sx.min() - margin - speed_m_s * lead_in_s)
    x_end = max(leave + dx, sx.max() + margin + speed_m_s * lead_in_s) - wheels.offset_m[-1]
    t0, t1 = _passage_times(at_sensor, x_start, x_end)
    motion = Motion(float(at_sensor.position(t0)), float(at_sensor.speed(t0)), float(acceleration_m_s2))
    wheels = wheels_from_train(train, motion=motion, wheel_loads_N=wheel_loads_N,
                               unsprung_mass_kg=unsprung_mass_kg, contact=law)
    duration = t1 - t0
    times = np.arange(int(np.floor(duration * sampling_rate_hz)) + 1) / sampling_rate_hz
    for halvings in range(MAX_STEP_HALVINGS + 1):
        step = dt / 2 ** halvings
        resp = integrate.newmark(disc, wheels, dt=step, n_steps=int(np.ceil(duration / step)),
                                 output_times=times, sensor_x_m=sx, irregularity=irregularity)
        if not diverged(resp.contact_force, wheels.static_load_N):
            break
    else:
        raise ValueError(f"the integration diverged at every time step from {dt:g} s down to "
                         f"{step:g} s (contact forces beyond {DIVERGED_FORCE_TO_LOAD:g} times the "
                         "static wheel loads): try a smaller dt")
    axle_time = np.array([[motion.time_at(x - off) for x in sx] for off in wheels.offset_m])
    inputs = {"train": train.id, "speed_m_s": float(speed_m_s),
              "acceleration_m_s2": float(acceleration_m_s2),
              "wheel_loads_N": wheels.static_load_N.tolist(),
              "unsprung_mass_kg": wheels.unsprung_mass_kg.tolist(),
              "contact": "rigid" if law is None else f"hertz C_H={law.coefficient:.4g} N/m^1.5",
              "irregularity": None if irregularity is None else repr(irregularity),
              "dt_s": step, "dt_halvings": halvings, "dx_m": dx, "core_m": core,
              "window_m": (disc.x_rail[0], disc.x_rail[-1]),
              "absorbing_length_m": absorbing, "track": repr(track)}
    return PassageResult(resp.time, sx, resp.deflection, resp.velocity, resp.acceleration,
                         resp.foundation_force, resp.wheel_x, resp.wheel_z,
                         resp.wheel_acceleration, resp.contact_force, axle_time,
                         float(sampling_rate_hz), inputs, resp.stats)


def diverged(contact_force_N, static_load_N):
    """Whether an integration diverged: a contact force [N] (n_out, n_wheels;
    NaN outside the window) not finite or beyond ``DIVERGED_FORCE_TO_LOAD``
    times the largest static wheel load ``static_load_N`` [N]."""
    inside = contact_force_N[~np.isnan(contact_force_N)]
    limit = DIVERGED_FORCE_TO_LOAD * float(np.max(static_load_N))
    return bool(inside.size and not np.all(np.abs(inside) <= limit))


def _passage_times(motion, x_start, x_end):
    """Times [s] at which the leading wheel is at ``x_start`` and at ``x_end``.

    Raises
    ------
    ValueError
        If the train would not be moving over the whole passage (a braking
        train stopping before the end, an accelerating one at rest before the start).
    """
    v, a = motion.speed_m_s, motion.acceleration_m_s2
    if v <= 0:
        raise ValueError(f"speed must be > 0, got {v} m/s")
    t = motion.time_at(np.array([x_start, x_end]))
    if not np.all(np.isfinite(t)):
        rest = motion.x0_m - v * v / (2 * a)
        raise ValueError(f"at {a} m/s^2 and {v} m/s at x = {motion.x0_m} m the train is at rest "
                         f"at x = {rest:.1f} m, inside the passage {x_start:.1f}..{x_end:.1f} m")
    return float(t[0]), float(t[1])
