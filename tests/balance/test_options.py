"""Bad options get one line and exit 2 before anything runs."""

import pytest

from ..conftest import PARAMS
from .test_cli import _balance, _one_line

SIM = ("simulate", "--params", str(PARAMS[0]), "--design", "ankle-assist")
BAD = [
    ((*SIM, "--duration", "-5"), "--duration"),
    ((*SIM, "--duration", "inf"), "--duration"),
    ((*SIM, "--theta0", "nan"), "--theta0"),
    ((*SIM, "--theta0", "45"), "fall angle"),
    ((*SIM, "--noise-theta", "-0.1"), "--noise-theta"),
    ((*SIM, "--noise-y", "-1e-3"), "--noise-y"),
    ((*SIM, "--robot", "m=-1"), "robot.m"),
    ((*SIM, "--robot", "b=nan"), "robot.b"),
    ((*SIM, "--robot", "mass=3"), "KEY=VALUE"),
    (("sweep", "--params", str(PARAMS[0]), "--runs", "0"), "--runs"),
    (("sweep", "--params", str(PARAMS[0]), "--runs", "100000000"), "--runs"),
    (("sweep", "--params", str(PARAMS[0]), "--report", "--runs", "5000"), "at most"),
    (("recoverable", "--params", str(PARAMS[0]), "--largest", "0"), "--largest"),
    (("noise-study", "--duration", "0"), "--duration"),
    (("simulate", "--params", str(PARAMS[0]), "--design", "paper", "--loop", "cascade",
      "--noise-theta", "0.1"), "noise-free"),
    ((*SIM, "--plot", "/proc/nope"), "--plot /proc/nope: cannot write"),
    ((*SIM, "--plot", "/dev/null"), "--plot /dev/null: cannot write"),
    (("firmware", "--params", str(PARAMS[0]), "--out", "/proc/nope"), "--out /proc/nope: cannot write"),
    (("figures", "--out", "/proc/nope"), "--out /proc/nope: cannot write"),
    (("animate", "--params", str(PARAMS[0]), "--duration", "0.1", "--out", "/proc/nope/a.gif"),
     "--out /proc/nope/a.gif: cannot write"),
    (("report", "--out", "/proc/nope"), "--out /proc/nope: cannot write"),
    (("generate", "--params", str(PARAMS[0]), "--out", "/proc/nope"), "/proc/nope: cannot write"),
]


@pytest.mark.parametrize("args, words", BAD, ids=[" ".join(b[0][-2:]) for b in BAD])
def test_bad_option_is_one_line_exit_2(args, words):
    assert words in _one_line(_balance(*args), 2)


def test_unwritable_output_folder_is_one_line_exit_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    line = _one_line(_balance("generate", "--params", str(PARAMS[0]), "--out", str(blocker / "out")), 2)
    assert "cannot write" in line


@pytest.mark.slow
def test_animate_writes_a_gif_and_refuses_another_suffix(tmp_path):
    from PIL import Image

    gif = tmp_path / "run.gif"
    run = _balance("animate", "--params", str(PARAMS[0]), "--design", "paper", "--duration", "1",
                   "--out", str(gif))
    assert run.returncode == 0, run.stderr
    with Image.open(gif) as im:
        assert im.n_frames > 5
    assert "GIF" in _one_line(_balance("animate", "--params", str(PARAMS[0]), "--out",
                                       str(tmp_path / "run.png")), 2)


def test_progress_goes_to_a_terminal_stderr_only():
    import json
    import os
    import pty
    import subprocess
    import sys

    from ..conftest import REPO

    args = [sys.executable, "-m", "balance", "sweep", "--params", str(PARAMS[0]), "--design",
            "ankle-assist", "--runs", "3", "--duration", "0.5", "--json"]
    primary, secondary = pty.openpty()
    run = subprocess.run(args, stdout=subprocess.PIPE, stderr=secondary, cwd=REPO, text=True)
    os.close(secondary)
    shown = os.read(primary, 4096).decode()
    os.close(primary)
    assert run.returncode == 0 and "sweep: runs 1-3 of 3" in shown
    assert json.loads(run.stdout)["runs"] == 3  # the JSON carries no progress
    quiet = subprocess.run(args, capture_output=True, text=True, cwd=REPO)
    assert quiet.returncode == 0 and quiet.stderr == ""
