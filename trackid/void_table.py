"""The joint fit against channel-by-channel fits on generated voided zones.

``python -m trackid.void_table --cases 12`` draws ``--cases`` voided zones
(seeds from ``--first-seed``): depth 0.5-4 mm over 1-6 sleepers (0.6 m each),
a train of one or two vehicles from the catalogue with loads scattered
+-8 %, speed 15-40 m/s, simulated alternately on the one-beam track of
Eq. (1)-(6) and on discrete sleepers that hang from the rail over the void
(:func:`trackid.synth.voided_zone_record`), with a reference sensor 9 m before
the void and three sensors along it, 5 um of white noise plus hum and
quantisation (``--noise 15um``: 15 um, 5 um hum, 2 um steps). Each record is fitted twice:

* **alone**, as a single LVDT would be: Eq. (10) on the centre sensor over the
  void (its loads, its z_void) and on the reference sensor (its stiffness);
* **joint**: Eq. (10) on every channel with the loads shared (taken from the
  reference zone where the line describes it), then :func:`trackid.voids.fit_void`
  on the three voided sensors (z_void, extent) and on the centre one alone
  (z_void, extent refused).

It prints one markdown row per case and a summary, the table kept in the README.
"""
import argparse
import time

import numpy as np

from .identify import fit_record
from .synth import voided_zone_record
from .trains import Train, catalogue, load_train
from .voids import fit_void

SLEEPER_SPACING_M = 0.6


