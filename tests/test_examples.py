"""The examples run as documented (docs/api.md)."""

from __future__ import annotations

import subprocess
import sys

from .conftest import REPO


def test_the_api_tour_runs_and_writes_its_plot(tmp_path):
    run = subprocess.run([sys.executable, "examples/api_tour.py", "--out", str(tmp_path)],
                         cwd=REPO, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "plant poles" in run.stdout and "controller ankle-assist tau from theta" in run.stdout
    assert list(tmp_path.glob("*.png"))
