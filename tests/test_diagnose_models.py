"""The models behind ``trackid diagnose``: the discretely supported track and the
semi-analytic extensions, each checked against a limit it must reduce to or an
independent solution."""
import numpy as np
import pytest

from trackid import elastic
from trackid.diagnose.lines import damped_columns, elastic_columns, void_columns
from trackid.dynamics import OneBeamTrack, void_zone
from trackid.dynamics.discrete import (DISCRETE_TRACK_PARAMETERS, DiscreteSupportTrack,
                                       StiffeningFoundationTrack, sleeper_forces_static)
from trackid.dynamics.integrate import static_deflection
from trackid.params import EI_UIC60 as EI, TRACK_PARAMETERS

P = DISCRETE_TRACK_PARAMETERS


def scaled_track(a, **kw):
    """The discrete track with spacing a and the same stiffness and mass per metre."""
    return DiscreteSupportTrack.from_parameters(P, **kw).at_spacing(a)


def test_discrete_supports_reduce_to_the_one_beam_line_as_the_spacing_goes_to_zero():
    errors = []
    for a in (0.6, 0.2, 0.05):
        track = scaled_track(a)
        d = track.discretise(core_m=(-10, 10), dx_m=min(0.05, a / 2), absorbing_length_m=0.0)
        u = static_deflection(d, load_x_m=[a / 2], loads_N=[100e3])   # load between sleepers
        ref = elastic.deflection(d.x_rail, [a / 2], [100e3], track.ei, track.characteristic_length_m())
        errors.append(np.abs(u - ref).max() / ref.max())
    assert errors[0] > 3e-3                       # at a = 0.6 m the supports show
    assert errors[-1] < 2e-4 and errors[0] > errors[1] > errors[2]


def test_the_smeared_one_beam_track_is_the_limit_of_damped_sleepers_in_a_passage():
    # the twin of a discrete-support record: the same supports per metre with
    # the pads' and the ballast's dashpots in series (to first order in
    # frequency); a passage at 30 m/s over sleepers 0.1 m apart follows it,
    # and it would not with another damping
    from dataclasses import replace
    from trackid.dynamics import simulate_passage
    from trackid.dynamics.foundation import BilinearFoundation
    from trackid.hidden import leading_vehicles
    from trackid.trains import load_train
    train = leading_vehicles(load_train("RBDe560"), 1)

    def misfit(track, beam):
        z = [simulate_passage(t, train, speed_m_s=30.0, dt=4e-4).deflection_m[:, 0] for t in (track, beam)]
        return np.abs(z[0] - z[1]).max() / np.abs(z[1]).max()

    damped = DiscreteSupportTrack.from_parameters(P, pad_damping=80e3, ballast_damping=120e3)
    fine = damped.at_spacing(0.1)
    beam = fine.equivalent_one_beam()
    assert beam.foundation.modulus_at(0.0) == pytest.approx(damped.support_modulus)
    assert beam.mass_per_length == pytest.approx(P["rail_mass_per_length"] + P["sleeper_mass"] / 0.6)
    assert misfit(fine, beam) < 3e-3
    assert misfit(damped, damped.equivalent_one_beam()) > 1e-2          # at 0.6 m the sleepers show
    for c in (0.0, fine.ballast_damping / 0.1, 2 * fine.support_damping):
        assert misfit(fine, replace(beam, foundation=BilinearFoundation(fine.support_modulus, c))) > 1e-2
    with pytest.raises(ValueError, match="spacing must be positive"):
        damped.at_spacing(-0.1)


