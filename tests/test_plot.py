"""The figures of `cobot_ik.plot`: what they draw, checked on the drawn artists' data.

Only `matplotlib.figure.Figure` is used (no pyplot), so no GUI backend is needed. The 3-D
functions share one compiled `link_frames` (fixed-size blocks, the robot's static name
replaced); the checks against the library use few, small compilations to keep this file fast.
"""

import io
import os

import jax
import numpy as np
import pytest
from matplotlib import colormaps
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.figure import Figure
from PIL import Image

import cobot_ik as ck
from cobot_ik import plot
from cobot_ik.figures import _arm3d, _plot3d

from helpers import make_random_robot

jax.config.update("jax_enable_x64", True)

RANDOM = make_random_robot()  # base and tool not the identity
ROBOTS = {"paper": ck.PAPER_ARM, "random": RANDOM}


def _lines(ax, gid: str) -> list:
    return [line for line in ax.lines if line.get_gid() == gid]


def _render(fig: Figure) -> None:
    """Draw the figure to PNG (draw-time warnings fail the test: filterwarnings = error)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=40)
    assert buf.getvalue()[:8] == b"\x89PNG\r\n\x1a\n"


def _xyz(line) -> np.ndarray:
    """`(m, 3)` vertices of a 3-D line."""
    return np.stack([np.asarray(c, float) for c in line.get_data_3d()], axis=-1)


def _smooth_q(n: int, seed: int = 0) -> np.ndarray:
    """`(n, 7)` a smooth joint path away from the singularities."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, n)[:, None]
    start, delta = rng.uniform(-1, 1, 7), rng.uniform(-0.8, 0.8, 7)
    start[3] = -1.2  # elbow bent
    return start + s * delta


def _planar_q(robot: ck.Robot, t: np.ndarray, t_cross: float, omega: float = 0.4):
    """`(n, 7)` q whose wrist centre passes through the z0 axis of frame 0 at `t_cross`.

    With DH angles t3 = 0 the arm is planar: O5 - O2 has the horizontal part
    `d3 sin t2 + d5 sin(t2 + t4)` (along (c1, s1)), zero at `t2 = π - atan2(d5 s4, d3 + d5 c4)`
    (the wrist above the shoulder).
    """
    d3, d5, t4 = float(robot.d3), float(robot.d5), 1.1
    t2_star = np.pi - np.arctan2(d5 * np.sin(t4), d3 + d5 * np.cos(t4))
    theta = np.tile([0.4, 0.0, 0.0, t4, 0.3, 0.5, 0.2], (t.size, 1))
    theta[:, 1] = t2_star + omega * (t - t_cross)
    return (theta - np.asarray(robot.offset)) * np.asarray(robot.sign)


# --------------------------------------------------------------------------- robot_skeleton


def test_skeleton_vertices_are_the_link_origins():
    robot = RANDOM
    q = _smooth_q(3, seed=1)
    fig = plot.robot_skeleton(robot, q)
    assert isinstance(fig, Figure)
    (ax,) = fig.axes
    frames = np.asarray(ck.link_frames(robot, q))
    links = _lines(ax, "links")
    assert len(links) == 3  # k configurations overlaid
    alphas = [line.get_alpha() for line in links]
    assert alphas == sorted(alphas) and alphas[-1] == 1.0 and alphas[0] < 0.5  # fading
    d = [float(getattr(robot, k)) for k in ("d3", "d5", "d7")]
    for i, line in enumerate(links):
        pts = _xyz(line)
        expected = [np.asarray(robot.base)[:3, 3]] + [frames[i, k, :3, 3] for k in (0, 2, 4, 6)]
        np.testing.assert_allclose(pts, np.stack(expected), atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(np.diff(pts[1:], axis=0), axis=1), d)
    # The joints O2, O3, O5, O7 are dotted; the flange axes start at O7 along x7, y7, z7.
    np.testing.assert_allclose(_xyz(_lines(ax, "joints")[-1]), _xyz(links[-1])[1:], atol=1e-12)
    for k, name in enumerate("xyz"):
        seg = _xyz(_lines(ax, f"flange {name}")[-1])
        np.testing.assert_allclose(seg[0], frames[-1, 6, :3, 3], atol=1e-12)
        direction = (seg[1] - seg[0]) / np.linalg.norm(seg[1] - seg[0])
        np.testing.assert_allclose(direction, frames[-1, 6, :3, k], atol=1e-12)
        assert _lines(ax, f"flange {name}")[-1].get_color() == _arm3d.AXIS_COLORS[k]
    # The tool (not the identity here) ends at T_7 · tool.
    tool_end = _xyz(_lines(ax, "tool")[-1])[-1]
    np.testing.assert_allclose(tool_end, (frames[-1, 6] @ np.asarray(robot.tool))[:3, 3])


