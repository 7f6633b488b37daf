"""Shared fixtures: float64 everywhere (accuracy tests), and the robots every property runs on."""

import collections
import json
import logging
import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import pytest  # noqa: E402

import cobot_ik as ck  # noqa: E402
from cobot_ik.core import _batch, _program_files  # noqa: E402

from helpers import make_random_robot  # noqa: E402

ROBOTS = {"paper": ck.PAPER_ARM, "iiwa14": ck.IIWA14, "random": make_random_robot()}


CACHE_BYTES = 1 << 30
"""The compilation cache's bound (JAX evicts the least recently used entries above it; a run
of the suite writes some 100 MB)."""
MIN_COMPILE_SECONDS = 0.2
"""Programs that compile faster than this are not written to JAX's cache."""


def _xla_cache_folder(config) -> Path | None:
    """`tests-xla` in cobot-ik's cache folder, else (that cache off, or the folder not
    writable) pytest's `.pytest_cache/d/xla-cache`; None with neither."""
    base = _program_files.root()
    if base is not None:
        try:
            folder = base / "tests-xla"
            folder.mkdir(parents=True, exist_ok=True)
            if os.access(folder, os.W_OK):
                return folder
        except OSError:
            pass
    cache = getattr(config, "cache", None)  # None with -p no:cacheprovider
    return None if cache is None else Path(cache.mkdir("xla-cache"))


def pytest_addoption(parser):
    parser.addoption(
        "--compile-report",
        metavar="DIR",
        default=None,
        help="where XLA compilation time goes: every compilation of each test process (jitted"
        " function, test, seconds; subprocesses and notebook kernels not included) to"
        " DIR/compile-<worker>.json, and the largest totals at the end of the run",
    )


_COMPILES: list = []
"""`(test id, jitted function, seconds, cache key)` of this process's compilations, with
--compile-report (a cache hit counts its load, some milliseconds; the key of the persistent
cache's last miss, "" for a hit)."""
_CURRENT = ["(collection)"]
_MISSED = [""]  # the key of the last persistent-cache miss, for the compilation that follows


def _record_compile(event: str, duration: float, **kwargs) -> None:
    if event == "/jax/core/compile/backend_compile_duration":
        _COMPILES.append((_CURRENT[0], kwargs.get("fun_name", "?"), duration, _MISSED[0]))
        _MISSED[0] = ""


class _CacheMisses(logging.Handler):
    """Keeps the key of each miss of the persistent cache (JAX logs them at DEBUG level)."""

    def emit(self, record: logging.LogRecord) -> None:
        miss = isinstance(record.msg, str) and record.msg.startswith("PERSISTENT COMPILATION")
        if miss and "MISS" in record.msg and record.args:
            _MISSED[0] = str(record.args[-1])


def pytest_runtest_setup(item):
    _CURRENT[0] = item.nodeid


def pytest_sessionfinish(session):
    report = session.config.getoption("compile_report")
    if report:
        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        (Path(report) / f"compile-{worker}.json").write_text(json.dumps(_COMPILES))


def pytest_terminal_summary(terminalreporter, config):
    """With --compile-report, the jitted functions and the tests that compiled longest, over
    every worker of the run."""
    report = config.getoption("compile_report")
    if not report or hasattr(config, "workerinput"):
        return
    records = [r for f in Path(report).glob("compile-*.json") for r in json.loads(f.read_text())]
    by_function, by_test = collections.defaultdict(list), collections.Counter()
    by_key = collections.defaultdict(list)
    for test, function, seconds, key in records:
        by_function[function].append(seconds)
        by_test[test] += seconds
        if key:
            by_key[key].append((seconds, test))
    write = terminalreporter.write_line
    total = sum(record[2] for record in records)
    terminalreporter.section(f"XLA compilation: {total:.0f} s in the test processes")
    write("seconds  compilations over 0.3 s  jitted function")
    for function, times in sorted(by_function.items(), key=lambda x: -sum(x[1]))[:15]:
        write(f"{sum(times):7.1f}  {sum(t > 0.3 for t in times):24d}  {function}")
    write("seconds  test")
    for test, seconds in by_test.most_common(15):
        write(f"{seconds:7.1f}  {test}")
    # The same program compiled again (by both workers at once, or below the cache's minimum
    # compile time): the seconds after its first compilation.
    again = {key: runs for key, runs in by_key.items() if len(runs) > 1}
    wasted = sum(sum(s for s, _ in runs[1:]) for runs in again.values())
    write(f"compiled more than once: {len(again)} programs, {wasted:.0f} s after the first")
    for key, runs in sorted(again.items(), key=lambda x: -sum(s for s, _ in x[1][1:]))[:10]:
        tests = ", ".join(sorted({t.rsplit("::", 1)[-1][:40] for _, t in runs}))
        write(f"{sum(s for s, _ in runs[1:]):7.1f}  {len(runs)}x {key[:40]}  {tests}")


