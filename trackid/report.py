"""Stiffness and void reports from a results store: HTML and PDF.

A *location* is one sensor of a survey: site, rail and sensor position, at one
kilometre. :func:`location_estimates` combines the records of each location
and survey into one stiffness and one void depth with a standard error;
:func:`flag_locations` marks the locations of the current state of the line
(each location's latest survey) whose stiffness lies more than a given
fraction below the line's median or whose void is deeper than a threshold;
:func:`survey_trend` compares each location's two latest surveys. The figures
are matplotlib figures built without pyplot's global state; :func:`build_report`
gathers tables, figures and the evidence of each flagged location (the fit of
a record there, fitted again from its file, and the diagnosis when stored) and
:func:`write_html` / :func:`write_pdf` write them: HTML with the figures
embedded as base64 PNG, so that the file stands alone, and a PDF with the
same content.
"""
import base64
from dataclasses import dataclass, field
import datetime as dt
import html
import io
import itertools
import json
from pathlib import Path
import textwrap

import matplotlib
import matplotlib.image

matplotlib.use("Agg")
from matplotlib.backends.backend_pdf import PdfPages  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from . import __version__  # noqa: E402
from .identify import MAX_REL_SE_LOAD  # noqa: E402
from .store import SurveyError, open_store  # noqa: E402

__all__ = ["STIFFNESS_DROP_DEFAULT", "VOID_MM_DEFAULT", "Table", "Evidence", "Report",
           "load_results", "combine_estimates", "location_estimates", "current_state",
           "flag_locations", "survey_trend", "build_report", "write_html", "write_pdf"]

#: Default threshold: a stiffness this fraction below the line's median is flagged.
STIFFNESS_DROP_DEFAULT = 0.15
#: Default threshold: a void at least this deep is flagged [mm].
VOID_MM_DEFAULT = 1.0
#: Uncertainty bands and the significance of changes are this many standard errors.
BAND_SIGMA = 2.0
#: Smallest changes between surveys called worsening, besides being significant:
#: a stiffness loss [%] and a void deepening [mm]. Below them a change, however
#: well measured, is not what a maintenance planner acts on.
TREND_MIN_STIFFNESS_PCT = 5.0
TREND_MIN_VOID_MM = 0.1

_LOCATION = ["site", "rail", "sensor"]
_DPI = 110


# --- numbers ---------------------------------------------------------------------------

def load_results(db, *, surveys=None):
    """Surveys, records, axles and findings of a store as DataFrames.

    Parameters
    ----------
    db : str or path-like
    surveys : list of str, optional
        Survey ids or labels to report; default all.

    Returns
    -------
    dict of str to pandas.DataFrame
        ``surveys`` (with ``date_first``, ``date_last`` and ``order``, oldest
        survey first), ``records``, ``axles`` (with the record's train and
        survey) and ``findings``, restricted to the chosen surveys.
    """
    conn = open_store(db, create=False)
    try:
        frames = {t: pd.read_sql_query(f"SELECT * FROM {t}", conn)
                  for t in ("surveys", "records", "axles", "findings")}
    finally:
        conn.close()
    s = frames["surveys"]
    if surveys:
        known = {str(i): i for i in s["survey_id"]} | dict(zip(s["label"], s["survey_id"]))
        unknown = [x for x in surveys if str(x) not in known]
        if unknown:
            raise SurveyError(f"{db}: no survey {', '.join(map(repr, unknown))}; the store has "
                              + ", ".join(f"{i} ({lab})" for i, lab in zip(s["survey_id"],
                                                                            s["label"])))
        s = s[s["survey_id"].isin({known[str(x)] for x in surveys})]
    if s.empty:
        raise SurveyError(f"{db}: the store holds no survey; run 'trackid survey' first")
    r = frames["records"]
    r = r[r["survey_id"].isin(s["survey_id"])].copy()
    dates = r.groupby("survey_id")["date"].agg(["min", "max"])
    s = s.assign(date_first=s["survey_id"].map(dates["min"]),
                 date_last=s["survey_id"].map(dates["max"]))
    s = s.sort_values(["date_first", "survey_id"]).assign(order=lambda d: np.arange(len(d)))
    a = frames["axles"].merge(r[["record_id", "survey_id", "train_id", "status"]],
                              on="record_id")
    f = frames["findings"][frames["findings"]["record_id"].isin(r["record_id"])]
    return {"surveys": s.reset_index(drop=True), "records": r, "axles": a, "findings": f}


def combine_estimates(values, standard_errors):
    """One value from several records of a location, with its standard error.

    The mean of the records; its standard error is the larger of the one the
    fits' own standard errors give and the one the scatter between records
    gives, so that records that disagree beyond their own errors (trains
    loading the track differently, model error) widen the band.

    Parameters
    ----------
    values, standard_errors : array_like
        Per record, same unit.

    Returns
    -------
    mean, se : float
    """
    x = np.asarray(values, float)
    se = np.asarray(standard_errors, float)
    n = len(x)
    if n == 0:
        return np.nan, np.nan
    from_fits = np.sqrt(np.nansum(se ** 2)) / n
    from_scatter = np.std(x, ddof=1) / np.sqrt(n) if n > 1 else 0.0
    return float(np.mean(x)), float(max(from_fits, from_scatter))


