"""Benchmark of site surveys: records per second and memory per worker.

``run()`` generates passages of a 4-vehicle train (Re 460 + 3 EW IV, 16 axles,
2400 Hz, speeds 20-45 m/s) at sites of varied stiffness and void, and times
``run_survey`` on them with one and with two local worker processes, against
fitting the same records in this process. It prints records per second, the
parallel efficiency and the peak resident memory of each worker after its
first tenth and after all of its records (flat when nothing accumulates).
Figures are wall times on this machine; nothing here is a test.
"""
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path

from .bench import print_rows

#: Distinct generated records; the survey lists copies of them up to the record count.
DISTINCT_RECORDS = 100


def four_vehicle_train():
    """A Re 460 with three EW IV coaches: 4 vehicles, 16 axles."""
    from .trains import Train, load_train

    base = load_train("Re460_EWIV")
    loco, coach = base.vehicles[0], base.vehicles[1]
    return Train("Re460_3EWIV", "Re 460 + 3 EW IV", base.source, (loco, coach, coach, coach))


def _train_toml(train):
    """The catalogue TOML of ``train`` (so that a manifest can name it as a file)."""
    lines = [f'id = "{train.id}"', f'name = "{train.name}"', 'source = "trackid.survey_bench"']
    for v in train.vehicles:
        lines += ["", "[[vehicles]]", f'name = "{v.name}"', f"axles_m = {list(v.axles_m)}",
                  f"length_m = {v.length_m}",
                  f"nominal_wheel_load_kN = {list(v.nominal_wheel_load_kN)}"]
    return "\n".join(lines) + "\n"


def write_bench_survey(directory, counts, *, seed=0):
    """Manifests of 4-vehicle passages, one per record count in ``counts``.

    ``DISTINCT_RECORDS`` records are generated; the manifests list copies of
    them (the first ``n`` of the same copies), each copy its own sensor.

    Returns
    -------
    manifests : list of pathlib.Path
    distinct : list of pathlib.Path
        The generated records.
    train : trackid.trains.Train
    """
    from .survey_synth import line_locations, write_survey

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    train = four_vehicle_train()
    (directory / "train.toml").write_text(_train_toml(train), encoding="utf-8")
    locations = line_locations(n_sites=DISTINCT_RECORDS, spacing_km=0.05, void_mm=(0.0, 1.5),
                               seed=seed)
    distinct = write_survey(directory, locations, {"train.toml": train}, date="2026-03-02",
                            seed=seed, manifest_name="distinct.csv")
    header, *rows = distinct.read_text().splitlines()
    lines = []
    for i in range(max(counts)):
        path, site, rest = rows[i % len(rows)].split(",", 2)
        copy = f"{path[:-4]}_{i // len(rows):03d}.csv"
        shutil.copyfile(directory / path, directory / copy)
        lines.append(f"{copy},{site}_{i // len(rows):03d},{rest}")
    manifests = []
    for n in counts:
        manifests.append(directory / f"survey_{n}.csv")
        manifests[-1].write_text("\n".join([header] + lines[:n]) + "\n", encoding="utf-8")
    return manifests, [directory / r.split(",", 1)[0] for r in rows], train


class _MemoryTrace:
    """Progress sink that keeps each worker's peak memory after each of its records."""

    def __init__(self):
        self.trace = {}

    def start(self, total, done=0):
        pass

    def advance(self, result):
        if "pid" in result:
            self.trace.setdefault(result["pid"], []).append(result["peak_rss_MB"])

    def close(self):
        pass


def _cpu_s(who):
    """CPU time [s] of this process, or of its finished child processes."""
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


def _timed_survey(manifest, workers, repeat, tmp):
    """The fastest of ``repeat`` runs, its workers' memory trace, and the CPU time
    [s] its workers and this process spent."""
    from .survey import run_survey

    best = None
    for i in range(repeat):
        trace = _MemoryTrace()
        cpu0 = _cpu_s(resource.RUSAGE_CHILDREN), _cpu_s(resource.RUSAGE_SELF)
        run = run_survey(manifest, Path(tmp) / f"w{workers}_{i}.sqlite", workers=workers,
                         progress=trace)
        # the worker processes have ended with run_survey: their time is counted
        cpu = (_cpu_s(resource.RUSAGE_CHILDREN) - cpu0[0],
               _cpu_s(resource.RUSAGE_SELF) - cpu0[1])
        if best is None or run.elapsed_s < best[0].elapsed_s:
            best = (run, trace.trace, cpu)
    return best


