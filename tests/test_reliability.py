"""Failures that would be silent or contagious: process-wide state, switches and bad settings."""

import dataclasses
import os
import pathlib
import re
import signal
import stat
import subprocess
import sys
import textwrap
import time

import jax
import numpy as np
import pytest

import cobot_ik as ck
from cobot_ik.cli import main

from helpers import UserLine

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
        # the closed form's limit roots, and the retiming's derivative: index constants
        assert bool(ck.solve(ck.IIWA14, T, None).ok)
        path = np.asarray(res.q, dtype)[::2]
        speed = lambda p: ck.retime(ck.IIWA14, p, qdd_max=np.full(7, 4.0)).duration  # noqa: E731
        duration, slope = jax.jvp(speed, (path,), (np.ones_like(path),))
        assert duration.dtype == dtype and np.isfinite(float(slope))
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
    # does) and back: fk, ik, track, solve and retime's derivative keep working in the
    # precision in force (a robot compiled into `track` as constants was lowered as it was
    # before the switch; JAX kept NumPy index constants converted to int32).
    env = dict(os.environ)  # (the run's compilation cache, see conftest.py)
    env.pop("JAX_ENABLE_X64", None)
    res = subprocess.run(
        [sys.executable, "-c", SWITCH], env=env, capture_output=True, text=True, timeout=600
    )
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.strip() == "ok"


PATH = ck.paper.rectilinear().path
EYE = np.broadcast_to(np.eye(4), (3, 4, 4))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Stretched(UserLine):
    """A user's path whose poses are not rigid: the rotation scaled by 2."""

    def pose(self, t):
        T = super().pose(t)
        return T.at[..., :3, :3].multiply(2.0)


STRETCHED = Stretched(PATH.p_start, PATH.p_end, PATH.euler_start, PATH.duration)

# (id, call, a piece of the message): each refused with one line, before any work.
REFUSED = [
    ("path-field-of-2", lambda: ck.track(ck.PAPER_ARM, PATH.replace(p_start=np.zeros(2))),
     "p_start must have shape (..., 3)"),
    ("path-field-of-5", lambda: ck.track(ck.PAPER_ARM, PATH.replace(p_start=np.zeros(5))),
     "p_start must have shape (..., 3)"),
    ("path-field-nan", lambda: ck.track(ck.PAPER_ARM, PATH.replace(p_end=np.full(3, np.nan))),
     "p_end must be finite"),
    ("path-batches-differ",
     lambda: ck.track(ck.PAPER_ARM, PATH.replace(p_start=np.zeros((3, 3)), p_end=np.ones((4, 3)))),
     "p_start (3,), p_end (4,)"),
    ("duration-zero", lambda: ck.track(ck.PAPER_ARM, PATH.replace(duration=0.0)),
     "duration must be positive"),
    ("duration-negative", lambda: ck.track(ck.PAPER_ARM, PATH.replace(duration=-1.0), steps=5),
     "duration must be positive"),
    ("duration-nan", lambda: ck.track(ck.PAPER_ARM, PATH.replace(duration=np.nan)),
     "duration must be finite"),
    ("gain-nan", lambda: ck.track(ck.PAPER_ARM, PATH, gain=np.nan), "gain must be positive"),
    ("gain-negative", lambda: ck.track(ck.PAPER_ARM, PATH, gain=-10.0), "gain must be positive"),
    ("eps0-nan", lambda: ck.track(ck.PAPER_ARM, PATH, eps0=np.nan), "eps0 must be non-negative"),
    ("eps0-negative", lambda: ck.track(ck.PAPER_ARM, PATH, eps0=-1e-3), "eps0 must be"),
    ("w0-zero", lambda: ck.track(ck.PAPER_ARM, PATH, w0=0.0), "w0 must be positive"),
    ("steps-zero", lambda: ck.track(ck.PAPER_ARM, PATH, steps=0), "steps must be an integer"),
    ("steps-negative", lambda: ck.track(ck.PAPER_ARM, PATH, steps=-3), "steps must be"),
    ("steps-fraction", lambda: ck.track(ck.PAPER_ARM, PATH, steps=1.5), "steps must be"),
    ("swivel-nan", lambda: ck.track(ck.PAPER_ARM, PATH, swivel=np.nan), "swivel must be finite"),
    ("dt-inf", lambda: ck.track(ck.PAPER_ARM, PATH, dt=np.inf), "dt must be a positive finite"),
    ("first-pose-not-rigid", lambda: ck.track(ck.PAPER_ARM, STRETCHED, steps=3),
     "Stretched.pose(0), the start: T[..., :3, :3] must be a rotation matrix"),
    ("null-space-shape", lambda: ck.track(ck.PAPER_ARM, PATH, steps=3, null_space=lambda r, q: q),
     "null_space(robot, q) must return (..., 4)"),
    ("sampled-times-nan", lambda: ck.SampledPath.from_poses([0.0, np.nan, 2.0], EYE),
     "times must be finite"),
    ("sampled-poses-nan", lambda: ck.SampledPath.from_poses([0.0, 1.0, 2.0], EYE * np.nan),
     "poses must be finite"),
    ("sampled-poses-not-rigid", lambda: ck.SampledPath.from_poses([0.0, 1.0, 2.0], 2 * EYE),
     "must be a rotation matrix"),
]  # fmt: skip


