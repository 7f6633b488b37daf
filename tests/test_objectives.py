"""Objectives for the swivel choice: formulas, gradients, singular points, jit/vmap, float32.

References are computed in NumPy (DH products, finite differences, brute force). Every
configuration batch has N rows, and the robots are relabelled to one name (`arm`), so that the
three robots and all tests share the compiled functions (XLA compiles dominate the run time).
"""

import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cobot_ik as ck
from cobot_ik import objectives as ob
from cobot_ik.kinematics import jacobian

from helpers import random_q

N = 8  # configurations per batch


@pytest.fixture
def arm(robot) -> ck.Robot:
    """The `robot` fixture under one static name, so that compiled functions are shared."""
    return robot.replace(name="arm")


# --- NumPy references ----------------------------------------------------------------------


def dh_frames(robot, q) -> np.ndarray:
    """`base · A1 ... Ak` (eq. 1, Table 1), k = 1..7, shape `(..., 7, 4, 4)`, no tool."""
    q = np.asarray(q, dtype=np.float64)
    alpha = np.array([1, 1, -1, 1, -1, 1, 0]) * np.pi / 2
    d = np.array([robot.d1, 0, robot.d3, 0, robot.d5, 0, robot.d7], dtype=float)
    theta = np.asarray(robot.sign) * q + np.asarray(robot.offset)
    T = np.broadcast_to(np.asarray(robot.base, dtype=float), (*q.shape[:-1], 4, 4))
    out = []
    for k in range(7):
        c, s = np.cos(theta[..., k]), np.sin(theta[..., k])
        ca, sa = np.cos(alpha[k]), np.sin(alpha[k])
        zero, one = np.zeros_like(c), np.ones_like(c)
        A = np.stack(
            [
                np.stack([c, -s * ca, s * sa, zero], -1),
                np.stack([s, c * ca, -c * sa, zero], -1),
                np.stack([zero, sa * one, ca * one, d[k] * one], -1),
                np.stack([zero, zero, zero, one], -1),
            ],
            -2,
        )
        T = T @ A
        out.append(T)
    return np.stack(out, -3)


def dh_fk(robot, q) -> np.ndarray:
    return dh_frames(robot, q)[..., 6, :, :] @ np.asarray(robot.tool)


def origins(robot, q):
    """World-frame O2, O3, O5, O7, each `(..., 3)`."""
    frames = dh_frames(robot, q)
    return [frames[..., k, :3, 3] for k in (0, 2, 4, 6)]


def fd_jacobian(robot, q, h=1e-6) -> np.ndarray:
    """Geometric Jacobian of the tool by central differences: ṗ and ω from Ṙ Rᵀ = [ω]×."""
    T = dh_fk(robot, q)
    cols = []
    for k in range(7):
        dq = np.zeros(7)
        dq[k] = h
        Tp, Tm = dh_fk(robot, q + dq), dh_fk(robot, q - dq)
        dp = (Tp[..., :3, 3] - Tm[..., :3, 3]) / (2 * h)
        W = (Tp[..., :3, :3] - Tm[..., :3, :3]) / (2 * h) @ np.swapaxes(T[..., :3, :3], -1, -2)
        w = np.stack([W[..., 2, 1], W[..., 0, 2], W[..., 1, 0]], -1)
        cols.append(np.concatenate([dp, w], -1))
    return np.stack(cols, -1)


def fd_wrist_jacobian(robot, q, h=1e-6) -> np.ndarray:
    """∂O5/∂(q1..q4) by central differences, `(..., 3, 4)`."""
    cols = []
    for k in range(4):
        dq = np.zeros(7)
        dq[k] = h
        cols.append((origins(robot, q + dq)[2] - origins(robot, q - dq)[2]) / (2 * h))
    return np.stack(cols, -1)


def paper_frame_point(robot, p):
    """World point -> the paper's frame 0 (base removed)."""
    base = np.asarray(robot.base)
    return (p - base[:3, 3]) @ base[:3, :3]


# --- configurations and objectives -----------------------------------------------------------