def run(repeat=1, *, n_records=1000):
    """Print records per second with one and two workers, and memory per worker.

    Besides wall times, which other work on the machine slows, it prints the
    CPU time the workers spend per record and the time 1000 records would
    take on two idle cores at that cost.

    Parameters
    ----------
    repeat : int
        Runs of each configuration; the fastest is reported.
    n_records : int
        Records of the two-worker survey; the one-worker survey has a quarter.
    """
    from .identify import fit_record
    from .io import read_record
    from .workers import available_cores

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        (one, manifest), distinct, train = write_bench_survey(
            Path(tmp) / "survey", [max(n_records // 4, 1), n_records])
        t_gen = time.perf_counter() - t0
        records = [read_record(p) for p in distinct]
        for rec in records:                       # warm-up: every problem shape built once
            fit_record(rec, train)
        t0, c0 = time.perf_counter(), time.process_time()
        for rec in records:
            fit_record(rec, train)
        t_serial = (time.perf_counter() - t0) / len(records)
        c_serial = (time.process_time() - c0) / len(records)
        run1, trace1, cpu1 = _timed_survey(one, 1, repeat, tmp)
        run2, trace2, cpu2 = _timed_survey(manifest, 2, repeat, tmp)

    rate1 = run1.n_ok / run1.elapsed_s
    rate2 = run2.n_ok / run2.elapsed_s
    per1, per2 = cpu1[0] / run1.n_ok, cpu2[0] / run2.n_ok
    rows = [
        ("load average at the end", " ".join(f"{x:.1f}" for x in os.getloadavg())
         + f"  ({available_cores()} cores; other work on the machine slows the wall times)"),
        ("records", f"{train.n_axles} axles, 4 vehicles, 2400 Hz, 20-45 m/s; "
                    f"{DISTINCT_RECORDS} distinct, generated in {t_gen:.0f} s"),
        ("fit in this process (warm)", f"{t_serial * 1e3:8.1f} ms/record wall, "
                                       f"{c_serial * 1e3:.1f} ms CPU"),
        ("survey, 1 worker", f"{rate1:8.1f} records/s  ({run1.n_ok} records in "
                             f"{run1.elapsed_s:.1f} s, {run1.n_error} errors); worker CPU "
                             f"{per1 * 1e3:.1f} ms/record"),
        ("survey, 2 workers", f"{rate2:8.1f} records/s  ({run2.n_ok} records in "
                              f"{run2.elapsed_s:.1f} s, {run2.n_error} errors); worker CPU "
                              f"{per2 * 1e3:.1f} ms/record, {cpu2[0] / run2.elapsed_s:.2f} "
                              "cores busy"),
        ("1000 records, 2 workers", f"{1000 / rate2:8.1f} s measured; {500 * per2:.1f} s on "
                                    "two idle cores at this CPU cost (target < 60 s)"),
        ("speed-up 2 / 1 workers", f"{rate2 / rate1:8.2f}"),
        ("efficiency vs in-process", f"{rate2 * t_serial / 2:8.2f}  (2 workers against twice "
                                     f"the warm in-process rate); CPU {c_serial / per2:.2f}"),
        ("survey process (store, hashes)", f"{cpu2[1] / run2.n_ok * 1e3:8.1f} ms CPU/record"),
    ]
    for label, trace in (("1 worker", trace1), ("2 workers", trace2)):
        for pid, rss in sorted(trace.items()):
            tenth = rss[max(len(rss) // 10 - 1, 0)]
            rows.append((f"peak memory, {label}",
                         f"{tenth:8.1f} MB after {max(len(rss) // 10, 1)} records, "
                         f"{rss[-1]:.1f} MB after {len(rss)} (growth "
                         f"{rss[-1] - tenth:+.1f} MB)  [pid {pid}]"))
    print_rows(rows)
    return {"serial_s": t_serial, "rate1": rate1, "rate2": rate2, "cpu_per_record_s": per2,
            "memory": {"1": trace1, "2": trace2}}


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(prog="python -m trackid.survey_bench")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--records", type=int, default=1000)
    args = parser.parse_args()
    run(args.repeat, n_records=args.records)
