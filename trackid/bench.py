"""Benchmarks: ``python -m trackid.bench fit|simulate|survey|void|diagnose|void_support|designs``.

Figures are wall times on this machine, and ratios against a baseline run in the
same process, because shared machines are noisy. Nothing here is a test.
"""
import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def best_of(fn, repeat):
    """Smallest wall time of ``repeat`` calls [s], and the last result."""
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def print_rows(rows):
    """Print (label, value) rows with the labels in one column."""
    width = max(len(r[0]) for r in rows)
    for k, v in rows:
        print(f"{k:<{width}}  {v}")


def twelve_vehicle_train():
    """A Re 460 with eleven EW IV coaches: 12 vehicles, 48 axles."""
    from .trains import Train, load_train

    base = load_train("Re460_EWIV")
    loco, coach = base.vehicles[0], base.vehicles[1]
    return Train("Re460_11EWIV", "Re 460 + 11 EW IV", base.source, (loco,) + (coach,) * 11)


def bench_fit(repeat=5):
    """Read and fit a 48-axle passage at 2400 Hz; compare with the linear solve
    at the final L and with scipy.optimize.least_squares on the same residual."""
    import scipy.optimize

    from . import synth
    from .identify import (_nlp, _pad, build_windows, eq10_problem, fit_record,
                           linear_solution, _parameters)
    from .io import read_record, write_record
    from .passage import group_axles

    train = twelve_vehicle_train()
    rng = np.random.default_rng(1)
    rec = synth.elastic_line_record(train, speed_m_s=30.0, L_m=0.72, z_void_m=0.5e-3,
                                    wheel_loads_N=train.nominal_wheel_loads_N
                                    * rng.uniform(0.9, 1.1, train.n_axles),
                                    noise_m=5e-6, seed=1)
    with tempfile.TemporaryDirectory() as tmp:
        path = write_record(Path(tmp) / "passage.csv", rec)
        size = path.stat().st_size
        read_record(path)
        t_read, rec = best_of(lambda: read_record(path), repeat)
    fit_record(rec, train)                                   # warm-up: builds the problem
    t_fit, res = best_of(lambda: fit_record(rec, train), repeat)

    # the same problem at the final L and kinematics
    p = res.passage
    z = res.measured_m
    usable = rec.valid["deflection"]
    groups = group_axles(train, p, "vehicle")
    L_g = np.array([g.L_m for g in sorted(res.groups, key=lambda g: min(
        np.flatnonzero(np.isin(p.axle_order, g.axles))))])
    win = build_windows(rec.time, [(z, usable, 0.0)], p, L_g[groups], res.window_multiple)
    kin = (0.0, p.speed_m_s, p.acceleration_m_s2)
    t_lin, _ = best_of(
        lambda: linear_solution(win, groups, L_g, res.ei, kin), repeat)
    L0 = L_g * 1.03    # a start 3 % off in L, as the grid search leaves it
    F0, zv0, _ = linear_solution(win, groups, L0, res.ei, kin)
    n_groups = len(L_g)
    _nlp(win, groups, n_groups, F0, L0, zv0, kin, res.ei, False)
    t_nlp, out = best_of(lambda: _nlp(win, groups, n_groups, F0, L0, zv0, kin, res.ei, False),
                         repeat)

    # scipy least_squares (trf) on the identical residual and exact Jacobian
    n, n_pad, g_pad = win.n_axles, win.n_axles_pad, _pad(n_groups, 4)
    _, rj, _ = eq10_problem(n_pad, win.n_points, g_pad)
    par = _parameters(win, groups, g_pad, res.ei)
    free = np.concatenate([np.arange(n_pad) < n, np.arange(g_pad) < n_groups,
                           np.arange(g_pad) < n_groups, np.ones(3, bool)])
    full0 = np.concatenate([np.pad(F0, (0, n_pad - n)),
                            np.pad(L0, (0, g_pad - n_groups), constant_values=1.0),
                            np.pad(zv0, (0, g_pad - n_groups)), kin])

    def expand(xf):
        x = full0.copy()
        x[free] = xf
        return x

    def fun(xf):
        return np.asarray(rj(expand(xf), par)[0]).ravel()

    def jac(xf):
        return rj(expand(xf), par)[1].sparse()[:, np.flatnonzero(free)]

    def scipy_fit():
        return scipy.optimize.least_squares(fun, full0[free], jac=jac, method="trf",
                                            x_scale="jac", xtol=1e-10, ftol=1e-12)

    scipy_fit()
    t_sp, sp = best_of(scipy_fit, max(2, repeat // 2))
    dF = np.max(np.abs(sp.x[:n] - out.F_kN)) if sp.success else np.nan

    rows = [
        ("record", f"{train.n_axles} axles, {len(train.vehicles)} vehicles, "
                   f"{rec.time.size} samples at 2400 Hz, {size / 1e6:.2f} MB CSV"),
        ("read_record", f"{t_read * 1e3:8.1f} ms"),
        ("fit_record (all)", f"{t_fit * 1e3:8.1f} ms   (read + fit {1e3 * (t_read + t_fit):.0f} ms; "
                             f"target < 500 ms)"),
        ("linear solve at final L", f"{t_lin * 1e3:8.1f} ms"),
        ("casadi Eq. (10) solve", f"{t_nlp * 1e3:8.1f} ms   ({out.iterations} SQP iterations "
                                  f"from a start 3 % off in L)"),
        ("scipy least_squares", f"{t_sp * 1e3:8.1f} ms   ({sp.nfev} evaluations; max load "
                                f"difference to casadi {dF * 1e3:.3f} N)"),
        ("ratio casadi / linear", f"{t_nlp / t_lin:8.1f}     (target <= 3)"),
        ("ratio fit_record / linear", f"{t_fit / t_lin:8.1f}"),
        ("ratio casadi / scipy", f"{t_nlp / t_sp:8.2f}"),
    ]
    print_rows(rows)


def bench_simulate(repeat=None):
    """The forward model: wall seconds per simulated second (trackid.dynamics.benchmark;
    it sets its own repetitions)."""
    from .dynamics import benchmark

    benchmark.run()


def bench_survey(repeat=1):
    """Records per second with one and two local workers, memory per worker
    (trackid.survey_bench)."""
    from . import survey_bench

    survey_bench.run(repeat)


def bench_void(repeat=1):
    """The void fit on the example pair (paper's case 2): its wall time with the
    Jacobian's simulations side by side and in one process, against one forward
    simulation at the fit's mesh and step, and that against the generator's mesh."""
    from .identify import fit_record
    from .io import read_record
    from .trains import load_train
    from .verify import one_beam_track, simulate_at_sensors
    from .voids import FIT_DT_S, FIT_DX_M, WINDOW_MARGIN_M, fit_void

    path = Path(__file__).resolve().parents[1] / "data" / "examples" / "domino_two_sensors.csv"
    record, train = read_record(path), load_train("RBDe560")
    fit = fit_record(record, train)
    t_fit, v = best_of(lambda: fit_void(fit, record, train), repeat)
    t_serial, _ = best_of(lambda: fit_void(fit, record, train, workers=1), repeat)
    track = one_beam_track(v.L_m, ei=fit.ei, void=(v.depth_m, v.start_m, v.end_m))[0]
    loads = [a.wheel_load_N for a in fit.axles]
    window = (-WINDOW_MARGIN_M, WINDOW_MARGIN_M)

    def one(dt, dx):
        return simulate_at_sensors(track, train, fit.passage, loads, (0.0,), record.time,
                                   dt=dt, dx=dx, window_m=window, margin_m=WINDOW_MARGIN_M)

    t_sim, _ = best_of(lambda: one(FIT_DT_S, FIT_DX_M), max(repeat, 3))
    t_fine, _ = best_of(lambda: one(1e-4, 0.05), max(repeat, 3))
    rows = [("record", f"{path.name}: {train.n_axles} axles, {record.time.size} samples"),
            ("fit_void, one process per core", f"{t_fit:.1f} s, {v.n_simulations} simulations"),
            ("fit_void, one process", f"{t_serial:.1f} s (ratio {t_serial / t_fit:.2f})"),
            ("one simulation, fit mesh", f"{t_sim * 1e3:.0f} ms (dx {FIT_DX_M} m, dt {FIT_DT_S * 1e3:g} ms)"),
            ("one simulation, generator mesh", f"{t_fine * 1e3:.0f} ms (dx 0.05 m, dt 0.1 ms)"),
            ("ratio fit / one simulation", f"{t_fit / t_sim:.1f}"),
            ("ratio generator / fit mesh", f"{t_fine / t_sim:.1f}")]
    print_rows(rows)


def bench_diagnose(repeat=1, vehicles=14):
    """Diagnose a whole train's hidden-cause record (void seed 300: an ICE 1,
    56 axles at 31.7 m/s, 2400 Hz, with ``vehicles=14``) and, as the baseline,
    the same with every refinement made on all samples (``COARSE_AXLES``
    infinite: no spread bogies) and with BLAS at the process's threads
    (``blas_threads=None``) instead of one."""
    from unittest import mock

    from threadpoolctl import threadpool_info

    from . import diagnose as diag
    from .diagnose import fitting
    from .hidden import hidden_cause_record
    from .identify import fit_record

    record, train, truth = hidden_cause_record("void_zone", seed=300, sizes={"vehicles": vehicles})
    fit = fit_record(record, train)
    n = diag.context_from_fit(fit).n
    t_spread, d = best_of(lambda: diag.diagnose(fit), repeat)
    with mock.patch.object(fitting, "COARSE_AXLES", np.inf):
        t_all, every = best_of(lambda: diag.diagnose(fit), repeat)
    t_threads, threaded = best_of(lambda: diag.diagnose(fit, blas_threads=None), repeat)
    threads = max(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas")
    depth = lambda x: x.finding("void_zone").parameters["z_void_mm"]
    rms = [(f.rms_after_mm, every.finding(f.cause).rms_after_mm) for f in d.findings]
    rows = [("record", f"void seed 300, {train.id}: {train.n_axles} axles, {record.time.size} samples, "
                       f"{n} analysed"),
            ("diagnose, spread bogies first", f"{t_spread:.1f} s (void {d.finding('void_zone').seconds:.1f} s)"),
            ("diagnose, all samples (baseline)", f"{t_all:.1f} s (void {every.finding('void_zone').seconds:.1f} s)"),
            ("ratio all samples / spread bogies", f"{t_all / t_spread:.2f}"),
            ("same verdict", str(d.verdict == every.verdict)),
            (f"diagnose, BLAS at {threads} threads (baseline)", f"{t_threads:.1f} s"),
            ("ratio BLAS threads / one thread", f"{t_threads / t_spread:.2f}"),
            ("same verdict, largest RMS change",
             f"{d.verdict == threaded.verdict}, "
             f"{max(abs(f.rms_after_mm / threaded.finding(f.cause).rms_after_mm - 1) for f in d.findings):.1e}"),
            ("void depth, spread / all / truth", f"{depth(d):.3f} / {depth(every):.3f} / {truth['z_void_mm']:.3f} mm"),
            ("largest finding RMS, spread / all - 1", f"{max(a / b - 1 for a, b in rms):+.4f}"),
            ("smallest finding RMS, spread / all - 1", f"{min(a / b - 1 for a, b in rms):+.4f}")]
    print_rows(rows)


def bench_void_support(repeat=1, cause="hanging_sleepers", seed=517, sizes=None, noise="5um"):
    """Diagnose one hidden-cause record (default hanging-sleeper seed 517: 2.2 mm
    under 5 sleepers, ringing at 6 Hz; ``sizes`` and ``noise`` as for
    :func:`trackid.hidden.hidden_cause_record`) and, as baselines, the same
    with no inverses of the supports kept (every pass of the active set
    inverts every set of contact states again), then with the bilinear
    supports' active sets started cold too (from the uniform rail's contact
    states at every solve) and then with no void support kept either
    (``VOID_SUPPORTS_KEPT`` 0: every finite difference of the void's ringing
    solves its support again)."""
    import json
    from unittest import mock

    from . import diagnose as diag
    from .diagnose import lines, models
    from .hidden import hidden_cause_record
    from .identify import fit_record

    record, train, _ = hidden_cause_record(cause, seed=seed, sizes=sizes, noise=noise)
    fit = fit_record(record, train)
    warm = lines.bilinear_support_columns
    cold = lambda *a, states=None, **kw: warm(*a, **kw)
    inverse = lines._support_inverse
    runs = {"diagnose": best_of(lambda: diag.diagnose(fit), repeat)}
    with mock.patch.object(lines, "_support_inverse", lambda *a: inverse(*a[:4])):
        runs["no inverses kept (baseline)"] = best_of(lambda: diag.diagnose(fit), repeat)
        # the void's support is solved in lines, the stiffening's in models: both start cold
        with mock.patch.object(lines, "bilinear_support_columns", cold), \
                mock.patch.object(models, "bilinear_support_columns", cold):
            runs["and active sets started cold (baseline)"] = best_of(lambda: diag.diagnose(fit), repeat)
            with mock.patch.object(models, "VOID_SUPPORTS_KEPT", 0):
                runs["and no void support kept (baseline)"] = best_of(lambda: diag.diagnose(fit), repeat)
    # the findings, every figure but the times
    findings = [[json.dumps({k: v for k, v in f.to_dict().items() if k != "seconds"}, default=str)
                 for f in d.findings] for _, d in runs.values()]
    t0 = runs["diagnose"][0]
    rows = [("record", f"{cause} seed {seed}, {train.id}: {train.n_axles} axles")]
    rows += [(label, f"{t:.1f} s (void {d.finding('void_zone').seconds:.1f} s), ratio {t / t0:.2f}")
             for label, (t, d) in runs.items()]
    rows.append(("same findings", str(all(f == findings[0] for f in findings))))
    print_rows(rows)


def bench_designs(repeat=5, speed_m_s=30.0, rate_hz=2400.0):
    """The pieces of the diagnosis' designs on a whole train (Re 460 + 11 EW IV,
    48 axles, 2400 Hz), each against the dense evaluation it replaces: the
    ringing summed by its recursion against the packets of every axle within
    its reach at every sample (as until session 33); the loads' deflection at
    a void zone's points summed through its factors against the shape
    function at every (sample, point, axle), summed; Fryba's damped line within its
    reach against every sample; the normal equations without an axle's zero
    column against the SVD of the design."""
    from unittest import mock

    from .diagnose import lines as diag
    from .diagnose.models import _linear
    from .elastic import shape_function

    offsets = twelve_vehicle_train().axle_positions_m
    t = np.arange(-1.0, (offsets.max() + 20.0) / speed_m_s, 1.0 / rate_hz)
    rel = offsets[None, :] - speed_m_s * t[:, None]
    passing = offsets / speed_m_s
    tau = t[:, None] - passing[None, :]
    ringing = lambda: diag.ringing_columns(t, passing, 28.0, 0.1)

    def every_packet():
        p = diag.where_near(tau, diag.REACH * 0.1, lambda x: np.exp(
            -np.abs(x) / 0.1 + 2j * np.pi * 28.0 * x)).sum(axis=1)
        return np.column_stack([p.real, p.imag])

    points = np.linspace(-1.5, 1.5, 20)
    axles = -rel[::20, :8]
    loads = np.full(axles.shape, 80.0)
    lines = lambda: diag.line_sums_at_points(points, axles, loads, 0.75)
    every_line = lambda: np.einsum("nvm,nm->nv", shape_function(points[None, :, None] - axles[:, None, :],
                                                                0.75), loads)
    damped = lambda: diag.damped_columns(rel, 0.75, 6.4e6, speed_m_s, 0.4e6)

    def every_damped():
        with mock.patch.object(diag, "REACH", np.inf):
            return diag.damped_columns(rel, 0.75, 6.4e6, speed_m_s, 0.4e6)

    A = diag.elastic_columns(rel, 0.75, 6.4e6)
    A[:, :4] = 0.0                          # axles without samples of their own
    b = A @ np.full(A.shape[1], 80.0)
    cases = [("ringing (recursion / packets within reach)", ringing, every_packet),
             ("void zone's lines (sums / shape function)", lines, every_line),
             ("damped line (within reach / every sample)", damped, every_damped),
             ("loads (normal equations / SVD)", lambda: _linear(A, b),
              lambda: np.linalg.lstsq(A, b, rcond=None)[0])]
    rows = [("record", f"{offsets.size} axles at {speed_m_s:g} m/s, {t.size} samples at {rate_hz:g} Hz")]
    for label, ours, baseline in cases:
        (t_ours, x), (t_base, y) = best_of(ours, repeat), best_of(baseline, repeat)
        diff = np.abs(x - y).max() / np.abs(y).max()
        rows.append((label, f"{1e3 * t_ours:.2f} ms / {1e3 * t_base:.2f} ms, ratio {t_base / t_ours:.1f}, "
                            f"largest difference {diff:.1e} of the largest value"))
    print_rows(rows)


STAGES = {"fit": bench_fit, "simulate": bench_simulate, "survey": bench_survey,
          "void": bench_void, "diagnose": bench_diagnose, "void_support": bench_void_support,
          "designs": bench_designs}


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m trackid.bench")
    parser.add_argument("stage", choices=sorted(STAGES))
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    STAGES[args.stage](repeat=args.repeat)


if __name__ == "__main__":
    main()
