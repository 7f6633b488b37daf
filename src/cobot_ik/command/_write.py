"""Outputs of the `cobot-ik` command: joint solutions, their status records and tracked
trajectories, in .npy, .npz or .csv. The output path is checked before any work
(`check_output`).

Outputs are written atomically: to a temporary file in the target's directory, then renamed
over the target (`os.replace`), so a failure (or SIGINT, SIGTERM: see `cli.main`) never leaves
a half-written file, nor the temporary one. A replaced file keeps its permissions.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ._io import InputError


def check_output(path: str, formats: tuple[str, ...], inputs=(), also=()) -> Path:
    """The output path, checked before any work: a known extension, an existing directory in
    which a file can be created, and neither it nor the files written `also` (a status file
    beside it) one of the `inputs` (paths; None skipped)."""
    out = Path(path)
    if out.suffix.lower() not in formats:
        raise InputError(
            f"output {path}: unknown extension {out.suffix or '(none)'!r}; use"
            f" {' or '.join(formats)}."
        )
    if out.is_dir():
        raise InputError(f"output {path} is a directory.")
    if not out.parent.is_dir():
        raise InputError(f"output {path}: directory {out.parent} does not exist.")
    for target in (out, *map(Path, also)):
        for given in inputs:
            if given is not None and _same_file(target, Path(given)):
                raise InputError(
                    f"output {target} is the input {given}: it would be overwritten; write"
                    " to another file."
                )
    try:  # (the directory may exist and still refuse files: found now, not after the work)
        fd, probe = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".probe")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise InputError(f"output {path}: cannot write in {out.parent}: {err.strerror}.") from None
    return out


def _same_file(a: Path, b: Path) -> bool:
    """Whether the paths name one file (the same inode, or the same resolved path)."""
    try:
        return os.path.samefile(a, b)
    except OSError:  # (one of them does not exist yet)
        return a.resolve() == b.resolve()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_files(paths):
    """Open a temporary file (binary) in each target's directory and yield them by target;
    only when the block ends without error are they all flushed, synced and renamed over
    their targets (as far as the file system allows, all or nothing). A replaced file keeps
    its permissions; on any error or signal the temporary files are removed."""
    temps: dict[Path, str] = {}
    files: dict[Path, object] = {}
    default_mode = 0o666 & ~_umask()
    path = next(iter(paths))
    try:
        for path in paths:
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
            temps[path] = tmp
            files[path] = os.fdopen(fd, "wb")
        yield files
        for path, f in files.items():
            f.flush()
            os.fsync(f.fileno())
            f.close()
            # A file replaced keeps its permissions (a 0600 file stays private).
            mode = stat.S_IMODE(path.stat().st_mode) if path.is_file() else default_mode
            os.chmod(temps[path], mode)
        for path, tmp in temps.items():
            os.replace(tmp, path)
    except OSError as err:
        raise InputError(f"cannot write {path}: {err.strerror or err}.") from None
    finally:
        for f in files.values():
            f.close()
        for tmp in temps.values():
            if os.path.exists(tmp):
                os.unlink(tmp)


def write_atomically(writers: dict[Path, Callable]) -> None:
    """Write several files all or nothing (`atomic_files`): each `writer(file)` writes into
    its target's temporary file (binary)."""
    with atomic_files(list(writers)) as files:
        for path, write in writers.items():
            write(files[path])


def _csv_writer(columns: dict[str, np.ndarray], integer: set[str]):
    """A writer of a CSV file with a header: floats in their shortest exact form (`repr`,
    so that reading them back gives the same float64), the `integer` columns as integers."""
    names = list(columns)
    data = [
        np.asarray(columns[c], np.int64 if c in integer else np.float64).tolist() for c in names
    ]

    def write(f) -> None:
        f.write((",".join(names) + "\n").encode())
        _csv_rows(f, data)

    return write