@pytest.mark.parametrize("name", list(ROBOTS))
def test_elbow_circle_is_the_set_of_elbows(name):
    robot = ROBOTS[name]
    q = _smooth_q(1, seed=2)[0]
    ax = plot.robot_skeleton(robot, q).axes[0]
    _, o2, o3, o5, _ = _xyz(_lines(ax, "links")[0])
    (circle,) = _lines(ax, "elbow circle")
    ring = _xyz(circle)
    d3, d5 = float(robot.d3), float(robot.d5)
    # Every point is an elbow for this wrist centre: d3 from the shoulder, d5 from the wrist.
    np.testing.assert_allclose(np.linalg.norm(ring - o2, axis=1), d3, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(ring - o5, axis=1), d5, atol=1e-9)
    # The configuration's own elbow lies on it: in its plane (normal n2), at its radius.
    np.testing.assert_allclose(ring[0], ring[-1], atol=1e-12)  # closed, θ from -π to π
    centre = ring[:-1].mean(axis=0)
    radius = np.linalg.norm(ring[0] - centre)
    n2 = (o5 - o2) / np.linalg.norm(o5 - o2)
    assert abs(np.dot(o3 - centre, n2)) < 1e-9
    assert abs(np.linalg.norm(o3 - centre) - radius) < 1e-9
    # The middle point is θ = 0: along n1 = n2 × z0 (z0 the base's z axis).
    n1 = np.cross(n2, np.asarray(robot.base)[:3, 2])
    n1 /= np.linalg.norm(n1)
    middle = ring[(len(ring) - 1) // 2]
    np.testing.assert_allclose((middle - centre) / radius, n1, atol=1e-9)
    # No circle when not asked for.
    assert not _lines(plot.robot_skeleton(robot, q, elbow_circle=False).axes[0], "elbow circle")


def test_skeleton_has_equal_scale_and_shows_everything():
    robot = ck.PAPER_ARM
    fig = plot.robot_skeleton(robot, _smooth_q(1)[0], title="one")
    _render(fig)
    ax = fig.axes[0]
    limits = np.array([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()])
    spans = limits[:, 1] - limits[:, 0]
    box = np.asarray(ax.get_box_aspect())
    np.testing.assert_allclose(box / box.max(), spans / spans.max(), rtol=1e-9)
    pts = np.concatenate([_xyz(line) for line in ax.lines])
    assert np.all((pts >= limits[:, 0]) & (pts <= limits[:, 1]))
    assert ax.get_title() == "one" and ax.get_zlabel() == "z (m)"


def test_skeleton_into_given_axes_and_bad_input():
    robot = ck.PAPER_ARM
    fig = Figure()
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    assert plot.robot_skeleton(robot, np.zeros(7), ax=ax3, label="zero") is fig
    assert len(_lines(ax3, "links")) == 1 and ax3.get_legend() is not None
    with pytest.raises(ValueError, match="ax must be 3-D"):
        plot.robot_skeleton(robot, np.zeros(7), ax=fig.add_subplot(1, 2, 2))
    for bad in (np.zeros(6), np.zeros((2, 3, 7)), np.zeros((2, 4))):
        with pytest.raises(ValueError, match=r"^q must have shape"):
            plot.robot_skeleton(robot, bad)
    with pytest.raises(ValueError, match="q must be finite"):
        plot.robot_skeleton(robot, np.full(7, np.nan))


# --------------------------------------------------------------------------- configurations


def test_configurations_draws_count_skeletons_and_the_trace():
    robot = ck.PAPER_ARM  # tool = identity: the trace is the flange O7
    q, t = _smooth_q(50), np.linspace(0.0, 2.0, 50)
    path = np.column_stack([np.linspace(0, 0.5, 7), np.zeros(7), np.full(7, 0.4)])
    fig = plot.configurations(robot, q, count=5, t=t, path_points=path, title="path")
    _render(fig)
    ax = fig.axes[0]
    links = _lines(ax, "links")
    assert len(links) == 5
    (trace,) = _lines(ax, "trace")
    assert _xyz(trace).shape == (50, 3)
    drawn = np.round(np.linspace(0, 49, 5)).astype(int)
    np.testing.assert_allclose(_xyz(trace)[drawn], [_xyz(line)[-1] for line in links])
    # Coloured by time: the colours are viridis at t, and the colour bar says t (s).
    bar = fig.axes[1]
    assert bar.get_ylabel() == "t (s)"
    colours = np.array([line.get_color() for line in links])
    np.testing.assert_allclose(colours, colormaps["viridis"](t[drawn] / t[-1]), atol=1e-12)
    (desired,) = _lines(ax, "desired path")
    assert desired.get_linestyle() == "--"
    np.testing.assert_allclose(_xyz(desired), path)
    # every: steps 0, 10, ..., 40 and the last.
    ax = plot.configurations(robot, q, every=10).axes[0]
    assert len(_lines(ax, "links")) == 6
    np.testing.assert_allclose(_xyz(_lines(ax, "links")[-1])[-1], _xyz(trace)[-1])


def test_configurations_bad_input():
    robot, q = ck.PAPER_ARM, _smooth_q(10)
    with pytest.raises(ValueError, match="q must have shape"):
        plot.configurations(robot, q[0])
    with pytest.raises(ValueError, match="path_points must have shape"):
        plot.configurations(robot, q, path_points=np.zeros((4, 2)))
    with pytest.raises(ValueError, match="every must be"):
        plot.configurations(robot, q, every=0)
    with pytest.raises(ValueError, match=r"t must have shape \(10,\)"):
        plot.configurations(robot, q, t=np.zeros(9))


# --------------------------------------------------------------------------- tracking_errors


def test_tracking_errors_one_curve_log_scale_floor_and_bound():
    t = np.linspace(0.0, 3.0, 31)
    pos = 1e-7 * (1 + np.sin(t)) ** 2
    pos[0] = 0.0
    rot = np.full(31, 3e-12)
    fig = plot.tracking_errors(t, pos, rot, bound=2.5e-6, title="errors")
    _render(fig)
    top, bottom = fig.axes
    assert top.get_yscale() == "log" and bottom.get_yscale() == "log"
    assert top.get_ylabel() == "position error (m)"
    assert bottom.get_ylabel() == "rotation error (rad)"
    (curve,) = [line for line in top.lines if line.get_gid() == "error"]
    y = np.asarray(curve.get_ydata())
    assert y[0] == plot.ERROR_FLOOR  # the zero, clipped onto the log axis
    np.testing.assert_array_equal(y[1:], pos[1:])
    assert "drawn at 1e-16" in top.get_title(loc="right")  # and said so
    assert bottom.get_title(loc="right") == ""  # nothing clipped there
    (bound,) = [line for line in top.lines if line.get_gid() == "bound"]
    assert np.all(np.asarray(bound.get_ydata()) == 2.5e-6)
    assert not [line for line in bottom.lines if line.get_gid() == "bound"]
    # Position only: one panel.
    assert len(plot.tracking_errors(t, pos).axes) == 1


def test_tracking_errors_batch_band():
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 20)
    pos = 10.0 ** rng.uniform(-9, -6, (5, 20))
    fig = plot.tracking_errors(t, pos, pos * 1e-3, labels=["perturbed"])
    _render(fig)
    for ax, e in zip(fig.axes, (pos, pos * 1e-3), strict=True):
        (median,) = [line for line in ax.lines if line.get_gid() == "median"]
        np.testing.assert_allclose(median.get_ydata(), np.median(e, axis=0))
        (band,) = [c for c in ax.collections if c.get_gid() == "band"]
        y = band.get_paths()[0].vertices[:, 1]
        np.testing.assert_allclose([y.min(), y.max()], [e.min(), e.max()])
        assert "perturbed: median" in ax.get_legend_handles_labels()[1]
    ax = plot.tracking_errors(t, pos, band=False).axes[0]
    assert len([line for line in ax.lines if line.get_gid() == "error"]) == 5
    # Into given axes.
    fig = Figure()
    axes = fig.subplots(2)
    assert plot.tracking_errors(t, pos, pos, ax=axes) is fig


