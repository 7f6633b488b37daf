"""The `cobot-ik` command, run for real (`python -m cobot_ik.cli` in subprocesses).

Every subprocess pays the JAX import (about a second), and the runs that solve pay their
compilation (`solve`'s search: about half a minute). So all runs are started at once by the
module fixture `runs`, a few at a time in a thread pool, longest first, and each test waits
for its own; they share the run's JAX compilation cache (conftest.py), or one in the
temporary directory.
"""

import concurrent.futures
import os
import subprocess
import sys
from pathlib import Path

import jax
import jaxlie
import numpy as np
import pytest

import cobot_ik as ck
from cobot_ik.cli import main
from cobot_ik.command import _commands, _write

from helpers import angle_error, random_q

ROBOT = ck.IIWA14
SWIVEL, BRANCH = 0.7, 2
N = 50
N_SOLVE = 16
"""Poses of the `solve` runs: a batch of 16 is the compiled search that tests/test_solve.py
already wrote into the run's compilation cache (each subprocess loads it instead of compiling
its own for half a minute)."""

TOML_IIWA14 = """\
name = "my-iiwa14"
d1 = 0.360
d3 = 0.420
d5 = 0.400
d7 = 0.126
q_min = {q_min}
q_max = {q_max}
sign = [1, 1, 1, -1, 1, 1, 1]
offset = [0, {pi}, 0, 0, 0, 0, 0]
base = [[-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
"""


# --- inputs -------------------------------------------------------------------------------------


def _same_swivel_configurations(n: int, seed: int) -> np.ndarray:
    """`n` configurations inside the limits that share the swivel angle SWIVEL and the branch
    BRANCH: random ones moved onto that swivel angle and branch by the IK of their pose."""
    q = random_q(ROBOT, 4 * n, seed)
    sol = ck.ik(ROBOT, ck.fk(ROBOT, q), SWIVEL, BRANCH)
    q = np.asarray(sol.q)[np.asarray(sol.ok)]
    assert len(q) >= n
    return q[:n]


def _euler_zyz_of(R: np.ndarray) -> np.ndarray:
    """ZYZ Euler angles `(n, 3)` of rotations `(n, 3, 3)` (away from theta = 0, π)."""
    phi = np.arctan2(R[:, 1, 2], R[:, 0, 2])
    theta = np.arctan2(np.hypot(R[:, 0, 2], R[:, 1, 2]), R[:, 2, 2])
    psi = np.arctan2(R[:, 2, 1], -R[:, 2, 0])
    return np.stack([phi, theta, psi], axis=-1)


def _write_csv(path: Path, header: str, rows) -> None:
    lines = [header] + [",".join(map(repr, map(float, row))) for row in rows]
    path.write_text("\n".join(lines) + "\n")