def location_estimates(records):
    """Stiffness and void depth per location and survey.

    Records enter when fitted (``status`` ok) and converged.

    Parameters
    ----------
    records : pandas.DataFrame
        The ``records`` table.

    Returns
    -------
    pandas.DataFrame
        One row per (survey_id, site, rail, sensor) with km, ``n_records``,
        ``n_used``, ``trains``, dates, ``stiffness_kN_per_mm`` and
        ``z_void_mm`` with their ``*_se_*`` standard errors, ``L_m``, and
        ``line_median_kN_per_mm``, the median stiffness of the survey's
        locations; sorted by survey and km.
    """
    rows = []
    for key, g in records.groupby(["survey_id"] + _LOCATION, sort=False):
        used = g[(g["status"] == "ok") & (g["converged"] == 1)]
        k, k_se = combine_estimates(used["stiffness_kN_per_mm"], used["stiffness_se_kN_per_mm"])
        z, z_se = combine_estimates(used["z_void_mm"], used["z_void_se_mm"])
        L, _ = combine_estimates(used["L_m"], used["L_se_m"])
        rows.append(dict(zip(["survey_id"] + _LOCATION, key), km=g["km"].iloc[0],
                         n_records=len(g), n_used=len(used),
                         trains=", ".join(sorted(set(used["train_id"].dropna())))
                         or ", ".join(sorted(set(g["train"]))),
                         date_first=g["date"].min(), date_last=g["date"].max(),
                         stiffness_kN_per_mm=k, stiffness_se_kN_per_mm=k_se,
                         z_void_mm=z, z_void_se_mm=z_se, L_m=L,
                         n_warnings=int(used["n_warnings"].sum())))
    out = pd.DataFrame(rows)
    if out.empty:
        return out
    medians = out.groupby("survey_id")["stiffness_kN_per_mm"].median()
    out["line_median_kN_per_mm"] = out["survey_id"].map(medians)
    return out.sort_values(["survey_id", "km", "rail", "sensor"]).reset_index(drop=True)


def current_state(locations, surveys):
    """Each location as its latest survey (by date) measured it.

    Returns
    -------
    pandas.DataFrame
        Rows of ``locations`` with the survey ``label``, sorted by km.
    """
    order = surveys.set_index("survey_id")["order"]
    ranked = locations.assign(_order=locations["survey_id"].map(order))
    latest = ranked[ranked["n_used"] > 0].sort_values("_order").groupby(_LOCATION).tail(1)
    latest = latest.merge(surveys[["survey_id", "label"]], on="survey_id")
    return latest.drop(columns="_order").sort_values(["km", "rail", "sensor"]).reset_index(
        drop=True)


def flag_locations(current, *, stiffness_drop=STIFFNESS_DROP_DEFAULT,
                   void_mm=VOID_MM_DEFAULT):
    """Locations whose stiffness or void depth passes a threshold.

    Parameters
    ----------
    current : pandas.DataFrame
        From :func:`current_state`.
    stiffness_drop : float
        Flag a stiffness below ``(1 - stiffness_drop)`` times the line median
        of its survey (0.15: 15 % below).
    void_mm : float
        Flag a void depth of at least this [mm].

    Returns
    -------
    pandas.DataFrame
        The flagged rows of ``current`` with ``soft`` and ``voided`` (bool),
        ``drop_pct`` (below the median, %) and ``reason`` (text).
    """
    drop = 100.0 * (1.0 - current["stiffness_kN_per_mm"] / current["line_median_kN_per_mm"])
    soft = current["stiffness_kN_per_mm"] < (1.0 - stiffness_drop) * current[
        "line_median_kN_per_mm"]
    voided = current["z_void_mm"] >= void_mm
    out = current.assign(soft=soft, voided=voided, drop_pct=drop)[soft | voided].copy()
    reasons = []
    for _, r in out.iterrows():
        parts = []
        if r["soft"]:
            parts.append(f"soft: {r['stiffness_kN_per_mm']:.1f} kN/mm, {r['drop_pct']:.0f} % "
                         f"below the line median {r['line_median_kN_per_mm']:.1f} kN/mm "
                         f"(threshold {100 * stiffness_drop:.0f} %)")
        if r["voided"]:
            parts.append(f"void: {r['z_void_mm']:.2f} mm (threshold {void_mm:.2f} mm)")
        reasons.append("; ".join(parts))
    out["reason"] = reasons
    return out.reset_index(drop=True)


def survey_trend(locations, surveys):
    """Change of each location between its two latest surveys.

    A change is significant when it exceeds ``BAND_SIGMA`` times the standard
    error of the difference; the track is worsening where stiffness falls or
    the void deepens significantly and by at least ``TREND_MIN_STIFFNESS_PCT``
    or ``TREND_MIN_VOID_MM``.

    Returns
    -------
    pandas.DataFrame
        One row per location measured by at least two surveys: ``before`` /
        ``after`` survey labels, stiffness and void depth of both,
        ``stiffness_change_pct``, ``z_void_change_mm``, ``significant_*``,
        ``softer``, ``deeper`` and ``worsening`` (either); sorted by km. Empty
        when no location was measured twice.
    """
    order = surveys.set_index("survey_id")["order"]
    labels = surveys.set_index("survey_id")["label"]
    used = locations[locations["n_used"] > 0].assign(
        _order=lambda d: d["survey_id"].map(order)).sort_values("_order")
    rows = []
    for key, g in used.groupby(_LOCATION, sort=False):
        if len(g) < 2:
            continue
        a, b = g.iloc[-2], g.iloc[-1]
        dk = b["stiffness_kN_per_mm"] - a["stiffness_kN_per_mm"]
        dz = b["z_void_mm"] - a["z_void_mm"]
        sk = np.hypot(a["stiffness_se_kN_per_mm"], b["stiffness_se_kN_per_mm"])
        sz = np.hypot(a["z_void_se_mm"], b["z_void_se_mm"])
        sig_k, sig_z = abs(dk) > BAND_SIGMA * sk, abs(dz) > BAND_SIGMA * sz
        loss_pct = -100.0 * dk / a["stiffness_kN_per_mm"]
        softer = bool(sig_k and loss_pct >= TREND_MIN_STIFFNESS_PCT)
        deeper = bool(sig_z and dz >= TREND_MIN_VOID_MM)
        rows.append(dict(zip(_LOCATION, key), km=b["km"], before=labels[a["survey_id"]],
                         after=labels[b["survey_id"]],
                         stiffness_before_kN_per_mm=a["stiffness_kN_per_mm"],
                         stiffness_after_kN_per_mm=b["stiffness_kN_per_mm"],
                         stiffness_change_pct=-loss_pct,
                         z_void_before_mm=a["z_void_mm"], z_void_after_mm=b["z_void_mm"],
                         z_void_change_mm=dz, significant_stiffness=bool(sig_k),
                         significant_z_void=bool(sig_z),
                         softer=softer, deeper=deeper, worsening=softer or deeper))
    out = pd.DataFrame(rows)
    return out.sort_values(["km", "rail", "sensor"]).reset_index(drop=True) if rows else out


# --- evidence --------------------------------------------------------------------------