def q_beyond_limits(robot, seed):
    """N configurations from 1.3 times the joint ranges (some outside the limits)."""
    rng = np.random.default_rng(seed)
    mid = 0.5 * (np.asarray(robot.q_min) + np.asarray(robot.q_max))
    half = 0.5 * (np.asarray(robot.q_max) - np.asarray(robot.q_min))
    return mid + 1.3 * half * rng.uniform(-1, 1, (N, 7))


def q_of_theta(robot, theta):
    """Robot joint angles for the paper's DH angles `theta` (sign = ±1 is its own inverse)."""
    return np.asarray(robot.sign) * (np.asarray(theta) - np.asarray(robot.offset))


def singular_q(robot):
    """N configurations at the singularities, and beyond the joint limits."""
    theta = np.random.default_rng(3).uniform(-np.pi, np.pi, (N, 7))
    theta[0, 3] = 0.0  # elbow stretched
    theta[1, 3] = np.pi  # elbow folded
    theta[2, 5] = 0.0  # wrist
    theta[3, 1] = 0.0  # q2 = 0
    theta[4, [1, 3]] = 0.0  # wrist centre on the z0 axis
    theta[5] = 0.0  # all at once
    q = q_of_theta(robot, theta)
    q[6] = np.asarray(robot.q_max) + 0.7
    q[7] = np.asarray(robot.q_min) - 0.7
    return q


def obstacles_near(robot, link_radius=0.05, safety=0.3) -> ob.SphereObstacles:
    """Four spheres around the workspace of `robot`, close enough that the cost is active."""
    reach = float(robot.d3 + robot.d5)
    base = np.asarray(robot.base)
    local = np.array([[0.4, 0.0, 0.3], [-0.2, 0.5, 0.6], [0.1, -0.3, -0.2], [0.0, 0.0, 1.3]])
    centers = (local * reach) @ base[:3, :3].T + base[:3, 3]
    return ob.SphereObstacles(
        centers, np.array([0.1, 0.05, 0.0, 0.2]) * reach, link_radius=link_radius, safety=safety
    )


# Every objective, as a factory of the robot (the obstacles depend on the arm's size).
OBJECTIVES = {
    "limit_cost": lambda robot: ob.limit_cost,
    "limit_barrier": lambda robot: ob.LimitBarrier(margin=0.5),
    "wrist_manipulability": lambda robot: ob.wrist_manipulability_cost,
    "manipulability": lambda robot: ob.manipulability_cost,
    "shoulder_singularity": lambda robot: ob.shoulder_singularity_cost,
    "elbow_singularity": lambda robot: ob.elbow_singularity_cost,
    "wrist_singularity": lambda robot: ob.wrist_singularity_cost,
    "elbow_preference": lambda robot: ob.ElbowPreference(direction=(0.3, -0.2, 1.0)),
    "elbow_height": lambda robot: ob.ElbowHeight(height=0.5),
    "obstacles": obstacles_near,
    "weighted_sum": lambda robot: ob.weighted_sum(
        (0.5, ob.limit_cost),
        (2.0, ob.ElbowHeight(0.4)),
        (-1.0, functools.partial(ob.elbow_singularity_cost, eps=0.2)),
    ),
}


def total(objective, robot):
    return lambda q: jnp.sum(objective(robot, q))


# --- formulas ------------------------------------------------------------------------------


def test_limit_cost_is_the_liegeois_formula(arm):
    q = q_beyond_limits(arm, seed=1)
    lo, hi = np.asarray(arm.q_min), np.asarray(arm.q_max)
    want = np.sum(((q - (lo + hi) / 2) / ((hi - lo) / 2)) ** 2, axis=-1)
    np.testing.assert_allclose(ob.limit_cost(arm, q), want, rtol=1e-13)


def test_a_locked_joint_gives_finite_limit_costs():
    lo = np.asarray(ck.IIWA14.q_min).copy()
    lo[2] = ck.IIWA14.q_max[2]  # q_min = q_max: joint 3 locked
    robot = ck.IIWA14.replace(q_min=lo, name="arm")
    q = jnp.asarray(q_beyond_limits(robot, seed=2))
    for objective in (ob.limit_cost, ob.LimitBarrier(margin=0.5)):
        assert np.all(np.isfinite(objective(robot, q)))
        assert np.all(np.isfinite(jax.grad(total(objective, robot))(q)))