def _csv_rows(f, data: list[list]) -> None:
    """Rows of the columns `data` (lists of Python numbers), written as `repr`s."""
    rows = zip(*data, strict=True)
    while block := list(itertools.islice(rows, 65_536)):
        f.write("".join(",".join(map(repr, row)) + "\n" for row in block).encode())


def status_path(out: Path) -> Path:
    """`<name>.status.npy` beside `<name>.npy`."""
    return out.with_name(out.stem + ".status.npy")


STATUS_DTYPE = np.dtype(
    [("ok", np.bool_), ("status", np.int32), ("swivel", np.float64), ("branch", np.int32)]
)
"""The per-pose record of `<name>.status.npy`."""


class SolutionStream:
    """Joint solutions of `n` poses written chunk by chunk (memory flat in `n`), into the
    same files as `write_solutions`, atomically: `with SolutionStream(out, n) as stream:
    stream.write(start, q, ok, status, swivel, branch)` for consecutive chunks; the files
    replace their targets when the block ends without error. `paths`: the files written."""

    def __init__(self, out: Path, n: int):
        self.out, self.n, self.written = out, n, 0
        self.npy = out.suffix.lower() == ".npy"
        self.paths = [out, status_path(out)] if self.npy else [out]

    def __enter__(self):
        self._context = atomic_files(self.paths)
        self._files = self._context.__enter__()
        if self.npy:
            shapes = ((np.float64, (self.n, 7)), (STATUS_DTYPE, (self.n,)))
            for path, (dtype, shape) in zip(self.paths, shapes, strict=True):
                descr = np.lib.format.dtype_to_descr(np.dtype(dtype))
                header = {"descr": descr, "fortran_order": False, "shape": shape}
                np.lib.format.write_array_header_1_0(self._files[path], header)
        else:
            names = [f"q{i + 1}" for i in range(7)] + ["ok", "status", "swivel", "branch"]
            self._files[self.out].write((",".join(names) + "\n").encode())
        return self

    def write(self, start: int, q, ok, status, swivel, branch) -> None:
        if start != self.written:
            raise ValueError(f"chunks must come in order: {start} after {self.written} rows.")
        q = np.asarray(q, np.float64)
        self.written += len(q)
        if self.npy:
            record = np.empty(len(q), STATUS_DTYPE)
            record["ok"], record["status"] = ok, status
            record["swivel"], record["branch"] = swivel, branch
            q_file, record_file = (self._files[p] for p in self.paths)
            q_file.write(np.ascontiguousarray(q).tobytes())
            record_file.write(record.tobytes())
        else:
            columns = [q[:, i].tolist() for i in range(7)]
            columns += [np.asarray(x, np.int64).tolist() for x in (ok, status)]
            columns += [np.asarray(swivel, np.float64).tolist()]
            columns += [np.asarray(branch, np.int64).tolist()]
            _csv_rows(self._files[self.out], columns)

    def __exit__(self, kind, value, traceback):
        if kind is None and self.written != self.n:
            short = ValueError(f"{self.written} of {self.n} solutions written.")
            self._context.__exit__(ValueError, short, None)  # (removes the temporary files)
            raise short
        return self._context.__exit__(kind, value, traceback)


TRACK_CSV_COLUMNS = (
    "position_error",
    "rotation_error",
    "wrist_error",
    "manipulability",
    "speed_ratio",
)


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


def write_retimed(out: Path, fields: dict[str, np.ndarray]) -> None:
    """A retimed path (`t (n,)`, `q`, `qd`, `qdd (n, 7)`, and in an .npz also `s`, `sd`, `sdd`
    and `duration`) to an .npz (every field) or a .csv file (t, q1..q7, qd1..qd7, qdd1..qdd7)."""
    if out.suffix.lower() == ".npz":
        arrays = {k: np.asarray(v) for k, v in fields.items()}
        write_atomically({out: lambda f: np.savez(f, **arrays)})
        return
    columns = {"t": fields["t"]}
    for name in ("q", "qd", "qdd"):
        columns.update({f"{name}{i + 1}": fields[name][:, i] for i in range(7)})
    write_atomically({out: _csv_writer(columns, set())})
