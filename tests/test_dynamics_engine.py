"""The forward model against closed forms, its own convergence and its bookkeeping.

Every reference here is computed independently of the finite-difference
engine: the elastic line of Eq. (7)-(9) (trackid.elastic), the moving-load
steady state by residues (trackid.dynamics.moving_load), exact sinusoids.
"""
import numpy as np
import pytest

from trackid import elastic
from trackid.params import TRACK_PARAMETERS
from trackid.trains import Train, Vehicle
from trackid.dynamics import (HertzContact, OneBeamTrack, Profile, acceleration_from_deflection,
                              critical_speed, decay_length, dipped_joint, hertz_coefficient,
                              random_profile, simulate_passage, single_wheel_train,
                              steady_state_deflection, us_psd, void_zone)
from trackid.dynamics import beam
from trackid.dynamics.integrate import static_deflection

P = TRACK_PARAMETERS["paper-table1"]
EI, M, K, ETA = P["ei"], P["mass_per_length"], P["foundation_modulus"], P["foundation_damping"]
L = elastic.characteristic_length(EI, K)
V_CR = critical_speed(EI, K, M)
TRACK = OneBeamTrack.from_parameters(P)
VOIDED = OneBeamTrack.from_parameters(P, void_depth=void_zone(start_m=9.0, end_m=11.0, depth_m=3e-3))


def two_axle_train(spacing_m=2.5):
    return Train("bogie", "one bogie", "test", (Vehicle("bogie", (0.0, spacing_m), spacing_m + 1.0),))


# --- discretisation --------------------------------------------------------------------

def test_bending_stiffness_is_the_five_point_stencil_with_free_ends():
    k = beam.band_to_dense(beam.bending_stiffness_band(7, 0.5, 2.0))
    np.testing.assert_allclose(k[3, 1:6], 2.0 / 0.5**3 * np.array([1, -4, 6, -4, 1]))
    # free ends: rigid-body motions (translation, rotation) cost no energy
    for mode in (np.ones(7), np.arange(7.0)):
        np.testing.assert_allclose(k @ mode, 0.0, atol=1e-9)


@pytest.mark.parametrize("x", [0.0, 0.013, 0.049, 1.234])
def test_bspline_coupling_reproduces_linear_fields_and_derivatives(x):
    nodes = 0.05 * np.arange(-10, 40)
    first, w = beam.bspline_weights(x, x0=nodes[0], dx=0.05)
    _, w1 = beam.bspline_weights(x, x0=nodes[0], dx=0.05, derivative=1)
    _, w2 = beam.bspline_weights(x, x0=nodes[0], dx=0.05, derivative=2)
    f = 3.0 + 2.0 * nodes[first:first + 4]
    assert w.sum() == pytest.approx(1.0) and np.all(w >= 0)
    assert w @ f == pytest.approx(3.0 + 2.0 * x)
    assert w1 @ f == pytest.approx(2.0)
    assert w2 @ f == pytest.approx(0.0, abs=1e-9)


# --- statics ---------------------------------------------------------------------------

def test_a_point_on_a_node_couples_to_the_nodes_about_it():
    # the grid and the wheel of discrete-support seed 106 at 5 m/s: x0 + dx less
    # x0, over dx, rounds to 1 - 5e-15, and the wheel entering the window at
    # x_rail[1] was coupled to node -1 (an empty slice, an IndexError)
    x0, dx = -15.84409367150711, 0.0496680052398342
    x = x0 + dx * np.arange(-2, 3)[3]
    assert (x - x0) / dx < 1.0
    first, w = beam.bspline_weights(np.array([x]), x0=x0, dx=dx)
    assert first[0] == 0
    assert w[0] == pytest.approx([1 / 6, 4 / 6, 1 / 6, 0.0])


