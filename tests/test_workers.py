"""Worker processes keep their share of the cores' BLAS threads (trackid.workers)."""
import multiprocessing

import pytest
from threadpoolctl import threadpool_info

from trackid.workers import available_cores, process_pool


@pytest.mark.parametrize("start", ["fork", "spawn"])
def test_each_worker_keeps_its_share_of_the_cores(start):
    with process_pool(2, mp_context=multiprocessing.get_context(start)) as pool:
        info = pool.submit(threadpool_info).result()
    blas = [i for i in info if i["user_api"] == "blas"]
    assert blas and all(i["num_threads"] == max(1, available_cores() // 2) for i in blas)
