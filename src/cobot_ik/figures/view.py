"""An interactive 3-D view of an arm in the browser, on viser (the `view` extra:
`pip install 'cobot-ik[view]'`).

    view = ck.view.show(ck.IIWA14)          # returns at once; open view.url
    view = ck.view.show(robot, result=res)  # with a tracked path to play
    $ cobot-ik view --robot iiwa14          # the same from the command line, until Ctrl-C

What it shows and lets you change:

- the arm at the current configuration (the visual meshes of its URDF or MJCF file when given
  `file=`, else links as capsules between the joint centres), and a target frame to drag: each
  move is solved with `solve`, by the joint-limit cost (`limits`) or nearest to the current
  configuration (`nearest`); where it has no solution the status says why (`describe`) and
  the arm stays where it was;
- a swivel slider and a branch selector (the arm then follows `ik` at that angle and branch),
  the elbow circle coloured by `feasible_swivel` (green: in the limits on this branch), the
  hinge axes of joints 2, 4 and 6 as ticks (the arm's in blue; in grey, where another branch
  at the same angle reaches the target, the way its hinge points: the branches share the joint
  centres and differ in these), the joint values against their limits;
- with a `TrackResult` (or the .npz / .csv file of `cobot-ik track`): a time slider that plays
  it, the wrist centre's trace and the tracking error at that time.

The server listens on 127.0.0.1 (this machine only) unless another host is asked for. Every
change the browser makes is also a method (`set_target`, `set_swivel`, `set_branch`,
`set_mode`, `set_time`), for notebooks, scripts and tests.
"""

from __future__ import annotations

import contextlib
import io
import threading
import time
from pathlib import Path

import numpy as np

from ..arm.analytic import branch_of, ik, ik_all, swivel_of
from ..arm.kinematics import fk, wrist_center
from ..arm.robot import Robot, batch_shape
from ..arm.status import describe
from ..choice.swivel import solve
from ..files._chain import quaternion, quaternion_matrix
from ..objectives import Nearest, limit_cost
from . import _view_scene as scene
from ._view_meshes import file_meshes

__all__ = ["MODES", "View", "home", "load_track", "show"]

MODES = ("limits", "nearest")
"""How a dragged target is solved: by `limit_cost`, or nearest to the current configuration."""
LINK = (255, 120, 30)
HINGE = (30, 90, 220)
GHOST = (150, 150, 150)


def _viser():
    try:
        import viser
    except ImportError as err:
        raise ImportError("the view needs viser: pip install 'cobot-ik[view]'") from err
    return viser


def load_track(source) -> dict:
    """The fields of a tracked path: a `TrackResult` (its first path where it holds a batch) or
    the .npz or .csv file that `cobot-ik track` writes: `{"t" (n,), "q" (n, 7), and, where there,
    "position_error", "rotation_error", "wrist_error" (n,)}`."""
    if isinstance(source, str | Path):
        path = Path(source)
        if path.suffix.lower() == ".npz":
            with np.load(path) as data:
                fields = {k: np.asarray(data[k]) for k in data.files}
        elif path.suffix.lower() == ".csv":
            table = np.genfromtxt(path, delimiter=",", names=True)
            fields = {name: table[name] for name in table.dtype.names}
            fields["q"] = np.stack([table[f"q{i}"] for i in range(1, 8)], axis=-1)
        else:
            raise ValueError(f"track file {path}: use the .npz or .csv of `cobot-ik track`.")
    else:
        fields = {k: np.asarray(v) for k, v in source._asdict().items()}
    q = np.asarray(fields["q"], dtype=np.float64)
    q = q.reshape(-1, *q.shape[-2:])[0] if q.ndim > 2 else q
    if q.ndim != 2 or q.shape[-1] != 7 or len(q) < 1 or not np.all(np.isfinite(q)):
        raise ValueError(f"a tracked path needs finite q of shape (n, 7), got {q.shape}.")
    out = {"t": np.asarray(fields["t"], dtype=np.float64).reshape(-1)[: len(q)], "q": q}
    for key in ("position_error", "rotation_error", "wrist_error"):
        if key in fields:
            out[key] = np.asarray(fields[key], dtype=np.float64).reshape(-1, len(q))[0]
    return out


