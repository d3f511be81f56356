"""Wall time of the forward model per second of simulated passage.

``python -m trackid.dynamics.benchmark`` prints, for

(a) one wheel on a 20 m rail (Table 1 track, dx = 5 cm, dt = 1e-4 s), and
(b) a 12-coach train passing one sensor,

the wall seconds per simulated second of the engine and of a baseline run in
the same process (these machines are noisy; the ratio is the number to read):
the same Newmark steps solved by assembling the full system with the wheel
masses and calling :func:`scipy.linalg.solve_banded` every step, i.e. without
the once-per-contact-state factorisation and the wheel Schur complement.
"""
import time

import numpy as np
from scipy.linalg import solve_banded

from ..params import TRACK_PARAMETERS
from ..trains import Train, Vehicle, repeat
from . import integrate
from .beam import bspline_weights
from .simulate import simulate_passage
from .track import OneBeamTrack, general_band
from .vehicle import Motion, Wheels, wheels_from_train

#: A passenger coach, 26.4 m over couplers, bogie pivots 19 m apart, 2.5 m bogies.
COACH = Vehicle("coach", (2.45, 4.95, 21.45, 23.95), 26.4, (60.0, 60.0, 60.0, 60.0))


def baseline_newmark(track, wheels, *, dt, n_steps):
    """The same rigid-contact Newmark steps with one banded factor-and-solve per step,
    on a one-beam track (rail DOFs only, every dashpot to ground).

    Returns the rail deflection after the last step [m] (to check the engine).
    """
    a0, a1, a2 = 4 / dt**2, 2 / dt, 4 / dt
    n, kd = track.n_dof, 3  # a wheel's 4 x 4 coupling block widens the band to 3
    sym = general_band(track.stiffness_band, kd)
    sym[kd] += a1 * track.damping + a0 * track.mass
    u, v, a = np.zeros(n), np.zeros(n), np.zeros(n)
    lo, hi = track.coupling_range_m
    for i in range(1, n_steps + 1):
        t = i * dt
        rhs = track.mass * (a0 * u + a2 * v + a) + track.damping * (a1 * u + v)
        ab = sym.copy()
        x = wheels.positions(t)
        xd, acc = float(wheels.motion.speed(t)), wheels.motion.acceleration_m_s2
        for j in np.flatnonzero((x >= lo) & (x < hi)):
            grid = {"x0": track.x_rail[0], "dx": track.dx}
            first, n0 = bspline_weights(x[j], **grid)
            n1 = bspline_weights(x[j], derivative=1, **grid)[1]
            n2 = bspline_weights(x[j], derivative=2, **grid)[1]
            c = a0 * n0 + 2 * a1 * xd * n1 + xd**2 * n2 + acc * n1
            idx = track.rail_dof[first + np.arange(4)]
            h = (n0 @ (a0 * u[idx] + a2 * v[idx] + a[idx]) + 2 * xd * n1 @ (a1 * u[idx] + v[idx]))
            m = wheels.unsprung_mass_kg[j]
            for r in range(4):
                for s in range(4):
                    ab[kd + idx[r] - idx[s], idx[s]] += m * n0[r] * c[s]
            rhs[idx] += n0 * (wheels.static_load_N[j] * track.load_factor(x[j]) + m * h)
        u1 = solve_banded((kd, kd), ab, rhs)
        a_new = a0 * (u1 - u) - a2 * v - a
        v = a1 * (u1 - u) - v
        u, a = u1, a_new
    return u[track.rail_dof]


