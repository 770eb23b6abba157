"""The one place errors become exit codes: 2 for bad input, 3 for a missing toolchain, one
line each, never a traceback."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from ..conftest import PARAMS, REPO


def _balance(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "balance", *args], capture_output=True, text=True,
                          cwd=REPO, env=env)


def _one_line(run: subprocess.CompletedProcess, code: int) -> str:
    assert run.returncode == code, run.stderr
    assert "Traceback" not in run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


@pytest.mark.parametrize("command, package", [
    (("firmware", "--params", str(PARAMS[0]), "--design", "paper"), "gcc-arm-none-eabi"),
    (("pil", "--params", str(PARAMS[0]), "--design", "paper"), "gcc-arm-none-eabi"),
])
def test_missing_toolchain_is_exit_3_naming_the_package(command, package, tmp_path):
    env = {**os.environ, "PATH": "/nonexistent"}
    out = ("--board", str(tmp_path / "hal_board.c")) if command[0] == "firmware" else ()
    assert package in _one_line(_balance(*command, *out, env=env), 3)
    assert not (tmp_path / "hal_board.c").exists()  # nothing written before the toolchain check


@pytest.mark.toolchain
def test_only_init_board_writes_a_board_file(tmp_path):
    board = tmp_path / "board" / "hal_board.c"
    build = ("firmware", "--params", str(PARAMS[0]), "--board", str(board), "--out", str(tmp_path / "b"))
    assert "--init-board" in _one_line(_balance(*build), 2) and not board.exists()
    written = _balance("firmware", "--init-board", str(board))
    assert written.returncode == 0 and "starting point" in written.stdout and board.exists()
    assert "exists" in _one_line(_balance("firmware", "--init-board", str(board)), 2)
    stub = _balance(*build)
    assert stub.returncode == 0 and "unedited starting point" in stub.stderr
    board.write_text(board.read_text().replace("FILL IN", "done") + "/* my board */\n")
    mine = _balance(*build)
    assert mine.returncode == 0 and mine.stderr == ""
    assert board.read_text().endswith("/* my board */\n")


def test_the_readmes_board_path_is_free_on_a_fresh_clone_and_every_command_defaults_to_it():
    """README step 5 writes board/hal_board.c: the checkout commits none there, so the
    command works on a fresh clone; flash, param, firmware and hil then all default to it
    (codegen/firmware.py default_board; issue 35 section 4)."""
    import subprocess

    from balance.cli import build_parser as parser
    from codegen.firmware import BOARD_START, default_board
    from codegen.paths import BOARD_FILE

    tracked = subprocess.run(["git", "ls-files", "board/"], capture_output=True, text=True,
                             cwd=REPO, check=True).stdout.split()
    assert "board/hal_board.c" not in tracked
    if not BOARD_FILE.exists():
        assert default_board("cortex-m4f") == BOARD_START
    flash = parser().parse_args(["flash", "--params", str(PARAMS[0])])
    assert flash.board == BOARD_FILE
    for argv in (["param", "get", "k1_a", "--port", "x", "--params", str(PARAMS[0])],
                 ["firmware", "--params", str(PARAMS[0])], ["hil", "--params", str(PARAMS[0])]):
        assert parser().parse_args(argv).board is None  # resolved by default_board: BOARD_FILE first


@pytest.mark.toolchain
def test_a_board_file_that_compiles_but_does_not_link_is_exit_2_with_the_linkers_error(tmp_path):
    from codegen.firmware import BOARD_START

    board = tmp_path / "hal_board.c"
    text = BOARD_START.read_text()
    assert text.count("void hal_watchdog_kick(void)\n{") == 1
    board.write_text(text.replace("void hal_watchdog_kick(void)\n{", "void hal_watchdog_kicks(void)\n{")
                     .replace("FILL IN", "done"))
    line = _one_line(_balance("firmware", "--params", str(PARAMS[0]), "--board", str(board),
                              "--out", str(tmp_path / "b")), 2)
    assert "the image does not link" in line and "undefined reference to `hal_watchdog_kick'" in line


def test_missing_host_compiler_stops_generation(tmp_path):
    env = {**os.environ, "PATH": "/nonexistent"}
    line = _one_line(_balance("generate", "--params", str(PARAMS[0]), "--out", str(tmp_path), env=env), 3)
    assert "gcc" in line and not any(tmp_path.iterdir())


def test_bad_parameter_file_is_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(PARAMS[0].read_text().replace("L = 0.42", "L = -0.42"))
    assert "robot.L" in _one_line(_balance("design", "--params", str(bad)), 2)


def test_every_command_defaults_to_the_design_that_stands():
    from balance.cli import build_parser
    from derive.designs import ADAPTIVE, DEFAULT_DESIGN

    parser = build_parser()
    commands = {"design": [], "simulate": [], "sweep": [], "recoverable": [], "margins": [],
                "sil": [], "pil": [], "hil": [], "firmware": [], "figures": ["--out", "x"],
                "animate": ["--out", "x.gif"], "flash": []}
    for command, extra in commands.items():
        needs = [] if command in ("pil", "noise-study", "figures", "firmware") else ["--params", "p"]
        args = parser.parse_args([command, *needs, *extra])
        assert (args.design or DEFAULT_DESIGN) == DEFAULT_DESIGN == "gyro-lqg", command
    # the noise study is of the cart's MRAC, which gyro-lqg does not run
    assert parser.parse_args(["noise-study"]).design == ADAPTIVE[-1] == "ankle-assist"
    makefile = (REPO / "Makefile").read_text()
    assert f"DESIGN ?= {DEFAULT_DESIGN}" in makefile and "$(BALANCE) flash" in makefile


def test_a_host_build_failure_is_one_error_not_a_traceback(tmp_path, monkeypatch):
    from derive.errors import ToolchainMissing, ToolFailure
    from sim.loop import controllers

    c_dir = tmp_path / "broken" / "c"
    c_dir.mkdir(parents=True)
    (c_dir / "balance.h").write_text("/* nothing */\n")
    (c_dir / "balance.c").write_text("int balance_step(void) { return x; }\n")
    with pytest.raises(ToolFailure, match="the host build failed"):
        controllers.build_shared(tmp_path / "broken", out_dir=tmp_path / "out")
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(ToolchainMissing, match="gcc"):
        controllers.build_shared(tmp_path / "broken", out_dir=tmp_path / "out")


def test_sweep_report_prints_a_table_one_line_per_kind():
    from sim.study.sweep import KINDS

    run = _balance("sweep", "--params", str(PARAMS[0]), "--report", "--runs", "2", "--duration", "1")
    assert run.returncode == 0, run.stderr
    lines = run.stdout.strip().splitlines()
    assert len(lines) == 2 + len(KINDS) and max(map(len, lines)) < 100
    assert [line[:18].strip() for line in lines[2:]] == list(KINDS)


def test_every_option_of_every_command_says_what_it_is():
    import argparse

    from balance.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    silent = [f"{name} {a.option_strings[0]}" for name, command in sub.choices.items()
              for a in command._actions if a.option_strings and not a.help]
    assert silent == []


# The check, stopped by itself (SIGSTOP) as it enters its temporary folder's block: the test
# then knows it is inside the block, whatever the load, when SIGTERM arrives.
STOPPED_IN_CHECK = """
import os, runpy, signal, sys, tempfile
entered = tempfile.TemporaryDirectory.__enter__
def enter(self):
    if os.path.basename(self.name).startswith("balance-check-"):
        os.kill(os.getpid(), signal.SIGSTOP)
    return entered(self)
