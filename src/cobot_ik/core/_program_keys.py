"""The keys of kept programs (`_programs`): descriptions of static arguments that are the same
in every process. Python numbers and strings, containers of them, NumPy arrays and dtypes,
pytree structures, and the library's own functions, classes, dataclasses and objects with a
`program_key` have one (`stable`); anything else, a user's function above all, is `Unkeyable`:
its programs are compiled in each process and never written.
"""

from __future__ import annotations

import dataclasses
import hashlib

import jax
import numpy as np

__all__ = ["Unkeyable", "stable", "treedef"]


class Unkeyable(Exception):
    """A static argument with no description that holds across processes (a user's function)."""


def _own(t) -> bool:
    return getattr(t, "__module__", "").split(".")[0] == "cobot_ik"


def _name(x) -> str:
    qualname = getattr(x, "__qualname__", None)
    if not _own(x) or not qualname or "<" in qualname:  # (no lambdas, no local functions)
        raise Unkeyable(repr(x))
    return f"{x.__module__}.{qualname}"


_CONTAINERS = (tuple, list, dict, type(None))


def treedef(tree) -> str:
    data = tree.node_data()
    if data is None:
        return "*"
    kind, aux = data
    name = kind.__name__ if kind in _CONTAINERS else _name(kind)
    children = ",".join(treedef(c) for c in tree.children())
    return f"{name}[{stable(aux)}]({children})"


def stable(x) -> str:
    """A description of a static argument that is the same in every process, or `Unkeyable`:
    Python numbers and strings, containers of them, NumPy arrays and dtypes, pytree structures,
    and the library's own functions, classes, dataclasses and objects with a `program_key`."""
    if x is None or isinstance(x, bool | int | float | complex | str | bytes):
        return f"{type(x).__name__}:{x!r}"
    if isinstance(x, tuple | list):
        return f"{type(x).__name__}({','.join(stable(y) for y in x)})"
    if isinstance(x, dict):
        return f"dict({','.join(f'{stable(k)}:{stable(x[k])}' for k in sorted(x, key=repr))})"
    if isinstance(x, np.dtype):
        return f"dtype:{x.str}"
    if isinstance(x, np.ndarray | np.generic):
        x = np.asarray(x)
        return f"array:{x.dtype.str}{x.shape}:{hashlib.sha256(x.tobytes()).hexdigest()}"
    if isinstance(x, jax.tree_util.PyTreeDef):
        return treedef(x)
    if isinstance(x, type) or (callable(x) and hasattr(x, "__qualname__")):
        return _name(x)
    if _own(type(x)) and hasattr(x, "program_key"):
        return f"{_name(type(x))}<{stable(x.program_key())}>"
    if _own(type(x)) and dataclasses.is_dataclass(x):
        fields = ",".join(f"{f.name}={stable(getattr(x, f.name))}" for f in dataclasses.fields(x))
        return f"{_name(type(x))}({fields})"
    raise Unkeyable(repr(x))
