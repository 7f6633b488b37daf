"""`optimize_swivel` (one branch) and `optimize_profile`: brute force, gradients, objectives."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cobot_ik as ck
from cobot_ik import swivel

from helpers import random_poses, random_q, reference_minimum

ROBOT = ck.IIWA14


# --- optimize_swivel ----------------------------------------------------------------------------


def test_optimize_swivel_reaches_the_refined_grid_minimum():
    T = random_poses(ROBOT, 600, seed=3)
    out = ck.optimize_swivel(ROBOT, T)
    reference, any_feasible = reference_minimum(ROBOT, T, ck.limit_cost, 0)
    ok = np.asarray(out.ok)
    # ok is False only where no swivel angle is feasible, and the answer is then flagged.
    np.testing.assert_array_equal(ok, any_feasible)
    good = np.asarray(out.value)[ok] <= reference[ok] + 1e-6
    assert good.mean() >= 0.995
    # The answer is a real IK solution: FK gives back the pose, inside the limits.
    np.testing.assert_allclose(np.asarray(ck.fk(ROBOT, out.q))[ok], np.asarray(T)[ok], atol=1e-12)
    np.testing.assert_allclose(
        np.asarray(ck.limit_cost(ROBOT, out.q)), np.asarray(out.value), rtol=1e-12
    )


def test_gradient_of_the_optimum_matches_finite_differences():
    pose = jnp.asarray(random_poses(ROBOT, 1, seed=8)[0])

    def scalar(p):
        return jnp.sum(jnp.sin(ck.optimize_swivel(ROBOT, pose.at[:3, 3].add(p)).q))

    g = np.asarray(jax.grad(scalar)(jnp.zeros(3)))
    assert np.all(np.isfinite(g))
    # Central differences, the six moved poses in one batch.
    h = 1e-6
    moved = np.repeat(np.asarray(pose)[None], 6, axis=0)
    moved[:, :3, 3] += np.concatenate([np.eye(3), -np.eye(3)]) * h
    f = np.sum(np.sin(np.asarray(ck.optimize_swivel(ROBOT, moved).q)), axis=-1)
    np.testing.assert_allclose(g, (f[:3] - f[3:]) / (2 * h), rtol=1e-3, atol=1e-3)


def test_obstacle_on_the_elbow_is_avoided():
    T = random_poses(ROBOT, 1, seed=12)[0]
    q0 = ck.ik(ROBOT, T, 0.0).q
    elbow = np.asarray(ck.link_frames(ROBOT, q0))[2, :3, 3]  # O3
    obstacle = ck.objectives.SphereObstacles(centers=elbow[None], radii=np.array([0.05]))
    assert float(ck.objectives.clearance(ROBOT, q0, obstacle.centers, obstacle.radii)[0]) < 0
    # The objective of notebook 02 (its numbers are traced: one compiled program for both).
    objective = ck.objectives.weighted_sum((1.0, ck.limit_cost), (10.0, obstacle))
    jax.clear_caches()  # (counts this test's programs only)
    out = ck.optimize_swivel(ROBOT, T, objective)
    gap = float(ck.objectives.clearance(ROBOT, out.q, obstacle.centers, obstacle.radii)[0])
    assert bool(out.ok) and gap > 0
    np.testing.assert_allclose(np.asarray(ck.fk(ROBOT, out.q)), np.asarray(T), atol=1e-12)
    # The weight written as an int, a NumPy scalar or a 0-d array: the same program, the same
    # answer bit for bit (a Python float is weakly typed under jit and compiled a program of
    # its own, ~25 s here).
    for weight in (10, np.float64(10), np.asarray(10.0), jnp.asarray(10.0)):
        again = ck.optimize_swivel(
            ROBOT, T, ck.objectives.weighted_sum((1, ck.limit_cost), (weight, obstacle))
        )
        for got, want in zip(again, out, strict=True):
            np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
    assert swivel._optimize_jit._cache_size() == 1


def test_weighted_objective_and_float32():
    T = random_poses(ROBOT, 50, seed=13)
    objective = ck.objectives.weighted_sum(
        (1.0, ck.limit_cost), (0.1, ck.objectives.LimitBarrier())
    )
    out = ck.optimize_swivel(ROBOT, T.astype(jnp.float32), objective, branch=4)
    assert out.q.dtype == jnp.float32
    assert np.all(np.isfinite(np.asarray(out.value)))
    iv = ck.feasible_swivel(ROBOT, T, 4)
    np.testing.assert_array_equal(np.asarray(out.ok), ~np.asarray(iv.empty))


def test_bad_arguments_raise():
    T = random_poses(ROBOT, 2, seed=1)
    with pytest.raises(ValueError, match="restarts"):
        ck.optimize_swivel(ROBOT, T, restarts=0)
    with pytest.raises(ValueError, match="branch"):
        ck.optimize_swivel(ROBOT, T, branch=9)
    with pytest.raises(ValueError, match="n must"):
        ck.swivel_grid(ROBOT, T, 0)
    with pytest.raises(ValueError):
        ck.feasible_swivel(ROBOT, np.full((4, 4), np.nan))


# --- profiles ---------------------------------------------------------------------------------


def test_profile_keeps_a_paper_path_inside_the_limits():
    # The paper's curvilinear path on the iiwa 14, shoulder-flipped branch 4: at θ = 0 joint
    # 7 leaves its limits; the optimised profile keeps every joint inside with a margin.
    path = ck.paper.curvilinear(ROBOT).path
    times = jnp.linspace(0.0, float(path.duration), 301)
    fixed = ck.ik(ROBOT, path.pose(times), 0.0, 4)
    assert not np.all(np.asarray(fixed.ok))
    profile = ck.optimize_profile(ROBOT, path, branch=4)
    q = np.asarray(profile.q)
    margin = np.minimum(q - np.asarray(ROBOT.q_min), np.asarray(ROBOT.q_max) - q)
    assert np.all(np.asarray(profile.ok))
    assert margin.min() > np.radians(5)
    assert np.abs(np.asarray(profile.q_dot)).max() < 3.0  # rad/s
    np.testing.assert_allclose(
        np.asarray(ck.fk(ROBOT, profile.q)), np.asarray(path.pose(profile.times)), atol=1e-12
    )
    # q_dot is the derivative of q (central differences of the samples).
    dt = float(profile.times[1] - profile.times[0])
    fd = (q[2:] - q[:-2]) / (2 * dt)
    np.testing.assert_allclose(np.asarray(profile.q_dot)[1:-1], fd, atol=0.02)
    # By default the speed term holds each joint to the robot's qd_max (the iiwa 14's data
    # sheet: 1.3-2.4 rad/s); this path asks more of joints 1, 3 and 7 than that. Without limits
    # (inf, as the paper's arm has) they turn faster past them; the same program runs (traced).
    limits = np.asarray(ROBOT.qd_max)

    def excess(p):
        ratio = np.abs(np.asarray(p.q_dot)) / limits
        return ratio.max(), np.mean(np.sum(np.maximum(ratio - 1, 0) ** 2, -1))

    free = ck.optimize_profile(ROBOT, path, branch=4, max_speed=np.inf)
    assert np.all(np.asarray(free.ok))
    (worst, mean), (worst_free, mean_free) = excess(profile), excess(free)
    assert worst_free > 1.3 and worst < worst_free - 0.2 and mean < 0.5 * mean_free
    # A number or 7 of them override the robot's; one number is the same as 7 equal ones.
    one = ck.optimize_profile(ROBOT, path, branch=4, max_speed=2.5)
    seven = ck.optimize_profile(ROBOT, path, branch=4, max_speed=np.full(7, 2.5))
    np.testing.assert_array_equal(one.q, seven.q)
    assert np.abs(np.asarray(one.q_dot)).max() > limits.max()
    for bad in (0.0, np.nan, -1.0, np.ones(6)):
        with pytest.raises(ValueError, match="max_speed must be a positive number or 7"):
            ck.optimize_profile(ROBOT, path, branch=4, max_speed=bad)


def test_gradients_of_the_optimum_are_finite_at_an_interval_end_home_and_out_of_reach():
    # One batch: a pose whose nearest feasible configuration to a reference is on an end of
    # its feasible interval (the reference: the pose's own joints half a turn round the
    # circle), the home pose (stretched upright, singular) and a pose out of reach.
    q = np.concatenate([random_q(ROBOT, 40, seed=5)[:1], np.zeros((1, 7))])
    T = np.array(ck.fk(ROBOT, q))
    branch = np.asarray(ck.branch_of(ROBOT, q))
    turned = np.asarray(ck.swivel_of(ROBOT, q)) + np.pi * np.array([1, 0])
    reference = np.asarray(ck.ik(ROBOT, T, turned, branch).q)
    far = T[0].copy()
    far[:3, 3] *= 5.0
    T = jnp.asarray(np.concatenate([T, far[None]]))
    branch, reference = np.append(branch, 0), np.concatenate([reference, q[:1]])
    objective = ck.objectives.Nearest(reference)
    out = ck.optimize_swivel(ROBOT, T, objective, branch=branch)
    assert list(np.asarray(out.ok)) == [True, True, False]
    iv = ck.feasible_swivel(ROBOT, T[0], int(branch[0]))
    ends = np.asarray(iv.lo)[np.asarray(iv.valid)], np.asarray(iv.hi)[np.asarray(iv.valid)]
    gap = np.abs((float(out.swivel[0]) - np.concatenate(ends) + np.pi) % (2 * np.pi) - np.pi)
    assert gap.min() < 1e-9  # (the optimum is on an interval end)

    def scalar(p):
        moved = T.at[:, :3, 3].add(p)
        return jnp.sum(jnp.sin(ck.optimize_swivel(ROBOT, moved, objective, branch=branch).q))

    g = np.asarray(jax.grad(scalar)(jnp.zeros((3, 3))))
    assert np.all(np.isfinite(g)) and np.all(g[2] == 0)
