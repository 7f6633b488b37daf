"""Analytic IK: round trips, all branches, singularities, gradients, status and bad input."""

import functools
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cobot_ik as ck
from cobot_ik import Status

from helpers import angle_error, random_q, random_rotation

BATCH_SHAPES = [(), (5,), (2, 3)]


def pose_error(robot, q, T):
    """Largest position (m) and rotation-entry error of fk(q) against T."""
    got = np.asarray(ck.fk(robot, q))
    T = np.broadcast_to(np.asarray(T), got.shape)
    return np.abs(got[..., :3, 3] - T[..., :3, 3]).max(), np.abs(
        got[..., :3, :3] - T[..., :3, :3]
    ).max()


def test_round_trip_recovers_q(robot):
    q = random_q(robot, 10_000, seed=11)
    T = ck.fk(robot, q)
    sol = ck.ik(robot, T, ck.swivel_of(robot, q), ck.branch_of(robot, q))
    assert np.all(sol.ok)
    assert angle_error(sol.q, q).max() < 1e-9


def test_ik_all_gives_eight_solutions_of_the_pose(robot):
    q = random_q(robot.replace(q_min=np.full(7, -np.pi), q_max=np.full(7, np.pi)), 10_000, seed=12)
    T = ck.fk(robot, q)
    swivel = ck.swivel_of(robot, q)
    sols = ck.ik_all(robot, T, swivel)
    assert sols.q.shape == (10_000, 8, 7) and sols.ok.shape == (10_000, 8)
    pos, rot = pose_error(robot, sols.q, np.asarray(T)[:, None])
    assert pos < 1e-10 and rot < 1e-10
    # Each is the branch it claims, at the same swivel angle, and all eight are distinct.
    np.testing.assert_array_equal(
        ck.branch_of(robot, sols.q), np.broadcast_to(np.arange(8), (10_000, 8))
    )
    assert angle_error(ck.swivel_of(robot, sols.q), np.asarray(swivel)[:, None]).max() < 1e-8
    # ik(branch=b) is entry b of ik_all.
    for b in (0, 3, 6):
        np.testing.assert_allclose(ck.ik(robot, T, swivel, b).q, sols.q[:, b], atol=1e-15)


def test_branch_zero_is_the_papers_choice():
    robot = ck.PAPER_ARM
    q = random_q(robot, 500, seed=13)
    sol = ck.ik(robot, ck.fk(robot, q), 0.3)
    assert np.all(np.sin(sol.q[:, 1]) >= 0) and np.all(np.sin(sol.q[:, 3]) >= 0)
    assert np.all(np.sin(sol.q[:, 5]) >= 0)


def test_swivel_moves_the_elbow_on_its_circle():
    """r3 = r2 + d3 cos α n2 + d3 sin α (cos θ n1 + sin θ n2 × n1), checked geometrically."""
    robot = ck.PAPER_ARM
    T = ck.fk(robot, random_q(robot, 1, seed=14)[0])
    r2 = np.array([0, 0, robot.d1])
    r5 = np.asarray(T)[:3, 3] - robot.d7 * np.asarray(T)[:3, 2]
    n2 = (r5 - r2) / np.linalg.norm(r5 - r2)
    n1 = np.cross(n2, [0, 0, 1])
    n1 /= np.linalg.norm(n1)
    l = np.linalg.norm(r5 - r2)
    d3, d5 = float(robot.d3), float(robot.d5)
    cos_a = (l**2 + d3**2 - d5**2) / (2 * d3 * l)
    for theta in np.linspace(-3, 3, 7):
        q = ck.ik(robot, T, theta).q
        r3 = np.asarray(ck.link_frames(robot, q))[2, :3, 3]
        e = np.cos(theta) * n1 + np.sin(theta) * np.cross(n2, n1)
        want = r2 + d3 * cos_a * n2 + d3 * np.sqrt(1 - cos_a**2) * e
        np.testing.assert_allclose(r3, want, atol=1e-14)


