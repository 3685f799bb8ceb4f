"""The runnable examples of the docs, run as a user would paste them."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"


def python_block_after(page: Path, heading: str) -> str:
    """The first ```python block after ``heading`` in ``page``."""
    text = page.read_text(encoding="utf-8")
    start = text.index(heading)
    match = re.search(r"```python\n(.*?)```", text[start:], re.S)
    assert match, f"no python block after {heading!r} in {page}"
    return match.group(1)


def test_the_python_api_example_of_your_controller_runs(tmp_path):
    code = python_block_after(DOCS / "your-controller.md", "## From Python")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    status, j, shape = out.stdout.splitlines()[0].split(" ", 2)
    assert status == "completed" and float(j) > 0 and shape == "(1501,)"
    ratio = float(out.stdout.splitlines()[1].split(":")[1])
    assert 0.2 < ratio < 20.0                       # a sane controller, in the LQR's league
    assert sorted(p.name for p in tmp_path.iterdir()) == []      # odrc.simulate wrote nothing


def test_the_ten_line_controller_of_your_controller_runs_from_the_command_line(tmp_path):
    code = python_block_after(DOCS / "your-controller.md", "## A ten-line controller")
    (tmp_path / "steer.py").write_text(code)
    out = subprocess.run([sys.executable, "-m", "odrc", "run", "--scenario", "moderate", "--controller",
                          "steer:Proportional", "--duration", "5", "--out", "run", "--no-plots"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "run moderate / steer:Proportional: completed" in out.stdout
