"""The decoupled DLS tracker (eqs. 15-19) on the paper's experiments, batches and gradients."""

import dataclasses
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cobot_ik as ck
from cobot_ik import paper
from cobot_ik.arm import _srs
from cobot_ik.core import _batch
from cobot_ik.integrators import INTEGRATORS

from helpers import UserLine, random_q


def test_geometric_j5_equals_jacfwd(robot):
    q = random_q(robot, 20, seed=30)
    cols = _srs.upper_arm(robot, tuple(jnp.asarray(q[:, i]) for i in range(4))).cols
    J = np.stack([np.stack(c, -1) for c in cols], -1)  # (20, 3, 4), paper frame
    base = np.asarray(robot.base)[:3, :3]
    np.testing.assert_allclose(base @ J, ck.wrist_jacobian(robot, q[:, :4]), atol=1e-14)


@pytest.mark.parametrize("experiment", [paper.rectilinear, paper.curvilinear])
def test_paper_paths_within_the_papers_error(experiment):
    exp = experiment()
    euler = exp.run()
    assert euler.q.shape == (3001, 7) and euler.t[-1] == pytest.approx(paper.DURATION)
    assert float(euler.position_error.max()) <= paper.PAPER_POSITION_ERROR
    assert float(euler.rotation_error.max()) <= 1e-9
    rk4 = exp.run(integrator="rk4")
    assert float(rk4.position_error.max()) <= 1e-8
    assert float(rk4.rotation_error.max()) <= 1e-9
    # The end effector follows the path: FK of q is the desired pose at every step.
    T_d = jax.vmap(exp.path.pose)(euler.t)
    np.testing.assert_allclose(ck.fk(exp.robot, euler.q)[:, :3, 3], T_d[:, :3, 3], atol=2.5e-6)
    # Joint velocities are those of the joint trajectory.
    fd = np.diff(np.asarray(rk4.q), axis=0) / exp.dt
    mid = 0.5 * (np.asarray(rk4.qd)[1:] + np.asarray(rk4.qd)[:-1])
    np.testing.assert_allclose(fd, mid, atol=2e-5)
    # The paper's arm has no velocity limits: every speed ratio is 0.
    assert euler.speed_ratio.shape == (3001,)
    np.testing.assert_array_equal(euler.speed_ratio, 0.0)
    np.testing.assert_array_equal(rk4.speed_ratio, 0.0)


def test_speed_ratio_is_the_largest_joint_speed_over_its_limit():
    # The iiwa 14 (data-sheet velocity limits) on the paper's arc run ten times as fast (0.3 s),
    # so that joints turn faster than their limits: one path, a batch of 64 run in two parts
    # on the cores, and the full-Jacobian baseline, each against NumPy from qd and qd_max.
    exp = paper.curvilinear(ck.IIWA14)
    fast = dataclasses.replace(exp, path=exp.path.replace(duration=np.asarray(0.3)))
    limits = np.asarray(ck.IIWA14.qd_max)
    results = {
        "alone": fast.run(),
        "batch": fast.perturbed(2 * _batch.MIN_ROWS).run(),
        "full": fast.run(method="full"),
    }
    for name, res in results.items():
        qd = np.asarray(res.qd)
        want = np.max(np.abs(qd) / limits, axis=-1)
        assert res.speed_ratio.shape == qd.shape[:-1] and res.speed_ratio.dtype == qd.dtype
        np.testing.assert_allclose(res.speed_ratio, want, rtol=1e-15, atol=0, err_msg=name)
        assert want.max() > 1.0, name  # (the fast arc asks more than the limits)
    # The batch's nominal path (entry 0) is the path alone (up to rounding).
    alone, first = results["alone"].speed_ratio, results["batch"].speed_ratio[0]
    np.testing.assert_allclose(first, alone, rtol=0, atol=1e-9)


