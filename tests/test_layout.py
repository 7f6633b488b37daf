"""The package's layout (docs/architecture.md): its parts import one way, without exception,
and in no cycle; no module imports an underscore name of another; and each public
module path names the module of its subpackage, the same object.

The imports are read from the sources: every `import` of a module, at its top or inside a
function, so that an import made when called counts as any other.
"""

import ast
import importlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

import cobot_ik
from cobot_ik._public_paths import PUBLIC_PATHS

SOURCE = Path(__file__).resolve().parents[1] / "src"
PACKAGE = "cobot_ik"

BELOW = {
    "_version": set(),
    "_public_paths": set(),
    "core": {"_version"},
    "arm": {"core"},
    "objectives": {"core", "arm"},
    "files": {"core", "arm"},
    "choice": {"core", "arm", "objectives"},
    "paths": {"core", "arm"},
    "figures": {"core", "arm", "objectives", "files", "choice", "paths"},
    "paper": {"core", "arm", "paths"},
}
BELOW[PACKAGE] = set(BELOW) | {"_public_paths"}  # (the package's face: not the command)
BELOW["command"] = set(BELOW) - {"_public_paths"}
BELOW["cli"] = {"command", "_version"}
"""What each part of the package (a subpackage, or a module at the top, `cobot_ik` its
`__init__`) may import besides itself: the layers of docs/architecture.md."""

UPWARDS: set = set()
"""The imports against the layers, each stated in docs/architecture.md: none (`Robot.from_urdf`
and `Robot.from_mjcf` call the readers that `files.descriptions` enters in
`robot.FILE_READERS`)."""


def modules() -> dict[str, Path]:
    found = {}
    for path in sorted((SOURCE / PACKAGE).rglob("*.py")):
        parts = path.relative_to(SOURCE).with_suffix("").parts
        found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


MODULES = modules()


def part(module: str) -> str:
    """The part of the package that holds `module`."""
    names = module.split(".")
    return names[1] if len(names) > 1 else PACKAGE


def imports() -> list[tuple[str, str, str]]:
    """`(module, imported module, name)` for every import of the package by its modules; `name`
    is "" where the module itself is imported."""
    found = []
    for module, path in MODULES.items():
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                found += [
                    (module, a.name, "") for a in node.names if a.name.split(".")[0] == PACKAGE
                ]
            elif isinstance(node, ast.ImportFrom):
                base = package
                for _ in range(node.level - 1):
                    base = base.rpartition(".")[0]
                source = node.module if not node.level else base
                if node.level and node.module:
                    source = f"{base}.{node.module}"
                if source.split(".")[0] != PACKAGE:
                    continue
                for a in node.names:
                    sub = f"{source}.{a.name}"
                    found.append((module, sub, "") if sub in MODULES else (module, source, a.name))
    return found


def test_the_sources_are_read():
    assert {"cobot_ik.arm.robot", "cobot_ik.choice.swivel", "cobot_ik.cli"} <= set(MODULES)
    assert ("cobot_ik.files.descriptions", "cobot_ik.arm.robot", "Robot") in imports()
    assert {part(m) for m in MODULES} <= set(BELOW), "a part of the package not in BELOW"


def test_the_parts_import_one_way():
    against = sorted(
        {
            f"{module} imports {target}"
            for module, target, _ in imports()
            if part(target) not in BELOW[part(module)] | {part(module)}
            and (module, target) not in UPWARDS
        }
    )
    assert not against, f"imports against the layers of docs/architecture.md: {against}"


def test_no_import_cycle():
    graph = {m: set() for m in MODULES}
    for module, target, _ in imports():
        if target != module and (module, target) not in UPWARDS:
            graph[module].add(target)
    done, path = set(), []

    def visit(m):  # depth first; a module met again on the current path closes a cycle
        if m in path:
            cycle = [*path[path.index(m) :], m]
            raise AssertionError(f"an import cycle: {' -> '.join(cycle)}")
        if m in done:
            return
        path.append(m)
        for target in sorted(graph[m]):
            visit(target)
        path.pop()
        done.add(m)

    for m in sorted(graph):
        visit(m)


def test_no_module_imports_an_underscore_name_of_another():
    private = sorted(
        {
            f"{module}: {target}.{name}"
            for module, target, name in imports()
            if name.startswith("_") and not (name.startswith("__") and name.endswith("__"))
        }
    )
    assert not private, (
        f"underscore names imported from another module: {private} (a helper that several"
        " modules share is a public name in a private module)"
    )


@pytest.mark.parametrize("name", sorted(PUBLIC_PATHS))
def test_a_public_path_is_the_module_of_its_subpackage(name):
    module = importlib.import_module(f"{PACKAGE}.{PUBLIC_PATHS[name]}")
    assert importlib.import_module(f"{PACKAGE}.{name}") is module
    assert sys.modules[f"{PACKAGE}.{name}"] is module
    assert getattr(cobot_ik, name) is module
    assert module.__name__ == module.__spec__.name == f"{PACKAGE}.{PUBLIC_PATHS[name]}"
    assert f"{PACKAGE}.{name}" not in MODULES, f"a file of its own at cobot_ik.{name}"


def test_the_public_paths_in_a_new_process():
    """`import cobot_ik` loads no module that it did not load before the subpackages (`plot`,
    matplotlib); `plot` is found when imported, by `import` and by `from cobot_ik import`."""
    code = (
        "import sys, cobot_ik\n"
        "assert 'matplotlib' not in sys.modules and 'cobot_ik.figures.plot' not in sys.modules\n"
        "assert 'cobot_ik.command._io' not in sys.modules\n"
        "from cobot_ik import plot\n"
        "from cobot_ik.plot import configurations\n"
        "import cobot_ik.plot\n"
        "assert plot is cobot_ik.plot is cobot_ik.figures.plot is sys.modules['cobot_ik.plot']\n"
        "assert configurations is cobot_ik.figures.plot.configurations\n"
        "assert plot.__spec__.name == 'cobot_ik.figures.plot'\n"
    )
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    subprocess.run([sys.executable, "-c", code], check=True, env=env)