def tangent_pose(T0):
    """T0 · exp(ξ) with ξ = (v, ω) in R^6, so that perturbations stay on SE(3)."""

    def pose(xi):
        w = xi[3:]
        K = jnp.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        top = jnp.concatenate([jax.scipy.linalg.expm(K), xi[:3, None]], axis=1)
        return T0 @ jnp.concatenate([top, jnp.array([[0.0, 0, 0, 1]])], axis=0)

    return pose


def regular_configurations(robot, n, seed):
    """`n` configurations at least ~0.3 rad from every singularity."""
    q = random_q(robot, 50 * n, seed=seed)
    theta = np.asarray(ck.dh_angles(robot, q))
    r5 = np.asarray(ck.wrist_center(robot.replace(base=np.eye(4)), q[:, :4]))  # paper's frame
    keep = (np.abs(np.sin(theta[:, [1, 3, 5]])) > 0.3).all(axis=1) & (
        np.hypot(r5[:, 0], r5[:, 1]) > 0.1
    )
    return q[keep][:n]


@jax.jit
def _ik_on_se3(robot, xi, swivel, T0, branch):
    return ck.ik(robot, tangent_pose(T0)(xi), swivel, branch).q


@jax.jit
def _ik_in_entries(robot, T, swivel, branch):
    # Off SE(3) the map is still smooth; under jit the perturbed, not quite orthonormal, T is
    # flagged in `status` rather than refused.
    return ck.ik(robot, T, swivel, branch).q


def test_gradients_match_finite_differences_at_regular_points(robot):
    from jax.test_util import check_grads

    # The robot is an argument (not differentiated), and the fixture's three robots have one
    # name (conftest.py): they share the compiled derivatives.
    q = regular_configurations(robot, 3, seed=15)
    assert len(q) == 3
    for qi in q:
        T0 = jnp.asarray(ck.fk(robot, qi))
        swivel = ck.swivel_of(robot, qi)
        branch = ck.branch_of(robot, qi)
        f = functools.partial(_ik_on_se3, robot, T0=T0, branch=branch)
        check_grads(f, (jnp.zeros(6), swivel), order=1, modes=("fwd", "rev"), eps=1e-6)
        g = functools.partial(_ik_in_entries, robot, branch=branch)
        check_grads(g, (T0, swivel), order=1, modes=("fwd", "rev"), eps=1e-6)


