"""Worker processes keep their share of the cores' BLAS threads, and logged batch runs (trackid.workers)."""
import argparse
import math
import multiprocessing

import pytest
from threadpoolctl import threadpool_info

from trackid.workers import (add_batch_options, available_cores, logged_map, process_pool, read_log,
                             run_batch)


@pytest.mark.parametrize("start", ["fork", "spawn"])
def test_each_worker_keeps_its_share_of_the_cores(start):
    with process_pool(2, mp_context=multiprocessing.get_context(start)) as pool:
        info = pool.submit(threadpool_info).result()
    blas = [i for i in info if i["user_api"] == "blas"]
    assert blas and all(i["num_threads"] == max(1, available_cores() // 2) for i in blas)


def test_a_logged_map_keeps_order_and_appends_each_result(tmp_path):
    log = tmp_path / "run.jsonl"
    log.write_text('{"earlier": 1}\n')
    got = list(logged_map(math.hypot, [(3, 4), (5, 12), (8, 15)], workers=2, log_path=log))
    assert got == [5.0, 13.0, 17.0]
    assert read_log(log) == [{"earlier": 1}, 5.0, 13.0, 17.0]


def _summary(results):
    return f"{len(results)} results, sum {sum(results):g}"


def _batch(argv):
    ap = argparse.ArgumentParser()
    add_batch_options(ap, log_default="unused.jsonl", summary="sum")
    return ap.parse_args(argv)


def test_a_batch_run_logs_reports_progress_and_summarises_merged_logs(tmp_path, capsys):
    log = tmp_path / "run.jsonl"
    args = _batch(["--jobs", "2", "--log", str(log)])
    assert run_batch(args, math.hypot, [(3, 4), (5, 12)], summarise=_summary,
                     describe=lambda r: f"got {r:g}") == 0
    out = capsys.readouterr()
    assert out.out == "2 results, sum 18\n"
    assert "[1/2 " in out.err and "] got 5" in out.err and "[2/2 " in out.err and "] got 13" in out.err
    other = tmp_path / "other.jsonl"
    other.write_text("17.0\n")
    assert run_batch(_batch(["--summarise", str(log), str(other)]), None, [], summarise=_summary,
                     describe=None) == 0
    assert capsys.readouterr().out == "3 results, sum 35\n"
    with pytest.raises(SystemExit, match="no log at .*absent.jsonl"):
        run_batch(_batch(["--summarise", str(log), str(tmp_path / "absent.jsonl")]), None, [],
                  summarise=_summary, describe=None)