def test_sleeper_force_next_to_voided_sleepers_rises_with_their_number():
    """seeds/001: the sleeper next to 1, 2, 3 consecutive hanging sleepers carries more."""
    peak = []
    for n in range(4):
        gap = (lambda x, n=n: np.where((x > -0.01) & (x < 0.6 * n - 0.01), 3e-3, 0.0)) if n else None
        track = DiscreteSupportTrack.from_parameters(P, sleeper_gap=gap)
        d = track.discretise(core_m=(-10, 10), dx_m=0.05, absorbing_length_m=0.0)
        xs, force = sleeper_forces_static(track, d, load_x_m=[0.3 * (n - 1) if n else 0.0],
                                          loads_N=[100e3])
        peak.append(force.max())
    assert np.all(np.diff(peak) > 0), peak


def test_stiffening_foundation_engages_along_the_whole_rail_unless_given_a_zone():
    base = OneBeamTrack.from_parameters(TRACK_PARAMETERS["paper-table1"])
    k = base.foundation.modulus_at(0.0)
    everywhere = StiffeningFoundationTrack(base, k, 0.3e-3)
    d = everywhere.discretise(core_m=(-10, 10), dx_m=0.05, absorbing_length_m=2.0)
    assert np.array_equal(d.support_dof, d.rail_dof)
    zone = StiffeningFoundationTrack(base, k, 0.3e-3, (-6.0, 6.0)).discretise(
        core_m=(-10, 10), dx_m=0.05, absorbing_length_m=2.0)
    assert np.all(np.abs(zone.x_rail[zone.support_dof]) <= 6.0)
    # a load far from any zone end: the basin lies between the linear
    # foundation's and one stiffened by the whole extra modulus
    u = static_deflection(d, load_x_m=[4.0], loads_N=[100e3])
    L = base.characteristic_length_m()
    soft = elastic.peak_deflection(100e3, base.ei, L)
    stiff = elastic.peak_deflection(100e3, base.ei, L / 2 ** 0.25)
    assert stiff < u.max() < soft and u.max() > 0.3e-3


def test_damped_line_is_the_elastic_line_without_damping_at_low_speed():
    rel = np.linspace(-3, 3, 301)[:, None]
    ref = elastic_columns(rel, 0.7, 6.4e6)
    slow = damped_columns(rel, 0.7, 6.4e6, 1.0, 1e3)
    assert np.allclose(slow, ref, atol=1e-4 * ref.max())
    damped = damped_columns(rel, 0.7, 6.4e6, 40.0, 0.4e6)
    assert rel[np.argmax(damped), 0] < 0      # the deepest point trails the load


@pytest.mark.parametrize("depth_mm", [0.2, 1.5])
def test_static_void_solution_agrees_with_the_finite_difference_beam(depth_mm):
    """void_columns (Green's function, point reactions) against the engine's static solve."""
    p = TRACK_PARAMETERS["paper-table1"]
    L = float(elastic.characteristic_length(p["ei"], p["foundation_modulus"]))
    track = OneBeamTrack.from_parameters(p, void_depth=void_zone(start_m=-1.2, end_m=1.4,
                                                                 depth_m=depth_mm * 1e-3))
    d = track.discretise(core_m=(-12, 12), dx_m=0.025, absorbing_length_m=0.0)
    sensor = int(np.argmin(np.abs(d.x_rail)))
    loads = np.array([100e3, 100e3])
    scale = float(elastic.peak_deflection(100e3, p["ei"], L))    # the basin without a void
    for x_first in (-2.0, -0.5, 0.4, 1.5):
        x_axles = np.array([x_first, x_first - 2.5])
        fd = static_deflection(d, load_x_m=x_axles, loads_N=loads)[sensor]
        cols, gap = void_columns(-x_axles[None, :], L, p["ei"], depth_m=depth_mm * 1e-3,
                                 start_m=-1.2, end_m=1.4, loads_kN=loads * 1e-3, spacing_m=0.05)
        ours = (cols @ loads * 1e-3 + gap)[0] * 1e-3
        # the grid resolves the void's ends to a node, the point reactions to 5 cm
        assert ours == pytest.approx(fd, abs=0.02 * scale)


