"""The interactive view (`cobot_ik.view`): drawn in a real browser (headless Chromium, Debian's
`chromium` and `chromium-driver`, driven by Selenium), unreachable targets reported, a tracked
path played, the server on 127.0.0.1, and the `cobot-ik view` command."""

import io
import os
import socket
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pybullet_data
import pytest
import viser
from PIL import Image

import cobot_ik as ck
from cobot_ik import view
from cobot_ik.command import _write
from cobot_ik.figures import _view_scene as scene
from cobot_ik.figures._view_meshes import file_meshes
from cobot_ik.files._chain import quaternion

from helpers import headless_chromium

ROBOT = ck.IIWA14


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def shown():
    v = view.show(ROBOT, port=free_port())
    yield v
    v.close()


def browser():
    driver = headless_chromium()
    if driver is None:
        pytest.skip("no browser: install Debian's chromium and chromium-driver (.ci/run does)")
    return driver


def screenshot(driver) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(driver.get_screenshot_as_png())).convert("RGB"), float)


def settled(driver, before=None, seconds: float = 120.0) -> np.ndarray:
    """A screenshot once two in a row, a second apart, are the same (and differ from `before`,
    when given): the scene has arrived and stopped moving."""
    last, start = screenshot(driver), time.perf_counter()
    while time.perf_counter() - start < seconds:
        time.sleep(1.0)
        image = screenshot(driver)
        if np.array_equal(image, last) and (before is None or changed(image, before) > 0.002):
            return image
        last = image
    raise AssertionError("the page did not settle")


def changed(a: np.ndarray, b: np.ndarray) -> float:
    """The share of pixels that differ visibly."""
    return float(np.mean(np.abs(a - b).sum(axis=-1) > 30))


def test_the_arm_is_drawn_in_a_browser_and_follows_the_swivel_slider(shown):
    driver = browser()
    try:
        driver.get(shown.url)
        first = settled(driver)
        # not blank: the orange links are there, away from the white background
        orange = (first[..., 0] > 180) & (first[..., 1] > 80) & (first[..., 1] < 160)
        orange &= first[..., 2] < 90
        assert orange.mean() > 0.002, "no arm on the page"
        assert first.std() > 10
        shown.set_swivel(shown.swivel + 1.2)  # the server's API, as the slider does
        second = settled(driver, before=first)
        assert changed(first, second) > 0.005
    finally:
        driver.quit()


def test_an_unreachable_target_names_the_failure_and_the_view_goes_on(shown):
    q, T = shown.q.copy(), shown.T.copy()
    far = T.copy()
    far[:3, 3] = [3.0, 0.0, 0.5]  # m, out of reach
    shown.set_target(far)
    assert not shown.ok and "UNREACHABLE_FAR" in shown.status
    np.testing.assert_array_equal(shown.q, q)  # the arm stays at its last solution
    near = T.copy()
    near[:3, 3] += [0.02, -0.03, 0.01]
    shown.set_target(near)
    assert shown.ok and shown.status == "ok"
    np.testing.assert_allclose(ck.fk(ROBOT, shown.q), near, atol=1e-9)
    shown.set_mode("nearest")  # a step of 1 mm: the nearest configuration is a small step
    here, branch = shown.q.copy(), shown.branch
    step = near.copy()
    step[:3, 3] += [0.001, 0.0, 0.0]
    shown.set_target(step)
    assert shown.ok and shown.branch == branch
    assert np.abs(shown.q - here).max() < 0.05
    with pytest.raises(ValueError, match="mode must be one of limits, nearest"):
        shown.set_mode("fastest")
    with pytest.raises(ValueError, match=r"branch must be in 0\.\.7"):
        shown.set_branch(8)
    with pytest.raises(ValueError):
        shown.set_target(np.full((4, 4), np.nan))
    shown.set_mode("limits")
    shown.set_branch((shown.branch + 1) % 8)  # the view still answers
    assert shown.status


def test_a_dragged_target_is_solved_even_while_the_view_warms_up():
    """The target handle moved as the browser moves it (a quaternion not quite of unit length):
    solved at once, or, while the warm-up thread holds the solver, as soon as it is done."""
    v = view.show(ROBOT, port=free_port())
    try:
        T = v.T.copy()
        T[:3, 3] += [0.03, -0.02, 0.01]
        v._target.position = T[:3, 3]
        v._target.wxyz = 1.001 * quaternion(T[:3, :3])
        v._dragged()
        deadline = time.perf_counter() + 300
        while not np.allclose(v.T, T, rtol=0, atol=1e-12) and time.perf_counter() < deadline:
            time.sleep(0.2)
        np.testing.assert_allclose(v.T, T, rtol=0, atol=1e-12)
        assert v.status == "ok"
        np.testing.assert_allclose(ck.fk(ROBOT, v.q), T, rtol=0, atol=1e-12)
    finally:
        v.close()