def barrier_formula(x, margin, delta):
    """The docstring of `LimitBarrier`, in NumPy."""
    h = np.maximum(np.abs(x) - (1 - margin), 0) / margin
    phi = lambda h: -np.log(1 - h / (1 + delta)) - h / (1 + delta)  # noqa: E731
    phi1 = np.log((1 + delta) / delta) - 1 / (1 + delta)
    d1, d2 = 1 / (delta * (1 + delta)), 1 / delta**2
    beyond = phi1 + d1 * (h - 1) + 0.5 * d2 * (h - 1) ** 2
    return np.sum(np.where(h <= 1, phi(np.minimum(h, 1)), beyond), axis=-1)


def test_limit_barrier_formula_zero_band_and_finite_beyond():
    robot = ck.IIWA14.replace(name="arm")
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    rng = np.random.default_rng(2)
    for margin, delta in ((0.2, 0.05), (0.5, 0.01)):
        barrier = ob.LimitBarrier(margin=margin, delta=delta)
        x = rng.uniform(-1.5, 1.5, (N, 7))
        np.testing.assert_allclose(
            barrier(robot, mid + half * x), barrier_formula(x, margin, delta), rtol=1e-12
        )
    barrier = ob.LimitBarrier(margin=0.2)
    # Zero (with zero gradient) while every joint is `margin` away from its limits.
    inside = jnp.asarray(mid + half * rng.uniform(-0.79, 0.79, (N, 7)))
    assert np.all(np.asarray(barrier(robot, inside)) == 0)
    assert np.all(np.asarray(jax.grad(total(barrier, robot))(inside)) == 0)
    # Increasing towards and beyond a limit (joint 2), finite far outside.
    s = np.linspace(0.8, 3.0, 300)
    q = np.tile(mid, (300, 1))
    q[:, 1] = mid[1] + half[1] * s
    cost = np.asarray(barrier(robot, q))
    assert np.all(np.diff(cost) > 0) and np.all(np.isfinite(cost))
    assert cost[-1] > 1e3 * cost[np.searchsorted(s, 0.9)]


def test_limit_barrier_is_c1_at_the_band_edge_and_at_the_limit():
    robot = ck.IIWA14.replace(name="arm")
    barrier = ob.LimitBarrier(margin=0.25)
    half = float(robot.q_max[0])
    q = np.zeros((N, 7))  # rows: just below / above the band edge (x = 0.75), the limit, ±
    q[:, 0] = half * np.array([0.75, 1.0, -0.75, -1.0, 0.75, 1.0, -0.75, -1.0])
    q[:, 0] += half * np.array([-1, -1, 1, 1, 1, 1, -1, -1]) * 1e-9
    g = np.asarray(jax.grad(total(barrier, robot))(jnp.asarray(q)))[:, 0]
    assert abs(g[1]) > 10  # steep at the limit; no jump in the slope at either point
    np.testing.assert_allclose(g[:4], g[4:], rtol=1e-6, atol=1e-6)


def test_manipulability_costs_are_minus_sqrt_det(arm):
    q = random_q(arm, N, seed=4)
    J5 = fd_wrist_jacobian(arm, q)
    want = -np.sqrt(np.linalg.det(J5 @ np.swapaxes(J5, -1, -2)))
    np.testing.assert_allclose(ob.wrist_manipulability_cost(arm, q), want, rtol=1e-7)
    J = fd_jacobian(arm, q)
    want = -np.sqrt(np.linalg.det(J @ np.swapaxes(J, -1, -2)))
    np.testing.assert_allclose(ob.manipulability_cost(arm, q), want, rtol=1e-7)
    theta = np.asarray(ck.dh_angles(arm, q))
    theta[:, 3] = 0.0  # elbow stretched: both Jacobians lose rank
    stretched = q_of_theta(arm, theta)
    np.testing.assert_allclose(ob.wrist_manipulability_cost(arm, stretched), 0, atol=1e-7)
    np.testing.assert_allclose(ob.manipulability_cost(arm, stretched), 0, atol=1e-7)


