"""A crash hunt: ``trackid fit`` and ``trackid diagnose`` on records beyond the generator's ranges.

``python -m trackid.hunt --cases 400 --jobs 2`` draws case ``i`` from the seed
``[40, i]`` (:func:`hunt_case`): a cause of :data:`trackid.hidden.HIDDEN`, in
7 of 10 cases its size beyond the generator's range (:data:`BEYOND`), half of
them at 12-60 m/s, half on L = 0.5-1.2 m, a quarter whole trains, and 5, 15 or
30 um of noise. Each record is fitted and diagnosed, every fourth plotted,
every fifth also verified (the forward model with the fitted parameters, and
its plot: ``trackid verify``).
Anything but a :class:`~trackid.record.RecordError` is a bug, logged with its
traceback; a refusal is logged with its reason. The log (``--log``, a JSON line
per case, appended) also lists the fields of the fit's and the diagnosis'
documents that are not finite numbers, which JSON has no room for.
``--summarise LOG [LOG ...]`` prints the counts, the refusals and bugs and the
diagnosis' cost of the logs merged. Verdicts are logged for orientation only:
a size beyond a range may hide nothing that the noise leaves visible.
"""
import argparse
import collections
import math
import sys
import traceback

import numpy as np

from .hidden import HIDDEN, expected_verdict, hidden_cause_record
from .record import RecordError
from .workers import add_batch_options, run_batch

#: The noise levels drawn from: those of trackid.hidden.NOISE_LEVELS and twice the harder.
NOISES = ("5um", "15um", {"white_m": 30e-6, "hum_m": 10e-6, "quantum_m": 5e-6})
#: Per cause, a draw of its sizes beyond the generator's ranges (in the units of their names).
BEYOND = {
    "void_zone": lambda r: {"z_void_mm": r.uniform(0.2, 8), "length_m": r.uniform(1.0, 6.0)},
    "hanging_sleepers": lambda r: {"z_void_mm": r.uniform(0.2, 8),
                                   "sleepers_hanging": int(r.integers(1, 8))},
    "nonlinear_foundation": lambda r: {"stiffening_ratio": r.uniform(0.2, 4)},
    "speed_change": lambda r: {"acceleration_m_s2": r.choice([-1, 1]) * r.uniform(0.05, 1.5)},
    "baseline_drift": lambda r: {"drift_across_passage_mm": r.choice([-1, 1]) * r.uniform(0.005, 0.1)},
    "dipped_joint": lambda r: {"dip_mm": r.uniform(0.1, 3)},
    "zero_line_step": lambda r: {"step_mm": r.choice([-1, 1]) * r.uniform(0.005, 0.1)},
    "foundation_damping": lambda r: {"damping_MN_s_per_m2": r.uniform(0.02, 1.2)},
    "discrete_supports": lambda r: {"spacing_m": r.uniform(0.5, 0.8)},
}


def hunt_case(i):
    """Case ``i``: (cause, seed, noise, sizes) drawn from the seed ``[40, i]``."""
    r = np.random.default_rng([40, i])
    cause = str(r.choice(HIDDEN))
    sizes = {}
    if r.random() < 0.5:
        sizes["speed_m_s"] = float(r.uniform(12, 60))
    if r.random() < 0.5:
        sizes["L_m"] = float(r.uniform(0.5, 1.2))
    if r.random() < 0.25:
        sizes["vehicles"] = 99
    if cause in BEYOND and r.random() < 0.7:
        sizes.update({k: float(v) for k, v in BEYOND[cause](r).items()})
    noise = NOISES[int(r.integers(0, 3))]
    return cause, int(r.integers(1000, 100000)), noise, sizes


def non_finite_fields(doc, path=""):
    """Paths (``.findings[].holdout_rms_after_mm``) of the NaN and inf floats in ``doc``."""
    if isinstance(doc, dict):
        return {p for k, v in doc.items() for p in non_finite_fields(v, f"{path}.{k}")}
    if isinstance(doc, (list, tuple)):
        return {p for v in doc for p in non_finite_fields(v, f"{path}[]")}
    if isinstance(doc, (float, np.floating)) and not math.isfinite(doc):
        return {path}
    return set()


