"""The programs kept between processes (`cobot_ik.core._programs`,
`cobot_ik.core._program_files`): a second process loads what the first compiled, with the same
bits; stale, corrupt, foreign or unwritable entries are never used and never an error; two
processes fill one folder at once; `COBOT_IK_CACHE=0` keeps nothing; a user's own function is
never written."""

import itertools
import json
import os
import subprocess
import sys
import textwrap
import threading

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax._src import compilation_cache

import cobot_ik as ck
from cobot_ik import analytic, kinematics, swivel
from cobot_ik.choice import _implicit
from cobot_ik.core import _backend_options, _program_files, _program_keys, _programs

Q = np.array([0.3, -0.4, 0.5, -1.1, 0.2, 0.9, -0.3])


class Counted:
    """A `jax.jit` function that counts its `lower` calls (the compilations a `Program` asks
    for) and its plain calls."""

    def __init__(self, jitted):
        self.jitted, self.lowered, self.called = jitted, 0, 0

    def lower(self, *args, **kwargs):
        self.lowered += 1
        return self.jitted.lower(*args, **kwargs)

    def __call__(self, *args, **kwargs):
        self.called += 1
        return self.jitted(*args, **kwargs)


def fresh(fn) -> tuple[_programs.Program, Counted]:
    """A new `Program` of the library function `fn` (nothing in memory), counted."""
    program = _programs.Program(fn.__wrapped__, fn.static_argnums)
    program.jitted = Counted(program.jitted)
    return program, program.jitted


_LENGTHS = itertools.count(1001)


@pytest.fixture(autouse=True)
def without_jax_cache():
    """JAX's own persistent cache off (the suite's `conftest` turns it on): an executable that
    JAX loaded from there serialises without its kernels, so `_programs` does not keep it."""
    before = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", None)
    compilation_cache.reset_cache()
    yield
    jax.config.update("jax_compilation_cache_dir", before)
    compilation_cache.reset_cache()


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv(_program_files.ENV, str(folder))
    monkeypatch.setattr(_program_files, "_warned", set())
    return folder


@pytest.fixture
def q():
    """Joint angles of a batch length no other test compiles (so this process has no program
    for it yet, from JAX's cache or another test)."""
    return np.broadcast_to(Q, (next(_LENGTHS), 7)).copy()


def entries(folder) -> list:
    _program_files.wait()
    return sorted(folder.glob("*/*/*.bin"))


def test_kept_and_loaded_bit_for_bit(cache, q):
    first, counted = fresh(kinematics._fk)
    T = np.asarray(first(ck.IIWA14, q))
    expected = np.asarray(kinematics._fk.jitted(ck.IIWA14, q))
    np.testing.assert_array_equal(T, expected)
    assert counted.lowered == 1
    (path,) = entries(cache)
    assert path.parent.parent.parent == cache and path.name.startswith("fk-")

    second, counted = fresh(kinematics._fk)  # (as in a new process: nothing in memory)
    for _ in range(2):
        np.testing.assert_array_equal(np.asarray(second(ck.IIWA14, q)), expected)
    assert counted.lowered == 0 and counted.called == 0
    assert entries(cache) == [path]


def test_another_robot_shares_the_program_with_its_own_numbers(cache, q):
    program, counted = fresh(kinematics._fk)
    other = ck.IIWA7.replace(name="iiwa14")  # (the same tree: the numbers are arguments)
    for robot in (ck.IIWA14, other):
        T = program(robot, q)
        np.testing.assert_array_equal(np.asarray(T), np.asarray(kinematics._fk.jitted(robot, q)))
    assert counted.lowered == 1
    assert not np.allclose(np.asarray(program(ck.IIWA14, q)), np.asarray(program(other, q)))