def _inputs(d: Path) -> dict:
    """Writes the input files into `d`; returns the data the checks compare with."""
    # Configurations: N of swivel angle SWIVEL and branch BRANCH, N anywhere inside the limits,
    # and the ends of a path (one FK for all of them: every new shape is a compilation).
    q_same = _same_swivel_configurations(N + 2, seed=11)
    q_ik, (q_a, q_b) = q_same[:N], q_same[N:]
    q_b = q_a + 0.3 * (q_b - q_a) / np.abs(q_b - q_a).max()
    # The path: a smooth joint motion (zero velocity at both ends), sampled at 21 times from
    # t = 0.5 s to 1.5 s, starting at a configuration of swivel SWIVEL and branch BRANCH.
    u = np.linspace(0, 1, 21)
    s = u * u * (3 - 2 * u)
    t = 0.5 + u
    q_solve = random_q(ROBOT, N_SOLVE, seed=12)
    T_all = np.asarray(
        ck.fk(ROBOT, np.concatenate([q_ik, q_solve, q_a + s[:, None] * (q_b - q_a)]))
    )
    T_ik, T_solve, T_path = T_all[:N], T_all[N : N + N_SOLVE], T_all[N + N_SOLVE :]

    np.save(d / "poses.npy", T_ik)
    euler = _euler_zyz_of(T_ik[:, :3, :3])
    # Columns in another order, with an extra column, upper case: all allowed.
    _write_csv(
        d / "poses_euler.csv",
        "ID, Psi, theta, phi, z, y, x",
        np.column_stack([np.arange(N), euler[:, ::-1], T_ik[:, :3, 3][:, ::-1]]),
    )
    # Quaternions of either sign and any (nonzero) norm.
    rng = np.random.default_rng(5)
    quat = np.array(jaxlie.SO3.from_matrix(T_ik[:, :3, :3]).wxyz)
    quat *= rng.choice([-1.0, 1.0], (N, 1)) * rng.uniform(0.5, 2.0, (N, 1))
    _write_csv(d / "poses_quat.csv", "x,y,z,qw,qx,qy,qz", np.column_stack([T_ik[:, :3, 3], quat]))
    fmt = lambda a: "[" + ", ".join(map(repr, map(float, a))) + "]"  # noqa: E731
    (d / "iiwa14.toml").write_text(
        TOML_IIWA14.format(q_min=fmt(ROBOT.q_min), q_max=fmt(ROBOT.q_max), pi=repr(float(np.pi)))
    )
    # and with the preset's velocity limits but for joint 1, which has none (TOML's inf)
    speeds = "qd_max = [inf, " + fmt(ROBOT.qd_max[1:])[1:] + "\n"
    (d / "iiwa14_speeds.toml").write_text((d / "iiwa14.toml").read_text() + speeds)

    # the robot as URDF and MJCF files, whose tips are the flange and 45 mm short of it
    (d / "iiwa14.urdf").write_text(ck.descriptions.to_urdf(ROBOT))
    short = np.eye(4)
    short[2, 3] = -0.045
    (d / "iiwa14_short.xml").write_text(ck.descriptions.to_mjcf(ROBOT.replace(tool=short)))
    np.save(d / "poses_short.npy", T_ik @ short)

    np.save(d / "poses_solve.npy", T_solve)
    np.save(d / "seeds.npy", q_solve)  # the configurations themselves: the nearest is each one
    _write_csv(
        d / "path.csv",
        "t,x,y,z,phi,theta,psi",
        np.column_stack([t, T_path[:, :3, 3], _euler_zyz_of(T_path[:, :3, :3])]),
    )
    # A joint path for `retime`: 101 samples of a smooth motion with a wave on top.
    u = np.linspace(0, 1, 101)
    q_joints = q_a + (u * u * (3 - 2 * u))[:, None] * (q_b - q_a)
    q_joints = q_joints + 0.2 * np.sin(2 * np.pi * u)[:, None] * np.linspace(1, 0.4, 7)
    t_joints = 2.0 + 3.0 * u
    names = "t," + ",".join(f"q{i}" for i in range(1, 8))
    _write_csv(d / "joints.csv", names, np.column_stack([t_joints, q_joints]))
    np.save(d / "joints.npy", q_joints)
    return {
        "t_joints": t_joints,
        "q_joints": q_joints,
        "q_ik": q_ik,
        "T_solve": T_solve,
        "q_solve": q_solve,
        "t_path": t,
        "T_path": T_path,
        "q_path0": q_a,
    }


def _bad_inputs(d: Path) -> None:
    """The malformed input files of BAD."""
    T = np.load(d / "poses.npy")[:3]
    (d / "poses.txt").write_text("1,2,3\n")
    header = "t," + ",".join(f"q{i}" for i in range(1, 8))
    (d / "joints_times.csv").write_text(f"{header}\n0,{'0,' * 6}0\n1,{'1,' * 6}1\n1,{'2,' * 6}2\n")
    (d / "no_q7.csv").write_text("t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n1,1,1,1,1,1,1\n")
    np.save(d / "seeds_short.npy", np.zeros((49, 7)))
    nan = np.zeros((50, 7))
    nan[3, 2] = np.nan
    np.save(d / "seeds_nan.npy", nan)
    (d / "no_z.csv").write_text("x,y,phi,theta,psi\n0.5,0,0,1,0\n")
    (d / "no_orientation.csv").write_text("x,y,z\n0.5,0,0.5\n")
    (d / "both.csv").write_text("x,y,z,phi,theta,psi,qw,qx,qy,qz\n0.5,0,0.5,0,1,0,1,0,0,0\n")
    (d / "not_a_number.csv").write_text("x,y,z,phi,theta,psi\n0.5,0,0.5,0,1,0\n0.5,abc,0.5,0,1,0\n")
    (d / "short_row.csv").write_text("x,y,z,phi,theta,psi\n0.5,0,0.5,0,1,0\n0.5,0,0.5,0,1\n")
    (d / "nan.csv").write_text("x,y,z,phi,theta,psi\n0.5,0,0.5,0,nan,0\n")
    (d / "zero_quat.csv").write_text("x,y,z,qw,qx,qy,qz\n0.5,0,0.5,1,0,0,0\n0.5,0,0.5,0,0,0,0\n")
    np.save(d / "shape.npy", T[:, :3, :])
    np.save(d / "inf.npy", np.where(np.arange(16).reshape(4, 4) == 3, np.inf, T))
    np.save(d / "scaled.npy", T @ np.diag([1.01, 1.01, 1.01, 1.0]))
    np.save(d / "reflection.npy", T @ np.diag([1.0, 1.0, -1.0, 1.0]))
    (d / "garbage.npy").write_bytes(b"not an array")
    (d / "syntax.toml").write_text("d1 = \n")
    (d / "no_d7.toml").write_text("d1 = 0.3\nd3 = 0.4\nd5 = 0.4\n")
    (d / "negative.toml").write_text("d1 = 0.3\nd3 = -0.4\nd5 = 0.4\nd7 = 0.1\n")
    (d / "limits.json").write_text('{"d1": 0.3, "d3": 0.4, "d5": 0.4, "d7": 0.1, "q_min": [0]}')
    (d / "speeds.json").write_text(
        '{"d1": 0.3, "d3": 0.4, "d5": 0.4, "d7": 0.1, "qd_max": [1, 1, 1, 1, 1, 1, 0]}'
    )
    (d / "accelerations.toml").write_text(
        "d1 = 0.3\nd3 = 0.4\nd5 = 0.4\nd7 = 0.1\nqdd_max = [1, 1, 1, 1, inf, 1, -1]\n"
    )
    (d / "no_t.csv").write_text("x,y,z,phi,theta,psi\n0.5,0,0.5,0,1,0\n0.5,0,0.6,0,1,0\n")
    (d / "times.csv").write_text(
        "t,x,y,z,phi,theta,psi\n0,0.5,0,0.5,0,1,0\n1,0.5,0,0.6,0,1,0\n1,0.5,0,0.7,0,1,0\n"
    )
    np.savez(d / "no_T.npz", t=np.arange(3.0))
    (d / "key.toml").write_text("d1 = 0.3\nd2 = 0.1\nd3 = 0.4\nd5 = 0.4\nd7 = 0.1\n")
    (d / "list.json").write_text("[0.3, 0.4, 0.4, 0.1]")
    (d / "empty.csv").write_text("\n")
    np.save(d / "one_array.npy", np.zeros(3))
    (d / "one_array.npy").rename(d / "one_array.npz")
    (d / "one.csv").write_text("t,x,y,z,phi,theta,psi\n0,0.5,0,0.5,0,1,0\n")
    offset = ROBOT.replace(base=np.eye(4))  # a 1 mm elbow offset: joint 4 moved off axis 3
    text = ck.descriptions.to_urdf(offset)
    head, _, tail = text.partition('<joint name="joint_4"')
    origin = tail.index('xyz="') + len('xyz="')
    tail = tail[:origin] + "0.001 " + tail[origin:].split(" ", 1)[1]
    (d / "offset.urdf").write_text(head + '<joint name="joint_4"' + tail)


