"""The examples of README.md run as written."""

import pathlib
import re


def test_readme_examples_run(capsys):
    readme = pathlib.Path(__file__).parents[1] / "README.md"
    blocks = re.findall(r"```python\n(.*?)```", readme.read_text(), flags=re.S)
    assert len(blocks) >= 2, "README.md lacks its python examples"
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {})
    printed = capsys.readouterr().out
    assert "(8, 7)" in printed and "(3001, 7)" in printed
    assert "2.598 s instead of 3 s, worst |qd| / qd_max 1.000" in printed