@pytest.mark.parametrize(
    "change",
    ["version", "cpu", "setting", "shape", "dtype", "robot name", "flags"],
)
def test_stale_entries_are_never_used(cache, monkeypatch, change, q):
    """Whatever shapes the program differs: the entry written before is not loaded."""
    program, counted = fresh(analytic._ik)
    T = np.asarray(kinematics._fk.jitted(ck.IIWA14, q))
    args = [ck.IIWA14, T, np.float64(0.2), np.int32(0)]
    program(*args)
    assert counted.lowered == 1 and len(entries(cache)) == 1
    if change == "version":
        monkeypatch.setattr(_program_files, "source_hash", lambda: "another source")
    elif change == "cpu":
        monkeypatch.setattr(_program_files, "cpu", lambda: "another CPU")
    elif change == "flags":
        monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_enable_fast_math=false")
    elif change == "setting":  # (a static argument: swivel_grid's n)
        program, counted = fresh(swivel._grid)
        dynamic, key = swivel.split_objective(ck.limit_cost, T.dtype)
        for n in (4, 5):
            program(ck.IIWA14, T, np.int32(0), n, dynamic, key)
        assert counted.lowered == 2 and len(entries(cache)) == 3
        return
    elif change == "shape":
        args[1] = T[None]
    elif change == "dtype":
        args[1:3] = [T.astype(np.float32), np.float32(0.2)]
    elif change == "robot name":
        args[0] = ck.IIWA14.replace(name="another")
    again, counted = fresh(analytic._ik)
    sol = again(*args)
    assert counted.lowered == 1
    expected = analytic._ik.jitted(*args)
    np.testing.assert_array_equal(np.asarray(sol.q), np.asarray(expected.q))
    assert len(entries(cache)) == 2


def test_an_entry_under_another_key_is_not_used(cache, q):
    program, _ = fresh(kinematics._fk)
    program(ck.IIWA14, q)
    (path,) = entries(cache)
    other, counted = fresh(kinematics._fk)
    other(ck.IIWA14, q.astype(np.float32))
    (path32,) = set(entries(cache)) - {path}
    path.write_bytes(path32.read_bytes())  # (a valid entry, of another key, at fk's place)
    again, counted = fresh(kinematics._fk)
    T = again(ck.IIWA14, q)
    assert counted.lowered == 1 and T.dtype == np.float64