# (name, arguments, exit status, a piece of the message): run as subprocesses, one or two
# of each kind.
BAD = [
    ("missing-file", ["solve", "nothere.npy", "-o", "out.npy"], 1, "no such file"),
    ("poses-extension", ["solve", "poses.txt", "-o", "out.npy"], 1, "unknown extension"),
    ("output-extension", ["solve", "poses.npy", "-o", "out.json"], 1, "unknown extension"),
    ("missing-column", ["solve", "no_z.csv", "-o", "out.csv"], 1, "missing column(s) z"),
    ("not-a-number", ["solve", "not_a_number.csv", "-o", "out.csv"], 1, "line 3, column 'y'"),
    ("csv-non-finite", ["solve", "nan.csv", "-o", "out.csv"], 1, "not a finite number"),
    ("zero-quaternion", ["solve", "zero_quat.csv", "-o", "out.csv"], 1, "line 3: the quaternion"),
    ("npy-shape", ["solve", "shape.npy", "-o", "out.npy"], 1, "shape (N, 4, 4)"),
    ("npy-non-finite", ["solve", "inf.npy", "-o", "out.npy"], 1, "T[0] holds NaN or inf"),
    ("npy-not-rigid", ["solve", "scaled.npy", "-o", "out.npy"], 1, "not orthonormal"),
    ("unknown-robot", ["solve", "poses.npy", "--robot", "kuka", "-o", "o.npy"], 1, "'kuka'"),
    ("robot-negative", ["solve", "poses.npy", "--robot", "negative.toml", "-o", "o.npy"], 1, "d3"),
    ("branch-range", ["solve", "poses.npy", "--swivel", "0", "--branch", "8", "-o", "o.npy"], 2,
     "--branch"),
    ("path-no-time", ["track", "no_t.csv", "-o", "out.csv"], 1, "missing column(s) t"),
]  # fmt: skip

