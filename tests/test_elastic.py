"""Eq. (7)-(9) against the numbers of DESIGN.md section 1 and textbook identities."""
import numpy as np
import pytest

from trackid import elastic
from trackid.params import TRACK_PARAMETERS

T1 = TRACK_PARAMETERS["paper-table1"]


def test_table1_characteristic_length_stiffness_and_deflection():
    L = elastic.characteristic_length(T1["ei"], T1["foundation_modulus"])
    assert L == pytest.approx(0.680, abs=5e-4)
    assert elastic.rail_stiffness(T1["ei"], L) * 1e-6 == pytest.approx(163, abs=0.5)
    z = elastic.peak_deflection(T1["static_wheel_load"], T1["ei"], L)
    assert z * 1e3 == pytest.approx(0.61, abs=0.005)
    # Eq. (7) in its textbook form F / (2 k L)
    assert z == pytest.approx(T1["static_wheel_load"] / (2 * T1["foundation_modulus"] * L))


def test_shape_function_zeros_and_symmetry():
    L = 0.7
    assert elastic.shape_function(0.0, L) == 1.0
    assert elastic.shape_function(3 * np.pi / 4 * L, L) == pytest.approx(0.0, abs=1e-12)
    x = np.linspace(-3, 3, 61)
    np.testing.assert_allclose(elastic.shape_function(x, L), elastic.shape_function(-x, L))
    # the minimum of eta is at |x| = pi L: -exp(-pi)
    assert elastic.shape_function(np.pi * L, L) == pytest.approx(-np.exp(-np.pi))


def test_elastic_line_satisfies_beam_equation_and_load_balance():
    """EI z'''' + k z = 0 away from the load, and the foundation carries F."""
    ei, k, F = T1["ei"], T1["foundation_modulus"], 100e3
    L = elastic.characteristic_length(ei, k)
    x = np.linspace(-12 * L, 12 * L, 200001)
    z = elastic.deflection(x, [0.0], [F], ei, L)
    assert np.trapezoid(k * z, x) == pytest.approx(F, rel=1e-5)   # tails beyond 12 L: 6e-6
    h = 0.005   # coarse enough that round-off does not swamp the 4th difference
    xs = np.arange(0.3, 2.5, h)
    zs = elastic.deflection(xs, [0.0], [F], ei, L)
    d4 = (zs[4:] - 4 * zs[3:-1] + 6 * zs[2:-2] - 4 * zs[1:-3] + zs[:-4]) / h ** 4
    np.testing.assert_allclose(ei * d4, -k * zs[2:-2], rtol=1e-3, atol=1e-3 * k * zs.max())


def test_inverse_relations():
    ei, L = 6.4e6, 0.71
    k = elastic.foundation_modulus(ei, L)
    assert elastic.characteristic_length(ei, k) == pytest.approx(L)
    assert elastic.support_stiffness(ei, L, 0.6) == pytest.approx(0.6 * k)
    assert elastic.rail_stiffness(ei, L) == pytest.approx(2 * k * L)


def _modulated_foundation_change(x_m, load_at_m, ei, k, eps, spacing, phase):
    """The change of deflection [m] that the support's modulation, k to
    k (1 + eps cos(2 pi y / a + phase)), makes under 1 N at ``load_at_m``, on
    a long beam by finite differences (clamped far ends): solved for the
    change itself, (K + eps C) d = -eps C w0, which a difference of two
    deflections would lose to rounding."""
    from scipy.sparse import diags
    from scipy.sparse.linalg import spsolve
    h = x_m[1] - x_m[0]
    n = x_m.size
    beam = ei / h ** 4 * diags([1.0, -4.0, 6.0, -4.0, 1.0], [-2, -1, 0, 1, 2], shape=(n, n)) \
        + diags(np.full(n, k))
    modulation = diags(k * np.cos(2 * np.pi * x_m / spacing + phase))
    load = np.zeros(n)
    load[np.argmin(np.abs(x_m - load_at_m))] = 1.0 / h
    w0 = spsolve(beam.tocsc(), load)
    return spsolve((beam + eps * modulation).tocsc(), -eps * (modulation @ w0))


def test_sleeper_bend_shape_is_the_first_order_change_of_a_beam_on_a_modulated_support():
    ei, L, a, eps, phase = T1["ei"], 0.8, 0.6, 1e-3, 0.7
    k = elastic.foundation_modulus(ei, L)
    x = np.arange(-20.0, 20.0 + 1e-9, 0.004)
    sensor = np.argmin(np.abs(x - 0.132))
    for load_at in (0.132, 0.52, -0.9, 1.7):
        change = _modulated_foundation_change(x, load_at, ei, k, eps, a, phase)[sensor]
        R = elastic.sleeper_bend_shape(load_at - x[sensor], L, a)
        first_order = -eps / 2 / (2 * k * L) * np.real(np.exp(1j * (2 * np.pi * x[sensor] / a + phase)) * R)
        # the second order is eps times smaller (0.6 % here; 5 % at eps = 0.01)
        assert change == pytest.approx(first_order, rel=0.01)


def test_sleeper_bend_shape_closed_form_against_quadrature_and_its_limit():
    for L, a in [(0.9, 0.65), (0.3, 0.3 * np.pi), (1.2, 0.45)]:     # a = pi L: the singular stretch
        u = np.linspace(-40 * L, 40 * L, 200001)
        for x in (-1.3, 0.0, 0.37, 2.1):
            integrand = elastic.shape_function(u, L) * elastic.shape_function(u - x, L) * np.exp(2j * np.pi * u / a)
            quadrature = np.sum(integrand) * (u[1] - u[0]) / L
            assert elastic.sleeper_bend_shape(x, L, a) == pytest.approx(quadrature, rel=1e-8, abs=1e-12)
    x = np.linspace(-2.0, 2.0, 41)
    np.testing.assert_allclose(elastic.sleeper_bend_shape(-x, 0.8, 0.6),
                               np.conj(elastic.sleeper_bend_shape(x, 0.8, 0.6)))
    # for L >> a: 8 (qL)^-4 eta(x) (1 + e^{iqx}), the misfit falling as a / L
    a = 0.6
    for ratio, misfit in [(1.5, 0.36), (6.0, 0.087), (12.0, 0.043)]:
        L = ratio * a
        x = np.linspace(-3 * L, 3 * L, 2001)
        eta = elastic.shape_function(x, L)
        limit = 8.0 / (2 * np.pi * ratio) ** 4 * eta * (1.0 + np.exp(2j * np.pi * x / a))
        R = elastic.sleeper_bend_shape(x, L, a)
        M = np.column_stack([eta * np.exp(2j * np.pi * x / a), eta])
        c = np.linalg.lstsq(M, R, rcond=None)[0]
        assert np.linalg.norm(M @ c - R) / np.linalg.norm(R) == pytest.approx(misfit, rel=0.05)
        if ratio == 12.0:
            np.testing.assert_allclose(M @ c, limit, atol=0.01 * np.abs(limit).max())
