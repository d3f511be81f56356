"""The benchmark of ``trackid diagnose`` on records with one hidden cause.

``python -m trackid.diagnose_table --cases 50`` generates ``--cases`` records
per hidden cause (and clean ones) at each noise level of
:data:`trackid.hidden.NOISE_LEVELS` with :func:`trackid.hidden.hidden_cause_record`
(seeds ``--first-seed`` onward: the README's table starts at 100, the
diagnosis was developed on seeds below 100), diagnoses each, and prints the
table kept in the README: share of correct verdicts, the median relative
error of the cause's main parameter over the correctly diagnosed cases, the
share of those whose truth lies within two of the reported standard errors
(95 % were the model right and the errors random), and
how many records hide an effect too small for the verdict to name: the base
fit's RMS exceeds that of the record's twin without the cause
(:data:`trackid.hidden.SWITCHED_OFF`; for causes without one, the noise), in
quadrature (sqrt(rms^2 - rms_twin^2)), by less than the cause's extension
must explain (``Model.min_explained`` noise levels). For clean records the correct verdict is ``none``; the share of
other verdicts is the false-discovery rate.
Each case is also written as a JSON line to ``--log`` so that a partial run
can be summarised with ``--summarise LOG [LOG ...]`` (the logs merged).
"""
import argparse
import sys
import time

import numpy as np

from .diagnose import EXTENSIONS, diagnose, explained_threshold_mm, is_candidate, rms_beyond
from .hidden import (ALSO_SHOWS, HIDDEN, MEASURED_ON, NOISE_LEVELS, SWITCHED_OFF,
                     expected_verdict, hidden_cause_record, size_names)
from .identify import fit_record
from .record import RecordError
from .workers import add_batch_options, run_batch

#: The parameter compared with the truth per cause: (reported name, truth name, scale).
MAIN_PARAMETER = {
    "foundation_damping": ("damping_MN_s_per_m2", "damping_MN_s_per_m2", 1.0),
    "void_zone": ("z_void_mm", "z_void_mm", 1.0),
    "nonlinear_foundation": ("stiffening_ratio", "stiffening_ratio", 1.0),
    "sensor_base_motion": ("ground_mm_per_100kN", "ground_mm_per_100kN", 1.0),
    "speed_change": ("acceleration_m_s2", "acceleration_m_s2", 1.0),
    "baseline_drift": ("drift_across_passage_mm", "drift_across_passage_mm", 1.0),
    "discrete_supports": ("spacing_m", "spacing_m", 1.0),
    "track_grid_resonance": ("frequency_hz", "frequency_hz", 1.0),
    "zero_line_step": ("step_mm", "step_mm", 1.0),
}
#: A reported name that logs of earlier versions lack: (the name they have, scale).
#: Before the drift's order grew with the passage (session 38) it was P1 and
#: P2, whose change across the passage is 2 P1 (P2 is even).
LOGGED_BEFORE = {"drift_across_passage_mm": ("drift_P1_mm", 2.0)}


def run_case(cause, seed, noise, sizes=None):
    """Diagnose one generated record (``sizes`` as for :func:`hidden_cause_record`); a dict for the log."""
    t0 = time.perf_counter()
    out = {"cause": cause, "seed": seed, "noise": noise}
    if sizes:
        out["sizes"] = sizes
    try:
        rec, train, truth = hidden_cause_record(cause, seed=seed, noise=noise, sizes=sizes)
    except ValueError as e:     # sizes the seed's train cannot take (it stops before the sensor)
        if not sizes:
            raise
        out.update(verdict="not generated", error=str(e))
        return out
    out.update(truth=truth, simulate_s=time.perf_counter() - t0)
    try:
        d = diagnose(fit_record(rec, train))
    except Exception as e:          # a refused record is a wrong verdict, logged
        out.update(verdict="error", error=f"{type(e).__name__}: {e}")
        return out
    out.update(logged_diagnosis(d, cause))
    # a twin that trackid fit refuses is logged; the effect is then measured
    # against the noise (below_noise)
    try:
        if cause in MEASURED_ON:
            pair = {**(sizes or {}), **MEASURED_ON[cause]}
            out["reference_base_rms_mm"] = base_rms_mm(*hidden_cause_record(
                cause, seed=seed, noise=noise, sizes=pair)[:2])
        if cause in SWITCHED_OFF:
            out["twin_base_rms_mm"] = twin_base_rms_mm(cause, seed, noise, sizes)
    except RecordError as e:
        out["twin_error"] = str(e)
    return out