# More of them, checked by calling `main` in this process (no JAX import to pay).
BAD_IN_PROCESS = [
    ("output-directory", ["solve", "poses.npy", "-o", "nodir/p.npy"], 1, "does not exist"),
    ("both-orientations", ["solve", "both.csv", "-o", "p.csv"], 1, "not both"),
    ("short-row", ["solve", "short_row.csv", "-o", "p.csv"], 1, "line 3 has 5 fields"),
    ("npy-reflection", ["solve", "reflection.npy", "-o", "p.npy"], 1, "reflection"),
    ("robot-syntax", ["solve", "poses.npy", "--robot", "syntax.toml", "-o", "p.npy"], 1, "line 1"),
    ("robot-no-d7", ["solve", "poses.npy", "--robot", "no_d7.toml", "-o", "p.npy"], 1, "d7"),
    ("retime-unlimited", ["retime", "joints.csv", "--robot", "paper", "-o", "r.csv"], 1,
     "no joint has a finite qd_max or qdd_max"),
    ("retime-times", ["retime", "joints_times.csv", "--robot", "iiwa14", "-o", "r.csv"], 1,
     "strictly increasing (at sample 1)"),
    ("retime-columns", ["retime", "no_q7.csv", "--robot", "iiwa14", "-o", "r.csv"], 1,
     "no column q7"),
    ("retime-limit", ["retime", "joints.csv", "--robot", "iiwa14", "--qdd-max", "0",
     "-o", "r.csv"], 1, "--qdd-max must be one or 7 positive numbers"),
    ("retime-limits", ["retime", "joints.csv", "--robot", "iiwa14", "--qd-max", "1,2",
     "-o", "r.csv"], 1, "--qd-max must be one or 7 positive numbers"),
    ("retime-no-robot", ["retime", "joints.csv", "-o", "r.csv"], 2, "--robot"),
    ("branch-alone", ["solve", "poses.npy", "--branch", "1", "-o", "p.npy"], 2, "needs --swivel"),
    ("path-times", ["track", "times.csv", "-o", "p.csv"], 1, "increase strictly; line 4"),
    ("no-orientation", ["solve", "no_orientation.csv", "-o", "p.csv"], 1, "no orientation"),
    ("npy-garbage", ["solve", "garbage.npy", "-o", "p.npy"], 1, "no NumPy header"),
    ("robot-limits", ["solve", "poses.npy", "--robot", "limits.json", "-o", "p.npy"], 1, "q_min"),
    ("path-npz", ["track", "no_T.npz", "-o", "p.npz"], 1, "missing array(s) T"),
    ("path-one-sample", ["track", "one.csv", "-o", "p.csv"], 1, "at least 2 samples"),
    ("swivel-nan", ["solve", "poses.npy", "--swivel", "nan", "-o", "p.npy"], 2, "--swivel"),
    ("swivel-objective", ["solve", "poses.npy", "--swivel", "0", "--objective", "limit",
     "-o", "p.npy"], 2, "not allowed with"),
    ("unknown-objective", ["solve", "poses.npy", "--objective", "x", "-o", "p.npy"], 2, "choice"),
    ("seed-and-swivel", ["solve", "poses.npy", "--swivel", "0", "--seed", "seeds.npy",
     "-o", "p.npy"], 2, "not allowed with"),
    ("seed-shape", ["solve", "poses.npy", "--seed", "seeds_short.npy", "-o", "p.npy"], 1,
     "seeds must have shape (50, 7)"),
    ("seed-nan", ["solve", "poses.npy", "--seed", "seeds_nan.npy", "-o", "p.npy"], 1,
     "row 3 is not finite"),
    ("seed-missing", ["solve", "poses.npy", "--seed", "nothere.npy", "-o", "p.npy"], 1,
     "no such file"),
    ("chunk", ["solve", "poses.npy", "--chunk", "0", "-o", "p.npy"], 2, "--chunk"),
    ("track-dt", ["track", "path.csv", "--dt", "0", "-o", "p.npz"], 2, "--dt"),
    ("robot-key", ["solve", "poses.npy", "--robot", "key.toml", "-o", "p.npy"], 1, "key(s) d2"),
    ("robot-list", ["solve", "poses.npy", "--robot", "list.json", "-o", "p.npy"], 1, "a list"),
    ("empty-file", ["solve", "empty.csv", "-o", "p.npy"], 1, "empty file"),
    ("npz-one-array", ["track", "one_array.npz", "-o", "p.npz"], 1, "not an .npz archive"),
    ("robot-speeds", ["solve", "poses.npy", "--robot", "speeds.json", "-o", "p.npy"], 1,
     "qd_max must be 7 positive numbers (rad/s; inf for no limit), got [1, 1, 1, 1, 1, 1, 0]"),
    ("robot-accelerations", ["solve", "poses.npy", "--robot", "accelerations.toml",
     "-o", "p.npy"], 1, "qdd_max must be 7 positive numbers (rad/s²; inf for no limit)"),
    ("no-output", ["solve", "poses.npy"], 2, "-o/--out"),
    ("robot-not-srs", ["solve", "poses.npy", "--robot", "offset.urdf", "-o", "p.npy"], 1,
     "joints 3 and 4 (joint_3, joint_4) are 0.001 m apart"),
    ("robot-tip", ["solve", "poses.npy", "--robot", "iiwa14.urdf", "--tip", "x", "-o", "p.npy"],
     1, "no link 'x' (tip_link)"),
    ("robot-site", ["solve", "poses.npy", "--robot", "iiwa14_short.xml", "--tip", "x",
     "-o", "p.npy"], 1, "no site or body 'x'"),
    ("tip-preset", ["solve", "poses.npy", "--robot", "iiwa14", "--tip", "x", "-o", "p.npy"], 1,
     "--tip and --tolerance apply to .urdf and .xml"),
    ("robot-xml-missing", ["solve", "poses.npy", "--robot", "no.xml", "-o", "p.npy"], 1,
     "robot file no.xml: no such file"),
    ("tolerance", ["solve", "poses.npy", "--robot", "offset.urdf", "--tolerance", "-1",
     "-o", "p.npy"], 2, "--tolerance"),
    ("no-command", [], 2, "required"),
]  # fmt: skip