@dataclass
class Evidence:
    """What supports one flag: the fit of a record at the location.

    Attributes
    ----------
    flag : pandas.Series
        The row of :func:`flag_locations`.
    record : pandas.Series
        The record shown (the one nearest to the location's estimate).
    figure : matplotlib.figure.Figure or None
        Its fit, fitted again from the file; None when the file is gone or
        changed since the survey (``note`` says which).
    findings : list of dict
        Stored diagnosis findings of the record.
    note : str
    """

    flag: pd.Series
    record: pd.Series
    figure: object = None
    findings: list = field(default_factory=list)
    note: str = ""


def _representative(flag, records):
    """The used record of a flagged location whose value is nearest its estimate."""
    at = records[(records["survey_id"] == flag["survey_id"]) & (records["status"] == "ok")
                 & (records["converged"] == 1)]
    for column in _LOCATION:
        at = at[at[column] == flag[column]]
    quantity = "stiffness_kN_per_mm" if flag["soft"] else "z_void_mm"
    return at.loc[(at[quantity] - flag[quantity]).abs().idxmin()]


def _evidence(flag, records, surveys, findings):
    from .plotting import plot_fit
    from .survey import FitOptions, FitTask, file_sha256, fit_one, resolve_train

    rec = _representative(flag, records)
    survey = surveys.set_index("survey_id").loc[rec["survey_id"]]
    folder = Path(survey["manifest_path"]).parent
    path = (folder / rec["path"]).resolve()
    found = findings[findings["record_id"] == rec["record_id"]].sort_values("finding")
    ev = Evidence(flag, rec, findings=found.to_dict("records"))
    if file_sha256(path) != rec["file_sha256"]:
        ev.note = (f"{path} is missing or changed since the survey: fit plot not shown")
        return ev
    options = FitOptions.from_json(survey["options_json"])
    task = FitTask(int(rec["record_id"]), str(path), resolve_train(folder, rec["train"]),
                   rec["channel"], rec["speed_given_m_s"] if pd.notna(rec["speed_given_m_s"])
                   else None, options,
                   rec["direction_given"] if pd.notna(rec["direction_given"]) else None)
    _, result = fit_one(task)
    ev.figure = plot_fit(result)
    import matplotlib.pyplot as plt

    plt.close(ev.figure)     # keep the figure, not pyplot's reference to it
    return ev


# --- figures ---------------------------------------------------------------------------

def _rail_colours(rails):
    return {r: f"C{i}" for i, r in enumerate(sorted(set(rails)))}


def _label_flags(ax, flags, column):
    for _, f in flags.iterrows():
        ax.annotate(f"{f['site']} {f['sensor']}", (f["km"], f[column]),
                    xytext=(6, -14 if column == "stiffness_kN_per_mm" else 8),
                    textcoords="offset points", fontsize=8, color="C3")


def figure_stiffness(current, records, flags, *, stiffness_drop):
    """Stiffness along the line by km: locations with bands, records, median, threshold."""
    fig = Figure(figsize=(11, 4.6), layout="constrained")
    ax = fig.subplots()
    colours = _rail_colours(current["rail"])
    used = records[(records["status"] == "ok") & (records["converged"] == 1)]
    for rail, g in current.groupby("rail"):
        c = colours[rail]
        k, band = g["stiffness_kN_per_mm"], BAND_SIGMA * g["stiffness_se_kN_per_mm"]
        ax.fill_between(g["km"], k - band, k + band, color=c, alpha=0.2, lw=0)
        ax.plot(g["km"], k, "-o", color=c, ms=4, lw=1.2,
                label=f"rail {rail}: location mean ± {BAND_SIGMA:g}σ")
        r = used[(used["rail"] == rail) & used["survey_id"].isin(g["survey_id"])]
        ax.plot(r["km"], r["stiffness_kN_per_mm"], ".", color=c, ms=3, alpha=0.5)
    ax.plot([], [], ".", color="0.5", label="single records")
    for survey_id, g in current.groupby("survey_id"):
        median = g["line_median_kN_per_mm"].iloc[0]
        ax.axhline(median, color="0.3", ls="--", lw=0.8)
        ax.axhline((1 - stiffness_drop) * median, color="C3", ls=":", lw=1.0)
    ax.plot([], [], "--", color="0.3", lw=0.8, label="line median")
    ax.plot([], [], ":", color="C3", label=f"flag: {100 * stiffness_drop:.0f} % below median")
    soft = flags[flags["soft"]]
    ax.plot(soft["km"], soft["stiffness_kN_per_mm"], "o", mfc="none", mec="C3", ms=11, mew=1.5)
    _label_flags(ax, soft, "stiffness_kN_per_mm")
    ax.set_xlabel("position along the line [km]")
    ax.set_ylabel("rail-level stiffness 8EI/L³ [kN/mm]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best", ncol=2)
    return fig


def figure_voids(current, flags, *, void_mm):
    """Void depth along the line: a map strip per rail and the depth with bands."""
    fig = Figure(figsize=(11, 5.2), layout="constrained")
    top, ax = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [1, 2.6]})
    rails = sorted(set(current["rail"]))
    vmax = max(2.0 * void_mm, float(np.nanmax(current["z_void_mm"])) if len(current) else 0)
    sc = top.scatter(current["km"], current["rail"].map(rails.index),
                     c=current["z_void_mm"], cmap="YlOrRd", vmin=0.0, vmax=vmax, marker="s",
                     s=120, edgecolors=np.where(current["z_void_mm"] >= void_mm, "C3", "0.6"),
                     linewidths=np.where(current["z_void_mm"] >= void_mm, 2.0, 0.5))
    top.set_yticks(range(len(rails)), [f"rail {r}" for r in rails])
    top.set_ylim(-0.7, len(rails) - 0.3)
    top.set_title("void depth map (colour: z_void; red edge: flagged)", fontsize=9)
    # one colour bar beside both panels keeps their km axes aligned
    fig.colorbar(sc, ax=[top, ax], label="z_void [mm] (map colour)", pad=0.01, aspect=30)
    colours = _rail_colours(current["rail"])
    for rail, g in current.groupby("rail"):
        ax.errorbar(g["km"], g["z_void_mm"], yerr=BAND_SIGMA * g["z_void_se_mm"], fmt="o",
                    color=colours[rail], ms=4, capsize=2, label=f"rail {rail} (± {BAND_SIGMA:g}σ)")
        ax.vlines(g["km"], 0, g["z_void_mm"], color=colours[rail], lw=0.8, alpha=0.6)
    ax.axhline(void_mm, color="C3", ls=":", label=f"flag: z_void ≥ {void_mm:g} mm")
    voided = flags[flags["voided"]]
    _label_flags(ax, voided, "z_void_mm")
    ax.set_xlabel("position along the line [km]")
    ax.set_ylabel("void depth z_void [mm]")
    ax.set_ylim(bottom=min(0.0, float(np.nanmin(current["z_void_mm"])) - 0.05))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    return fig


