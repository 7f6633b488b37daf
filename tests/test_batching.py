"""`solve_in_chunks`: equal to the plain call, one compilation, empty batches, bad arguments;
streaming from `NpyReader` into an `out` function."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cobot_ik as ck
from cobot_ik.batching import NpyReader, solve_in_chunks

from helpers import random_q

ROBOT = ck.IIWA14


def _poses(n: int, seed: int = 0) -> np.ndarray:
    return np.asarray(ck.fk(ROBOT, random_q(ROBOT, n, seed)))


def _assert_same(a, b) -> None:
    """Equal pytrees of arrays: same structure, shapes, dtypes and bits."""
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        assert isinstance(x, np.ndarray)
        assert x.dtype == np.asarray(y).dtype
        np.testing.assert_array_equal(x, np.asarray(y))


def test_ik_equals_the_plain_call():
    # 10 poses in chunks of 4: 4 + 4 + 2 (padded to 4 by repeating the last pose); per-pose
    # swivel angles and branches. Bit for bit the plain calls on the chunks and the plain call
    # on all 10 (the batches are lane-aligned, see `cobot_ik.core._batch`).
    T = _poses(10)
    rng = np.random.default_rng(1)
    swivel, branch = rng.uniform(-np.pi, np.pi, 10), rng.integers(0, 8, 10).astype(np.int32)
    chunked = solve_in_chunks(functools.partial(ck.ik, ROBOT), T, swivel, branch, chunk=4)
    assert isinstance(chunked, ck.IKSolution)
    assert chunked.q.shape == (10, 7) and chunked.q.dtype == np.float64
    pad = lambda x: np.concatenate([x[8:], x[9:], x[9:]])  # noqa: E731
    pieces = [(x[0:4] for x in (T, swivel, branch)), (x[4:8] for x in (T, swivel, branch))]
    plain = [ck.ik(ROBOT, *args) for args in pieces]
    plain.append(jax.tree.map(lambda x: x[:2], ck.ik(ROBOT, pad(T), pad(swivel), pad(branch))))
    _assert_same(chunked, jax.tree.map(lambda *xs: np.concatenate(xs), *plain))
    _assert_same(chunked, ck.ik(ROBOT, T, swivel, branch))


def test_solve_equals_the_plain_call():
    # 7 poses in chunks of 4: the chunks are T[0:4] and T[4:7] padded with T[6]. The plain
    # calls on T[0:4] and T[3:7] have the chunks' shape, so all of it costs one compilation of
    # `solve` (half a minute here); per-pose results do not depend on the batch size.
    T = _poses(7, seed=2)
    chunked = solve_in_chunks(lambda T: ck.solve(ROBOT, T), T, chunk=4)
    assert isinstance(chunked, ck.Solution)
    head, tail = ck.solve(ROBOT, T[:4]), ck.solve(ROBOT, T[3:])
    _assert_same(jax.tree.map(lambda x: x[:4], chunked), head)
    _assert_same(jax.tree.map(lambda x: x[4:], chunked), jax.tree.map(lambda x: x[1:], tail))
    assert np.all(chunked.ok)


def test_one_compilation_and_fixed_chunk_shapes():
    traces = []

    @jax.jit
    def fn(T, swivel):
        traces.append(T.shape)  # runs once per trace
        return ck.ik(ROBOT, T, swivel)

    T = _poses(11, seed=3)
    out = solve_in_chunks(fn, T, np.linspace(-1, 1, 11), chunk=4)  # 4 + 4 + 3 (padded)
    assert traces == [(4, 4, 4)]
    assert out.q.shape == (11, 7) and np.all(np.isfinite(out.q))
    assert fn._cache_size() == 1


def test_bucket_lengths_are_few_aligned_and_waste_at_most_a_quarter():
    from cobot_ik.core import _batch

    n = np.arange(0, 3 * _batch.BUCKETED)
    m = np.array([_batch.bucket_length(int(k)) for k in n])
    assert np.all(m >= n) and np.all(m % _batch.LANES == 0) and np.all(np.diff(m) >= 0)
    assert set(m[: _batch.LANES + 1]) == {_batch.LANES}  # an empty batch too
    middle = (n > 4 * _batch.LANES) & (n <= _batch.BUCKETED)
    assert np.all(m[middle] <= np.where(n[middle] > 8 * _batch.LANES, 1.125, 1.25) * n[middle])
    above = n > _batch.BUCKETED
    assert np.all(m[above] - n[above] < _batch.LANES)  # lane-aligned only
    assert len(set(m[1 : _batch.BUCKETED + 1])) <= 3 + 4 + 8 * 5  # 16, 32, 64; 80-128; 8 an octave


def test_solve_compiles_one_search_for_batches_of_one_to_sixteen_poses():
    from cobot_ik import swivel

    T = _poses(16, seed=4)
    jax.clear_caches()  # (counts this test's programs only)
    whole = ck.solve(ROBOT, T)
    parts = [ck.solve(ROBOT, x) for x in (T[:1], T[1:4], T[4:].reshape(3, 4, 4, 4))]
    empty = ck.solve(ROBOT, T[:0])
    assert swivel._solve_jit._cache_size() == 1
    for part, index in zip(parts, (slice(0, 1), slice(1, 4), slice(4, None)), strict=True):
        got = jax.tree.map(lambda x: np.asarray(x).reshape(-1), part)
        _assert_same(got, jax.tree.map(lambda x, i=index: np.asarray(x)[i].reshape(-1), whole))
    assert empty.q.shape == (0, 7) and empty.ok.shape == (0,) and empty.q.dtype == np.float64


def test_feasible_swivel_compiles_one_program_for_batches_of_one_to_sixteen_poses():
    from cobot_ik import feasible

    T = _poses(16, seed=5)
    branch = np.arange(16) % 8
    jax.clear_caches()  # (counts this test's programs only)
    whole = ck.feasible_swivel(ROBOT, T, branch)
    parts = [
        ck.feasible_swivel(ROBOT, T[:1], 3),
        ck.feasible_swivel(ROBOT, T[1:4], branch[1:4]),
        ck.feasible_swivel(ROBOT, T[4:].reshape(3, 4, 4, 4), branch[4:].reshape(3, 4)),
    ]
    empty = ck.feasible_swivel(ROBOT, T[:0])
    assert feasible._feasible._cache_size() == 1
    first = ck.feasible_swivel(ROBOT, T[0], 0)  # (one unbatched pose: its own program)
    assert parts[2].lo.shape == (3, 4, 12) and parts[2].whole.shape == (3, 4)
    for part, index in zip(parts[1:], (slice(1, 4), slice(4, None)), strict=True):
        got = jax.tree.map(lambda x: np.asarray(x).reshape(-1), part)
        _assert_same(got, jax.tree.map(lambda x, i=index: np.asarray(x)[i].reshape(-1), whole))
    _assert_same(
        jax.tree.map(np.asarray, ck.feasible_swivel(ROBOT, T[:1], 0)),
        jax.tree.map(lambda x: np.asarray(x)[:1], whole),
    )
    np.testing.assert_allclose(np.asarray(first.lo), np.asarray(whole.lo)[0], atol=1e-12)
    assert empty.lo.shape == (0, 12) and empty.whole.shape == (0,)


def test_track_compiles_one_program_for_batches_of_one_to_sixteen_paths():
    from cobot_ik import tracking

    paths = ck.paper.curvilinear(ROBOT).perturbed(16).path
    jax.clear_caches()  # (counts this test's programs only)
    whole = ck.track(ROBOT, paths, steps=11)[1:]
    part = ck.track(ROBOT, jax.tree.map(lambda x: x[3:8], paths), steps=11)[1:]
    one = ck.track(ROBOT, jax.tree.map(lambda x: x[15:], paths), steps=11)[1:]
    # and its numbers as NumPy scalars and 0-d arrays instead of Python numbers
    numbers = dict(
        swivel=np.float64(0.0),
        branch=np.int64(0),
        gain=np.asarray(tracking.DEFAULT_GAIN),
        eps0=np.float64(tracking.DEFAULT_EPS0),
        w0=jnp.asarray(tracking.DEFAULT_W0),
    )
    typed = ck.track(ROBOT, paths, steps=11, **numbers)[1:]
    assert tracking._track_call._cache_size() == 1
    _assert_same(jax.tree.map(np.asarray, typed), jax.tree.map(np.asarray, whole))
    _assert_same(jax.tree.map(np.asarray, part), jax.tree.map(lambda x: np.asarray(x)[3:8], whole))
    _assert_same(jax.tree.map(np.asarray, one), jax.tree.map(lambda x: np.asarray(x)[15:], whole))


def test_padding_repeats_the_last_element_and_is_dropped():
    seen = []

    def fn(x):
        seen.append(np.asarray(x).copy())
        return {"double": 2 * x, "index": x[:, 0].astype(jnp.int32)}

    x = np.arange(5.0)[:, None] * np.ones((1, 3))
    out = solve_in_chunks(fn, x, chunk=2)
    assert [s.shape for s in seen] == [(2, 3)] * 3
    np.testing.assert_array_equal(seen[-1][:, 0], [4.0, 4.0])
    np.testing.assert_array_equal(out["double"], 2 * x)
    np.testing.assert_array_equal(out["index"], np.arange(5))
    assert out["index"].dtype == np.int32
    # A batch no longer than the chunk is one call on the whole batch, without padding.
    seen.clear()
    out = solve_in_chunks(fn, x[:3], chunk=4)
    assert [s.shape for s in seen] == [(3, 3)]
    np.testing.assert_array_equal(out["double"], 2 * x[:3])


def test_empty_batch_gives_empty_outputs():
    T = np.zeros((0, 4, 4))
    sol = solve_in_chunks(lambda T: ck.ik(ROBOT, T, 0.3), T)
    assert sol.q.shape == (0, 7) and sol.q.dtype == np.float64
    assert sol.ok.shape == (0,) and sol.ok.dtype == np.bool_
    assert sol.status.shape == (0,) and sol.status.dtype == np.int32
    best = solve_in_chunks(lambda T: ck.solve(ROBOT, T), T)  # traced only, not compiled
    assert isinstance(best, ck.Solution)
    assert best.q.shape == (0, 7) and best.branch.shape == (0,) and best.swivel.shape == (0,)


def test_progress_bar_on_stderr(capsys):
    solve_in_chunks(lambda x: 2 * x, np.arange(10.0), chunk=3, progress=True)
    err = capsys.readouterr().err
    assert "10/10" in err
    solve_in_chunks(lambda x: 2 * x, np.arange(10.0), chunk=3, progress={"desc": "poses"})
    assert "poses" in capsys.readouterr().err
    solve_in_chunks(lambda x: 2 * x, np.arange(10.0), chunk=3)
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        ((), {}, "at least one batched argument"),
        ((np.zeros((3, 4, 4)), np.zeros(4)), {}, "share their leading length"),
        ((np.zeros((3, 4, 4)), 0.5), {}, "no leading batch axis"),
        ((np.zeros((3, 4, 4)),), {"chunk": 0}, "chunk must be a positive integer"),
        ((np.zeros((3, 4, 4)),), {"chunk": 2.5}, "chunk must be a positive integer"),
        ((np.zeros((3, 4, 4)),), {"out": []}, "out must be None or a function"),
    ],
)
def test_bad_arguments(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        solve_in_chunks(lambda *a: a[0], *args, **kwargs)


@pytest.mark.parametrize("n", [0, 5])
def test_outputs_without_the_batch_axis_are_rejected(n):
    with pytest.raises(ValueError, match="leading batch axis"):
        solve_in_chunks(lambda x: jnp.sum(x), np.ones((n, 3)), chunk=2)


def test_streamed_from_a_file_into_out_equals_the_gathered_result(tmp_path):
    # 10 poses from an NpyReader (read a chunk at a time) in chunks of 4, the results handed to
    # `out` in order, the padding dropped; equal bit for bit to the gathered call on arrays.
    T = _poses(10, seed=4)
    swivel = np.linspace(-2, 2, 10)
    np.save(tmp_path / "T.npy", T)
    reader = NpyReader(tmp_path / "T.npy")
    assert reader.shape == (10, 4, 4) and reader.dtype == np.float64 and len(reader) == 10
    np.testing.assert_array_equal(reader[3:7], T[3:7])
    np.testing.assert_array_equal(reader[8:20], T[8:])  # clipped like a NumPy slice
    assert reader[5:5].shape == (0, 4, 4)

    fn = functools.partial(ck.ik, ROBOT)
    pieces = []
    result = solve_in_chunks(fn, reader, swivel, chunk=4, out=lambda *p: pieces.append(p))
    assert result is None
    assert [start for start, _ in pieces] == [0, 4, 8]
    assert [sol.q.shape for _, sol in pieces] == [(4, 7), (4, 7), (2, 7)]
    streamed = jax.tree.map(lambda *xs: np.concatenate(xs), *[sol for _, sol in pieces])
    _assert_same(streamed, solve_in_chunks(fn, T, swivel, chunk=4))


def test_npy_reader_refuses_what_it_cannot_read(tmp_path):
    np.save(tmp_path / "f.npy", np.asfortranarray(np.ones((3, 2))))
    with pytest.raises(ValueError, match="Fortran"):
        NpyReader(tmp_path / "f.npy")
    np.save(tmp_path / "ok.npy", np.ones((3, 2)))
    reader = NpyReader(tmp_path / "ok.npy")
    with pytest.raises(IndexError, match="step 1"):
        reader[::2]
    with pytest.raises(IndexError, match="step 1"):
        reader[0]
    (tmp_path / "short.npy").write_bytes((tmp_path / "ok.npy").read_bytes()[:-8])
    with pytest.raises(ValueError, match="shorter"):
        NpyReader(tmp_path / "short.npy")[0:3]
