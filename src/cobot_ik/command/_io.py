"""Files of the `cobot-ik` command, input side: poses and paths in, checked. Robot files are
read by `_robot_file`, outputs checked and written by `_write`.

Everything here is NumPy and the standard library: input is read and checked completely
before any JAX computation starts, and every problem raises `InputError` with one sentence
that names the file (and the line or index) at fault.

Input formats (see `cobot-ik solve --help`):
    .npy  poses `(N, 4, 4)`, rigid transforms (metres).
    .npz  (paths) arrays `t (n,)` s and `T (n, 4, 4)`.
    .csv  a header line, then one row per pose: `x, y, z` (m) and either the ZYZ Euler angles
          `phi, theta, psi` (rad, R = Rz(phi) Ry(theta) Rz(psi)) or a quaternion
          `qw, qx, qy, qz` (normalised; zero is rejected); paths add a time column `t` (s).
          Column names are case-insensitive, in any order; other columns are ignored.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ..core._math import tolerances
from ..files._chain import quaternion_matrix

POSITION_COLUMNS = ("x", "y", "z")
EULER_COLUMNS = ("phi", "theta", "psi")
QUATERNION_COLUMNS = ("qw", "qx", "qy", "qz")
TIME_COLUMN = "t"
JOINT_COLUMNS = tuple(f"q{i}" for i in range(1, 8))
_ZERO_QUATERNION = 1e-9


class InputError(ValueError):
    """Bad input from a file or an option; the command prints it as one line and exits 1."""


# --- checks -------------------------------------------------------------------------------------


def check_poses(
    T: np.ndarray, where: str, rows: np.ndarray | None = None, first: int = 0
) -> np.ndarray:
    """`T` as float64 `(N, 4, 4)`, checked: finite rigid transforms (the tolerance of the
    solvers, 1e-6 on |RᵀR - I| and on the last row, det R > 0). `rows`, if given, are the file
    lines of the poses, for the messages; otherwise poses are named by index `T[first + i]`."""

    def name(i: int) -> str:
        return f"line {rows[i]}" if rows is not None else f"T[{first + i}]"

    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise InputError(f"{where}: poses must have shape (N, 4, 4), got {T.shape}.")
    finite = np.isfinite(T).all(axis=(1, 2))
    if not finite.all():
        raise InputError(f"{where}: {name(int(np.argmin(finite)))} holds NaN or inf.")
    if not len(T):
        return T
    tol = tolerances(np.float64).orthonormal
    R = T[:, :3, :3]
    gram = np.abs(np.einsum("nki,nkj->nij", R, R) - np.eye(3)).max(axis=(1, 2))
    row = np.abs(T[:, 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=1)
    det = np.linalg.det(R)
    limit = f" > {tol:.0e}"
    for bad, what in (
        (gram > tol, lambda i: f"not orthonormal, |RᵀR - I| = {gram[i]:.1e}{limit}"),
        (det <= 0, lambda i: "a reflection, det R < 0"),
        (row > tol, lambda i: f"not (0, 0, 0, 1) in its last row, off by {row[i]:.1e}{limit}"),
    ):
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(f"{where}: {name(i)} is not a rigid transform: {what(i)}.")
    return T


def _existing(path: str, formats: tuple[str, ...], what: str) -> tuple[Path, str]:
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in formats:
        raise InputError(
            f"{what} {path}: unknown extension {p.suffix or '(none)'!r}; use"
            f" {' or '.join(formats)}."
        )
    if not p.is_file():
        raise InputError(f"{what} {path}: no such file.")
    return p, ext


# --- CSV ----------------------------------------------------------------------------------------


def _csv_table(
    path: Path, required: tuple[str, ...], columns=None
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Columns `{name: (n,) float64}` of a CSV file (the named ones found in its header) and
    the file line of each row. `columns(path, names, required)` says which to read (default
    `_orientation_columns`: `required` and a pose's orientation)."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as err:
        raise InputError(f"{path}: not a text file ({err.reason}).") from None
    lines = [(no, line) for no, line in enumerate(text.splitlines(), 1) if line.strip()]
    if not lines:
        raise InputError(f"{path}: empty file; a header line is needed ({', '.join(required)}).")
    header = lines[0][1]
    names = [h.strip().strip("\"'").strip().lower() for h in header.lstrip("#").split(",")]
    known = (TIME_COLUMN, *POSITION_COLUMNS, *EULER_COLUMNS, *QUATERNION_COLUMNS, *JOINT_COLUMNS)
    for h in known:
        if names.count(h) > 1:
            raise InputError(f"{path}: column {h!r} appears twice in the header.")
    wanted = (columns or _orientation_columns)(path, names, required)
    usecols = [names.index(c) for c in wanted]
    rows = np.array([no for no, _ in lines[1:]], dtype=np.int64)
    body = [line for _, line in lines[1:]]
    if not body:
        data = np.empty((0, len(wanted)))
    else:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                data = np.loadtxt(
                    body, delimiter=",", usecols=usecols, ndmin=2, comments=None, dtype=np.float64
                )
        except ValueError:
            _explain_csv_error(path, body, rows, names, usecols)
            raise InputError(f"{path}: cannot read the rows as numbers.") from None
    counts = {len(line.split(",")) for line in body}
    if counts - {len(names)}:
        _explain_csv_error(path, body, rows, names, usecols)
    finite = np.isfinite(data)
    if not finite.all():
        r, c = np.argwhere(~finite)[0]
        raise InputError(
            f"{path}: line {rows[r]}, column {wanted[c]!r}: {data[r, c]} is not a finite number."
        )
    return {c: data[:, k] for k, c in enumerate(wanted)}, rows


def _explain_csv_error(path: Path, body, rows, names, usecols) -> None:
    """Raise the `InputError` that names the first bad line of a CSV body."""
    for no, line in zip(rows, body, strict=True):
        cells = line.split(",")
        if len(cells) != len(names):
            raise InputError(
                f"{path}: line {no} has {len(cells)} fields, the header has {len(names)}."
            )
        for k in usecols:
            try:
                float(cells[k])
            except ValueError:
                raise InputError(
                    f"{path}: line {no}, column {names[k]!r}: {cells[k].strip()!r} is not a number."
                ) from None


def _orientation_columns(path: Path, names: list[str], required: tuple[str, ...]) -> tuple:
    """The columns to read: `required` and one complete orientation set."""
    spec = (
        f"the header must name {', '.join(required)} and either {', '.join(EULER_COLUMNS)}"
        f" (ZYZ Euler angles, rad) or {', '.join(QUATERNION_COLUMNS)} (a quaternion)"
    )
    missing = [c for c in required if c not in names]
    if missing:
        raise InputError(f"{path}: missing column(s) {', '.join(missing)}; {spec}.")
    euler = [c for c in EULER_COLUMNS if c in names]
    quat = [c for c in QUATERNION_COLUMNS if c in names]
    if euler and quat:
        raise InputError(f"{path}: both Euler-angle and quaternion columns; {spec}, not both.")
    if not euler and not quat:
        raise InputError(f"{path}: no orientation columns; {spec}.")
    for found, full in ((euler, EULER_COLUMNS), (quat, QUATERNION_COLUMNS)):
        if found and len(found) < len(full):
            absent = [c for c in full if c not in found]
            raise InputError(f"{path}: missing column(s) {', '.join(absent)}; {spec}.")
    return required + (EULER_COLUMNS if euler else QUATERNION_COLUMNS)


def euler_zyz_matrix(phi, theta, psi) -> np.ndarray:
    """`Rz(phi) Ry(theta) Rz(psi)`, `(n, 3, 3)`, for angles `(n,)` rad (as `ck.euler_zyz`)."""
    c1, s1, c2, s2, c3, s3 = (f(a) for a in (phi, theta, psi) for f in (np.cos, np.sin))
    rows = (
        (c1 * c2 * c3 - s1 * s3, -c1 * c2 * s3 - s1 * c3, c1 * s2),
        (s1 * c2 * c3 + c1 * s3, -s1 * c2 * s3 + c1 * c3, s1 * s2),
        (-s2 * c3, s2 * s3, c2),
    )
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def _poses_of_columns(path: Path, cols: dict[str, np.ndarray], rows: np.ndarray) -> np.ndarray:
    n = len(rows)
    T = np.zeros((n, 4, 4))
    T[:, 3, 3] = 1.0
    T[:, :3, 3] = np.stack([cols[c] for c in POSITION_COLUMNS], axis=-1)
    if EULER_COLUMNS[0] in cols:
        T[:, :3, :3] = euler_zyz_matrix(*(cols[c] for c in EULER_COLUMNS))
    else:
        quat = np.stack([cols[c] for c in QUATERNION_COLUMNS], axis=-1)
        norm = np.linalg.norm(quat, axis=-1)
        zero = norm <= _ZERO_QUATERNION
        if zero.any():
            raise InputError(
                f"{path}: line {rows[int(np.argmax(zero))]}: the quaternion (qw, qx, qy, qz)"
                " is zero; it cannot be normalised into a rotation."
            )
        T[:, :3, :3] = quaternion_matrix(quat / norm[:, None])
    return T


# --- NumPy files --------------------------------------------------------------------------------


def _numpy_header(path: Path, npz: bool = True) -> None:
    """Raise `InputError` unless `path` starts like a .npy (or, with `npz`, an .npz) file."""
    with open(path, "rb") as f:
        magic = f.read(6)
    if not (magic == b"\x93NUMPY" or (npz and magic[:4] == b"PK\x03\x04")):
        kind = "a NumPy .npy or .npz" if npz else "a NumPy .npy"
        raise InputError(f"{path}: not {kind} file (no NumPy header).")


def _load(path: Path):
    _numpy_header(path)
    try:
        return np.load(path, allow_pickle=False)
    except Exception as err:  # np.load raises ValueError, OSError, EOFError, BadZipFile, ...
        reason = " ".join(str(err).split()) or type(err).__name__
        raise InputError(f"{path}: cannot read it as {path.suffix.lower()}: {reason}") from None


def _float_array(a, where: str) -> np.ndarray:
    if not isinstance(a, np.ndarray) or a.dtype.kind not in "iuf":
        kind = a.dtype if isinstance(a, np.ndarray) else type(a).__name__
        raise InputError(f"{where} must hold real numbers, got {kind}.")
    return a.astype(np.float64)


# --- public readers -----------------------------------------------------------------------------


class CheckedRows:
    """The rows of a `.npy` file read and checked a slice at a time (`rows[a:b]`, float64),
    so that a file of any length is solved in flat memory (`solve_in_chunks`); its header is
    read and checked on opening. `shape`, `dtype` and `len` are those of the rows given."""

    def __init__(self, path: Path, core: tuple[int, ...], check):
        from ..core.batching import NpyReader

        _numpy_header(path, npz=False)
        try:
            self._reader = NpyReader(path)
        except ValueError as err:
            raise InputError(f"{path}: cannot read it as .npy: {err}") from None
        shape, dtype = self._reader.shape, self._reader.dtype
        if len(shape) != 1 + len(core) or shape[1:] != core:
            want = ", ".join(["N", *map(str, core)])
            raise InputError(f"{path} must hold an array of shape ({want}), got {shape}.")
        if dtype.kind not in "iuf":
            raise InputError(f"{path} must hold real numbers, got {dtype}.")
        self.path, self.shape, self.dtype, self._check = path, shape, np.dtype(np.float64), check

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, index: slice) -> np.ndarray:
        start = index.indices(len(self))[0]
        return self._check(self._reader[index].astype(np.float64), start)


def read_poses(path: str) -> np.ndarray | CheckedRows:
    """Poses `(N, 4, 4)` float64 (m), checked: from a .csv file, an array; from a .npy file,
    its `CheckedRows` (read a chunk at a time)."""
    p, ext = _existing(path, (".npy", ".csv"), "poses")
    if ext == ".npy":
        return CheckedRows(p, (4, 4), lambda T, first: check_poses(T, str(p), first=first))
    cols, rows = _csv_table(p, POSITION_COLUMNS)
    return check_poses(_poses_of_columns(p, cols, rows), str(p), rows)


def read_joints(path: str, n: int) -> CheckedRows:
    """Joint angles `(n, 7)` float64 (rad) from a .npy file (the seeds of `cobot-ik solve
    --seed`), read a chunk at a time and checked: the shape, one row per pose, finite."""
    p, _ = _existing(path, (".npy",), "seeds")

    def finite(q: np.ndarray, first: int) -> np.ndarray:
        bad = ~np.isfinite(q).all(axis=1)
        if bad.any():
            raise InputError(f"{p}: row {first + int(np.argmax(bad))} is not finite.")
        return q

    seeds = CheckedRows(p, (7,), finite)
    if len(seeds) != n:
        raise InputError(
            f"{p}: seeds must have shape ({n}, 7), one row per pose; got {seeds.shape}."
        )
    return seeds


def read_path(path: str) -> tuple[np.ndarray, np.ndarray]:
    """A sampled path: times `(n,)` s, strictly increasing, and poses `(n, 4, 4)`, n >= 2,
    from a .csv file (columns t, x, y, z and an orientation) or an .npz file (arrays t, T)."""
    p, ext = _existing(path, (".csv", ".npz"), "path")
    rows = None
    if ext == ".npz":
        archive = _load(p)
        if not hasattr(archive, "files"):
            raise InputError(f"{p}: not an .npz archive (it holds a single array).")
        with archive:
            missing = [k for k in ("t", "T") if k not in archive.files]
            if missing:
                raise InputError(
                    f"{p}: missing array(s) {', '.join(missing)}; an .npz path holds t (n,) s"
                    f" and T (n, 4, 4); found {', '.join(archive.files) or 'nothing'}."
                )
            t = _float_array(archive["t"], f"{p}: t")
            T = _float_array(archive["T"], f"{p}: T")
        if t.ndim != 1:
            raise InputError(f"{p}: t must have shape (n,), got {t.shape}.")
        if T.shape[:1] != t.shape:
            raise InputError(f"{p}: T must have shape ({len(t)}, 4, 4) like t, got {T.shape}.")
        if not np.isfinite(t).all():
            raise InputError(f"{p}: t[{int(np.argmin(np.isfinite(t)))}] is not finite.")
    else:
        cols, rows = _csv_table(p, (TIME_COLUMN, *POSITION_COLUMNS))
        t = cols[TIME_COLUMN]
        T = _poses_of_columns(p, cols, rows)
    T = check_poses(T, str(p), rows)
    if len(t) < 2:
        raise InputError(f"{p}: a path needs at least 2 samples, got {len(t)}.")
    step = np.diff(t)
    if not (step > 0).all():
        i = int(np.argmax(step <= 0)) + 1
        where = f"line {rows[i]}" if rows is not None else f"t[{i}]"
        raise InputError(f"{p}: times must increase strictly; {where} is {t[i]} after {t[i - 1]}.")
    return t, T


def read_joint_path(path: str) -> tuple[np.ndarray | None, np.ndarray]:
    """A joint path: its parameter `(n,)` (the times `t` of a tracked trajectory; None where
    the file has none) and its samples `(n, 7)` rad, n >= 2, float64, checked: from an .npz
    file (arrays q and, optionally, t: the output of `cobot-ik track`), a .csv file (columns
    q1..q7 and, optionally, t) or an .npy file (one (n, 7) array)."""
    p, ext = _existing(path, (".npz", ".csv", ".npy"), "joint path")
    t = None
    if ext == ".npy":
        q = _float_array(_load(p), str(p))
    elif ext == ".npz":
        archive = _load(p)
        if not hasattr(archive, "files"):
            raise InputError(f"{p}: not an .npz archive (it holds a single array).")
        with archive:
            if "q" not in archive.files:
                raise InputError(f"{p}: no array q (n, 7) in it; it has {archive.files}.")
            q = _float_array(archive["q"], f"{p}: q")
            if TIME_COLUMN in archive.files:
                t = _float_array(archive[TIME_COLUMN], f"{p}: t")
    else:
        q, t = _joint_columns(p)
    if q.ndim != 2 or q.shape[1] != 7 or len(q) < 2:
        raise InputError(f"{p}: the joint path must have shape (n, 7), n >= 2; got {q.shape}.")
    bad = ~np.isfinite(q).all(axis=1)
    if bad.any():
        raise InputError(f"{p}: sample {int(np.argmax(bad))} of q is not finite.")
    if t is not None:
        if t.shape != (len(q),):
            raise InputError(f"{p}: t must have shape ({len(q)},), got {t.shape}.")
        steps = np.diff(t)
        if not (np.isfinite(t).all() and np.all(steps > 0)):
            i = int(np.argmax(~(steps > 0))) if not np.all(steps > 0) else 0
            raise InputError(f"{p}: t must be finite and strictly increasing (at sample {i}).")
    return t, q


def _joint_columns(p: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """q1..q7 `(n, 7)` and t `(n,)` (None without the column) of a .csv file (`_csv_table`)."""
    cols, _ = _csv_table(p, JOINT_COLUMNS, _time_and_joints)
    q = np.stack([cols[c] for c in JOINT_COLUMNS], axis=-1)
    return q, cols.get(TIME_COLUMN)


def _time_and_joints(path: Path, names: list[str], required: tuple[str, ...]) -> tuple:
    """The columns of a joint path: `required` (q1..q7), after t where the header has it."""
    missing = [c for c in required if c not in names]
    if missing:
        raise InputError(f"{path}: the header has no column {', '.join(missing)} (t, q1..q7).")
    return ((TIME_COLUMN,) if TIME_COLUMN in names else ()) + required