def test_static_solution_is_the_elastic_line_of_eq_7_to_9_with_second_order_convergence():
    errors = []
    for dx in (0.2, 0.1, 0.05):
        disc = TRACK.discretise(core_m=(-10.0, 10.0), dx_m=dx, absorbing_length_m=1.0)
        loads = [100e3, 80e3]
        u = static_deflection(disc, load_x_m=[0.0, 2.5], loads_N=loads)
        ref = elastic.deflection(disc.x_rail, [0.0, 2.5], loads, EI, L)  # superposition
        errors.append(np.abs(u - ref).max() / ref.max())
    assert errors[-1] < 0.01, f"dx = 5 cm: max error {errors[-1]:.2%} of the peak (limit 1 %)"
    orders = np.log2(np.array(errors[:-1]) / errors[1:])
    print(f"static elastic line, errors {errors}, observed orders {orders}")
    assert np.all((orders > 1.8) & (orders < 2.2)), orders


def test_slow_train_follows_the_elastic_line():
    """Quasi-static passage (2 m/s) of a two-axle bogie: the moving-load engine, not the static solve."""
    res = simulate_passage(TRACK, two_axle_train(), speed_m_s=2.0, wheel_loads_N=[100e3, 80e3],
                           unsprung_mass_kg=0.0, sensor_x_m=[0.0], dt=2e-3, sampling_rate_hz=200.0)
    ok = np.all(np.isfinite(res.wheel_x_m), axis=1) & (np.abs(res.wheel_x_m[:, 0]) < 5)
    # Eq. (7) by superposition, sensor at x = 0
    ref = elastic.shape_function(-res.wheel_x_m[ok], L) @ elastic.peak_deflection([100e3, 80e3], EI, L)
    err = np.abs(res.deflection_m[ok, 0] - ref).max() / ref.max()
    assert err < 0.01, f"max deviation {err:.2%} of the peak"


def test_static_void_solution_and_slow_passage_agree():
    """The active-set Newmark step through a void equals the static contact solution for a slow wheel."""
    disc = VOIDED.discretise(core_m=(2.0, 18.0), dx_m=0.05, absorbing_length_m=3.0)
    res = simulate_passage(VOIDED, single_wheel_train(), speed_m_s=1.0, wheel_loads_N=[100e3],
                           unsprung_mass_kg=0.0, sensor_x_m=[9.4], dt=2e-3, sampling_rate_hz=50.0,
                           window_m=(9.0, 11.0), margin_m=7.0, absorbing_length_m=3.0)
    for xw in (9.0, 9.4, 9.6, 10.0, 10.6):
        k = np.nanargmin(np.abs(res.wheel_x_m[:, 0] - xw))
        u = static_deflection(disc, load_x_m=[res.wheel_x_m[k, 0]], loads_N=[100e3])
        ref = u[np.argmin(np.abs(disc.x_rail - 9.4))]
        assert res.deflection_m[k, 0] == pytest.approx(ref, rel=0.01), xw


# --- moving load: Fryba's steady state -------------------------------------------------

@pytest.mark.parametrize("speed, eta, dt, margin", [
    (100 / 3.6, ETA, 1e-4, None), (0.5 * V_CR, ETA, 2e-5, None), (0.8 * V_CR, ETA, 1e-5, None),
    # light damping near v_cr: amplification 1.74; the entry transient needs a longer run-in
    (0.9 * V_CR, 0.3 * ETA, 1e-5, 20 * L)])
def test_moving_load_matches_the_closed_form_steady_state(speed, eta, dt, margin):
    track = OneBeamTrack.from_parameters({**P, "foundation_damping": eta})
    res = simulate_passage(track, single_wheel_train(), speed_m_s=speed, wheel_loads_N=[100e3],
                           unsprung_mass_kg=0.0, sensor_x_m=[0.0], dt=dt, sampling_rate_hz=speed / 0.01,
                           margin_m=margin)
    xi = -res.wheel_x_m[:, 0]  # sensor relative to the load, > 0 ahead of it
    ok = np.isfinite(xi) & (np.abs(xi) < 5 * L)
    xi, z = xi[ok], res.deflection_m[ok, 0]
    ref = steady_state_deflection(xi, force=100e3, speed=speed, ei=EI, mass_per_length=M,
                                  modulus=K, damping=eta)
    peak, ref_peak = z.max(), ref.max()
    assert peak == pytest.approx(ref_peak, rel=0.01), f"peak {peak:.4e} vs {ref_peak:.4e} m"
    assert np.abs(z - ref).max() < 0.01 * ref_peak, "basin shape"
    # the deepest point trails the load (damping); same lag as the closed form
    assert xi[np.argmax(z)] == pytest.approx(xi[np.argmax(ref)], abs=0.02)
    # asymmetry: behind vs ahead at one characteristic length
    behind, ahead = (np.interp(s * L, xi[::-1], z[::-1]) for s in (-1, 1))
    ref_behind, ref_ahead = (steady_state_deflection(s * L, force=100e3, speed=speed, ei=EI,
                                                     mass_per_length=M, modulus=K, damping=eta)
                             for s in (-1, 1))
    assert behind - ahead == pytest.approx(ref_behind - ref_ahead, abs=0.01 * ref_peak)


