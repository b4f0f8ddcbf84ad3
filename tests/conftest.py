import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
import pytest
from hypothesis import settings

settings.register_profile("blendatten", deadline=None, derandomize=True, print_blob=True)
settings.load_profile("blendatten")


@pytest.fixture(autouse=True)
def _strict_numerics():
    """Every test runs with floating-point errors raised and a fixed seed."""
    old = np.seterr(all="raise")
    np.random.seed(20050403)
    yield
    np.seterr(**old)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