def draw_case(seed):
    """Train, loads, speed and void of case ``seed`` (explicit random stream)."""
    rng = np.random.default_rng(seed)
    full = load_train(str(rng.choice(catalogue())))
    n_veh = int(rng.integers(1, 3))
    train = Train(f"{full.id}-{n_veh}", f"first {n_veh} vehicle(s) of {full.name}", full.source,
                  full.vehicles[:n_veh])
    loads = train.nominal_wheel_loads_N * rng.uniform(0.92, 1.08, train.n_axles)
    n_sleepers = int(rng.integers(1, 7))
    depth = rng.uniform(0.5e-3, 4e-3)
    # voided sleepers j0 .. j0 + n - 1 of a sleeper grid through x = 0
    j0 = -(n_sleepers // 2)
    void = {"start_m": (j0 - 0.5) * SLEEPER_SPACING_M,
            "end_m": (j0 + n_sleepers - 0.5) * SLEEPER_SPACING_M, "depth_m": depth}
    length = void["end_m"] - void["start_m"]
    centre = 0.5 * (void["start_m"] + void["end_m"])
    sensors = [centre - length / 3, centre, centre + length / 3]
    return dict(train=train, loads=loads, speed=float(rng.uniform(15.0, 40.0)), void=void,
                n_sleepers=n_sleepers, sensors=sensors,
                support="one-beam" if seed % 2 == 0 else "sleepers",
                L_void=float(rng.uniform(0.68, 0.8)))


def run_case(seed, noise="5um"):
    """Fit one generated voided zone alone and jointly; a dict of errors."""
    c = draw_case(seed)
    t0 = time.perf_counter()
    rec, truth = voided_zone_record(c["train"], speed_m_s=c["speed"], void=c["void"],
                                    sensors=c["sensors"], wheel_loads_N=c["loads"],
                                    support=c["support"], L_void_m=c["L_void"], seed=seed,
                                    noise=noise)
    F, k_ref, depth = truth["wheel_loads_N"], truth["stiffness_reference_N_per_m"], c["void"]["depth_m"]

    def load_error(fit):
        got = np.array([a.wheel_load_N for a in fit.axles])
        return float(np.sqrt(np.mean((got / F - 1) ** 2)))

    def extent_error(v):
        return max(abs(v.start_m - c["void"]["start_m"]), abs(v.end_m - c["void"]["end_m"]))

    alone_void = fit_record(rec, c["train"], channel="v1")
    alone_ref = fit_record(rec, c["train"], channel="ref")
    joint = fit_record(rec, c["train"])
    ref = next(ch for ch in joint.channels if ch.name == "ref")
    three = fit_void(joint, rec, c["train"], channels=["v0", "v1", "v2"])
    one = fit_void(joint, rec, c["train"], channels=["v1"])
    return {"seed": seed, "train": c["train"].id, "support": c["support"],
            "speed_m_s": c["speed"], "sleepers": c["n_sleepers"], "depth_mm": depth * 1e3,
            "alone_load": load_error(alone_void),
            "alone_k_ref": alone_ref.summary.stiffness_N_per_m / k_ref - 1,
            "alone_z_mm": (alone_void.summary.z_void_m - depth) * 1e3,
            "joint_load": load_error(joint),
            "joint_k_ref": ref.summary.stiffness_N_per_m / k_ref - 1,
            "joint_z_mm": _depth_error_mm(three, depth),
            "one_z_mm": _depth_error_mm(one, depth),
            "extent_m": extent_error(three) if three.extent_identified else float("nan"),
            "one_refused": not one.extent_identified,
            "seconds": time.perf_counter() - t0}


def _depth_error_mm(v, depth_m):
    """Fitted minus true depth [mm]; for a depth the fit says it cannot identify, NaN
    when its lower bound holds (the truth is at least that deep) and -inf when not."""
    if v.depth_identified:
        return (v.depth_m - depth_m) * 1e3
    return float("nan") if not v.depth_lower_bound_m > depth_m else -np.inf


HEADER = ("| seed | train | support | v [m/s] | sleepers | z_void [mm] | loads alone / joint [%] "
          "| k_ref alone / joint [%] | z_void err alone / one sensor / three [mm] "
          "| extent err, 3 sensors [m] | extent from 1 refused | cost [s] |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|")


def _z(err):
    if np.isnan(err):
        return "≥ bound"
    return "bound wrong" if np.isinf(err) else f"{err:+.3f}"


def row(r):
    return (f"| {r['seed']} | {r['train']} | {r['support']} | {r['speed_m_s']:.1f} | {r['sleepers']} "
            f"| {r['depth_mm']:.2f} | {100 * r['alone_load']:.1f} / {100 * r['joint_load']:.1f} "
            f"| {100 * r['alone_k_ref']:+.1f} / {100 * r['joint_k_ref']:+.1f} "
            f"| {r['alone_z_mm']:+.2f} / {_z(r['one_z_mm'])} / {_z(r['joint_z_mm'])} "
            f"| {r['extent_m']:.2f} | {'yes' if r['one_refused'] else 'no'} | {r['seconds']:.0f} |")


def summary(rows):
    """Share of cases within the targets of issue 6, for each fit."""
    n = len(rows)
    share = lambda key, tol: sum(abs(r[key]) <= tol for r in rows)
    bounded = lambda key: sum(np.isnan(r[key]) for r in rows)
    return "\n".join([
        f"cases {n}: loads within 2 %: alone {share('alone_load', 0.02)}, joint {share('joint_load', 0.02)}; "
        f"reference stiffness within 3 %: alone {share('alone_k_ref', 0.03)}, joint {share('joint_k_ref', 0.03)}; "
        f"z_void within 0.1 mm: alone (Eq. 10) {share('alone_z_mm', 0.1)}, one sensor {share('one_z_mm', 0.1)} "
        f"(+{bounded('one_z_mm')} not identified, truth above the stated bound), "
        f"three sensors {share('joint_z_mm', 0.1)} (+{bounded('joint_z_mm')}); extent within 0.5 m from three sensors "
        f"{sum(r['extent_m'] <= 0.5 for r in rows)}; extent refused from one sensor "
        f"{sum(r['one_refused'] for r in rows)}",
        f"median |z_void error|: alone {np.median([abs(r['alone_z_mm']) for r in rows]):.2f} mm, "
        f"three sensors {np.nanmedian([abs(r['joint_z_mm']) for r in rows]):.3f} mm; "
        f"median load error: alone {100 * np.median([r['alone_load'] for r in rows]):.1f} %, "
        f"joint {100 * np.median([r['joint_load'] for r in rows]):.1f} %; "
        f"median cost {np.median([r['seconds'] for r in rows]):.0f} s per case"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=12)
    ap.add_argument("--first-seed", type=int, default=100)
    ap.add_argument("--noise", default="5um", choices=("5um", "15um"),
                    help="white / hum / ADC step: 5um = 5, 2, 1 um; 15um = 15, 5, 2 um")
    args = ap.parse_args(argv)
    print(HEADER, flush=True)
    rows = []
    for seed in range(args.first_seed, args.first_seed + args.cases):
        rows.append(run_case(seed, args.noise))
        print(row(rows[-1]), flush=True)
    print()
    print(summary(rows))


if __name__ == "__main__":
    main()
