"""The cache folder of compiled programs (see `_programs`): where it is, and its entries
written, read, checked and evicted.

The folder: `COBOT_IK_CACHE` names it (`0`, `off`, `false` or `no`: nothing is kept); by
default the user's cache folder (`platformdirs.user_cache_dir("cobot-ik")`, e.g.
`~/.cache/cobot-ik` on Linux). Below it, one folder per cobot-ik version and source, JAX
version and CPU (`folder()`); above `MAX_BYTES` in all, the least recently used entries are
deleted (`evict`). `root()` says where it is, `size()` how large (bytes), `clear()` empties it
(`cobot-ik cache [--clear]` on the command line).

An entry is a file `<function>-<digest of its key>.bin`: a magic line, the SHA-256 of the
payload, and the payload (a pickle of the key, the serialised executable and its input and
output trees). It is used only when its key equals the one asked for. A corrupt entry or an
unwritable folder gives one warning a process and a compilation, never an error; entries are
written to a temporary file and renamed, so that two processes filling the folder at once both
succeed. The pickle is read from the user's own cache folder only.
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import platform
import sys
import tempfile
import threading
import warnings
from pathlib import Path

import jax

from .._version import __version__

__all__ = [
    "ENV",
    "MAX_BYTES",
    "OFF",
    "clear",
    "cpu",
    "digest",
    "entry_path",
    "environment",
    "evict",
    "folder",
    "keepable",
    "load",
    "root",
    "size",
    "source_hash",
    "versions",
    "wait",
    "warn_once",
    "write_later",
]

ENV = "COBOT_IK_CACHE"
"""The environment variable that names the cache folder (`0`, `off`, `false`: no cache)."""
MAX_BYTES = 2 << 30
"""The cache's bound (bytes): above it, the least recently used programs are deleted."""
_MAGIC = b"cobot-ik program 1\n"
OFF = ("0", "off", "false", "no")
"""Values of `ENV` that turn the cache off."""


def root() -> Path | None:
    """The cache folder as configured (`COBOT_IK_CACHE`, else the user's cache folder), or
    None when keeping programs is turned off."""
    value = os.environ.get(ENV, "")
    if value.strip().lower() in OFF:
        return None
    if value:
        return Path(value).expanduser()
    import platformdirs

    return Path(platformdirs.user_cache_dir("cobot-ik", appauthor=False))