def test_tracking_errors_bad_shapes():
    t = np.linspace(0.0, 1.0, 10)
    with pytest.raises(ValueError, match="position_error must have shape"):
        plot.tracking_errors(t, np.zeros(11))
    with pytest.raises(ValueError, match="position_error must have shape"):
        plot.tracking_errors(t, np.zeros((2, 3, 10)))
    with pytest.raises(ValueError, match="rotation_error must have shape"):
        plot.tracking_errors(t, np.zeros(10), np.zeros(9))
    with pytest.raises(ValueError, match="rotation_error must have the shape"):
        plot.tracking_errors(t, np.zeros((2, 10)), np.zeros((3, 10)))
    with pytest.raises(ValueError, match="t must have shape"):
        plot.tracking_errors(np.zeros((2, 5)), np.zeros(10))
    with pytest.raises(ValueError, match="labels must hold"):
        plot.tracking_errors(t, np.zeros((2, 10)), band=False, labels=["a"])
    with pytest.raises(ValueError, match="ax must hold 2"):
        plot.tracking_errors(t, np.zeros(10), np.zeros(10), ax=Figure().subplots())


# --------------------------------------------------------------------------- wrist_path


def test_wrist_path_marks_the_crossing_between_samples():
    robot = RANDOM  # a tilted base: O5 is shown in frame 0, where the axis is x5 = y5 = 0
    t = np.linspace(0.0, 3.1, 20)  # 1.5 s is not a sample; the nearest is 0.03 s away
    q = _planar_q(robot, t, t_cross=1.5)
    base = np.asarray(robot.base)
    r5 = (np.asarray(ck.wrist_center(robot, q[:, :4])) - base[:3, 3]) @ base[:3, :3]
    assert np.min(np.abs(t - 1.5)) > 0.03
    fig = plot.wrist_path(robot, t, q, title="through the shoulder")
    _render(fig)
    left, right = fig.axes
    for j, name in enumerate("xyz"):
        (line,) = _lines(left, f"{name}5")
        np.testing.assert_allclose(line.get_ydata(), r5[:, j], atol=1e-12)
    (crossing,) = _lines(left, "crossing")
    t_cross = np.asarray(crossing.get_xdata(), float)
    np.testing.assert_allclose(t_cross, 1.5, atol=1e-3)
    (dots,) = _lines(left, "crossing points")
    np.testing.assert_allclose(dots.get_ydata(), 0.0, atol=1e-4)  # x5 = y5 = 0 there
    np.testing.assert_allclose(_lines(right, "top view")[0].get_xydata(), r5[:, :2], atol=1e-12)
    np.testing.assert_allclose(_lines(right, "z0 axis")[0].get_xydata(), [[0.0, 0.0]])
    (closest,) = _lines(right, "closest")
    assert np.linalg.norm(closest.get_xydata()) < 1e-4
    assert fig.get_suptitle() == "through the shoulder"


