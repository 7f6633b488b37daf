"""The closed-form swivel dependence of every joint, against the analytic IK it must equal."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cobot_ik as ck
from cobot_ik import closed_form as cf
from cobot_ik.core import _stacks

from helpers import make_random_robot, random_q

ROBOTS = {
    "paper": ck.PAPER_ARM,
    "iiwa7": ck.IIWA7,
    "iiwa14": ck.IIWA14,
    "random": make_random_robot(),
}


def _poses_and_angles(robot, n, seed):
    rng = np.random.default_rng(seed)
    q = random_q(robot, n, seed=seed)
    return np.asarray(ck.fk(robot, q)), rng.uniform(-np.pi, np.pi, n), q


def _wrapped(d):
    return np.abs((np.asarray(d) + np.pi) % (2 * np.pi) - np.pi)


@pytest.mark.parametrize("name", list(ROBOTS))
def test_all_branches_equal_ik_all(name):
    robot = ROBOTS[name]
    T, theta, _ = _poses_and_angles(robot, 2000, seed=1)
    reference = ck.ik_all(robot, T, theta)
    q = np.asarray(ck.swivel_form(robot, T).joints(theta))
    assert q.shape == (2000, 8, 7)
    error = np.abs(q - np.asarray(reference.q))
    assert np.all(np.isfinite(q))
    # The wrist and the elbow on the base axis amplify rounding by 1/|sin t6|, 1/|sin t2|:
    # the closed form and the IK round differently there, by as little as the IK's own error.
    t = np.asarray(ck.dh_angles(robot, reference.q))
    generic = (np.abs(np.sin(t[..., 1])) > 1e-3) & (np.abs(np.sin(t[..., 5])) > 1e-3)
    assert generic.mean() > 0.9
    assert error[generic].max() < 1e-12
    assert _wrapped(q - np.asarray(reference.q)).max() < 1e-9


def test_joints_broadcast_over_extra_swivel_axes_and_rates_are_derivatives():
    robot = ROBOTS["random"]
    T, _, _ = _poses_and_angles(robot, 50, seed=2)
    form = ck.swivel_form(robot, T)
    theta = np.linspace(-3.0, 3.0, 13)
    q, dq = form.rates(jnp.broadcast_to(theta, (50, 13)))
    assert q.shape == dq.shape == (50, 13, 8, 7)
    np.testing.assert_array_equal(np.asarray(form.joints(theta[None, :])), np.asarray(q))
    h = 1e-6
    ahead, behind = form.joints(theta[None] + h), form.joints(theta[None] - h)
    fd = (np.asarray(ahead) - np.asarray(behind)) / (2 * h)
    # (Central differences across a π jump of a wrapped joint are meaningless: skip them.)
    smooth = np.abs(fd) < 1e3
    np.testing.assert_allclose(np.asarray(dq)[smooth], fd[smooth], rtol=1e-5, atol=1e-5)
    # The IK's own derivative along θ.
    _, ik_rate = jax.jvp(
        lambda t: ck.ik_all(robot, jnp.asarray(T), t).q,
        (jnp.asarray(theta[:1].repeat(50)),),
        (jnp.ones(50),),
    )
    np.testing.assert_allclose(np.asarray(dq)[:, 0], np.asarray(ik_rate), atol=1e-8)


def _singular_configurations(robot):
    """Configurations on the singular sets: elbow on the base axis (q2 = 0), stretched arm
    (q4 = 0), wrist singularity (q6 = 0), and two at once."""
    q = random_q(robot, 12, seed=3)
    q[0:3, 1] = 0.0
    q[3:6, 3] = 0.0
    q[6:9, 5] = 0.0
    q[9:12, 1] = q[9:12, 5] = 0.0
    return q


@pytest.mark.parametrize("name", ["iiwa14", "random"])
def test_singular_sets_equal_ik_and_have_finite_gradients(name):
    robot = ROBOTS[name]
    q = _singular_configurations(robot)
    T = jnp.asarray(ck.fk(robot, q))
    theta = jnp.asarray(np.asarray(ck.swivel_of(robot, q)))
    form_q = np.asarray(ck.swivel_form(robot, T).joints(theta))
    reference = np.asarray(ck.ik_all(robot, T, theta).q)
    assert np.all(np.isfinite(form_q))
    assert _wrapped(form_q - reference).max() < 1e-9

    def total(T, theta):
        form = ck.swivel_form(robot, T)
        q, dq = form.rates(theta)
        return jnp.sum(jnp.sin(q)) + jnp.sum(jnp.tanh(dq))

    g_T, g_theta = jax.grad(total, argnums=(0, 1))(T, theta)
    assert np.all(np.isfinite(np.asarray(g_T))) and np.all(np.isfinite(np.asarray(g_theta)))


@pytest.mark.parametrize("name", ["iiwa14", "random"])
def test_closed_form_rates_are_the_derivatives_of_the_angles(name):
    """`dh_rates_at` against autodiff of `dh_angles_at` (first) and central differences of the
    first rates (second); the branch's joints and rates against those of `joint_variants`."""
    robot = ROBOTS[name].astype(jnp.float64)
    T, theta, _ = _poses_and_angles(robot, 500, seed=6)
    k = cf.coefficients(robot, jnp.asarray(T))
    theta = jnp.asarray(theta)

    def angles(t):
        return jnp.stack(cf.dh_angles_at(k, jnp.cos(t), jnp.sin(t)))

    def rates(t):
        first, second = cf.dh_rates_at(k, jnp.cos(t), jnp.sin(t))
        return jnp.stack(jnp.broadcast_arrays(*first)), jnp.stack(jnp.broadcast_arrays(*second))

    t, autodiff = jax.jvp(angles, (theta,), (jnp.ones_like(theta),))
    first, second = map(np.asarray, rates(theta))
    h = 1e-5
    fd = (np.asarray(rates(theta + h)[0]) - np.asarray(rates(theta - h)[0])) / (2 * h)
    # Away from the singular sets (|sin t2|, |sin t6| > 0.05), where the rates are moderate.
    generic = (np.abs(np.sin(np.asarray(t[1]))) > 0.05) & (np.abs(np.sin(np.asarray(t[5]))) > 0.05)
    assert generic.mean() > 0.8
    np.testing.assert_allclose(
        first[:, generic], np.asarray(autodiff)[:, generic], rtol=1e-10, atol=1e-10
    )
    np.testing.assert_allclose(second[:, generic], fd[:, generic], rtol=1e-5, atol=1e-5)
    assert np.all(np.isfinite(first)) and np.all(np.isfinite(second))
    branch = jnp.asarray(np.arange(500) % 8)
    tt = cf.dh_angles_at(k, jnp.cos(theta), jnp.sin(theta))
    want = cf.select_branch(cf.joint_variants(robot, tt), branch)
    got = cf.branch_joints_at(robot, tt, branch)
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))

    def branch_q(t):
        tt = cf.dh_angles_at(k, jnp.cos(t), jnp.sin(t))
        return jnp.stack(cf.select_branch(cf.joint_variants(robot, tt), branch))

    _, dq = jax.jvp(branch_q, (theta,), (jnp.ones_like(theta),))
    got = np.stack(np.broadcast_arrays(*cf.branch_rates(robot, list(first), branch)))
    np.testing.assert_allclose(got[:, generic], np.asarray(dq)[:, generic], rtol=1e-10, atol=1e-10)