@functools.cache
def source_hash() -> str:
    """SHA-256 of the package's Python files (their paths and bytes)."""
    digest = hashlib.sha256()
    base = Path(__file__).resolve().parents[1]  # (the package: this module is in core/)
    for path in sorted(base.rglob("*.py")):
        digest.update(str(path.relative_to(base)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


@functools.cache
def cpu() -> str:
    """The CPU's model and feature flags (what XLA compiles for), as one string."""
    parts = [platform.machine(), platform.processor()]
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                name = line.split(":", 1)[0].strip()
                if name in ("model name", "flags", "Features", "CPU implementer", "CPU part"):
                    parts.append(line.strip())
                if not line.strip() and len(parts) > 2:
                    break  # (the first processor's block)
    except OSError:
        pass
    return "\n".join(parts)


def versions() -> str:
    import jaxlib

    return (
        f"cobot-ik {__version__} {source_hash()}; jax {jax.__version__};"
        f" jaxlib {jaxlib.__version__}"
    )


_TRACED_OPTIONS = (
    "jax_enable_x64",
    "jax_default_matmul_precision",
    "jax_numpy_rank_promotion",
    "jax_numpy_dtype_promotion",
    "jax_default_prng_impl",
    "jax_threefry_partitionable",
    "jax_enable_checks",
    "jax_debug_nans",
    "jax_debug_infs",
    "jax_disable_jit",
)


def environment() -> str:
    """What else shapes a compiled program: JAX's options that change tracing, XLA's flags,
    the device."""
    options = []
    for name in _TRACED_OPTIONS:
        try:
            options.append(f"{name}={getattr(jax.config, name)!r}")
        except (AttributeError, KeyError):  # pragma: no cover (an option a JAX lacks)
            pass
    device = jax.local_devices()[0]
    return "; ".join(
        [
            *options,
            f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}",
            f"device={device.platform}:{device.device_kind}:{device.id}:{len(jax.devices())}",
        ]
    )


def folder() -> Path | None:
    """This installation's folder in the cache: one per cobot-ik version and source, JAX and
    jaxlib version, and CPU (None when the cache is off)."""
    base = root()
    if base is None:
        return None
    import jaxlib

    return (
        base
        / f"cobot-ik-{__version__}-{source_hash()[:12]}"
        / f"jax-{jax.__version__}-jaxlib-{jaxlib.__version__}-{digest(cpu())[:12]}"
    )


def digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


# --- the store ------------------------------------------------------------------------------------

_warned: set = set()
_pending: list[threading.Thread] = []
_pending_lock = threading.Lock()


def warn_once(kind: str, message: str) -> None:
    if kind not in _warned:
        _warned.add(kind)
        warnings.warn(f"cobot-ik: {message}", RuntimeWarning, stacklevel=4)


def entry_path(where: Path, name: str, key: str) -> Path:
    return where / f"{name.rsplit('.', 1)[-1].strip('_')}-{digest(key)[:40]}.bin"


def load(path: Path, key: str):
    """The program stored at `path` under `key`, or None if there is none. A corrupt or
    foreign entry: a warning (once a process), then None."""
    try:
        data = path.read_bytes()
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as err:
        warn_once("read", f"cannot read its program cache ({err}); compiling instead.")
        return None
    try:
        if not data.startswith(_MAGIC):
            raise ValueError("not a cobot-ik program")
        checksum, payload = data[len(_MAGIC) : len(_MAGIC) + 32], data[len(_MAGIC) + 32 :]
        if hashlib.sha256(payload).digest() != checksum:
            raise ValueError("its checksum does not match")
        entry = pickle.loads(payload)
        if entry["key"] != key:
            return None  # (another program under the same digest prefix: never used)
        from jax.experimental.serialize_executable import deserialize_and_load

        compiled = deserialize_and_load(entry["executable"], entry["in_tree"], entry["out_tree"])
    except Exception as err:  # (whatever is wrong with it: compile instead)
        warn_once(
            "corrupt", f"a program in its cache, {path}, is unreadable ({err}); compiling instead."
        )
        return None
    try:
        os.utime(path)  # (least recently used goes first)
    except OSError:
        pass
    return compiled


_OBJECT_CODE = {"linux": b"\x7fELF", "darwin": b"\xcf\xfa\xed\xfe"}
"""The object files' magic numbers, which a serialised CPU executable holds one of per kernel
module. One that JAX loaded from its persistent cache (`jax_compilation_cache_dir`) serialises
without them (jaxlib 0.10.2), and would fail in the next process: "Function ... not found"."""


def keepable(hlo: str) -> bool:
    """Whether a compiled program (its optimised HLO text) may be kept: not one with a custom
    call (LAPACK's solves and factorisations behind `jnp.linalg`, the full-Jacobian tracker's
    6x6 solves, `det`): loaded in another process, such a program crashed (jaxlib 0.10.2, a
    segmentation fault in its first call). Those are compiled in each process."""
    return "custom-call(" not in hlo


def _store(path: Path, key: str, compiled) -> None:
    """Write `compiled` to `path` under `key` (serialised, atomically); a warning once a
    process where it cannot be written."""
    try:
        from jax.experimental.serialize_executable import serialize

        if not keepable(compiled.as_text()):
            return
        executable, in_tree, out_tree = serialize(compiled)
        if sys.platform in _OBJECT_CODE and _OBJECT_CODE[sys.platform] not in executable:
            return  # (an executable JAX loaded from its own cache serialises without kernels)
        payload = pickle.dumps(
            {"key": key, "executable": executable, "in_tree": in_tree, "out_tree": out_tree},
            protocol=pickle.HIGHEST_PROTOCOL,
        )
    except Exception as err:  # (a backend that cannot serialise: kept in memory)
        warn_once("serialise", f"cannot serialise a compiled program ({err}); not kept.")
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".bin")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(_MAGIC + hashlib.sha256(payload).digest() + payload)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError as err:
        warn_once(
            "write",
            f"cannot write its program cache in {path.parent} ({err}); programs are compiled"
            f" in every process (set {ENV} to another folder, or to 0 to keep none).",
        )
        return
    evict(path.parents[2] if len(path.parents) > 2 else path.parent)


def _entries(base: Path) -> list[tuple[float, int, Path]]:
    found = []
    for path in base.glob("*/*/*.bin"):
        try:
            st = path.stat()
        except OSError:
            continue
        found.append((st.st_mtime, st.st_size, path))
    return found


def evict(base: Path, limit: int | None = None) -> None:
    """Delete the least recently used entries under `base` above `limit` bytes in all."""
    limit = MAX_BYTES if limit is None else limit
    entries = sorted(_entries(base))
    total = sum(size for _, size, _ in entries)
    for _, size, path in entries:
        if total <= limit:
            break
        path.unlink(missing_ok=True)
        total -= size


def write_later(path: Path, key: str, compiled) -> None:
    thread = threading.Thread(target=_store, args=(path, key, compiled), name="cobot-ik-cache")
    with _pending_lock:
        _pending[:] = [t for t in _pending if t.is_alive()]
        _pending.append(thread)
    thread.start()  # (not a daemon: the interpreter waits for it at exit)


def wait() -> None:
    """Wait until the programs compiled so far are written to the cache."""
    with _pending_lock:
        threads = list(_pending)
    for thread in threads:
        thread.join()


def size() -> int:
    """Bytes the cache folder holds (all versions)."""
    base = root()
    return 0 if base is None or not base.is_dir() else sum(s for _, s, _ in _entries(base))


def clear() -> int:
    """Delete every kept program (all versions); the number of bytes freed."""
    base = root()
    if base is None or not base.is_dir():
        return 0
    freed = 0
    for _, n, path in _entries(base):
        path.unlink(missing_ok=True)
        freed += n
    for path in sorted(base.glob("*/*/.tmp-*"), reverse=True):
        path.unlink(missing_ok=True)
    for sub in sorted(base.glob("*/*"), reverse=True) + sorted(base.glob("*")):
        if sub.is_dir():
            try:
                sub.rmdir()
            except OSError:
                pass
    return freed
