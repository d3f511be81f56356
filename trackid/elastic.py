"""Elastic line of a rail on an elastic (Winkler) foundation, Eq. (7)-(9).

Pure functions of the static point-load solution that the identification of
Eq. (10) is built on. SI units throughout: m, N, N/m, N/m^2, N m^2.

References
----------
.. [1] Experimental investigation of the dynamic behavior of railway track with
   sleeper voids, Eq. (7)-(9) (``seeds/000``).
.. [2] Hetenyi, M. (1946). Beams on Elastic Foundation. University of Michigan
   Press (the textbook form z = F/(2kL) eta used here).
"""
import numpy as np

#: Decay lengths beyond which a line of Eq. (9) (or a packet dying as
#: exp(-|t|/T)) is left out of a sum: its envelope is below e^-32 (1e-14) of its peak.
NEGLIGIBLE_DECAY_LENGTHS = 32.0


def shape_function(x, L):
    r"""Shape function of the elastic line, Eq. (9).

    .. math:: \eta(x) = e^{-|x|/L}\,(\cos|x|/L + \sin|x|/L)

    Parameters
    ----------
    x : array_like
        Distance from the load, x - x_F [m].
    L : float or array_like
        Characteristic length [m].

    Returns
    -------
    numpy.ndarray
        eta [-], 1 under the load, first zero at |x| = 3 pi L / 4.
    """
    u = np.abs(np.asarray(x, dtype=float)) / L
    return np.exp(-u) * (np.cos(u) + np.sin(u))


def characteristic_length(ei, k):
    r"""Characteristic length L = (4 EI / k)^{1/4}, Eq. (8).

    Eq. (8) is printed with the support stiffness per sleeper s_z; it is
    dimensionally consistent with the foundation modulus k = s_z / a, which is
    what this function takes (see DESIGN.md section 1).

    Parameters
    ----------
    ei : float
        Bending stiffness of one rail [N m^2].
    k : float or array_like
        Foundation modulus per rail [N/m^2].

    Returns
    -------
    float or numpy.ndarray
        L [m].
    """
    return (4.0 * ei / np.asarray(k, dtype=float)) ** 0.25


def foundation_modulus(ei, L):
    """Foundation modulus k = 4 EI / L^4 [N/m^2], the inverse of Eq. (8)."""
    return 4.0 * ei / np.asarray(L, dtype=float) ** 4


def rail_stiffness(ei, L):
    """Rail-level track stiffness k_r = F / z(0) = 2 k L = 8 EI / L^3 [N/m].

    This is what the toolkit calls *track stiffness* (DESIGN.md section 2).
    """
    return 8.0 * ei / np.asarray(L, dtype=float) ** 3


def support_stiffness(ei, L, sleeper_spacing):
    """Support stiffness per sleeper s_z = k a [N/m] for sleeper spacing a [m]."""
    return foundation_modulus(ei, L) * sleeper_spacing


def peak_deflection(force, ei, L):
    r"""Deflection under a single load, :math:`\hat z` of Eq. (7) [m].

    .. math:: \hat z = \frac{F}{2 k L} = \frac{F L^3}{8 EI}

    Parameters
    ----------
    force : float or array_like
        Wheel load on the rail [N].
    ei : float
        Bending stiffness of the rail [N m^2].
    L : float or array_like
        Characteristic length [m].
    """
    return np.asarray(force, dtype=float) * np.asarray(L, dtype=float) ** 3 / (8.0 * ei)


def deflection(x, load_positions, loads, ei, L):
    """Rail deflection under several point loads by superposition, Eq. (7).

    Parameters
    ----------
    x : array_like
        Points along the rail [m].
    load_positions : array_like
        Positions of the loads [m].
    loads : array_like
        Wheel loads [N], positive downward.
    ei : float
        Bending stiffness [N m^2].
    L : float
        Characteristic length [m].

    Returns
    -------
    numpy.ndarray
        Deflection at ``x`` [m], positive downward.
    """
    x = np.asarray(x, dtype=float)
    xf = np.asarray(load_positions, dtype=float)
    f = np.asarray(loads, dtype=float)
    eta = shape_function(x[..., None] - xf, L)
    return eta @ peak_deflection(f, ei, L)
