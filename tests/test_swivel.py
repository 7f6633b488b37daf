"""Swivel-angle choice: exact feasible intervals, optimisation, the full solve, profiles."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cobot_ik as ck

from helpers import make_random_robot, random_q

ROBOT = ck.IIWA14


def _poses(n, seed):
    return ck.fk(ROBOT, random_q(ROBOT, n, seed=seed))


def _reference_minimum(robot, T, objective, branch, n=3600, iterations=60):
    """Brute force: the best feasible point of an n-point grid, refined by golden section on
    the two neighbouring grid cells (infeasible points count as +inf)."""
    grid = ck.swivel_grid(robot, T, n, objective, branch=branch)
    values = np.where(np.asarray(grid.ok), np.asarray(grid.value), np.inf)
    k = np.argmin(values, axis=-1)
    best = np.take_along_axis(values, k[..., None], -1)[..., 0]
    ring = np.asarray(grid.swivel)

    def f(theta):
        sol = ck.ik(robot, T, jnp.asarray(theta), branch)
        return np.where(np.asarray(sol.ok), np.asarray(objective(robot, sol.q)), np.inf)

    step = 2 * np.pi / n
    a, b = ring[k] - step, ring[k] + step
    ratio = (np.sqrt(5) - 1) / 2
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iterations):
        left = fc < fd
        a, b = np.where(left, a, c), np.where(left, d, b)
        c, d = b - ratio * (b - a), a + ratio * (b - a)
        fc, fd = f(c), f(d)
    return np.minimum(best, np.minimum(fc, fd)), np.asarray(grid.ok).any(-1)


# --- feasible_swivel --------------------------------------------------------------------------


def _sampled_agreement(robot, T, samples):
    """(mismatches, samples checked) of `feasible_swivel` against an IK on `samples` angles,
    for every branch, skipping the samples within 1e-9 rad of an interval end."""
    theta = -np.pi + 2 * np.pi * (np.arange(samples) + 0.5) / samples
    mismatches = 0
    for branch in range(8):
        iv = ck.feasible_swivel(robot, T, branch)
        ok = np.asarray(ck.ik(robot, T[:, None], theta[None, :], branch).ok)
        inside = np.asarray(
            jax.vmap(lambda iv: iv.contains(theta))(iv)  # (poses, samples)
        )
        lo, hi, valid = (np.asarray(x)[:, None, :] for x in (iv.lo, iv.hi, iv.valid))
        d = lambda end: np.abs((theta[None, :, None] - end + np.pi) % (2 * np.pi) - np.pi)  # noqa: E731
        near_end = np.any(valid & ((d(lo) < 1e-9) | (d(hi) < 1e-9)), axis=-1)
        mismatches += int(np.sum((ok != inside) & ~near_end))
    return mismatches


@pytest.mark.parametrize(
    "robot", [ROBOT, ck.PAPER_ARM, make_random_robot()], ids=["iiwa14", "paper", "random"]
)
def test_feasible_intervals_agree_with_dense_sampling(robot):
    # 12 poses x 8 branches x 100,000 angles here; benchmarks/swivel.py runs 1,000 poses.
    q = random_q(robot, 12, seed=2)
    T = ck.fk(robot, q)
    assert _sampled_agreement(robot, T, 100_000) == 0


def test_feasible_interval_ends_are_exact():
    T = _poses(300, seed=4)
    checked = 0
    for branch in range(8):
        iv = ck.feasible_swivel(ROBOT, T, branch)
        valid = np.asarray(iv.valid) & ~np.asarray(iv.whole)[:, None]
        for end, inward in ((iv.lo, 1), (iv.hi, -1)):
            end = np.asarray(end)
            ok_in = np.asarray(ck.ik(ROBOT, T[:, None], end + inward * 1e-9, branch).ok)
            ok_out = np.asarray(ck.ik(ROBOT, T[:, None], end - inward * 1e-9, branch).ok)
            assert np.all(ok_in[valid]) and not np.any(ok_out[valid])
            # The end is a root: some joint sits on its limit there.
            q = np.asarray(ck.ik(ROBOT, T[:, None], end, branch).q)
            gap = np.minimum(
                np.abs(q - np.asarray(ROBOT.q_min)), np.abs(q - np.asarray(ROBOT.q_max))
            )
            assert np.all(gap.min(-1)[valid] < 1e-9)
            checked += valid.sum()
    assert checked > 1000


def test_feasible_set_of_unreachable_poses_is_empty():
    T = np.array(_poses(20, seed=5))
    T[:, :3, 3] *= 5.0  # far out of reach
    iv = ck.feasible_swivel(ROBOT, T)
    assert np.all(np.asarray(iv.empty))
    assert np.all(np.asarray(iv.measure) == 0)


def test_robot_without_limits_is_feasible_on_the_whole_circle():
    robot = ck.PAPER_ARM.replace(q_min=np.full(7, -np.pi), q_max=np.full(7, np.pi))
    iv = ck.feasible_swivel(robot, ck.fk(robot, random_q(robot, 50, seed=6)))
    assert np.all(np.asarray(iv.whole))
    np.testing.assert_allclose(np.asarray(iv.measure), 2 * np.pi)


# --- optimize_swivel ----------------------------------------------------------------------------


def test_optimize_swivel_reaches_the_refined_grid_minimum():
    T = _poses(600, seed=3)
    out = ck.optimize_swivel(ROBOT, T)
    reference, any_feasible = _reference_minimum(ROBOT, T, ck.limit_cost, 0)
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
    pose = jnp.asarray(_poses(1, seed=8)[0])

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
    T = _poses(1, seed=12)[0]
    q0 = ck.ik(ROBOT, T, 0.0).q
    elbow = np.asarray(ck.link_frames(ROBOT, q0))[2, :3, 3]  # O3
    obstacle = ck.objectives.SphereObstacles(centers=elbow[None], radii=np.array([0.05]))
    assert float(ck.objectives.clearance(ROBOT, q0, obstacle.centers, obstacle.radii)[0]) < 0
    out = ck.optimize_swivel(ROBOT, T, obstacle)
    gap = float(ck.objectives.clearance(ROBOT, out.q, obstacle.centers, obstacle.radii)[0])
    assert bool(out.ok) and gap > 0
    np.testing.assert_allclose(np.asarray(ck.fk(ROBOT, out.q)), np.asarray(T), atol=1e-12)


def test_weighted_objective_and_float32():
    T = _poses(50, seed=13)
    objective = ck.objectives.weighted_sum(
        (1.0, ck.limit_cost), (0.1, ck.objectives.LimitBarrier())
    )
    out = ck.optimize_swivel(ROBOT, T.astype(jnp.float32), objective, branch=4)
    assert out.q.dtype == jnp.float32
    assert np.all(np.isfinite(np.asarray(out.value)))
    iv = ck.feasible_swivel(ROBOT, T, 4)
    np.testing.assert_array_equal(np.asarray(out.ok), ~np.asarray(iv.empty))


def test_bad_arguments_raise():
    T = _poses(2, seed=1)
    with pytest.raises(ValueError, match="restarts"):
        ck.optimize_swivel(ROBOT, T, restarts=0)
    with pytest.raises(ValueError, match="branch"):
        ck.optimize_swivel(ROBOT, T, branch=9)
    with pytest.raises(ValueError, match="n must"):
        ck.swivel_grid(ROBOT, T, 0)
    with pytest.raises(ValueError):
        ck.feasible_swivel(ROBOT, np.full((4, 4), np.nan))


# --- solve ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def solved():
    """`solve` on 4,000 configurations drawn inside the limits and 3 poses out of reach, in one
    call (benchmarks/swivel.py runs the 20,000 of the acceptance)."""
    T = np.array(ck.fk(ROBOT, random_q(ROBOT, 4_003, seed=14)))
    T[-3:, :3, 3] *= 5.0
    return T, ck.solve(ROBOT, T)


def test_solve_reaches_every_configuration_drawn_inside_the_limits(solved):
    T, sol = solved
    T, qs, ok = T[:-3], np.asarray(sol.q)[:-3], np.asarray(sol.ok)[:-3]
    assert np.all(ok)
    assert np.all((qs >= np.asarray(ROBOT.q_min)) & (qs <= np.asarray(ROBOT.q_max)))
    reached = np.asarray(ck.fk(ROBOT, qs))
    assert np.abs(reached[..., :3, 3] - T[..., :3, 3]).max() < 1e-9
    rotation = ck.rotation_error(reached[..., :3, :3], T[..., :3, :3])
    assert np.asarray(rotation).max() < 1e-9


def test_solve_finds_the_global_minimum_over_branches(solved):
    T, sol = solved
    T, value = T[:200], np.asarray(sol.value)[:200]
    per_branch = [_reference_minimum(ROBOT, T, ck.limit_cost, b)[0] for b in range(8)]
    reference = np.min(per_branch, axis=0)
    assert np.mean(value <= reference + 1e-9) >= 0.995
    np.testing.assert_array_equal(np.asarray(ck.branch_of(ROBOT, sol.q)), np.asarray(sol.branch))


def _limit_cost_stacked(robot, q):
    """`limit_cost` hidden behind a plain function: not separable for the search."""
    return ck.limit_cost(robot, q)


def test_separable_and_stacked_objectives_give_the_same_optimum(solved):
    # The search costs a separable objective per joint with partial sums over the branches,
    # any other on the stacked configurations: both must find the same optimum.
    T, sol = solved
    other = ck.solve(ROBOT, T[:200], _limit_cost_stacked)
    assert np.all(np.asarray(other.ok))
    np.testing.assert_allclose(np.asarray(other.value), np.asarray(sol.value)[:200], atol=1e-9)


def test_solve_reports_no_feasible_solution(solved):
    _, sol = solved
    assert not np.any(np.asarray(sol.ok)[-3:])
    assert np.all(np.asarray(sol.status)[-3:] & int(ck.Status.NO_FEASIBLE_SOLUTION))
    assert np.all(np.isfinite(np.asarray(sol.q)))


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


# --- solve: nearest, any, gradients -------------------------------------------------------------


def test_nearest_to_an_in_limit_configuration_is_itself():
    q = random_q(ROBOT, 300, seed=21)
    T = ck.fk(ROBOT, q)
    sol = ck.solve(ROBOT, T, ck.objectives.Nearest(q))
    assert np.all(np.asarray(sol.ok))
    np.testing.assert_allclose(np.asarray(sol.q), q, atol=1e-7)
    assert np.asarray(sol.value).max() < 1e-12


def test_nearest_finds_the_global_minimum_over_branches():
    q = random_q(ROBOT, 150, seed=22)
    T = ck.fk(ROBOT, q)
    reference = q + np.random.default_rng(0).normal(0.0, 0.3, q.shape)
    weights = np.random.default_rng(1).uniform(0.5, 2.0, q.shape)
    objective = ck.objectives.Nearest(reference, weights)
    sol = ck.solve(ROBOT, T, objective)
    brute = np.min([_reference_minimum(ROBOT, T, objective, b)[0] for b in range(8)], axis=0)
    assert np.mean(np.asarray(sol.value) <= brute + 1e-9) >= 0.99
    np.testing.assert_allclose(
        np.asarray(sol.value),
        np.sum(weights * (np.asarray(sol.q) - reference) ** 2, axis=-1),
        rtol=1e-12,
    )


def _check_widest_middle(robot, T):
    """`solve(objective=None)` on poses `T` of in-limit configurations: ok, in limits, and the
    middle of the widest interval of `feasible_swivel` over the branches (a whole circle
    counts 2π, at θ = 0), where that interval is unique."""
    sol = ck.solve(robot, T, None)
    assert np.all(np.asarray(sol.ok))
    q = np.asarray(sol.q)
    assert np.all((q >= np.asarray(robot.q_min)) & (q <= np.asarray(robot.q_max)))
    np.testing.assert_allclose(np.asarray(ck.fk(robot, sol.q)), np.asarray(T), atol=1e-12)
    widths, middles = [], []
    for b in range(8):
        iv = ck.feasible_swivel(robot, T, b)
        width = np.where(np.asarray(iv.valid), np.asarray(iv.hi - iv.lo), -1.0)
        width = np.where(np.asarray(iv.whole)[:, None], 2 * np.pi, width)
        k = np.argmax(width, axis=-1)
        widths.append(np.take_along_axis(width, k[:, None], -1)[:, 0])
        middle = 0.5 * np.take_along_axis(np.asarray(iv.lo + iv.hi), k[:, None], -1)[:, 0]
        middles.append(np.where(np.asarray(iv.whole), 0.0, middle))
    widths, middles = np.array(widths), np.array(middles)
    branch = np.argmax(widths, axis=0)
    unique = np.sort(widths, axis=0)[-2] < np.max(widths, axis=0) - 1e-9
    np.testing.assert_array_equal(np.asarray(sol.branch)[unique], branch[unique])
    expected = middles[branch, np.arange(len(branch))]
    gap = np.abs((np.asarray(sol.swivel) - expected + np.pi) % (2 * np.pi) - np.pi)
    assert gap[unique].max(initial=0.0) < 1e-9
    # value: the half-width, the swivel margin on either side (π for a whole circle).
    np.testing.assert_allclose(np.asarray(sol.value)[unique], widths.max(0)[unique] / 2, atol=1e-9)
    return unique, widths


def test_any_solution_is_the_middle_of_the_widest_interval():
    unique, _ = _check_widest_middle(ROBOT, _poses(300, seed=23))
    assert unique.sum() > 150  # (other poses have the same widest interval in two branches)


def test_any_solution_on_arms_with_whole_circles_and_lopsided_limits():
    """Arms on which some branches are feasible at every swivel angle (q1, q3, q5, q7 free)
    and arms with lopsided limits, whose widest interval often comes round the end of the
    circle: the same middle of the widest interval as `feasible_swivel`'s."""
    limit = np.asarray(ROBOT.q_max)
    free = np.array([1, 0, 1, 0, 1, 0, 1], bool)
    arms = [
        ROBOT.replace(q_min=-np.where(free, np.pi, limit), q_max=np.where(free, np.pi, limit)),
        ROBOT.replace(
            q_min=-limit * np.array([1, 0.3, 1, 1, 0.2, 1, 1]),
            q_max=limit * np.array([0.2, 1, 1, 0.5, 1, 1, 0.1]),
        ),
        make_random_robot(7).replace(  # (signs, offsets, base and tool)
            q_min=-limit * np.array([0.4, 1, 0.3, 0.8, 1, 0.5, 1]),
            q_max=limit * np.array([1, 0.6, 1, 0.9, 0.3, 1, 0.7]),
        ),
    ]
    checked = []
    for arm in arms:
        q = random_q(arm, 200, seed=31)
        unique, widths = _check_widest_middle(arm, np.asarray(ck.fk(arm, q)))
        checked.append((unique.sum(), np.sum(np.max(widths, axis=0) == 2 * np.pi)))
    (_, whole), *lopsided = checked
    assert whole > 0 and all(unique > 100 for unique, _ in lopsided), checked


