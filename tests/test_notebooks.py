"""Every notebook in notebooks/ runs from top to bottom without error, in small size.

Each notebook is executed in a fresh kernel with `COBOT_IK_NOTEBOOK_SMALL=1` (small batches);
any cell error fails the test (nbclient raises `CellExecutionError`), and so do the notebooks'
own asserts. The notebook files are not written back.

Compiling the solvers dominates the run time even at small size, so the kernel shares the
run's persistent compilation cache (set up in conftest.py, passed on in the environment).

The kernel is always this interpreter (the project's venv): only ipykernel's native kernel spec
is used, whose command is `sys.executable -m ipykernel_launcher`, never a `python3` kernel spec
found in some Jupyter data directory (the one the ipykernel wheel installs into the venv says
`python`, which would be whatever python is first on PATH).

To re-execute the notebooks in place at full size, keeping the outputs that are committed:

    .venv/bin/python tests/test_notebooks.py [notebooks/NAME.ipynb ...]
"""

import os
import pathlib
import sys

# Silence jupyter_core's old path-migration DeprecationWarning (warnings are errors here); the
# kernel inherits it.
os.environ.setdefault("JUPYTER_PLATFORM_DIRS", "1")

import nbformat
import pytest
from jupyter_client.kernelspec import NATIVE_KERNEL_NAME, KernelSpecManager
from jupyter_client.manager import AsyncKernelManager
from nbclient import NotebookClient

NOTEBOOK_DIR = pathlib.Path(__file__).parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
CELL_TIMEOUT = 600  # s


class ThisPythonKernel(AsyncKernelManager):
    """A kernel manager that only knows ipykernel's native spec: the kernel runs
    `sys.executable -m ipykernel_launcher` (no kernel directory is searched)."""

    def _kernel_spec_manager_default(self) -> KernelSpecManager:
        return KernelSpecManager(kernel_dirs=[])


def execute(path: pathlib.Path, small: bool, env=None) -> nbformat.NotebookNode:
    """Run the notebook at `path` in a fresh kernel, in its own folder, with the environment
    `env` (default this process's); return it with its outputs."""
    nb = nbformat.read(path, as_version=4)
    env = dict(os.environ if env is None else env)
    env.pop("COBOT_IK_NOTEBOOK_SMALL", None)
    if small:
        env["COBOT_IK_NOTEBOOK_SMALL"] = "1"
    client = NotebookClient(
        nb,
        timeout=CELL_TIMEOUT,
        record_timing=False,
        kernel_name=NATIVE_KERNEL_NAME,
        kernel_manager_class=ThisPythonKernel,
        resources={"metadata": {"path": str(path.parent)}},
    )
    client.execute(env=env)
    return nb


def test_there_are_notebooks():
    assert NOTEBOOKS, f"no notebooks in {NOTEBOOK_DIR}"


def test_the_kernel_is_this_interpreter():
    argv = ThisPythonKernel(kernel_name=NATIVE_KERNEL_NAME).kernel_spec.argv
    assert argv[:3] == [sys.executable, "-m", "ipykernel_launcher"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path: pathlib.Path):
    before = path.read_bytes()
    nb = execute(path, small=True)
    errors = [
        o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"
    ]
    assert not errors
    assert path.read_bytes() == before  # not written back


if __name__ == "__main__":
    for name in sys.argv[1:] or [str(p) for p in NOTEBOOKS]:
        target = pathlib.Path(name).resolve()
        nbformat.write(execute(target, small=False), target)
        print(f"executed {target}")