def home(robot: Robot) -> np.ndarray:
    """A configuration to start from, `(7,)` rad: the first branch that reaches, inside the
    limits, a flange pose in front of the shoulder at mid reach pointing down (swivel angle 0),
    or else zero clipped to the limits."""
    reach = float(robot.d3 + robot.d5)
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # the tool's z down, in the paper's base frame
    T[:3, 3] = [0.5 * reach, 0.0, float(robot.d1) + 0.1 * reach]
    T = np.asarray(robot.base, dtype=np.float64) @ T @ np.asarray(robot.tool, dtype=np.float64)
    sols = ik_all(robot, T, 0.0)
    for b in range(8):
        if bool(sols.ok[b]):
            return np.asarray(sols.q[b])
    return np.clip(np.zeros(7), robot.q_min, robot.q_max)


class View:
    """A running view (see the module doc); `show` starts one.

    Attributes:
        robot: the arm.
        url: where the browser opens it.
        q: `(7,)` the configuration drawn, rad.
        T: `(4, 4)` the target pose, m.
        swivel, branch: the swivel angle (rad) and branch of `q`.
        ok: whether `q` reaches `T` inside the limits.
        status: what the view says about the last change (e.g. `"ok"`,
            `"no solution: NO_FEASIBLE_SOLUTION"`).
        latency: seconds the last change took to solve and redraw.
        meshes: the robot file's geometry drawn (`_view_meshes.Meshes`), or None (capsules).
        meshes_note: why there are none, where a file was given ("" otherwise).
    """

    def __init__(
        self, robot: Robot, q=None, result=None, *, file=None, tip=None, host="127.0.0.1",
        port=8080,
    ):  # fmt: skip
        viser = _viser()
        if batch_shape(robot) != ():
            raise ValueError(f"the view shows one robot, not a batch {batch_shape(robot)}.")
        self.robot = robot
        self.track = load_track(result) if result is not None else None
        if q is None:
            q = self.track["q"][0] if self.track else home(robot)
        self.q = np.asarray(q, dtype=np.float64).reshape(7)
        self.T = np.asarray(fk(robot, self.q))
        self.swivel, self.branch = float(swivel_of(robot, self.q)), int(branch_of(robot, self.q))
        self.ok, self.status, self.mode, self.latency = True, "ok", MODES[0], 0.0
        self._lock = threading.RLock()
        self._quiet = False  # set while the view moves its own controls
        self._pending = None  # the latest dragged pose, not yet solved
        with contextlib.redirect_stdout(io.StringIO()):  # (viser's banner: `url` says it)
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.url = f"http://{host}:{self.server.get_port()}"
        size = float(robot.d1 + robot.d3 + robot.d5)
        centre = np.asarray(robot.base, dtype=np.float64)[:3, 3] + [0.0, 0.0, 0.4 * size]
        self.server.initial_camera.position = centre + 0.75 * size * np.array([1.0, -1.0, 0.6])
        self.server.initial_camera.look_at = centre
        self.meshes, self.meshes_note = None, ""
        if file is not None:
            try:
                self.meshes = file_meshes(self.server, file, tip)
            except (ValueError, ImportError) as err:
                self.meshes_note = f"drawn as capsules: {' '.join(str(err).split())}"
        self._build()
        self._redraw()
        # `solve` compiles on its first call (tens of seconds): now, not on the first drag
        threading.Thread(target=self._warm, daemon=True).start()

    def _warm(self) -> None:
        """Load (or compile) `solve` for both modes, the mode in use first, each under the lock
        and the drags that came meanwhile solved between the two: a first drag waits for one
        program, not both (on a second run, 0.5-0.9 s after the first frame instead of 1.2-1.8)."""
        modes = {"limits": limit_cost, "nearest": Nearest(self.q)}
        for mode in sorted(modes, key=lambda m: m != self.mode):
            with self._lock:
                solve(self.robot, self.T, modes[mode])
            self._solve_pending()  # (what was dragged meanwhile)

    # --- what the browser and the API change -----------------------------------------------

    def set_target(self, T) -> None:
        """Solve the target pose `T (4, 4)` (as dragging the frame does) and redraw."""
        with self._lock:
            start = time.perf_counter()
            T = np.asarray(T, dtype=np.float64).reshape(4, 4)
            objective = limit_cost if self.mode == "limits" else Nearest(self.q)
            sol = solve(self.robot, T, objective)  # (a bad pose raises here, nothing changed)
            self.T = T
            if bool(sol.ok):
                self.q, self.ok, self.status = np.asarray(sol.q), True, "ok"
                self.swivel, self.branch = float(sol.swivel), int(sol.branch)
            else:
                self.ok = False
                self.status = "no solution: " + ", ".join(describe(int(sol.status)))
                self.status += " (the arm stays at its last solution)"
            self._redraw(start)

    def set_swivel(self, swivel: float) -> None:
        """Move the arm along the elbow circle: `ik` at `swivel` rad on the current branch."""
        with self._lock:
            self.swivel = float(swivel)
            self._follow_ik(time.perf_counter())

    def set_branch(self, branch: int) -> None:
        """Switch to `branch` (0..7) at the current swivel angle."""
        with self._lock:
            if int(branch) not in range(8):
                raise ValueError(f"branch must be in 0..7, got {branch!r}.")
            self.branch = int(branch)
            self._follow_ik(time.perf_counter())

    def set_mode(self, mode: str) -> None:
        """How dragged targets are solved: `"limits"` or `"nearest"` (`MODES`)."""
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}.")
        self.mode = mode

    def set_time(self, index: int) -> None:
        """Show sample `index` of the tracked path."""
        if self.track is None:
            raise ValueError("this view has no tracked path (show(..., result=...)).")
        with self._lock:
            start = time.perf_counter()
            k = int(np.clip(index, 0, len(self.track["q"]) - 1))
            self.q = self.track["q"][k]
            self.T = np.asarray(fk(self.robot, self.q))
            self.swivel = float(swivel_of(self.robot, self.q))
            self.branch = int(branch_of(self.robot, self.q))
            errors = [
                f"{key.replace('_', ' ')} {self.track[key][k]:.2e}"
                for key in ("position_error", "rotation_error")
                if key in self.track
            ]
            self.ok, self.status = True, f"t = {self.track['t'][k]:.3f} s " + ", ".join(errors)
            self._redraw(start)

    def close(self) -> None:
        """Stop the server."""
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()

    # --- drawing ----------------------------------------------------------------------------

    def _follow_ik(self, start: float) -> None:
        sol = ik(self.robot, self.T, self.swivel, self.branch)
        self.ok = bool(sol.ok)
        if np.all(np.isfinite(np.asarray(sol.q))):
            self.q = np.asarray(sol.q)
        flags = ", ".join(describe(int(sol.status)))
        self.status = "ok" if self.ok else f"{flags} (at this swivel angle and branch)"
        self._redraw(start)

    def _build(self) -> None:
        s, gui, robot = self.server.scene, self.server.gui, self.robot
        size = float(robot.d3 + robot.d5)
        self._radius = 0.06 * size
        s.add_grid("/ground", width=2 * size, height=2 * size, cell_size=0.1)
        points = np.asarray(scene.arm_points(robot, self.q))
        self._links = []
        for k, (_, _, length) in enumerate(scene.segment_poses(points)):
            self._links.append(
                s.add_cylinder(f"/arm/link{k}", self._radius, max(length, 1e-6), LINK)
            )
        self._joints = [
            s.add_icosphere(f"/arm/joint{k}", self._radius * 1.15, color=(60, 60, 70))
            for k in range(len(points))
        ]
        for handle in (*self._links, *self._joints):
            handle.visible = self.meshes is None  # (the file's own geometry in their place)

        # the elbow circle and the hinge ticks keep one shape: a redraw sets their points
        def lines(name, n, colour, thickness):
            return s.add_line_segments(
                name, np.zeros((n, 2, 3)), colour, thickness=thickness, thickness_units="screen"
            )

        self._circle = lines("/elbow_circle", scene.CIRCLE, (0, 0, 0), 3.0)
        self._hinges = lines("/arm/hinges", 3, HINGE, 5.0)
        self._ghosts = lines("/ghosts", 8 * 3, GHOST, 4.0)
        self._target = s.add_transform_controls("/target", scale=0.3 * size)
        self._target.on_update(lambda _: self._dragged())
        self._status = gui.add_markdown("")
        self._mode = gui.add_dropdown("solve by", MODES, initial_value=self.mode)
        self._mode.on_update(lambda _: self.set_mode(self._mode.value))
        self._swivel = gui.add_slider("swivel (deg)", -180.0, 180.0, 0.1, 0.0)
        self._swivel.on_update(lambda _: self._from_gui(self.set_swivel, np.radians, self._swivel))
        self._branch = gui.add_dropdown("branch", [str(b) for b in range(8)], initial_value="0")
        self._branch.on_update(lambda _: self._from_gui(self.set_branch, int, self._branch))
        self._joint_sliders = [
            gui.add_slider(f"q{i + 1} (deg)", float(np.degrees(robot.q_min[i])),
                           float(np.degrees(robot.q_max[i])), 0.1, 0.0, disabled=True)
            for i in range(7)
        ]  # fmt: skip
        if self.track is not None:
            trace = np.asarray(wrist_center(robot, self.track["q"][:, :4]))
            s.add_spline_catmull_rom(
                "/track/wrist", trace, thickness=2.0, thickness_units="screen", color=(40, 90, 200)
            )
            n = len(self.track["q"])
            self._time = gui.add_slider("path sample", 0, n - 1, 1, 0)
            self._time.on_update(lambda _: self._from_gui(self.set_time, int, self._time))

    def _from_gui(self, method, convert, handle) -> None:
        if not self._quiet:
            self._guarded(lambda: method(convert(handle.value)))
            self._solve_pending()

    def _dragged(self) -> None:
        if self._quiet:
            return
        T = np.eye(4)
        wxyz = np.asarray(self._target.wxyz, dtype=np.float64)
        T[:3, :3] = quaternion_matrix(wxyz / np.linalg.norm(wxyz))
        T[:3, 3] = self._target.position
        self._pending = T
        self._solve_pending()

    def _solve_pending(self) -> None:
        """Solve the latest dragged pose, unless another thread holds the lock: the latest pose
        wins (drags arrive faster than they solve while the first call of a program compiles),
        and whoever holds the lock (a drag, the warm-up, a control) calls this when it is done."""
        while self._pending is not None and self._lock.acquire(blocking=False):
            try:
                while self._pending is not None:
                    T, self._pending = self._pending, None
                    self._guarded(lambda T=T: self.set_target(T))
            finally:
                self._lock.release()

    def _guarded(self, action) -> None:
        """A change from the browser: its errors go into the status line, not the server."""
        try:
            action()
        except Exception as err:  # (a callback must not take the server down)
            self.status = f"error: {' '.join(str(err).split())}"
            self._status.content = f"**{self.status}**"

    def _redraw(self, start: float | None = None) -> None:
        now = scene.scene(self.robot, self.q, self.T, self.swivel, self.branch)
        arm, hinges, elbow, feasible, ghosts, ghosts_ok = (np.asarray(x) for x in now)
        others = ghosts_ok & (np.arange(8) != self.branch)
        base = np.asarray(self.robot.base, dtype=np.float64)[:3, 3]
        with self.server.atomic():
            if self.meshes is not None:
                self.meshes.update(self.q)
            else:  # (the capsules, hidden where the file's meshes are drawn)
                poses = scene.segment_poses(arm)
                for handle, (mid, quat, _) in zip(self._links, poses, strict=True):
                    handle.position, handle.wxyz = mid, quat
                for handle, p in zip(self._joints, arm, strict=True):
                    handle.position = p
            self._circle.points, self._circle.colors = scene.circle_segments(elbow, feasible)
            self._hinges.points = hinges
            self._ghosts.points = scene.ghost_segments(ghosts, others, hinges, base)
            self._quiet = True
            try:
                self._target.position = self.T[:3, 3]
                self._target.wxyz = quaternion(self.T[:3, :3])
                self._swivel.value = round(float(np.degrees(self.swivel)), 1)
                self._branch.value = str(self.branch)
                for slider, value in zip(self._joint_sliders, np.degrees(self.q), strict=True):
                    slider.value = round(float(value), 1)  # (the sliders' step)
            finally:
                self._quiet = False
            self.latency = time.perf_counter() - start if start is not None else 0.0
            self._status.content = (
                f"**{self.status}**  \nbranch {self.branch}, swivel"
                f" {np.degrees(self.swivel):.1f}°, {self.latency * 1e3:.1f} ms  \nbranches that"
                f" reach here: {', '.join(map(str, np.flatnonzero(ghosts_ok))) or 'none'}"
                + (f"  \n{self.meshes_note}" if self.meshes_note else "")
            )


def show(
    robot: Robot, q=None, result=None, *, file=None, tip: str | None = None,
    host: str = "127.0.0.1", port: int = 8080,
) -> View:  # fmt: skip
    """Start a view of `robot` and return it at once (the server runs in its own threads).

    Args:
        robot: the arm.
        q: `(7,)` the configuration to start from, rad (default: the path's first, or zero).
        result: a `TrackResult` or the .npz / .csv file of `cobot-ik track`, to play.
        file: the URDF (.urdf, or .xml with a `<robot>` root) or MJCF (.xml) file `robot`
            was read from: its visual meshes are drawn, posed by the file's own kinematics
            (its mesh files must be there; where they cannot be read the arm is drawn as
            capsules and the status line says why).
        tip: the tip link, site or body `robot` was read with (it picks the file's seven
            joints; the default as for `Robot.from_urdf`).
        host: the address to listen on; 127.0.0.1 (default) is this machine only.
        port: the port (8080; viser takes the next free one if it is in use).

    Returns:
        the `View`; `view.url` is where to open it, `view.close()` stops it.
    """
    return View(robot, q, result, file=file, tip=tip, host=host, port=port)