def test_wrist_path_bad_input():
    t = np.linspace(0.0, 1.0, 5)
    with pytest.raises(ValueError, match=r"q must have shape \(5, 7\)"):
        plot.wrist_path(ck.PAPER_ARM, t, np.zeros((4, 7)))
    with pytest.raises(ValueError, match="t must have shape"):
        plot.wrist_path(ck.PAPER_ARM, t[:1], np.zeros((1, 7)))
    with pytest.raises(ValueError, match="ax must be a sequence of 2"):
        plot.wrist_path(ck.PAPER_ARM, t, np.zeros((5, 7)), ax=[Figure().subplots()])


# --------------------------------------------------------------------------- animate


def test_animate_writes_a_gif_atomically(tmp_path):
    robot = ck.PAPER_ARM
    q, t = _smooth_q(41), np.linspace(0.0, 0.4, 41)
    target = tmp_path / "arm.gif"
    anim = plot.animate(robot, q, target, t=t, every=5, dpi=30, path_points=q[:, :3] * 0.1)
    assert isinstance(anim, FuncAnimation)
    assert os.listdir(tmp_path) == ["arm.gif"]  # no temporary file left
    with Image.open(target) as im:
        assert im.n_frames == 9  # steps 0, 5, ..., 40
        assert im.size == (round(6.4 * 30), round(5.6 * 30))
    # The artists were moved to the last frame: the skeleton at step 40, the trace complete.
    ax = anim._fig.axes[0]
    (trace,) = _lines(ax, "trace")
    assert _xyz(trace).shape == (41, 3)
    np.testing.assert_allclose(_xyz(_lines(ax, "links")[0])[-1], _xyz(trace)[-1])
    assert ax.texts[0].get_text() == "t = 0.400 s"