def dense_symmetric(band):
    """The symmetric matrix of upper LAPACK band storage ``band`` (kd + 1, n)."""
    kd, n = band.shape[0] - 1, band.shape[1]
    m = np.zeros((n, n))
    for k in range(kd + 1):
        i = np.arange(n - k)
        m[i, i + k] = m[i + k, i] = band[kd - k, k:]
    return m


def test_pad_dashpots_step_as_the_exact_solution_of_the_linear_track():
    """A load set down at t = 0 on a short discrete track with damped pads:
    the Newmark response is the exact solution of M u'' + C u' + K u = N F
    (the matrix exponential of the first-order system), the pads' dashpots
    acting between rail and sleeper. At dt = 1e-5 s the error is 0.17 % of the
    peak (0.35 % at 2e-5 s: it halves with the step); without the dashpots the
    rail rings on, 5 % and more away."""
    from scipy.linalg import expm

    from trackid.dynamics.beam import bspline_weights
    from trackid.dynamics.integrate import newmark
    from trackid.dynamics.vehicle import Motion, Wheels

    def discretised(pad_damping):
        track = DiscreteSupportTrack.from_parameters(P, pad_damping=pad_damping, ballast_damping=0.0)
        return track.discretise(core_m=(-1.5, 1.5), dx_m=0.2, absorbing_length_m=0.0)

    d = discretised(150e3)
    n = d.n_dof
    C = np.diag(d.damping) + dense_symmetric(d.coupling_damping_band)
    first, w = bspline_weights(np.array([0.0]), x0=d.x_rail[0], dx=d.dx)
    force = np.zeros(n)
    force[d.rail_dof[first[0] + np.arange(4)]] = 100e3 * w[0]
    A = np.zeros((2 * n + 1, 2 * n + 1))            # state (u, u', 1)
    A[:n, n:2 * n] = np.eye(n)
    A[n:2 * n, :n] = -dense_symmetric(d.stiffness_band) / d.mass[:, None]
    A[n:2 * n, n:2 * n] = -C / d.mass[:, None]
    A[n:2 * n, -1] = force / d.mass
    times = np.arange(1, 61) * 5e-4
    sensor = int(np.argmin(np.abs(d.x_rail - 0.3)))
    exact = np.array([expm(A * t)[d.rail_dof[sensor], -1] for t in times])
    wheels = Wheels(np.zeros(1), np.array([100e3]), np.zeros(1), Motion(0.0, 0.0))
    response = {c: newmark(discretised(c), wheels, dt=1e-5, n_steps=3000, output_times=times,
                           sensor_x_m=[d.x_rail[sensor]]).deflection[:, 0] for c in (0.0, 150e3)}
    peak = np.abs(exact).max()
    assert np.abs(response[150e3] - exact).max() < 3e-3 * peak
    assert np.abs(response[0.0] - exact).max() > 5e-2 * peak


def whole_train_relative_m(n_axles=56, spacing_m=6.5, speed_m_s=30.0, rate_hz=1200.0):
    """Sensor minus axle position (n, n_axles) [m] of a long train passing at constant speed."""
    offsets = spacing_m * np.arange(n_axles)
    s = np.arange(-20.0, offsets[-1] + 20.0, speed_m_s / rate_hz)
    return offsets[None, :] - s[:, None]


@pytest.mark.parametrize("kind", ["void", "stiffening"])
def test_the_support_change_of_a_long_train_needs_only_the_axles_near_the_zone(kind, monkeypatch):
    # 56 axles: each sample gathers the few within REACH * L of the zone; with
    # every axle gathered (REACH infinite) the columns are the same
    import trackid.diagnose.lines as lines_module
    from trackid.diagnose.lines import bilinear_support_columns
    rel = whole_train_relative_m()
    loads = np.random.default_rng(3).uniform(60.0, 110.0, rel.shape[1])
    kw = (dict(depth_m=1.5e-3, start_m=-1.2, end_m=1.6) if kind == "void"
          else dict(depth_m=0.4e-3, start_m=-2.5, end_m=2.5, below=0.0, above=1.5, spacing_m=0.25))
    near = bilinear_support_columns(rel, 0.75, EI, loads_kN=loads, **kw)
    monkeypatch.setattr(lines_module, "REACH", np.inf)
    every = bilinear_support_columns(rel, 0.75, EI, loads_kN=loads, **kw)
    for ours, dense in zip(near, every):
        assert np.abs(ours - dense).max() < 1e-12 * np.abs(dense).max()
    assert np.abs(near[0] - elastic_columns(rel, 0.75, EI)).max() > 1e-3 * np.abs(near[0]).max()


