"""Closed-form steady state of a constant load moving on a damped Winkler beam.

For an infinite Euler-Bernoulli beam on a viscoelastic Winkler foundation,
Eq. (2) of ``seeds/000`` without voids, under a force F moving at constant
speed v, the deflection is steady in the moving frame xi = x - v t (Fryba):

.. math:: EI W'''' + \\bar m v^2 W'' - \\bar\\eta v W' + \\bar k W = F \\delta(\\xi).

Its Fourier transform gives W(xi) = (F / 2 pi) int e^{i kappa xi} / D(kappa) dkappa
with D = EI kappa^4 - m v^2 kappa^2 - i eta v kappa + k, evaluated exactly by
residues at the four roots of D. Damping makes the basin asymmetric, its
deepest point trailing the load. At v = 0 this is the elastic line of Eq. (7)-(9).

References
----------
.. [1] Fryba, L. (1999). Vibration of Solids and Structures under Moving Loads,
   3rd ed., Thomas Telford, ch. 6.
"""
import numpy as np


def critical_speed(ei, modulus, mass_per_length):
    """Critical speed of a beam on a Winkler foundation v_cr = (4 k EI / m^2)^{1/4} [m/s].

    The speed at which the undamped steady state has no bounded solution:
    D(kappa) then has a double real root.
    """
    return (4.0 * modulus * ei / mass_per_length**2) ** 0.25


def _roots(speed, ei, mass_per_length, modulus, damping):
    """The four roots kappa of D(kappa) [1/m]; none may lie on the real axis."""
    roots = np.roots([ei, 0.0, -mass_per_length * speed**2, -1j * damping * speed, modulus])
    if np.any(np.abs(roots.imag) < 1e-12 * np.abs(roots)):
        raise ValueError("a root of D lies on the real axis: undamped at or above critical speed")
    return roots


def decay_length(*, speed, ei, mass_per_length, modulus, damping):
    """Distance over which the steady state's envelope falls by e on its slower side [m].

    Ahead of and behind the load W(xi) is a sum of exp(i kappa xi) over the
    roots of D in one half-plane each: the root nearest the real axis sets
    the slowest decay, 1 / min |Im kappa| (L of Eq. (8) at v = 0). Arguments
    as for :func:`steady_state_deflection`.
    """
    return float(1.0 / np.min(np.abs(_roots(speed, ei, mass_per_length, modulus, damping).imag)))


def steady_state_deflection(xi, *, force, speed, ei, mass_per_length, modulus, damping):
    """Deflection under a constant moving load in the moving frame [m], positive downward.

    Parameters
    ----------
    xi : array_like
        Distance from the load, x - v t [m]; positive ahead of the load.
    force : float
        Load [N], positive downward.
    speed : float
        Speed v [m/s], >= 0.
    ei : float
        Bending stiffness [N m^2].
    mass_per_length : float
        m [kg/m].
    modulus : float
        Foundation modulus k [N/m^2].
    damping : float
        Foundation damping eta [N s/m^2]; > 0 unless speed is below critical.

    Returns
    -------
    numpy.ndarray
        W(xi) [m].
    """
    xi = np.asarray(xi, float)
    roots = _roots(speed, ei, mass_per_length, modulus, damping)
    d_prime = 4 * ei * roots**3 - 2 * mass_per_length * speed**2 * roots - 1j * damping * speed
    up = roots.imag > 0
    # xi > 0: close the contour in the upper half-plane; xi < 0: in the lower one
    ahead = 1j * np.exp(1j * np.multiply.outer(np.maximum(xi, 0), roots[up])) @ (1 / d_prime[up])
    behind = -1j * np.exp(1j * np.multiply.outer(np.minimum(xi, 0), roots[~up])) @ (1 / d_prime[~up])
    return force * np.where(xi >= 0, ahead, behind).real