def determined_loads(axles):
    """The wheels of fitted records whose load the data determine.

    A load whose standard error exceeds ``MAX_REL_SE_LOAD`` of it (the fit's
    own warning threshold: a gap took the axle's basin, or a void trades the
    loads against its depth) is no measurement and stays out of the load
    statistics, where it would set the maximum.

    Returns
    -------
    determined : pandas.DataFrame
        The rows of ``axles`` of status ``ok`` with a determined load.
    n_left_out : int
        Wheels of status ``ok`` left out.
    """
    ok = axles[axles["status"] == "ok"]
    se_ok = ok["wheel_load_se_kN"] <= MAX_REL_SE_LOAD * ok["wheel_load_kN"].abs().clip(lower=1.0)
    return ok[se_ok], int((~se_ok).sum())


def figure_axle_loads(axles, nominal):
    """Wheel-load distributions per train type and vehicle, nominal loads marked."""
    ok, _ = determined_loads(axles)
    trains = sorted(ok["train_id"].dropna().unique())
    fig = Figure(figsize=(11, 2.6 * max(len(trains), 1) + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(max(len(trains), 1), 1))
    for ax, train in zip(axes, trains):
        g = ok[ok["train_id"] == train]
        vehicles = sorted(g["vehicle"].unique())
        data = [g.loc[g["vehicle"] == v, "wheel_load_kN"].to_numpy() for v in vehicles]
        ax.boxplot(data, positions=vehicles, widths=0.6, showfliers=True,
                   flierprops={"markersize": 3})
        loads = nominal.get(train)
        if loads is not None:
            ax.plot(vehicles, [loads[v] for v in vehicles], "_", color="C3", ms=18, mew=2,
                    label="catalogue nominal")
            ax.legend(fontsize=8, loc="upper right")
        n = g["record_id"].nunique()
        ax.set_title(f"{train}: {n} passage{'s' if n != 1 else ''}, {len(g)} wheels", fontsize=9)
        ax.set_ylabel("wheel load [kN]")
        ax.set_xlabel("vehicle (from the front of the train as catalogued)")
        sec = ax.secondary_yaxis("right", functions=(lambda f: 2 * f, lambda a: a / 2))
        sec.set_ylabel("axle load* [kN]")
        ax.grid(alpha=0.3, axis="y")
    fig.get_layout_engine().set(rect=(0, 0.03, 1, 0.97))
    fig.text(0.01, 0.005, "* axle load = 2 × wheel load, valid for a symmetrically loaded axle",
             fontsize=8)
    return fig


def figure_trend(locations, surveys, trend):
    """Stiffness and void depth along the line for every survey, worsening labelled."""
    fig = Figure(figsize=(11, 6.4), layout="constrained")
    ax_k, ax_z = fig.subplots(2, 1, sharex=True)
    for i, (_, s) in enumerate(surveys.iterrows()):
        g = locations[(locations["survey_id"] == s["survey_id"]) & (locations["n_used"] > 0)]
        label = f"{s['label']} ({s['date_first'][:10]})"
        for ax, col, se in ((ax_k, "stiffness_kN_per_mm", "stiffness_se_kN_per_mm"),
                            (ax_z, "z_void_mm", "z_void_se_mm")):
            ax.errorbar(g["km"] + 0.002 * (i - (len(surveys) - 1) / 2), g[col],
                        yerr=BAND_SIGMA * g[se], fmt="o", ms=4, capsize=2, color=f"C{i}",
                        label=label)
    for _, t in trend[trend["softer"]].iterrows():
        ax_k.annotate(f"{t['site']} {t['sensor']}: {t['stiffness_change_pct']:+.0f} %",
                      (t["km"], t["stiffness_after_kN_per_mm"]), xytext=(8, -4),
                      textcoords="offset points", fontsize=8, color="C3")
    for _, t in trend[trend["deeper"]].iterrows():
        ax_z.annotate(f"{t['site']} {t['sensor']}: {t['z_void_change_mm']:+.2f} mm",
                      (t["km"], t["z_void_after_mm"]), xytext=(8, -4),
                      textcoords="offset points", fontsize=8, color="C3")
    ax_k.set_ylabel("stiffness [kN/mm]")
    ax_z.set_ylabel("z_void [mm]")
    ax_z.set_xlabel("position along the line [km]")
    for ax in (ax_k, ax_z):
        ax.grid(alpha=0.3)
    handles, labels = ax_k.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside upper center", ncol=min(len(labels), 4),
               fontsize=8, title=f"survey (± {BAND_SIGMA:g}σ)", title_fontsize=8)
    return fig


# --- tables ----------------------------------------------------------------------------

@dataclass(frozen=True)
class Table:
    """A table as text cells, rendered the same way to HTML and PDF.

    Attributes
    ----------
    title : str
    columns : list of str
    rows : list of list of str
    marked : list of bool
        Rows to highlight (flagged, worsening, bad).
    anchors : list of str, optional
        HTML link target per row ("" for none).
    """

    title: str
    columns: list
    rows: list
    marked: list
    anchors: list = field(default_factory=list)


def _pm(value, se, digits):
    """Value and band as text; the band with one more digit, as it is often small."""
    if not np.isfinite(value):
        return "–", "–"
    return f"{value:.{digits}f}", f"{BAND_SIGMA * se:.{digits + 1}f}"


def _anchor(flag):
    return f"evidence-{flag['site']}-{flag['rail']}-{flag['sensor']}".replace(" ", "_")


