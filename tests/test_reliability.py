"""Failures that would be silent or contagious: process-wide state, switches and bad settings."""

import os
import subprocess
import sys
import textwrap

SWITCH = textwrap.dedent(
    """
    import jax
    import numpy as np

    import cobot_ik as ck

    def every_preset(dtype):
        q = np.radians([20.0, 50.0, -30.0, -70.0, 40.0, 60.0, 10.0])
        for robot in (ck.IIWA14, ck.IIWA7):  # (the two share their arrays)
            T = ck.fk(robot, q)
            sol = ck.ik(robot, T, 0.3)
            assert T.dtype == dtype and bool(sol.ok), (robot.name, T.dtype)
            np.testing.assert_allclose(np.asarray(ck.fk(robot, sol.q)), np.asarray(T), atol=1e-5)
        res = ck.track(ck.PAPER_ARM, ck.paper.rectilinear().path, steps=5)
        assert res.q.dtype == dtype and np.all(np.isfinite(np.asarray(res.q)))
        return np.asarray(res.q, np.float64)

    first = every_preset(np.float32)
    jax.config.update("jax_enable_x64", True)
    second = every_preset(np.float64)
    jax.config.update("jax_enable_x64", False)
    third = every_preset(np.float32)
    np.testing.assert_allclose(second, first, atol=1e-5)
    np.testing.assert_array_equal(third, first)
    print("ok")
    """
)


def test_switching_x64_after_track_keeps_every_preset_working():
    # A process that tracks in float32, then switches to float64 (as `cobot_ik.cli.main`
    # does) and back: fk, ik and track on the presets keep working in the precision in force
    # (a robot compiled into `track` as constants was lowered as it was before the switch).
    env = dict(os.environ)  # (the run's compilation cache, see conftest.py)
    env.pop("JAX_ENABLE_X64", None)
    res = subprocess.run(
        [sys.executable, "-c", SWITCH], env=env, capture_output=True, text=True, timeout=600
    )
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.strip() == "ok"
