"""Sharded and chunked batches of ik, track and optimize_swivel (float64). Chunks are bit for bit
the plain calls on the chunks; sharded results and chunks equal one plain call on the whole
batch to rounding: XLA's CPU code, and so the last bit, depends on the shapes it compiles for
(`test_the_last_bit_depends_on_the_batch_length`).

The sharded part runs in a subprocess with two CPU devices
(`XLA_FLAGS=--xla_force_host_platform_device_count=2`): the device count is fixed when JAX
starts, and this process has one.
"""

import os
import subprocess
import sys
import textwrap

import jax
import numpy as np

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
            assert x.shape == y.shape and np.array_equal(x, y), what
        print("equal:", what)

    def close(a, b, what, atol=1e-14):
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
            np.testing.assert_allclose(x, y, rtol=0, atol=atol, err_msg=what)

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
        if what == "optimize_swivel":
            # equal values; the flat minima's θ moves with the last bits of the objective
            close(out.value, plain.value, what, 1e-14)
            close((out.swivel, out.q), (plain.swivel, plain.q), what, 1e-7)
            same((out.ok, out.status), (plain.ok, plain.status), what + " ok, status")
        else:  # track: 100 steps carry each step's last-bit differences along
            close(out, plain, what, 1e-14 if what == "ik" else 1e-12)
        print("close:", what)
    # jit over inputs placed by shard_batch partitions the plain call itself
    placed = jax.jit(lambda T, s: ck.ik(robot, T, s))(*shard_batch((T[:12], swivel[:12])))
    spread(placed, "ik on shard_batch inputs")
    close(placed, ck.ik(robot, T[:12], swivel[:12]), "ik on shard_batch inputs")
    try:
        sharded(lambda p: ck.track(robot, p, steps=11))(paths)  # t has no batch axis
    except ValueError as err:
        assert "leading batch axis" in str(err)
    else:
        raise AssertionError("an output without the batch axis was accepted")
    assert batch_mesh().size == 2
    """
)


def test_sharded_over_two_devices_equals_the_plain_call(tmp_path):
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    res = subprocess.run(
        [sys.executable, "-c", SHARDED], env=env, capture_output=True, text=True, timeout=900
    )
    assert res.returncode == 0, res.stderr[-3000:]
    for what in ("ik", "track", "optimize_swivel"):
        assert f"close: {what}\n" in res.stdout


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
        # 100 steps of integration carry the last-bit differences of each step along
        np.testing.assert_allclose(c, whole[k], rtol=0, atol=1e-12)


def test_the_last_bit_depends_on_the_batch_length():
    """Why the comparisons with one plain call on the whole batch allow rounding: the same
    poses solved in batches of different lengths differ in the last bits on some elements."""
    robot = ck.IIWA14
    q = random_q(robot, 64, seed=0)
    T, swivel = np.asarray(ck.fk(robot, q)), np.asarray(ck.swivel_of(robot, q))
    full = np.asarray(ck.ik(robot, T, swivel).q)
    worst = 0.0
    for n in (1, 3, 5, 7, 13, 32):
        part = np.asarray(ck.ik(robot, T[:n], swivel[:n]).q)
        worst = max(worst, float(np.abs(part - full[:n]).max()))
        np.testing.assert_allclose(part, full[:n], rtol=0, atol=1e-14)
    assert worst < 1e-14