def test_through_the_shoulder_singularity():
    exp = paper.through_shoulder()
    res = exp.run()
    r5 = np.asarray(ck.wrist_center(exp.robot, res.q[:, :4]))
    rho = np.hypot(r5[:, 0], r5[:, 1])
    assert rho.min() < 1e-5 and abs(float(res.t[rho.argmin()]) - 1.5) <= exp.dt
    assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.qd))
    assert np.abs(np.diff(np.asarray(res.q), axis=0)).max() < 0.01
    assert float(res.position_error.max()) <= 1e-5


def perturbed_paths(n, seed=31, duration=0.3):
    exp = paper.rectilinear()
    rng = np.random.default_rng(seed)
    p = exp.path
    return ck.LinePath(
        p.p_start + rng.uniform(-0.03, 0.03, (n, 3)),
        p.p_end + rng.uniform(-0.03, 0.03, (n, 3)),
        p.euler_start + rng.uniform(-0.1, 0.1, (n, 3)),
        p.euler_end + rng.uniform(-0.1, 0.1, (n, 3)),
        np.full(n, duration),
    )


def test_a_batch_equals_tracking_each_alone():
    paths = perturbed_paths(1000)
    batch = ck.track(ck.PAPER_ARM, paths, swivel=0.2)
    assert batch.q.shape == (1000, 301, 7) and batch.position_error.shape == (1000, 301)
    assert np.all(np.isfinite(batch.q))
    for i in range(1000):
        alone = ck.track(ck.PAPER_ARM, jax.tree.map(lambda x, i=i: x[i], paths), swivel=0.2)
        for a, b in zip(alone[1:], batch[1:], strict=True):
            np.testing.assert_allclose(a, b[i], rtol=0, atol=1e-12)


def test_gradients_through_the_tracker_match_finite_differences():
    path = jax.tree.map(lambda x: x[0], perturbed_paths(1, duration=0.1))
    q0 = ck.ik(ck.PAPER_ARM, path.pose(0.0), 0.2).q

    def loss(p_end, q0):
        res = ck.track(ck.PAPER_ARM, path.replace(p_end=p_end), q0, steps=101)
        return jnp.sum(res.q[-1] ** 2) + 1e3 * res.position_error[-1] ** 2

    g_end, g_q0 = jax.grad(loss, argnums=(0, 1))(path.p_end, q0)
    assert np.all(np.isfinite(g_end)) and np.all(np.isfinite(g_q0))
    h = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        fd = (loss(path.p_end + e, q0) - loss(path.p_end - e, q0)) / (2 * h)
        assert float(g_end[k]) == pytest.approx(float(fd), rel=1e-5, abs=1e-7)
    for k in (0, 3, 6):
        e = np.zeros(7)
        e[k] = h
        fd = (loss(path.p_end, q0 + e) - loss(path.p_end, q0 - e)) / (2 * h)
        assert float(g_q0[k]) == pytest.approx(float(fd), rel=1e-5, abs=1e-7)


def test_a_users_path_class_tracks_like_the_librarys_and_batches_lane_aligned():
    lines = perturbed_paths(64)
    user = UserLine(lines.p_start, lines.p_end, lines.euler_start, lines.duration)
    same = lines.replace(euler_end=lines.euler_start)  # the same paths as LinePaths
    a, b = ck.track(ck.PAPER_ARM, user), ck.track(ck.PAPER_ARM, same)
    for x, y in zip(a[1:], b[1:], strict=True):  # autodiff against closed-form rates
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-11)
    # Padded and cut field by field: a path's result is bit for bit the same in a batch of any
    # length, run as two parts of 32 on the cores (64 paths; under pytest-xdist one program of
    # 64, the one that the 37 run in) or as one program (37), or alone.
    short = ck.track(ck.PAPER_ARM, jax.tree.map(lambda x: x[:37], user))
    alone = ck.track(ck.PAPER_ARM, jax.tree.map(lambda x: x[36:37], user))
    for x, y, z in zip(a[1:], short[1:], alone[1:], strict=True):
        np.testing.assert_array_equal(x[:37], y)
        np.testing.assert_array_equal(y[36:37], z)


