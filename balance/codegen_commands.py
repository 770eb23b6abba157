"""Subcommands of `balance` that write files: generate, check (and firmware)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from codegen.outputs import generated_folder
from codegen.paths import BOARD_FILE, BUILD_DIR, GENERATED_DIR, shipped_params


def _param_files(args: argparse.Namespace) -> list[Path]:
    return list(args.params) if args.params else shipped_params()


def _designs(args: argparse.Namespace) -> tuple[str, ...]:
    from derive.program import DESIGNS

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
    from codegen.firmware import DEFAULT_TARGET, board_file, build, tool
    from codegen.paths import folder as output_folder
    from derive.params import load

    design = args.design or "paper"
    tool("gcc")
    board, written = board_file(args.board)
    if written:
        print(f"wrote the starting point of your board file to {board}: fill in its FILL IN parts",
              file=sys.stderr)
    for path in _param_files(args):
        rel = output_folder(load(path).stem, design)
        folder = generated_folder(path, design) if args.params else GENERATED_DIR / rel
        out = (args.out or BUILD_DIR) / design / rel.name
        if args.target != DEFAULT_TARGET:
            out = out / args.target
        image = build(folder, out, "flight", args.target, board=board)
        print(f"{image.elf}: text {image.text} data {image.data} bss {image.bss} "
              f"(+ {image.bin.name}, {image.hex.name})")
    return 0


def add_target(p: argparse.ArgumentParser) -> None:
    """--target, for firmware, pil and hil."""
    from codegen.firmware import DEFAULT_TARGET, TARGETS

    p.add_argument("--target", choices=TARGETS, default=DEFAULT_TARGET,
                   help=f"processor and QEMU machine (default {DEFAULT_TARGET}): "
                        + ", ".join(f"{k} ({t.machine})" for k, t in TARGETS.items()))


def register(sub: argparse._SubParsersAction, add) -> None:  # noqa: ANN001
    from derive.program import DESIGNS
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
    p.add_argument("--design", choices=DESIGNS, help="paper (default), corrected, ankle-assist")
    p.add_argument("--out", type=Path, help="build folder (default build/)")
    p.add_argument("--board", type=Path, default=BOARD_FILE,
                   help="your board file (HAL); written from the starting point if missing "
                        "(default board/hal_board.c)")
    add_target(p)
