"""Figures: measured against fitted deflection, residual below."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def deflection_figure():
    """A figure with deflection above (drawn downward, as the rail moves) and a
    residual panel below, sharing the time axis."""
    fig, (ax, axr) = plt.subplots(2, 1, sharex=True, figsize=(11, 6.5),
                                  gridspec_kw={"height_ratios": [3, 1.3]})
    ax.invert_yaxis()   # deflection is positive downward: basins hang down
    ax.set_ylabel("rail deflection [mm] (down +)")
    axr.axhline(0, color="0.7", lw=0.5)
    return fig, ax, axr


def finish(fig, path):
    """Lay out and, if ``path`` is given, write the figure."""
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


def plot_fit(result, path=None, *, channel=None):
    """Measured and fitted deflection of one channel with the residual, axles marked.

    Parameters
    ----------
    result : trackid.identify.FitResult
    path : str or path-like, optional
        Where to write the figure (format from the suffix).
    channel : str, optional
        The channel shown (default the fit's first), its axles at its own
        sensor position.

    Returns
    -------
    matplotlib.figure.Figure
    """
    t = result.time_s
    c = result.channel_fit(channel)
    fig, ax, axr = deflection_figure()
    ax.plot(t, c.measured_m * 1e3, color="0.55", lw=0.8, label="measured")
    model = np.where(c.fitted, c.model_m, np.nan) * 1e3
    ax.plot(t, model, color="C3", lw=1.2, label="Eq. (10) fit (within windows)")
    if c.name == result.channels[0].name:
        marks = [(a.time_s, a.peak_found) for a in result.axles]
    else:   # the peaks are the first channel's; here the fitted passage places the axles
        marks = [(float(at), True) for at in result.passage.axle_times(c.sensor_x_m)]
    for at, found in marks:
        for axis in (ax, axr):
            axis.axvline(at, color="C0", lw=0.5, alpha=0.5, ls="-" if found else ":")
    s = c.summary
    ax.set_title(f"{result.record} [{c.name}]  {result.train}, "
                 f"{result.passage.speed_m_s * 3.6:.1f} km/h, "
                 f"k_r = {s.stiffness_N_per_m * 1e-6:.0f} kN/mm, "
                 f"z_void = {s.z_void_m * 1e3:.2f} mm", fontsize=9)
    ax.legend(loc="lower right", fontsize=8)
    resid = (c.measured_m - c.model_m) * 1e3
    axr.plot(t, np.where(c.fitted, resid, np.nan), color="k", lw=0.6)
    axr.set_ylabel("residual [mm]")
    axr.set_xlabel("time [s]   (vertical lines: axles; dotted: no peak detected)")
    return finish(fig, path)