def test_unreachable_poses_are_flagged_and_finite(robot):
    rng = np.random.default_rng(16)
    T = np.tile(np.eye(4), (1000, 1, 1))
    T[:, :3, :3] = random_rotation(rng, (1000,))
    direction = rng.normal(size=(1000, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    far = 3 * float(robot.d1 + robot.d3 + robot.d5 + robot.d7)
    T[:, :3, 3] = far * direction
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sol = ck.ik(robot, T, rng.uniform(-np.pi, np.pi, 1000), rng.integers(0, 8, 1000))
        sols = ck.ik_all(robot, T, 0.0)
    assert not np.any(sol.ok) and not np.any(sols.ok)
    assert np.all(np.asarray(sol.status) & Status.UNREACHABLE_FAR)
    assert np.all(np.isfinite(sol.q)) and np.all(np.isfinite(sols.q))
    if not np.array_equal(robot.d3, ck.PAPER_ARM.d3):  # (the paper's arm only)
        return
    # Stretched towards the target: the wrist centre lies on the shoulder-target line at d3 + d5.
    shoulder = np.array([0, 0, robot.d1])
    r5 = np.asarray(ck.wrist_center(robot, sol.q[:, :4]))
    target = T[:, :3, 3] - robot.d7 * T[:, :3, 2]
    to_target = (target - shoulder) / np.linalg.norm(target - shoulder, axis=1, keepdims=True)
    np.testing.assert_allclose(r5 - shoulder, (robot.d3 + robot.d5) * to_target, atol=1e-12)


def test_too_close_is_flagged():
    robot = ck.Robot(d1=0.3, d3=0.4, d5=0.2, d7=0.1)
    T = np.eye(4)
    T[:3, 3] = [0.05, 0.0, 0.3 + 0.1]  # wrist centre 0.05 m from the shoulder, < d3 - d5
    sol = ck.ik(robot, T, 0.2)
    assert not sol.ok and sol.status & Status.UNREACHABLE_NEAR
    assert np.all(np.isfinite(sol.q))
    assert ck.describe(sol.status)[0] == "UNREACHABLE_NEAR"


SINGULAR = {  # DH angles of the paper's chain at each singularity, and its flag
    "wrist": ([0.3, 0.8, -0.4, 1.1, 0.5, 0.0, -0.7], Status.WRIST_SINGULAR),
    "wrist_folded": ([0.3, 0.8, -0.4, 1.1, 0.5, np.pi, -0.7], Status.WRIST_SINGULAR),
    "elbow": ([0.3, 0.8, -0.4, 0.0, 0.5, 0.9, -0.7], Status.ELBOW_SINGULAR),
    "elbow_on_axis": ([0.3, 0.0, -0.4, 1.1, 0.5, 0.9, -0.7], Status.ELBOW_ON_AXIS),
    "shoulder": (None, Status.SHOULDER_SINGULAR),
}


def singular_pose(robot, name):
    """A pose of `robot` at the named singularity, and a swivel angle to solve it at."""
    theta, _ = SINGULAR[name]
    if theta is None:  # wrist centre exactly on z0, 0.4 m above the shoulder
        T_paper = np.eye(4)
        T_paper[:3, 3] = [0.0, 0.0, float(robot.d1) + 0.4 + float(robot.d7)]
        if not abs(float(robot.d3 - robot.d5)) < 0.4 < float(robot.d3 + robot.d5):
            pytest.skip("0.4 m is out of this arm's reach")
        T = np.asarray(robot.base) @ T_paper @ np.asarray(robot.tool)
        return T, 0.4
    q = np.asarray(robot.sign) * (np.asarray(theta) - np.asarray(robot.offset))
    return np.asarray(ck.fk(robot, q)), float(ck.swivel_of(robot, q))


@pytest.mark.parametrize("name", list(SINGULAR))
def test_singular_configurations_reach_the_pose_with_finite_gradients(robot, name):
    T, swivel = singular_pose(robot, name)
    flag = SINGULAR[name][1]
    sols = ck.ik_all(robot, T, swivel)
    assert np.all(np.asarray(sols.status) & flag), ck.describe(sols.status)
    unreachable = Status.UNREACHABLE_FAR | Status.UNREACHABLE_NEAR | Status.INVALID_INPUT
    assert not np.any(np.asarray(sols.status) & unreachable)
    pos, rot = pose_error(robot, sols.q, T)
    assert pos < 1e-12 and rot < 1e-12
    grads = jax.grad(lambda T, s: jnp.sum(ck.ik(robot, T, s).q), argnums=(0, 1))(T, swivel)
    assert all(np.all(np.isfinite(g)) for g in grads)


def test_wrist_singularity_split_is_fixed_and_continuous():
    """At q6 = 0, q5 := 0 and q7 carries q5 + q7; near it q6 and q5 + q7 vary continuously."""
    robot = ck.PAPER_ARM
    q = np.array([0.3, 0.8, -0.4, 1.1, 0.5, 0.0, -0.7])
    swivel = float(ck.swivel_of(robot, q))
    sol = ck.ik(robot, ck.fk(robot, q), swivel)
    assert float(sol.q[4]) == pytest.approx(0.0, abs=1e-12)
    assert float(sol.q[4] + sol.q[6]) == pytest.approx(0.5 - 0.7, abs=1e-12)
    # A path of poses through the singularity: q6 from -1e-3 to 1e-3.
    q6 = np.linspace(-1e-3, 1e-3, 201)
    path = np.tile(q, (201, 1))
    path[:, 5] = q6
    sol = ck.ik(robot, ck.fk(robot, path), swivel)
    assert np.all(sol.ok)
    np.testing.assert_allclose(sol.q[:, 5], np.abs(q6), atol=1e-12)  # branch 0: sin q6 >= 0
    total = np.unwrap(np.asarray(sol.q[:, 4] + sol.q[:, 6]))
    assert np.abs(np.diff(total)).max() < 1e-9
    np.testing.assert_allclose(total, -0.2, atol=1e-11)


def test_elbow_stretch_is_continuous_in_q3():
    """q3 comes from the elbow plane, not from a division by sin q4: no jump as q4 -> 0.

    At a fixed swivel angle, poses approaching the stretched arm (q4 from 1e-3 to exactly 0)
    give joint angles that vary smoothly and reach every pose.
    """
    robot = ck.PAPER_ARM
    q = np.tile(np.array([0.3, 0.8, -0.4, 0.0, 0.5, 0.9, -0.7]), (201, 1))
    q[:, 3] = np.concatenate([np.geomspace(1e-3, 1e-12, 200), [0.0]])
    swivel = float(ck.swivel_of(robot, q[0]))
    T = ck.fk(robot, q)
    sol = ck.ik(robot, T, swivel)
    assert np.all(sol.ok)
    pos, rot = pose_error(robot, sol.q, T)
    assert pos < 1e-12 and rot < 1e-12
    # The solution follows the path step by step (the offset from q is the drift of q's own
    # swivel angle along the path, smooth).
    assert np.abs(np.diff(np.asarray(sol.q) - q, axis=0)).max() < 1e-4
    assert angle_error(sol.q, q).max() < 2e-3
    assert sol.status[-1] & Status.ELBOW_SINGULAR


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_batch_shapes(robot, shape):
    q = random_q(robot, shape, seed=17)
    T = ck.fk(robot, q)
    swivel = ck.swivel_of(robot, q)
    assert swivel.shape == shape and ck.branch_of(robot, q).shape == shape
    sol = ck.ik(robot, T, swivel, ck.branch_of(robot, q))
    assert sol.q.shape == (*shape, 7) and sol.ok.shape == shape and sol.status.shape == shape
    assert angle_error(sol.q, q).max() < 1e-9
    sols = ck.ik_all(robot, T, swivel)
    assert sols.q.shape == (*shape, 8, 7) and sols.status.shape == (*shape, 8)
    # A scalar swivel and branch broadcast over the batch.
    assert ck.ik(robot, T, 0.1, 5).q.shape == (*shape, 7)


def test_float32_round_trip(robot):
    """Round trip in float32 to 1e-4 rad away from singularities; reaches the pose everywhere.

    Within a few degrees of a singularity the float32 pose itself does not determine q to
    1e-4 rad (the exact float64 IK of the same float32 pose is as far off, checked below), so
    there the test asks that the solution reaches the pose instead.
    """
    q = random_q(robot, 10_000, seed=18).astype(np.float32)
    T = ck.fk(robot, q)
    assert T.dtype == jnp.float32
    swivel, branch = ck.swivel_of(robot, q), ck.branch_of(robot, q)
    sol = ck.ik(robot, T, swivel, branch)
    assert sol.q.dtype == jnp.float32 and np.all(sol.ok)
    theta = np.asarray(ck.dh_angles(robot, q.astype(np.float64)))
    r5 = np.asarray(ck.wrist_center(robot.replace(base=np.eye(4)), q[:, :4].astype(np.float64)))
    regular = (np.abs(np.sin(theta[:, [1, 3, 5]])) > 0.05).all(axis=1) & (
        np.hypot(r5[:, 0], r5[:, 1]) > 0.05
    )
    assert regular.mean() > 0.8
    err = angle_error(sol.q, q).max(axis=1)
    assert err[regular].max() < 1e-4
    # Everywhere: FK of the float32 solution matches the pose to float32 precision.
    pos, rot = pose_error(robot, np.asarray(sol.q, np.float64), np.asarray(T, np.float64))
    assert pos < 2e-6 and rot < 2e-6
    # Near singularities 1e-4 is out of reach for any solver: the exact float64 solution of
    # the same float32 poses misses it too.
    exact = ck.ik(robot, np.asarray(T, np.float64), np.asarray(swivel, np.float64), branch).q
    assert angle_error(exact, q).max() > 1e-4


def test_joint_limits_are_checked_in_the_robots_convention():
    robot = ck.IIWA14
    q = np.array([0.1, 0.5, -0.3, -1.0, 0.4, 1.0, np.radians(174.0)])
    T = ck.fk(robot, q)
    sol = ck.ik(robot, T, ck.swivel_of(robot, q), ck.branch_of(robot, q))
    assert sol.ok and angle_error(sol.q, q).max() < 1e-12
    q_max = np.asarray(robot.q_max).copy()
    q_max[6] = np.radians(170.0)
    tight = robot.replace(q_max=q_max)
    sol = ck.ik(tight, T, ck.swivel_of(robot, q), ck.branch_of(robot, q))
    assert not sol.ok and sol.status & Status.OUTSIDE_LIMITS
    np.testing.assert_allclose(
        sol.q, ck.ik(robot, T, ck.swivel_of(robot, q), ck.branch_of(robot, q)).q
    )


def test_q_is_wrapped_about_the_middle_of_the_limits():
    robot = ck.PAPER_ARM.replace(q_min=np.full(7, 0.0), q_max=np.full(7, 2 * np.pi))
    q = random_q(robot, 200, seed=19)
    sol = ck.ik(robot, ck.fk(robot, q), ck.swivel_of(robot, q), ck.branch_of(robot, q))
    assert np.all((sol.q > 0) & (sol.q <= 2 * np.pi))
    assert angle_error(sol.q, q).max() < 1e-9


def test_under_jit_bad_values_go_to_status():
    robot = ck.PAPER_ARM
    T = np.tile(np.eye(4), (4, 1, 1))
    T[:, 2, 3] = 0.6
    T[1, 0, 0] = np.nan
    T[2, :3, :3] *= 1.1  # not orthonormal
    swivel = np.array([0.0, 0.0, 0.0, np.inf])
    sol = jax.jit(lambda T, s: ck.ik(robot, T, s))(T, swivel)
    invalid = (np.asarray(sol.status) & Status.INVALID_INPUT) != 0
    np.testing.assert_array_equal(invalid, [False, True, True, True])
    np.testing.assert_array_equal(sol.ok, [True, False, False, False])
    assert np.all(np.isfinite(sol.q))


def test_random_garbage_never_gives_nan():
    robot = ck.IIWA14
    rng = np.random.default_rng(20)
    T = np.tile(np.eye(4), (5000, 1, 1))
    T[:, :3, :3] = random_rotation(rng, (5000,))
    T[:, :3, 3] = rng.normal(scale=0.8, size=(5000, 3))
    T[:100, :3, 3] = 0.0  # at the base
    T[100:200, :3, 3] = [0, 0, robot.d1]  # at the shoulder
    sols = ck.ik_all(robot, T, rng.uniform(-10, 10, (5000,)))
    assert np.all(np.isfinite(sols.q))
    grad = jax.grad(lambda T: jnp.sum(ck.ik(robot, T, 0.3).q))(jnp.asarray(T[:300]))
    assert np.all(np.isfinite(grad))


def bad_pose_cases():
    T = np.eye(4)
    T[2, 3] = 0.5
    nan = T.copy()
    nan[0, 3] = np.nan
    scaled = T.copy()
    scaled[:3, :3] *= 1.01
    reflected = T.copy()
    reflected[:3, :3] = np.diag([1.0, 1.0, -1.0])
    row = T.copy()
    row[3, 0] = 0.1
    return [
        (np.eye(3), "shape"),
        (np.zeros((2, 4, 3)), "shape"),
        (nan, "finite"),
        (scaled, "rotation"),
        (reflected, "reflection"),
        (row, r"\(0, 0, 0, 1\)"),
    ]


@pytest.mark.parametrize(("T", "message"), bad_pose_cases())
@pytest.mark.parametrize("fn", [ck.ik, ck.ik_all], ids=["ik", "ik_all"])
def test_bad_pose_raises(fn, T, message):
    with pytest.raises(ValueError, match=rf"T.*{message}|{message}.*T"):
        fn(ck.PAPER_ARM, T, 0.0)


def test_bad_swivel_and_branch_raise():
    T = np.asarray(ck.fk(ck.PAPER_ARM, np.full(7, 0.3)))
    with pytest.raises(ValueError, match="swivel"):
        ck.ik(ck.PAPER_ARM, T, np.nan)
    with pytest.raises(ValueError, match="swivel"):
        ck.ik(ck.PAPER_ARM, np.stack([T] * 3), np.zeros(4))
    for branch in (8, -1, 1.5, np.array([0, 9])):
        with pytest.raises(ValueError, match="branch"):
            ck.ik(ck.PAPER_ARM, T, 0.0, branch)
    with pytest.raises(ValueError, match="q"):
        ck.swivel_of(ck.PAPER_ARM, np.zeros(6))
    with pytest.raises(ValueError, match="q"):
        ck.branch_of(ck.PAPER_ARM, np.full(7, np.inf))


def test_vmap_over_robots_and_poses():
    robots = jax.tree.map(lambda x: np.stack([x, x]), ck.PAPER_ARM).replace(
        d3=np.array([0.33, 0.4])
    )
    q = random_q(ck.PAPER_ARM, 2, seed=21)
    Ts = jax.vmap(ck.fk)(robots, jnp.asarray(q))
    sw = jax.vmap(ck.swivel_of)(robots, jnp.asarray(q))
    br = jax.vmap(ck.branch_of)(robots, jnp.asarray(q))
    sol = jax.vmap(ck.ik)(robots, Ts, sw, br)
    assert angle_error(sol.q, q).max() < 1e-9


def test_chunked_batches_equal_the_direct_solve(monkeypatch):
    """Large batches run in chunks (the last one overlapping); values and gradients agree."""
    from cobot_ik.core import _batch

    robot = ck.IIWA14
    q = random_q(robot, 103, seed=22)  # a batch shape no other test compiles
    T = jnp.asarray(ck.fk(robot, q))
    swivel = ck.swivel_of(robot, q)
    branch = ck.branch_of(robot, q)
    direct = ck.ik(robot, T, swivel, branch)
    loss = lambda T, s: jnp.sum(jnp.sin(ck.ik(robot, T, s, branch).q))  # noqa: E731
    grads = jax.grad(loss, argnums=(0, 1))(T, swivel)
    monkeypatch.setattr(_batch, "CHUNK", 16)
    jax.clear_caches()  # so that the jitted solver is traced again, now in chunks
    chunked = ck.ik(robot, T, swivel, branch)
    assert "scan" in str(jax.make_jaxpr(lambda T: ck.ik(robot, T, swivel, branch))(T))
    for a, b in zip(chunked, direct, strict=True):
        np.testing.assert_array_equal(a, b)
    chunked_grads = jax.grad(loss, argnums=(0, 1))(T, swivel)
    for a, b in zip(chunked_grads, grads, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    jax.clear_caches()  # later tests must not reuse the chunk-16 traces


def test_swivel_of_gradient_matches_finite_differences(robot):
    from jax.test_util import check_grads

    for qi in regular_configurations(robot, 2, seed=23):
        check_grads(
            jax.jit(lambda q: ck.swivel_of(robot, q)), (jnp.asarray(qi),), order=1, eps=1e-6
        )


def test_across_the_shoulder_singularity_the_swivel_turns_by_pi():
    """n1 flips as the wrist centre crosses z0: ik at θ on one side continues as θ + π."""
    robot = ck.PAPER_ARM
    eps = np.array([-1e-6, -1e-9, 1e-9, 1e-6])
    T = np.tile(np.eye(4), (4, 1, 1))
    T[:, 0, 3] = eps  # wrist centre at (eps, 0, d1 + 0.4), the flange d7 above it
    T[:, 2, 3] = robot.d1 + 0.4 + robot.d7
    theta = 0.7
    swivel = np.where(eps < 0, theta + np.pi, theta)
    sol = ck.ik(robot, T, swivel)
    assert np.all(sol.ok)
    assert angle_error(sol.q[1:], sol.q[:-1]).max() < 1e-5
    T_axis = T[0].copy()
    T_axis[0, 3] = 0.0
    on_axis = ck.ik(robot, T_axis, theta)
    assert on_axis.status & Status.SHOULDER_SINGULAR
    # Exactly on the axis, n1 is the limit from the +x0 side.
    assert angle_error(on_axis.q, sol.q[-1]).max() < 1e-5
