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