def test_every_mode_flags_unreachable_poses_and_stays_finite():
    T = np.array(_poses(4, seed=24))
    T[:2, :3, 3] *= 5.0
    q = random_q(ROBOT, 4, seed=24)
    for objective in (ck.limit_cost, ck.objectives.Nearest(q), None):
        sol = ck.solve(ROBOT, T, objective)
        ok = np.asarray(sol.ok)
        assert not ok[:2].any() and ok[2:].all()
        assert np.all(np.asarray(sol.status)[:2] & int(ck.Status.NO_FEASIBLE_SOLUTION))
        assert np.all(np.isfinite(np.asarray(sol.q)))


def test_gradient_of_solve_matches_finite_differences():
    # Two poses in one batch (the unbatched pose: test_gradient_of_the_optimum...); the
    # central differences move each pose's position by ±h along each axis, 12 poses in one
    # batch.
    poses = jnp.asarray(_poses(2, seed=25))
    reference = jnp.asarray(random_q(ROBOT, 2, seed=26))
    h = 1e-6
    moved = np.repeat(np.asarray(poses)[:, None], 6, axis=1)  # (2, 6, 4, 4)
    moved[..., :3, 3] += np.concatenate([np.eye(3), -np.eye(3)]) * h
    for objective in (ck.limit_cost, ck.objectives.Nearest(reference), None):

        def scalar(p, objective=objective):
            return jnp.sum(jnp.sin(ck.solve(ROBOT, poses.at[:, :3, 3].add(p), objective).q))

        g = np.asarray(jax.grad(scalar)(jnp.zeros((2, 3))))
        if isinstance(objective, ck.objectives.Nearest):
            objective = ck.objectives.Nearest(jnp.repeat(reference[:, None], 6, axis=1))
        f = np.sum(np.sin(np.asarray(ck.solve(ROBOT, moved, objective).q)), axis=-1)
        np.testing.assert_allclose(g, (f[:, :3] - f[:, 3:]) / (2 * h), rtol=1e-3, atol=1e-3)


