"""`cobot-ik demo`: the analytic IK on random poses and the paper's experiments, batched, with
their figures.

    cobot-ik demo [--robot NAME] [--n N] [--seed S] [--paths P] [--out DIR]

The figures (matplotlib, written as PNG, each atomically) are those of the paper's section 3,
for the nominal path of each experiment, and an animation of the rectilinear one:

    fig4b_configurations.png    configurations along the rectilinear path
    fig4c_joint_angles.png      its joint angles against time, with the limits
    fig4d_joint_velocities.png  its joint velocities
    fig4e_errors.png            its position and rotation errors, Euler and RK4
    fig5_errors.png             the curvilinear path's errors, the whole batch (median, range)
    fig6_wrist_path.png         the wrist centre through the shoulder singularity
    rectilinear.gif             the arm moving along the rectilinear path
"""

from __future__ import annotations

import os
import pathlib
import sys
import time


def _robot(name: str):
    from ..arm.robot import PRESETS

    return PRESETS[name]


def _median_seconds(fn, *args, repeats: int = 3) -> float:
    import jax

    jax.block_until_ready(fn(*args))  # compile and warm up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - start)
    return sorted(times)[len(times) // 2]


def demo(
    robot_name: str = "paper",
    n: int = 100_000,
    seed: int = 0,
    paths: int = 64,
    out: str | os.PathLike | None = None,
) -> int:
    """Round trip `q -> fk -> ik -> q` for `n` random configurations, in float64 and float32,
    then the paper's tracking experiments on `paths` perturbed paths each; with `out`, their
    figures and an animation are written into that folder (see `write_figures`)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import cobot_ik as ck

    robot = _robot(robot_name)
    rng = np.random.default_rng(seed)
    q = rng.uniform(np.asarray(robot.q_min), np.asarray(robot.q_max), (n, 7))
    print(f"cobot-ik demo: analytic IK of {n:,} random reachable poses of the {robot.name} arm")
    print(f"jax {jax.__version__} on {jax.devices()[0].platform}, {jax.device_count()} device(s)")
    print()
    header = f"{'dtype':8} {'|Δq| median':>12} {'99.9%':>9} {'max':>9} {'FK err max':>11}"
    header += f" {'ik poses/s':>12} {'ik_all poses/s':>15}"
    print(header)
    for dtype in (np.float64, np.float32):
        qd = q.astype(dtype)
        T = ck.fk(robot, qd)
        swivel, branch = ck.swivel_of(robot, qd), ck.branch_of(robot, qd)
        sol = ck.ik(robot, T, swivel, branch)
        dq = np.asarray(sol.q, np.float64) - q.astype(dtype)
        err = np.abs((dq + np.pi) % (2 * np.pi) - np.pi).max(axis=1)
        sols = ck.ik_all(robot, T, swivel)
        fk_err = np.abs(np.asarray(ck.fk(robot, sols.q)) - np.asarray(T)[:, None]).max()
        ik = jax.jit(lambda T, s: ck.ik(robot, T, s))
        ik_all = jax.jit(lambda T, s: ck.ik_all(robot, T, s))
        rate = n / _median_seconds(ik, T, swivel)
        rate_all = n / _median_seconds(ik_all, T, swivel)
        print(
            f"{np.dtype(dtype).name:8} {np.median(err):12.1e} {np.quantile(err, 0.999):9.1e}"
            f" {err.max():9.1e} {fk_err:11.1e} {rate:12,.0f} {rate_all:15,.0f}"
        )
        if not np.all(sol.ok):
            print(f"  {np.sum(~np.asarray(sol.ok))} poses not ok", file=sys.stderr)
            return 1
    print()
    print("|Δq|: round trip ik(fk(q), swivel_of(q), branch_of(q)) against q, rad, modulo 2π;")
    print("  its tail comes from poses near singularities, where q is ill-determined by the pose.")
    print("FK err: largest entry of fk(ik_all(T)) - T over all 8 branches (m, or unitless).")
    print()
    status, results = paper_experiments(batch=paths)
    if out is not None:
        print()
        for path in write_figures(results, out):
            print(f"wrote {path}")
    return status


def paper_experiments(batch: int = 64) -> tuple[int, dict]:
    """The paper's three tracking experiments, each on `batch` perturbed paths, float64.

    Prints the error table; returns the exit status (1 if a nominal error exceeds its bound) and
    `{(experiment name, variant): (Experiment, TrackResult)}` for the figures."""
    import jax
    import numpy as np

    import cobot_ik as ck
    from cobot_ik import paper

    print(
        f"The paper's experiments (section 3) by the decoupled DLS method, float64, dt = 1 ms,"
        f" each on {batch} paths: the nominal one and perturbations of up to 1 cm and 0.05 rad."
    )
    print(
        f"{'experiment':18} {'variant':20} {'pos err: nominal':>16} {'batch':>9} {'paper':>8}"
        f" {'rot err':>9} {'joint step':>10} {'time s':>7}"
    )
    runs = [
        (paper.rectilinear, "euler", None),
        (paper.rectilinear, "rk4", None),
        (paper.curvilinear, "euler", None),
        (paper.curvilinear, "rk4", None),
        (paper.through_shoulder, "euler", None),
        (paper.through_shoulder, "euler", ck.ManipulabilityIncrease(20.0)),
    ]
    failed, results = False, {}
    for make, integrator, null_space in runs:
        exp = make().perturbed(batch)
        start = time.perf_counter()
        res = exp.run(integrator=integrator, null_space=null_space)
        jax.block_until_ready(res.q)
        elapsed = time.perf_counter() - start
        nominal, worst = float(res.position_error[0].max()), float(res.position_error.max())
        rot = float(res.rotation_error.max())
        step = float(np.abs(np.diff(np.asarray(res.q), axis=-2)).max())
        variant = integrator + (" + null space w" if null_space is not None else "")
        print(
            f"{exp.name:18} {variant:20} {nominal:16.2e} {worst:9.2e}"
            f" {paper.PAPER_POSITION_ERROR:8.1e} {rot:9.1e} {step:10.1e} {elapsed:7.1f}"
        )
        bound = paper.PAPER_POSITION_ERROR if exp.name != "through_shoulder" else 1e-5
        failed |= nominal > bound
        results[exp.name, variant] = (exp, res)
    print("Times include compilation (one per path type, integrator and null-space term).")
    print("Perturbed through_shoulder paths pass near the z0 axis instead of through it, and some")
    print("come close to sin q2 = 0, where eq. 19 damps and the error grows; the null-space term")
    print("raising w (ManipulabilityIncrease) steers them clear.")
    return (1 if failed else 0), results


def write_figures(results: dict, out: str | os.PathLike) -> list[pathlib.Path]:
    """The demo's figures (module doc) from the results of `paper_experiments`, written into
    the folder `out` (created if missing); returns their paths."""
    import jax
    import numpy as np

    from ..figures import plot
    from ..paper import PAPER_POSITION_ERROR
    from ._write import write_atomically

    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rect, res = results["rectilinear", "euler"]
    _, res_rk4 = results["rectilinear", "rk4"]
    _, res_c = results["curvilinear", "euler"]
    shoulder, res_s = results["through_shoulder", "euler"]
    nominal = lambda r: r._replace(**{f: getattr(r, f)[0] for f in r._fields[1:]})  # noqa: E731
    res, res_rk4, res_s = nominal(res), nominal(res_rk4), nominal(res_s)  # path 0 (t is shared)
    positions = np.asarray(jax.tree.map(lambda x: x[0], rect.path).pose(res.t))[:, :3, 3]
    robot = rect.robot
    figures = {
        "fig4b_configurations.png": plot.configurations(
            robot,
            res.q,
            t=res.t,
            count=9,
            path_points=positions,
            title="Fig. 4b: configurations along the rectilinear path",
        ),
        "fig4c_joint_angles.png": plot.joint_trajectories(
            res.t, res.q, robot, title="Fig. 4c: joint angles, rectilinear path"
        ),
        "fig4d_joint_velocities.png": plot.joint_speeds(
            res.t, res.qd, title="Fig. 4d: joint velocities, rectilinear path"
        ),
        "fig4e_errors.png": plot.tracking_errors(
            res.t,
            np.stack([res.position_error, res_rk4.position_error]),
            band=False,
            labels=["Euler (the paper's)", "RK4"],
            bound=PAPER_POSITION_ERROR,
            title="Fig. 4e: position error, rectilinear path",
        ),
        "fig5_errors.png": plot.tracking_errors(
            res_c.t,
            res_c.position_error,
            res_c.rotation_error,
            bound=PAPER_POSITION_ERROR,
            labels=[f"{res_c.q.shape[0]} paths (nominal and perturbed)"],
            title="Fig. 5: tracking errors, curvilinear path",
        ),
        "fig6_wrist_path.png": plot.wrist_path(
            shoulder.robot,
            res_s.t,
            res_s.q,
            title="Fig. 6: the wrist centre through the shoulder singularity",
        ),
    }
    written = [out / name for name in figures]
    write_atomically(
        {
            path: lambda f, fig=fig: fig.savefig(f, format="png", dpi=110)
            for path, fig in zip(written, figures.values(), strict=True)
        }
    )
    gif = out / "rectilinear.gif"
    plot.animate(robot, res.q, gif, t=res.t, every=30, path_points=positions, fps=20)
    written.append(gif)
    return written