def test_singularity_measures_and_costs(arm):
    q = random_q(arm, N, seed=5)
    reach = float(arm.d3 + arm.d5)
    r5 = paper_frame_point(arm, origins(arm, q)[2])
    theta = np.asarray(arm.sign) * q + np.asarray(arm.offset)
    s = [np.hypot(r5[:, 0], r5[:, 1]) / reach, np.sin(theta[:, 3]), np.sin(theta[:, 5])]
    np.testing.assert_allclose(
        ob.singularity_distances(arm, q), np.abs(np.stack(s, -1)), atol=1e-14
    )
    costs = (ob.shoulder_singularity_cost, ob.elbow_singularity_cost, ob.wrist_singularity_cost)
    for fn, si in zip(costs, s, strict=True):
        for eps in (0.1, 0.03):
            want = np.log((1 + eps**2) / (si**2 + eps**2))
            np.testing.assert_allclose(fn(arm, q, eps=eps), want, rtol=1e-12, atol=1e-14)
        assert np.all(np.asarray(fn(arm, q)) >= 0)


def test_singular_configurations_are_singular(arm):
    q = singular_q(arm)
    dist = np.asarray(ob.singularity_distances(arm, q))
    assert dist[0, 1] < 1e-12 and dist[1, 1] < 1e-12 and dist[2, 2] < 1e-12
    assert dist[4, 0] < 1e-12 and dist[5, 0] < 1e-12  # wrist centre on the z0 axis
    top = np.log((1 + 0.01) / 0.01)
    np.testing.assert_allclose(ob.elbow_singularity_cost(arm, q)[:2], top, rtol=1e-12)
    np.testing.assert_allclose(ob.shoulder_singularity_cost(arm, q)[4:6], top, rtol=1e-12)


def elbow_vector(robot, q):
    o2, o3, o5, _ = origins(robot, q)
    u, w = o3 - o2, o5 - o2
    return u - (np.sum(u * w, -1) / np.sum(w * w, -1))[..., None] * w


def test_elbow_preference_is_one_minus_cos(arm):
    q = random_q(arm, N, seed=6)
    direction = np.array([0.2, -1.0, 0.5])
    e = elbow_vector(arm, q)
    cos = e @ direction / (np.linalg.norm(e, axis=-1) * np.linalg.norm(direction))
    np.testing.assert_allclose(ob.ElbowPreference(direction)(arm, q), 1 - cos, atol=1e-9)
    # towards the elbow: 0; away from it: 2; elbow on the shoulder-wrist line: 1.
    toward = ob.ElbowPreference(10 * e[0])
    away = ob.ElbowPreference(-e[0])
    np.testing.assert_allclose(toward(arm, q)[0], 0, atol=1e-9)
    np.testing.assert_allclose(away(arm, q)[0], 2, atol=1e-9)
    theta = np.asarray(ck.dh_angles(arm, q))
    theta[:, 3] = 0.0
    np.testing.assert_allclose(
        ob.ElbowPreference(direction)(arm, q_of_theta(arm, theta)), 1, atol=1e-6
    )


def test_elbow_height(arm):
    q = random_q(arm, N, seed=7)
    z3 = origins(arm, q)[1][:, 2]
    np.testing.assert_allclose(ob.ElbowHeight(0.3)(arm, q), (z3 - 0.3) ** 2, rtol=1e-12)


def brute_clearance(robot, q, centers, radii, link_radius, n=2000):
    """Min over 2,000 points along each link segment (NumPy), and the sampling error bound."""
    o = origins(robot, q)
    t = np.linspace(0, 1, n)[:, None]
    best, spacing = np.inf, 0.0
    for a, b in itertools.pairwise(o):
        pts = a + t * (b - a)  # (n, 3)
        d = np.linalg.norm(pts[:, None, :] - centers[None], axis=-1).min(axis=0)
        best = np.minimum(best, d)
        spacing = max(spacing, np.linalg.norm(b - a) / (n - 1))
    return best - radii - link_radius, spacing / 2


