"""Subcommands of `balance` that talk to a board over its serial link: telemetry, and
plot-log for the logs it writes."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from balance.codegen_commands import add_design, checked_out_dir
from derive.contract import LINK_BAUD
from derive.errors import UsageError


def cmd_telemetry(args: argparse.Namespace) -> int:
    from derive.contract import LINK_FRAMES
    from sim.telemetry import COLUMNS, listen, write

    if not (math.isfinite(args.duration) and args.duration > 0):
        raise UsageError(f"--duration {args.duration}: must be a positive time in s")
    got = listen(args.port, args.duration, args.baud, 1.0 / args.control_hz)
    out = {k: v for k, v in got.items() if k != "records"}
    if args.out is not None:
        write(args.out, got["records"])
        out["out"] = str(args.out)
    out["frame_bytes"] = {name: sum(_size(t) for _, t in fields) + 5
                          for name, _, _, _, fields in LINK_FRAMES}
    out["columns"] = list(COLUMNS)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        hello = out["hello"]
        print(f"build ID {hello['build_id'] if hello else '? (no hello)'}; "
              f"{out['frames']} telemetry frames, {out['frames_bad']} bad")
        if hello:
            print(f"schema {hello['schema']} ({'matches' if hello['schema_matches'] else 'DIFFERS from'}"
                  f" this checkout), core clock {hello['core_clock_hz']} Hz, board status "
                  f"{', '.join(hello['board_status']) or 'none'}")
    return 0


def _size(kind: str) -> int:
    from derive.contract import link_type_size

    return link_type_size(kind)


def cmd_plot_log(args: argparse.Namespace) -> int:
    from codegen.outputs import generated_folder
    from derive.params import load
    from sim.figures import plot_log
    from sim.log import read_log
    from sim.simulate import Setup
    from sim.telemetry import COLUMNS

    checked_out_dir(args.out, "--out")
    log = read_log(args.log, extra=COLUMNS)
    setup = Setup(params=load(args.params), generated=generated_folder(args.params, args.design))
    print(plot_log(log, setup, args.out, args.log.stem, args.design))
    return 0


def register(sub: argparse._SubParsersAction, add) -> None:  # noqa: ANN001
    p = add(sub, "telemetry", cmd_telemetry,
            "read a board's telemetry: its hello (build ID, schema, clock) and one CSV row a tick")
    p.add_argument("--port", required=True,
                   help="a serial device (/dev/ttyUSB0), a pty, or a pyserial URL such as "
                        "socket://localhost:4444 (QEMU's -serial tcp::4444,server=on,wait=off)")
    p.add_argument("--out", type=Path, help="the CSV to write (the columns of `balance "
                   "simulate --log` first, then the telemetry frame's others)")
    p.add_argument("--duration", type=float, default=5.0, help="s to listen (default 5)")
    p.add_argument("--baud", type=int, default=LINK_BAUD, help=f"bit/s (default {LINK_BAUD})")
    p.add_argument("--control-hz", type=float, default=100.0,
                   help="the board's tick rate, for the t column (default 100)")
    p.add_argument("--json", action="store_true")

    p = add(sub, "plot-log", cmd_plot_log,
            "plot a log (balance simulate --log, balance telemetry, balance hil --log) with the "
            "simulator's panels")
    p.add_argument("log", type=Path, help="the CSV log")
    p.add_argument("--params", type=Path, required=True, help="the robot's parameter file "
                   "(rail ends, force and torque bounds)")
    add_design(p)
    p.add_argument("--out", type=Path, required=True, help="folder for the PNG")
