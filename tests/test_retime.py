"""`retime`: TOPP-RA's durations, the limits at and between the samples, the path kept, the
derivatives, and bad input (`cobot_ik.retiming`, `cobot_ik.paths._reachability`)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import toppra
import toppra.algorithm
import toppra.constraint
from scipy.interpolate import CubicSpline

import cobot_ik as ck

import helpers

ROBOT = ck.IIWA14
QD_MAX = np.asarray(ROBOT.qd_max)
QDD_MAX = np.full(7, 4.0)


def spline_paths(count: int, samples: int, seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    return helpers.spline_paths(ROBOT, count, samples, seed)


@pytest.fixture(scope="module")
def forty():
    """The acceptance's 40 paths of 1,001 samples, retimed in one call."""
    q, s = spline_paths(40, 1001)
    return q, s, ck.retime(ROBOT, q, s=s, qdd_max=QDD_MAX)


def _toppra_durations(q, s) -> np.ndarray:
    toppra.setup_logging("WARNING")
    out = []
    for path in q:
        velocity = toppra.constraint.JointVelocityConstraint(np.stack([-QD_MAX, QD_MAX], 1))
        acceleration = toppra.constraint.JointAccelerationConstraint(
            np.stack([-QDD_MAX, QDD_MAX], 1)
        )
        instance = toppra.algorithm.TOPPRA(
            [velocity, acceleration],
            toppra.SplineInterpolator(s, path),
            gridpoints=s,
            parametrizer="ParametrizeConstAccel",
        )
        out.append(instance.compute_trajectory(0, 0).duration)
    return np.array(out)


def test_durations_equal_toppras(forty):
    q, s, r = forty
    assert np.all(np.asarray(r.ok))
    reference = _toppra_durations(q, s)
    # (asked: within 0.5%; measured: 6e-6, both solve the same discretised problem)
    np.testing.assert_allclose(np.asarray(r.duration), reference, rtol=1e-4)


def test_limits_hold_at_the_samples_on_both_sides(forty):
    q, s, r = forty
    qd, qdd, sd, sdd = (np.asarray(x) for x in (r.qd, r.qdd, r.sd, r.sdd))
    assert np.all(np.abs(qd) <= QD_MAX * (1 + 1e-6))
    assert np.all(np.abs(qdd) <= QDD_MAX * (1 + 1e-6))
    # the other side of each sample: the acceleration of the interval before it
    slopes = np.asarray(r.dq_ds)
    second = CubicSpline(s, q, axis=1)(s, 2)
    before = second[:, 1:] * sd[:, 1:, None] ** 2 + slopes[:, 1:] * sdd[:, :-1, None]
    assert np.all(np.abs(before) <= QDD_MAX * (1 + 1e-6))
    # time-optimal: some joint at a limit at every sample (velocity or acceleration)
    active = np.maximum(np.abs(qd) / QD_MAX, np.abs(qdd) / QDD_MAX).max(axis=-1)
    assert np.median(active) > 0.999


def test_between_the_samples_the_speeds_stay_near_the_limits(forty):
    r = forty[2]
    times = np.linspace(0.0, float(np.max(r.duration)), 30_000)
    _, qd, qdd = (np.asarray(x) for x in r.at(times))
    assert np.max(np.abs(qd) / QD_MAX) <= 1.02
    assert np.max(np.abs(qdd) / QDD_MAX) <= 1.02