def test_a_path_class_must_declare_the_core_axes_of_every_field():
    @jax.tree_util.register_dataclass
    @dataclasses.dataclass(frozen=True)
    class Incomplete(UserLine):
        core_ndims: ClassVar[dict[str, int]] = {"p_start": 1, "p_end": 1, "duration": 0}

    lines = perturbed_paths(20)
    path = Incomplete(lines.p_start, lines.p_end, lines.euler_start, lines.duration)
    with pytest.raises(ValueError, match=r"core_ndims must name every field.*'euler'"):
        ck.track(ck.PAPER_ARM, path, steps=3)


def test_bad_arguments_raise():
    exp = paper.rectilinear()
    with pytest.raises(ValueError, match="integrator"):
        exp.run(integrator="leapfrog")
    with pytest.raises(ValueError, match="dt"):
        exp.run(dt=0.0)
    with pytest.raises(ValueError, match="stable"):
        exp.run(dt=0.01)  # K dt = 4 with the default gain: Euler diverges
    with pytest.raises(ValueError, match="stable"):
        exp.run(dt=0.01, gain=300.0, integrator="rk4")
    with pytest.raises(ValueError, match="q0"):
        ck.track(exp.robot, exp.path, np.zeros(6))


@pytest.mark.parametrize("name", list(INTEGRATORS))
def test_every_registered_integrator_is_stable_just_below_its_bound_and_refused_at_it(name):
    """The registry's bound is the one `track` checks, and the discrete error dynamics of the
    step are stable below it: 200 steps from a 1 cm start error at K dt = 0.95 bound."""
    exp = paper.rectilinear()
    bound = INTEGRATORS[name].stable_gain_step
    dt = 1e-3
    with pytest.raises(ValueError, match=f"below {bound}"):
        ck.track(exp.robot, exp.path, integrator=name, dt=dt, gain=1.001 * bound / dt, steps=3)
    q0 = np.array(ck.ik(exp.robot, exp.path.pose(0.0), 0.0).q)
    q0[1] += 0.02  # about 1 cm at the wrist
    res = ck.track(
        exp.robot, exp.path, q0, integrator=name, dt=dt, gain=0.95 * bound / dt, steps=200
    )
    assert float(res.wrist_error[0]) > 5e-3
    assert float(res.wrist_error[-1]) < 1e-6


def test_joint_limit_avoidance_keeps_a_joint_away_from_its_limit():
    """A path that drives q3 to 91% of its half-range; the null-space term relieves it."""
    exp = paper.rectilinear()
    free = np.asarray(exp.run().q)
    mid = free[0, :4]
    half = np.full(4, 4.0)
    half[2] = 1.1 * np.abs(free[:, 2] - mid[2]).max()
    robot = ck.PAPER_ARM.replace(
        q_min=np.concatenate([mid - half, np.full(3, -10.0)]),
        q_max=np.concatenate([mid + half, np.full(3, 10.0)]),
    )
    plain = ck.track(robot, exp.path, free[0])
    avoid = ck.track(robot, exp.path, free[0], null_space=ck.JointLimitAvoidance(0.1))
    reach = lambda res: np.abs(np.asarray(res.q)[:, 2] - mid[2]).max() / half[2]  # noqa: E731
    assert reach(plain) == pytest.approx(1 / 1.1, abs=1e-3)
    assert reach(avoid) < 0.8
    # Self-motion only: the task is tracked as well as without it.
    assert float(avoid.position_error.max()) <= paper.PAPER_POSITION_ERROR