def test_clearance_against_brute_force(arm):
    rng = np.random.default_rng(8)
    q = random_q(arm, N, seed=8)
    # spheres close to the links of the first configuration, and the usual four
    pts = np.stack(origins(arm, q[0]))  # O2, O3, O5, O7
    centers = np.concatenate([pts + rng.normal(scale=0.1, size=(4, 3)), rng.normal(size=(4, 3))])
    centers[0] = pts[1] + 0.01  # overlapping the elbow
    radii = rng.uniform(0, 0.1, 8)
    got = np.asarray(ob.clearance(arm, q, centers, radii, 0.04))
    assert got.shape == (N, 8)
    for i in range(N):
        want, tol = brute_clearance(arm, q[i], centers, radii, 0.04)
        np.testing.assert_allclose(got[i], want, atol=tol + 1e-12)
        assert np.all(got[i] <= want + 1e-12)  # the exact minimum is below every sample
    assert np.any(got < 0) and np.any(got > 0)


def test_obstacle_cost_formula(arm):
    q = random_q(arm, N, seed=9)
    obs = obstacles_near(arm, link_radius=0.02, safety=0.15)
    c = np.asarray(ob.clearance(arm, q, obs.centers, obs.radii, 0.02))
    want = np.sum((np.maximum(0.15 - c, 0) / 0.15) ** 2, axis=-1)
    np.testing.assert_allclose(obs(arm, q), want, rtol=1e-12, atol=1e-15)
    assert np.any(want > 0) and np.any(c > 0.15)
    far = ob.SphereObstacles(obs.centers + 50.0, obs.radii)
    assert np.all(np.asarray(far(arm, q)) == 0)


def test_clearance_exactly_zero_has_finite_gradients(arm):
    q = random_q(arm, N, seed=10)
    o2, o3, o5, o7 = (p[0] for p in origins(arm, q))
    # Sphere centres of radius 0 on the shoulder, the elbow, mid-forearm and the flange of
    # configuration 0, capsules of radius 0: clearance exactly 0 there (segment ends, inside).
    centers = np.stack([o2, o3, 0.5 * (o3 + o5), o7])
    radii = np.zeros(4)
    np.testing.assert_allclose(ob.clearance(arm, q, centers, radii, 0.0)[0], 0, atol=1e-12)
    touching = ob.SphereObstacles(centers, radii, link_radius=0.0, safety=0.3)
    np.testing.assert_allclose(touching(arm, q)[0], 4.0, atol=1e-9)  # contact: 1 per sphere
    inside = ob.SphereObstacles(centers, radii + 0.1, link_radius=0.05, safety=0.3)
    for obs in (touching, inside):  # (safety 0.3: the cost's gradient is the clearance's)
        assert np.all(np.isfinite(obs(arm, q)))
        assert np.all(np.isfinite(jax.grad(total(obs, arm))(jnp.asarray(q))))


def test_weighted_sum_is_the_weighted_sum(arm):
    q = random_q(arm, N, seed=11)
    terms = [(0.5, ob.limit_cost), (-2.0, ob.ElbowPreference()), (3.0, obstacles_near(arm))]
    ws = ob.weighted_sum(*terms)
    want = sum(w * np.asarray(f(arm, q)) for w, f in terms)
    np.testing.assert_allclose(ws(arm, q), want, rtol=1e-12)
    nested = ob.weighted_sum((2.0, ws), (1.0, ob.wrist_singularity_cost))
    np.testing.assert_allclose(
        nested(arm, q), 2 * want + np.asarray(ob.wrist_singularity_cost(arm, q)), rtol=1e-12
    )
    assert ob.weighted_sum()(arm, q).shape == (N,)


def test_joint_terms_of_the_separable_objectives_sum_to_them(arm):
    q = random_q(arm, N, seed=13)
    joints = [jnp.asarray(q[:, j]) for j in range(7)]
    reference = random_q(arm, N, seed=14)
    separable = [
        ob.limit_cost,
        ob.LimitBarrier(margin=0.4),
        ob.Nearest(reference, np.full(7, 0.5)),
        ob.weighted_sum((0.5, ob.limit_cost), (2.0, ob.Nearest(reference))),
    ]
    for objective in separable:
        terms = ob.joint_terms(objective, arm, joints)
        assert len(terms) == 7 and all(t.shape == (N,) for t in terms)
        np.testing.assert_allclose(sum(terms), objective(arm, q), rtol=1e-12)
        np.testing.assert_allclose(
            ob.of_joints(objective, arm, joints), objective(arm, q), rtol=1e-12
        )
    # Each term depends on its own joint only.
    moved = [x + 0.1 * (j == 2) for j, x in enumerate(joints)]
    for objective in separable:
        before, after = (
            ob.joint_terms(objective, arm, joints),
            ob.joint_terms(objective, arm, moved),
        )
        for j in (0, 1, 3, 4, 5, 6):
            np.testing.assert_array_equal(before[j], after[j])
    # Not separable: the manipulability, and a sum with a term that is not.
    mixed = ob.weighted_sum((1.0, ob.limit_cost), (1.0, ob.wrist_manipulability_cost))
    for objective in (
        ob.wrist_manipulability_cost,
        mixed,
        lambda robot, q: ob.limit_cost(robot, q),
    ):
        assert ob.joint_terms(objective, arm, joints) is None
        np.testing.assert_allclose(
            ob.of_joints(objective, arm, joints), objective(arm, q), rtol=1e-12
        )


