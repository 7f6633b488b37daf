"""Shared fixtures: float64 everywhere (accuracy tests), and the robots every property runs on."""

import os

import jax

jax.config.update("jax_enable_x64", True)

import pytest  # noqa: E402

import cobot_ik as ck  # noqa: E402
from cobot_ik import _parallel  # noqa: E402

from helpers import make_random_robot  # noqa: E402

ROBOTS = {"paper": ck.PAPER_ARM, "iiwa14": ck.IIWA14, "random": make_random_robot()}


@pytest.fixture(params=list(ROBOTS), ids=list(ROBOTS))
def robot(request) -> ck.Robot:
    return ROBOTS[request.param]


@pytest.fixture(autouse=True)
def _one_part_per_worker(monkeypatch):
    """Under pytest-xdist every core already runs a worker: `track`'s parallel parts
    (`cobot_ik._parallel`) would only add threads and a compilation of the join to tests that
    each call it once or twice. The test of the parts sets `cores` itself."""
    if int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")) > 1:
        monkeypatch.setattr(_parallel, "cores", lambda: 1)
