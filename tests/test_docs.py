"""The API reference (docs/api) documents every public name of the package, each once.

Read from the sources (the autodoc directives of docs/api and the imports of src/cobot_ik), so
that it runs without Sphinx: a public name added without a reference entry fails here, not
only in `make docs`.
"""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "src"
API = ROOT / "docs" / "api"
PACKAGE = "cobot_ik"

# `.. autofunction:: cobot_ik.fk` (reST, or MyST's {eval-rst}) and ```{autofunction} cobot_ik.fk
DIRECTIVE = re.compile(
    r"^[ \t]*(?:\.\.[ \t]+auto(\w+)::|`{3,}\{auto(\w+)\})[ \t]*([\w.]+)[ \t]*$", re.M
)
KINDS = {"module", "class", "function", "data", "exception", "decorator"}


def read_public_paths() -> dict[str, str]:
    """`PUBLIC_PATHS` of cobot_ik/_public_paths.py, as full names: the public module paths
    (`cobot_ik.swivel`) and the modules of the subpackages they name (`cobot_ik.choice.swivel`)."""
    for node in ast.parse((SOURCE / PACKAGE / "_public_paths.py").read_text()).body:
        if isinstance(node, ast.Assign) and [t.id for t in node.targets] == ["PUBLIC_PATHS"]:
            table = ast.literal_eval(node.value)
            return {f"{PACKAGE}.{k}": f"{PACKAGE}.{v}" for k, v in table.items()}
    raise AssertionError("cobot_ik/_public_paths.py assigns no PUBLIC_PATHS")


PUBLIC_PATHS = read_public_paths()


def located(name: str) -> str:
    """`name` (a module, or a name in one) with a public module path replaced by the module of
    the subpackage it names: `cobot_ik.swivel.solve` -> `cobot_ik.choice.swivel.solve`."""
    for public, module in PUBLIC_PATHS.items():
        if name == public or name.startswith(f"{public}."):
            return module + name[len(public) :]
    return name


def public_path(name: str) -> str:
    """`located`'s inverse: `name` by the public path of its module, where it has one."""
    for public, module in PUBLIC_PATHS.items():
        if name == module or name.startswith(f"{module}."):
            return public + name[len(module) :]
    return name


