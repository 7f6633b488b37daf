"""Compiled programs kept between processes: a jitted function whose programs a second process
loads instead of tracing, lowering and compiling them again.

`program(fn, static_argnums=...)` is `jax.jit(fn, ...)` for the library's own entry programs
(`fk`, `ik`, `solve`, `track`, ...). Called outside any trace with concrete arguments, it looks
for the compiled program of these argument shapes, dtypes and static arguments: in this
process, then in the cache folder (a serialised XLA executable,
`jax.experimental.serialize_executable`; see `_program_files`), and only then traces, lowers
and compiles it, and writes it to the folder from a background thread. Under a trace (an outer
`jit`, `grad`, `vmap`) it is the plain `jax.jit` function: the program then belongs to the
caller's. `Program.concrete` is the kept program's call also inside a transformation, for
arguments that are concrete there (the values of a derivative's primal under `jax.grad`
outside `jit`, a primitive's evaluation).

A one-pose `solve` (iiwa 14, float64) takes 14 s to compile and 1.5 s to load (720 kernels);
JAX's own persistent cache would still trace and lower it (~3 s), and would have to be
switched on in JAX's global configuration, which a library must not do behind its user's back.
Nothing of JAX's configuration is changed here.

A small program (one pose, one configuration, one path: `SMALL`) is compiled with XLA's
`SMALL_OPTIONS`, which halve the compile time of some and leave the time of a call as it is.

An entry is used only when everything that shapes the program is the same: the function, its
static arguments, XLA's options, the arguments' tree, shapes, dtypes and weak types, the precision
(`jax_enable_x64`) and other traced JAX options, `XLA_FLAGS`, the device, the cobot-ik source
(a hash of its files), the JAX and jaxlib versions and the CPU's model and features. A static
argument that is not the library's own (a user's function as objective, a user's path class)
is never written: such programs are compiled in each process, as by `jax.jit`.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np

from . import _program_files as files
from ._backend_options import compiling_with
from ._placed import PACKERS, ByObject, Packed, unpacking
from ._program_keys import Unkeyable, stable, treedef

_read_config = jax.config.read

__all__ = [
    "SMALL",
    "SMALL_OPTIONS",
    "Program",
    "canonical",
    "compile_with",
    "program",
    "tracing",
]

try:  # (JAX's own test of "no trace in progress"; without it, tracers alone are looked for)
    from jax._src.core import trace_state_clean as _trace_state_clean
except ImportError:  # pragma: no cover
    _trace_state_clean = None
try:  # (the caches that `jax.clear_caches()` clears)
    from jax._src.util import register_cache as _register_cache
except ImportError:  # pragma: no cover
    _register_cache = None
try:  # (the host arrays JAX hands to a derivative rule: NumPy arrays with JAX's type)
    from jax._src.literals import TypedNdArray as _TypedNdArray
except ImportError:  # pragma: no cover
    _TypedNdArray = None


def tracing() -> bool:
    """True while a JAX transformation is in progress (`jit`, `grad`, `vmap`, ...), where an
    argument may be a tracer; False at the top level, where none can be (JAX's own test, read
    in a fraction of a microsecond; without it, True: the callers then look at the values)."""
    return _trace_state_clean is None or not _trace_state_clean()


# --- keys ----------------------------------------------------------------------------------------


_ARRAY = type(jax.numpy.zeros(()))

SMALL = 16
"""A program is a small one (one pose, one configuration, one path) where each array argument
other than a placed one (`place_with`: a robot) holds at most this many values."""
SMALL_OPTIONS = {
    "xla_cpu_use_fusion_emitters": False,
    "xla_backend_extra_options": {"xla_cpu_small_while_loop_byte_threshold": str(1 << 40)},
}
"""XLA's options of small programs on the CPU (`compile_with`). Each while loop as one kernel
(its backend option `xla_cpu_small_while_loop_byte_threshold`, set through
`_backend_options`, which says what it gains). The older loop emitters instead of the MLIR
fusion emitters. Measured side by side on iiwa 14, float64, one pose (2 cores): the same time
a call (`fk` 18 µs, `ik` 37 µs, `solve` 510 µs, `track` of 301 steps 10.3 ms, each within
2%) for 25-50% less compile time (`fk` 1.3 -> 0.8 s, `ik` 1.4 -> 0.8 s, `solve` 18.5 ->
11.4 s, `track` 6.6 -> 5.1 s). For batches they are slower: `ik` of 256 poses by 19%, of 1,024
by 59%; `solve` of 16 poses by 32%. Results move in the last bits (`fk`, `solve`: 2.2e-16)."""
_UNSUPPORTED: set = set()  # (options this jaxlib does not know: compiled without them)


def _leaf_signature(x):
    """What of a dynamic argument leaf shapes the program, as `jax.jit` sees it (shape, dtype
    in the precision in force, weak type: a NumPy array and a JAX array of one shape and
    dtype are one program), or None where the program cannot be a kept one (a tracer; an
    array on another device than the default one)."""
    kind = type(x)
    if kind is np.ndarray:
        return (x.shape, canonical(x.dtype), False)
    if kind is _ARRAY:
        if x.committed and x.sharding != _default_sharding():
            return None
        return (x.shape, x.dtype, x.weak_type)
    if kind in (float, int, complex):
        return ((), canonical(np.dtype(kind)), True)
    if kind is bool:
        return ((), np.dtype(bool), False)
    if kind is _TypedNdArray:
        aval = x.aval
        return (aval.shape, aval.dtype, aval.weak_type)
    if isinstance(x, np.generic):
        return ((), canonical(x.dtype), False)
    return None  # (tracers and anything else: as `jax.jit` does it)


_CANONICAL: dict = {}


def canonical(dtype: np.dtype, x64: bool | None = None) -> np.dtype:
    """`dtype` as JAX computes in it under the precision in force (float64 -> float32 without
    `jax_enable_x64`; `x64` that flag where the caller has read it)."""
    key = (dtype, _read_config("jax_enable_x64") if x64 is None else x64)
    found = _CANONICAL.get(key)
    if found is None:
        found = _CANONICAL[key] = np.dtype(jax.dtypes.canonicalize_dtype(dtype))
    return found


def _signature(arg):
    """`_leaf_signature` of every leaf of `arg` with its tree, or None."""
    if type(arg) in (np.ndarray, _ARRAY) or isinstance(arg, np.generic):
        return _leaf_signature(arg)
    leaves, tree = jax.tree.flatten(arg)
    signature = tuple(_leaf_signature(x) for x in leaves)
    return None if None in signature else (tree, signature)


_HELD = ByObject()
"""The signatures of placed arguments (`place_with`), made once per object."""
_NONE = object()


def _held_signature(arg):
    found = _HELD.get(arg, _NONE)
    return _HELD.put(arg, _signature(arg)) if found is _NONE else found


@functools.cache
def _default_sharding():
    return jax.sharding.SingleDeviceSharding(jax.devices()[0])


# --- the jitted function --------------------------------------------------------------------------


class Program:
    """`jax.jit(fn, static_argnums)` whose programs are kept (module doc). A call with keyword
    arguments is the plain `jax.jit` call."""

    def __init__(self, fn: Callable, static_argnums=()):
        functools.update_wrapper(self, fn)
        self.jitted = jax.jit(unpacking(fn), static_argnums=static_argnums)
        self.name = f"{fn.__module__}.{fn.__qualname__}"
        self.static_argnums = (
            (static_argnums,) if isinstance(static_argnums, int) else tuple(static_argnums)
        )
        self._programs: dict = {}
        self._lock = threading.Lock()
        if _register_cache is not None:  # (`jax.clear_caches()` drops these programs too)
            _register_cache(self, self.name)

    def cache_clear(self) -> None:
        """Forget the programs of this process (they stay in the cache folder)."""
        self._programs.clear()

    def cache_info(self) -> int:
        return len(self._programs)

    def cache_keys(self) -> list:
        return list(self._programs)

    def _cache_size(self) -> int:
        """The programs this function holds in this process (as `jax.jit`'s `_cache_size`):
        those kept here and those `jax.jit` compiled (under a trace, or not keepable)."""
        kept = sum(1 for c in self._programs.values() if c is not None)
        return kept + self.jitted._cache_size()

    def lower(self, *args, **kwargs):
        return self.jitted.lower(*args, **kwargs)

    def __call__(self, *args, **kwargs):
        if kwargs or tracing():
            return self.jitted(*args, **kwargs)
        return self.concrete(*args)

    def concrete(self, *args):
        """The call on concrete arguments, by the kept program also where a transformation is
        in progress that does not stage them: the primal values of `jax.grad` or `jax.jvp`
        outside `jit`, a primitive's evaluation. The answer is then concrete, as that of the
        jitted function would be. Where an argument is a tracer it is the `jax.jit` call."""
        x64 = _read_config("jax_enable_x64")
        statics = self.static_argnums
        dynamic, memo, placed = [], [], list(args)
        for i, arg in enumerate(args):
            if i in statics:
                memo.append(arg)
                continue
            kind = type(arg)
            if kind is np.ndarray:  # (the usual argument: its signature inline)
                signature = (arg.shape, canonical(arg.dtype, x64), False)
            elif kind in PACKERS:
                arg = placed[i] = PACKERS[kind](arg)
                signature = _held_signature(arg)
            else:
                signature = _signature(arg)
            if signature is None:
                return self.jitted(*args)
            memo.append(signature)
            dynamic.append(arg)
        memo.append(x64)
        try:
            memo = tuple(memo)
            compiled = self._programs.get(memo, False)
        except TypeError:  # (an unhashable static argument: as jax.jit says it)
            return self.jitted(*args)
        if compiled is False:
            compiled = self._find(memo, placed)
        if compiled is None:
            return self.jitted(*args)
        return compiled(*dynamic)

    def _find(self, memo, args):
        """The compiled program for `memo` (None: compile through `jax.jit`), loaded from the
        cache or compiled and written to it; with the cache off, compiled for this process.
        `args` as the program takes them (packed: `place_with`)."""
        with self._lock:
            if memo in self._programs:
                return self._programs[memo]
            compiled = None
            options = _options(args, self.static_argnums)
            try:
                # (Several processes of one JAX program, `jax.distributed`: a program is
                # compiled for this process's device of the global device list; not kept.)
                key = self._key(memo, options) if jax.process_count() == 1 else None
            except Unkeyable:
                key = None
            where = files.folder() if key is not None else None
            if where is not None:
                path = files.entry_path(where, self.name, key)
                compiled = files.load(path, key)
                if compiled is not None:
                    compiled = _Loaded(compiled, self, memo, args, path, key)
                else:
                    compiled = self._compile(args, path, key)
            elif key is not None:
                compiled = self._compile(args)
            self._programs[memo] = compiled
            return compiled

    def _compile(self, args, path: Path | None = None, key: str = ""):
        """Compile for `args`; with a `path`, write the program there (from a background
        thread)."""
        compiled = compile_with(self.jitted.lower(*args), _options(args, self.static_argnums))
        if path is not None:
            files.write_later(path, key, compiled)
        return compiled

    def _key(self, memo, options: dict) -> str:
        """`memo` (the arguments' signatures and the static arguments) as a description that
        holds across processes, with everything else that shapes the program."""
        parts = [self.name, f"options {stable(options)}"]
        for i, item in enumerate(memo[:-1]):
            if i in self.static_argnums:
                parts.append(f"static {stable(item)}")
            elif (
                isinstance(item, tuple)
                and len(item) == 2
                and isinstance(item[0], jax.tree_util.PyTreeDef)
            ):
                parts.append(f"{treedef(item[0])} {_describe(item[1])}")
            else:
                parts.append(_describe(item))
        return "\n".join([*parts, files.environment(), files.versions(), files.cpu()])


def _options(args, static_argnums) -> dict:
    """XLA's options for a program of `args`: `SMALL_OPTIONS` for a small one on the CPU."""
    if next(iter(_default_sharding().device_set)).platform != "cpu":
        return {}
    for i, arg in enumerate(args):
        if i in static_argnums or type(arg) in PACKERS or isinstance(arg, Packed):
            continue
        if any(np.size(x) > SMALL for x in jax.tree.leaves(arg)):
            return {}
    return dict(SMALL_OPTIONS)


def compile_with(lowered, options: dict):
    """`lowered.compile(options)`, XLA's backend options (`options["xla_backend_extra_options"]`,
    a dict of strings) given through `_backend_options`; an option this jaxlib does not know is
    dropped (found once a process; the cache key keeps the options asked for, the same in every
    process)."""
    options = {k: v for k, v in options.items() if k not in _UNSUPPORTED}
    extra = options.pop("xla_backend_extra_options", None)
    try:
        with compiling_with(extra):
            return lowered.compile(compiler_options=options or None)
    except Exception as err:
        unknown = [k for k in options if "No such compile option" in str(err) and k in str(err)]
        if not unknown:
            raise
        _UNSUPPORTED.update(unknown)
        kept = {k: v for k, v in options.items() if k not in unknown}
        return compile_with(lowered, {**kept, "xla_backend_extra_options": extra})


def _describe(signature) -> str:
    """A leaf signature (or a tuple of them) as text: shapes, dtypes, weak types, kinds."""
    if isinstance(signature, type):
        return signature.__name__
    if isinstance(signature, np.dtype):
        return signature.str
    if isinstance(signature, tuple):
        return f"({','.join(_describe(x) for x in signature)})"
    return repr(signature)


class _Loaded:
    """A program loaded from the cache, checked by its first call: where that fails (an entry
    that loads but does not run), one warning, the entry deleted, and a compilation."""

    def __init__(self, compiled, program: Program, memo, args, path: Path, key: str):
        self.compiled, self.program, self.memo = compiled, program, memo
        self.args, self.path, self.key = args, path, key

    def __call__(self, *dynamic):
        try:
            out = jax.block_until_ready(self.compiled(*dynamic))
        except Exception as err:  # (whatever is wrong with it: compile instead)
            files.warn_once(
                "run", f"a program in its cache, {self.path}, fails ({err}); compiling."
            )
            self.path.unlink(missing_ok=True)
            compiled = self.program._compile(self.args, self.path, self.key)
            self.program._programs[self.memo] = compiled
            return compiled(*dynamic)
        self.program._programs[self.memo] = self.compiled  # (checked: called directly now)
        return out


def program(fn: Callable | None = None, *, static_argnums=()):
    """`Program(fn, static_argnums)`; as a decorator with or without arguments."""
    if fn is None:
        return functools.partial(program, static_argnums=static_argnums)
    return Program(fn, static_argnums)
