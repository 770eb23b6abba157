"""The register-level twin (sim/board/twin): the filled-in STM32F405 board balancing the
robot through its registers, the wrong board files the gate refuses, the faults at the
register level, and how much of the board file the twin's runs executed."""

from __future__ import annotations

import hashlib
import json
import tempfile
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from balance.report.format import DEFAULT, _fmt, _table
from codegen.paths import REPO, shipped_params

FAULT_AT_S = 1.0
RUN_S = 2.0


def _folder() -> Path:
    return REPO / "generated" / DEFAULT / "scenario1"


def twin_tables(progress: Callable[[str], None]) -> dict[str, str]:
    from balance.flash import Gate, GateRefused
    from codegen.firmware import build
    from derive.params import load
    from sim.board.hil import hil
    from sim.board.hil_faults import TWIN_FAULTS, Fault
    from sim.board.hil_uart import BOARD_BIT
    from sim.board.twin.boards import WRONG_BOARDS, write_board
    from sim.board.twin.coverage import DRIVERS, coverage
    from sim.loop.simulate import Setup

    params = shipped_params()[0]
    setup = Setup(params=load(params), generated=_folder(), duration=10.0, theta0_deg=2.0)
    with tempfile.TemporaryDirectory(prefix="balance-report-twin-") as tmp:
        scratch = Path(tmp)
        board = write_board(scratch / "board")
        links: list = []
        progress("report: twin, the filled-in board 10 s")
        run = hil(setup, scratch / "run", board=board, io="twin", keep=links)
        telemetry = links[0].telemetry
        fault_rows = []
        for kind, what in TWIN_FAULTS.items():
            progress(f"report: twin fault {kind}")
            at = 0.0 if kind == "who-am-i" else FAULT_AT_S
            r = hil(replace(setup, duration=RUN_S), scratch / kind, board=board, io="twin",
                    faults=(Fault(kind, at),), keep=links)
            f = r["faults"][0]
            resets = [x["why"] for x in r["twin"]["resets"][1:]]
            fault_rows.append([kind, what, _fmt(at), ", ".join(f["status_bits"]) or "-",
                               ", ".join(r["board_status_final"]) or "-",
                               f["samples_to_safe"], ", ".join(resets) or "-",
                               f"falls at {_fmt(r['t_fall'])} s" if r["fell"] else "stands"])
        image = build(_folder(), scratch / "image", "flight", board=board)
        progress("report: twin, a board without its crystal")
        crystal = _without_crystal(image, setup)
        cover = coverage(image, board, [link.machine.core for link in [*links, crystal]])
        wrong_rows = []
        for name, (what, _) in WRONG_BOARDS.items():
            progress(f"report: twin, wrong board {name}")
            gate = Gate(params, DEFAULT, "cortex-m4f", write_board(scratch / name, name),
                        say=lambda _: None)
            gate.fresh()
            try:
                gate.board_file()
                gate.hil()
                refused = "not refused"
            except GateRefused as e:
                refused = str(e).replace(str(scratch) + "/", "")
            wrong_rows.append([name, what, refused])
    t = run["twin"]
    digest = hashlib.sha256(json.dumps(telemetry, sort_keys=True, default=str).encode())
    loop = _table(["quantity", "value"], [
        ["stands 10 s from 2 degrees", "no" if run["fell"] else "yes"],
        ["ticks run (arming included)", t["periods"]],
        ["core clock the part ends up with", f"{t['core_clock_hz'] / 1e6:g} MHz"],
        ["board commands equal to the host C's on the inputs it read",
         f"{t['commands_vs_host_c']['compared_ticks'] - t['commands_vs_host_c']['differing_ticks']} of "
         f"{t['commands_vs_host_c']['compared_ticks']} ticks"],
        ["largest cart force from the pins minus the command", f"{_fmt(t['max_abs_force_vs_command_n'])} N"],
        ["overruns", run["overruns"]],
        ["reads the IMU, the encoder; drives the motor",
         ", ".join("yes" if t["touched"][k] else "no" for k in ("imu", "encoder", "motor"))],
        ["largest theta difference from the host's run", f"{_fmt(run['max_abs_diff_vs_sim'])} rad"],
        ["sha256 of the run's telemetry (lockstep: the same at any load)", digest.hexdigest()[:16]],
        ["without its crystal: the clock, and the board status of its hello",
         f"{crystal.hello['core_clock_hz'] / 1e6:g} MHz (the PLL from the HSI), "
         + ", ".join(n for n, b in BOARD_BIT.items() if crystal.hello["board_status"] & b)],
        ["the board file's driver lines executed (these runs, the fault runs, the one without "
         "a crystal)",
         f"{cover['driver_executed']} of {cover['driver_lines']} ({cover['driver_share']:.1%})"],
        ["all its lines executed", f"{cover['executed']} of {cover['lines']} ({cover['share']:.1%})"],
    ])
    cover_rows = [[name, "driver" if name in DRIVERS else "HIL link", r["lines"], r["executed"],
                   f"{r['executed'] / r['lines']:.0%}"] for name, r in cover["functions"].items()]
    return {"twin": loop,
            "twin-boards": _table(["board file", "what is wrong", "balance flash --dry-run"], wrong_rows),
            "twin-faults": _table(["fault", "what", "at (s)", "status bits from then on",
                                   "board status at the end", "samples to zero commands", "resets",
                                   "robot"], fault_rows),
            "twin-coverage": _table(["board file function", "part", "lines with code", "executed",
                                     "share"], cover_rows)}


def _without_crystal(image, setup):  # noqa: ANN001, ANN202
    """The image booted on a board whose HSE never starts, then held still a few ticks."""
    from sim.board.twin.link import TwinLink
    from sim.board.twin.machine import Wiring
    from sim.loop.simulate import simulate

    link = TwinLink(image, setup.params.Ts, wiring=Wiring(hse_hz=0), probe=True)
    simulate(replace(setup, duration=0.05, runs=1, external=link))
    return link
