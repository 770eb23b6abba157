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
    from sim.board.telemetry import COLUMNS, listen, write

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
    from sim.board.telemetry import COLUMNS
    from sim.ident.log import read_log
    from sim.loop.simulate import Setup
    from sim.study.figures import plot_log

    checked_out_dir(args.out, "--out")
    log = read_log(args.log, extra=COLUMNS)
    setup = Setup.fresh(args.params, args.design)
    print(plot_log(log, setup, args.out, args.log.stem, args.design))
    return 0


def cmd_param(args: argparse.Namespace) -> int:
    """get NAME | set NAME=VALUE on the board's live table, after the host's own checks."""
    from codegen.firmware import build_id, default_board
    from codegen.outputs import generated_folder
    from derive.errors import UserError
    from derive.params import load
    from sim.board.live_params import ParamPort, assignment, entry, f32, table, table_crc
    from sim.board.telemetry import board_build_id, open_port
    from sim.study.linear import stable_with

    generated = generated_folder(args.params, args.design)
    rows = table(generated)
    if args.action == "set":
        row, value = assignment(args.what, generated)
    else:
        row, value = entry(generated, args.what), None
    board = args.board or default_board(args.target)
    ident = build_id(generated, board, args.target)
    found = board_build_id(args.port, args.baud)
    if found != ident and not args.force:
        raise UserError(f"--port {args.port}: the board says build ID "
                        f"{found.hex() if found else 'nothing (no hello)'}, not this checkout's "
                        f"{ident.hex()} ({args.design}, {args.params}); --force to talk to it anyway")
    port = ParamPort(open_port(args.port, args.baud))
    try:
        if value is None:
            reply = port.get(int(row["index"]))
        else:
            current = port.values(len(rows))
            tuned = {r["name"]: v for r, v in zip(rows, current, strict=True)} | {row["name"]: value}
            check = stable_with(load(args.params), generated, tuned)
            if not check["stable"] and not args.force:
                raise UserError(f"{row['name']} = {value:g}: the loop linearised at the file's "
                                f"[hardware] is not stable with it (slowest mode "
                                f"{check['slowest_mode_per_s']:.3g} 1/s); --force to write it anyway")
            values = [f32(v) for v in current]
            values[int(row["index"])] = f32(value)
            reply = port.set(int(row["index"]), value, table_crc(values))
    finally:
        port.link.close()
    out = {"name": row["name"], "unit": row["unit"], **{k: reply[k] for k in ("value", "lo", "hi", "result")},
           "table_crc": f"0x{int(reply['table_crc']):04x}", "build_id": ident.hex()}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{out['name']} = {out['value']:.7g} {out['unit']} (bounds [{out['lo']:.7g}, "
              f"{out['hi']:.7g}]): {out['result']}, table CRC {out['table_crc']}")
    if value is not None and reply["result"] != "staged":
        raise UserError(f"{row['name']} = {value:g}: the board refused it ({reply['result']})")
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

    from balance.codegen_commands import add_target

    p = add(sub, "param", cmd_param,
            "read or write one of the board's live parameters (the design's tunables), checked "
            "on the host (bounds, the linearised loop's stability, the build ID) and on the board")
    p.add_argument("action", choices=["get", "set"])
    p.add_argument("what", metavar="NAME|NAME=VALUE")
    p.add_argument("--port", required=True, help="the board's serial link (as balance telemetry)")
    p.add_argument("--params", type=Path, required=True)
    add_design(p)
    add_target(p)
    p.add_argument("--board", type=Path, help="the board file the board's image was built with "
                   "(default board/hal_board.c, as balance flash; the target's start while "
                   "there is none): part of the build ID")
    p.add_argument("--baud", type=int, default=LINK_BAUD, help=f"bit/s (default {LINK_BAUD})")
    p.add_argument("--force", action="store_true",
                   help="talk to a board of another build ID, and write a value the linearised "
                        "loop is not stable with")
    p.add_argument("--json", action="store_true")

    p = add(sub, "plot-log", cmd_plot_log,
            "plot a log (balance simulate --log, balance telemetry, balance hil --log) with the "
            "simulator's panels")
    p.add_argument("log", type=Path, help="the CSV log")
    p.add_argument("--params", type=Path, required=True, help="the robot's parameter file "
                   "(rail ends, force and torque bounds)")
    add_design(p)
    p.add_argument("--out", type=Path, required=True, help="folder for the PNG")