def _flag_table(flags):
    rows = [[f["site"], f"{f['km']:.3f}", f["rail"], f["sensor"], f["label"],
             *_pm(f["stiffness_kN_per_mm"], f["stiffness_se_kN_per_mm"], 1),
             *_pm(f["z_void_mm"], f["z_void_se_mm"], 2), f["reason"]]
            for _, f in flags.iterrows()]
    return Table("Flagged locations", ["site", "km", "rail", "sensor", "survey",
                                       "k_r [kN/mm]", f"±{BAND_SIGMA:g}σ", "z_void [mm]",
                                       f"±{BAND_SIGMA:g}σ", "why"],
                 rows, [True] * len(rows), [_anchor(f) for _, f in flags.iterrows()])


def _overview_table(current, flags):
    flagged = {tuple(f[c] for c in _LOCATION): f for _, f in flags.iterrows()}
    rows, marked = [], []
    for _, r in current.iterrows():
        f = flagged.get(tuple(r[c] for c in _LOCATION))
        state = "" if f is None else " + ".join(
            w for w, on in (("soft", f["soft"]), ("void", f["voided"])) if on)
        rows.append([r["site"], f"{r['km']:.3f}", r["rail"], r["sensor"], r["label"],
                     f"{r['n_used']}/{r['n_records']}", r["trains"],
                     r["date_first"][:10] + ("" if r["date_first"][:10] == r["date_last"][:10]
                                             else f" – {r['date_last'][:10]}"),
                     *_pm(r["stiffness_kN_per_mm"], r["stiffness_se_kN_per_mm"], 1),
                     f"{r['L_m']:.3f}", *_pm(r["z_void_mm"], r["z_void_se_mm"], 2),
                     str(r["n_warnings"]) if r["n_warnings"] else "", state])
        marked.append(f is not None)
    return Table("Overview by site and sensor (each sensor's latest survey)",
                 ["site", "km", "rail", "sensor", "survey", "records used", "trains", "date",
                  "k_r [kN/mm]", f"±{BAND_SIGMA:g}σ", "L [m]", "z_void [mm]",
                  f"±{BAND_SIGMA:g}σ", "fit warnings", "flag"], rows, marked)


def _trend_table(trend):
    rows = [[t["site"], f"{t['km']:.3f}", t["rail"], t["sensor"], f"{t['before']} → {t['after']}",
             f"{t['stiffness_before_kN_per_mm']:.1f} → {t['stiffness_after_kN_per_mm']:.1f}",
             f"{t['stiffness_change_pct']:+.1f}" + (" *" if t["significant_stiffness"] else ""),
             f"{t['z_void_before_mm']:.2f} → {t['z_void_after_mm']:.2f}",
             f"{t['z_void_change_mm']:+.3f}" + (" *" if t["significant_z_void"] else ""),
             "worse" if t["worsening"] else ""] for _, t in trend.iterrows()]
    return Table("Change between the two latest surveys (* beyond "
                 f"{BAND_SIGMA:g}σ of the difference)",
                 ["site", "km", "rail", "sensor", "surveys", "k_r [kN/mm]", "change [%]",
                  "z_void [mm]", "change [mm]", ""], rows, list(trend["worsening"]))


def _axle_table(axles):
    ok, _ = determined_loads(axles)
    every = axles[axles["status"] == "ok"].groupby("train_id").size()
    rows = []
    for train, n_wheels in every.items():
        g = ok[ok["train_id"] == train]
        w = g["wheel_load_kN"]
        stats = ([f"{w.median():.1f}", f"{w.quantile(0.05):.1f} – {w.quantile(0.95):.1f}",
                  f"{w.max():.1f}", f"{2 * w.max():.1f}"] if len(g) else ["–"] * 4)
        rows.append([train, str(g["record_id"].nunique()), str(len(g)),
                     str(int(n_wheels) - len(g))] + stats)
    return Table("Wheel loads by train type", ["train", "passages", "wheels",
                                               f"left out (SE > {100 * MAX_REL_SE_LOAD:g} %)",
                                               "median [kN]", "5–95 % [kN]", "max [kN]",
                                               "max axle load* [kN]"],
                 rows, [False] * len(rows))


def _bad_table(records, surveys):
    labels = surveys.set_index("survey_id")["label"]
    bad = records[records["status"] == "error"].sort_values(["survey_id", "manifest_row"])
    rows = [[labels[b["survey_id"]], str(b["manifest_row"]), b["path"], b["site"],
             f"{b['km']:.3f}", b["train"], b["error"]] for _, b in bad.iterrows()]
    return Table("Records that could not be fitted", ["survey", "manifest row", "record",
                                                       "site", "km", "train", "reason"],
                 rows, [True] * len(rows))


def _minutes(iso):
    """'2026-12-12T12:14:55+00:00' as '2026-12-12 12:14'."""
    return iso[:16].replace("T", " ")


def _survey_table(surveys, records):
    rows = []
    for _, s in surveys.iterrows():
        r = records[records["survey_id"] == s["survey_id"]]
        counts = r["status"].value_counts()
        options = json.loads(s["options_json"])
        rows.append([str(s["survey_id"]), s["label"], s["manifest_path"],
                     s["manifest_sha256"][:12], f"{s['date_first'][:10]} – {s['date_last'][:10]}",
                     f"{counts.get('ok', 0)} / {counts.get('error', 0)} / "
                     f"{counts.get('pending', 0)}",
                     ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                               for k, v in options.items()), s["toolkit_version"],
                     _minutes(s["started_utc"]),
                     _minutes(s["finished_utc"]) if s["finished_utc"] else "not finished"])
    return Table("Surveys in this report", ["id", "label", "manifest", "sha256", "dates",
                                            "ok / error / pending", "fit options", "trackid",
                                            "started (UTC)", "finished (UTC)"],
                 rows, [s[-1] == "not finished" for s in rows])


# --- the report ------------------------------------------------------------------------