GOOD = {
    # longest first: they start in this order
    "retime": ["retime", "joints.csv", "--robot", "iiwa14", "--qdd-max", "4", "-o", "retimed.npz"],
    "retime-rate": ["retime", "joints.npy", "--robot", "iiwa14", "--qdd-max", "4", "--rate", "250",
                    "-o", "retimed.csv"],
    "solve": ["solve", "poses_solve.npy", "--robot", "iiwa14", "-o", "solve.csv"],
    "solve-seed": ["solve", "poses_solve.npy", "--robot", "iiwa14", "--seed", "seeds.npy",
                   "-o", "seed.npy"],
    "solve-any": ["solve", "poses_solve.npy", "--robot", "iiwa14", "--objective", "any",
                  "-o", "any.npy"],
    "track": ["track", "path.csv", "--robot", "iiwa14", "--swivel", str(SWIVEL),
              "--branch", str(BRANCH), "--chunk", "150", "-o", "track.npz"],
    "track-csv": ["track", "path.csv", "--robot", "iiwa14_speeds.toml", "--swivel", str(SWIVEL),
                  "--branch", str(BRANCH), "-o", "track.csv"],
    "ik-npy": ["solve", "poses.npy", "--robot", "iiwa14", "--swivel", str(SWIVEL),
               "--branch", str(BRANCH), "-o", "ik.npy"],
    "ik-euler": ["solve", "poses_euler.csv", "--robot", "iiwa14", "--swivel", str(SWIVEL),
                 "--branch", str(BRANCH), "--chunk", "7", "--progress", "-o", "ik_euler.csv"],
    "ik-quat": ["solve", "poses_quat.csv", "--robot", "iiwa14.toml", "--swivel", str(SWIVEL),
                "--branch", str(BRANCH), "-o", "ik_quat.npy"],
    "ik-urdf": ["solve", "poses.npy", "--robot", "iiwa14.urdf", "--swivel", str(SWIVEL),
                "--branch", str(BRANCH), "-o", "ik_urdf.npy"],
    "ik-mjcf": ["solve", "poses_short.npy", "--robot", "iiwa14_short.xml", "--tip", "tool",
                "--swivel", str(SWIVEL), "--branch", str(BRANCH), "-o", "ik_mjcf.npy"],
    "help-solve": ["solve", "--help"],
    "help-track": ["track", "--help"],
}  # fmt: skip


