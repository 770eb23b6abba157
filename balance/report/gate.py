"""Sections on the pre-flash gate, injected faults and the refusals."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from balance.report.format import (
    DEFAULT,
    PAPER_LOOP_DERIVED,
    PUBLISHED,
    REPORT_DIR,
    _fmt,
    _folder,
    _report_board,
    _run_cli,
    _table,
)
from codegen.paths import REPO, shipped_params


def gate_text(progress: Callable[[str], None]) -> str:
    """`balance flash --dry-run` for the default and the published design, scenario 1, and the
    default on the wCK-1413 preset."""
    board = str(_report_board().relative_to(REPO))
    parts = []
    for design in (DEFAULT, PUBLISHED):
        progress(f"report: the pre-flash gate, {design}")
        argv = ("flash", "--params", "params/scenario1.toml", "--design", design, "--board", board,
                "--dry-run")
        code, out, err = _run_cli(*argv)
        parts.append(f"$ balance {' '.join(argv)}\n{out}{err}(exit {code})\n")
    parts.append(_wck_gate(progress, board))
    return "```\n" + "\n".join(parts) + "```\n"


def _wck_gate(progress: Callable[[str], None], board: str) -> str:
    """The gate for the default design on scenario 1 with the wCK-1413 preset, generated for
    it (balance/flash.py Gate, its generated/ in a scratch folder)."""
    from balance.flash import Gate, GateRefused, run
    from balance.records import WCK_PRESET, wck_text
    from codegen.generate import generate_params
    from derive.params import load

    progress(f"report: the pre-flash gate, {DEFAULT}, wCK-1413")
    path = REPO / REPORT_DIR / "scenario1-wck.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    preset = Path(os.path.relpath(REPO / WCK_PRESET, path.parent)).as_posix()  # the same bytes
    path.write_text(wck_text(preset))
    lines: list[str] = []
    with tempfile.TemporaryDirectory(prefix="balance-report-wck-") as tmp:
        generate_params([load(path)], Path(tmp), (DEFAULT,))
        gate = Gate(path.relative_to(REPO), DEFAULT, "cortex-m4f", REPO / board, say=lines.append,
                    root=Path(tmp))
        try:
            run(gate, dry_run=True)
            code = 0
        except GateRefused as refused:
            lines.append(f"balance flash: {refused}")
            code = 2
    argv = ("flash", "--params", str(path.relative_to(REPO)), "--design", DEFAULT, "--board", board,
            "--dry-run")
    shown = "\n".join(line.replace(str(REPO) + "/", "") for line in lines)
    return (f"$ balance generate --params {path.relative_to(REPO)} --design {DEFAULT}   "
            f"# {WCK_PRESET}: the wCK-1413 position servo\n$ balance {' '.join(argv)}\n"
            f"{shown}\n(exit {code})\n")


def fault_table(progress: Callable[[str], None]) -> str:
    """`balance hil --fault KIND@2 --duration 4`, ankle-assist, scenario 1, one run per fault."""
    from derive.params import load
    from sim.board.hil import FAULTS, WIRE_FAULTS, Fault, hil
    from sim.board.hil_faults import TWIN_FAULTS
    from sim.loop.simulate import Setup

    rows = []
    for kind in (k for k in FAULTS if k not in WIRE_FAULTS and k not in TWIN_FAULTS):  # uart, twin
        progress(f"report: HIL fault {kind}")
        setup = Setup(params=load(shipped_params()[0]), generated=_folder(DEFAULT, "scenario1"),
                      duration=4.0)
        with tempfile.TemporaryDirectory(prefix="balance-report-fault-") as tmp:
            r = hil(setup, Path(tmp), faults=(Fault(kind, 2.0),))
        f = r["faults"][0]
        outcome = ("recovered, stands" if f["recovered"] else
                   f"cut off at {_fmt(f['t_cut_off'])} s" if f["cut_off"] else "?")
        if r["fell"]:
            outcome += f"; the robot falls at {_fmt(r['t_fall'])} s ({r['fall_reason']})"
        rows.append([kind, f["what"], ", ".join(f["status_bits"]) or "-", f["samples_to_safe"],
                     outcome, r["nan_commands"], r["nonzero_commands_after_cut_off"]])
    return _table(["fault at 2 s", "what", "status bits from then on",
                   "samples to zero commands", "outcome", "NaN commands",
                   "non-zero commands after the cut-off"], rows)


def refusals_table(progress: Callable[[str], None]) -> str:
    """What the toolchain refuses, and the one line it prints (each command run here)."""
    progress("report: refusals")
    scratch = REPO / REPORT_DIR
    scratch.mkdir(parents=True, exist_ok=True)
    text = (REPO / "params" / "scenario1.toml").read_text()
    (scratch / "mybot.toml").write_text(text)
    (scratch / "scenario1.toml").write_text(text.replace("m = 4.1 ", "m = 3.0 "))
    (scratch / "nearly.toml").write_text(text.replace("h = 0.0 ", "h = 0.01496 "))
    stub = scratch / "stub_board.c"
    from codegen.firmware import BOARD_START

    stub.write_bytes(BOARD_START.read_bytes())
    r = str(REPORT_DIR)
    cases = [
        ("a controller never generated", ("simulate", "--params", f"{r}/mybot.toml")),
        ("a file named like a shipped one", ("firmware", "--params", f"{r}/scenario1.toml")),
        ("a near-singular design", ("design", "--params", f"{r}/nearly.toml", "--design",
                                    PAPER_LOOP_DERIVED)),
        ("the unedited board file", ("flash", "--params", "params/scenario1.toml", "--board",
                                     f"{r}/stub_board.c", "--dry-run")),
        ("a board file that does not exist", ("flash", "--params", "params/scenario1.toml",
                                              "--board", f"{r}/typo.c", "--dry-run")),
        ("an unwritable output folder", ("simulate", "--params", "params/scenario1.toml",
                                         "--plot", "/proc/nope")),
        ("a bad fault", ("hil", "--params", "params/scenario1.toml", "--fault", "smoke@1")),
    ]
    rows = []
    for what, argv in cases:
        code, _, err = _run_cli(*argv)
        rows.append([what, f"`balance {' '.join(argv)}`", code, err.strip().splitlines()[-1]])
    return _table(["refused", "command", "exit", "the line it prints"], rows)