@pytest.mark.parametrize(("call", "message"), [r[1:] for r in REFUSED], ids=[r[0] for r in REFUSED])
def test_track_refuses_bad_paths_and_settings_in_one_line(call, message):
    with pytest.raises(ValueError, match=re.escape(message)) as err:
        call()
    assert "\n" not in str(err.value)


def test_a_branch_outside_0_to_7_is_refused_outside_jit_and_flagged_under_it():
    T = ck.fk(ck.IIWA14, np.zeros(7) + 0.3)
    for bad in (8, -1, "2", 2.0):
        with pytest.raises(ValueError, match=r"branch must be an integer in 0\.\.7"):
            ck.ik(ck.IIWA14, T, 0.0, bad)
    under_jit = jax.jit(lambda b: ck.ik(ck.IIWA14, T, 0.0, b))
    sol = under_jit(np.array([9, -1, 7, 0], np.int32))
    assert list(np.asarray(sol.ok)) == [False, False, True, True]
    flags = np.asarray(sol.status) & int(ck.Status.INVALID_INPUT)
    assert list(flags != 0) == [True, True, False, False]


def test_a_swivel_angle_beyond_the_range_of_sincos_is_refused_not_nan():
    T = ck.fk(ck.IIWA14, np.zeros(7) + 0.3)
    for bad in (1e30, -1e22, 2e5, np.inf):
        with pytest.raises(ValueError, match="swivel must be finite and within"):
            ck.ik(ck.IIWA14, T, bad)
    sol = jax.jit(lambda s: ck.ik(ck.IIWA14, T, s))(np.array([1e30, 1e10, 0.4]))
    assert list(np.asarray(sol.ok)) == [False, False, True]
    assert np.all(np.asarray(sol.status)[:2] & int(ck.Status.INVALID_INPUT))
    assert np.all(np.isfinite(np.asarray(sol.q)))
    # Within the range, an angle and the same angle a few turns on give the same joints.
    near = ck.ik(ck.IIWA14, T, 0.4 + 2 * np.pi * 1000)
    np.testing.assert_allclose(np.asarray(near.q), np.asarray(sol.q)[2], atol=1e-9)


def test_joint_angles_beyond_the_range_of_sincos_are_refused_by_fk():
    with pytest.raises(ValueError, match="q must be finite and within"):
        ck.fk(ck.IIWA14, np.full(7, 1e30))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -1e30])
