"""The passage of a train over the sensor: axles, direction, speed, windows.

The record is a function of time; Eq. (10) is written in positions along the
rail. The passage maps one to the other: the axles are found as the peaks of
the deflection record, matched to the train's axle pattern ("the axle distance
for the identification of train velocity", seeds/000 Section 4), and the
matched times give direction, speed and a constant acceleration. Where no
peak pattern matches (a rail that rings over a long void as strongly as the
wheels press it), the train's elastic lines are correlated with the record
instead. Positions are measured along the direction of travel.
"""
from dataclasses import dataclass, replace
from functools import partial

import numpy as np
import pandas as pd
from scipy import optimize, signal

from .elastic import NEGLIGIBLE_DECAY_LENGTHS, shape_function
from .record import RecordError

#: Half-width of the fit windows in multiples of L: the first zero of eta,
#: 3 pi / 4, bounds the loaded part of the elastic line ("the elastic line
#: length around the loading points", seeds/000 Section 4).
WINDOW_DEFAULT = 3.0 * np.pi / 4.0

#: A detected peak and a predicted axle pass match when they are this close [m].
#: Over a void the deflection peaks of the axles entering it lie up to 0.5 m
#: off the axle (the dynamic model shows it); bogie axles are 1.8 m or more apart.
MATCH_TOLERANCE_M = 0.6
#: A peak that no axle explains counts against the match when it is at least
#: half as high as the matched peaks and this far from every axle [m]. Lower
#: maxima (a voided span ringing after the bogie), split peaks and the
#: disturbance where a wheel closes a void, up to about 2 m ahead of the axle
#: (seeds/000 Fig. 5a and 9a), are tolerated.
UNEXPLAINED_DISTANCE_M = 2.5
#: A maximum whose deeper side falls below the rest line by more than this
#: share of its height above it is a rail swinging through its rest, not an
#: axle: no train's static line lifts the rail by more than e^-pi = 4.3 % of
#: a basin (Eq. 9). A voided span rings so after the last wheel, at +-5 mm
#: and 4-10 Hz, the generator's 5.3 m voids of the crash hunt (cases 250, 486).
RINGING_UPLIFT_SHARE = 0.5
#: Samples before the train from which the rest line is taken.
MIN_REST_SAMPLES = 50

#: Axles each side of a hypothesis' anchor on which it is first scored.
_LOCAL_AXLES = 4

#: Plausible train speeds [m/s]; pattern hypotheses outside are discarded.
SPEED_RANGE_M_S = (1.0, 120.0)
#: Largest plausible acceleration or braking over a passage [m/s^2]: twice a
#: mainline train's emergency braking (about 1-1.5 m/s^2; a tram's emergency
#: stop with magnetic track brakes and sand reaches 3.5-4.9 m/s^2, measured
#: by salingre.de, and lies outside it). A peak match beyond it has taken
#: other peaks for axles (a track grid ringing matched at 34 m/s and
#: 23 m/s^2 against the true 44.7 m/s, development seed 29 of the hidden
#: track-grid records). The fit of Eq. (10) and the speed-change extension
#: bound the acceleration by it too.
MAX_ACCELERATION_M_S2 = 3.0


@dataclass(frozen=True)
class AxlePeaks:
    """Deflection maxima found in a record.

    Attributes
    ----------
    time_s : numpy.ndarray
        Peak times, refined between samples [s].
    height_m : numpy.ndarray
        Deflection at the peak [m].
    prominence_m : numpy.ndarray
        Peak prominence [m].
    noise_m : float
        Robust estimate of the white-noise level of the record [m].
    base_m : numpy.ndarray, optional
        The deeper of the troughs each side of each peak, down to its
        neighbours (or the record's ends), in the smoothed record [m].
    smoothed : tuple of numpy.ndarray, optional
        The smoothed record the peaks were found on: time [s], deflection [m].
    """

    time_s: np.ndarray
    height_m: np.ndarray
    prominence_m: np.ndarray
    noise_m: float
    base_m: np.ndarray = None
    smoothed: tuple = None

    def rings(self, passage):
        """Which peaks swing through the rest line by ``RINGING_UPLIFT_SHARE``
        of their height: maxima of a ringing rail, not axles. The rest line is
        the smoothed record's median before the train of ``passage`` arrives
        (:func:`zero_line_sides`); with fewer than ``MIN_REST_SAMPLES`` there,
        no peak is said to ring."""
        if self.smoothed is None:
            return np.zeros(self.time_s.size, bool)
        t, zs = self.smoothed
        before, _ = zero_line_sides(zs, passage.relative_positions(t))
        if before.sum() < MIN_REST_SAMPLES:
            return np.zeros(self.time_s.size, bool)
        rest = float(np.median(zs[before]))
        return rest - self.base_m > RINGING_UPLIFT_SHARE * (self.height_m - rest)


@dataclass(frozen=True)
class Passage:
    """Kinematics of the train over the sensor.

    The distance travelled since the first axle passed the sensor at
    ``t_ref_s`` is s(t) = v (t - t_ref) + a (t - t_ref)^2 / 2.

    Attributes
    ----------
    direction : str
        ``"forward"`` when the catalogue's front vehicle passes first,
        ``"reverse"`` when the train runs rear end first.
    axle_order : numpy.ndarray
        Catalogue index of each axle in the order they pass the sensor.
    offsets_m : numpy.ndarray
        Distance of each passing axle behind the first one [m], passage order.
    t_ref_s : float
        Time the first axle passes the sensor [s].
    speed_m_s : float
        Speed at ``t_ref_s`` [m/s].
    acceleration_m_s2 : float
        Constant acceleration over the passage [m/s^2], negative when braking.
    peak_time_s : numpy.ndarray
        Time of the deflection peak matched to each axle (NaN: none) [s].
    timing_rms_m : float
        RMS distance between matched peaks and the fitted axle passes [m].
    speed_source : str
        ``"pattern"`` (from the axle times) or ``"given"``.
    ambiguous_direction : bool
        True when both directions match the peaks equally well.
    matched_as : str
        ``"axles"``, ``"bogies"`` when the peaks of close axles had merged
        and the bogie centres were matched instead (``peak_time_s`` is then
        NaN for the axles of merged bogies), or ``"template"`` when no peak
        pattern matched and the train's elastic lines were correlated with
        the record (:func:`match_train_template`; no peak is matched and
        ``timing_rms_m`` is NaN).
    ringing_peaks : int
        Maxima as tall as the axles' that no axle explains, left out as a
        ringing rail's (:meth:`AxlePeaks.rings`; :func:`find_passage`'s last
        resort).
    """

    direction: str
    axle_order: np.ndarray
    offsets_m: np.ndarray
    t_ref_s: float
    speed_m_s: float
    acceleration_m_s2: float
    peak_time_s: np.ndarray
    timing_rms_m: float
    speed_source: str
    ambiguous_direction: bool = False
    matched_as: str = "axles"
    ringing_peaks: int = 0

    @property
    def n_matched(self):
        return int(np.sum(np.isfinite(self.peak_time_s)))

    def distance(self, t):
        """Distance travelled since the first axle passed the sensor [m]."""
        dt = np.asarray(t, dtype=float) - self.t_ref_s
        return self.speed_m_s * dt + 0.5 * self.acceleration_m_s2 * dt ** 2

    def axle_times(self, sensor_x_m=0.0):
        """Time each axle (passage order) is over a sensor at ``sensor_x_m`` [s].

        ``t_ref_s`` refers to the sensor at x = 0; positions are positive in the
        direction of travel.
        """
        return _time_at_distance(self.offsets_m + sensor_x_m, self.t_ref_s, self.speed_m_s,
                                 self.acceleration_m_s2)

    def relative_positions(self, t, sensor_x_m=0.0):
        """Sensor position relative to each axle, x_sensor - x_axle [m].

        Positive while the axle is still approaching the sensor.

        Returns
        -------
        numpy.ndarray
            Shape ``(len(t), n_axles)``, axles in passage order.
        """
        return (self.offsets_m[None, :] + sensor_x_m) - self.distance(t)[:, None]


def _time_at_distance(d, t_ref, v, a):
    d = np.asarray(d, dtype=float)
    if abs(a) < 1e-12:
        return t_ref + d / v
    disc = np.maximum(v * v + 2.0 * a * d, 0.0)
    return t_ref + 2.0 * d / (v + np.sqrt(disc))