def run_hunt_case(i):
    """Fit, diagnose, plot (every fourth) and verify (every fifth) case ``i``; a dict for the log."""
    import matplotlib.pyplot as plt

    from .diagnose import diagnose
    from .diagnose_plot import plot_diagnosis
    from .identify import fit_record
    from .verify import plot_verify, verify_fit

    cause, seed, noise, sizes = hunt_case(i)
    out = {"i": i, "cause": cause, "seed": seed, "sizes": sizes,
           "noise": noise if isinstance(noise, str) else f"{noise['white_m'] * 1e6:g}um"}
    try:
        record, train, _ = hidden_cause_record(cause, seed=seed, noise=noise, sizes=sizes)
    except ValueError as exc:      # sizes the seed's train cannot take
        return {**out, "status": "not generated", "error": str(exc)}
    stage = "fit"
    try:
        fit = fit_record(record, train)
        stage = "diagnose"
        d = diagnose(fit)
        if i % 4 == 0:
            plt.close(plot_diagnosis(d))
        if i % 5 == 0:
            stage = "verify"
            plt.close(plot_verify(verify_fit(fit, train)))
    except RecordError as exc:
        return {**out, "status": "refused", "stage": stage, "error": str(exc)}
    except Exception:  # noqa: BLE001 - what the hunt is for
        return {**out, "status": "bug", "stage": stage, "error": traceback.format_exc()}
    nonfinite = non_finite_fields(fit.to_dict(), "fit") | non_finite_fields(d.to_dict(), "diagnosis")
    return {**out, "status": "ok", "verdict": d.verdict, "right": d.verdict == expected_verdict(cause),
            "diagnose_s": d.seconds, "non_finite": sorted(nonfinite)}


def summarise(cases):
    """The hunt's counts, refusals, bugs, non-finite fields and cost, as text."""
    status = collections.Counter(c["status"] for c in cases)
    lines = [f"{len(cases)} cases: " + ", ".join(f"{n} {s}" for s, n in sorted(status.items()))]
    fields = collections.Counter(f for c in cases for f in c.get("non_finite", ()))
    lines.append("non-finite fields: " + (", ".join(f"{f} ({n})" for f, n in sorted(fields.items()))
                                          or "none"))
    for c in cases:
        if c["status"] in ("refused", "bug"):
            lines.append(f"  {c['status']} at {c['stage']}: case {c['i']} {c['cause']} {c['noise']} "
                         f"{c['sizes']}: {c['error'].strip().splitlines()[-1][:300]}")
    seconds = np.array([c["diagnose_s"] for c in cases if "diagnose_s" in c])
    if seconds.size:
        lines.append(f"diagnosis: median {np.median(seconds):.1f} s, 90th percentile "
                     f"{np.percentile(seconds, 90):.1f} s, most {seconds.max():.1f} s")
    right = collections.defaultdict(lambda: [0, 0])
    for c in cases:
        if c["status"] == "ok":
            right[c["cause"]][0] += c["right"]
            right[c["cause"]][1] += 1
    lines.append("verdicts as hidden (orientation only): "
                 + ", ".join(f"{k} {a}/{b}" for k, (a, b) in sorted(right.items())))
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m trackid.hunt", description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=400)
    ap.add_argument("--first", type=int, default=0, help="first case")
    add_batch_options(ap, log_default="hunt.jsonl", summary="summary")
    args = ap.parse_args(argv)
    jobs = [(i,) for i in range(args.first, args.first + args.cases)]
    return run_batch(args, run_hunt_case, jobs, summarise=summarise,
                     describe=lambda c: f"case {c['i']} {c['cause']}: {c['status']}")


if __name__ == "__main__":
    sys.exit(main())
