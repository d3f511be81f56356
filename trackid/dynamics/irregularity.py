"""Geometry excitation z_E(x) of Eq. (3): vertical track irregularity profiles.

A :class:`Profile` is a tabulated z_E(x) [m] (positive where it raises the
wheel) interpolated by a C^2 cubic spline: a rigidly coupled wheel follows the
profile, and a piecewise-linear profile would kick it at every kink.

Random profiles come from the vertical-profile spectrum of the US Federal
Railroad Administration in the form of ``seeds/004`` Eq. (4.54) and Table 4.1,

.. math:: S_v(\\Omega) = \\frac{k A_v \\Omega_c^2}{\\Omega^2 (\\Omega^2 + \\Omega_c^2)}
          \\quad [\\mathrm{cm^2/(rad/m)}],

with the roughness constant A_v [cm^2 rad/m], the cut-off Omega_c = 0.8245 rad/m
and the factor k = 0.25 of the thesis, synthesised as a sum of harmonics with
random phases (Eq. 4.55-4.59, by inverse FFT) over wavelengths 0.5-50 m.
"""
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

#: A_v [cm^2 rad/m] of the US vertical profile spectrum, track levels 1-6,
#: seeds/004 Table 4.1 (level 6 is the best track).
US_ROUGHNESS_CM2_RAD_PER_M = {1: 1.2107, 2: 1.0181, 3: 0.6816, 4: 0.5376, 5: 0.2095, 6: 0.0339}
#: Cut-off wavenumber Omega_c of the US spectrum [rad/m], seeds/004 Table 4.1.
US_CUTOFF_RAD_PER_M = 0.8245
#: Factor k of Eq. (4.54) (0.25-1.0; seeds/004 uses 0.25).
US_SAFETY_FACTOR = 0.25


@dataclass(frozen=True, eq=False)
class Profile:
    """A vertical profile z_E(x) [m] from samples, C^2 cubic-spline interpolated.

    Outside the sampled range the profile is 0 (the track is perfect there);
    give samples that start and end at 0 for a smooth join.

    Parameters
    ----------
    x_m : array_like
        Increasing sample positions [m].
    z_m : array_like
        Profile at the samples [m], positive where it raises the wheel.
    """

    x_m: np.ndarray
    z_m: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "x_m", np.asarray(self.x_m, float))
        object.__setattr__(self, "z_m", np.asarray(self.z_m, float))
        object.__setattr__(self, "_spline", CubicSpline(self.x_m, self.z_m, bc_type="natural"))

    def __call__(self, x, nu=0):
        """z_E(x) [m], or its ``nu``-th derivative [m/m^nu]."""
        x = np.asarray(x, float)
        inside = (x >= self.x_m[0]) & (x <= self.x_m[-1])
        return np.where(inside, self._spline(np.clip(x, self.x_m[0], self.x_m[-1]), nu), 0.0)


def us_psd(wavenumber_rad_m, level):
    """Vertical profile PSD of the US track classes, seeds/004 Eq. (4.54).

    Parameters
    ----------
    wavenumber_rad_m : array_like
        Spatial angular frequency Omega [rad/m], > 0.
    level : int
        Track level 1-6 (6 is the best).

    Returns
    -------
    numpy.ndarray
        S_v [m^2/(rad/m)] (converted from the table's cm^2).
    """
    if level not in US_ROUGHNESS_CM2_RAD_PER_M:
        raise ValueError(f"US track level must be one of 1-6, got {level!r}")
    om = np.asarray(wavenumber_rad_m, float)
    a, oc = US_ROUGHNESS_CM2_RAD_PER_M[level], US_CUTOFF_RAD_PER_M
    return 1e-4 * US_SAFETY_FACTOR * a * oc**2 / (om**2 * (om**2 + oc**2))


def random_profile(level, *, start_m, end_m, seed, dx_m=0.05, wavelength_m=(0.5, 50.0)):
    """A random vertical profile with the US spectrum of ``level`` (Eq. 4.55-4.59).

    z(x) = sum_k sqrt(2 S_v(Omega_k) dOmega) cos(Omega_k x + phi_k), with
    Omega_k the DFT wavenumbers of the record within the wavelength band and phases phi_k uniform
    on [0, 2 pi) from ``numpy.random.default_rng(seed)``. A half-cosine taper of
    one longest wavelength at each end (or a quarter of the length, if shorter)
    brings the profile to 0 there.

    Parameters
    ----------
    level : int
        US track level 1-6.
    start_m, end_m : float
        Extent of the profile [m].
    seed : int or numpy.random.Generator
        Source of the random phases (explicit: same seed, same profile).
    dx_m : float
        Sample spacing [m], well below the shortest wavelength.
    wavelength_m : tuple of float
        (shortest, longest) wavelength [m].

    Returns
    -------
    Profile
    """
    lam_min, lam_max = wavelength_m
    if dx_m > lam_min / 4:
        raise ValueError(f"dx_m = {dx_m} m does not resolve the shortest wavelength {lam_min} m")
    rng = np.random.default_rng(seed)
    x = np.arange(start_m, end_m + 0.5 * dx_m, dx_m)
    # harmonics on the grid of the discrete Fourier transform of the record
    # (at least one longest wavelength long), summed by an inverse real FFT
    n = max(x.size, int(np.ceil(lam_max / dx_m)))
    om = 2 * np.pi * np.fft.rfftfreq(n, dx_m)
    band = (om >= 2 * np.pi / lam_max) & (om <= 2 * np.pi / lam_min)
    amp = np.zeros(om.size)
    amp[band] = np.sqrt(2 * us_psd(om[band], level) * (om[1] - om[0]))
    phase = rng.uniform(0, 2 * np.pi, om.size)
    z = np.fft.irfft(0.5 * n * amp * np.exp(1j * phase), n)[:x.size]
    length = x[-1] - x[0]
    taper = min(lam_max, 0.25 * length)
    s = np.clip(np.minimum(x - x[0], x[-1] - x) / taper, 0, 1)
    return Profile(x, z * np.sin(0.5 * np.pi * s) ** 2)


def dipped_joint(*, centre_m, depth_m, length_m, dx_m=0.01):
    """A dip in the rail's running surface (a dipped joint or weld): a cosine trough.

    z(x) = -d/2 (1 + cos(2 pi (x - x_c) / l)) for |x - x_c| <= l/2, else 0:
    depth d, length l, zero slope at both ends; its steepest slope, pi d / l,
    is the dip's angle (a few mrad on dipped welds, 10-20 on worn joints).

    Parameters
    ----------
    centre_m, depth_m, length_m : float
        x_c [m], d [m] (> 0 lowers the wheel) and l [m].
    dx_m : float
        Sample spacing of the tabulated profile [m].

    Returns
    -------
    Profile
    """
    if depth_m < 0 or length_m <= 4 * dx_m:
        raise ValueError(f"a dip needs depth >= 0 and a length above {4 * dx_m} m, "
                         f"got depth {depth_m} m, length {length_m} m")
    x = centre_m + np.arange(-0.5 * length_m - 5 * dx_m, 0.5 * length_m + 5.5 * dx_m, dx_m)
    inside = np.abs(x - centre_m) <= 0.5 * length_m
    z = np.where(inside, -0.5 * depth_m * (1 + np.cos(2 * np.pi * (x - centre_m) / length_m)), 0.0)
    return Profile(x, z)