def logged_diagnosis(d, cause):
    """The log's fields of diagnosis ``d`` of a record that hides ``cause``: the verdict, the
    expected finding's parameters (``found``, ``found_se``) and every finding's gain, parameters
    and standard errors, so that a verdict rule can be studied on the log, wrong verdicts too."""
    f = d.finding(expected_verdict(cause)) if cause != "clean" else None
    return dict(verdict=d.verdict, diagnose_s=d.seconds, noise_mm=d.noise_mm,
                base_rms_mm=(d.base_as_read or d.base).rms_mm,
                found=f.parameters if f else {}, found_se=f.se if f else {},
                findings={g.cause: {"explained_mm": g.explained_mm, "rms_after_mm": g.rms_after_mm,
                                    "delta_bic": g.delta_bic,
                                    "candidate": bool(is_candidate(g, d.noise_mm)),
                                    "parameters": g.parameters, "se": g.se}
                          for g in d.findings})


def twin_base_rms_mm(cause, seed, noise, sizes=None):
    """RMS [mm] of the base fit to the record's twin without ``cause``
    (:data:`trackid.hidden.SWITCHED_OFF`: the same train, track and noise)."""
    rec, train, _ = hidden_cause_record(cause, seed=seed, noise=noise,
                                        sizes={**(sizes or {}), **SWITCHED_OFF[cause]})
    return base_rms_mm(rec, train)


def base_rms_mm(record, train):
    """RMS [mm] of the diagnosis' base fit (Eq. 10) to ``record``, without extensions or hold-out."""
    return diagnose(fit_record(record, train), causes=(), holdout=False).base.rms_mm


def is_lower_bound(case):
    """The void's depth came out as a lower bound only (the wheels never close the gap,
    or closing it explains no more than leaving it open)."""
    return (case["verdict"] == expected_verdict(case["cause"]) == "void_zone"
            and "z_void_lower_bound_mm" in case["found"])


def is_listed_beside(case):
    """The verdict is another cause's, yet the finding of the one hidden is a
    candidate (:func:`trackid.diagnose.is_candidate`): a record that shows two
    effects (the two-layer track's sleepers beside its damping) names the larger."""
    want = expected_verdict(case["cause"])
    found = case.get("findings", {}).get(want)
    return case["verdict"] not in (want, "not generated") and bool(found and found["candidate"])


def main_parameter(case):
    """(found, truth, reported standard error) of the cause's main parameter,
    in the truth's terms; None where the verdict is wrong or the depth is a
    lower bound. The standard error is NaN where the log has none."""
    want = expected_verdict(case["cause"])
    spec = MAIN_PARAMETER.get(want)
    if spec is None or case["verdict"] != want or is_lower_bound(case):
        return None
    name, truth_name, scale = spec
    if name not in case["found"] and name in LOGGED_BEFORE:
        name, scale = LOGGED_BEFORE[name]
    se = case.get("found_se", {}).get(name)
    return (scale * case["found"][name], case["truth"][truth_name],
            float("nan") if se is None else scale * se)


def relative_error(case):
    """|found - truth| / |truth| of the cause's main parameter, or None (also for a lower bound)."""
    p = main_parameter(case)
    return None if p is None else abs(p[0] - p[1]) / max(abs(p[1]), 1e-12)


def within_two_se(case):
    """The truth lies within two reported standard errors; None where not known."""
    p = main_parameter(case)
    return None if p is None or not np.isfinite(p[2]) else bool(abs(p[0] - p[1]) <= 2 * p[2])