def test_closed_form_reduces_to_the_elastic_line_and_peaks_at_the_critical_speed():
    x = np.linspace(-3, 3, 61)
    slow = steady_state_deflection(x, force=1e5, speed=1e-3, ei=EI, mass_per_length=M, modulus=K,
                                   damping=ETA)
    np.testing.assert_allclose(slow, elastic.deflection(x, [0.0], [1e5], EI, L), atol=1e-9)
    assert V_CR == pytest.approx((4 * K * EI / M**2) ** 0.25)
    speeds = V_CR * np.linspace(0.7, 1.3, 121)
    peak = [steady_state_deflection(np.linspace(-3, 3, 601), force=1e5, speed=v, ei=EI,
                                    mass_per_length=M, modulus=K, damping=0.01 * ETA).max()
            for v in speeds]
    assert speeds[np.argmax(peak)] == pytest.approx(V_CR, rel=0.01)


@pytest.mark.parametrize("speed, eta", [(1e-3, 1e3), (40.0, 0.4e6), (0.9 * V_CR, 0.05 * ETA)])
def test_the_steady_state_dies_away_within_its_decay_length(speed, eta):
    # L of Eq. (8) for a slow load; for any load, the envelope on either side
    # falls at least as e^(-|xi| / decay_length)
    beam = dict(speed=speed, ei=EI, mass_per_length=M, modulus=K, damping=eta)
    ell = decay_length(**beam)
    if speed < 1:
        assert ell == pytest.approx(L, rel=1e-6)
    x = np.linspace(6, 12, 601) * ell
    peak = np.abs(steady_state_deflection(np.linspace(-ell, ell, 201), force=1e5, **beam)).max()
    sides = [np.abs(steady_state_deflection(side * x, force=1e5, **beam)) for side in (-1, 1)]
    for w in sides:
        assert np.all(w <= 2 * peak * np.exp(-x / ell))
    # the slower side does not die much faster: the length is not too long
    assert max(w[-100:].max() for w in sides) > 1e-3 * peak * np.exp(-12)


# --- convergence -----------------------------------------------------------------------

def _bump_run(dt, dx):
    """A 1000 kg wheel at 60 m/s over a smooth 1 mm, 1 m dip (a dynamic, smooth problem)."""
    x = np.linspace(-2.0, 2.0, 401)
    dip = Profile(x, -1e-3 * np.where(np.abs(x) < 0.5, np.cos(np.pi * x) ** 2, 0.0))
    res = simulate_passage(TRACK, single_wheel_train(), speed_m_s=60.0, wheel_loads_N=[100e3],
                           sensor_x_m=[0.0], dt=dt, dx=dx, irregularity=dip, sampling_rate_hz=6000.0)
    return res.deflection_m[:, 0], res.contact_force_N[:, 0]


def test_convergence_in_time_step_is_second_order():
    ref_z, ref_p = _bump_run(1.25e-5, 0.05)
    err = []
    for dt in (2e-4, 1e-4, 5e-5):
        z, p = _bump_run(dt, 0.05)
        err.append((np.abs(z - ref_z).max() / np.abs(ref_z).max(),
                    np.nanmax(np.abs(p - ref_p)) / 100e3))
    err = np.array(err)
    orders = np.log2(err[:-1] / err[1:])
    print(f"time step errors (deflection, contact force) {err.tolist()}, orders {orders.tolist()}")
    assert err[1, 0] < 0.01 and err[1, 1] < 0.01, "dt = 1e-4 s within 1 %"
    # asymptotic order from the two finest steps (Newmark average acceleration: 2)
    assert np.all((orders[-1] > 1.7) & (orders[-1] < 2.3)), orders