def _run(args: list[str], cwd: Path, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cobot_ik.cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    data = _inputs(d)
    _bad_inputs(d)
    return d, data


@pytest.fixture(scope="module")
def runs(work):
    """Every command of GOOD and BAD, started at once (3 at a time): name -> Future of its
    CompletedProcess."""
    d, _ = work
    env = dict(os.environ)  # (with the run's compilation cache, see conftest.py)
    env.setdefault("JAX_COMPILATION_CACHE_DIR", str(d / "jax-cache"))
    jobs = [(name, args) for name, args in GOOD.items()] + [(b[0], b[1]) for b in BAD]
    with concurrent.futures.ThreadPoolExecutor(max_workers=3) as pool:
        futures = {name: pool.submit(_run, args, d, env) for name, args in jobs}
        yield futures
        for future in futures.values():
            future.cancel()


def _ok(runs, name: str) -> subprocess.CompletedProcess:
    res = runs[name].result()
    assert res.returncode == 0, res.stderr
    return res


# --- bad input ----------------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "args", "status", "message"), BAD, ids=[b[0] for b in BAD])
def test_bad_input_is_one_line_on_stderr(runs, work, name, args, status, message):
    res = runs[name].result()
    assert res.returncode == status, res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("cobot-ik") and "error: " in lines[0]
    assert message in lines[0]
    assert res.stdout == ""
    d, _ = work
    if "-o" in args:
        assert not (d / args[args.index("-o") + 1]).exists()


@pytest.mark.parametrize(
    ("name", "args", "status", "message"), BAD_IN_PROCESS, ids=[b[0] for b in BAD_IN_PROCESS]
)
def test_bad_input_in_process(work, capsys, monkeypatch, name, args, status, message):
    d, _ = work
    monkeypatch.chdir(d)
    try:
        code = main(args)
    except SystemExit as exit:  # argparse
        code = exit.code
    assert code == status
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("cobot-ik") and "error: " in lines[0]
    assert message in lines[0]
    assert out == ""
    if "-o" in args:
        assert not (d / args[args.index("-o") + 1]).exists()


def test_header_only_is_no_poses(work, capsys, monkeypatch):
    """No poses is not an error: empty outputs."""
    d, _ = work
    monkeypatch.chdir(d)
    (d / "header.csv").write_text("x,y,z,qw,qx,qy,qz\n")
    assert main(["solve", "header.csv", "--swivel", "0", "-o", "header_out.npy"]) == 0
    assert "0 poses" in capsys.readouterr().out
    assert np.load(d / "header_out.npy").shape == (0, 7)
    assert np.load(d / "header_out.status.npy").shape == (0,)


# --- solve --------------------------------------------------------------------------------------


def test_ik_round_trip_npy(runs, work):
    d, data = work
    res = _ok(runs, "ik-npy")
    assert "50 ok" in res.stdout
    q = np.load(d / "ik.npy")
    record = np.load(d / "ik.status.npy")
    assert q.shape == (N, 7) and q.dtype == np.float64
    assert record.dtype == _write.STATUS_DTYPE and record.shape == (N,)
    assert np.all(record["ok"]) and np.all(record["status"] & int(ck.FAILURE) == 0)
    assert np.all(record["swivel"] == SWIVEL) and np.all(record["branch"] == BRANCH)
    assert angle_error(q, data["q_ik"]).max() < 1e-9


@pytest.mark.parametrize(("name", "out"), [("ik-urdf", "ik_urdf.npy"), ("ik-mjcf", "ik_mjcf.npy")])
def test_ik_of_robot_files(runs, work, name, out):
    """The iiwa as a URDF (tip: the flange) and an MJCF (tip: 45 mm short of it) gives the
    preset's joint angles: the same branch numbers and swivel angles."""
    d, data = work
    assert "50 ok" in _ok(runs, name).stdout
    assert angle_error(np.load(d / out), data["q_ik"]).max() < 1e-9


def test_a_nearly_srs_robot_file_loads_with_a_warning(work, capsys, monkeypatch):
    d, _ = work
    monkeypatch.chdir(d)
    args = ["solve", "poses.npy", "--robot", "offset.urdf", "--tolerance", "2e-3"]
    assert main([*args, "--swivel", str(SWIVEL), "--branch", str(BRANCH), "-o", "near.npy"]) == 0
    err = capsys.readouterr().err
    assert err.startswith("cobot-ik: warning: URDF offset.urdf: not exactly SRS") and "mm" in err
    assert len(err.splitlines()) == 1
    # the angles reach the poses on the nearest SRS arm (the file's is 1 mm off it)
    with pytest.warns(ck.descriptions.NearestSRSWarning):
        robot = ck.Robot.from_urdf(d / "offset.urdf", tolerance=2e-3)
    q, ok = np.load(d / "near.npy"), np.load(d / "near.status.npy")["ok"]
    assert ok.sum() > N // 2
    T = np.load(d / "poses.npy")
    np.testing.assert_allclose(ck.fk(robot, q[ok]), T[ok], atol=1e-9)


@pytest.mark.parametrize(
    ("name", "out"), [("ik-euler", "ik_euler.csv"), ("ik-quat", "ik_quat.npy")]
)
def test_ik_round_trip_csv(runs, work, name, out):
    d, data = work
    res = _ok(runs, name)
    # The progress bar only on request (stderr is not a terminal here).
    assert ("50/50" in res.stderr) == (name == "ik-euler")
    if out.endswith(".csv"):
        header = (d / out).read_text().splitlines()[0]
        assert header == "q1,q2,q3,q4,q5,q6,q7,ok,status,swivel,branch"
        table = np.loadtxt(d / out, delimiter=",", skiprows=1)
        q, ok = table[:, :7], table[:, 7]
        np.testing.assert_array_equal(table[:, 9:], np.tile([SWIVEL, BRANCH], (N, 1)))
    else:
        q, ok = np.load(d / out), np.load(d / "ik_quat.status.npy")["ok"]
    assert q.shape == (N, 7) and np.all(ok == 1)
    assert angle_error(q, data["q_ik"]).max() < 1e-9


def test_solve_round_trip(runs, work):
    """The search over swivel angles and branches reaches every pose inside the limits, and
    reports the swivel angle and branch that give its answer."""
    d, data = work
    res = _ok(runs, "solve")
    assert f"limit objective: {N_SOLVE} ok" in res.stdout
    table = np.loadtxt(d / "solve.csv", delimiter=",", skiprows=1)
    q, ok, status = table[:, :7], table[:, 7], table[:, 8].astype(int)
    swivel, branch = table[:, 9], table[:, 10].astype(int)
    assert np.all(ok == 1) and np.all(status & int(ck.FAILURE) == 0)
    assert np.all(q >= np.asarray(ROBOT.q_min)) and np.all(q <= np.asarray(ROBOT.q_max))
    T = np.asarray(ck.fk(ROBOT, q))
    T_ref = data["T_solve"]
    assert np.abs(T[:, :3, 3] - T_ref[:, :3, 3]).max() < 1e-9
    assert np.abs(T[:, :3, :3] - T_ref[:, :3, :3]).max() < 1e-9  # bounds the angle (rad)
    assert np.all(np.abs(swivel) <= np.pi)
    np.testing.assert_array_equal(branch, np.asarray(ck.branch_of(ROBOT, q)))
    again = ck.ik(ROBOT, T_ref, swivel, branch)
    assert angle_error(again.q, q).max() < 1e-9


def test_solve_nearest_to_seeds_and_any(runs, work):
    """--seed: the nearest in-limit configuration to each seed (here the configuration the
    pose came from, so the answer is that configuration); --objective any: an in-limit one."""
    d, data = work
    res = _ok(runs, "solve-seed")
    assert f"nearest to the seeds of seeds.npy: {N_SOLVE} ok" in res.stdout
    np.testing.assert_allclose(np.load(d / "seed.npy"), data["q_solve"], atol=1e-7)
    res = _ok(runs, "solve-any")
    assert f"any objective: {N_SOLVE} ok" in res.stdout
    q = np.load(d / "any.npy")
    assert np.all(np.load(d / "any.status.npy")["ok"])
    assert np.all(q >= np.asarray(ROBOT.q_min)) and np.all(q <= np.asarray(ROBOT.q_max))
    T = np.asarray(ck.fk(ROBOT, q))
    assert np.abs(T - data["T_solve"]).max() < 1e-9


# --- track --------------------------------------------------------------------------------------


def test_track(runs, work):
    """The path tracked in segments of 150 steps (1001 steps: 6 full segments and one of 101)
    equals one run of `ck.track`, from the IK of the first pose at the given swivel angle."""
    d, data = work
    t, T = data["t_path"], data["T_path"]
    path = ck.SampledPath.from_poses(t - t[0], T)
    ref = ck.track(ROBOT, path, swivel=SWIVEL, branch=BRANCH)
    jax.block_until_ready(ref)
    res = _ok(runs, "track")
    assert "1001 steps" in res.stdout
    with np.load(d / "track.npz") as out:
        fields = {k: out[k] for k in out.files}
    assert set(fields) == set(ck.TrackResult._fields)
    np.testing.assert_allclose(fields["t"], 0.5 + 1e-3 * np.arange(1001), rtol=0, atol=1e-12)
    assert fields["q"].shape == (1001, 7)
    assert angle_error(fields["q"][0], data["q_path0"]).max() < 1e-12
    for name in ck.TrackResult._fields[1:]:
        np.testing.assert_allclose(fields[name], np.asarray(getattr(ref, name)), atol=1e-9)
    assert fields["position_error"].max() < 1e-5
    assert fields["rotation_error"].max() < 1e-9
    # The report names the worst joint speed over the limit (the preset's), and its joint.
    ratio = np.abs(fields["qd"]) / np.asarray(ROBOT.qd_max)
    np.testing.assert_allclose(fields["speed_ratio"], ratio.max(-1), rtol=1e-15, atol=0)
    joint = np.unravel_index(np.argmax(ratio), ratio.shape)[1] + 1
    assert f"worst joint speed {ratio.max():.2f} x the limit of joint {joint};" in res.stdout


def test_track_csv_with_the_velocity_limits_of_a_robot_file(runs, work):
    """A robot file's qd_max (joint 1 without a limit: TOML's inf) in the report and in the
    speed_ratio column of the .csv output, whose other columns are those of `ck.track`."""
    d, data = work
    t, T = data["t_path"], data["T_path"]
    ref = ck.track(ROBOT, ck.SampledPath.from_poses(t - t[0], T), swivel=SWIVEL, branch=BRANCH)
    res = _ok(runs, "track-csv")
    with open(d / "track.csv") as f:
        header = f.readline().strip().split(",")
    assert header == ["t", *(f"q{i + 1}" for i in range(7)), *_write.TRACK_CSV_COLUMNS]
    table = np.loadtxt(d / "track.csv", delimiter=",", skiprows=1)
    columns = dict(zip(header, table.T, strict=True))
    np.testing.assert_allclose(table[:, 1:8], ref.q, atol=1e-9)
    for name in ("position_error", "wrist_error", "manipulability"):
        np.testing.assert_allclose(columns[name], getattr(ref, name), atol=1e-9)
    limits = np.concatenate([[np.inf], np.asarray(ROBOT.qd_max)[1:]])
    ratio = np.abs(np.asarray(ref.qd)) / limits
    np.testing.assert_allclose(columns["speed_ratio"], ratio.max(-1), rtol=1e-9, atol=1e-12)
    joint = np.unravel_index(np.argmax(ratio), ratio.shape)[1] + 1
    assert joint != 1
    assert f"worst joint speed {ratio.max():.2f} x the limit of joint {joint};" in res.stdout


# --- retime -------------------------------------------------------------------------------------


def test_retime(runs, work):
    """The joint path of a .csv file (its t the parameter) retimed as `ck.retime` does, the
    report with its duration and the worst joint speed (at the limit: time-optimal)."""
    d, data = work
    ref = ck.retime(ROBOT, data["q_joints"], s=data["t_joints"], qdd_max=np.full(7, 4.0))
    res = _ok(runs, "retime")
    with np.load(d / "retimed.npz") as out:
        fields = {k: out[k] for k in out.files}
    assert set(fields) == {"t", "s", "sd", "sdd", "q", "qd", "qdd", "duration"}
    for name in ("t", "s", "sd", "sdd", "q", "qd", "qdd"):
        np.testing.assert_allclose(fields[name], np.asarray(getattr(ref, name)), atol=1e-12)
    assert float(fields["duration"]) == float(ref.duration)
    assert f"101 samples, the iiwa14 arm: {float(ref.duration):.6g} s (the path took 3 s)" in (
        res.stdout
    )
    ratio = np.abs(fields["qd"]) / np.asarray(ROBOT.qd_max)
    assert ratio.max() <= 1 + 1e-9
    assert f"worst joint speed {ratio.max():.2f} x the limit" in res.stdout


def test_retime_at_a_rate(runs, work):
    """`--rate 250`: rows every 4 ms from 0 and the end itself, at `Retimed.at` (an .npy path:
    its parameter uniform on [0, 1])."""
    d, data = work
    ref = ck.retime(ROBOT, data["q_joints"], qdd_max=np.full(7, 4.0))
    res = _ok(runs, "retime-rate")
    with open(d / "retimed.csv") as f:
        header = f.readline().strip().split(",")
    names = ["t"] + [f"{n}{i}" for n in ("q", "qd", "qdd") for i in range(1, 8)]
    assert header == names
    table = np.loadtxt(d / "retimed.csv", delimiter=",", skiprows=1)
    duration = float(ref.duration)
    ticks = np.arange(int(np.floor(duration * 250)) + 1) / 250
    expected = ticks if ticks[-1] == duration else np.append(ticks, duration)
    np.testing.assert_allclose(table[:, 0], expected, rtol=0, atol=1e-12)
    q, qd, qdd = (np.asarray(x) for x in ref.at(expected))
    np.testing.assert_allclose(table[:, 1:8], q, atol=1e-12)
    np.testing.assert_allclose(table[:, 8:15], qd, atol=1e-12)
    np.testing.assert_allclose(table[:, 15:], qdd, atol=1e-10)
    assert f"sampled at 250 Hz ({len(expected)} rows)" in res.stdout


def test_the_worst_joint_speed_of_the_report():
    qd = np.zeros((3, 7))
    qd[1, 3] = -3.0  # joint 4, 1.5 x its limit of 2 rad/s
    qd[2, 0] = 5.0  # joint 1, but it has no limit
    limits = np.array([np.inf, 2, 2, 2, 2, 2, 2])
    assert _commands._worst_speed(qd, limits) == "worst joint speed 1.50 x the limit of joint 4"
    assert _commands._worst_speed(qd, np.full(7, np.inf)) == "no velocity limits"


# --- help and files -----------------------------------------------------------------------------


@pytest.mark.parametrize("command", ["solve", "track"])
def test_help_documents_the_formats(runs, command):
    text = _ok(runs, f"help-{command}").stdout
    for word in ("phi, theta, psi", "qw, qx, qy, qz", "--robot", "--chunk", "--progress"):
        assert word in text
    if command == "solve":
        assert "status.npy" in text and "--objective" in text and "barrier" in text
    else:
        assert "position_error" in text and "TrackResult" in text


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    a, b = tmp_path / "a.npy", tmp_path / "b.npy"
    a.write_bytes(b"old")

    def fail(f):
        f.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        _write.write_atomically({a: lambda f: f.write(b"new"), b: fail})
    assert a.read_bytes() == b"old" and not b.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npy"]
    _write.write_atomically({a: lambda f: f.write(b"new"), b: lambda f: f.write(b"too")})
    assert a.read_bytes() == b"new" and b.read_bytes() == b"too"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npy", "b.npy"]