def noise_level(z):
    """Robust white-noise level of a sampled signal [same unit as z].

    The first difference of a record sampled at kHz rates is dominated by the
    noise; its median absolute deviation gives sigma without being biased by
    the deflection basins.
    """
    d = np.diff(z[np.isfinite(z)])
    if d.size < 2:
        return 0.0
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / np.sqrt(2.0))


def quiet_samples(t, z, rel, *, clearance_m=8.0):
    """The samples that carry only the sensor's noise, each part with its straight line removed.

    The samples before the first axle comes within ``clearance_m`` carry only
    the sensor's noise (white, mains hum, quantisation); between and after the
    axles a voided rail may still ring. A straight line is removed so that a
    slow drift does not count as noise. With fewer than 200 such samples the
    tail after the train is used as well.

    Returns
    -------
    list of (numpy.ndarray, numpy.ndarray)
        (times [s], detrended deflection [as z]) per part of at least 200 samples.
    """
    ok = np.isfinite(z)
    lead = ok & (rel[:, 0] > clearance_m)
    tail = ok & (rel[:, -1] < -clearance_m)
    parts = [np.flatnonzero(lead)] + ([np.flatnonzero(tail)] if lead.sum() < 200 else [])
    return [(t[i], z[i] - np.polyval(np.polyfit(t[i], z[i], 1), t[i])) for i in parts if i.size >= 200]


def noise_model(quiet, *, lag=1, fallback_m=0.0):
    """Noise level [as z] and lag-``lag`` autocorrelation of a record, from its
    :func:`quiet_samples` ``quiet``; ``fallback_m`` with no correlation where it has none."""
    res = [q for _, q in quiet]
    if not res:
        return fallback_m, 0.0
    rho = float(np.mean([q[lag:] @ q[:-lag] / max(q @ q, 1e-300) for q in res]))
    return float(np.std(np.concatenate(res))), rho


#: Largest ratio of the noise read from the quiet samples to the record's
#: sample-to-sample noise level for the quiet samples to count as quiet [-]:
#: 0.18-2.0 on 324 hidden-cause records of seeds 500-524 at 5 um (median
#: 0.97; the highest where the ground moves before the train, in base-motion
#: records); 72 where a fit timed the train a bogie late and the samples
#: before its first axle carried the real first bogie (hanging-sleeper seed
#: 505 before session 27's passage check: 1.59 mm against 0.022 mm).
MAX_QUIET_TO_DIFFERENCE_NOISE = 10.0


def sensor_noise_level(t, z, rel, *, clearance_m=8.0):
    """Noise level of a sensor's record [as z]: the RMS a residual holds where the model is right.

    The scatter of the :func:`quiet_samples`, which holds the sensor's noise
    whatever its colour (white, mains hum, quantisation, noise a
    conditioner's low-pass filter has shaped), and at least
    :func:`noise_level`, which sees the white noise only: a 100 Hz low-pass
    leaves a fifth of the scatter in the sample-to-sample differences (the
    bundled ``domino_reference.csv`` filtered so: 0.8 against 3.5 um), and a
    50 Hz hum hardly moves samples 1/2400 s apart. Without quiet samples, or
    where they scatter by more than ``MAX_QUIET_TO_DIFFERENCE_NOISE`` times
    :func:`noise_level` (they carry a deflection: a passage timed too late),
    :func:`noise_level` alone.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s].
    z : numpy.ndarray
        Deflection, NaN where not usable.
    rel : numpy.ndarray
        Sensor position relative to each axle (n_samples, n_axles) [m],
        :meth:`Passage.relative_positions`.

    Returns
    -------
    float
        The noise level [as z].
    """
    white = noise_level(z)
    scatter = noise_model(quiet_samples(t, z, rel, clearance_m=clearance_m))[0]   # 0 without any
    return white if scatter > MAX_QUIET_TO_DIFFERENCE_NOISE * white else max(white, scatter)


def effective_fraction(rho):
    """n_eff / n = (1 - rho) / (1 + rho) for AR(1) noise of lag-1 correlation rho."""
    rho = float(np.clip(rho, 0.0, 0.99))
    return (1 - rho) / (1 + rho)


def zero_line_sides(z, rel, *, clearance_m=8.0):
    """Masks of the finite samples before the first axle comes within
    ``clearance_m`` and after the last has left it (the zero line's two sides)."""
    ok = np.isfinite(z)
    return ok & (rel[:, 0] > clearance_m), ok & (rel[:, -1] < -clearance_m)


def zero_line_change(z, rel, *, clearance_m=8.0, min_samples=200):
    """The zero line after the train minus the one before: (change, standard error) [as z].

    The means of the two sides (:func:`zero_line_sides`); the standard error
    is that of the two means under the samples' own lag-1 correlation. NaN
    where either side has fewer than ``min_samples``.
    """
    sides = [z[m] for m in zero_line_sides(z, rel, clearance_m=clearance_m)]
    if min(s.size for s in sides) < min_samples:
        return float("nan"), float("nan")
    var = []
    for s in sides:
        d = s - s.mean()
        var.append(np.var(s) / (s.size * effective_fraction(lag1_correlation(d))))
    return float(sides[1].mean() - sides[0].mean()), float(np.sqrt(sum(var)))


def zero_line_slopes(t, z, rel, *, clearance_m=8.0, min_samples=200):
    """The zero line's slope before and after the train: ((slope, se), (slope, se)) [z per s].

    A straight line fitted to each side (:func:`zero_line_sides`); the
    standard error is the least-squares one under the line's residual's own
    lag-1 correlation. A step of the sensor leaves both sides level, a drift
    keeps them moving. NaN for a side of fewer than ``min_samples``.
    """
    out = []
    for m in zero_line_sides(z, rel, clearance_m=clearance_m):
        if m.sum() < min_samples:
            out.append((float("nan"), float("nan")))
            continue
        dt = t[m] - t[m].mean()
        dz = z[m] - z[m].mean()
        slope = float(dt @ dz / (dt @ dt))
        r = dz - slope * dt
        var = (r @ r) / (r.size - 2) / (dt @ dt) / effective_fraction(lag1_correlation(r))
        out.append((slope, float(np.sqrt(var))))
    return tuple(out)


def lag1_correlation(d):
    """Lag-1 autocorrelation of the zero-mean series ``d`` [-]."""
    return float(d[1:] @ d[:-1] / max(d @ d, 1e-300))


#: A sample this many noise levels off the running median of its neighbours is a spike.
SPIKE_NOISE_LEVELS = 8.0


def isolated_spikes(z, usable, *, threshold=SPIKE_NOISE_LEVELS, width=5):
    """Samples that jump off their neighbours and back: electrical spikes, not deflection.

    One sample, or two in a row, that lies more than ``threshold`` noise
    levels (:func:`noise_level` of the usable samples) off the running median
    of the ``width`` samples about it and as far off the straight lines that
    the two samples before it and the two after it continue to it, on the
    same side. A deflection basin changes over many samples (L / v at 45 m/s
    is 37 samples at 2.4 kHz, 8 at 500 Hz): where a coarsely sampled basin or
    the cusp of a void's closing moves the running median, the signal still
    continues its slopes from either side.

    Parameters
    ----------
    z : numpy.ndarray
        Deflection [m].
    usable : numpy.ndarray of bool
        Samples that may be fitted; only these are tested.
    threshold : float
        Noise levels [-].
    width : int
        Samples of the running median (odd).

    Returns
    -------
    numpy.ndarray of bool
        True at the spikes.
    """
    zu = np.where(usable, z, np.nan)
    limit = threshold * noise_level(zu[usable])
    spikes = np.zeros(z.size, bool)
    if not limit > 0:
        return spikes
    med = pd.Series(zu).rolling(width, center=True, min_periods=3).median().to_numpy()
    off = np.flatnonzero(np.abs(zu - med) > limit)
    # runs of one or two samples off the median, and off the straight lines the
    # two samples on either side continue them by (a cusp of the signal is not)
    for run in np.split(off, np.flatnonzero(np.diff(off) > 1) + 1):
        if not 1 <= run.size <= 2 or run[0] < 2 or run[-1] > z.size - 3:
            continue
        a, b = run[0], run[-1]
        left = zu[a] - (2 * zu[a - 1] - zu[a - 2])
        right = zu[b] - (2 * zu[b + 1] - zu[b + 2])
        if abs(left) > limit and abs(right) > limit and np.sign(left) == np.sign(right):
            spikes[run] = True
    return spikes


