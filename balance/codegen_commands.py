"""Subcommands of `balance` that write files: generate, check (and firmware)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from codegen.outputs import generated_folder
from codegen.paths import BUILD_DIR, GENERATED_DIR, shipped_params
from derive.errors import UsageError


def _param_files(args: argparse.Namespace) -> list[Path]:
    return list(args.params) if args.params else shipped_params()


def _designs(args: argparse.Namespace) -> tuple[str, ...]:
    from derive.designs import DESIGNS

    return (args.design,) if args.design else DESIGNS


def cmd_generate(args: argparse.Namespace) -> int:
    from codegen.generate import generate

    for folder in generate(_param_files(args), args.out, _designs(args), derive=True):
        print(folder)
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from codegen.generate import drift
    diff = drift(_param_files(args), GENERATED_DIR, _designs(args))
    if diff:
        sys.stdout.write(diff)
        print("balance check: generated/ differs from the derivation; run `balance generate`",
              file=sys.stderr)
        return 1
    print("generated/ matches the derivation")
    return 0


def cmd_firmware(args: argparse.Namespace) -> int:
    from codegen.firmware import DEFAULT_TARGET, board_status, build, default_board, init_board, tool

    if args.init_board:
        print(f"wrote the starting point of your board file to "
              f"{init_board(args.init_board, args.target)} ({args.target}): fill in its FILL IN parts")
        return 0
    tool("gcc")
    out_root = checked_out_dir(args.out or BUILD_DIR, "--out")
    folders = [generated_folder(path, args.design) for path in _param_files(args)]
    board = args.board or default_board(args.target)
    state = board_status(board)
    if state == "missing":
        raise UsageError(f"--board {board}: no such board file; `balance firmware --init-board "
                         f"{board}` writes the starting point")
    if state != "filled in":
        print(f"warning: {board} is {state}: its FILL IN parts (pins, scales, the robot's "
              "wiring) are not yours yet (balance flash refuses it)", file=sys.stderr)
    for folder in folders:
        out = out_root / args.design / folder.name
        if args.target != DEFAULT_TARGET:
            out = out / args.target
        image = build(folder, out, "flight", args.target, board=board)
        print(f"{image.elf}: text {image.text} data {image.data} bss {image.bss} "
              f"(+ {image.bin.name}, {image.hex.name})")
    return 0


def checked_out_dir(path: Path, option: str, shown: Path | None = None) -> Path:
    """An output folder that exists or can be made, else one line and exit 2 (checked before
    any work, so a long run never ends in a traceback at its last step)."""
    shown = shown or path
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{option} {shown}: cannot write there ({exc.strerror})") from None
    if not path.is_dir() or not os.access(path, os.W_OK):
        raise UsageError(f"{option} {shown}: cannot write there (not a writable folder)")
    return path


def add_design(p: argparse.ArgumentParser) -> None:
    """--design, defaulting to the design that holds the derived robot."""
    from derive.designs import DEFAULT_DESIGN, DESIGNS

    others = ", ".join(d for d in DESIGNS if d != DEFAULT_DESIGN)
    p.add_argument("--design", choices=DESIGNS, default=DEFAULT_DESIGN,
                   help=f"{DEFAULT_DESIGN} (default: the design that holds the derived robot), {others}")


def add_target(p: argparse.ArgumentParser) -> None:
    """--target, for firmware, pil and hil."""
    from codegen.firmware import DEFAULT_TARGET, TARGETS

    p.add_argument("--target", choices=TARGETS, default=DEFAULT_TARGET,
                   help=f"processor and QEMU machine (default {DEFAULT_TARGET}): "
                        + ", ".join(f"{k} ({t.machine})" for k, t in TARGETS.items()))


def register(sub: argparse._SubParsersAction, add) -> None:  # noqa: ANN001
    from derive.designs import DESIGNS
    p = add(sub, "generate", cmd_generate, "emit the controller as C and Python into generated/")
    p.add_argument("--params", type=Path, nargs="+", action="extend",
                   help="parameter files (default: every file in params/)")
    p.add_argument("--out", type=Path, default=GENERATED_DIR)
    p.add_argument("--design", choices=DESIGNS, help="one design (default: all three)")

    p = add(sub, "check", cmd_check, "regenerate and diff against the committed generated/")
    p.add_argument("--params", type=Path, nargs="+", action="extend")
    p.add_argument("--design", choices=DESIGNS, help="one design (default: all three)")

    p = add(sub, "firmware", cmd_firmware, "cross-compile the flight image for the actuator board")
    p.add_argument("--params", type=Path, nargs="+", action="extend")
    add_design(p)
    p.add_argument("--out", type=Path, help="build folder (default build/)")
    p.add_argument("--board", type=Path,
                   help="your board file, the HAL (default board/hal_board.c; the target's start "
                        "while there is none)")
    p.add_argument("--init-board", type=Path, metavar="FILE",
                   help="write the starting point of a board file to FILE (never over an existing "
                        "file) and stop")
    add_target(p)
