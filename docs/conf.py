"""Sphinx configuration of the cobot-ik documentation (make docs).

The API reference (docs/api) is autodoc of the package's Google-style docstrings (napoleon); the
other pages are MyST markdown, and the notebooks (docs/notebooks, a link to ../notebooks) are
rendered as committed, with their outputs, without being executed.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

# JAX on the CPU, quietly: no search for accelerators, none of their warnings. Importing
# cobot_ik compiles nothing. (jax_enable_x64 is left off: no signature shows a dtype.)
os.environ["JAX_PLATFORMS"] = "cpu"
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

import cobot_ik

# -- Project ---------------------------------------------------------------------------------------

project = "cobot-ik"
author = "cobot-ik contributors"
copyright = "cobot-ik contributors"
version = release = cobot_ik.__version__

# -- General ---------------------------------------------------------------------------------------

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "myst_nb",
]

# Pages are MyST markdown (.md) and notebooks (.ipynb), both read by myst_nb.
root_doc = "index"
exclude_patterns = [
    "_build",
    "Thumbs.db",
    ".DS_Store",
    "**/.ipynb_checkpoints",
    "notebooks/figures",
]

# Docstrings write code in single backticks (`q_min`, `ik(robot, T)`).
default_role = "code"

# -- autodoc and napoleon --------------------------------------------------------------------------

# Each page lists its names (and a class the members it documents), so that every object is
# documented once, under the name users call it by (`cobot_ik.solve`, not `cobot_ik.swivel.solve`).
autodoc_member_order = "bysource"
# The signatures carry the annotations; the descriptions say the shapes and units.
autodoc_typehints = "signature"
autodoc_preserve_defaults = True
autodoc_class_signature = "mixed"
autodoc_inherit_docstrings = False

napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_include_init_with_doc = False
napoleon_use_rtype = False
napoleon_use_param = False  # "q_min, q_max: joint limits" stays one entry, as written
napoleon_use_ivar = False
napoleon_attr_annotations = False  # the descriptions give shapes and units

# -- MyST and notebooks ----------------------------------------------------------------------------

# The committed notebooks are executed; the site shows their outputs as they are.
nb_execution_mode = "off"
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3

# -- HTML ------------------------------------------------------------------------------------------

html_theme = "furo"
html_title = f"cobot-ik {release}"


# -- Docstrings of data ----------------------------------------------------------------------------


def _defining_module_doc(name: str, obj) -> list[str] | None:
    """The docstring under the assignment of a re-exported constant (`cobot_ik.PAPER_ARM` is
    assigned and documented in cobot_ik.robot), from the module that assigns it."""
    from sphinx.pycode import ModuleAnalyzer

    modname, _, attr = name.rpartition(".")
    for other in sorted(sys.modules):
        module = sys.modules[other]
        if other == modname or not other.startswith("cobot_ik.") or module is None:
            continue
        if getattr(module, attr, None) is not obj:
            continue
        try:
            docs = ModuleAnalyzer.for_module(other).find_attr_docs()
        except Exception:  # (a module without source)
            continue
        if ("", attr) in docs:
            return list(docs["", attr])
    return None


# -- Preformatted blocks ---------------------------------------------------------------------------

_NAPOLEON_SECTIONS = {
    "args", "arguments", "attributes", "example", "examples", "keyword args", "methods", "note",
    "notes", "other parameters", "parameters", "raises", "returns", "see also", "todo",
    "warning", "warnings", "warns", "yields",
}  # fmt: skip


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _preformatted(app, what, name, obj, options, lines) -> None:
    """An indented block after a blank line, below a paragraph of the docstring's top level,
    is preformatted in this package's docstrings (a formula, a table, an example call): keep
    its lines and spacing as a literal block, instead of a block quote that joins its lines.
    Blocks inside napoleon's sections, lists and directives are left alone, and so are blocks
    that hold inline markup (`code`): those are text."""
    i = 1
    while i < len(lines):
        line = lines[i]
        if line.strip() and _indent(line) > 0 and not lines[i - 1].strip():
            j = i - 1
            while j >= 0 and not lines[j].strip():
                j -= 1
            start = j  # the first line of the paragraph above
            while start > 0 and lines[start - 1].strip():
                start -= 1
            head = lines[start]
            prev = lines[j].strip()
            top_level = j >= 0 and all(_indent(x) == 0 for x in lines[start : j + 1])
            end = i
            while end < len(lines) and (not lines[end].strip() or _indent(lines[end]) > 0):
                end += 1
            if (
                top_level
                and not prev.endswith("::")
                and not head.startswith(("- ", "* ", ".. ", ">>>"))
                and not (prev.endswith(":") and prev[:-1].lower() in _NAPOLEON_SECTIONS)
                and not any("`" in x for x in lines[i:end])
            ):
                lines[i:i] = ["::", ""]
                end += 2
            i = end
            continue
        i += 1


def _data_docstring(app, what, name, obj, options, lines) -> None:
    if what != "data":
        return
    from sphinx.pycode import ModuleAnalyzer

    modname, _, attr = name.rpartition(".")
    if ("", attr) not in ModuleAnalyzer.for_module(modname).find_attr_docs():
        # autodoc fell back on the docstring of the value's class (Robot's for a preset)
        found = _defining_module_doc(name, obj)
        lines[:] = found if found is not None else []


_PLAIN: dict[int, list[str]] = {}


def _save_plain(app, what, name, obj, options, lines) -> None:
    if what in ("data", "attribute", "property"):
        _PLAIN[id(lines)] = list(lines)


def _restore_plain(app, what, name, obj, options, lines) -> None:
    # The docstrings of constants, attributes and properties are prose, not Google style:
    # napoleon would read their first "word: ..." as a type ("m: the range of a link length").
    plain = _PLAIN.pop(id(lines), None)
    if plain is not None:
        lines[:] = plain


def setup(app) -> None:
    # In this order, napoleon's (priority 500) between the last two.
    app.connect("autodoc-process-docstring", _data_docstring, priority=100)
    app.connect("autodoc-process-docstring", _preformatted, priority=200)
    app.connect("autodoc-process-docstring", _save_plain, priority=300)
    app.connect("autodoc-process-docstring", _restore_plain, priority=900)