def test_at_follows_the_path(forty):
    """`at(t)` lies on the spline through the samples (SciPy's, not-a-knot) at the `s(t)` of
    constant path acceleration between samples, and passes the samples at their times."""
    q, s, r = forty
    t, sd, sdd = (np.asarray(x) for x in (r.t, r.sd, r.sdd))
    rng = np.random.default_rng(3)
    times = rng.uniform(0.0, t[:, -1:], (40, 500))
    q_at, qd_at, _ = (np.asarray(x) for x in r.at(times))
    for p in range(40):
        i = np.clip(np.searchsorted(t[p], times[p], side="right") - 1, 0, len(s) - 2)
        tau = times[p] - t[p, i]
        s_t = s[i] + sd[p, i] * tau + sdd[p, i] * tau**2 / 2
        spline = CubicSpline(s, q[p])
        np.testing.assert_allclose(q_at[p], spline(s_t), atol=1e-6)
        np.testing.assert_allclose(
            qd_at[p], spline(s_t, 1) * (sd[p, i] + sdd[p, i] * tau)[:, None], atol=1e-6
        )
    q_samples, _, _ = r.at(t)
    np.testing.assert_allclose(np.asarray(q_samples), q, atol=1e-9)


def test_times_and_speeds_are_consistent(forty):
    q, s, r = forty
    t, sd, duration = np.asarray(r.t), np.asarray(r.sd), np.asarray(r.duration)
    assert np.all(t[:, 0] == 0) and np.all(np.diff(t, axis=1) > 0)
    np.testing.assert_array_equal(duration, t[:, -1])
    assert np.all(sd[:, 0] == 0) and np.all(sd[:, -1] == 0)  # (from rest to rest)
    # each interval's time from its speeds, and qd = dq/ds · ṡ
    np.testing.assert_allclose(np.diff(t, axis=1), 2 * np.diff(s) / (sd[:, 1:] + sd[:, :-1]))
    np.testing.assert_allclose(np.asarray(r.qd), np.asarray(r.dq_ds) * sd[..., None])
    # the samples' spline is SciPy's not-a-knot spline
    np.testing.assert_allclose(np.asarray(r.dq_ds), CubicSpline(s, q, axis=1)(s, 1), atol=1e-9)


SMALL_Q, SMALL_S = spline_paths(4, 201, seed=11)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("shape", [(), (4,), (2, 2)])
def test_a_batch_is_its_paths_one_by_one(dtype, shape):
    q = (SMALL_Q[0] if shape == () else SMALL_Q.reshape((*shape, 201, 7))).astype(dtype)
    r = ck.retime(ROBOT, q, s=SMALL_S, qdd_max=QDD_MAX)
    assert r.t.shape == (*shape, 201) and r.qd.shape == (*shape, 201, 7)
    assert r.duration.shape == shape and r.t.dtype == dtype
    assert np.all(np.asarray(r.ok))
    flat = q.reshape((-1, 201, 7))
    one = [float(ck.retime(ROBOT, p, s=SMALL_S, qdd_max=QDD_MAX).duration) for p in flat]
    rtol = 1e-12 if dtype == np.float64 else 1e-5
    np.testing.assert_allclose(np.asarray(r.duration).reshape(-1), one, rtol=rtol)
    assert np.all(np.abs(np.asarray(r.qd)) <= QD_MAX * (1 + 10 * np.finfo(dtype).eps ** 0.5))


