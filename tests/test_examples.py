"""The examples run as documented (docs/api.md)."""

from __future__ import annotations

import subprocess
import sys

from derive.designs import DEFAULT_DESIGN

from .conftest import REPO


def test_the_api_tour_runs_and_writes_its_plot(tmp_path):
    run = subprocess.run([sys.executable, "examples/api_tour.py", "--out", str(tmp_path)],
                         cwd=REPO, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "plant poles" in run.stdout
    assert f"{DEFAULT_DESIGN} controller: 4 measurements to 2 commands" in run.stdout
    assert list(tmp_path.glob("*.png"))


def _python_blocks(text: str) -> list[str]:
    blocks, inside = [], None
    for line in text.splitlines():
        if inside is None and line.strip() == "```python":
            inside = []
        elif inside is not None and line.strip() == "```":
            blocks.append("\n".join(inside))
            inside = None
        elif inside is not None:
            inside.append(line)
    return blocks


def test_every_python_block_of_the_api_page_runs():
    blocks = _python_blocks((REPO / "docs" / "api.md").read_text())
    assert len(blocks) >= 2
    for block in blocks:
        run = subprocess.run([sys.executable, "-c", block], cwd=REPO, capture_output=True, text=True)
        assert run.returncode == 0, (block, run.stderr[-1500:])
