"""Subcommands of `balance` that judge the generated code: sil, simulate, figures, sweep, pil."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def generated_folder(params: Path, out: Path | None = None) -> Path:
    """The generated controller of a parameter file; generated into a temp folder when the
    file is not one of the committed ones."""
    from derive.params import load
    from sim.cli import GENERATED_DIR, PARAMS_DIR

    p = load(params)
    committed = GENERATED_DIR / p.stem
    if params.resolve().parent == PARAMS_DIR.resolve() and committed.exists():
        return committed
    import tempfile

    from codegen.generate import generate

    out = out or Path(tempfile.mkdtemp(prefix="balance-gen-"))
    return generate([params], out)[0]


def cmd_sil(args: argparse.Namespace) -> int:
    from derive.params import load
    from sim.sil import compare

    folder = generated_folder(args.params)
    y_eq = json.loads((folder / "design.json").read_text())["y_eq"]
    result = compare(folder, y_eq, double=args.double)
    load(args.params)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for k, v in result.items():
            print(f"{k}: {v}")
    return 0


def register(sub: argparse._SubParsersAction, add) -> None:  # noqa: ANN001
    p = add(sub, "sil", cmd_sil, "run the generated C (host) and Python on one 10 s input sequence")
    p.add_argument("--params", type=Path, required=True)
    p.add_argument("--double", action="store_true", help="compare the double build of the C")
    p.add_argument("--json", action="store_true")