def _time(fn, repeats=3):
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def single_wheel(*, dt=1e-4, dx=0.05, speed_m_s=100 / 3.6):
    """Case (a): wall seconds per simulated second, engine and baseline, on a 20 m rail."""
    track = OneBeamTrack.from_parameters(TRACK_PARAMETERS["paper-table1"])
    disc = track.discretise(core_m=(5.0, 15.0), dx_m=dx, absorbing_length_m=5.0)
    wheels = Wheels(offset_m=[0.0], static_load_N=[100e3], unsprung_mass_kg=[1000.0],
                    motion=Motion(0.5, speed_m_s))
    n_steps = int(round(19.0 / speed_m_s / dt))
    sim = n_steps * dt
    out = np.arange(int(sim * 2400)) / 2400

    def engine():
        return integrate.newmark(disc, wheels, dt=dt, n_steps=n_steps, output_times=out,
                                 sensor_x_m=[10.0])

    t_engine, res = _time(engine)
    n_base = n_steps // 4  # the baseline is slow: time a quarter and scale
    t_base, u_base = _time(lambda: baseline_newmark(disc, wheels, dt=dt, n_steps=n_base), 1)
    check = integrate.newmark(disc, wheels, dt=dt, n_steps=n_base, output_times=[n_base * dt],
                              sensor_x_m=disc.x_rail)
    diff = np.abs(check.deflection[0] - u_base).max()
    return {"engine_s_per_s": t_engine / sim, "baseline_s_per_s": t_base / (n_base * dt),
            "n_dof": disc.n_dof, "steps": n_steps, "check_m": diff, "stats": res.stats}


def train_passage(*, n_coaches=12, speed_m_s=30.0, dt=1e-4, dx=0.05):
    """Case (b): a train of ``n_coaches`` coaches passing one sensor: wall seconds."""
    train = repeat(Train("coach", "coach", "trackid.dynamics.benchmark.COACH", (COACH,)), n_coaches)
    track = OneBeamTrack.from_parameters(TRACK_PARAMETERS["paper-table1"])
    t_engine, res = _time(lambda: simulate_passage(track, train, speed_m_s=speed_m_s,
                                                   sensor_x_m=[0.0], dt=dt, dx=dx), 1)
    sim = res.time_s[-1]
    # baseline on the same window for a stretch with the train on it
    disc = track.discretise(core_m=res.inputs["core_m"], dx_m=dx,
                            absorbing_length_m=res.inputs["absorbing_length_m"], x_align_m=0.0)
    wheels = wheels_from_train(train, motion=Motion(disc.x_rail[-1] - 10.0, speed_m_s))
    n_base = 1000
    t_base, _ = _time(lambda: baseline_newmark(disc, wheels, dt=dt, n_steps=n_base), 1)
    return {"engine_s": t_engine, "simulated_s": sim, "engine_s_per_s": t_engine / sim,
            "baseline_s_per_s": t_base / (n_base * dt), "axles": train.n_axles,
            "n_dof": disc.n_dof, "stats": res.stats}


def run():
    """Print the benchmark figures (no assertions: timings belong here, not in tests)."""
    a = single_wheel()
    print("(a) one wheel, 20 m rail, dx 5 cm, dt 1e-4 s, 100 km/h "
          f"({a['n_dof']} DOFs, {a['steps']} steps)")
    print(f"    engine   {a['engine_s_per_s']:.3f} s per simulated s "
          f"({1 / a['engine_s_per_s']:.1f}x faster than real time)")
    print(f"    baseline {a['baseline_s_per_s']:.3f} s per simulated s (banded solve per step)")
    print(f"    ratio    {a['baseline_s_per_s'] / a['engine_s_per_s']:.1f}x; "
          f"engine vs baseline deflection {a['check_m']:.2e} m; {a['stats']}")
    b = train_passage()
    print(f"(b) {b['axles']} axles (12 coaches) at 30 m/s over one sensor ({b['n_dof']} DOFs)")
    print(f"    engine   {b['engine_s']:.1f} s wall for {b['simulated_s']:.1f} s simulated "
          f"({b['engine_s_per_s']:.3f} s per simulated s)")
    print(f"    baseline {b['baseline_s_per_s']:.3f} s per simulated s; "
          f"ratio {b['baseline_s_per_s'] / b['engine_s_per_s']:.1f}x; {b['stats']}")


if __name__ == "__main__":
    run()