def below_noise(case):
    """The effect the base fit leaves of the hidden cause is under the noise
    levels its cause's extension must explain (``Model.min_explained``).

    The effect is sqrt(base rms^2 - twin rms^2) where the log has the base
    fit to the record's twin without the cause (``twin_base_rms_mm``), else
    sqrt(base rms^2 - noise^2), which also counts what the static line
    misses of every passage's dynamics. Where the effect is measured on
    another pair of records (:data:`trackid.hidden.MEASURED_ON`), the base
    rms is that of the pair's first (``reference_base_rms_mm``)."""
    want = expected_verdict(case["cause"])
    if "base_rms_mm" not in case or want not in EXTENSIONS:
        return False
    effect = rms_beyond(case.get("reference_base_rms_mm", case["base_rms_mm"]),
                        case.get("twin_base_rms_mm", case["noise_mm"]))
    return effect < explained_threshold_mm(want, case["noise_mm"])


def larger_effect(case):
    """The verdict that names the larger of a two-effect record's effects
    (:data:`trackid.hidden.ALSO_SHOWS`) among those above their extensions'
    thresholds, ``none`` where neither is; None for other records or a log
    without the pair's RMS.

    The hidden effect is measured on the pair of
    :data:`trackid.hidden.MEASURED_ON` (as in :func:`below_noise`), the
    other as sqrt(base rms^2 - rms^2 of the pair's first): on the ballast
    row, the sleepers' ripple on the damped track."""
    other = ALSO_SHOWS.get(case["cause"])
    if other is None or "reference_base_rms_mm" not in case:
        return None
    effects = {expected_verdict(case["cause"]): rms_beyond(case["reference_base_rms_mm"],
                                                           case["twin_base_rms_mm"]),
               other: rms_beyond(case["base_rms_mm"], case["reference_base_rms_mm"])}
    shown = {cause: e for cause, e in effects.items()
             if e >= explained_threshold_mm(cause, case["noise_mm"])}
    return max(shown, key=shown.get) if shown else "none"


def summarise(cases):
    """The README table (markdown) from logged cases."""
    rows = ["| hidden cause | noise | cases | correct verdict | median parameter error | "
            "truth within 2 SE | most frequent wrong verdict | effect below the threshold |",
            "|---|---|---|---|---|---|---|---|"]
    skipped = [c for c in cases if c["verdict"] == "not generated"]
    cases = [c for c in cases if c["verdict"] != "not generated"]
    for noise in NOISE_LEVELS:
        for cause in HIDDEN:
            sel = [c for c in cases if c["cause"] == cause and c["noise"] == noise]
            if not sel:
                continue
            want = expected_verdict(cause)
            ok = sum(c["verdict"] == want for c in sel)
            errs = [e for e in map(relative_error, sel) if e is not None]
            wrong = [c["verdict"] for c in sel if c["verdict"] != want]
            # ties named in alphabetical order (a set's order changes from run to run)
            common = max(sorted(set(wrong)), key=wrong.count) if wrong else "-"
            err = f"{100 * np.median(errs):.0f} %" if errs else "-"
            covered = [w for w in map(within_two_se, sel) if w is not None]
            cover = f"{sum(covered)}/{len(covered)}" if covered else "-"
            label = {"clean": "clean (false discoveries)"}.get(cause, cause if want == cause
                                                                else f"{cause} ({want})")
            hidden = "-" if cause == "clean" else str(sum(map(below_noise, sel)))
            rows.append(f"| {label} | {noise} | {len(sel)} | {ok}/{len(sel)} "
                        f"({100 * ok / len(sel):.0f} %) | {err} | {cover} | {common} | {hidden} |")
    for cause in HIDDEN:
        for noise in NOISE_LEVELS:
            sel = [c for c in cases if c["cause"] == cause and c["noise"] == noise]
            below = [c for c in sel if below_noise(c)]
            if below:
                named = lambda group: sum(c["verdict"] == expected_verdict(cause) for c in group)
                above = [c for c in sel if not below_noise(c)]
                rows.append(f"\n{cause} at {noise}: {named(above)} of the {len(above)} records above "
                            f"the threshold named, {named(below)} of the {len(below)} below.")
            larger = [(c, larger_effect(c)) for c in sel if larger_effect(c) is not None]
            if larger:
                each = ", ".join(f"{v} {sum(c['verdict'] == v for c, w in larger if w == v)} of "
                                 f"{sum(w == v for _, w in larger)}" for v in sorted({w for _, w in larger}))
                rows.append(f"\n{cause} at {noise}: {sum(c['verdict'] == w for c, w in larger)} of the "
                            f"{len(larger)} verdicts name the larger of the record's two effects above "
                            f"its threshold ({each}).")
            listed = [c for c in sel if is_listed_beside(c)]
            if listed:
                verdicts = sorted({c["verdict"] for c in listed})
                rows.append(f"\n{cause} at {noise}: {len(listed)} of the other verdicts "
                            f"({', '.join(verdicts)}) list {expected_verdict(cause)} "
                            "among their candidate findings.")
            bounds = [c for c in sel if is_lower_bound(c)]
            if not bounds:
                continue
            excess = np.array([c["found"]["z_void_lower_bound_mm"] - c["truth"]["z_void_mm"] for c in bounds])
            rows.append(f"\n{cause} at {noise}: in {len(bounds)} correct verdicts the wheels never close "
                        f"the gap in the fitted model (or close it by a hair) and the depth is "
                        f"reported as a lower bound "
                        f"(left out of the parameter error); the bound held in {np.sum(excess <= 0)}"
                        + (f", the others exceed the depth by {excess.max():.2f} mm at most"
                           if excess.max() > 0 else "") + ".")
    cost = [c["diagnose_s"] for c in cases if "diagnose_s" in c]
    if cost:
        rows.append(f"\nDiagnosis cost per record: median {np.median(cost):.1f} s, "
                    f"90th percentile {np.percentile(cost, 90):.1f} s.")
    if skipped:
        rows.append(f"\nNot generated (left out): {len(skipped)} cases, e.g. {skipped[0]['error']}")
    return "\n".join(rows)


