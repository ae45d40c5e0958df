"""README.md's examples run as written: every ```python block, in order, in one fresh namespace (a reader's
session: a later block uses the names an earlier one made), in a temporary working directory. A block
whose first line is ``# not run by tests: <reason>`` is left out (it needs what a test cannot make in
seconds). Shell blocks are not run. The README keeps its two set-up commands and shows only the public
surface (``cssdf.X``)."""

import re
import traceback
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
SKIP = "# not run by tests:"


def python_blocks(text: str) -> list[tuple[int, str]]:
    """``(line of the block's first code line, code)`` for every ```python fence, in order."""
    out, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        if lines[i].strip() == "```python":
            start, body = i + 2, []
            i += 1
            while i < len(lines) and lines[i].strip() != "```":
                body.append(lines[i])
                i += 1
            assert i < len(lines), f"README.md line {start - 1}: a ```python block without its closing fence"
            out.append((start, "\n".join(body) + "\n"))
        i += 1
    return out


def test_python_blocks_are_found():
    blocks = python_blocks(README.read_text())
    assert len(blocks) == 5 and all(code.strip() for _, code in blocks)
    assert python_blocks("a\n```python\nx = 1\n```\n```bash\nls\n```\n```python\ny = x\n```\n") == [
        (3, "x = 1\n"),
        (9, "y = x\n"),
    ]


def test_readme_shows_the_set_up_and_the_public_surface_only():
    text = README.read_text()
    assert "make demo" in text and "make test" in text
    for line, code in python_blocks(text):
        private = re.findall(r"(?:from|import)\s+cssdf\.\w+", code)
        assert not private, f"README.md line {line}: imports {private}; the examples use cssdf.X only"


def test_readme_python_blocks_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": "__readme__"}
    ran = 0
    for line, code in python_blocks(README.read_text()):
        if code.lstrip().startswith(SKIP):
            continue
        try:
            # padded so that a traceback's line numbers are README.md's own
            exec(compile("\n" * (line - 1) + code, str(README), "exec"), namespace)
        except Exception:
            pytest.fail(f"README.md block at line {line} failed:\n{traceback.format_exc()}", pytrace=False)
        ran += 1
    assert ran == 4  # the fifth needs a field built by `cssdf build` (its marker says so)