def test_animate_bounds_the_frame_count(tmp_path, monkeypatch):
    monkeypatch.setattr(_plot3d, "MAX_FRAMES", 12)
    target = tmp_path / "coarse.gif"
    plot.animate(ck.PAPER_ARM, _smooth_q(100), target, every=1, dpi=20, elbow_circle=False)
    with Image.open(target) as im:
        assert im.n_frames == 11  # every raised to 10: steps 0, 10, ..., 90 and 99


def test_animate_failure_leaves_no_file(tmp_path, monkeypatch):
    target = tmp_path / "arm.gif"
    target.write_bytes(b"old")
    grabbed = []
    grab = PillowWriter.grab_frame

    def grab_then_fail(self, **kwargs):  # two frames, then a failure
        grabbed.append(1)
        if len(grabbed) == 3:
            raise RuntimeError("disk full")
        grab(self, **kwargs)

    monkeypatch.setattr(PillowWriter, "grab_frame", grab_then_fail)
    with pytest.raises(RuntimeError, match="disk full"):
        plot.animate(ck.PAPER_ARM, _smooth_q(10), target, dpi=20)
    assert os.listdir(tmp_path) == ["arm.gif"] and target.read_bytes() == b"old"


def test_animate_bad_input():
    q = _smooth_q(10)
    with pytest.raises(ValueError, match="q must have shape"):
        plot.animate(ck.PAPER_ARM, q[:, :6])
    with pytest.raises(ValueError, match="every must be"):
        plot.animate(ck.PAPER_ARM, q, every=0)
    with pytest.raises(ValueError, match="fps must be positive"):
        plot.animate(ck.PAPER_ARM, q, fps=0)
    with pytest.raises(ValueError, match="path_points must have shape"):
        plot.animate(ck.PAPER_ARM, q, path_points=np.zeros(3))


def test_public_names():
    for name in plot.__all__:
        assert getattr(plot, name) is not None
    new = {"robot_skeleton", "configurations", "tracking_errors", "wrist_path", "animate"}
    assert new <= set(plot.__all__)


def test_retimed_draws_the_speed_under_its_limit_curves():
    """`plot.retimed`: ṡ(s) never above the curve of both limits (TOPP-RA's maximum velocity
    curve), which is never above the velocity curve; the joint ratios at most 1."""
    u = np.linspace(0.0, 1.0, 101)
    q = 0.5 * np.sin(np.pi * u)[:, None] * np.linspace(1.0, 2.0, 7) + 0.1 * u[:, None]
    qd_max, qdd_max = np.asarray(ck.IIWA14.qd_max), np.full(7, 4.0)
    r = ck.retime(ck.IIWA14, np.stack([q, 0.5 * q]), qd_max=qd_max, qdd_max=qdd_max)
    fig = plot.retimed(r, qd_max, qdd_max, index=(1,), title="retimed")
    ax_s, ax_v, ax_a = fig.axes[:3]
    velocity, both, speed = (np.asarray(line.get_ydata()) for line in ax_s.lines[:3])
    np.testing.assert_allclose(speed, np.asarray(r.sd[1]))
    assert np.all(speed <= both * (1 + 1e-9)) and np.all(both <= velocity * (1 + 1e-9))
    assert len(ax_v.lines) == 8 and len(ax_a.lines) == 8  # 7 joints and the limit
    for ax in (ax_v, ax_a):
        for line in ax.lines[:7]:
            assert np.max(line.get_ydata()) <= 1 + 1e-6
    assert fig._suptitle.get_text() == "retimed"
    fig.savefig(io.BytesIO(), format="png")