def test_manipulability_increase_raises_w():
    exp = paper.rectilinear()
    plain = exp.run()
    more = exp.run(null_space=ck.ManipulabilityIncrease(20.0))
    assert float(more.manipulability.mean()) > float(plain.manipulability.mean()) + 5e-4
    assert float(more.manipulability.min()) > float(plain.manipulability.min())
    assert float(more.position_error.max()) <= paper.PAPER_POSITION_ERROR
    # The term is the gradient of w: compare with finite differences of ck.manipulability.
    q = jnp.asarray(np.asarray(plain.q)[::500])
    z0 = ck.ManipulabilityIncrease(1.0)(exp.robot, q)
    h = 1e-6
    for k in range(4):
        e = np.zeros(7)
        e[k] = h
        fd = (
            ck.manipulability(exp.robot, (q + e)[:, :4])
            - ck.manipulability(exp.robot, (q - e)[:, :4])
        ) / (2 * h)
        np.testing.assert_allclose(z0[:, k], fd, atol=1e-8)


def test_full_jacobian_baseline_tracks_the_same_path():
    exp = paper.rectilinear()
    full = exp.run(method="full")
    decoupled = exp.run()
    assert float(full.position_error.max()) <= paper.PAPER_POSITION_ERROR
    assert float(full.rotation_error.max()) <= 1e-5  # orientation by feedback, not exact
    np.testing.assert_allclose(full.q[0], decoupled.q[0])
    assert float(exp.run(method="full", integrator="rk4").position_error.max()) <= 1e-8
    with pytest.raises(ValueError, match="method"):
        exp.run(method="jacobian")
    with pytest.raises(ValueError, match="null_space"):
        exp.run(method="full", null_space=ck.JointLimitAvoidance())


def test_tracking_a_sampled_path():
    exp = paper.curvilinear()
    times = jnp.linspace(0.0, paper.DURATION, 61)
    sampled = ck.SampledPath.from_poses(times, jax.vmap(exp.path.pose)(times))
    res = ck.track(exp.robot, sampled, swivel=exp.swivel)
    assert res.q.shape == (3001, 7)
    assert float(res.position_error.max()) <= paper.PAPER_POSITION_ERROR
    assert float(res.rotation_error.max()) <= 1e-9


def test_the_wrist_branch_stays_continuous_through_the_wrist_singularity():
    """A path along which q6 passes through 0: q5, q6, q7 follow it without a jump.

    Only the wrist moves in the reference (the wrist centre stands still, so the tracker keeps
    q1..q4), hence the tracked wrist passes through sin q6 = 0 itself, not near it.
    """
    robot = ck.PAPER_ARM
    times = jnp.linspace(0.0, 1.0, 101)
    s = 0.5 - 0.5 * jnp.cos(jnp.pi * times)  # smooth 0 -> 1
    q = jnp.array([0.3, 0.9, -0.4, 1.2, 0.5, 0.4, -0.7]) + s[:, None] * jnp.array(
        [0.0, 0.0, 0.0, 0.0, 0.3, -0.8, 0.4]
    )  # q6 from 0.4 to -0.4
    sampled = ck.SampledPath.from_poses(times, ck.fk(robot, q))
    res = ck.track(robot, sampled, q[0])
    assert np.all(np.isfinite(res.q))
    assert np.abs(np.diff(np.asarray(res.q), axis=0)).max() < 0.01
    assert float(res.position_error.max()) < 1e-5 and float(res.rotation_error.max()) < 1e-9
    # Through the singularity on the continuous branch: the reference joint trajectory itself.
    reference = jax.vmap(sampled.pose)(res.t)
    assert float(jnp.abs(ck.fk(robot, res.q) - reference).max()) < 1e-9
    s_fine = 0.5 - 0.5 * np.cos(np.pi * np.asarray(res.t))
    np.testing.assert_allclose(res.q[:, 5], 0.4 - 0.8 * s_fine, atol=1e-4)


@pytest.mark.parametrize("term", [ck.JointLimitAvoidance, ck.ManipulabilityIncrease])
@pytest.mark.parametrize("gain", [float("nan"), float("inf"), "1", None, True])
def test_null_space_terms_refuse_a_gain_that_is_no_finite_number(term, gain):
    with pytest.raises(ValueError, match=rf"^{term.__name__}.gain must be a finite number") as err:
        term(gain)
    assert "\n" not in str(err.value)
