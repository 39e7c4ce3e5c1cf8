"""The README's Python examples run as written (from the repository root), and the docs it
points to exist: documentation that works."""
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def python_blocks(section: str) -> list:
    start = README.index(f"## {section}")
    end = README.find("\n## ", start + 1)
    return re.findall(r"```python\n(.*?)```", README[start:end if end > 0 else None], re.S)


def test_python_api_examples_run(monkeypatch, capsys):
    blocks = python_blocks("Python API")
    assert blocks
    monkeypatch.chdir(ROOT)
    for code in blocks:
        exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "True ok converged" in out and " pN" in out


@pytest.mark.parametrize("path", sorted(set(re.findall(r"\b((?:docs|configs|scripts|tests|casmem)/[\w/.-]+\.(?:md|yaml|py))", README))))
def test_files_named_in_the_readme_exist(path):
    assert (ROOT / path).exists(), path
