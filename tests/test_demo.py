"""`cobot-ik demo --out DIR`: the figures and the animation it writes (from stand-in results:
running the paper's experiments here would cost a minute of compilation; `make demo` runs them).
"""

import jax
import numpy as np
from PIL import Image

import cobot_ik as ck
from cobot_ik import paper
from cobot_ik.cli import build_parser
from cobot_ik.command import _demo

STEPS = 61  # a short stand-in for the 3,001 steps of the experiments


def _stand_in(exp, batch=3):
    """`(Experiment, TrackResult)` with the shapes of `exp.perturbed(batch).run()`: the joint
    angles are the analytic IK along the nominal path at θ = 0, the errors made up."""
    exp = exp.perturbed(batch)
    nominal = jax.tree.map(lambda x: x[0], exp.path)
    t = np.linspace(0.0, paper.DURATION, STEPS)
    q = np.asarray(ck.ik(exp.robot, nominal.pose(t), 0.0).q)
    q = np.unwrap(q, axis=0)
    rng = np.random.default_rng(0)
    qd = np.gradient(q, t, axis=0)
    tile = lambda x: np.broadcast_to(x, (batch, *x.shape))  # noqa: E731
    errors = rng.uniform(1e-8, 1e-6, (batch, STEPS))
    res = ck.TrackResult(
        t=t,
        q=tile(q),
        qd=tile(qd),
        wrist_error=errors,
        position_error=errors,
        rotation_error=1e-16 * errors,
        manipulability=np.full((batch, STEPS), 0.04),
        damping=0 * errors,
        speed_ratio=tile(np.max(np.abs(qd) / np.asarray(exp.robot.qd_max), axis=-1)),
    )
    return exp, res


def test_demo_writes_every_figure_and_the_animation(tmp_path):
    results = {
        ("rectilinear", "euler"): _stand_in(paper.rectilinear()),
        ("rectilinear", "rk4"): _stand_in(paper.rectilinear()),
        ("curvilinear", "euler"): _stand_in(paper.curvilinear()),
        ("through_shoulder", "euler"): _stand_in(paper.through_shoulder()),
    }
    out = tmp_path / "new" / "figures"  # created, parents too
    written = _demo.write_figures(results, out)
    names = sorted(p.name for p in written)
    assert names == sorted(
        [
            "fig4b_configurations.png",
            "fig4c_joint_angles.png",
            "fig4d_joint_velocities.png",
            "fig4e_errors.png",
            "fig5_errors.png",
            "fig6_wrist_path.png",
            "rectilinear.gif",
        ]
    )
    assert sorted(p.name for p in out.iterdir()) == names  # no temporary file left behind
    for path in written:
        with Image.open(path) as image:
            assert image.width > 300 and image.height > 200
            if path.suffix == ".gif":
                assert image.n_frames == 3  # steps 0, 30 and 60: the demo draws every 30th


def test_demo_takes_an_output_folder():
    args = build_parser().parse_args(["demo", "--out", "somewhere", "--n", "10"])
    assert args.out == "somewhere" and args.n == 10
    assert build_parser().parse_args(["demo"]).out == "figures"