def check_downward_positive(z, valid, source="<record>", channel="deflection"):
    """Refuse a channel whose loaded excursions point upward.

    Deflection is positive downward (DESIGN.md section 2); a sensor wired the
    other way shows basins as large negative values. Fitting those would find no
    axles or nonsense, so say what was seen and how to proceed.
    """
    zv = np.asarray(z)[np.asarray(valid) & np.isfinite(z)]
    if zv.size == 0:
        return
    lo, hi = float(np.min(zv)), float(np.max(zv))
    if -lo > 3.0 * max(hi, 0.0) and -lo > 20.0 * noise_level(zv):
        raise RecordError(
            f"{source}: channel '{channel}': the largest excursions are upward "
            f"(min {lo * 1e3:.3f} mm, max {hi * 1e3:.3f} mm); expected deflection positive "
            "downward. If the sensor counts downward as negative, use --invert")


def detect_axle_peaks(time, z, valid=None, *, smoothing_s=0.0025, min_relative_prominence=0.15,
                      min_relative_height=0.2, min_snr=8.0):
    """Find the deflection maxima that axles produce.

    Parameters
    ----------
    time : numpy.ndarray
        Sample times [s].
    z : numpy.ndarray
        Deflection [m], positive downward.
    valid : numpy.ndarray of bool, optional
        Samples to use; others are bridged by interpolation for detection only.
    smoothing_s : float
        Half-width of the moving average applied before the search [s]. The
        default 2.5 ms only keeps noise from splitting peaks: it is short
        against any basin (a 1.5 m basin at 120 m/s still lasts 12 ms).
    min_relative_prominence : float
        Peaks less prominent than this share of the median peak prominence are
        not axles (light axles after a locomotive still pass: an empty wagon's
        wheel is about 25 % of a locomotive's).
    min_relative_height : float
        Peaks must rise above the unloaded line (5th percentile of the record)
        by this share of the 90th percentile of the peak heights.
    min_snr : float
        Peaks must also stand this many noise levels out.

    Returns
    -------
    AxlePeaks
    """
    zf = _bridged(time, z, valid)
    if zf is None:
        return AxlePeaks(np.array([]), np.array([]), np.array([]), 0.0)
    sigma = noise_level(zf)
    dt = float(np.median(np.diff(time)))
    width = max(1, int(round(smoothing_s / dt)))
    zs = _moving_average(zf, width)
    idx, props = signal.find_peaks(zs, prominence=max(min_snr * sigma, 1e-9))
    if idx.size == 0:
        return AxlePeaks(np.array([]), np.array([]), np.array([]), sigma)
    prom = props["prominences"]
    # relative to the median, not the maximum: over a void the axles of a bogie
    # stand on a common basin, so their own prominence is a fraction of it
    keep = prom >= min_relative_prominence * np.median(prom)
    # and standing out of the unloaded line: between two bogies the rail rises
    # from the uplift lobes of both back to rest, a maximum that is no axle
    # (the reference is a high quantile: a voided span that rings after the
    # bogie has left adds many low maxima, which must not set the scale)
    height = zs[idx] - np.percentile(zs, 5)
    keep &= height >= min_relative_height * np.percentile(height[keep], 90)
    idx, prom = idx[keep], prom[keep]
    # the troughs between neighbouring peaks (and the record's ends)
    troughs = np.minimum.reduceat(zs, np.r_[0, idx])      # find_peaks' idx are > 0
    base = np.minimum(troughs[:-1], troughs[1:])
    times = np.array([_refine_peak_time(time, zf, i, max(3, 2 * width)) for i in idx])
    return AxlePeaks(times, zf[idx], prom, sigma, base, (np.asarray(time, float), zs))


def _bridged(time, z, valid):
    """The record with unusable samples bridged by interpolation, or None when
    fewer than 10 samples are usable."""
    z = np.asarray(z, dtype=float)
    ok = np.isfinite(z) if valid is None else (np.asarray(valid) & np.isfinite(z))
    return np.interp(time, time[ok], z[ok]) if ok.sum() >= 10 else None


def _moving_average(z, half_width):
    """Centred moving average over 2 half_width + 1 samples."""
    return np.convolve(z, np.ones(2 * half_width + 1) / (2 * half_width + 1), mode="same")


def _refine_peak_time(time, z, i, half):
    """Vertex of a parabola fitted around sample i (sub-sample peak time)."""
    lo, hi = max(0, i - half), min(len(z), i + half + 1)
    t, y = time[lo:hi] - time[i], z[lo:hi]
    if len(t) < 3:
        return float(time[i])
    c2, c1, _ = np.polyfit(t, y, 2)
    if c2 >= 0:
        return float(time[i])
    return float(time[i] + np.clip(-c1 / (2 * c2), t[0], t[-1]))


#: Smoothing widths tried in turn by :func:`find_passage` [s]: the lightest
#: first; heavier ones when wheel bounce on a rough track splits the basins.
SMOOTHING_LADDER_S = (0.0025, 0.008, 0.02)
#: Further smoothings for matching bogie centres only [s]: they average a
#: voided span's ringing (20-40 Hz) away and keep bogies 6 m or more apart.
BOGIE_SMOOTHING_S = (0.05,)


#: Least height of an axle's peak, as a share of the tall peaks', at which
#: :func:`find_passage` looks again where the default 0.2 finds no passage:
#: an empty wagon's wheel carries 0.15-0.25 of a loaded one's or a
#: locomotive's (Sgns: 24.5 of 110 kN, data/trains), and behind them its
#: peaks fall below 0.2 (a Re 460 with four coaches at 0.15 of its wheel
#: load, Sgns wagons at 0.1-0.15 behind a loaded one: test_passage).
LIGHT_VEHICLE_RELATIVE_HEIGHT = 0.1
#: Least prominence of an axle's peak [noise levels] at which
#: :func:`find_passage` looks last, where the light vehicles' peaks match
#: nothing either, against the default 8. The peaks are sought in the record
#: smoothed over 2.5 ms, which takes white noise down 3.6-fold at 2.4 kHz; its
#: own maxima stand about one noise level out. Under 30 um of noise a Re 460
#: with coaches on a stiff track, the reference beam's ground sinking under
#: each bogie, showed its 20 axles 6-8 noise levels out: 7 stood 8 out.
FALLBACK_MIN_SNR = 5.0
#: The peaks :func:`find_passage` tries in turn where the default's match nothing
#: or only doubtfully (:func:`detect_axle_peaks` options).
FALLBACK_PEAK_OPTIONS = ({"min_relative_height": LIGHT_VEHICLE_RELATIVE_HEIGHT},
                         {"min_relative_height": LIGHT_VEHICLE_RELATIVE_HEIGHT,
                          "min_snr": FALLBACK_MIN_SNR})


def find_passage(time, z, valid, axle_positions_m, **match_options):
    """Detect the axles and match them to the train, lightest smoothing first.

    A basin split by dynamics (a wheel bouncing on track irregularity, a void
    closing) yields more peaks than axles at light smoothing; a heavier moving
    average merges them again. The first smoothing at which the pattern
    matches wins, unless the match leaves over ``MAX_TEMPLATE_OUTSIDE`` of the
    deflection outside its axles (:func:`deflection_outside`): then it is a
    candidate among others (Notes), the train's template
    (:func:`match_train_template`) one of them.

    Parameters
    ----------
    time, z, valid : numpy.ndarray
        As for :func:`detect_axle_peaks`.
    axle_positions_m : numpy.ndarray
        As for :func:`match_axle_pattern`.
    **match_options
        Passed to :func:`match_axle_pattern`.

    Returns
    -------
    peaks : AxlePeaks
    passage : Passage

    Notes
    -----
    Where the peaks at the default height match no pattern, or one that
    leaves a bogie out, the candidates are that match, the pattern of the
    peaks detected down to ``LIGHT_VEHICLE_RELATIVE_HEIGHT`` of the tall ones
    (light vehicles behind a heavy one; where those match nothing, down to
    ``FALLBACK_MIN_SNR`` noise levels too: ``FALLBACK_PEAK_OPTIONS``) and the
    train's template, and the one
    whose lines explain most of the record wins (:func:`template_explained`;
    the first of equals). When none is found, the peaks are matched once
    more with the maxima that swing through the rest line
    (:meth:`AxlePeaks.rings`) not counted against a match; failing that, the
    refusal of the lightest smoothing at the default height is raised, with
    :func:`refusal_hints`.
    """
    refusal, peaks, passage, explained = _peak_passage(time, z, valid, axle_positions_m,
                                                       **match_options)
    if passage is not None and explained is None:
        return peaks, passage
    candidates = [] if passage is None else [(explained, peaks, passage)]
    for options in FALLBACK_PEAK_OPTIONS:
        _, peaks, passage, explained = _peak_passage(time, z, valid, axle_positions_m,
                                                     peak_options=options, **match_options)
        if passage is not None:
            explained = template_explained(time, z, valid, passage) if explained is None else explained
            candidates.append((explained, peaks, passage))
            break
    # a rail that rings as strongly as the wheels press it (a long void) leaves
    # no peak pattern at all: the train's whole deflection pattern still fits
    try:
        template = match_train_template(time, z, valid, axle_positions_m, **match_options)
    except RecordError:
        pass
    else:
        candidates.append((template_explained(time, z, valid, template),
                           detect_axle_peaks(time, z, valid, smoothing_s=SMOOTHING_LADDER_S[0]),
                           template))
    if not candidates:
        # the last resort: a long void's span rings on after the train,
        # swinging through its rest with maxima as tall as the axles'. Only
        # here: elsewhere their refusal keeps a ringing matched at a wrong
        # speed out (void seed 32 of the hidden-cause records: 31.6 m/s for 28.8)
        _, peaks, passage, explained = _peak_passage(time, z, valid, axle_positions_m,
                                                     ringing_excused=True, **match_options)
        if passage is not None and explained is None:
            return peaks, passage
        hints = refusal_hints(detect_axle_peaks(time, z, valid, smoothing_s=SMOOTHING_LADDER_S[0]),
                              len(axle_positions_m), match_options.get("speed_m_s") is not None)
        raise RecordError("; ".join([str(refusal)] + hints)) from None
    _, peaks, passage = max(candidates, key=lambda c: c[0])
    return peaks, passage