def test_convergence_in_mesh_size_is_second_order():
    ref_z, ref_p = _bump_run(5e-5, 0.0125)
    err = []
    for dx in (0.1, 0.05, 0.025):
        z, p = _bump_run(5e-5, dx)
        err.append((np.abs(z - ref_z).max() / np.abs(ref_z).max(),
                    np.nanmax(np.abs(p - ref_p)) / 100e3))
    err = np.array(err)
    orders = np.log2(err[:-1] / err[1:])
    print(f"mesh errors (deflection, contact force) {err.tolist()}, orders {orders.tolist()}")
    assert err[1, 0] < 0.01, "dx = 5 cm within 1 %"
    # deflection: second order (finite differences, B-spline coupling); the contact
    # force, which sees the curvature of the rail under the wheel, converges more slowly
    assert np.all(orders[:, 0] > 1.7), orders
    assert np.all(orders[:, 1] > 1.0), orders


# --- window, ends and bookkeeping ------------------------------------------------------

def test_absorbing_ends_do_not_reflect_into_the_sensor():
    """Doubling margin and absorbing layers changes the voided-zone record by < 0.1 % of its peak."""
    kw = dict(speed_m_s=100 / 3.6, wheel_loads_N=[100e3], sensor_x_m=[9.4, 10.0])
    base = simulate_passage(VOIDED, single_wheel_train(), **kw)
    wide = simulate_passage(VOIDED, single_wheel_train(), margin_m=20 * L, absorbing_length_m=20 * L, **kw)
    peak = np.abs(base.deflection_m).max()
    # align on the passage of the wheel over the first sensor
    t_b, t_w = base.axle_time_s[0, 0], wide.axle_time_s[0, 0]
    z_w = np.array([np.interp(base.time_s - t_b + t_w, wide.time_s, wide.deflection_m[:, i])
                    for i in range(2)]).T
    diff = np.abs(z_w - base.deflection_m).max() / peak
    acc_diff = (np.abs(base.derived_acceleration_m_s2() - np.array(
        [np.interp(base.time_s - t_b + t_w, wide.time_s, a) for a in wide.derived_acceleration_m_s2().T]).T).max()
        / np.abs(base.derived_acceleration_m_s2()).max())
    print(f"reflection check: deflection {diff:.2e}, derived acceleration {acc_diff:.2e} of peak")
    assert diff < 1e-3 and acc_diff < 1e-2


def test_zero_absorbing_length_is_a_free_ended_beam():
    """absorbing_length_m=0: no absorbing layer (not 0/0 = NaN damping), the rail ends free at the core."""
    disc = TRACK.discretise(core_m=(0.0, 20.0), dx_m=0.05, absorbing_length_m=0.0, x_align_m=8.6)
    np.testing.assert_allclose(disc.damping, ETA * beam.tributary_lengths(disc.n_dof, 0.05))
    res = simulate_passage(TRACK, single_wheel_train(), speed_m_s=100 / 3.6, wheel_loads_N=[100e3],
                           sensor_x_m=[10.0], sampling_rate_hz=500.0, window_m=(0.0, 20.0),
                           margin_m=0.0, absorbing_length_m=0.0, lead_in_s=0.0)
    assert np.all(np.isfinite(res.deflection_m)) and np.all(np.isfinite(res.acceleration_m_s2))
    # quasi-static at 100 km/h: the peak 10 m from either free end is the elastic line's
    assert res.deflection_m.max() == pytest.approx(elastic.peak_deflection(100e3, EI, L), rel=0.01)
    with pytest.raises(ValueError, match="absorbing layer length"):
        TRACK.discretise(core_m=(0.0, 20.0), dx_m=0.05, absorbing_length_m=-1.0)


def test_factorised_once_per_contact_state_not_per_step():
    ref = simulate_passage(TRACK, single_wheel_train(), speed_m_s=30.0, wheel_loads_N=[100e3],
                           sensor_x_m=[0.0])
    assert ref.stats["factorisations"] == 1
    void = simulate_passage(VOIDED, single_wheel_train(), speed_m_s=30.0, wheel_loads_N=[100e3],
                            sensor_x_m=[10.0])
    s = void.stats
    print(s)
    assert s["factorisations"] == s["contact_states"] < s["steps"] / 100
    assert s["active_set_iterations"] < 1.05 * s["steps"]