tempfile.TemporaryDirectory.__enter__ = enter
sys.argv = ["balance", *sys.argv[1:]]
runpy.run_module("balance", run_name="__main__")
"""


def _state(pid: int) -> str:
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]


def test_a_terminated_command_leaves_no_temporary_folder(tmp_path):
    """SIGTERM mid-check (balance check works in a temporary folder): exit 143, nothing left."""
    import signal
    import time

    tmp = tmp_path / "tmp"
    tmp.mkdir()
    proc = subprocess.Popen([sys.executable, "-c", STOPPED_IN_CHECK, "check", "--params",
                             str(PARAMS[0]), "--design", "paper"], cwd=REPO,
                            env={**os.environ, "TMPDIR": str(tmp)},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while proc.poll() is None and _state(proc.pid) != "T" and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None and _state(proc.pid) == "T", "balance check never made its folder"
    assert [p.name[:len("balance-check-")] for p in tmp.iterdir()] == ["balance-check-"]
    proc.send_signal(signal.SIGTERM)
    proc.send_signal(signal.SIGCONT)
    assert proc.wait(timeout=60) == 128 + signal.SIGTERM
    assert list(tmp.iterdir()) == []


def test_every_command_s_help_renders():
    """argparse %-formats help text: a stray '%' breaks --help for every command."""
    import argparse

    from balance.cli import build_parser

    parser = build_parser()
    parser.format_help()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sub in subparsers.choices.items():
        assert sub.format_help(), name


@pytest.mark.parametrize("design, first", [("ankle-assist", "STANDS for 1 s from 2 degrees"),
                                           ("paper", "FALLS at 0.72 s of 1 s from 2 degrees: "
                                                     "|theta| beyond 30 degrees")])
def test_simulate_leads_with_its_verdict(design, first):
    run = _balance("simulate", "--params", str(PARAMS[0]), "--design", design, "--duration", "1")
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines()[0].startswith(first)
