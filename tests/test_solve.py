"""`solve`: the best configuration over all branches and swivel angles, every objective mode."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cobot_ik as ck

from helpers import make_random_robot, random_poses, random_q, reference_minimum

ROBOT = ck.IIWA14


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
    per_branch = [reference_minimum(ROBOT, T, ck.limit_cost, b)[0] for b in range(8)]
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


@pytest.fixture(scope="module")
def nearest():
    """`solve` with `Nearest` for two sets of poses in one call (one compiled search): 300
    configurations drawn inside the limits with themselves as references (unit weights), then
    150 with references moved by about 0.3 rad and random weights. Returns the 150 poses,
    their references and weights, and the solution of the 450."""
    q = random_q(ROBOT, 300, seed=21)
    q_b = random_q(ROBOT, 150, seed=22)
    reference = q_b + np.random.default_rng(0).normal(0.0, 0.3, q_b.shape)
    weights = np.random.default_rng(1).uniform(0.5, 2.0, q_b.shape)
    T = ck.fk(ROBOT, np.concatenate([q, q_b]))
    both = ck.objectives.Nearest(
        np.concatenate([q, reference]), np.concatenate([np.ones_like(q), weights])
    )
    return q, (T[300:], reference, weights), ck.solve(ROBOT, T, both)


def test_nearest_to_an_in_limit_configuration_is_itself(nearest):
    q, _, sol = nearest
    sol = jax.tree.map(lambda x: x[:300], sol)
    assert np.all(np.asarray(sol.ok))
    np.testing.assert_allclose(np.asarray(sol.q), q, atol=1e-7)
    assert np.asarray(sol.value).max() < 1e-12


def test_nearest_finds_the_global_minimum_over_branches(nearest):
    _, (T, reference, weights), sol = nearest
    sol = jax.tree.map(lambda x: x[300:], sol)
    objective = ck.objectives.Nearest(reference, weights)
    brute = np.min([reference_minimum(ROBOT, T, objective, b)[0] for b in range(8)], axis=0)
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
    unique, _ = _check_widest_middle(ROBOT, random_poses(ROBOT, 300, seed=23))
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
        q = random_q(arm, 300, seed=31)  # (the batch of the test above: one compiled search)
        unique, widths = _check_widest_middle(arm, np.asarray(ck.fk(arm, q)))
        checked.append((unique.sum(), np.sum(np.max(widths, axis=0) == 2 * np.pi)))
    (_, whole), *lopsided = checked
    assert whole > 0 and all(unique > 150 for unique, _ in lopsided), checked


def test_every_mode_flags_unreachable_poses_and_stays_finite():
    T = np.array(random_poses(ROBOT, 4, seed=24))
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
    poses = jnp.asarray(random_poses(ROBOT, 2, seed=25))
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


def test_derivatives_of_solve_agree_in_every_mode():
    # The implicit derivative is one linear map whose transpose is a program of its own
    # (`_linear_map`): forward mode, reverse mode, under `jit` and under `vmap`, one answer.
    poses = jnp.asarray(random_poses(ROBOT, 2, seed=25))  # (the programs of the test above)
    direction = jnp.asarray(np.random.default_rng(41).normal(size=(2, 3)))
    zero = jnp.zeros((2, 3))
    for objective in (ck.limit_cost, None):

        def scalar(p, objective=objective):
            return jnp.sum(jnp.sin(ck.solve(ROBOT, poses.at[:, :3, 3].add(p), objective).q))

        g = np.asarray(jax.grad(scalar)(zero))
        _, forward = jax.jvp(scalar, (zero,), (direction,))
        np.testing.assert_allclose(float(forward), np.sum(g * np.asarray(direction)), rtol=1e-12)
    # (objective None: the smaller programs, for the two that compile the search again)
    np.testing.assert_allclose(np.asarray(jax.jit(jax.grad(scalar))(zero)), g, rtol=1e-12)

    def one(p, T):
        return jnp.sum(jnp.sin(ck.solve(ROBOT, T.at[:3, 3].add(p), None).q))

    rows = np.asarray(jax.vmap(jax.grad(one))(zero, poses))
    np.testing.assert_allclose(rows, g, rtol=1e-12, atol=1e-13)


def _wrist_on_the_base_axis(robot) -> np.ndarray:
    """A configuration of `robot` whose wrist centre lies on the z0 axis (the shoulder
    singularity): with q3 = 0 the arm is planar, and q4 is bisected until O5's side of the
    axis, along the elbow's horizontal direction, changes sign."""
    q = np.array([0.3, 0.5, 0.0, 0.0, 0.4, 0.5, 0.1])

    def side(q4):
        frames = np.asarray(ck.link_frames(robot, np.concatenate([q[:3], [q4], q[4:]])))
        elbow, wrist = frames[2, :2, 3], frames[4, :2, 3]  # O3, O5 (x, y)
        return float(wrist @ elbow)

    lo, hi = 0.0, (2.5 if side(2.5) * side(0.0) < 0 else -2.5)
    assert side(lo) * side(hi) < 0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if side(mid) * side(lo) > 0 else (lo, mid)
    return np.concatenate([q[:3], [0.5 * (lo + hi)], q[4:]])


def test_gradients_of_solve_are_finite_at_singular_and_unreachable_poses():
    # The home pose (stretched upright: shoulder, elbow and wrist singular), the wrist centre
    # on the base axis, a regular pose, and one out of reach (gradient zero): one batch.
    q = np.stack([np.zeros(7), _wrist_on_the_base_axis(ROBOT), random_q(ROBOT, 1, seed=29)[0]])
    poses = np.array(ck.fk(ROBOT, q))
    r5 = np.asarray(ck.wrist_center(ROBOT, q[1, :4]))
    assert np.hypot(r5[0], r5[1]) < 1e-9
    far = poses[2].copy()
    far[:3, 3] *= 5.0
    poses = jnp.asarray(np.concatenate([poses, far[None]]))
    for objective in (ck.limit_cost, ck.objectives.Nearest(q[[0, 1, 2, 2]]), None):

        def scalar(p, objective=objective):
            return jnp.sum(jnp.sin(ck.solve(ROBOT, poses.at[:, :3, 3].add(p), objective).q))

        sol = ck.solve(ROBOT, poses, objective)
        assert list(np.asarray(sol.ok)) == [True, True, True, False]
        g = np.asarray(jax.grad(scalar)(jnp.zeros((4, 3))))
        assert np.all(np.isfinite(g)), (objective, g)
        assert np.all(g[3] == 0)


def test_solve_batch_shapes_one_pose_and_float32():
    T = random_poses(ROBOT, 6, seed=27)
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
    T = random_poses(ROBOT, 3, seed=28)
    with pytest.raises(ValueError, match="reference"):
        ck.solve(ROBOT, T, ck.objectives.Nearest(np.zeros((2, 7))))
    with pytest.raises(ValueError):
        ck.objectives.Nearest(np.zeros(6))
    with pytest.raises(ValueError):
        ck.objectives.Nearest(np.full(7, np.nan))
    with pytest.raises(ValueError):
        ck.objectives.Nearest(np.zeros(7), weights=-np.ones(7))
