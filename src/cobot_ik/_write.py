"""Outputs of the `cobot-ik` command: joint solutions, their status records and tracked
trajectories, in .npy, .npz or .csv.

Outputs are written atomically: to a temporary file in the target's directory, then renamed
over the target (`os.replace`), so a failure (or SIGINT, SIGTERM: see `cli.main`) never leaves
a half-written file, nor the temporary one. A replaced file keeps its permissions.
"""

from __future__ import annotations

import itertools
import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ._io import InputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomically(writers: dict[Path, Callable]) -> None:
    """Write several files all or nothing (as far as the file system allows): each
    `writer(file)` writes into a temporary file (binary) in its target's directory; only when
    all succeeded are they renamed over their targets."""
    temps: dict[Path, str] = {}
    default_mode = 0o666 & ~_umask()
    path = next(iter(writers))
    try:
        for path, write in writers.items():
            # A file replaced keeps its permissions (a 0600 file stays private).
            mode = stat.S_IMODE(path.stat().st_mode) if path.is_file() else default_mode
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
            temps[path] = tmp
            with os.fdopen(fd, "wb") as f:
                write(f)
                f.flush()
                os.fsync(f.fileno())
            os.chmod(tmp, mode)
        for path, tmp in temps.items():
            os.replace(tmp, path)
    except OSError as err:
        raise InputError(f"cannot write {path}: {err.strerror or err}.") from None
    finally:
        for tmp in temps.values():
            if os.path.exists(tmp):
                os.unlink(tmp)


def _csv_writer(columns: dict[str, np.ndarray], integer: set[str]):
    """A writer of a CSV file with a header: floats in their shortest exact form (`repr`,
    so that reading them back gives the same float64), the `integer` columns as integers."""
    names = list(columns)
    data = [
        np.asarray(columns[c], np.int64 if c in integer else np.float64).tolist() for c in names
    ]

    def write(f) -> None:
        f.write((",".join(names) + "\n").encode())
        rows = zip(*data, strict=True)
        while block := list(itertools.islice(rows, 65_536)):
            f.write("".join(",".join(map(repr, row)) + "\n" for row in block).encode())

    return write


def status_path(out: Path) -> Path:
    """`<name>.status.npy` beside `<name>.npy`."""
    return out.with_name(out.stem + ".status.npy")


STATUS_DTYPE = np.dtype(
    [("ok", np.bool_), ("status", np.int32), ("swivel", np.float64), ("branch", np.int32)]
)
"""The per-pose record of `<name>.status.npy`."""


def write_solutions(out: Path, q, ok, status, swivel, branch) -> list[Path]:
    """Joint solutions `q (N, 7)` with `ok`, `status`, `swivel`, `branch` `(N,)` to a .npy
    (+ `<name>.status.npy`) or .csv file; returns the paths written."""
    n = len(q)
    if out.suffix.lower() == ".npy":
        record = np.empty(n, STATUS_DTYPE)
        record["ok"], record["status"] = ok, status
        record["swivel"], record["branch"] = swivel, branch
        q = np.asarray(q, np.float64)
        writers = {out: lambda f: np.save(f, q), status_path(out): lambda f: np.save(f, record)}
    else:
        columns = {f"q{i + 1}": q[:, i] for i in range(7)}
        columns.update(ok=np.asarray(ok, np.int64), status=status, swivel=swivel, branch=branch)
        writers = {out: _csv_writer(columns, {"ok", "status", "branch"})}
    write_atomically(writers)
    return list(writers)


TRACK_CSV_COLUMNS = ("position_error", "rotation_error", "wrist_error", "manipulability")


def write_track(out: Path, fields: dict[str, np.ndarray]) -> None:
    """A tracked trajectory (the `TrackResult` fields, `t (n,)`, `q (n, 7)`, ...) to an .npz
    (every field) or a .csv file (t, q1..q7 and `TRACK_CSV_COLUMNS`)."""
    if out.suffix.lower() == ".npz":
        arrays = {k: np.asarray(v) for k, v in fields.items()}
        write_atomically({out: lambda f: np.savez(f, **arrays)})
        return
    columns = {"t": fields["t"]}
    columns.update({f"q{i + 1}": fields["q"][:, i] for i in range(7)})
    columns.update({c: fields[c] for c in TRACK_CSV_COLUMNS})
    write_atomically({out: _csv_writer(columns, set())})