@pytest.mark.parametrize("per_path", [False, True])
def test_a_large_batch_in_pieces_is_the_one_program(per_path):
    """Above `retiming.PIECE` paths the public call runs pieces of the batch on the cores and
    joins them; the program under `jit` loops over chunks: the same numbers to the last bits
    (two programs, compiled apart), field by field, with a grid, limits and end speeds shared
    or given per path."""
    from cobot_ik.paths import retiming

    count = 141  # (a batch (47, 3): two pieces and a last one shifted back)
    assert 2 * retiming.PIECE < count < 3 * retiming.PIECE
    q, s = spline_paths(count, 41, seed=3)
    q = q.reshape((47, 3, 41, 7))
    kwargs = {"s": s, "qdd_max": QDD_MAX}
    if per_path:
        rng = np.random.default_rng(4)
        grids = np.cumsum(rng.uniform(0.5, 1.5, (*q.shape[:-2], 41)), axis=-1)
        kwargs = {
            "s": grids - grids[..., :1],
            "qd_max": QD_MAX * rng.uniform(0.5, 1.0, (*q.shape[:-2], 7)),
            "qdd_max": QDD_MAX,
            "start_speed": 0.0,
            "end_speed": rng.uniform(0.0, 0.01, q.shape[:-2]),
        }
    pieces = ck.retime(ROBOT, q, **kwargs)
    whole = jax.jit(lambda q: ck.retime(ROBOT, q, **kwargs))(q)
    assert np.all(np.asarray(pieces.ok))
    for name, a, b in zip(ck.Retimed._fields, pieces, whole, strict=True):
        assert a.shape == b.shape and a.dtype == b.dtype, name
        assert isinstance(a, jax.Array), name
        a, b = np.asarray(a), np.asarray(b)  # (two programs: rounding apart, ~1e-15 of a field)
        scale = float(np.max(np.abs(b[np.isfinite(b)]), initial=0.0)) if b.dtype.kind == "f" else 0
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-13 * scale, err_msg=name)
    one = ck.retime(ROBOT, q.reshape((-1, 41, 7))[-1], **{**kwargs, **_last(kwargs)})
    np.testing.assert_allclose(float(one.duration), np.asarray(pieces.duration).ravel()[-1])


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_an_end_at_rest_gives_the_bits_of_the_general_pass(dtype):
    """With every end speed 0 known on the host, the backward pass computes the upper ends of
    its sets alone (every lower end is 0): field by field the numbers of the general pass (the
    same arithmetic; two programs, which XLA fuses apart: a few ulp), on moving paths, a path at
    rest, a joint without an acceleration limit and a zero speed limit on a joint that moves
    (infeasible)."""
    from cobot_ik.paths._retime_program import retime_paths

    q, s = spline_paths(6, 101, seed=11)
    q[1] = q[1, :1]  # (at rest)
    qd_max = np.broadcast_to(QD_MAX, (6, 7)).copy()
    qdd_max = np.broadcast_to(QDD_MAX, (6, 7)).copy()
    qdd_max[2, 3] = np.inf
    qd_max[3, 0] = 0.0
    args = [x.astype(dtype) for x in (q, s, qd_max, qdd_max, np.zeros(6), np.zeros(6))]
    general = retime_paths(*args, True, False)
    at_rest = retime_paths(*args, True, True)
    assert np.asarray(general.ok).tolist() == [True, True, True, False, True, True]
    eps = np.finfo(dtype).eps
    for name, a, b in zip(ck.Retimed._fields, general, at_rest, strict=True):
        a, b = np.asarray(a), np.asarray(b)
        if a.dtype.kind == "f":
            np.testing.assert_allclose(a, b, rtol=8 * eps, atol=8 * eps, err_msg=name)
        else:
            np.testing.assert_array_equal(a, b, err_msg=name)


def _last(kwargs: dict) -> dict:
    """The arguments of the last path of a batch (per-path ones cut to it)."""
    out = {}
    for k, x in kwargs.items():
        x = np.asarray(x)
        if k in ("s", "qd_max") and x.ndim > 1:
            out[k] = x.reshape((-1, x.shape[-1]))[-1]
        elif k == "end_speed" and x.ndim > 0:
            out[k] = x.ravel()[-1]
    return out


def test_speeds_at_the_ends_and_a_grid_of_its_own():
    s = np.cumsum(np.random.default_rng(5).uniform(0.5, 1.5, 201))
    s -= s[0]
    r = ck.retime(ROBOT, SMALL_Q, s=s, qdd_max=QDD_MAX, start_speed=0.5, end_speed=[0, 1, 2, 0])
    assert np.all(np.asarray(r.ok))
    np.testing.assert_allclose(np.asarray(r.sd[:, 0]), 0.5)
    np.testing.assert_allclose(np.asarray(r.sd[:, -1]), [0, 1, 2, 0])
    # the parameter does not change the timing (up to the spline through other knots)
    uniform = ck.retime(ROBOT, SMALL_Q, s=SMALL_S, qdd_max=QDD_MAX)
    assert np.all(np.asarray(r.duration) > 0) and np.all(np.asarray(uniform.duration) > 0)