def parse_sizes(ap, text, causes):
    """``--sizes`` as a dict, checked against every cause of the run (``ap.error`` if not one's)."""
    sizes = {}
    for item in filter(None, text.split(",")):
        name, sep, value = item.partition("=")
        try:
            sizes[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep:
            ap.error(f"--sizes: {item!r} is not NAME=VALUE with a number")
    for cause in causes:
        allowed = size_names(cause)
        unknown = sorted(set(sizes) - set(allowed))
        if unknown:
            ap.error(f"--sizes: {', '.join(unknown)} not a parameter of {cause} records; "
                     f"expected some of {', '.join(sorted(allowed))}")
    return sizes


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m trackid.diagnose_table", description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=50, help="records per cause and noise level")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--noise", default=",".join(NOISE_LEVELS),
                    help=f"comma-separated noise levels of {', '.join(NOISE_LEVELS)}")
    ap.add_argument("--causes", default=",".join(HIDDEN),
                    help=f"comma-separated causes of {', '.join(HIDDEN)}")
    ap.add_argument("--sizes", default="", metavar="NAME=VALUE,...",
                    help="hidden parameters set instead of drawn, in the units of their names "
                         "(speed_m_s, L_m, vehicles and those of trackid.hidden.SIZES), e.g. "
                         "acceleration_m_s2=1.5")
    add_batch_options(ap, log_default="diagnose_table.jsonl", summary="table")
    args = ap.parse_args(argv)
    for option, given, known in (("--noise", args.noise, NOISE_LEVELS),
                                 ("--causes", args.causes, HIDDEN)):
        unknown = [v for v in given.split(",") if v not in known]
        if unknown:
            ap.error(f"{option}: unknown {', '.join(unknown)}; expected some of {', '.join(known)}")
    sizes = parse_sizes(ap, args.sizes, args.causes.split(","))
    jobs = [(c, s, n, sizes) for n in args.noise.split(",")
            for s in range(args.first_seed, args.first_seed + args.cases) for c in args.causes.split(",")]
    return run_batch(
        args, run_case, jobs, summarise=summarise,
        describe=lambda c: f"{c['noise']} {c['cause']:<22} seed {c['seed']:<3} -> {c['verdict']}")


if __name__ == "__main__":
    sys.exit(main())