def test_the_scene_shows_the_elbow_circle_and_the_hinges_of_the_branches_that_reach():
    """What a redraw draws, against `ik` and `jacobian` one angle and branch at a time."""
    q = np.asarray(view.home(ROBOT)) + np.array([0.3, 0.2, -0.4, 0.3, 0.5, -0.2, 0.6])
    # (the swivel angle a Python float, as the view passes it: the view's compiled program)
    T, swivel, branch = ck.fk(ROBOT, q), float(ck.swivel_of(ROBOT, q)), int(ck.branch_of(ROBOT, q))
    now = scene.scene(ROBOT, q, T, swivel, branch)
    arm, hinges, elbow, feasible, ghosts, ghosts_ok = (np.asarray(x) for x in now)
    np.testing.assert_allclose(arm[-1], np.asarray(T)[:3, 3], atol=1e-12)  # the tip on the target
    shoulder, wrist = arm[1], arm[3]
    np.testing.assert_allclose(np.linalg.norm(elbow - shoulder, axis=-1), float(ROBOT.d3))
    np.testing.assert_allclose(np.linalg.norm(elbow - wrist, axis=-1), float(ROBOT.d5))
    theta = np.linspace(-np.pi, np.pi, scene.CIRCLE, endpoint=False)
    each = np.array([bool(ck.ik(ROBOT, T, th, branch).ok) for th in theta[::10]])
    np.testing.assert_array_equal(feasible[::10], each)
    length = scene.HINGE * float(ROBOT.d3 + ROBOT.d5)
    arrow = hinges[:, 1] - hinges[:, 0]
    assert ghosts_ok[branch] and ghosts_ok.sum() >= 2  # (the pose is chosen so)
    for b in range(8):
        sol = ck.ik(ROBOT, T, swivel, b)
        assert bool(ghosts_ok[b]) == bool(sol.ok)
        if not bool(sol.ok):
            continue
        # every branch's hinges start at the arm's shoulder, elbow and wrist centre ...
        np.testing.assert_allclose(ghosts[b, :, 0], arm[1:4], atol=1e-12)
        # ... along the axes of joints 2, 4 and 6 ...
        axes = np.asarray(ck.jacobian(ROBOT, sol.q))[3:, [1, 3, 5]].T
        ticks = ghosts[b, :, 1] - ghosts[b, :, 0]
        np.testing.assert_allclose(np.abs(np.sum(ticks * axes, axis=-1)), length, rtol=1e-12)
        # ... and a hinge points the other way exactly where the branch flips its sign
        flipped = [bool((b ^ branch) >> k & 1) for k in (2, 1, 0)]
        assert (np.sum(ticks * arrow, axis=-1) < 0).tolist() == flipped
    # the grey ticks: where another reaching branch's hinge differs from the arm's
    segments = scene.ghost_segments(ghosts, ghosts_ok & (np.arange(8) != branch), hinges, arm[0])
    drawn = np.any(segments != arm[0], axis=(-2, -1)).reshape(8, 3)
    expected = [[ghosts_ok[b] and bool((b ^ branch) >> k & 1) for k in (2, 1, 0)] for b in range(8)]
    np.testing.assert_array_equal(drawn, expected)


def test_the_server_listens_on_localhost_only(shown):
    assert shown.url.startswith("http://127.0.0.1:")
    port = int(shown.url.rsplit(":", 1)[1])
    with urllib.request.urlopen(shown.url, timeout=30) as page:
        assert page.status == 200 and b"<html" in page.read(2000).lower()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # this machine's other address
        s.connect(("10.255.255.255", 1))
        other = s.getsockname()[0]
    if other != "127.0.0.1":
        with pytest.raises(OSError), socket.create_connection((other, port), timeout=2):
            pass


def test_a_tracked_path_plays(tmp_path):
    """A file of `cobot-ik track` (here written from a joint motion) played by its samples."""
    t = np.linspace(0.0, 1.0, 11)
    q = view.home(ROBOT) + np.outer(t, [0.2, -0.1, 0.1, 0.2, -0.2, 0.1, 0.3])
    fields = {"t": t, "q": q, "qd": np.zeros_like(q)}
    for key in ("position_error", "rotation_error", "wrist_error", "manipulability"):
        fields[key] = np.linspace(0, 1e-6, 11)
    fields["speed_ratio"] = np.zeros(11)
    for suffix in (".npz", ".csv"):
        _write.write_track(tmp_path / f"track{suffix}", fields)
        loaded = view.load_track(tmp_path / f"track{suffix}")
        np.testing.assert_allclose(loaded["q"], q, rtol=0, atol=1e-15)
    v = view.show(ROBOT, result=tmp_path / "track.npz", port=free_port())
    try:
        np.testing.assert_allclose(v.q, q[0])
        v.set_time(7)
        np.testing.assert_allclose(v.q, q[7])
        assert v.status.startswith("t = 0.700 s") and "position error 7.00e-07" in v.status
        v.set_time(99)  # clipped to the last sample
        np.testing.assert_allclose(v.q, q[-1])
    finally:
        v.close()
    with pytest.raises(ValueError, match=r"use the \.npz or \.csv"):
        view.load_track(tmp_path / "track.txt")


