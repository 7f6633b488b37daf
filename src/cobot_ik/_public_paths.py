"""The public modules' paths: `cobot_ik.swivel`, `cobot_ik.tracking`, ... name the modules of
the subpackages that hold them (`cobot_ik.choice.swivel`, `cobot_ik.paths.tracking`, ...).

The code lives in subpackages by concern (docs/architecture.md); users, the documentation, the
notebooks and the tests call the public modules by the paths they have always had. Each such
path is the subpackage's module itself, not a copy or a module that imports from it:
`cobot_ik.swivel is cobot_ik.choice.swivel`, so that `monkeypatch.setattr` on either patches
the code that runs, and every name of the module (a private one too) is there.

`install(package)`, called by `cobot_ik/__init__.py` once it has imported the library, enters
each public module that is loaded by then in `sys.modules` under its public path, and as an
attribute of the package (where the import system puts a submodule). The others (`plot`, which
loads matplotlib) are found by `Finder`, on `sys.meta_path`, when they are first imported, so
that `import cobot_ik` loads no more than it did. (`cobot_ik.cli`, which `python -m` runs, and
`cobot_ik.paper` and `cobot_ik.objectives` are modules at those paths: none is listed here.)
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys

PUBLIC_PATHS = {
    "batching": "core.batching",
    "status": "arm.status",
    "robot": "arm.robot",
    "kinematics": "arm.kinematics",
    "rotations": "arm.rotations",
    "analytic": "arm.analytic",
    "closed_form": "arm.closed_form",
    "feasible": "arm.feasible",
    "swivel": "choice.swivel",
    "profiles": "choice.profiles",
    "trajectory": "paths.trajectory",
    "integrators": "paths.integrators",
    "tracking": "paths.tracking",
    "retiming": "paths.retiming",
    "descriptions": "files.descriptions",
    "plot": "figures.plot",
    "view": "figures.view",
}
"""Public module paths below the package, and the modules of the subpackages they name."""


class Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports `package.NAME` of `PUBLIC_PATHS` as the module it names, the same object."""

    def __init__(self, package: str):
        self.package = package

    def find_spec(self, fullname: str, path=None, target=None):
        package, _, name = fullname.rpartition(".")
        if package != self.package or name not in PUBLIC_PATHS:
            return None
        return importlib.machinery.ModuleSpec(fullname, self)

    def create_module(self, spec):
        name = spec.name.rpartition(".")[2]
        module = importlib.import_module(f"{self.package}.{PUBLIC_PATHS[name]}")
        spec.loader_state = module.__spec__
        return module

    def exec_module(self, module) -> None:
        # (the import system gave the module this path's spec: it gets its own back)
        module.__spec__ = module.__spec__.loader_state


def install(package: str) -> None:
    """The public paths of `package` (its `__name__`: a copy under another name has its own):
    the modules loaded now at once, the others by a `Finder` when imported."""
    parent = sys.modules[package]
    for name, path in PUBLIC_PATHS.items():
        module = sys.modules.get(f"{package}.{path}")
        if module is not None:
            sys.modules.setdefault(f"{package}.{name}", module)
            setattr(parent, name, module)
    if not any(isinstance(f, Finder) and f.package == package for f in sys.meta_path):
        sys.meta_path.append(Finder(package))
