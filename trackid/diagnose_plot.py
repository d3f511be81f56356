"""Figure of a diagnosis: the residual before and after the winning extension."""
import numpy as np

from .diagnose import residual_spectrum
from .plotting import finish, plt

#: What to mark on the residual per cause: where its signature shows.
SIGNATURE = {
    "foundation_damping": "loading and unloading flanks differ",
    "void_zone": "offset while the loads are near, wider basin",
    "discrete_supports": "modulation at v/a",
    "track_grid_resonance": "narrow-band oscillation",
    "nonlinear_foundation": "light and heavy axles see different L",
    "sensor_base_motion": "wide shallow basin under the train",
    "speed_change": "axle times drift from constant speed",
    "baseline_drift": "slow trend of the zero line",
    "zero_line_step": "the zero line jumps",
}


def plot_diagnosis(d, path=None, *, cause=None):
    """Measured and base model; residual before and after ``cause``; residual spectra.

    Parameters
    ----------
    d : trackid.diagnose.Diagnosis
    path : str or path-like, optional
        Where to write the figure.
    cause : str, optional
        The extension to show (default the verdict, or the best finding by BIC
        when the verdict is ``none`` or ``unexplained``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    ctx = d.context
    if cause is None:
        named = d.verdict not in ("none", "unexplained")
        cause = d.verdict if named else min(d.findings, key=lambda f: f.delta_bic).cause
    ext, f = d.fits[cause], d.finding(cause)
    # a step of the zero line is shown against the base as fitted to the record as read
    base = d.base_as_read if cause == "zero_line_step" and d.base_as_read is not None else d.base
    t = ctx.t_s
    before = ctx.z_mm - base.prediction_mm
    after = ctx.z_mm - ext.prediction_mm
    gaps = np.r_[np.diff(t) > 3.0 / ctx.sampling_rate_hz * 10, False]
    line = lambda y: np.where(gaps, np.nan, y)      # no lines across the gaps between bogies
    fig, (ax, axr, axs) = plt.subplots(3, 1, figsize=(11, 8.5),
                                       gridspec_kw={"height_ratios": [2.2, 1.6, 1.3]})
    ax.plot(t, line(ctx.z_mm), color="0.55", lw=0.8, label="measured")
    ax.plot(t, line(base.prediction_mm), color="C3", lw=1.0,
            label="Eq. (10), constant speed" + (" + zero-line step" if base is not d.base_as_read
                                                 and d.base_as_read is not None else ""))
    ax.plot(t, line(ext.prediction_mm), color="C2", lw=1.0, label=f"extended: {cause}")
    ax.invert_yaxis()
    ax.set_ylabel("deflection [mm] (down +)")
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(f"{d.record}: verdict {d.verdict}", fontsize=9)
    axr.plot(t, line(before), color="C3", lw=0.7, label=f"before: rms {f.rms_before_mm * 1e3:.1f} um")
    axr.plot(t, line(after), color="C2", lw=0.7, label=f"after {cause}: rms {f.rms_after_mm * 1e3:.1f} um")
    worst = np.argsort(-np.abs(before - after))[:1]
    axr.annotate(SIGNATURE[cause], (t[worst[0]], before[worst[0]]), fontsize=8, color="C3",
                 xytext=(10, 10), textcoords="offset points", arrowprops={"arrowstyle": "->"})
    if cause == "zero_line_step":
        axr.axvline(f.parameters["step_time_s"], color="C0", lw=0.8, ls="--")
    for k in (-2, 2):
        axr.axhline(k * d.noise_mm, color="0.6", lw=0.5, ls=":")
    axr.set_ylabel("residual [mm]")
    axr.set_xlabel("time [s]   (dotted: +-2 noise levels)")
    axr.legend(fontsize=8, loc="upper right")
    for r, color in ((before, "C3"), (after, "C2")):
        fr, amp = residual_spectrum(ctx, r)
        axs.semilogy(fr, np.maximum(amp * 1e3, 1e-3), color=color, lw=0.7)
    v = d.base.parameters["speed_m_s"]
    spacing = ext.parameters["spacing_m"] if cause == "discrete_supports" else 0.6
    axs.axvline(v / spacing, color="C0", lw=0.8, ls="--", label=f"v/a = {v / spacing:.0f} Hz")
    axs.set_xlim(0, min(200.0, 0.5 * ctx.sampling_rate_hz))
    axs.set_xlabel("frequency [Hz]")
    axs.set_ylabel("residual amplitude [um]")
    axs.legend(fontsize=8)
    return finish(fig, path)
