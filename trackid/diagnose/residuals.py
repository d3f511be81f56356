"""The base fit's residual, summarised the ways the named causes show up."""
import numpy as np

from .lines import elastic_columns
from .models import BASE_PARAMS, uniform_time_grid


def residual_analysis(ctx, base):
    """The base fit's misfit, summarised the ways the causes show up.

    Returns a dict (mm, s, Hz): RMS per axle; loading (axle approaching)
    against unloading flank; light against heavy axles; the zero line (mean
    residual far from the axles) at the start and end of the passage; the
    spread of the axle times about the constant-speed pattern, read from the
    residual's correlation with the basin slope; the residual spectrum's
    peak and the sleeper-passing frequency v / 0.6 m.
    """
    th = dict(zip(BASE_PARAMS, base.theta))
    rel = ctx.relative_m(th["shift_s"], th["speed_m_s"])
    r = ctx.z_mm - base.prediction_mm
    nearest = np.argmin(np.abs(rel), axis=1)
    d = rel[np.arange(ctx.n), nearest]
    rms = lambda x: float(np.sqrt(np.mean(x ** 2))) if x.size else float("nan")
    per_axle = [rms(r[nearest == i]) for i in range(rel.shape[1])]
    loads = base.loads_kN
    heavy = loads >= np.median(loads)
    # timing: residual ~ dz/dx * dx per axle (slope of the fitted basin)
    cols = elastic_columns(rel, th["L_m"], ctx.ei) * loads
    slope = np.gradient(cols, axis=0) / np.gradient(ctx.t_s)[:, None] / th["speed_m_s"]
    shifts = []
    for i in range(rel.shape[1]):
        sel = (nearest == i) & (np.abs(d) < 1.5)
        g = slope[sel, i]
        shifts.append(float(g @ r[sel] / max(g @ g, 1e-300)) if sel.any() else float("nan"))
    freqs, spec = residual_spectrum(ctx, r)
    quiet = np.abs(d) > 2.0
    half = ctx.t_s < np.mean(ctx.span_s)
    return {"rms_per_axle_mm": per_axle,
            "loading_flank_mean_mm": float(np.mean(r[(d > 0) & (d < 1.5)])),
            "unloading_flank_mean_mm": float(np.mean(r[(d < 0) & (d > -1.5)])),
            "light_axles_rms_mm": rms(r[~heavy[nearest]]), "heavy_axles_rms_mm": rms(r[heavy[nearest]]),
            "zero_line_first_half_mm": float(np.mean(r[quiet & half])) if (quiet & half).any() else None,
            "zero_line_second_half_mm": float(np.mean(r[quiet & ~half])) if (quiet & ~half).any() else None,
            "axle_position_error_m": shifts,
            "spectrum_peak_hz": float(freqs[np.argmax(spec[1:]) + 1]),
            "sleeper_passing_hz_at_0.6m": th["speed_m_s"] / 0.6}


def residual_spectrum(ctx, r):
    """One-sided amplitude spectrum of the residual on the uniform grid (gaps zero) [Hz, mm]."""
    grid, idx = uniform_time_grid(ctx)
    x = np.zeros(grid.size)
    x[idx] = r
    amp = np.abs(np.fft.rfft(x * np.hanning(x.size))) * 2 / max(len(r), 1)
    return np.fft.rfftfreq(x.size, 1 / ctx.sampling_rate_hz), amp