TOOL = (
    '<joint name="tool_joint" type="fixed"><parent link="lbr_iiwa_link_7"/><child link="tool"/>'
    '<origin xyz="0 0 0.05"/></joint><link name="tool"/></robot>'
)


@pytest.mark.parametrize("suffix", [".urdf", ".xml"])
def test_a_urdfs_meshes_are_posed_by_the_files_kinematics(tmp_path, suffix):
    """pybullet's iiwa URDF with its OBJ meshes: every mesh read, and the tip link where `fk`
    puts the tool, at random configurations. As .xml too, with a tool link on a fixed joint:
    read as the URDF it is (its root element), as `--robot FILE` reads it, not as MJCF."""
    folder = os.path.join(pybullet_data.getDataPath(), "kuka_iiwa")
    path, tip = os.path.join(folder, "model.urdf"), None
    if suffix == ".xml":
        with open(path) as f:
            text = f.read().replace("</robot>", TOOL)
        path, tip = tmp_path / "model.xml", "tool"
        path.write_text(text)
        (tmp_path / "meshes").symlink_to(os.path.join(folder, "meshes"))
    described = ck.descriptions.read_urdf(path, tip_link=tip)
    assert described.tip == (tip or "lbr_iiwa_link_7")
    server = viser.ViserServer(port=free_port(), verbose=False)
    try:
        meshes = file_meshes(server, path, tip)
        assert meshes.count == 8  # link_0 .. link_7
        for q in np.random.default_rng(1).uniform(-2.0, 2.0, (5, 7)):
            meshes.update(q)
            np.testing.assert_allclose(
                meshes.pose(described.tip), ck.fk(described.robot, q), atol=1e-9
            )
    finally:
        server.stop()


OBJ = "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"


def test_an_mjcf_files_visual_geoms_follow_the_arm_and_missing_meshes_fall_back(tmp_path):
    """An MJCF with a mesh, a box, a capsule (visual, groups 0-2) and a collision geom (group
    3, not drawn); then the same file without its mesh file: capsules, and the reason."""
    text = ck.descriptions.to_mjcf(ROBOT).replace(
        "<worldbody>", '<asset><mesh name="tetra" file="tetra.obj"/></asset><worldbody>'
    )
    geoms = {
        "link_2": '<geom type="box" size="0.05 0.05 0.1" group="1" contype="0" conaffinity="0"/>',
        "link_4": '<geom type="capsule" size="0.06 0.1" group="2" rgba="1 0.5 0 1"/>'
        '<geom type="sphere" size="0.08" group="3"/>',
        "link_7": '<geom type="mesh" mesh="tetra" group="2"/>',
    }
    for body, xml in geoms.items():
        head = f'<body name="{body}"'
        start = text.index(head)
        end = text.index("/>", text.index("<joint", start)) + 2
        text = text[:end] + xml + text[end:]
    (tmp_path / "arm.xml").write_text(text)
    (tmp_path / "tetra.obj").write_text(OBJ)
    robot = ck.Robot.from_mjcf(tmp_path / "arm.xml", tip="tool")
    v = view.show(robot, file=tmp_path / "arm.xml", tip="tool", port=free_port())
    try:
        assert v.meshes is not None and v.meshes.count == 3
        v.set_swivel(0.4)
        flange = v.meshes.pose("link_7") @ np.array(
            [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.126], [0, 0, 0, 1.0]]
        )
        np.testing.assert_allclose(flange, ck.fk(robot, v.q), atol=1e-9)
    finally:
        v.close()
    (tmp_path / "tetra.obj").unlink()
    v = view.show(robot, file=tmp_path / "arm.xml", tip="tool", port=free_port())
    try:
        assert v.meshes is None and "tetra.obj" in v.meshes_note
        assert v.meshes_note in v._status.content  # (the status line says it)
    finally:
        v.close()


def test_the_command_serves_the_view():
    port = free_port()
    command = [sys.executable, "-m", "cobot_ik.cli", "view", "--robot", "iiwa14"]
    command += ["--port", str(port)]
    with subprocess.Popen(command, stdout=subprocess.PIPE, text=True, env=dict(os.environ)) as p:
        try:
            line = p.stdout.readline()
            assert line.startswith(f"cobot-ik view: http://127.0.0.1:{port}"), line
            with urllib.request.urlopen(f"http://127.0.0.1:{port}", timeout=30) as page:
                assert page.status == 200
        finally:
            p.terminate()
            p.wait(timeout=60)