def test_float32_and_batch_shapes():
    robot = ROBOTS["iiwa14"]
    T, theta, _ = _poses_and_angles(robot, 6, seed=4)
    form = ck.swivel_form(robot, jnp.asarray(T, jnp.float32).reshape(2, 3, 4, 4))
    q = form.joints(jnp.asarray(theta, jnp.float32).reshape(2, 3))
    assert q.shape == (2, 3, 8, 7) and q.dtype == jnp.float32
    reached = np.asarray(ck.fk(robot, np.asarray(q, np.float64)))
    target = np.broadcast_to(T.reshape(2, 3, 1, 4, 4), reached.shape)
    ok = np.asarray(ck.ik_all(robot, T, theta).ok).reshape(2, 3, 8)
    assert np.abs(reached - target)[ok].max() < 1e-4
    single = ck.swivel_form(robot, T[0]).joints(theta[0])
    assert single.shape == (8, 7)


def test_bad_poses_raise():
    with pytest.raises(ValueError):
        ck.swivel_form(ck.IIWA14, np.zeros((3, 4)))
    bad = np.array(ck.fk(ck.IIWA14, np.zeros(7)))
    bad[0, 3] = np.nan
    with pytest.raises(ValueError):
        ck.swivel_form(ck.IIWA14, bad)


# --- the stacked helpers of the search ----------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 5, 24, 31])
def test_sort0_sorts_with_its_payload(n):
    rng = np.random.default_rng(n)
    keys = rng.normal(size=(n, 40))
    keys[: n // 2, :5] = 0.5  # ties
    payload = np.arange(n)[:, None] + np.zeros((1, 40), np.int64)
    sorted_keys, sorted_payload = _stacks.sort0(jnp.asarray(keys), jnp.asarray(payload))
    np.testing.assert_array_equal(np.asarray(sorted_keys), np.sort(keys, axis=0))
    np.testing.assert_array_equal(
        np.take_along_axis(keys, np.asarray(sorted_payload), axis=0), np.sort(keys, axis=0)
    )


def test_scan0_and_first_min0_equal_numpy():
    rng = np.random.default_rng(0)
    x = rng.integers(0, 3, size=(24, 17))
    np.testing.assert_array_equal(
        np.asarray(_stacks.scan0(jnp.add, jnp.asarray(x), 0)), x.cumsum(0)
    )
    y = rng.integers(0, 4, size=(9, 30)).astype(float)
    low, at = _stacks.first_min0(jnp.asarray(y))
    np.testing.assert_array_equal(np.asarray(at), np.argmin(y, axis=0))
    np.testing.assert_array_equal(np.asarray(low), y.min(axis=0))