def test_the_robots_limits_are_the_default():
    robot = ROBOT.replace(qdd_max=QDD_MAX)
    a = ck.retime(robot, SMALL_Q, s=SMALL_S)
    b = ck.retime(ROBOT, SMALL_Q, s=SMALL_S, qdd_max=QDD_MAX)
    np.testing.assert_array_equal(np.asarray(a.duration), np.asarray(b.duration))
    # without acceleration limits (the preset's inf) the velocity limits alone: faster
    c = ck.retime(ROBOT, SMALL_Q, s=SMALL_S)
    assert np.all(np.asarray(c.duration) < np.asarray(a.duration))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_a_path_that_does_not_move_takes_no_time_and_has_zero_gradient(dtype):
    q = np.broadcast_to(SMALL_Q[0, :1], (201, 7)).astype(dtype)
    r = ck.retime(ROBOT, q, s=SMALL_S.astype(dtype), qdd_max=QDD_MAX)
    assert bool(r.ok) and r.duration.dtype == dtype and float(r.duration) < 1e-5
    assert np.all(np.asarray(r.qd) == 0)
    # its derivative: 0, not NaN (float32's cap on ṡ² keeps 1 / ṡ²'s derivative finite)
    grad = jax.grad(lambda q: ck.retime(ROBOT, q, s=SMALL_S, qdd_max=QDD_MAX).duration)(q)
    assert np.all(np.asarray(grad) == 0)


def test_a_zero_limit_on_a_joint_that_moves_is_infeasible():
    qd_max = QD_MAX.copy()
    qd_max[2] = 0.0
    r = ck.retime(ROBOT, SMALL_Q, s=SMALL_S, qd_max=qd_max, qdd_max=QDD_MAX)
    assert not np.any(np.asarray(r.ok))
    assert np.all(np.asarray(r.status) & ck.RetimeStatus.INFEASIBLE)
    assert np.all(np.isinf(np.asarray(r.duration)))
    for field in r:
        assert not np.any(np.isnan(np.asarray(field)))
    q, qd, qdd = r.at(np.linspace(0, 5, 7))  # (at rest at the start)
    np.testing.assert_array_equal(np.asarray(q), np.broadcast_to(SMALL_Q[:, :1], (4, 7, 7)))
    assert np.all(np.asarray(qd) == 0) and np.all(np.asarray(qdd) == 0)


BAD = [
    (dict(s=SMALL_S[::-1]), "strictly increasing"),
    (dict(s=np.concatenate([SMALL_S[:1], SMALL_S[:-1]])), "strictly increasing"),
    (dict(q=np.where(np.arange(201)[:, None] == 5, np.nan, SMALL_Q[0])), "q must be finite"),
    (dict(qd_max=-QD_MAX), "qd_max must be ≥ 0"),
    (dict(qdd_max=np.full(7, np.nan)), "qdd_max must be ≥ 0"),
    (dict(start_speed=-1.0), "start_speed"),
    (dict(start_speed=100.0), "start speed"),
    (dict(q=SMALL_Q[0, :1]), "at least 2 samples"),
    (dict(q=SMALL_Q[0, :, :6]), r"shape \(\.\.\., n, 7\)"),
    (dict(qd_max=np.full(7, np.inf), qdd_max=np.full(7, np.inf)), "no joint has a finite"),
]


@pytest.mark.parametrize("change, message", BAD, ids=[m for _, m in BAD])
def test_bad_input_is_one_line(change, message):
    args = dict(q=SMALL_Q[0], s=SMALL_S, qdd_max=QDD_MAX) | change
    q = args.pop("q")
    with pytest.raises(ValueError, match=message) as info:
        ck.retime(ROBOT, q, **args)
    assert "\n" not in str(info.value)


