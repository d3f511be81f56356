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


def sleeper_bend_shape(x, L, spacing):
    r"""The elastic line's first-order change over a support that varies at the sleeper spacing.

    A foundation modulus k (1 + eps cos(2 pi y / a + psi)), the harmonic at
    the spacing a of discrete supports, changes the deflection at the sensor
    x_s under a load F at x_s + x by, to first order in eps,

    .. math:: \delta z = -\frac{\epsilon}{2}\,\frac{F}{2kL}\,
              \mathrm{Re}\left[e^{i(2\pi x_s/a + \psi)} R(x)\right], \qquad
              R(x) = \frac{1}{L}\int \eta(u)\,\eta(u - x)\,e^{2\pi i u/a}\,du:

    the load's line, Eq. (9), pressing on the varying support, seen at the
    sensor through the line of a unit load there (the beam's Green's
    function, [2]). Closed form over the three stretches before the sensor,
    between sensor and load and beyond the load, from
    eta(u) = Re[(1 - i) e^{(-1 + i)|u|/L}]; R(-x) = conj R(x).

    For L >> a it tends to the line modulated at the load's place among the
    sleepers, eta(x) e^{2 pi i x / a}, plus the line scaled by the sensor's
    place, each times a constant; at the L / a of track (1 to 2) it does not:
    the modulated line fitted to R finds a spacing 5-15 % too long.

    Parameters
    ----------
    x : array_like
        Load minus sensor position [m].
    L : float
        Characteristic length [m].
    spacing : float
        Sleeper spacing a [m].

    Returns
    -------
    numpy.ndarray
        R [-], complex.
    """
    x = np.asarray(x, dtype=float)
    s = np.abs(x)
    iq = 2j * np.pi / spacing
    # eta(u) = (1/2) sum_p c_p exp(m_p |u|); on each stretch the integral is
    # a sum of exp(m_load s) and exp((m_sensor + iq) s): four waves in all
    terms = ((1.0 - 1.0j, (-1.0 + 1.0j) / L), (1.0 + 1.0j, (-1.0 - 1.0j) / L))
    weights, linear = {}, {}        # of exp(lambda s), and of s exp(lambda s)
    for c_sensor, m_sensor in terms:
        for c_load, m_load in terms:
            c = c_sensor * c_load
            z = m_sensor - m_load + iq                 # the stretch between them; 0 where a = pi L
            out = m_sensor + iq
            weights[m_load] = weights.get(m_load, 0.0) + c / (iq - m_sensor - m_load)   # before
            weights[out] = weights.get(out, 0.0) - c / (m_sensor + m_load + iq)         # beyond
            if z == 0:
                linear[m_load] = linear.get(m_load, 0.0) + c
            else:
                weights[out] += c / z
                weights[m_load] -= c / z
    # two exponentials make the four: exp(m_2 s) = conj(exp(m_1 s)) for real s
    decay, turn = np.exp(terms[0][1] * s), np.exp(iq * s)
    waves = {terms[0][1]: decay, terms[1][1]: np.conj(decay)}
    waves.update({m + iq: w * turn for m, w in list(waves.items())})
    total = sum(w * waves[m] for m, w in weights.items())
    total = total + sum(w * s * waves[m] for m, w in linear.items())
    R = total / (4.0 * L)
    return np.where(x >= 0, R, np.conj(R))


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