def test_the_elastic_and_the_damped_lines_drop_only_what_lies_beyond_their_reach(monkeypatch):
    import trackid.diagnose.lines as lines_module
    rel = whole_train_relative_m()
    lines = lambda: (elastic_columns(rel, 0.75, EI), damped_columns(rel, 0.75, EI, 30.0, 0.4e6))
    near = lines()
    assert all(np.count_nonzero(c) < 0.2 * c.size for c in near)        # most of the train is far
    monkeypatch.setattr(lines_module, "REACH", np.inf)
    for ours, dense in zip(near, lines()):
        assert np.abs(ours - dense).max() < 1e-13 * np.abs(dense).max()


@pytest.mark.parametrize("frequency_hz, decay_s", [(28.0, 0.04), (6.0, 0.2), (200.0, 0.003)])
def test_the_ringing_of_a_long_train_is_the_sum_over_every_axle(frequency_hz, decay_s):
    # the recursion over the sorted passing times against the packets of all
    # 56 axles at every sample, the axles out of order, samples at a passing
    from trackid.diagnose.lines import ringing_columns
    passing = 6.5 * np.arange(56) / 30.0
    order = np.random.default_rng(2).permutation(passing.size)
    t = np.sort(np.r_[passing[:3], np.arange(-1.0, passing[-1] + 1.0, 1 / 1200.0)])
    tau = t[:, None] - passing[None, :]
    dense = np.exp(-np.abs(tau) / decay_s + 2j * np.pi * frequency_hz * tau).sum(axis=1)
    ours = ringing_columns(t, passing[order], frequency_hz, decay_s)
    assert np.abs(ours[:, 0] + 1j * ours[:, 1] - dense).max() < 1e-13 * np.abs(dense).max()


@pytest.mark.parametrize("L_m", [0.3, 0.75, 1.5])
def test_the_lines_summed_at_the_zones_points_and_axles_are_those_of_the_shape_function(L_m):
    # axles on both sides of the points, among them, on one, and one 1000 L
    # off (as bilinear_support_columns places the axles it does not gather)
    from trackid.diagnose.lines import line_sums_at_axles, line_sums_at_points
    from trackid.elastic import shape_function
    rng = np.random.default_rng(1)
    points = np.linspace(-2.2, 2.3, 30)
    axles = rng.uniform(-30.0, 30.0, (500, 8))
    axles[:, 3] = rng.uniform(-2.2, 2.3, 500)
    axles[:, -1] = points[-1] + 1e3 * L_m
    axles[0, :3] = points[:3]
    loads, rows = rng.uniform(60.0, 110.0, axles.shape), rng.normal(size=(500, 30))
    loads[:, -1] = 0.0
    eta = shape_function(points[None, :, None] - axles[:, None, :], L_m)      # (n, nv, m)
    at_points, at_axles = np.einsum("nvm,nm->nv", eta, loads), np.einsum("nv,nvm->nm", rows, eta)
    assert np.abs(line_sums_at_points(points, axles, loads, L_m) - at_points).max() < 1e-14 * at_points.max()
    assert np.abs(line_sums_at_axles(points, axles, rows, L_m) - at_axles).max() < 1e-14 * np.abs(at_axles).max()