def test_time_axis_has_a_quiet_lead_in_and_tail():
    res = simulate_passage(TRACK, two_axle_train(), speed_m_s=80.0, wheel_loads_N=[100e3, 100e3],
                           sensor_x_m=[0.0, 5.0])
    quiet = res.time_s < 0.3
    peak = res.deflection_m.max()
    assert quiet.sum() >= 0.3 * 2400
    assert np.abs(res.deflection_m[quiet]).max() < 1e-3 * peak
    assert np.abs(res.deflection_m[res.time_s > res.time_s[-1] - 0.3]).max() < 1e-3 * peak
    assert res.time_s[1] - res.time_s[0] == pytest.approx(1 / 2400)
    # the deepest deflection comes as an axle passes the sensor, at the time the result says
    k = np.argmax(res.deflection_m[:, 0])
    assert np.abs(res.time_s[k] - res.axle_time_s[:, 0]).min() < 0.01


def test_constant_acceleration_moves_the_axles_as_stated():
    res = simulate_passage(TRACK, two_axle_train(10.0), speed_m_s=20.0, acceleration_m_s2=-2.0,
                           wheel_loads_N=[100e3, 100e3], sensor_x_m=[0.0])
    for i in range(2):
        k = np.nanargmin(np.abs(res.wheel_x_m[:, i]))
        assert res.time_s[k] == pytest.approx(res.axle_time_s[i, 0], abs=1 / 2400)
    # leading axle passes at 20 m/s; the trailing one, 10 m later, at sqrt(20^2 - 2*2*10)
    dt_axles = res.axle_time_s[1, 0] - res.axle_time_s[0, 0]
    assert dt_axles == pytest.approx((20.0 - np.sqrt(400 - 40)) / 2.0, rel=1e-6)
    with pytest.raises(ValueError, match="at rest"):
        simulate_passage(TRACK, two_axle_train(), speed_m_s=5.0, acceleration_m_s2=-2.0,
                         wheel_loads_N=[1e5, 1e5], sensor_x_m=[0.0])


# --- contact, excitation, sensors ------------------------------------------------------

def test_hertz_contact_compresses_by_the_hertz_law_and_follows_rigid_contact():
    c_h = hertz_coefficient(0.46)
    # seeds/004 Eq. (4.52): G = 4.57 R^-0.149 1e-8 m/N^(2/3)
    assert (100e3 / c_h) ** (2 / 3) == pytest.approx(4.57e-8 * 0.46**-0.149 * 100e3 ** (2 / 3))
    kw = dict(speed_m_s=100 / 3.6, wheel_loads_N=[100e3], sensor_x_m=[0.0])
    rigid = simulate_passage(TRACK, single_wheel_train(), **kw)
    hertz = simulate_passage(TRACK, single_wheel_train(), contact="hertz", **kw)
    assert hertz.deflection_m.max() == pytest.approx(rigid.deflection_m.max(), rel=0.01)
    at = np.nanargmin(np.abs(hertz.wheel_x_m[:, 0]))
    compression = hertz.wheel_z_m[at, 0] - rigid.wheel_z_m[at, 0]
    assert compression == pytest.approx(HertzContact(c_h).compression(100e3), rel=0.02)


def test_random_profile_has_the_us_spectrum_and_is_reproducible():
    lo, hi = 2 * np.pi / 50, 2 * np.pi / 0.5
    om = np.linspace(lo, hi, 200001)
    expected = np.trapezoid(us_psd(om, 5), om)
    var = [np.var(random_profile(5, start_m=0, end_m=5000, seed=s).z_m[20000:-20000]) for s in range(4)]
    assert np.mean(var) == pytest.approx(expected, rel=0.1)
    a, b = (random_profile(3, start_m=0, end_m=100, seed=7).z_m for _ in range(2))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, random_profile(3, start_m=0, end_m=100, seed=8).z_m)
    # worse track, rougher profile: level 1 has 35.7 times the A_v of level 6
    assert us_psd(1.0, 1) / us_psd(1.0, 6) == pytest.approx(1.2107 / 0.0339)


