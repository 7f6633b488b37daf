"""What the benchmarks share: timing by medians, and a description of the machine and run."""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
import time

import jax
import numpy as np


def random_q(robot, n: int, seed: int) -> np.ndarray:
    """`(n, 7)` configurations (rad) drawn uniformly inside `robot`'s joint limits,
    `numpy.random.default_rng(seed)`: the benchmarks' poses are their FK."""
    rng = np.random.default_rng(seed)
    return rng.uniform(np.asarray(robot.q_min), np.asarray(robot.q_max), (n, 7))


def median_time(fn, *args, repeats: int) -> float:
    """Median wall time (s) of `fn(*args)` over `repeats` calls, each waited for."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def compile_and_time(fn, *args, repeats: int) -> tuple[float, float]:
    """(first call s, with compilation; median of the next `repeats` calls s)."""
    start = time.perf_counter()
    jax.block_until_ready(fn(*args))
    compile_s = time.perf_counter() - start
    return compile_s, median_time(fn, *args, repeats=repeats)


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next(
                line.split(":", 1)[1].strip() for line in f if line.startswith("model name")
            )
    except (OSError, StopIteration):
        return platform.processor() or platform.machine()


def _memory_gib() -> float | None:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError, AttributeError):
        return None


def _commit() -> str | None:
    try:
        here = os.path.dirname(os.path.abspath(__file__))
        done = subprocess.run(
            ["git", "-C", here, "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        )
        return done.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def machine_info() -> dict:
    """The machine, the versions and the date, for `results.json`."""
    import importlib.metadata as md

    versions = {}
    for name in ("cobot-ik", "jax", "jaxlib", "numpy", "optax", "jaxlie"):
        try:
            versions[name] = md.version(name)
        except md.PackageNotFoundError:
            versions[name] = None
    return {
        "cpu": _cpu(),
        "cores": os.cpu_count(),
        "memory_gib": _memory_gib(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "devices": [str(d) for d in jax.devices()],
        "versions": versions,
        "commit": _commit(),
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def machine() -> str:
    """One line: the processor, its cores, the versions and the date."""
    return (
        f"{_cpu()}, {os.cpu_count()} cores; python {platform.python_version()},"
        f" jax {jax.__version__}, numpy {np.__version__}; {datetime.date.today().isoformat()}"
    )
