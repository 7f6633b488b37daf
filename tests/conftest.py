"""Shared fixtures: float64 everywhere (accuracy tests), and the robots every property runs on."""

import os

import jax

jax.config.update("jax_enable_x64", True)

import pytest  # noqa: E402

import cobot_ik as ck  # noqa: E402
from cobot_ik import _batch  # noqa: E402

from helpers import make_random_robot  # noqa: E402

ROBOTS = {"paper": ck.PAPER_ARM, "iiwa14": ck.IIWA14, "random": make_random_robot()}


@pytest.fixture(params=list(ROBOTS), ids=list(ROBOTS))
def robot(request) -> ck.Robot:
    return ROBOTS[request.param]


@pytest.fixture(autouse=True)
def _one_part_per_worker(monkeypatch):
    """Under pytest-xdist every core already runs a worker: `track`'s parallel parts
    (`cobot_ik._batch`) would only add threads and a compilation of the join to tests that
    each call it once or twice. The test of the parts sets `cores` itself."""
    if int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")) > 1:
        monkeypatch.setattr(_batch, "cores", lambda: 1)


def _mapped_regions() -> int:
    """How many memory regions this process has mapped (Linux; 0 elsewhere)."""
    try:
        with open("/proc/self/maps", "rb") as f:
            return sum(1 for _ in f)
    except OSError:
        return 0


def _map_limit() -> int:
    """The kernel's limit on a process's mapped regions (Linux's default elsewhere)."""
    try:
        with open("/proc/sys/vm/max_map_count") as f:
            return int(f.read())
    except (OSError, ValueError):
        return 65530


_MAP_LIMIT = _map_limit()  # (read once, not after every test)


@pytest.fixture(autouse=True)
def _bounded_code_mappings():
    """Every program XLA's CPU backend compiles maps three pages per kernel (code, constants,
    data): about 1,500 regions for one `solve`, which never go away while the program is
    cached. A worker that runs test_swivel.py alone ends with some 51,000, and one that went on
    to other files reached the kernel's limit (vm.max_map_count, 65,530) and died in XLA's
    compiler with a segmentation fault. After a test that leaves more than half the limit
    mapped, the compiled programs are dropped (`jax.clear_caches`; later tests compile what
    they need again)."""
    yield
    if _mapped_regions() > _MAP_LIMIT // 2:
        jax.clear_caches()