@pytest.mark.parametrize("damage", ["garbage", "truncated", "flipped", "empty"])
def test_a_corrupt_entry_warns_once_and_compiles(cache, damage, q):
    program, _ = fresh(kinematics._fk)
    expected = np.asarray(program(ck.IIWA14, q))
    (path,) = entries(cache)
    data = path.read_bytes()
    damaged = {
        "garbage": b"not a program at all",
        "truncated": data[: len(data) // 2],
        "flipped": data[:-100] + bytes([data[-100] ^ 0xFF]) + data[-99:],
        "empty": b"",
    }[damage]
    path.write_bytes(damaged)
    again, counted = fresh(kinematics._fk)
    with pytest.warns(RuntimeWarning, match="unreadable"):
        T = again(ck.IIWA14, q)
    np.testing.assert_array_equal(np.asarray(T), expected)
    assert counted.lowered == 1
    third, _ = fresh(kinematics._fk)  # (rewritten by the compilation: loads again)
    np.testing.assert_array_equal(np.asarray(third(ck.IIWA14, q)), expected)


def test_an_unwritable_folder_warns_once_and_compiles(tmp_path, monkeypatch, q):
    blocker = tmp_path / "a file"
    blocker.write_text("not a folder")
    monkeypatch.setenv(_program_files.ENV, str(blocker / "cache"))
    monkeypatch.setattr(_program_files, "_warned", set())
    program, counted = fresh(kinematics._fk)
    with pytest.warns(RuntimeWarning, match="cannot write"):
        program(ck.IIWA14, q)
        _program_files.wait()
    program(ck.IIWA14, q[None])  # (a second program: no second warning)
    _program_files.wait()
    np.testing.assert_array_equal(
        np.asarray(program(ck.IIWA14, q)), np.asarray(kinematics._fk.jitted(ck.IIWA14, q))
    )
    assert counted.lowered == 2


def test_off_keeps_nothing(tmp_path, monkeypatch, q):
    """Off, no entry is read or written: a program is compiled for this process alone (once,
    as a kept one is, with the same bits)."""
    monkeypatch.setenv(_program_files.ENV, "0")
    assert _program_files.root() is None and _program_files.folder() is None

    def touched(*args):
        raise AssertionError("the cache folder was used while the cache is off")

    monkeypatch.setattr(_program_files, "load", touched)
    monkeypatch.setattr(_program_files, "write_later", touched)
    program, counted = fresh(kinematics._fk)
    T = [np.asarray(program(ck.IIWA14, q)) for _ in range(2)]
    assert counted.lowered == 1 and counted.called == 0
    np.testing.assert_array_equal(T[0], T[1])
    np.testing.assert_array_equal(T[0], np.asarray(kinematics._fk.jitted(ck.IIWA14, q)))
    monkeypatch.setenv(_program_files.ENV, str(tmp_path))
    assert _program_files.root() == tmp_path


def _loop(x):
    """A while loop over 64 numbers (2 KB a step: above XLA's default small-loop threshold)."""
    return jax.lax.fori_loop(0, 50, lambda i, y: jnp.sin(y) * 0.9 + y[::-1] * 0.1, x)


def _small_calls(compiled) -> int:
    return compiled.as_text().count("xla_cpu_small_call")


@pytest.mark.skipif(not _backend_options.supported(), reason="this JAX takes no backend options")
def test_small_programs_run_their_loops_as_one_kernel():
    """`compile_with(..., SMALL_OPTIONS)` gives XLA's CPU compiler the backend option that
    hoists a while loop into one kernel; JAX's other compilations, also of the same function
    at the same time in another thread, and the values are as without it."""
    x = jnp.linspace(0.0, 1.0, 64)
    plain = jax.jit(_loop).lower(x).compile()
    assert _small_calls(plain) == 0  # (the loop is not small by XLA's default)
    small = _programs.compile_with(jax.jit(_loop).lower(x), _programs.SMALL_OPTIONS)
    assert _small_calls(small) == 1
    np.testing.assert_allclose(np.asarray(small(x)), np.asarray(plain(x)), rtol=1e-15, atol=0)
    # While a thread compiles with the option, another thread's compilation is as JAX's own.
    seen = {}

    def other():
        seen["calls"] = _small_calls(jax.jit(lambda y: _loop(y) + 1).lower(x).compile())

    with _backend_options.compiling_with({"xla_cpu_small_while_loop_byte_threshold": "1000000"}):
        worker = threading.Thread(target=other)
        worker.start()
        worker.join()
        inside = jax.jit(lambda y: _loop(y) * 2).lower(x).compile()
    assert seen["calls"] == 0 and _small_calls(inside) == 1
    assert _small_calls(jax.jit(lambda y: _loop(y) * 3).lower(x).compile()) == 0  # (after it)


def test_backend_options_are_merged_into_the_serialised_options():
    """The entries land in XLA's debug options (read back from the serialised form), next to
    the options JAX set, which stay."""
    from jax._src import compiler

    original = getattr(compiler.get_compile_options, "__wrapped__", compiler.get_compile_options)
    options = original(1, 1, env_options_overrides={"xla_cpu_use_fusion_emitters": False})
    merged = _backend_options.merged(options, {"a_key": "a value", "b": "2"})
    text = merged.SerializeAsString()
    assert b"a_key" in text and b"a value" in text and b"b" in text
    build, before = merged.executable_build_options, options.executable_build_options
    assert build.use_spmd_partitioning == before.use_spmd_partitioning
    assert [k for k, _ in merged.env_option_overrides] == ["xla_cpu_use_fusion_emitters"]


def test_an_option_this_jaxlib_does_not_know_is_left_out(cache, monkeypatch):
    """A small program's XLA options (`_programs.SMALL_OPTIONS`) that the installed jaxlib
    does not know (an older or newer one) are left out: the program compiles, and runs."""
    unknown = "xla_cpu_an_option_no_jaxlib_has"
    monkeypatch.setattr(_programs, "SMALL_OPTIONS", {**_programs.SMALL_OPTIONS, unknown: True})
    monkeypatch.setattr(_programs, "_UNSUPPORTED", set())
    program, counted = fresh(kinematics._fk)
    with pytest.raises(Exception, match=unknown):  # (the option is unknown indeed)
        kinematics._fk.jitted.lower(ck.IIWA14, Q).compile(compiler_options={unknown: True})
    T = program(ck.IIWA14, Q + 0.125)  # (one configuration: a small program)
    assert counted.lowered == 1
    expected = np.asarray(kinematics._fk.jitted(ck.IIWA14, Q + 0.125))
    np.testing.assert_allclose(np.asarray(T), expected, rtol=0, atol=1e-15)


def test_a_users_function_is_never_written(cache, q):
    """A user's objective is part of the program's static key: compiled as by `jax.jit`."""
    program, counted = fresh(swivel._grid)
    T = np.asarray(kinematics._fk.jitted(ck.IIWA14, q))

    def mine(robot, q):
        return jnp.sum(q**2, axis=-1)

    dynamic, key = swivel.split_objective(mine, T.dtype)
    out = program(ck.IIWA14, T, np.int32(0), 4, dynamic, key)
    assert counted.called == 1 and counted.lowered == 0 and entries(cache) == []
    assert np.all(np.isfinite(np.asarray(out.value)))


def test_under_a_trace_it_is_the_plain_jit(cache, q):
    program, counted = fresh(kinematics._fk)
    T = jax.jit(lambda q: program(ck.IIWA14, q))(q)
    g = jax.grad(lambda q: program(ck.IIWA14, q)[0, 0, 3])(jnp.asarray(q))
    assert counted.lowered == 0 and counted.called == 2 and entries(cache) == []
    np.testing.assert_allclose(np.asarray(T), np.asarray(ck.fk(ck.IIWA14, q)), rtol=0, atol=1e-15)
    assert np.all(np.isfinite(np.asarray(g)))


def test_a_gradient_runs_kept_programs(cache, monkeypatch):
    """`jax.grad` of `solve` outside `jit`: the search and the backward pass of its implicit
    derivative (`_linear_map`) are kept programs, which a new process loads, bit for bit."""
    # (as in a new process: an earlier test may have compiled these programs, from JAX's own
    # cache, into JAX's memory, which a compilation here would hand back without its kernels)
    jax.clear_caches()
    T = jnp.asarray(ck.fk(ck.IIWA14, Q))
    grad = jax.grad(lambda T: jnp.sum(jnp.sin(ck.solve(ck.IIWA14, T, None).q)))
    found = []
    for _ in range(2):  # (the second as in a new process: nothing in memory)
        search, counted_search = fresh(swivel._any_jit)
        back, counted_back = fresh(_implicit._middle_cotangent)
        monkeypatch.setattr(swivel, "_any_jit", search)
        monkeypatch.setattr(_implicit, "_middle_cotangent", back)
        found.append((np.asarray(grad(T)), counted_search, counted_back))
        _program_files.wait()  # (a new process starts after the last one wrote its programs)
    (g, *first), (again, *second) = found
    assert [c.lowered for c in first] == [1, 1] and [c.called for c in first] == [0, 0]
    assert [c.lowered for c in second] == [0, 0] and [c.called for c in second] == [0, 0]
    np.testing.assert_array_equal(again, g)
    assert np.all(np.isfinite(g)) and np.any(g != 0)
    names = {path.name.split("-")[0] for path in entries(cache)}
    assert {"any_jit", "middle_cotangent"} <= names, names


def test_a_robot_first_placed_under_a_trace_serves_later_calls(cache):
    """A robot's leaves on the device (`held`) are made once per robot, also where the first
    call that needs them runs under a trace (`jax.jit` of `jax.grad` of `solve`): arrays, not
    tracers, so that a later call outside `jit` runs (it raised UnexpectedTracerError)."""
    robot = ck.IIWA14.replace(d3=0.41)  # (a robot no other call has placed)
    T = jnp.asarray(ck.fk(robot, Q))
    loss = lambda T: jnp.sum(jnp.sin(ck.solve(robot, T, None).q))  # noqa: E731
    inside = jax.jit(jax.grad(loss))(T)
    outside = jax.grad(loss)(T)
    np.testing.assert_allclose(np.asarray(outside), np.asarray(inside), rtol=1e-9, atol=1e-12)
    assert np.all(np.isfinite(outside)) and np.any(np.asarray(outside) != 0)


@pytest.mark.parametrize("form", ["JAX leaves", "writeable leaves", "a batch of one"])
def test_a_robot_in_any_form_gets_the_same_answer(cache, form):
    """A kept program takes a robot of read-only NumPy or JAX leaves packed into two arrays
    (`arm.robot.packed`: the same program, the same bits), any other robot leaf by leaf (another
    program: the same numbers to rounding)."""
    robot = ck.IIWA7.replace(d3=0.43, offset=np.full(7, 0.01))
    other = {
        "JAX leaves": jax.tree.map(jnp.asarray, robot),
        "writeable leaves": jax.tree.map(np.array, robot),
        "a batch of one": jax.tree.map(lambda x: np.asarray(x)[None], robot),
    }[form]
    T = np.asarray(ck.fk(robot, Q))
    sol = ck.ik(robot, T, 0.3, branch=2)
    assert bool(sol.ok)
    got_T, got = np.asarray(ck.fk(other, Q)), ck.ik(other, T, 0.3, branch=2)
    assert got_T.shape == ((1, 4, 4) if form == "a batch of one" else (4, 4))
    if form == "JAX leaves":
        np.testing.assert_array_equal(got_T, T)
        np.testing.assert_array_equal(np.asarray(got.q), np.asarray(sol.q))
    np.testing.assert_allclose(got_T.reshape(4, 4), T, rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.asarray(got.q).reshape(7), np.asarray(sol.q), rtol=0, atol=1e-14)
    assert np.asarray(got.status).ravel().tolist() == [int(sol.status)]


def test_stable_descriptions():
    assert _program_keys.stable(ck.limit_cost) == _program_keys.stable(ck.limit_cost)
    assert "limit_cost" in _program_keys.stable(ck.limit_cost)
    tree = jax.tree.structure(ck.objectives.Nearest(np.zeros(7)))
    assert "Nearest" in _program_keys.stable(tree)
    for foreign in (lambda q: q, np.sin, object(), print):
        with pytest.raises(_program_keys.Unkeyable):
            _program_keys.stable(foreign)


CHILD = textwrap.dedent(
    """
    import json, sys, time
    import jax
    jax.config.update("jax_enable_x64", True)
    compiles = []
    jax.monitoring.register_event_duration_secs_listener(
        lambda event, duration, **kw: compiles.append(kw.get("fun_name"))
        if event == "/jax/core/compile/backend_compile_duration" else None)
    import numpy as np
    import cobot_ik as ck
    q = np.array(json.loads(sys.argv[1]))
    T = ck.fk(ck.IIWA14, q)
    sol = ck.ik(ck.IIWA14, T, 0.2)
    print(json.dumps({"T": np.asarray(T).tolist(), "q": np.asarray(sol.q).tolist(),
                      "compiles": compiles}))
    """
)


def run_child(folder, env_value=None):
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    env[_program_files.ENV] = str(folder) if env_value is None else env_value
    return subprocess.Popen(
        [sys.executable, "-c", CHILD, json.dumps(Q.tolist())],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def finish(proc) -> dict:
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    assert "Warning" not in err, err
    return json.loads(out.strip().splitlines()[-1])


def test_two_processes_fill_one_folder_and_a_third_compiles_nothing(tmp_path):
    folder = tmp_path / "shared"
    first = [run_child(folder / "race"), run_child(folder / "race")]  # (at once)
    a, b = (finish(p) for p in first)
    assert a["T"] == b["T"] and a["q"] == b["q"]
    assert {"jit(_fk)", "jit(_ik)"} <= set(a["compiles"])
    third = finish(run_child(folder / "race"))
    assert third["T"] == a["T"] and third["q"] == a["q"]  # (bit for bit)
    assert not {"jit(_fk)", "jit(_ik)"} & set(third["compiles"]), third["compiles"]
    plain = finish(run_child(folder, env_value="0"))
    assert plain["T"] == a["T"] and plain["q"] == a["q"]
    assert not list((folder / "race").glob("*/*/.tmp-*"))


def test_the_cache_command_says_where_and_clears(cache, q, capsys):
    from cobot_ik.cli import main

    program, _ = fresh(kinematics._fk)
    program(ck.IIWA14, q)
    assert entries(cache) and _program_files.size() > 0
    assert main(["cache"]) == 0
    out = capsys.readouterr().out
    assert str(cache) in out and "MB" in out
    assert main(["cache", "--clear"]) == 0
    assert entries(cache) == [] and _program_files.size() == 0
    again, counted = fresh(kinematics._fk)
    np.testing.assert_array_equal(
        np.asarray(again(ck.IIWA14, q)), np.asarray(program(ck.IIWA14, q))
    )
    assert counted.lowered == 1


def test_the_least_recently_used_go_first(cache):
    for n in (1, 2, 3):
        program, _ = fresh(kinematics._fk)
        program(ck.IIWA14, np.broadcast_to(Q, (next(_LENGTHS) + 10 * n, 7)).copy())
        _program_files.wait()
    paths = entries(cache)
    assert len(paths) == 3
    for age, path in enumerate(paths):
        os.utime(path, (1000 + age, 1000 + age))
    keep = sum(p.stat().st_size for p in paths[1:])
    _program_files.evict(cache, keep)
    assert entries(cache) == paths[1:]


def test_clear_caches_drops_the_programs_of_the_process(cache, q):
    """`jax.clear_caches()` (what the suite calls to bound XLA's code mappings) forgets them."""
    program, counted = fresh(kinematics._fk)
    program(ck.IIWA14, q)
    assert program.cache_info() == 1 and len(entries(cache)) == 1
    jax.clear_caches()
    assert program.cache_info() == 0
    program(ck.IIWA14, q)  # (loaded from the folder again)
    assert counted.lowered == 1 and program.cache_info() == 1


def solve6(A, b):
    """A 6x6 solve: LAPACK's custom call, as in the full-Jacobian tracker."""
    return jnp.linalg.solve(A, b)


def test_a_program_with_a_custom_call_is_not_kept(cache):
    """A program with a custom call (LAPACK's, behind `jnp.linalg`) crashed when loaded in
    another process (the full-Jacobian tracker's): such programs are compiled in each process
    and never written."""
    program = _programs.Program(solve6)
    A = np.eye(6) + 0.1 * np.arange(36.0).reshape(6, 6) / 36
    b = np.arange(6.0)
    x = program(A, b)
    assert entries(cache) == [] and program.cache_info() == 1
    assert not _program_files.keepable(program.lower(A, b).compile().as_text())
    np.testing.assert_allclose(np.asarray(x), np.linalg.solve(A, b), rtol=1e-13)
    assert _program_files.keepable(kinematics._fk.lower(ck.IIWA14, Q).compile().as_text())


def test_several_processes_of_one_program_keep_nothing(cache, q, monkeypatch):
    """Under `jax.distributed` a program is compiled for this process's device of the global
    list: loaded in the other process it failed ("CopyArrays only supports destination device
    list of the same size"). Such programs are compiled in each process."""
    monkeypatch.setattr(jax, "process_count", lambda: 2)
    program, counted = fresh(kinematics._fk)
    T = program(ck.IIWA14, q)
    assert counted.lowered == 0 and entries(cache) == []
    np.testing.assert_array_equal(np.asarray(T), np.asarray(kinematics._fk.jitted(ck.IIWA14, q)))