def test_weighted_sum_is_a_pytree_of_numbers():
    robot = ck.IIWA14.replace(name="arm")
    q = jnp.asarray(random_q(robot, N, seed=12))
    ws = ob.weighted_sum((0.5, ob.limit_cost), (1.0, ob.LimitBarrier()), (2.0, ob.ElbowHeight(0.3)))
    leaves = jax.tree.leaves(ws)
    assert not any(callable(x) for x in leaves)
    assert len(leaves) == 3 + 2 + 1  # the weights, margin and delta, height
    traces = []

    @jax.jit
    def f(objective, robot, q):
        traces.append(1)
        return objective(robot, q)

    np.testing.assert_allclose(f(ws, robot, q), ws(robot, q), rtol=1e-12)
    moved = ob.weighted_sum(
        (1.5, ob.limit_cost),
        (1.0, ob.LimitBarrier(margin=0.3)),
        (2.0, ob.ElbowHeight(0.1)),
    )
    np.testing.assert_allclose(f(moved, robot, q), moved(robot, q), rtol=1e-12)
    assert len(traces) == 1  # new numbers, same structure: no retrace
    # it maps and differentiates like any pytree
    doubled = jax.tree.map(lambda x: 2 * x, ws)
    np.testing.assert_allclose(doubled.weights, (1.0, 2.0, 4.0))
    grad_w = jax.grad(lambda w: w(robot, q).sum())(ws)
    np.testing.assert_allclose(grad_w.weights[0], ob.limit_cost(robot, q).sum(), rtol=1e-12)


@pytest.mark.parametrize(
    "make",
    [
        lambda: ob.LimitBarrier(margin=0.0),
        lambda: ob.LimitBarrier(margin=0.1, delta=-1.0),
        lambda: ob.SphereObstacles(np.zeros((2, 3)), np.zeros(3)),
        lambda: ob.SphereObstacles(np.zeros((2, 2)), np.zeros(2)),
        lambda: ob.SphereObstacles(np.zeros((2, 3)), np.zeros(2), safety=0.0),
        lambda: ob.SphereObstacles(np.zeros((1, 3)), -np.ones(1)),
        lambda: ob.ElbowPreference(direction=(1.0, 0.0)),
        lambda: ob.weighted_sum((1.0,)),
        lambda: ob.weighted_sum((1.0, 2.0)),
        lambda: ob.elbow_singularity_cost(ck.PAPER_ARM, np.zeros(7), eps=0.0),
        lambda: ob.limit_cost(ck.PAPER_ARM, np.zeros(6)),
        lambda: ob.clearance(ck.PAPER_ARM, np.zeros(7), np.zeros((2, 3)), np.zeros(1)),
    ],
)
def test_bad_arguments_raise(make):
    with pytest.raises(ValueError):
        make()


# --- gradients, singular points, transformations -------------------------------------------


