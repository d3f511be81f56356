import os

import pytest

from trackid import trains
from trackid.workers import share_cores

if os.environ.get("PYTEST_XDIST_WORKER_COUNT"):
    # the suite's test processes share the cores: each keeps its share of
    # BLAS threads (trackid.workers says why)
    share_cores(int(os.environ["PYTEST_XDIST_WORKER_COUNT"]))


@pytest.fixture(scope="session")
def catalogue():
    return {name: trains.load_train(name) for name in trains.catalogue()}


def perturbed_loads(train, rng, spread=0.15):
    """Nominal wheel loads scaled by a random factor per axle (so a fit cannot
    pass by returning the catalogue values)."""
    return train.nominal_wheel_loads_N * rng.uniform(1 - spread, 1 + spread, train.n_axles)