def test_bad_numbers_are_refused_alike_in_small_and_large_arrays(bad):
    """Small arrays are checked in Python, large ones in NumPy: the same refusal either way."""
    messages = set()
    for shape in [(7,), (1, 7), (9, 7), (10, 7), (3, 5, 7)]:  # 7 to 105 values
        q, weights = np.full(shape, 0.3), np.ones(shape)
        q.reshape(-1)[q.size // 2 + 1] = bad
        weights.reshape(-1)[q.size // 2 + 1] = -1.0
        with pytest.raises(ValueError, match="q must be finite and within") as caught:
            ck.fk(ck.IIWA14, q)
        messages.add(str(caught.value))
        if not np.isfinite(bad):
            with pytest.raises(ValueError, match="Nearest reference must be finite"):
                ck.objectives.Nearest(q)
        with pytest.raises(ValueError, match="Nearest weights must be >= 0"):
            ck.objectives.Nearest(np.zeros(shape), weights=weights)
    assert len(messages) == 1, messages  # (the bad value named the same way)


def test_float16_poses_are_refused_with_the_reason():
    T = np.asarray(ck.fk(ck.IIWA14, np.zeros(7) + 0.3)).astype(np.float16)
    with pytest.raises(ValueError, match="T is float16: its rotations are orthonormal only"):
        ck.ik(ck.IIWA14, T, 0.0)


# --- the command: no input lost, nothing left behind ---------------------------------------------


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """A folder with `poses.npy` (3 poses of the iiwa 14), the working directory."""
    monkeypatch.chdir(tmp_path)
    np.save(tmp_path / "poses.npy", np.asarray(ck.fk(ck.IIWA14, np.zeros((3, 7)) + 0.3)))
    return tmp_path


def _one_error_line(capsys) -> str:
    out, err = capsys.readouterr()
    assert out == "" and len(err.splitlines()) == 1, err
    return err


def test_the_output_may_not_be_the_input(folder, capsys):
    before = (folder / "poses.npy").read_bytes()
    for out in ("poses.npy", "./poses.npy", str(folder / "poses.npy")):
        assert main(["solve", "poses.npy", "--swivel", "0", "-o", out]) == 1
        assert "is the input poses.npy: it would be overwritten" in _one_error_line(capsys)
    # nor the status file written beside a .npy output
    (folder / "x.status.npy").write_bytes(before)
    assert main(["solve", "x.status.npy", "--swivel", "0", "-o", "x.npy"]) == 1
    assert "x.status.npy is the input" in _one_error_line(capsys)
    assert (folder / "poses.npy").read_bytes() == before
    assert (folder / "x.status.npy").read_bytes() == before and not (folder / "x.npy").exists()


def test_an_output_that_cannot_be_written_is_refused_before_any_work(folder, capsys):
    # (/proc refuses new files, even to root)
    assert main(["solve", "poses.npy", "-o", "/proc/solved.npy"]) == 1
    assert "cannot write in /proc" in _one_error_line(capsys)


def test_a_replaced_output_keeps_its_permissions(folder, capsys):
    out = folder / "private.csv"
    out.write_text("old\n")
    out.chmod(0o600)
    assert main(["solve", "poses.npy", "--swivel", "0", "-o", "private.csv"]) == 0
    assert stat.S_IMODE(out.stat().st_mode) == 0o600
    assert out.read_text().startswith("q1,")


def test_sigterm_while_writing_leaves_neither_output_nor_temporary_file(tmp_path):
    # The command streams its output into a temporary file while it solves; SIGTERM then
    # (here as soon as the file appears) ends it with 143 and removes the file.
    q = np.random.default_rng(3).uniform(-1.0, 1.0, (20_000, 7))
    np.save(tmp_path / "poses.npy", np.asarray(ck.fk(ck.IIWA14, q)))
    command = [sys.executable, "-m", "cobot_ik.cli", "solve", "poses.npy", "--robot", "iiwa14"]
    command += ["--swivel", "0", "--chunk", "16", "-o", "out.npy"]
    proc = subprocess.Popen(command, cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(6000):  # (up to a minute)
            if any(p.name.endswith(".tmp") for p in tmp_path.iterdir()) or proc.poll() is not None:
                break
            time.sleep(0.01)
        assert proc.poll() is None, "the command ended before its output was being written"
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert err.strip() == "cobot-ik: terminated"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["poses.npy"]


def test_a_robot_file_nested_too_deeply_is_one_line(folder, capsys):
    (folder / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    assert main(["solve", "poses.npy", "--robot", "deep.json", "-o", "o.npy"]) == 1
    assert "nested too deeply" in _one_error_line(capsys)


def test_version_and_every_command_has_a_description(capsys):
    with pytest.raises(SystemExit) as exit:
        main(["--version"])
    assert exit.value.code == 0 and capsys.readouterr().out.strip() == f"cobot-ik {ck.__version__}"
    changelog = (pathlib.Path(__file__).parents[1] / "CHANGELOG.md").read_text()
    released = re.findall(r"^## \[(\d+\.\d+\.\d+)\] - \d{4}-\d\d-\d\d$", changelog, re.M)
    assert released and released[0] == ck.__version__  # the newest release is the version
    for command in ("solve", "track", "retime", "demo"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = capsys.readouterr().out
        assert len(text.split("\n\n")[1].split()) > 10, text  # a paragraph after the usage


PEAK = textwrap.dedent(
    """
    import runpy, sys

    sys.argv = ["cobot-ik", *sys.argv[1:]]
    try:
        runpy.run_module("cobot_ik.cli", run_name="__main__")
    finally:  # the peak resident memory of this program (ru_maxrss would count the parent's)
        status = open("/proc/self/status").read()
        print(status.split("VmHWM:")[1].split()[0], file=sys.stderr)  # KiB
    """
)


def test_solving_a_npy_file_streams_it_in_flat_memory(tmp_path):
    # The poses are read, solved and written a chunk at a time: 80 times more poses (100 MB of
    # input, 45 MB of joints out; 175 MB more when they were held) take no more memory than a
    # chunk, to the noise of the peak (some 20 MB here).
    peaks = {}
    for n in (10_000, 800_000):
        q = np.random.default_rng(4).uniform(-1.0, 1.0, (n, 7))
        np.save(tmp_path / "poses.npy", np.asarray(ck.fk(ck.IIWA14, q)))
        del q
        args = ["solve", "poses.npy", "--robot", "iiwa14", "--swivel", "0", "--chunk", "8192"]
        res = subprocess.run(
            [sys.executable, "-c", PEAK, *args, "-o", "out.npy"],
            cwd=tmp_path, capture_output=True, text=True, timeout=600,
        )  # fmt: skip
        assert res.returncode == 0, res.stderr
        peaks[n] = int(res.stderr.split()[-1]) / 1024  # MiB
        assert np.load(tmp_path / "out.npy", mmap_mode="r").shape == (n, 7)
    assert peaks[800_000] - peaks[10_000] < 50, peaks


def test_the_command_refuses_a_swivel_angle_beyond_range_instead_of_writing_nan(folder, capsys):
    assert main(["solve", "poses.npy", "--swivel", "1e30", "-o", "o.npy"]) == 1
    assert "swivel must be finite and within" in _one_error_line(capsys)
    assert not (folder / "o.npy").exists()
