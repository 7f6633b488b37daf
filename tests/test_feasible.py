"""`feasible_swivel`: the exact feasible intervals of the swivel angle, against sampling."""

import jax
import numpy as np
import pytest

import cobot_ik as ck

from helpers import make_random_robot, random_poses, random_q

ROBOT = ck.IIWA14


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
    T = random_poses(ROBOT, 300, seed=4)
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
    T = np.array(random_poses(ROBOT, 20, seed=5))
    T[:, :3, 3] *= 5.0  # far out of reach
    iv = ck.feasible_swivel(ROBOT, T)
    assert np.all(np.asarray(iv.empty))
    assert np.all(np.asarray(iv.measure) == 0)


def test_robot_without_limits_is_feasible_on_the_whole_circle():
    robot = ck.PAPER_ARM.replace(q_min=np.full(7, -np.pi), q_max=np.full(7, np.pi))
    iv = ck.feasible_swivel(robot, ck.fk(robot, random_q(robot, 50, seed=6)))
    assert np.all(np.asarray(iv.whole))
    np.testing.assert_allclose(np.asarray(iv.measure), 2 * np.pi)