def test_a_dipped_joint_is_a_cosine_trough_of_its_depth_length_and_angle():
    dip = dipped_joint(centre_m=1.0, depth_m=1e-3, length_m=0.5)
    x = np.linspace(-1.0, 3.0, 40001)
    z, slope = dip(x), dip(x, 1)
    assert z.min() == pytest.approx(-1e-3, rel=1e-4) and x[np.argmin(z)] == pytest.approx(1.0, abs=1e-3)
    # beside it the rail is level, to within the spline's overshoot at the trough's ends
    assert np.max(np.abs(z[np.abs(x - 1.0) > 0.25])) < 3e-4 * 1e-3
    # the steepest slope is the dip's angle pi d / l = 6.3 mrad
    assert np.max(np.abs(slope)) == pytest.approx(np.pi * 1e-3 / 0.5, rel=0.01)
    with pytest.raises(ValueError, match="depth"):
        dipped_joint(centre_m=0.0, depth_m=-1e-3, length_m=0.5)


def test_derived_acceleration_passes_the_basin_and_rejects_noise():
    fs = 2400.0
    t = np.arange(0, 2, 1 / fs)
    slow = 1e-3 * np.sin(2 * np.pi * 10 * t)
    acc = acceleration_from_deflection(slow, fs)
    inner = slice(200, -200)
    np.testing.assert_allclose(acc[inner], -(2 * np.pi * 10) ** 2 * slow[inner], rtol=0, atol=0.02 * 3.95)
    fast = 1e-6 * np.sin(2 * np.pi * 400 * t)
    assert np.abs(acceleration_from_deflection(fast, fs)[inner]).max() < 0.01 * (2 * np.pi * 400) ** 2 * 1e-6


def test_result_converts_to_a_measurement_record():
    res = simulate_passage(TRACK, two_axle_train(), speed_m_s=30.0, wheel_loads_N=[100e3, 90e3],
                           sensor_x_m=[0.0, -9.0])
    rec = res.to_record(names=["void", "ref"])
    assert rec.sensor_x_m == {"void": 0.0, "ref": -9.0}
    np.testing.assert_array_equal(rec.channels["ref"], res.deflection_m[:, 1])
    assert rec.sampling_rate_hz == 2400.0 and rec.metadata["speed_m_s"] == 30.0


def test_a_diverging_passage_is_recomputed_at_half_the_step():
    # the crash hunt's case 651: an ICE 1 of 56 axles at 38.7 m/s over a
    # 4.9 mm void 2.8 m long grew to +-73 mm (contact forces +-117 MN) at the
    # generator's dt = 4e-4 s; at 2e-4 s it stays within -4.0 and +6.0 mm
    from unittest import mock

    from trackid import hidden
    from trackid.dynamics import simulate
    from trackid.hunt import hunt_case

    cause, seed, noise, sizes = hunt_case(651)
    got = []
    with mock.patch.object(hidden, "simulate_passage",
                           side_effect=lambda *a, **k: got.append(simulate.simulate_passage(*a, **k)) or got[-1]):
        record, _, _ = hidden.hidden_cause_record(cause, seed=seed, noise=noise, sizes=sizes)
    sim = got[0]
    assert sim.inputs["dt_halvings"] == 1 and sim.inputs["dt_s"] == pytest.approx(2e-4)
    z = record.channels[record.channel_names[0]]
    assert -5e-3 < np.nanmin(z) and np.nanmax(z) < 7e-3
    assert np.nanmax(sim.contact_force_N) < 2.5 * max(sim.inputs["wheel_loads_N"])


def test_a_passage_that_diverges_at_every_step_is_refused(monkeypatch):
    from trackid.dynamics import integrate, simulate

    newmark = integrate.newmark

    def blown_up(*args, **kwargs):
        resp = newmark(*args, **kwargs)
        resp.contact_force[-1, 0] = np.inf
        return resp

    monkeypatch.setattr(integrate, "newmark", blown_up)
    with pytest.raises(ValueError, match="diverged at every time step from 0.0004 s down to 5e-05 s"):
        simulate.simulate_passage(TRACK, single_wheel_train(), speed_m_s=30.0, wheel_loads_N=[1e5], dt=4e-4)