#: Peaks per axle from which a refused record is said to ring (:func:`refusal_hints`).
RINGING_PEAKS_PER_AXLE = 1.5


def refusal_hints(peaks, n_axles, speed_given):
    """What a user can read from, and do about, a record whose passage is refused.

    A rail that rings as the wheels strike it (a dipped joint, a span closing
    a void) has more maxima than the train has axles, most of them a period
    of the ringing apart: the median gap between consecutive peaks is
    reported as the ringing's frequency. A known speed places the axles
    without the pattern of the peaks (:func:`match_axle_pattern`).

    Parameters
    ----------
    peaks : AxlePeaks
        The peaks of the lightest smoothing.
    n_axles : int
    speed_given : bool

    Returns
    -------
    list of str
    """
    hints = []
    tp = np.asarray(peaks.time_s)
    gap = float(np.median(np.diff(tp))) if tp.size >= max(4, RINGING_PEAKS_PER_AXLE * n_axles) else 0.0
    if gap > 0:
        hints.append(f"{tp.size} peaks for {n_axles} axles, {1e3 * gap:.0f} ms apart at the median: "
                     f"a ringing near {1.0 / gap:.0f} Hz (a wheel striking a dip, a rail closing a "
                     "void) may hide the axle pattern")
    if not speed_given:
        hints.append("where the train's speed is known, give it (trackid fit --speed M/S): the "
                     "axles are then placed at that speed")
    return hints


def _peak_passage(time, z, valid, axle_positions_m, *, peak_options=None, **match_options):
    """The axle pattern of the peaks of ``peak_options`` (:func:`detect_axle_peaks`),
    by axles and by bogies, lightest smoothing first (:func:`find_passage`).

    Returns
    -------
    refusal : RecordError or None
        That of the lightest smoothing, where its peaks match no pattern.
    peaks : AxlePeaks or None
    passage : Passage or None
        None where no pattern matches.
    explained : float or None
        Where the match leaves a bogie out (:func:`deflection_outside`) or
        its refined lines miss the record: the share of the record they
        explain (:func:`template_explained`); None for a match without doubt.
    """
    detect = partial(detect_axle_peaks, time, z, valid, **(peak_options or {}))
    first, detected, doubtful = None, {}, None
    for smoothing in SMOOTHING_LADDER_S:
        peaks = detected[smoothing] = detect(smoothing_s=smoothing)
        try:
            passage = match_axle_pattern(peaks, axle_positions_m, **match_options)
        except RecordError as exc:
            first = first or exc
            continue
        if deflection_outside(time, z, valid, passage)[0] <= MAX_TEMPLATE_OUTSIDE:
            return first, peaks, passage, None
        # a whole bogie's basin outside the matched axles: a ringing span's
        # maxima taken for axles, the pattern matched a bogie late or early
        doubtful = (peaks, passage, template_explained(time, z, valid, passage))
        break
    # over soft or voided track the two peaks of a short bogie merge into one:
    # match the bogie centres, then place the axles by the train's geometry
    pos = np.asarray(axle_positions_m, float)
    centres, group = merged_bogies(pos)
    if doubtful is None and len(centres) < len(pos):
        # a merged peak sits up to a metre off its bogie's centre where the
        # uplift of the next vehicle's bogie pushes it
        tol = min(1.5, 0.25 * float(np.min(np.diff(centres))))
        # a span that rings as fast as a bogie's axles follow each other needs
        # the heavier smoothings here too
        for smoothing in SMOOTHING_LADDER_S + BOGIE_SMOOTHING_S:
            peaks = detected.get(smoothing)
            if peaks is None:
                peaks = detect(smoothing_s=smoothing)
            try:
                centre_passage = match_axle_pattern(peaks, centres, tolerance_m=tol, **match_options)
            except RecordError:
                continue
            # a merged peak lies at the taller of its two axles rather than at
            # the centre: the train's elastic lines time the axles better
            passage, explained = refine_by_template(
                time, z, valid, axle_passage_from_bogies(centre_passage, pos, centres, group),
                max_shift_m=tol)
            if explained >= MIN_REFINE_EXPLAINED or centre_passage.n_matched == len(centres):
                return first, peaks, passage, None
            # a bogie left without its peak where the lines miss the record:
            # peaks pushed beyond the tolerance off their bogies (a light wagon
            # behind a heavy one) can match a wrong speed, a tall one left out
            doubtful = doubtful or (peaks, passage, explained)
    if doubtful is None:
        return first, None, None, None
    return (first, *doubtful)


#: Step of the log-speed grid of :func:`match_train_template` [-]: over a
#: 100 m train a 0.5 % step misplaces the last axle by at most 0.25 m, within
#: the basin; the best speed is then refined ten times finer.
TEMPLATE_SPEED_STEP = 0.005
#: Least share of the record's sum of squares above its noise
#: (:func:`above_noise_sum_of_squares`) that the train's template must
#: explain for :func:`match_train_template` to accept it [-]. Records whose
#: peak pattern fails (a long void ringing at +-2 mm, seeds 104, 116, 139 of
#: the hidden-cause table) reach 0.56-0.71, the right train on a clean record
#: 0.93-1.00; wrong catalogue trains 0.11-0.64 (the outside check below
#: catches those above this bound).
MIN_TEMPLATE_EXPLAINED = 0.5
#: Largest deflection outside the matched train, as a share of the largest
#: within it, both averaged over +-0.05 s (``BOGIE_SMOOTHING_S``) [-]. A wrong
#: train's template that explains much of a record leaves whole vehicles out
#: (0.58 and more for every pair of catalogue trains); a voided span's ringing
#: after the train averages out (0.14-0.35 on the void records of the table
#: and the development seeds that need the template).
MAX_TEMPLATE_OUTSIDE = 0.5
#: Characteristic length of the template's elastic lines [m]: a typical track;
#: the match places basins, the fit of Eq. (10) then finds L.
TEMPLATE_L_M = 0.75
#: Reach of a template's line on either side of its axle [m]: beyond 3 L the
#: line of Eq. (9) is under 5 % of its peak.
TEMPLATE_REACH_M = 3.0 * TEMPLATE_L_M


def train_line(s_m, offsets_m, L_m, reach=NEGLIGIBLE_DECAY_LENGTHS):
    """Sum of the shape functions of Eq. (9) of axles at ``offsets_m``, at ``s_m`` [-].

    Each axle's line is evaluated within ``reach`` L of it only (beyond, it
    is below e^-32 of its peak): with every axle evaluated at every sample, a
    whole train's 56 axles over its 30 000 samples cost each speed of the
    template's grid 38 ms, about 40 times as much. (A mask over the dense
    grid, as :func:`trackid.diagnose.lines.where_near` makes, costs 4 times as much
    as these slices, which the sorted positions allow.)

    Parameters
    ----------
    s_m : numpy.ndarray
        Positions along the train, ascending [m].
    offsets_m : array_like
        Axle positions on the same axis [m].
    L_m : float
        Characteristic length [m].
    reach : float
        Evaluated within this many L of each axle [-].
    """
    g = np.zeros(len(s_m))
    for o in offsets_m:
        i0, i1 = np.searchsorted(s_m, [o - reach * L_m, o + reach * L_m])
        g[i0:i1] += shape_function(s_m[i0:i1] - o, L_m)
    return g