@dataclass
class Report:
    """Everything a report shows, computed once, written by :func:`write_html`
    and :func:`write_pdf`.

    Attributes
    ----------
    db : str
    stiffness_drop, void_mm : float
        Thresholds used.
    surveys, records, locations, current, flags, trend : pandas.DataFrame
        See :func:`load_results`, :func:`location_estimates`,
        :func:`current_state`, :func:`flag_locations`, :func:`survey_trend`.
    tables : dict of str to Table
    figures : dict of str to matplotlib.figure.Figure
    evidence : list of Evidence
    """

    db: str
    stiffness_drop: float
    void_mm: float
    surveys: pd.DataFrame
    records: pd.DataFrame
    locations: pd.DataFrame
    current: pd.DataFrame
    flags: pd.DataFrame
    trend: pd.DataFrame
    tables: dict
    figures: dict
    evidence: list

    @property
    def bad(self):
        """Records stored with an error."""
        return self.records[self.records["status"] == "error"]

    @property
    def n_pending(self):
        return int((self.records["status"] == "pending").sum())


def _nominal_wheel_loads(records, surveys):
    """Per train id, the catalogue's mean nominal wheel load per vehicle [kN]."""
    from .survey import resolve_train

    folders = surveys.set_index("survey_id")["manifest_path"].map(lambda p: Path(p).parent)
    out = {}
    for _, r in records.dropna(subset=["train_id"]).drop_duplicates("train_id").iterrows():
        try:
            train = resolve_train(folders[r["survey_id"]], r["train"])
        except (OSError, ValueError):
            continue     # the train file has gone: the figure shows the loads without it
        loads = train.nominal_wheel_loads_N * 1e-3
        out[r["train_id"]] = {v: float(np.nanmean(loads[train.axle_vehicle == v]))
                              for v in range(len(train.vehicles))}
    return out


def build_report(db, *, stiffness_drop=STIFFNESS_DROP_DEFAULT, void_mm=VOID_MM_DEFAULT,
                 surveys=None, evidence=True):
    """Compute the tables, figures and evidence of a report.

    Parameters
    ----------
    db : str or path-like
        Results store.
    stiffness_drop : float
        Flag stiffness below ``(1 - stiffness_drop)`` times the line median.
    void_mm : float
        Flag void depth at or above this [mm].
    surveys : list of str, optional
        Survey ids or labels; default all.
    evidence : bool
        Fit the record shown for each flagged location again to plot it.

    Returns
    -------
    Report
    """
    if not 0.0 < stiffness_drop < 1.0:
        raise ValueError(f"stiffness_drop must be a fraction between 0 and 1, "
                         f"got {stiffness_drop}")
    data = load_results(db, surveys=surveys)
    s, records = data["surveys"], data["records"]
    locations = location_estimates(records)
    current = current_state(locations, s)
    flags = flag_locations(current, stiffness_drop=stiffness_drop, void_mm=void_mm)
    trend = survey_trend(locations, s) if len(s) > 1 else pd.DataFrame()
    tables = {"flags": _flag_table(flags), "overview": _overview_table(current, flags),
              "axles": _axle_table(data["axles"]), "bad": _bad_table(records, s),
              "surveys": _survey_table(s, records)}
    figures = {}
    if len(current):
        figures["stiffness"] = figure_stiffness(current, records, flags,
                                                stiffness_drop=stiffness_drop)
        figures["voids"] = figure_voids(current, flags, void_mm=void_mm)
    if (data["axles"]["status"] == "ok").any():
        figures["axles"] = figure_axle_loads(data["axles"], _nominal_wheel_loads(records, s))
    if len(trend):
        tables["trend"] = _trend_table(trend)
        figures["trend"] = figure_trend(locations, s, trend)
    ev = ([_evidence(f, records, s, data["findings"]) for _, f in flags.iterrows()]
          if evidence else [])
    return Report(str(db), stiffness_drop, void_mm, s, records, locations, current, flags,
                  trend, tables, figures, ev)