def test_the_support_is_solved_once_per_set_of_contact_states():
    from trackid.diagnose.lines import _support_apply, _support_inverse
    rng = np.random.default_rng(5)
    n, nv = 300, 12
    gvv = 0.05 * rng.random((nv, nv))
    over = np.zeros((n, nv), bool)
    over[100:200, 4:8] = rng.random((100, 4)) > 0.5          # a few sets of states
    rhs = rng.random((n, nv, 3))
    inverse = _support_inverse(gvv, over, -1.0, 0.0)
    assert len(inverse.inverses) == np.unique(over, axis=0).shape[0] < 20
    ours = _support_apply(inverse, rhs)
    for i in (0, 101, 150, 199, 299):
        m = np.eye(nv) + gvv * np.where(over[i], 0.0, -1.0)[None, :]
        assert ours[i] == pytest.approx(np.linalg.solve(m, rhs[i]), rel=1e-12)


@pytest.mark.parametrize("kind", ["void", "stiffening"])
def test_the_contact_states_end_where_they_end_from_any_start(kind):
    # the support law is monotone: the active set started from the last
    # solve's states, or from states far from the solution, ends at the
    # same ones, and the columns are the same to the last bit
    from trackid.diagnose.lines import bilinear_support_columns
    rel = whole_train_relative_m(n_axles=8)
    loads = np.random.default_rng(4).uniform(60.0, 110.0, rel.shape[1])
    kw = (dict(depth_m=1.5e-3, start_m=-1.2, end_m=1.6) if kind == "void"
          else dict(depth_m=0.4e-3, start_m=-2.5, end_m=2.5, below=0.0, above=1.5, spacing_m=0.25))
    cold = bilinear_support_columns(rel, 0.75, EI, loads_kN=loads, **kw)
    states = {}
    first = bilinear_support_columns(rel, 0.75, EI, loads_kN=loads, states=states, **kw)
    (shape, found), = ((k, v) for k, v in states.items() if k != "inverses")
    assert 0 < found.mean() < 1                       # some points closed, some open
    for start in (found, ~found, np.ones(shape, bool),
                  np.random.default_rng(5).random(shape) > 0.5):
        states = {shape: start}
        again = bilinear_support_columns(rel, 0.75, EI, loads_kN=loads, states=states, **kw)
        for a, b, c in zip(cold, first, again):
            np.testing.assert_array_equal(a, b)
            np.testing.assert_array_equal(a, c)
        np.testing.assert_array_equal(states[shape], found)


def test_kept_inverses_serve_the_next_solve_on_the_same_support_to_the_last_bit(monkeypatch):
    # each pass of the active set meets mostly the sets of contact states of
    # the pass before, and a fit's step of the void's depth leaves L and the
    # zone, hence G, as they were: no set is inverted twice
    from trackid.diagnose import lines
    rel = whole_train_relative_m(n_axles=8)
    loads = np.random.default_rng(4).uniform(60.0, 110.0, rel.shape[1])
    kw = dict(start_m=-1.2, end_m=1.6, loads_kN=loads)
    inverted, inv = [], np.linalg.inv
    monkeypatch.setattr(np.linalg, "inv", lambda a: inverted.append(len(a)) or inv(a))
    states = {}
    lines.void_columns(rel, 0.75, EI, depth_m=1.5e-3, states=states, **kw)
    once = sum(inverted)
    assert once == len(states["inverses"][3]) > 0      # every set inverted once, over all passes
    inverted.clear()
    deeper = lines.void_columns(rel, 0.75, EI, depth_m=1.55e-3, states=states, **kw)
    assert sum(inverted) < 0.5 * once
    for a, b in zip(deeper, lines.void_columns(rel, 0.75, EI, depth_m=1.55e-3, **kw)):
        np.testing.assert_array_equal(a, b)
    inverted.clear()
    lines.void_columns(rel, 0.8, EI, depth_m=1.55e-3, states=states, **kw)     # another G:
    assert len(states["inverses"][3]) == sum(inverted) > 0.5 * once             # kept afresh