@pytest.mark.parametrize("name", list(OBJECTIVES))
def test_gradient_matches_central_differences(arm, name):
    objective = OBJECTIVES[name](arm)
    q = jnp.asarray(q_beyond_limits(arm, seed=13))
    direction = np.random.default_rng(14).normal(size=q.shape)
    grad = np.asarray(jax.grad(total(objective, arm))(q))
    h = 1e-6
    fd = (
        np.asarray(objective(arm, q + h * direction))
        - np.asarray(objective(arm, q - h * direction))
    ) / (2 * h)
    np.testing.assert_allclose(np.sum(grad * direction, -1), fd, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("name", list(OBJECTIVES))
def test_finite_at_singularities_and_beyond_limits(arm, name):
    objective = OBJECTIVES[name](arm)
    q = jnp.asarray(singular_q(arm))
    assert np.all(np.isfinite(objective(arm, q)))
    assert np.all(np.isfinite(jax.grad(total(objective, arm))(q)))


def test_measures_have_finite_gradients_at_singularities(arm):
    # (the gradient of the sum is NaN or inf if any partial derivative is)
    q = jnp.asarray(singular_q(arm))
    grad = jax.grad(lambda x: jnp.sum(ob.singularity_distances(arm, x)))(q)
    assert np.all(np.isfinite(grad))


@pytest.mark.parametrize("name", list(OBJECTIVES))
def test_jit_vmap_batch_shapes_and_float32(name):
    robot = ck.IIWA14.replace(name="arm")
    objective = OBJECTIVES[name](robot)
    q = q_beyond_limits(robot, seed=13)  # as in the gradient test: compiled already
    want = np.asarray(objective(robot, q))
    assert want.shape == (N,) and want.dtype == np.float64
    want_grad = np.asarray(jax.grad(total(objective, robot))(jnp.asarray(q)))
    # the robot and the objective as pytree arguments of a jitted function, 2 batch axes
    jitted = jax.jit(lambda o, r, x: o(r, x))
    got = jitted(ob.weighted_sum((1.0, objective)), robot, q.reshape(2, N // 2, 7))
    np.testing.assert_allclose(got, want.reshape(2, N // 2), rtol=1e-12, atol=1e-15)
    # float32, one configuration at a time (shape () out) under vmap, with its gradient,
    # jitted: float32 out, close to float64, finite also at the singularities (last rows)
    q32 = np.concatenate([q[: N // 2], singular_q(robot)[N // 2 :]]).astype(np.float32)
    value_and_grad = jax.value_and_grad(lambda r, x: objective(r, x), argnums=1)
    value, grad = jax.jit(jax.vmap(value_and_grad, (None, 0)))(robot, jnp.asarray(q32))
    assert value.dtype == grad.dtype == jnp.float32
    assert np.all(np.isfinite(value)) and np.all(np.isfinite(grad))
    ref = np.asarray(objective(robot, q32.astype(np.float64)))
    np.testing.assert_allclose(value, ref, rtol=2e-3, atol=2e-4 * (1 + np.abs(ref).max()))
    scale = 1 + np.abs(want_grad).max()
    np.testing.assert_allclose(grad[: N // 2], want_grad[: N // 2], atol=1e-2 * scale)


def test_vmap_over_a_batch_of_robots():
    robots = [ck.PAPER_ARM, ck.PAPER_ARM.replace(d3=0.4, q_min=np.full(7, -2.0))]
    stacked = jax.tree.map(lambda *xs: np.stack(xs), *robots)
    q = random_q(robots[1], 2, seed=16)
    for objective in (ob.limit_cost, ob.ElbowHeight(0.2)):
        got = jax.vmap(lambda r, x, f=objective: f(r, x))(stacked, jnp.asarray(q))
        want = [float(objective(r, x)) for r, x in zip(robots, q, strict=True)]
        np.testing.assert_allclose(got, want, rtol=1e-12)


# --- the geometric Jacobian -----------------------------------------------------------------


def test_jacobian_matches_finite_differences_of_fk(arm):
    q = random_q(arm, N, seed=17)
    J = np.asarray(jacobian(arm, q))
    assert J.shape == (N, 6, 7)
    np.testing.assert_allclose(J, fd_jacobian(arm, q), atol=1e-8)


def test_jacobian_float32():
    robot = ck.IIWA14.replace(name="arm")
    q = random_q(robot, N, seed=18)
    J = np.asarray(jacobian(robot, q))
    J32 = jacobian(robot, q.astype(np.float32))
    assert J32.dtype == jnp.float32
    np.testing.assert_allclose(J32, J, atol=3e-6)
    with pytest.raises(ValueError, match="q"):
        jacobian(robot, np.zeros(6))
