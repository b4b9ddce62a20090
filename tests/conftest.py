import fcntl
import os

os.environ.setdefault("MPLBACKEND", "Agg")  # before anything imports matplotlib
# The suite compiles its kernels with numba (its processes too), whatever
# ahead-of-time module this machine has built (tests/test_aot.py builds its
# own and loads it in processes of its own).
os.environ["EXO_DRAKE_KERNELS"] = "jit"

import numpy as np
import pytest

from exo_drake.runs import allocator

# The test workers walk on the allocator the commands walk on (tcmalloc
# where it is installed, runs/allocator.py): set here, in the process that
# spawns pytest-xdist's workers, before it spawns them; every process a
# test starts inherits it (tests/test_allocator.py sets its own).
if not os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ.update(allocator.preload_environ())

from exo_drake.dynamics.whole_body import WholeBodyDynamics
from exo_drake.experiments.friction.rig import (RigConfig,
                                                simulate_hanging_chirp)
from exo_drake.config.params import load_params

# Fixtures that simulate before their tests run: a test using one is slow
# (the closed-loop chirps of the hanging rig take 11 s per worker).
SLOW_FIXTURES = {"friction_rig"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if SLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="module")
def realtime_turn(tmp_path_factory):
    """Taken by the tests whose processes walk in real time against each
    other over a real bus (LCM ``udpm://``, CAN) and count every message:
    the test workers take turns with them (an ``flock`` in the folder all
    workers' temporary folders share), so two never share the machine's two
    cores. Run side by side, the CAN faults test and the two-process LCM
    walk once lost 12 consecutive statuses in the LCM logger
    (docs/performance.md, "The test suite on two workers"). Module-scoped,
    so a module's reference run waits for the turn too."""
    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    fd = os.open(shared / "realtime.lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)            # closing the file releases the lock


@pytest.fixture(scope="session")
def params():
    return load_params()


@pytest.fixture(scope="session")
def wbd(params):
    return WholeBodyDynamics(params)


@pytest.fixture(scope="session")
def friction_rig(params):
    """Simulated hanging-exo chirps (eq. 12, A = 10 and 15 Nm, T = 12 s) on
    each leg: {leg: FrictionData} (experiments/friction/rig.py)."""
    cfg = RigConfig(amplitudes=(10.0, 15.0), period=12.0)
    return {leg: simulate_hanging_chirp(params, leg=leg, config=cfg)
            for leg in ("left", "right")}


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def random_posture(rng, params, n=1):
    """Postures inside the joint ranges (docs/architecture.md): hips -40..120 deg,
    knees -120..0 deg, backpack +-0.4 rad."""
    lim = params.limits
    d = np.deg2rad
    lo = np.array([-0.4, d(lim.hip_min_deg), d(lim.knee_min_deg),
                   d(lim.hip_min_deg), d(lim.knee_min_deg)])
    hi = np.array([0.4, d(lim.hip_max_deg), d(lim.knee_max_deg),
                   d(lim.hip_max_deg), d(lim.knee_max_deg)])
    return rng.uniform(lo, hi, size=(n, 5))