# --- HTML ------------------------------------------------------------------------------

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;margin:0;
color:#1d2327;background:#f4f5f7;line-height:1.4}
main{max-width:1240px;margin:0 auto;padding:24px 32px 48px;background:#fff}
h1{font-size:26px;margin:0 0 4px}h2{font-size:19px;margin:34px 0 8px;padding-bottom:4px;
border-bottom:2px solid #d0d4da}h3{font-size:15px;margin:22px 0 6px}
.sub{color:#5b6570;font-size:13px;margin-bottom:18px}
.cards{display:flex;gap:12px;flex-wrap:wrap;margin:14px 0 4px}
.card{flex:1 1 150px;border:1px solid #d0d4da;border-radius:6px;padding:10px 14px}
.card b{display:block;font-size:24px}.card span{color:#5b6570;font-size:12px}
.card.alert{border-color:#c0392b;background:#fdf1ef}.card.alert b{color:#c0392b}
table{border-collapse:collapse;font-size:12.5px;margin:6px 0 10px;width:100%}
th{background:#eef0f3;text-align:left;padding:5px 7px;border-bottom:1px solid #c4c9d0;
white-space:nowrap}td{padding:4px 7px;border-bottom:1px solid #e6e8eb;vertical-align:top}
td.n{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
tr.mark td{background:#fdf1ef}tr.mark td:first-child{border-left:3px solid #c0392b}
td.reason{font-size:12px;max-width:520px;word-break:break-word}
img{max-width:100%;border:1px solid #e6e8eb;margin:4px 0}
.note{color:#5b6570;font-size:12.5px}.evidence{border-left:3px solid #c0392b;
padding:2px 0 8px 14px;margin:16px 0}.ok{color:#1e7e34}
a{color:#1a5fb4}code{background:#eef0f3;padding:0 3px;border-radius:3px}
"""

_NUMERIC = ("km", "[kN/mm]", "[mm]", "σ", "[m]", "[%]", "[kN]", "records used", "passages",
            "wheels", "manifest row", "fit warnings", "id")


def _png_base64(fig):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _img(fig, alt):
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{_png_base64(fig)}">'


def _numeric_columns(columns):
    """Which columns hold numbers (aligned right)."""
    return [any(k in c for k in _NUMERIC) for c in columns]


def _html_table(table, *, empty="none"):
    if not table.rows:
        return f'<p class="note">{html.escape(empty)}</p>'
    numeric = _numeric_columns(table.columns)
    head = "".join(f"<th>{html.escape(c)}</th>" for c in table.columns)
    body = []
    for i, row in enumerate(table.rows):
        cells = []
        for j, cell in enumerate(row):
            text = html.escape(str(cell))
            if j == 0 and table.anchors and table.anchors[i]:
                text = f'<a href="#{table.anchors[i]}">{text}</a>'
            cls = "n" if numeric[j] else ("reason" if table.columns[j] in ("why", "reason")
                                          else "")
            cells.append(f'<td class="{cls}">{text}</td>' if cls else f"<td>{text}</td>")
        body.append('<tr class="mark">' if table.marked[i] else "<tr>")
        body.append("".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _summary_cards(report):
    r = report.records
    n_soft, n_void = int(report.flags["soft"].sum()), int(report.flags["voided"].sum())
    worse = int(report.trend["worsening"].sum()) if len(report.trend) else 0
    cards = [(len(report.current), "sensor locations", False),
             (int((r["status"] == "ok").sum()), "records fitted", False),
             (len(report.bad), "records not fitted", len(report.bad) > 0),
             (n_soft, f"soft (>{100 * report.stiffness_drop:.0f} % below median)", n_soft > 0),
             (n_void, f"voided (≥{report.void_mm:g} mm)", n_void > 0)]
    if len(report.trend):
        cards.append((worse, "worsening since the previous survey", worse > 0))
    if report.n_pending:
        cards.append((report.n_pending, "records not yet fitted (survey unfinished)", True))
    return '<div class="cards">' + "".join(
        f'<div class="card{" alert" if alert else ""}"><b>{n}</b><span>{html.escape(t)}</span>'
        "</div>" for n, t, alert in cards) + "</div>"


def _evidence_html(ev):
    f, r = ev.flag, ev.record
    parts = [f'<div class="evidence" id="{_anchor(f)}">',
             f"<h3>{html.escape(f'{f.site} km {f.km:.3f}, rail {f.rail}, sensor {f.sensor}')}"
             "</h3>", f"<p>{html.escape(f['reason'])}.</p>",
             f'<p class="note">Location from {f.n_used} record(s) ({html.escape(f.trains)}). '
             f"Record shown: <code>{html.escape(r['path'])}</code> ({html.escape(r['train'])}, "
             f"{r['date'][:10]}, {r['speed_m_s'] * 3.6:.0f} km/h): k_r = "
             f"{r['stiffness_kN_per_mm']:.1f} ± {r['stiffness_se_kN_per_mm']:.1f} kN/mm, z_void = "
             f"{r['z_void_mm']:.2f} ± {r['z_void_se_mm']:.2f} mm (± 1σ of the fit), rms residual "
             f"{r['rms_residual_mm'] * 1e3:.1f} µm.</p>"]
    if r["verdict"]:
        parts.append(f"<p>Diagnosis verdict: <b>{html.escape(str(r['verdict']))}</b></p>")
    for x in ev.findings:
        parts.append(f"<p class=\"note\">Finding <b>{html.escape(x['cause'])}</b> "
                     f"{html.escape(x['parameters_json'] or '')}: rms {x['rms_before_mm']:.4f} → "
                     f"{x['rms_after_mm']:.4f} mm, ΔBIC {x['delta_bic']:.1f}</p>")
    if ev.figure is not None:
        parts.append(_img(ev.figure, f"fit of {r['path']}"))
    if ev.note:
        parts.append(f'<p class="note">{html.escape(ev.note)}</p>')
    parts.append("</div>")
    return "".join(parts)


def _method_html(report):
    return (
        "<p class=\"note\">Each record is fitted with Eq. (10) of the elastic line (trackid fit): "
        "wheel loads, characteristic length L and void depth z_void. The stiffness is the "
        "rail-level stiffness k_r = 8EI/L³ of the whole passage. A sensor location's value is "
        "the mean of its converged records; its standard error σ is the larger of the one the "
        "fits' standard errors give and the one the scatter between records gives; bands and "
        f"error bars are ± {BAND_SIGMA:g}σ. The line median is the median of the locations of "
        f"a survey. Flags: stiffness more than {100 * report.stiffness_drop:.0f} % below the "
        f"line median, or z_void ≥ {report.void_mm:g} mm, in each location's latest survey. "
        "A change between surveys is marked * when it exceeds "
        f"{BAND_SIGMA:g}σ of the difference, and called worse when it is also a stiffness "
        f"loss of at least {TREND_MIN_STIFFNESS_PCT:g} % or a void deepening of at least "
        f"{TREND_MIN_VOID_MM:g} mm.</p>")


def write_html(report, path):
    """Write the report as one self-contained HTML file (figures inline).

    Returns
    -------
    pathlib.Path
    """
    t = report.tables
    s = report.surveys
    title = "Track stiffness and void report"
    when = dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    parts = [f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>{title}"
             f"</title><style>{_CSS}</style></head><body><main>", f"<h1>{title}</h1>",
             f'<div class="sub">{len(s)} survey(s): '
             + html.escape(", ".join(f"{x.label} ({x.date_first[:10]} – {x.date_last[:10]})"
                                     for x in s.itertuples()))
             + f" &middot; results store <code>{html.escape(report.db)}</code> &middot; "
             f"trackid {__version__} &middot; {when}</div>", _summary_cards(report),
             "<h2>Flagged locations</h2>",
             _html_table(t["flags"], empty="No location passes the thresholds."),
             "<h2>Stiffness along the line</h2>"]
    if "stiffness" in report.figures:
        parts.append(_img(report.figures["stiffness"], "stiffness along the line"))
    parts.append("<h2>Void depth along the line</h2>")
    if "voids" in report.figures:
        parts.append(_img(report.figures["voids"], "void depth map"))
    if "trend" in t:
        parts += ["<h2>Trend between surveys</h2>", _img(report.figures["trend"], "trend"),
                  _html_table(t["trend"])]
    parts += [f"<h2>{html.escape(t['overview'].title)}</h2>",
              _html_table(t["overview"], empty="No record was fitted."),
              "<h2>Axle loads by train type</h2>", _html_table(t["axles"], empty="none")]
    if "axles" in report.figures:
        parts.append(_img(report.figures["axles"], "axle loads"))
    parts.append("<h2>Evidence for the flagged locations</h2>")
    parts += ([_evidence_html(ev) for ev in report.evidence]
              or ['<p class="note">No location flagged.</p>'])
    parts += [f"<h2>{html.escape(t['bad'].title)}</h2>",
              _html_table(t["bad"], empty="Every record was fitted."),
              "<h2>Surveys and method</h2>", _html_table(t["surveys"]), _method_html(report),
              "</main></body></html>"]
    path = Path(path)
    path.write_text("\n".join(parts), encoding="utf-8")
    return path


# --- PDF -------------------------------------------------------------------------------

_PAGE = (11.69, 8.27)     # A4 landscape [in]


def _text_pages(pdf, table, *, empty="none", lines_per_page=44, max_width=60):
    """A table as monospaced text on as many A4 pages as it needs; long cells wrap."""
    cols = table.columns
    numeric = _numeric_columns(cols)
    widths = [min(max([len(c)] + [len(str(r[j])) for r in table.rows]), max_width)
              for j, c in enumerate(cols)]

    def lines_of(cells):
        wrapped = [textwrap.wrap(str(c), w) or [""] for c, w in zip(cells, widths)]
        return ["  ".join((c.rjust(w) if n else c.ljust(w)) for c, w, n in
                          zip(parts, widths, numeric)).rstrip()
                for parts in itertools.zip_longest(*wrapped, fillvalue="")]

    head = lines_of(cols)
    rule = "-" * (sum(widths) + 2 * (len(widths) - 1))
    pages, page = [], []
    for row in table.rows:
        block = lines_of(row)
        if page and len(page) + len(block) > lines_per_page:
            pages.append(page)
            page = []
        page += block
    pages.append(page or [empty])
    for i, body in enumerate(pages):
        fig = Figure(figsize=_PAGE)
        title = table.title + (f" (page {i + 1} of {len(pages)})" if len(pages) > 1 else "")
        fig.text(0.04, 0.95, title, fontsize=13, weight="bold")
        text = "\n".join(head + [rule] + body)
        # the widest line fills at most the page width (a monospace glyph is 0.6 em)
        size = min(8.5, 0.92 * _PAGE[0] * 72 / (0.6 * len(rule)))
        fig.text(0.04, 0.91, text, fontsize=size, family="monospace", va="top")
        pdf.savefig(fig)


def _pdf_title_page(pdf, report):
    fig = Figure(figsize=_PAGE)
    fig.text(0.06, 0.88, "Track stiffness and void report", fontsize=22, weight="bold")
    s = report.surveys
    lines = [f"results store: {report.db}", f"trackid {__version__}, "
             f"{dt.datetime.now():%Y-%m-%d %H:%M}", ""]
    lines += [f"survey {x.survey_id}: {x.label} ({x.date_first[:10]} – {x.date_last[:10]})"
              for x in s.itertuples()]
    r = report.records
    lines += ["", f"{len(report.current)} sensor locations, {int((r['status'] == 'ok').sum())} "
              f"records fitted, {len(report.bad)} not fitted, {report.n_pending} pending",
              f"{len(report.flags)} flagged location(s): stiffness more than "
              f"{100 * report.stiffness_drop:.0f} % below the line median, or z_void ≥ "
              f"{report.void_mm:g} mm"]
    if len(report.trend):
        lines.append(f"{int(report.trend['worsening'].sum())} location(s) worsening since the "
                     "previous survey")
    fig.text(0.06, 0.80, "\n".join(lines), fontsize=11, va="top", linespacing=1.5)
    pdf.savefig(fig)


def _pdf_evidence_page(pdf, ev):
    """The evidence of one flag on one page: what was found, then the fit.

    The fit figure is placed as an image so that it is not changed for the
    HTML report.
    """
    f, r = ev.flag, ev.record
    lines = [f"Evidence: {f.site} km {f.km:.3f}, rail {f.rail}, sensor {f.sensor}", f["reason"],
             f"record {r['path']} ({r['train']}, {r['date'][:10]}): k_r "
             f"{r['stiffness_kN_per_mm']:.1f} ± {r['stiffness_se_kN_per_mm']:.1f} kN/mm, z_void "
             f"{r['z_void_mm']:.2f} ± {r['z_void_se_mm']:.2f} mm (± 1σ of the fit)"]
    if r["verdict"]:
        lines.append(f"diagnosis verdict: {r['verdict']}")
    lines += [f"finding {x['cause']}: rms {x['rms_before_mm']:.4f} → {x['rms_after_mm']:.4f} mm,"
              f" ΔBIC {x['delta_bic']:.1f}" for x in ev.findings]
    if ev.note:
        lines.append(ev.note)
    page = Figure(figsize=_PAGE)
    page.text(0.04, 0.96, lines[0], fontsize=13, weight="bold", va="top")
    page.text(0.04, 0.915, "\n".join(lines[1:]), fontsize=9.5, va="top", linespacing=1.4)
    if ev.figure is not None:
        buf = io.BytesIO()
        ev.figure.savefig(buf, format="png", dpi=150)
        buf.seek(0)
        ax = page.add_axes((0.04, 0.02, 0.92, 0.76))
        ax.imshow(matplotlib.image.imread(buf))
        ax.set_axis_off()
    pdf.savefig(page)


def write_pdf(report, path):
    """Write the report as a PDF (A4 landscape pages, the same content as the HTML).

    Returns
    -------
    pathlib.Path
    """
    t = report.tables
    path = Path(path)
    with PdfPages(path) as pdf:
        _pdf_title_page(pdf, report)
        _text_pages(pdf, t["flags"], empty="No location passes the thresholds.")
        for name in ("stiffness", "voids", "trend"):
            if name in report.figures:
                pdf.savefig(report.figures[name])
        if "trend" in t:
            _text_pages(pdf, t["trend"])
        _text_pages(pdf, t["overview"], empty="No record was fitted.")
        if "axles" in report.figures:
            pdf.savefig(report.figures["axles"])
        _text_pages(pdf, t["axles"])
        for ev in report.evidence:
            _pdf_evidence_page(pdf, ev)
        _text_pages(pdf, t["bad"], empty="Every record was fitted.", max_width=80)
        _text_pages(pdf, t["surveys"], max_width=40)
        info = pdf.infodict()
        info["Title"] = "Track stiffness and void report"
        info["Creator"] = f"trackid {__version__}"
    return path
