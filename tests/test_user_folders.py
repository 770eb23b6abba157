"""A user who follows the README commits generated/<design>/<robot>/ beside the shipped
folders: the suite and the report's checks cover the shipped parameter files only, so the
robot's folder changes neither what is collected nor what `balance check` says."""

import os
import shutil
import subprocess
import sys

import pytest

from derive.designs import DESIGNS

from .conftest import REPO

PARTS = ("balance", "derive", "codegen", "sim", "generated", "params", "tests", "bench",
         "examples", "board", "docs")


def _run(copy, *command: str) -> subprocess.CompletedProcess:  # noqa: ANN001
    env = {**os.environ, "PYTHONPATH": str(copy), "PYTHONHASHSEED": "0"}
    return subprocess.run([sys.executable, *command], capture_output=True, text=True, cwd=copy,
                          env=env)


def _collected(copy) -> list[str]:  # noqa: ANN001
    done = _run(copy, "-m", "pytest", "--collect-only", "-q", "-o", "addopts=", "-p", "no:xdist",
                "-p", "no:cacheprovider")
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr
    return [line for line in done.stdout.splitlines() if "::" in line]


@pytest.mark.slow
def test_a_users_own_robot_folder_changes_no_test_and_no_check(tmp_path):
    copy = tmp_path / "repo"
    for part in PARTS:
        shutil.copytree(REPO / part, copy / part, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copyfile(REPO / "pyproject.toml", copy / "pyproject.toml")
    before = _collected(copy)
    (copy / "robots").mkdir()
    shutil.copyfile(copy / "params" / "scenario1.toml", copy / "robots" / "mybot.toml")
    made = _run(copy, "-m", "balance", "generate", "--params", "robots/mybot.toml")
    assert made.returncode == 0, made.stderr
    assert (copy / "generated" / "ankle-assist" / "mybot" / "c" / "balance.c").is_file()
    assert _collected(copy) == before and len(before) > 500
    checked = _run(copy, "-m", "balance", "check")
    assert checked.returncode == 0, checked.stdout[-2000:] + checked.stderr
    # the suite's MISRA folders and the report's deviation record
    folders = _run(copy, "-c", "from codegen.paths import shipped_folders; "
                   "print(len(shipped_folders()))")
    assert folders.stdout.strip() == str(len(DESIGNS) * 4), folders.stderr