def pytest_configure(config):
    """One persistent compilation cache (JAX's) for every process of the run: the xdist workers,
    the CLI's subprocesses and the notebooks' kernels. Most of the suite's time is XLA
    compiling, and the same programs are compiled by both workers, by the subprocesses, by the
    tests' own `jax.jit` and `jax.grad` (which cobot-ik does not keep), and again after
    `_bounded_code_mappings` drops the compiled programs: each is now compiled once a machine.

    It is the folder `tests-xla` in cobot-ik's cache folder (`COBOT_IK_CACHE`, else the user's
    cache folder), so that a second clone on the same machine finds the programs of the first,
    as cobot-ik's own programs are found; with that cache off, pytest's cache folder
    `.pytest_cache/d/xla-cache`. Entries are keyed by the program (a change of the code only
    adds entries), bounded to `CACHE_BYTES`: with a bound, JAX locks the folder (`filelock`),
    so that no process reads an entry another is still writing. A `JAX_COMPILATION_CACHE_DIR`
    set in the environment is used instead, as it is set."""
    if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
        folder = _xla_cache_folder(config)
        if folder is not None:
            os.environ["JAX_COMPILATION_CACHE_DIR"] = str(folder)
            os.environ["JAX_COMPILATION_CACHE_MAX_SIZE"] = str(CACHE_BYTES)
            os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = str(MIN_COMPILE_SECONDS)
    report = config.getoption("compile_report")
    if report:
        jax.monitoring.register_event_duration_secs_listener(_record_compile)
        compiler = logging.getLogger("jax._src.compiler")
        compiler.setLevel(logging.DEBUG)
        compiler.propagate = False  # (its debug lines, not pytest's captured logs)
        compiler.addHandler(_CacheMisses())
        warnings = logging.StreamHandler()
        warnings.setLevel(logging.WARNING)
        compiler.addHandler(warnings)
        if not hasattr(config, "workerinput"):  # (the controller, before any worker writes)
            Path(report).mkdir(parents=True, exist_ok=True)
            for old in Path(report).glob("compile-*.json"):
                old.unlink()
    for name, kind in (
        ("jax_compilation_cache_dir", str),
        ("jax_compilation_cache_max_size", int),
        ("jax_persistent_cache_min_compile_time_secs", float),
    ):
        if name.upper() in os.environ:
            jax.config.update(name, kind(os.environ[name.upper()]))


SECONDS = {
    "test_tracking.py": 350,
    "test_notebooks.py": 340,
    "test_sharding.py": 320,
    "test_solve.py": 320,
    "test_swivel.py": 200,
    "test_robot.py": 115,
    "test_analytic.py": 110,
    "test_feasible.py": 105,
    "test_retime.py": 90,
    "test_cli.py": 90,
    "test_view.py": 150,
    "test_descriptions.py": 60,
    "test_closed_form.py": 60,
    "test_reliability.py": 45,
    "test_objectives.py": 40,
    "test_trajectory.py": 30,
    "test_readme.py": 25,
    "test_kinematics.py": 20,
    "test_batching.py": 15,
}
"""About how long each test file takes on one of two workers (2026-12-20, a fresh cache; from
`--durations`): the heaviest run first (see `pytest_collection_modifyitems`). Only the order
matters; files not named here come last."""


def pytest_collection_modifyitems(config, items):
    """The files in decreasing order of `SECONDS`, tests within a file in their order. With
    `--dist loadfile --no-loadscope-reorder` (make test), xdist hands whole files to the workers
    in this order, as each becomes free: the longest first, which balances the two workers
    (in name order, the search's tests, a quarter of the suite, started last)."""
    order = {}
    for item in items:
        order.setdefault(item.path.name, len(order))
    items.sort(key=lambda item: (-SECONDS.get(item.path.name, 0), order[item.path.name]))


SHARED = {key: robot.replace(name="robot") for key, robot in ROBOTS.items()}
"""The robots of the fixture, under one name: `name` is static in jitted functions, so robots
of different names compile every program anew; under one name the three robots share them
(their numbers are traced arguments, as a user's are)."""


@pytest.fixture(params=list(ROBOTS), ids=list(ROBOTS))
def robot(request) -> ck.Robot:
    return SHARED[request.param]


@pytest.fixture(autouse=True)
def _one_part_per_worker(monkeypatch):
    """Under pytest-xdist every core already runs a worker: `track`'s parallel parts
    (`cobot_ik.core._batch`) would only add threads and a compilation of the join to tests that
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
    cached. A worker that ran the search's tests (then one file) alone ended with some 51,000,
    and one that went on to other files reached the kernel's limit (vm.max_map_count, 65,530)
    and died in XLA's compiler with a segmentation fault. After a test that leaves more than
    half the limit mapped, the compiled programs are dropped (`jax.clear_caches`; later tests
    compile what they need again)."""
    yield
    if _mapped_regions() > _MAP_LIMIT // 2:
        jax.clear_caches()
