"""The examples of README.md and of the documentation's pages run as written, and print what
the pages say they print."""

import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
EXAMPLE = re.compile(r"```python\n(.*?)```(?:\n```\n(.*?)```)?", flags=re.S)
"""A python block, and the plain block right after it: the output it prints."""


def run_examples(page: pathlib.Path, capsys) -> tuple[str, list[tuple[str, str]]]:
    """Run each python block of `page` in a namespace of its own: what they all printed, and
    `(printed, shown)` for each block that shows its output in a plain block after it."""
    capsys.readouterr()
    printed, shown = [], []
    for code, output in EXAMPLE.findall(page.read_text()):
        exec(compile(code, str(page.relative_to(ROOT)), "exec"), {})
        printed.append(capsys.readouterr().out)
        if output:
            shown.append((printed[-1], output))
    return "".join(printed), shown


def test_readme_examples_run(capsys):
    printed, shown = run_examples(ROOT / "README.md", capsys)
    assert "2.598 s instead of 3 s, worst |qd| / qd_max 1.000" in printed
    assert "(8, 7)" in printed and "\nTrue True True\n" in printed  # as README's comments say
    for out, output in shown:
        assert out == output


@pytest.mark.parametrize("page", [p for p in PAGES[1:] if "```python" in p.read_text()],
                         ids=lambda p: str(p.relative_to(ROOT)))  # fmt: skip
def test_documentation_examples_run_and_print_what_they_show(page, capsys):
    for out, output in run_examples(page, capsys)[1]:
        assert out == output


def test_readme_is_an_introduction():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    commit = r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}\b"
    assert not re.search(commit, text), "README.md names commits: history goes to CHANGELOG.md"
    for link in re.findall(r"\]\(([^)#]+)", text):
        assert (ROOT / link).exists() or link.startswith("http"), link