def module_path(name: str) -> Path | None:
    """The source file of module `name` of the package (by its public path or where it lives),
    or None if there is no such module."""
    base = SOURCE.joinpath(*located(name).split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


@functools.cache
def parse(module: str) -> ast.Module:
    return ast.parse(module_path(module).read_text(), filename=str(module_path(module)))


def imported_from(module: str, node: ast.ImportFrom) -> str:
    """The absolute name of the module an `from ... import` statement of `module` reads."""
    if not node.level:
        return node.module
    package = module if module_path(module).name == "__init__.py" else module.rpartition(".")[0]
    for _ in range(node.level - 1):
        package = package.rpartition(".")[0]
    return f"{package}.{node.module}" if node.module else package


def bindings(module: str) -> dict[str, ast.AST]:
    """The names a module binds at its top level: definitions, assignments and imports."""
    names: dict[str, ast.AST] = {}
    for node in parse(module).body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names[node.name] = node
        elif isinstance(node, ast.Assign):
            for target in node.targets:
                if isinstance(target, ast.Name):
                    names[target.id] = node
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names[node.target.id] = node
        elif isinstance(node, ast.ImportFrom):
            for alias in node.names:
                names[alias.asname or alias.name] = node
    return names


def origin(module: str, name: str) -> tuple[str, str] | None:
    """Where `module.name` is defined: `(module, name)` of its definition, `(submodule, "")` for
    a module, None if `module` does not bind `name` (modules by where they live)."""
    module = located(module)
    node = bindings(module).get(name)
    if node is None:
        return (f"{module}.{name}", "") if module_path(f"{module}.{name}") else None
    if not isinstance(node, ast.ImportFrom):
        return (module, name)
    source = imported_from(module, node)
    original = next(a.name for a in node.names if (a.asname or a.name) == name)
    if not source.startswith(PACKAGE):
        return (source, original)
    if source == module:  # `from . import submodule` in a package's __init__
        return (f"{module}.{original}", "") if module_path(f"{module}.{original}") else None
    return origin(source, original)


def public_names(module: str) -> list[str]:
    """`__all__` of a module; without one, its explicit re-exports (`from .x import y as y`,
    the convention of cobot_ik/__init__.py) and its own public definitions."""
    node = bindings(module).get("__all__")
    if isinstance(node, ast.Assign):
        return list(ast.literal_eval(node.value))
    names = []
    for name, node in bindings(module).items():
        if name.startswith("_"):
            continue
        if isinstance(node, ast.ImportFrom):
            if any(a.asname == a.name == name for a in node.names):
                names.append(name)
        else:
            names.append(name)
    return names


def public_modules() -> list[str]:
    """The modules of the package without a private (underscored) part in their name that
    declare `__all__` (cobot_ik.cli, the command line, declares none: its guide documents it)."""
    modules = []
    for path in sorted((SOURCE / PACKAGE).rglob("*.py")):
        parts = path.relative_to(SOURCE).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if any(part.startswith("_") for part in parts):
            continue
        module = ".".join(parts)
        if "__all__" in bindings(module):
            modules.append(module)
    return modules


def directives() -> list[tuple[str, str, str]]:
    """`(file, kind, target)` of every autodoc directive of docs/api."""
    found = []
    for path in sorted(API.rglob("*")):
        if path.suffix not in (".md", ".rst"):
            continue
        for match in DIRECTIVE.finditer(path.read_text()):
            kind = match.group(1) or match.group(2)
            found.append((path.relative_to(ROOT).as_posix(), kind, match.group(3)))
    return found


def resolve(target: str) -> tuple[str, str] | None:
    """The origin of a dotted name of the package (a module, or a module's attribute)."""
    target = located(target)
    if module_path(target):
        return (target, "")
    module, _, name = target.rpartition(".")
    if not module or not module_path(module):
        return None
    return origin(module, name)


def test_the_api_reference_has_directives():
    assert API.is_dir(), "docs/api is missing"
    assert len(directives()) > 50, "docs/api holds (almost) no autodoc directives"


def test_every_top_level_name_is_in_the_reference():
    names = public_names(PACKAGE)
    assert {"solve", "Robot", "track", "retime", "paper"} <= set(names)  # (the parse works)
    targets = {target for _, _, target in directives()}
    missing = [name for name in names if f"{PACKAGE}.{name}" not in targets]
    assert not missing, (
        f"public names of cobot_ik without an autodoc directive in docs/api: {missing} (add"
        " `.. autofunction:: cobot_ik.NAME`, autoclass, autodata or, for a module, automodule)"
    )


def test_every_public_name_of_the_submodules_is_in_the_reference():
    documented = {resolve(target) for _, _, target in directives()}
    modules = public_modules()
    assert {located(f"{PACKAGE}.{m}") for m in ("objectives", "plot", "paper")} <= set(modules)
    missing = [
        public_path(f"{module}.{name}")
        for module in modules
        for name in public_names(module)
        if origin(module, name) not in documented
    ]
    assert not missing, (
        f"names in the __all__ of public modules documented nowhere in docs/api: {missing}"
        " (document each under the name users call it by, cobot_ik.NAME where the top level"
        " exports it)"
    )


def test_every_directive_names_an_object_of_the_package():
    for file, kind, target in directives():
        assert kind in KINDS, f"{file}: auto{kind}:: {target}: not a directive of this test"
        assert target.startswith(f"{PACKAGE}."), f"{file}: {target} is not in cobot_ik"
        assert resolve(target) is not None, f"{file}: {target} does not exist"
        assert "._" not in target, f"{file}: {target} is private"
        inside = [m for m in PUBLIC_PATHS.values() if target == m or target.startswith(f"{m}.")]
        assert not inside, (
            f"{file}: {target} is documented by the path of its subpackage; document it under"
            " its public path (cobot_ik/_public_paths.py), the name users call it by"
        )
        assert (kind == "module") == (module_path(target) is not None), (
            f"{file}: auto{kind}:: {target}: automodule is for modules, and only for them"
        )


def test_each_object_is_documented_once():
    seen: dict[tuple[str, str], str] = {}
    for file, _, target in directives():
        where = resolve(target)
        assert where not in seen, (
            f"{file}: {target} documents the object that {seen[where]} already documents"
            " (document it once, under the name users call it by)"
        )
        seen[where] = target