def match_train_template(time, z, valid, axle_positions_m, *, record_span_s, speed_m_s=None,
                         source="<record>", train_name="the train", direction=None):
    """Match the train by correlating its elastic lines with the record.

    The template is the sum of the shape functions of Eq. (9), one per axle at
    the train's axle spacing, at a speed of a log-spaced grid; its best
    least-squares scale at each time origin is found by cross-correlation.
    The speed and time origin that explain most of the record win. The
    acceleration is left to the fit of Eq. (10), which refines the passage.

    Parameters
    ----------
    time, z, valid : numpy.ndarray
        As for :func:`detect_axle_peaks`.
    axle_positions_m, record_span_s, speed_m_s, source, train_name, direction
        As for :func:`match_axle_pattern`.

    Returns
    -------
    Passage
        ``matched_as="template"``, no peak matched, zero acceleration.

    Raises
    ------
    RecordError
        When the train cannot lie within the record, its best template
        explains less than :data:`MIN_TEMPLATE_EXPLAINED` of the record, or it
        leaves more than :data:`MAX_TEMPLATE_OUTSIDE` of the train's deflection
        outside the matched axles.
    """
    pos = np.asarray(axle_positions_m, float)
    zf = _levelled(time, z, valid)
    if zf is None:
        raise RecordError(f"{source}: fewer than 10 usable samples; expected a record of "
                          f"{train_name} passing")
    dt = float(np.median(np.diff(time)))
    margin = TEMPLATE_REACH_M
    span_s = float(record_span_s[1] - record_span_s[0])

    def best_origin(offsets, v):
        """(score, t_ref) of the best time origin at speed v, or None."""
        s = np.arange(int((offsets[-1] + 2 * margin) / (v * dt)) + 1) * v * dt - margin
        if len(s) >= len(zf):
            return None
        g = train_line(s, offsets, TEMPLATE_L_M)
        c = signal.correlate(zf, g, mode="valid", method="fft")
        k = int(np.argmax(c))
        return max(c[k], 0.0) ** 2 / (g @ g), float(time[0] + k * dt + margin / v)

    lo = max(SPEED_RANGE_M_S[0], (pos.max() - pos.min()) / span_s)
    coarse = (np.array([speed_m_s]) if speed_m_s is not None else
              np.exp(np.arange(np.log(lo), np.log(SPEED_RANGE_M_S[1]), TEMPLATE_SPEED_STEP)))
    fits = []
    for way, order in (("forward", np.arange(len(pos))), ("reverse", np.arange(len(pos))[::-1])):
        if direction is not None and way != direction:
            continue
        offsets = np.abs(pos[order] - pos[order[0]])
        scored = [(best_origin(offsets, v), v) for v in coarse]
        scored = [(b[0], v, b[1]) for b, v in scored if b is not None]
        if not scored:
            continue
        _, v0, _ = max(scored)
        if speed_m_s is None:
            fine = v0 * np.exp(np.linspace(-1, 1, 21) * TEMPLATE_SPEED_STEP)
            scored = [(b[0], v, b[1]) for v in fine if (b := best_origin(offsets, v)) is not None]
        score, v, t_ref = max(scored)
        fits.append((score, way, order, offsets, v, t_ref))
    if not fits:
        raise RecordError(f"{source}: {train_name} at {SPEED_RANGE_M_S[1]:g} m/s or slower does "
                          f"not fit within the record ({span_s:.3f} s)")
    fits.sort(key=lambda f: -f[0])
    ambiguous = len(fits) == 2 and fits[1][0] >= (1 - 1e-6) * fits[0][0]
    if ambiguous:   # a symmetric train: report it as listed in the catalogue
        fits.sort(key=lambda f: f[1] != "forward")
    score, way, order, offsets, v, t_ref = fits[0]
    explained = score / max(above_noise_sum_of_squares(zf), 1e-300)
    if explained < MIN_TEMPLATE_EXPLAINED:
        raise RecordError(
            f"{source}: record does not match the train: no axle pattern in its peaks, and the "
            f"elastic lines of {train_name} explain at best {explained:.0%} of the record's "
            f"deflection above its noise ({way}, {v:.2f} m/s); expected at least "
            f"{MIN_TEMPLATE_EXPLAINED:.0%}")
    passage = Passage(way, order, offsets, t_ref, float(v), 0.0, np.full(len(pos), np.nan),
                      float("nan"), "given" if speed_m_s is not None else "pattern",
                      ambiguous, "template")
    times = passage.axle_times()
    _check_within_record(times, record_span_s, source, "template match")
    share, at = deflection_outside(time, z, valid, passage)
    if share > MAX_TEMPLATE_OUTSIDE:
        raise RecordError(
            f"{source}: record does not match the train: no axle pattern in its peaks, and the "
            f"best elastic lines of {train_name} ({way}, {v:.2f} m/s, axles passing "
            f"{times.min():.3f}..{times.max():.3f} s) leave a deflection of {share:.0%} of the "
            f"train's at t = {at:.3f} s unexplained; expected at most {MAX_TEMPLATE_OUTSIDE:.0%}")
    return passage


def above_noise_sum_of_squares(z):
    """Sum of squares of ``z`` less that of its white noise (:func:`noise_level`),
    at least half of it [as z^2].

    At 50 um of noise on a stiff track's 0.2 mm basins the noise is 40 % of
    a record's mean square: a share of the whole record would hold the
    right train's lines (45 % of it, 80 % of the deflection above the noise)
    to the bar of the wrong trains'. No more than half is taken for noise: a
    record of noise alone has no deflection to explain.
    """
    total = float(z @ z)
    return max(total - z.size * noise_level(z) ** 2, 0.5 * total)


