"""Sections on the board: HIL, the UART, the flight image, the link and the live parameters."""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

from balance.report.format import DEFAULT, ONE_PER_LOOP, PUBLISHED, _fmt, _folder, _table
from codegen.outputs import record_of
from codegen.paths import shipped_params


def hil_table(progress: Callable[[str], None]) -> str:
    """`balance hil` for paper and ankle-assist on every scenario, default target."""
    from derive.params import load
    from sim.board.hil import hil
    from sim.loop.simulate import Setup

    rows = []
    for path in shipped_params():
        for design in (PUBLISHED, DEFAULT):
            progress(f"report: HIL, {path.stem}, {design}")
            setup = Setup(params=load(path), generated=_folder(design, path.stem))
            with tempfile.TemporaryDirectory(prefix="balance-report-hil-") as tmp:
                r = hil(setup, Path(tmp))
                u = hil(setup, Path(tmp) / "uart", io="uart")
            same = "yes" if (u["fell"], u["t_fall"]) == (r["fell"], r["t_fall"]) else "NO"
            rows.append([path.stem, design, "falls" if r["fell"] else "stands", r["t_fall"],
                         r["sim_t_fall"], r["theta_final"], r["settling_time"], r["steps"],
                         r["max_abs_diff_vs_sim"], r["instructions_per_step"], same,
                         u["max_abs_diff_vs_sim"], sum(u["link_counters"].values())])
    return _table(["scenario", "design", "10 s from 2 degrees", "t_fall (s)",
                   "t_fall in balance simulate (s)", "theta at the end (rad)", "settling (s)",
                   "steps", "max abs theta diff vs simulate (rad)", "M4F instructions/step",
                   "same outcome over the UART", "max abs theta diff over the UART (rad)",
                   "link and servo faults counted over the UART"], rows)


def link_table() -> str:
    """The link's frames (derive/contract.py LINK_FRAMES) as balance_link.h lays them out."""
    from codegen.generate import link_context

    ctx = link_context()
    rows = [[f["name"], f"0x{f['code']:02x}", f"{f['sender']} -> {f['receiver']}", f["size"],
             f["size"] + ctx["overhead"], f["size"] + ctx["overhead"] + 2,
             ", ".join(f"{x['name']} {x['kind']}{x['array']}" for x in f["fields"])]
            for f in ctx["frames"]]
    return _table(["frame", "kind", "direction", "payload bytes", "frame bytes (kind, seq, CRC)",
                   "on the wire, at most (COBS, 0x00)", "payload fields, in order"], rows)


def uart_table(progress: Callable[[str], None]) -> str:
    """`balance hil --io uart` with one wire fault or live parameter write each, the default
    design, scenario 1, 3 s: what the board counted and did."""
    from derive.params import load
    from sim.board.hil import WIRE_FAULTS, Fault, hil
    from sim.board.hil_uart import ParamWrite
    from sim.loop.simulate import Setup

    setup = Setup(params=load(shipped_params()[0]), generated=_folder(DEFAULT, "scenario1"),
                  duration=3.0)
    cases = [(f"{kind}@1", {"faults": (Fault(kind, 1.0),)}) for kind in WIRE_FAULTS]
    live = record_of(setup.generated).tunables[-1]  # the design's last live parameter
    name, inside, outside = live["name"], float(f"{0.9 * live['default']:.4g}"), 3 * live["hi"]
    cases += [(f"--set {name}={_fmt(inside)}@1", {"param_writes": (ParamWrite(1.0, name, inside),)}),
              (f"--set {name}={_fmt(outside)}@1 (outside its bounds)",
               {"param_writes": (ParamWrite(1.0, name, outside),)}),
              (f"--set {name}={_fmt(inside)}@1 with a wrong table CRC",
               {"param_writes": (ParamWrite(1.0, name, inside, bad_crc=True),)})]
    rows = []
    for label, extra in cases:
        progress(f"report: HIL over the UART, {label}")
        with tempfile.TemporaryDirectory(prefix="balance-report-uart-") as tmp:
            r = hil(setup, Path(tmp), io="uart", **extra)
        counted = ", ".join(f"{k} {v}" for k, v in r["link_counters"].items()
                            if v and k != "overruns") or "-"
        what = ", ".join(r["faults"][0]["status_bits"]) if r["faults"] else "-"
        what = what or "-"
        write = r["param_writes"][0] if r["param_writes"] else None
        board = (f"{write['result']}" + (f", swapped in at sample {write['swap_sample']}"
                                         if write["swap_sample"] is not None else "")) if write else what
        rows.append([label, counted, r["link_counters"]["overruns"], board,
                     "falls" if r["fell"] else "stands", r["compared_samples"],
                     r["max_abs_diff_vs_sim"]])
    return _table(["at 1 s", "the board counted", "overruns", "status bits from then on, or the "
                   "write's fate", "3 s run", "samples compared with the host C",
                   "max abs theta diff (rad)"], rows)


def board_table(progress: Callable[[str], None]) -> str:
    """The flight image with the STM32F405 board file, beside the generic starting point, and
    what it says about itself under QEMU (balance hil --io uart's handshake)."""
    from codegen.firmware import BOARD_GENERIC, BOARD_START, build
    from derive.params import load
    from sim.board.hil import hil
    from sim.loop.simulate import Setup

    rows = []
    for design in (DEFAULT, PUBLISHED):
        for label, board in (("STM32F405 board support", BOARD_START), ("generic start", BOARD_GENERIC)):
            progress(f"report: the flight image, {design}, {label}")
            with tempfile.TemporaryDirectory(prefix="balance-report-board-") as tmp:
                image = build(_folder(design, "scenario1"), Path(tmp), "flight", "cortex-m4f", board)
            rows.append([design, label, image.text + image.data, image.data + image.bss,
                         image.text, image.data, image.bss])
    setup = Setup(params=load(shipped_params()[0]), generated=_folder(DEFAULT, "scenario1"),
                  duration=0.1)
    with tempfile.TemporaryDirectory(prefix="balance-report-board-") as tmp:
        hello = hil(setup, Path(tmp), io="uart")["hello"]
    # SERVO_SILENT depends on how long the board ran before the host's HIL request: left out
    shown = [name for name in hello["board_status"] if name != "SERVO_SILENT"]
    return _table(["design", "board file", "flash (bytes)", "RAM (bytes)", "text", "data", "bss"],
                  rows) + (f"\nUnder QEMU's netduinoplus2 the board's hello reports core clock "
                           f"{hello['core_clock_hz']} Hz and board status "
                           f"{', '.join(shown)}: QEMU 7.2 leaves RCC unimplemented "
                           "(it reads 0), so HSERDY and PLLRDY never rise; the bounded waits give "
                           "up and the board runs on the HSI, and says so.\n")


def params_table() -> str:
    rows = []
    for design in ONE_PER_LOOP:
        for t in record_of(_folder(design, "scenario1")).tunables:
            rows.append([design, t["index"], t["name"], t["unit"], t["default"], t["lo"], t["hi"],
                         t["what"]])
    return _table(["design", "index", "name", "unit", "default", "lo", "hi", "what"], rows, 4)