def test_solve_batch_shapes_one_pose_and_float32():
    T = _poses(6, seed=27)
    flat = ck.solve(ROBOT, T)
    shaped = ck.solve(ROBOT, np.asarray(T).reshape(2, 3, 4, 4))
    assert shaped.q.shape == (2, 3, 7) and shaped.branch.shape == (2, 3)
    np.testing.assert_allclose(np.asarray(shaped.q).reshape(6, 7), np.asarray(flat.q), atol=1e-12)
    one = ck.solve(ROBOT, T[0])
    assert one.q.shape == (7,)
    np.testing.assert_allclose(np.asarray(one.q), np.asarray(flat.q)[0], atol=1e-12)
    single = ck.solve(ROBOT, jnp.asarray(T, jnp.float32))
    assert single.q.dtype == jnp.float32 and np.all(np.asarray(single.ok))


def test_nearest_checks_its_reference():
    T = _poses(3, seed=28)
    with pytest.raises(ValueError, match="reference"):
        ck.solve(ROBOT, T, ck.objectives.Nearest(np.zeros((2, 7))))
    with pytest.raises(ValueError):
        ck.objectives.Nearest(np.zeros(6))
    with pytest.raises(ValueError):
        ck.objectives.Nearest(np.full(7, np.nan))
    with pytest.raises(ValueError):
        ck.objectives.Nearest(np.zeros(7), weights=-np.ones(7))
