"""XLA's backend options (`DebugOptions.xla_backend_extra_options`) for one compilation.

`jax.jit(...).lower(...).compile(compiler_options)` sets fields of XLA's `DebugOptions` that
hold a number, a string or a flag; the backend's own options are a map of strings, which that
route cannot set (only `XLA_FLAGS`, read once a process, for every program). `compiling_with`
sets them for the compilations of the calling thread while it is open: JAX's compile options
of those compilations (`jax._src.compiler.get_compile_options`, wrapped once, the same for any
other caller and thread) get the map's entries, merged into the options' serialised form (a
protocol buffer: entries appended are merged into the map). Nothing of JAX's configuration
changes, and no other program is compiled differently.

The one used (`_programs.SMALL_OPTIONS`): `xla_cpu_small_while_loop_byte_threshold`. XLA's CPU
compiler emits a while loop that accesses fewer bytes than this (default 1,024) as one kernel,
instead of one launch of each of its body's kernels at every step (its
`SmallWhileLoopHoistingPass`). Raised for the programs of one pose, one configuration or one
path, their loops are one kernel each: iiwa 14, float64, 2 cores, the old and the new program
in one process, medians of 3 x 300 calls: `track` of the paper's path (3,001 steps)
28.5 -> 6.8 ms, `solve` 282 -> 245 µs (two Newton loops), the gradient of `solve` 7.2 -> 4.1 ms;
the same `q` to the last bit.

Where this JAX has not the function, or its options cannot be read back, the programs are
compiled without the backend options (`supported()` says which). JAX's in-process cache of
compilations keys on the `compiler_options` alone: a lowering compiled with and without backend
options must differ in those too (`_programs.SMALL_OPTIONS` always sets one).
"""

from __future__ import annotations

import contextlib
import threading

__all__ = ["compiling_with", "merged", "supported"]

_local = threading.local()
_lock = threading.Lock()
_state = {"supported": None}  # (whether the wrapper is in place; None: not tried yet)

# Field numbers of XLA's protocol buffers (xla/pjrt/proto/compile_options.proto, xla/xla.proto).
_BUILD_OPTIONS = 3  # CompileOptionsProto.executable_build_options
_DEBUG_OPTIONS = 3  # ExecutableBuildOptionsProto.debug_options
_EXTRA_OPTIONS = 500  # DebugOptions.xla_backend_extra_options (map<string, string>)


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        low, n = n & 0x7F, n >> 7
        out.append(low | (0x80 if n else 0))
        if not n:
            return bytes(out)


def _field(number: int, payload: bytes) -> bytes:
    """A length-delimited field of a protocol buffer."""
    return _varint(number << 3 | 2) + _varint(len(payload)) + payload


def merged(options, extra: dict[str, str]):
    """JAX's `CompileOptions` with `extra` entered in its debug options' backend map."""
    entries = b"".join(
        _field(_EXTRA_OPTIONS, _field(1, k.encode()) + _field(2, v.encode()))
        for k, v in sorted(extra.items())
    )
    tail = _field(_BUILD_OPTIONS, _field(_DEBUG_OPTIONS, entries))
    return type(options).ParseFromString(options.SerializeAsString() + tail)


def _install() -> bool:
    """Wrap `jax._src.compiler.get_compile_options` once; False where that cannot be done."""
    with _lock:
        if _state["supported"] is not None:
            return _state["supported"]
        try:
            from jax._src import compiler

            original = compiler.get_compile_options
            probe = merged(original(1, 1), {"cobot_ik_probe": "1"})
            ok = b"cobot_ik_probe" in probe.SerializeAsString()
        except Exception:  # (another JAX: no such function, or no serialised form)
            ok = False
        if ok:

            def get_compile_options(*args, **kwargs):
                options = original(*args, **kwargs)
                extra = getattr(_local, "extra", None)
                return merged(options, extra) if extra else options

            get_compile_options.__wrapped__ = original
            compiler.get_compile_options = get_compile_options
        _state["supported"] = ok
        return ok


def supported() -> bool:
    """Whether this JAX's compilations can be given backend options."""
    return _install()


@contextlib.contextmanager
def compiling_with(extra: dict[str, str]):
    """Within the block, this thread's compilations get XLA's backend options `extra`."""
    if not extra or not _install():
        yield
        return
    before = getattr(_local, "extra", None)
    _local.extra = {**(before or {}), **extra}
    try:
        yield
    finally:
        _local.extra = before