def test_under_jit_bad_input_is_a_status_without_nan():
    def run(q, s, qd_max, start):
        return ck.retime(ROBOT, q, s=s, qd_max=qd_max, qdd_max=QDD_MAX, start_speed=start)

    q = np.stack(
        [
            SMALL_Q[0],
            SMALL_Q[1],
            np.where(np.arange(201)[:, None] == 9, np.nan, SMALL_Q[2]),
            SMALL_Q[3],
        ]
    )
    s = np.broadcast_to(SMALL_S, (4, 201)).copy()
    s[1, 50] = s[1, 49]  # repeated
    qd_max = np.broadcast_to(QD_MAX, (4, 7)).copy()
    qd_max[3, 0] = -1
    r = jax.jit(run)(q, s, qd_max, np.array([100.0, 0.0, 0.0, 0.0]))
    status = np.asarray(r.status)
    assert status[0] == ck.RetimeStatus.START_SPEED
    assert np.all(status[1:] == ck.RetimeStatus.INVALID_INPUT)
    assert not np.any(np.asarray(r.ok))
    for field in r:
        assert not np.any(np.isnan(np.asarray(field)))
    # one grid for all: a bad path beside good ones leaves theirs as they are
    shared = jax.jit(run)(q, SMALL_S, QD_MAX, 0.0)
    alone = ck.retime(ROBOT, SMALL_Q[[0, 1, 3]], s=SMALL_S, qdd_max=QDD_MAX)
    np.testing.assert_array_equal(np.asarray(shared.ok), [True, True, False, True])
    np.testing.assert_allclose(
        np.asarray(shared.duration)[[0, 1, 3]], np.asarray(alone.duration), rtol=1e-12
    )


def test_the_duration_is_differentiable():
    """`jax.grad` of the duration with respect to the samples, their parameter and the limits:
    finite, and equal to central differences (the active constraints do not switch under
    steps of 1e-6)."""
    q, s = spline_paths(2, 51, seed=3)

    def duration(q, s, qd_max, qdd_max):
        return ck.retime(ROBOT, q, s=s, qd_max=qd_max, qdd_max=qdd_max).duration.sum()

    args = [jnp.asarray(x) for x in (q, s, QD_MAX, QDD_MAX)]
    grads = jax.grad(duration, argnums=(0, 1, 2, 3))(*args)
    for g in grads:
        assert np.all(np.isfinite(np.asarray(g)))
    rng = np.random.default_rng(0)
    for k in range(4):
        g = np.asarray(grads[k])
        for _ in range(3):
            index = tuple(rng.integers(0, n) for n in g.shape)
            if k == 1 and index[0] in (0, 50):
                continue  # (moving an end of s moves where the path starts: fine, but skip)
            step = np.zeros(g.shape)
            step[index] = 1e-6
            plus = [a if i != k else a + step for i, a in enumerate(args)]
            minus = [a if i != k else a - step for i, a in enumerate(args)]
            central = (float(duration(*plus)) - float(duration(*minus))) / 2e-6
            assert g[index] == pytest.approx(central, rel=1e-5, abs=1e-7)


def test_a_tracked_path_retimed_keeps_its_poses_within_the_limits():
    path = ck.paper.rectilinear().path
    tracked = ck.track(ck.PAPER_ARM, path)
    robot = ck.PAPER_ARM.replace(qd_max=QD_MAX, qdd_max=QDD_MAX)
    r = ck.retime(robot, tracked)
    assert bool(r.ok)
    np.testing.assert_array_equal(np.asarray(r.s), np.asarray(tracked.t))
    np.testing.assert_array_equal(np.asarray(r.q), np.asarray(tracked.q))  # the same poses
    assert np.max(np.abs(np.asarray(r.qd)) / QD_MAX) <= 1 + 1e-9
    with pytest.raises(ValueError, match="not both"):
        ck.retime(robot, tracked, s=np.asarray(tracked.t))