def _levelled(time, z, valid):
    """The bridged record (:func:`_bridged`) less the median of its first
    twentieth, before any train, or None."""
    zf = _bridged(time, z, valid)
    return None if zf is None else zf - np.median(zf[:max(10, len(zf) // 20)])


def deflection_outside(time, z, valid, passage):
    """The largest deflection outside the passage's axles, as a share of the
    largest near them, both averaged over +-``BOGIE_SMOOTHING_S`` [-]; and when [s].

    "Near" reaches ``UNEXPLAINED_DISTANCE_M`` beyond the first and the last
    axle. A match that leaves a whole bogie out scores about 1 (seed 505 of
    the hidden hanging-sleeper records, matched one bogie late by its peaks:
    0.98); ringing after the train averages out (:data:`MAX_TEMPLATE_OUTSIDE`).

    Parameters
    ----------
    time, z, valid : numpy.ndarray
        As for :func:`detect_axle_peaks`.
    passage : Passage

    Returns
    -------
    share : float
        0 when no sample lies outside.
    at_s : float
        Time of the largest deflection outside; NaN when none.
    """
    zf = _levelled(time, z, valid)
    half = BOGIE_SMOOTHING_S[0]
    zs = _moving_average(zf, max(1, int(round(half / float(np.median(np.diff(time)))))))
    times = passage.axle_times()
    reach = UNEXPLAINED_DISTANCE_M / passage.speed_m_s + half
    outside = (time < times.min() - reach) | (time > times.max() + reach)
    outside &= (time > time[0] + half) & (time < time[-1] - half)
    if not outside.any():
        return 0.0, float("nan")
    return (float(zs[outside].max() / zs[~outside].max()),
            float(time[outside][np.argmax(zs[outside])]))


#: Least share of the variance near the train that the refined elastic lines
#: must explain for :func:`refine_by_template` to keep them [-]: 0.98-0.99 on
#: clean and damped freight records whose bogies merged, 0.56-0.81 over a
#: ringing void, where the lines are no model of the record.
MIN_REFINE_EXPLAINED = 0.9


def _template_residual(time, z, valid, passage):
    """The record near ``passage`` less the train's elastic lines, as a
    function of (t_ref, v, a); the samples' times [s]; the record's sum of
    squares about its mean there.

    The samples run from ``TEMPLATE_REACH_M`` before the first axle passes to
    as far after the last; the model is a zero line plus one Eq. (9) shape
    function (L = ``TEMPLATE_L_M``) per axle, each with its own best scale
    (linear, solved at every call).
    """
    zf = _bridged(time, z, valid)
    times = passage.axle_times()
    reach = TEMPLATE_REACH_M / passage.speed_m_s
    near = (time > times.min() - reach) & (time < times.max() + reach)
    step = max(1, int(near.sum() // 4000))
    t, y = time[near][::step], zf[near][::step]

    def residual(theta):
        trial = replace(passage, t_ref_s=theta[0], speed_m_s=theta[1], acceleration_m_s2=theta[2])
        a = np.column_stack([np.ones_like(t), shape_function(trial.relative_positions(t), TEMPLATE_L_M)])
        return y - a @ np.linalg.lstsq(a, y, rcond=None)[0]

    return residual, t, max(float(np.sum((y - y.mean()) ** 2)), 1e-300)


def _explained(residual, theta, total):
    """Share of the variance ``total`` that the lines explain at kinematics ``theta`` [-]."""
    r = residual(theta)
    return 1.0 - float(r @ r) / total


def template_explained(time, z, valid, passage):
    """Share of the record's variance near ``passage`` that the train's
    elastic lines at its axle times explain (:func:`_template_residual`) [-]."""
    residual, _, total = _template_residual(time, z, valid, passage)
    return _explained(residual, [passage.t_ref_s, passage.speed_m_s, passage.acceleration_m_s2], total)


def refine_by_template(time, z, valid, passage, *, max_shift_m):
    """The passage whose kinematics best fit the train's elastic lines to the record.

    t_ref, v and a are refined by least squares on the samples near the
    passage (:func:`_template_residual`).

    Parameters
    ----------
    time, z, valid : numpy.ndarray
        As for :func:`detect_axle_peaks`.
    passage : Passage
        The start: axles placed from their bogies' merged peaks.
    max_shift_m : float
        The refined passage is kept only when no axle moves farther than this
        (the start's own tolerance) [m] and the lines explain at least
        :data:`MIN_REFINE_EXPLAINED` of the variance; else the start is returned.

    Returns
    -------
    passage : Passage
    explained : float
        Share of the variance near the passage that the lines explain at it
        (:func:`template_explained`) [-].
    """
    residual, t, total = _template_residual(time, z, valid, passage)
    v0 = passage.speed_m_s
    theta0 = np.array([passage.t_ref_s, v0, passage.acceleration_m_s2])
    times = passage.axle_times()
    span = float(t[-1] - t[0])
    sol = optimize.least_squares(residual, theta0, x_scale=[0.1 / v0, 0.01 * v0, 0.1 * v0 / span],
                                 method="lm")
    refined = replace(passage, t_ref_s=float(sol.x[0]), speed_m_s=float(sol.x[1]),
                      acceleration_m_s2=float(sol.x[2]))
    moved = np.abs(refined.axle_times() - times) * v0
    explained = 1.0 - 2.0 * sol.cost / total
    # (a train that would stop before its last axle passes has NaN times: kept out too)
    if sol.success and explained >= MIN_REFINE_EXPLAINED and bool(np.all(moved <= max_shift_m)):
        return refined, explained
    # the share at the start, from the same window (template_explained's)
    return passage, _explained(residual, theta0, total)


#: Consecutive axles closer than this may show one merged deflection peak [m]
#: (a freight bogie's 1.8 m over track with L above about 0.9 m).
MERGE_SPACING_M = 2.6


def merged_bogies(axle_positions_m):
    """Centres of runs of consecutive axles closer than ``MERGE_SPACING_M``.

    Returns
    -------
    centres : numpy.ndarray
        Position of each run's centre [m], train order.
    group : numpy.ndarray of int
        Run of each axle.
    """
    pos = np.asarray(axle_positions_m, float)
    group = np.cumsum(np.r_[True, np.diff(pos) >= MERGE_SPACING_M]) - 1
    centres = np.array([pos[group == g].mean() for g in range(group.max() + 1)])
    return centres, group


def axle_passage_from_bogies(centre_passage, axle_positions_m, centres, group):
    """The axle passage implied by a passage matched on bogie centres.

    Parameters
    ----------
    centre_passage : Passage
        From :func:`match_axle_pattern` on ``centres``.
    axle_positions_m, centres, group : numpy.ndarray
        Train geometry and :func:`merged_bogies` of it.

    Returns
    -------
    Passage
    """
    pos = np.asarray(axle_positions_m, float)
    n = len(pos)
    forward = centre_passage.direction == "forward"
    order = np.arange(n) if forward else np.arange(n)[::-1]
    u = pos if forward else -pos              # coordinate along the passage, ahead first
    uc = centres if forward else -centres
    lead = float(uc.min() - u.min())          # first axle this far ahead of the first centre
    p = centre_passage
    t_ref = float(_time_at_distance(-lead, p.t_ref_s, p.speed_m_s, p.acceleration_m_s2))
    v = p.speed_m_s + p.acceleration_m_s2 * (t_ref - p.t_ref_s)
    # an axle keeps its peak only where its bogie did not merge
    single = np.bincount(group)[group] == 1
    centre_peak = p.peak_time_s[np.argsort(p.axle_order)]     # per centre, train order
    peak = np.where(single, centre_peak[group], np.nan)[order]
    return Passage(p.direction, order, u[order] - u.min(), t_ref, float(v),
                   p.acceleration_m_s2, peak, p.timing_rms_m, p.speed_source,
                   p.ambiguous_direction, "bogies", p.ringing_peaks)


def match_axle_pattern(peaks, axle_positions_m, *, record_span_s, speed_m_s=None,
                       source="<record>", train_name="the train",
                       tolerance_m=MATCH_TOLERANCE_M, direction=None, ringing_excused=False):
    """Match detected peaks to the train's axle pattern.

    Every pair of consecutive peaks paired with every pair of consecutive axles
    proposes a speed and a time origin; the hypothesis that explains most peaks
    (then with the smallest timing error) is refined by least squares with a
    constant acceleration, d_i = v (t_i - t_ref) + a (t_i - t_ref)^2 / 2, and
    re-matched until stable.

    Parameters
    ----------
    peaks : AxlePeaks
    axle_positions_m : numpy.ndarray
        Axle positions from the train's front end, catalogue order [m].
    record_span_s : tuple of float
        First and last sample time [s]; every axle must pass within it.
    speed_m_s : float, optional
        Known speed [m/s]; then only the time origin and direction are found
        and the acceleration is zero.
    source, train_name : str
        For messages.
    tolerance_m : float
        Largest distance between a peak and the axle it is matched to [m].
    direction : {"forward", "reverse"}, optional
        Known direction (e.g. from the other sensors of the same passage).
    ringing_excused : bool
        Peaks that no axle explains do not count against the match where
        they swing through the rest line (:meth:`AxlePeaks.rings`).

    Returns
    -------
    Passage

    Raises
    ------
    RecordError
        When the record does not match the train: too few axles found, axles
        outside the record, or peaks no axle explains.
    """
    pos = np.asarray(axle_positions_m, dtype=float)
    n = len(pos)
    tp = np.asarray(peaks.time_s)
    if tp.size == 0:
        raise RecordError(
            f"{source}: no axle found: no deflection peak stands out of the noise "
            f"({1e3 * peaks.noise_m:.4f} mm); expected {n} axles of {train_name}")
    candidates = []
    for way, order in (("forward", np.arange(n)), ("reverse", np.arange(n)[::-1])):
        if direction is not None and way != direction:
            continue
        offsets = np.abs(pos[order] - pos[order[0]])
        best = _best_hypothesis(tp, offsets, speed_m_s, tolerance_m)
        if best is not None:
            candidates.append((way, order, offsets) + best)
    if not candidates:
        raise RecordError(
            f"{source}: {tp.size} peaks found but no speed in {SPEED_RANGE_M_S} m/s "
            f"maps them onto the {n} axles of {train_name}")
    candidates.sort(key=lambda c: (-c[3], c[4]))
    ambiguous = (len(candidates) == 2 and candidates[1][3] == candidates[0][3]
                 and abs(candidates[1][4] - candidates[0][4]) <= 0.1 * max(candidates[0][4], 1e-3))
    if ambiguous:   # a symmetric train: report it as listed in the catalogue
        candidates.sort(key=lambda c: c[0] != "forward")
    direction, order, offsets, n_match, rms, t_ref, v, a, matched = candidates[0]
    passage = Passage(direction, order, offsets, t_ref, v, a, matched, rms,
                      "given" if speed_m_s is not None else "pattern", ambiguous)
    return _check_match(passage, peaks, n, record_span_s, source, train_name, ringing_excused)


def _best_hypothesis(tp, offsets, speed, tol):
    """Best (n_matched, rms, t_ref, v, a, matched_times) for one direction.

    Hypotheses pair a peak with an axle and a speed. Each is scored on the axles
    near its anchor, where a constant speed predicts well even when the train
    accelerates, and the best are grown outward: match a widening range of
    axles, refit the kinematics, repeat.
    """
    n = len(offsets)
    if speed is not None:
        # anchor every peak to every axle at the given speed
        p_i, a_i = (g.ravel() for g in np.meshgrid(np.arange(len(tp)), np.arange(n),
                                                   indexing="ij"))
        v_h = np.full(len(p_i), float(speed))
    else:
        # pairs up to eight apart: the peaks of one bogie pull towards each other
        # by centimetres, so a longer baseline gives a truer speed
        p_l, a_l, v_l = [], [], []
        for step in (1, 2, 3, 4, 6, 8):
            if len(tp) <= step or n <= step:
                continue
            v = (offsets[step:] - offsets[:-step])[None, :] / (tp[step:] - tp[:-step])[:, None]
            p, a = np.nonzero((v > SPEED_RANGE_M_S[0]) & (v < SPEED_RANGE_M_S[1]))
            p_l.append(p), a_l.append(a), v_l.append(v[p, a])
        if not p_l:
            return None
        p_i, a_i, v_h = (np.concatenate(c) for c in (p_l, a_l, v_l))
    if len(p_i) == 0:
        return None
    t0s = tp[p_i] - offsets[a_i] / v_h
    local = np.abs(np.arange(n)[None, :] - a_i[:, None]) <= _LOCAL_AXLES
    pred = t0s[:, None] + offsets[None, :] / v_h[:, None]
    j = np.clip(np.searchsorted(tp, pred), 1, max(len(tp) - 1, 1))
    near = np.minimum(np.abs(tp[j - 1] - pred), np.abs(tp[np.minimum(j, len(tp) - 1)] - pred))
    dist = np.where(local, near * v_h[:, None], np.inf)
    hits = (dist <= tol).sum(axis=1)
    best = None
    for h in np.lexsort((-np.abs(a_i - n / 2), -hits))[:12]:
        t0, v0, a0 = t0s[h], v_h[h], 0.0
        width = _LOCAL_AXLES
        for _ in range(60):
            axles = np.abs(np.arange(n) - a_i[h]) <= width
            m, rms, matched = _match(tp, offsets, t0, v0, a0, tol, only=axles)
            t0n, v0n, a0n = _refit_kinematics(matched, offsets, t0, v0, a0, speed)
            settled = np.allclose((t0n, v0n, a0n), (t0, v0, a0), rtol=1e-9, atol=1e-9)
            t0, v0, a0 = t0n, v0n, a0n
            if settled:
                if axles.all():
                    break
                width *= 2
        m, rms, matched = _match(tp, offsets, t0, v0, a0, tol)
        if best is None or (m, -rms) > (best[0], -best[1]):
            best = (m, rms, t0, v0, a0, matched)
        if m == n:      # every axle has its peak: no shifted hypothesis can do that
            break
    return best


def _match(tp, offsets, t0, v, a, tol, only=None):
    """Match each predicted axle pass to its nearest peak within ``tol`` [m].

    ``only`` (bool per axle) restricts the match to some axles.
    """
    pred = _time_at_distance(offsets, t0, v, a)
    j = np.clip(np.searchsorted(tp, pred), 1, len(tp) - 1) if len(tp) > 1 else np.zeros(len(pred), int)
    cand = np.stack([j - 1, j]) if len(tp) > 1 else np.stack([j, j])
    err = np.abs(tp[cand] - pred[None, :])
    near = cand[np.argmin(err, axis=0), np.arange(len(pred))]
    dist = np.abs(tp[near] - pred) * abs(v)
    ok = dist <= tol
    if only is not None:
        ok &= only
    # one peak explains one axle at most: keep the closest claim
    matched = np.full(len(pred), np.nan)
    for k in np.argsort(dist):
        if ok[k] and not np.any(matched == tp[near[k]]):
            matched[k] = tp[near[k]]
    m = int(np.isfinite(matched).sum())
    resid = (matched - pred)[np.isfinite(matched)] * abs(v)
    rms = float(np.sqrt(np.mean(resid ** 2))) if m else np.inf
    return m, rms, matched


def _refit_kinematics(matched, offsets, t0, v, a, speed):
    """Least-squares t_ref, v, a from matched peak times."""
    ok = np.isfinite(matched)
    t = matched[ok]
    d = offsets[ok]
    if speed is not None:
        return float(np.mean(t - d / speed)), speed, 0.0
    if ok.sum() < 2:
        return t0, v, a
    tc = t - t0
    # d = v (t - t_ref) + a/2 (t - t_ref)^2 is a polynomial in t; fit it in t - t0
    deg = 2 if ok.sum() >= 4 else 1
    c = np.polyfit(tc, d, deg)
    if deg == 1:
        c = np.r_[0.0, c]
    c2, c1, c0 = c
    # root of the polynomial nearest to 0 gives t_ref - t0
    if abs(c2) < 1e-12:
        r = -c0 / c1
    else:
        roots = np.roots([c2, c1, c0])
        roots = roots[np.isreal(roots)].real
        if roots.size == 0:
            return t0, v, a
        r = roots[np.argmin(np.abs(roots))]
    return float(t0 + r), float(c1 + 2 * c2 * r), float(2 * c2)


def _check_within_record(times, span, source, what):
    """Refuse a passage whose axles would pass outside the record's span [s]."""
    if times.min() < span[0] or times.max() > span[1]:
        raise RecordError(
            f"{source}: the train is not entirely in the record: axles would pass at "
            f"{times.min():.3f}..{times.max():.3f} s, the record spans "
            f"{span[0]:.3f}..{span[1]:.3f} s ({what})")


def _check_match(passage, peaks, n, span, source, train_name, ringing_excused):
    """``passage``, with the ringing peaks it leaves out counted, or the refusal
    of a match that misses axles or leaves strong peaks unexplained."""
    times = passage.axle_times()
    found = ", ".join(f"{t:.3f}" for t in peaks.time_s[:12])
    if len(peaks.time_s) > 12:
        found += ", ..."
    what = (f"detected {len(peaks.time_s)} axle peaks (t = {found} s); {train_name} has "
            f"{n} axles; best match: {passage.direction}, "
            f"{passage.speed_m_s:.2f} m/s, {passage.n_matched}/{n} axles matched")
    _check_within_record(times, span, source, what)
    if abs(passage.acceleration_m_s2) > MAX_ACCELERATION_M_S2:
        raise RecordError(f"{source}: record does not match the train: {what}, at "
                          f"{passage.acceleration_m_s2:+.1f} m/s^2; expected at most "
                          f"{MAX_ACCELERATION_M_S2:g} m/s^2 either way")
    if passage.n_matched < max(2, int(np.ceil(0.75 * n))):
        raise RecordError(f"{source}: record does not match the train: {what}; "
                          f"expected at least {max(2, int(np.ceil(0.75 * n)))} matched")
    matched = np.isin(peaks.time_s, passage.peak_time_s)
    dist = (peaks.time_s[:, None] - times[None, :]) * passage.speed_m_s
    strong = ~matched & (peaks.height_m >= 0.5 * np.median(peaks.height_m[matched]))
    ringing = strong & peaks.rings(passage) if ringing_excused else np.zeros_like(strong)
    strong &= ~ringing
    beyond = strong & ((dist.max(axis=1) < -UNEXPLAINED_DISTANCE_M)
                       | (dist.min(axis=1) > UNEXPLAINED_DISTANCE_M))
    between = strong & ~beyond & (np.min(np.abs(dist), axis=1) > UNEXPLAINED_DISTANCE_M)
    for what_kind, sel, allowed in (("before the first or after the last axle", beyond, 1),
                                    ("between the axles", between, max(1, int(0.1 * n)))):
        if sel.sum() > allowed:
            at = ", ".join(f"{t:.3f}" for t in peaks.time_s[sel][:8])
            raise RecordError(
                f"{source}: record does not match the train: {sel.sum()} strong peaks "
                f"{what_kind} (t = {at} s) are not explained by any axle ({what})")
    return replace(passage, ringing_peaks=int(ringing.sum()))


def group_axles(train, passage, grouping):
    """Group index of each passing axle.

    Parameters
    ----------
    train : trackid.trains.Train
    passage : Passage
    grouping : {"vehicle", "bogie", "train"}
        Axle sets fitted with one L and one z_void.

    Returns
    -------
    numpy.ndarray
        Group index per axle in passage order, groups numbered in passage order.
    """
    if grouping == "vehicle":
        key = train.axle_vehicle[passage.axle_order]
    elif grouping == "bogie":
        key = train.axle_bogie[passage.axle_order]
    elif grouping == "train":
        return np.zeros(len(passage.axle_order), int)
    else:
        raise ValueError(f"grouping must be 'vehicle', 'bogie' or 'train', got {grouping!r}")
    _, first = np.unique(key, return_index=True)
    rank = {k: r for r, k in enumerate(key[np.sort(first)])}
    return np.array([rank[k] for k in key])


def window_assignment(rel, L_per_axle, multiple=WINDOW_DEFAULT):
    """Which samples enter the fit, and for which axle.

    A sample belongs to its nearest axle, and enters the fit when it lies within
    ``multiple * L`` of it (the elastic line length around the load).

    Parameters
    ----------
    rel : numpy.ndarray
        Relative positions, shape (n_samples, n_axles) [m].
    L_per_axle : numpy.ndarray
        Characteristic length per axle [m].
    multiple : float
        Window half-width in multiples of L.

    Returns
    -------
    nearest : numpy.ndarray of int
        Nearest axle per sample.
    inside : numpy.ndarray of bool
        Sample lies within the window of its nearest axle.
    """
    d = np.abs(rel)
    nearest = np.argmin(d, axis=1)
    dn = d[np.arange(len(d)), nearest]
    return nearest, dn <= multiple * np.asarray(L_per_axle)[nearest]


#: Largest disagreement between a channel's axle times and the joint passage [m].
CHANNEL_CONSISTENCY_M = 0.5
#: A channel whose own pattern match is worse than this does not time the axles [m].
TIMED_RMS_M = 0.1
#: A channel whose basins are this many times deeper than the shallowest channel's
#: may be over a void, where the peaks do not time the axles.
DEEP_BASIN_RATIO = 1.5
#: Agreement expected of such a channel's position [m]: its peaks come when the
#: wheel closes the void, up to about a void's length (6 sleepers) from the sensor.
DEEP_CHANNEL_CONSISTENCY_M = 3.0


def combine_passages(passages, sensor_x_m, *, source="<record>", basin_depth_m=None):
    """One passage for several synchronous sensors.

    Each channel's matched peaks give the time the axles pass its sensor; with
    the sensor positions they are one set of (time, distance) pairs, and the
    time lag between sensors measures the speed directly. Direction, t_ref
    (at x = 0), speed and acceleration are fitted to all of them together.

    Parameters
    ----------
    passages : dict of str to Passage
        Per channel, from :func:`match_axle_pattern` on that channel alone.
    sensor_x_m : dict of str to float
        Sensor positions [m], positive in the direction of travel.
    source : str
        For messages.
    basin_depth_m : dict of str to float, optional
        Per channel, the depth of its basins (e.g. a high percentile of the
        deflection) [m]. The shallowest channel then anchors the lags, and a
        channel whose basins are more than :data:`DEEP_BASIN_RATIO` times
        deeper does not time the axles (over a void the basins peak when the
        wheel closes the gap, not under it): it is left out of the kinematics
        and its position checked only to :data:`DEEP_CHANNEL_CONSISTENCY_M`.

    Returns
    -------
    passage : Passage
        Joint kinematics; ``peak_time_s`` are those of the best-timed channel.
    consistency : dict of str to float
        Per channel, RMS distance between its matched peaks and the joint
        passage [m].
    untimed : list of str
        Channels whose peaks do not time the axles (a poor match of their
        own, or another speed): left out of the kinematics, their positions
        taken as given.

    Raises
    ------
    RecordError
        When a channel has no position, the channels disagree on the direction,
        or a channel whose peaks time the axles contradicts its position.
    """
    names = list(passages)
    missing = [c for c in names if c not in sensor_x_m]
    if missing:
        raise RecordError(
            f"{source}: channel(s) {', '.join(missing)} have no sensor position; expected "
            "'# sensor_x_m: name=metres, ...' naming every channel fitted together")
    directions = {passages[c].direction for c in names}
    if len(directions) > 1 and not all(passages[c].ambiguous_direction for c in names):
        said = ", ".join(f"{c}: {passages[c].direction}" for c in names)
        raise RecordError(f"{source}: the channels disagree on the direction of travel ({said}); "
                          "expected one train passing all sensors")
    # the shallowest (else best-timed) channel anchors the lags; a channel
    # whose own match is poor or whose basins are much deeper (over a void
    # they peak when the wheel closes the gap, not under it) does not time
    # the axles: its position is taken as given
    depth = basin_depth_m or {c: 0.0 for c in names}
    # a channel matched by its template times no axle
    peaked = [c for c in names if passages[c].n_matched > 0]
    if not peaked:
        raise RecordError(f"{source}: no channel's peaks form the train's axle pattern (all matched "
                          "by template); expected at least one channel whose peaks time the axles")
    anchor = min(peaked, key=lambda c: (depth[c], passages[c].timing_rms_m))
    first = passages[anchor]
    matched = [c for c in names if _times_axles(passages[c], first)]
    timed = [c for c in matched if depth[c] <= DEEP_BASIN_RATIO * depth[anchor]]
    for c in matched:
        p = passages[c]
        v = 0.5 * (p.speed_m_s + first.speed_m_s)
        implied = sensor_x_m[anchor] + (p.t_ref_s - first.t_ref_s) * v
        # a deep channel's peaks may be shifted by up to about the void's length
        limit = CHANNEL_CONSISTENCY_M if c in timed else DEEP_CHANNEL_CONSISTENCY_M
        if abs(implied - sensor_x_m[c]) > limit:
            raise RecordError(
                f"{source}: channel '{c}': its axle times put the sensor at {implied:.2f} m "
                f"(from the lag behind channel '{anchor}' at {sensor_x_m[anchor]:.2f} m), "
                f"but sensor_x_m says {sensor_x_m[c]:.2f} m; expected agreement within "
                f"{limit} m")
    t_all, d_all = [], []
    for c in timed:
        p = passages[c]
        ok = np.isfinite(p.peak_time_s)
        t_all.append(p.peak_time_s[ok])
        d_all.append(first.offsets_m[ok] + sensor_x_m[c])
    t_all, d_all = np.concatenate(t_all), np.concatenate(d_all)
    t0 = float(np.min(t_all))
    deg = 2 if len(t_all) >= 4 else 1
    c2, c1, c0 = np.r_[np.zeros(3 - deg - 1), np.polyfit(t_all - t0, d_all, deg)]
    roots = np.roots([c2, c1, c0]) if abs(c2) > 1e-12 else np.array([-c0 / c1])
    roots = roots[np.isreal(roots)].real
    r = roots[np.argmin(np.abs(roots))]
    joint = Passage(first.direction, first.axle_order, first.offsets_m, t0 + float(r),
                    float(c1 + 2 * c2 * r), float(2 * c2), first.peak_time_s,
                    first.timing_rms_m, first.speed_source, first.ambiguous_direction)
    consistency = {}
    for c in names:
        p = passages[c]
        ok = np.isfinite(p.peak_time_s)
        pred = joint.axle_times(sensor_x_m[c])[ok]
        consistency[c] = (float(np.sqrt(np.mean((p.peak_time_s[ok] - pred) ** 2)) * joint.speed_m_s)
                          if ok.any() else float("nan"))
        if c in timed and consistency[c] > CHANNEL_CONSISTENCY_M:
            raise RecordError(
                f"{source}: channel '{c}': its axle times are {consistency[c]:.2f} m RMS off "
                f"the passage fitted to all channels; expected within {CHANNEL_CONSISTENCY_M} m")
    return joint, consistency, [c for c in names if c not in timed]


def _times_axles(p, anchor):
    """Whether a channel's matched peaks time the axle passes: a clean match
    (timing RMS within :data:`TIMED_RMS_M`) at the anchor channel's speed (5 %);
    a channel matched by template has no peak to time them."""
    return (p.n_matched > 0 and p.timing_rms_m <= TIMED_RMS_M
            and abs(p.speed_m_s / anchor.speed_m_s - 1) <= 0.05)
