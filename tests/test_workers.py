"""Worker processes keep their share of the cores' BLAS threads, and logged batch runs (trackid.workers)."""
import math
import multiprocessing

import pytest
from threadpoolctl import threadpool_info

from trackid.workers import available_cores, logged_map, process_pool, read_log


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
