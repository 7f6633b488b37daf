"""Sharded and chunked batches of ik, track and optimize_swivel (float64) are bit for bit the plain
call on the whole batch: the entry points pad their batches to whole vector-loop iterations
(`cobot_ik.core._batch`), so that a pose's result does not depend on the length of the batch it is
solved in (`test_a_result_is_the_same_in_a_batch_of_any_length`).

The sharded part runs in a subprocess with two CPU devices
(`XLA_FLAGS=--xla_force_host_platform_device_count=2`): the device count is fixed when JAX
starts, and this process has one.
"""

import os
import socket
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

import cobot_ik as ck
from cobot_ik.batching import solve_in_chunks

from helpers import random_q

SHARDED = textwrap.dedent(
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import cobot_ik as ck
    from cobot_ik.batching import batch_mesh, shard_batch, sharded

    assert jax.device_count() == 2, jax.devices()
    robot = ck.IIWA14
    q = np.random.default_rng(0).uniform(robot.q_min, robot.q_max, (13, 7))  # odd: padded
    T, swivel = np.asarray(ck.fk(robot, q)), np.asarray(ck.swivel_of(robot, q))
    paths = ck.paper.curvilinear(robot).perturbed(13).path

    def same(a, b, what):
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
            assert x.shape == y.shape, what
            # within 4 ulp of 1 at most (float64 leaves), and whether every bit agrees
            gap = np.max(np.abs(np.asarray(x, float) - np.asarray(y, float)), initial=0.0)
            assert gap <= 9e-16, (what, gap)
        exact = all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))
        print("equal:" if exact else "close:", what)

    def spread(out, what):
        devices = {d for x in jax.tree.leaves(out) for d in x.sharding.device_set}
        assert len(devices) == 2, (what, devices)

    cases = {
        "ik": (lambda T, s: ck.ik(robot, T, s), (T, swivel)),
        "optimize_swivel": (lambda T: ck.optimize_swivel(robot, T), (T,)),
        "track": (lambda p: ck.track(robot, p, swivel=0.3, steps=101)[1:], (paths,)),
    }
    for what, (fn, args) in cases.items():
        out = sharded(fn)(*args)
        spread(out, what)
        plain = fn(*args)
        shapes = [[np.shape(x) for x in jax.tree.leaves(r)] for r in (out, plain)]
        assert shapes[0] == shapes[1], (what, shapes)
        same(out, plain, what)
    # jit over inputs placed by shard_batch partitions the plain call itself
    placed = jax.jit(lambda T, s: ck.ik(robot, T, s))(*shard_batch((T[:12], swivel[:12])))
    spread(placed, "ik on shard_batch inputs")
    same(placed, ck.ik(robot, T[:12], swivel[:12]), "ik on shard_batch inputs")
    try:
        sharded(lambda p: ck.track(robot, p, steps=11))(paths)  # t has no batch axis
    except ValueError as err:
        assert "leading batch axis" in str(err)
    else:
        raise AssertionError("an output without the batch axis was accepted")
    assert batch_mesh().size == 2
    """
)


@pytest.fixture(scope="module")
def sharded_run():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    res = subprocess.run(
        [sys.executable, "-c", SHARDED], env=env, capture_output=True, text=True, timeout=900
    )
    assert res.returncode == 0, res.stderr[-3000:]
    return res.stdout


def test_sharded_over_two_devices_equals_the_plain_call(sharded_run):
    for what in ("ik", "track", "ik on shard_batch inputs"):
        assert f"equal: {what}\n" in sharded_run
    # optimize_swivel under shard_map agrees to rounding (the script checks 9e-16) ...
    assert "optimize_swivel\n" in sharded_run


@pytest.mark.xfail(
    strict=True,
    reason="since the closed-form search (issue 14), optimize_swivel under shard_map differs"
    " from the plain call by up to 2 ulp in some poses: XLA compiles the two programs"
    " differently (see the note below)",
)
def test_sharded_optimize_swivel_is_bit_exact(sharded_run):
    """Where the two programs part (found 2026-12-22; 13 iiwa 14 poses as in the script): the
    search's Newton step, in the joint-limit cost's `(q - mid) / half_range`, which XLA's
    simplifier turns into `(q - mid) * (1 / half_range)` under `shard_map` and not in the plain
    call; and XLA's CPU backend contracting `a * b + c` into FMA instructions where the two
    programs fuse differently. With both removed (the product written out, and
    `XLA_FLAGS=--xla_cpu_max_isa=AVX`, no FMA) the sharded call equals the plain one bit for
    bit. The product alone leaves 3 of the 13 poses an ulp or two apart, and it made `solve`
    on 10,000 poses 17-65% slower (medians of 7 in three alternating rounds; presumably the
    division had kept XLA from recomputing the joint values in every loop that reads them),
    so it is not in."""
    assert "equal: optimize_swivel\n" in sharded_run


def test_chunked_track_and_optimize_swivel_equal_the_plain_call():
    robot = ck.IIWA14
    T = np.asarray(ck.fk(robot, random_q(robot, 7, seed=5)))
    chunked = solve_in_chunks(lambda T: ck.optimize_swivel(robot, T), T, chunk=4)
    plain = [ck.optimize_swivel(robot, T[i : i + 4]) for i in (0, 3)]  # the chunks' shape
    for c, a, b in zip(chunked, *plain, strict=True):
        np.testing.assert_array_equal(c, np.concatenate([a[:3], b]))
    paths = ck.paper.curvilinear(robot).perturbed(5).path
    run = lambda p: ck.track(robot, p, swivel=0.3, steps=101)[1:]  # noqa: E731 (t has no batch)
    chunked = solve_in_chunks(run, paths, chunk=2)
    # the chunks: paths 0-1, 2-3, and 4 padded by itself
    pieces = [run(jax.tree.map(lambda x, i=i: x[[i, i + 1]], paths)) for i in (0, 2)]
    pieces.append(run(jax.tree.map(lambda x: x[[4, 4]], paths)))
    whole = run(paths)
    for k, c in enumerate(chunked):
        a, b, last = (np.asarray(p[k]) for p in pieces)
        np.testing.assert_array_equal(c, np.concatenate([a, b, last[:1]]))
        np.testing.assert_array_equal(c, whole[k])


def test_a_result_is_the_same_in_a_batch_of_any_length():
    """What makes the chunked and sharded runs exact: a pose (or path) in a batch of another
    length and at another place gives the same bits as in one batch of 64. (Without the lane
    alignment of `cobot_ik.core._batch`, batches of 1, 3, 5, 7 or 13 poses differed from the batch
    of 64 by up to 8e-16 in ik.) One unbatched pose is solved unpadded, for latency, and
    agrees to rounding."""
    robot = ck.IIWA14
    q = random_q(robot, 64, seed=0)
    T, swivel = np.asarray(ck.fk(robot, q)), np.asarray(ck.swivel_of(robot, q))
    paths = ck.paper.curvilinear(robot).perturbed(64).path
    cases = {
        "ik": lambda i: ck.ik(robot, T[i], swivel[i]),
        "ik_all": lambda i: ck.ik_all(robot, T[i], swivel[i]),
        "optimize_swivel": lambda i: ck.optimize_swivel(robot, T[i]),
        "track": lambda i: ck.track(robot, jax.tree.map(lambda x: x[i], paths), steps=31)[1:],
    }
    for what, fn in cases.items():
        whole = jax.tree.map(np.asarray, fn(slice(None)))
        # a batch of 1 (padded with copies of itself), of 3 (a 16-element program, not the
        # 64-element one), of 63 from the second on (the same program, shifted by one)
        for index in (slice(5, 6), slice(3, 6), slice(1, 64)):
            part = fn(index)
            for x, y in zip(jax.tree.leaves(part), jax.tree.leaves(whole), strict=True):
                np.testing.assert_array_equal(x, y[index], err_msg=f"{what} at {index}")
        if what.startswith("ik"):
            alone = fn(5)
            for x, y in zip(jax.tree.leaves(alone), jax.tree.leaves(whole), strict=True):
                np.testing.assert_allclose(x, y[5], rtol=0, atol=1e-15, err_msg=what)


def test_track_split_over_the_cores_equals_one_program(monkeypatch):
    """An eager `track` of enough paths runs as one program per core on parts of the batch
    (`cobot_ik.core._batch`); the parts are lane-aligned, so the result is the one program's,
    bit for bit, here with a 2-D batch, the default start, a null-space term and RK4 (64
    paths in 2 parts, without them, in the any-length test when it runs alone)."""
    from cobot_ik.core import _batch

    robot = ck.IIWA14
    paths = ck.paper.curvilinear(robot).perturbed(50).path
    grid = jax.tree.map(lambda x: x.reshape((2, 25, *x.shape[1:])), paths)  # a 2-D batch
    swivel = np.linspace(-0.5, 0.5, 50).reshape(2, 25)
    monkeypatch.setattr(_batch, "cores", lambda: 3)
    run = lambda: ck.track(  # noqa: E731
        robot,
        grid,
        swivel=swivel,
        steps=41,
        null_space=ck.JointLimitAvoidance(0.5),
        integrator="rk4",
    )
    monkeypatch.setattr(_batch, "MIN_ROWS", 16)
    assert _batch.parts(50, jax.tree.leaves(grid)) == 3  # 3 parts of 32, 46 rows padding
    split = run()
    monkeypatch.setattr(_batch, "MIN_ROWS", 10**9)
    whole = run()
    assert split.q.shape == (2, 25, 41, 7) and split.wrist_error.shape == (2, 25, 41)
    for x, y in zip(split, whole, strict=True):
        np.testing.assert_array_equal(x, y)
    # under an outer jit the call is one program whatever the batch
    monkeypatch.setattr(_batch, "MIN_ROWS", 16)
    for x, y in zip(jax.jit(run)(), whole, strict=True):
        np.testing.assert_array_equal(x, y)


MULTI_PROCESS = textwrap.dedent(
    """
    import sys

    import jax

    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    port, pid = sys.argv[1], int(sys.argv[2])
    jax.distributed.initialize(
        coordinator_address=f"127.0.0.1:{port}", num_processes=2, process_id=pid,
        initialization_timeout=300,
    )
    import numpy as np
    from jax.sharding import NamedSharding, PartitionSpec

    import cobot_ik as ck
    from cobot_ik.batching import batch_mesh, sharded

    assert (jax.process_count(), jax.device_count(), jax.local_device_count()) == (2, 2, 1)
    robot = ck.IIWA14
    q = np.random.default_rng(0).uniform(robot.q_min, robot.q_max, (12, 7))
    T = np.asarray(ck.fk(robot, q))
    local = T[6 * pid : 6 * (pid + 1)]  # this process's half of the global batch
    spec = NamedSharding(batch_mesh(), PartitionSpec("batch"))
    out = sharded(lambda T: ck.solve(robot, T))(jax.make_array_from_process_local_data(spec, local))
    assert out.q.shape == (12, 7)
    mine = jax.tree.map(lambda x: np.asarray(x.addressable_shards[0].data), out)
    plain = jax.tree.map(np.asarray, ck.solve(robot, local))
    for name in ("ok", "status", "branch"):
        assert np.array_equal(getattr(mine, name), getattr(plain, name)), name
    gap = max(np.abs(mine.q - plain.q).max(), np.abs(mine.swivel - plain.swivel).max())
    assert gap <= 1e-12, gap
    print(f"process {pid}: gap {gap:.1e}")
    """
)


def test_sharded_solve_over_two_processes_equals_each_process_call(tmp_path):
    """Two processes on 127.0.0.1 (`jax.distributed.initialize`, one CPU device each): the
    global batch of 12 poses solved by `sharded` gives each process the plain call on its 6,
    to rounding (within 4 ulp here, as `optimize_swivel` under `shard_map`)."""
    with socket.socket() as s:  # a free port for the coordinator
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = dict(os.environ)
    env.pop("XLA_FLAGS", None)  # (one device a process)
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", MULTI_PROCESS, str(port), str(i)],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    try:
        results = [p.communicate(timeout=600) for p in procs]
    finally:
        for p in procs:
            p.kill()
    for i, (p, (out, err)) in enumerate(zip(procs, results, strict=True)):
        assert p.returncode == 0, err[-3000:]
        assert out.startswith(f"process {i}: gap"), out
