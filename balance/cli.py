"""The `balance` command: one entry point for derive, codegen and sim."""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

from balance import board_commands, codegen_commands, fit_commands, flash, sim_commands
from derive.designs import DEFAULT_DESIGN, DESIGNS
from derive.errors import BalanceError
from derive.program import MODELS


def _print_json(obj: object) -> None:
    print(json.dumps(obj, indent=2, sort_keys=False))


def cmd_derive(args: argparse.Namespace) -> int:
    from derive.report import render

    print(render(args.model, latex=args.latex, markdown=args.markdown))
    return 0


def cmd_audit(args: argparse.Namespace) -> int:
    from derive.audit import audit_json

    report = audit_json()
    if args.json:
        _print_json(report)
        return 0
    for entry in report["equations"]:
        mark = "agrees" if entry["agrees"] else f"{len(entry['differences'])} difference(s)"
        print(f"Eq. {entry['equation']:>2} ({entry['title']}): {mark}")
        for d in entry["differences"]:
            print(f"    {d['term']}: published {d['published']}  |  derived {d['derived']}")
    return 0


def cmd_design(args: argparse.Namespace) -> int:
    from codegen.programs import design_json
    from derive.design import LEGACY_MODEL
    from derive.params import load

    name = args.design or (LEGACY_MODEL[args.model] if args.model else DEFAULT_DESIGN)
    result = design_json(load(args.params), name)
    if args.json:
        _print_json(result)
    else:
        mrac = result["mrac"]
        shown = {"design": result["design"], "loop": result["loop"]["what"],
                 "y_eq": result["linear"]["y_eq"], **result["loop"]["gains"],
                 "K_x": mrac["K_x"], "K_r": mrac["K_r"], "P": mrac["P"],
                 "bounds": result["bounds"], "sensitivity": result["sensitivity"]}
        for key, value in shown.items():
            print(f"{key:>18} = {value}")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from balance import report
    from balance.progress import progress_printer

    if not args.check:
        from balance.codegen_commands import checked_out_dir

        checked_out_dir(report.REPO / args.out, "--out", args.out)
    if args.check:
        import tempfile

        with tempfile.TemporaryDirectory(prefix="balance-report-figures-") as tmp:
            files, drawn = report.build_with_figures(args.long, progress_printer(), args.out, Path(tmp))
            diff = report.check(files)
            problems = report.check_figures(files, progress_printer(), args.out, drawn)
        if diff or problems:
            sys.stdout.write(diff)
            for line in problems:
                print(line)
            print("balance report: README.md or docs/ differs from what the commands print; "
                  "run `balance report`", file=sys.stderr)
            return 1
        print("README.md, docs/ and the figures they show match what the commands print")
        return 0
    files = report.build(args.long, progress_printer(), args.out)
    report.write(files, report.REPO)
    for rel in files:
        print(rel)
    for path in report.figures(progress_printer(), args.out):
        print(path)
    return 0


def _add(sub: argparse._SubParsersAction, name: str, func: Callable[[argparse.Namespace], int],
         help_text: str) -> argparse.ArgumentParser:
    parser = sub.add_parser(name, help=help_text, description=help_text)
    parser.set_defaults(func=func)
    return parser


class OneLineParser(argparse.ArgumentParser):
    """Bad options are one line on stderr and exit 2, like every other user error."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: {message} (see --help)\n")


# Help for the options many commands share, given where a command states none of its own.
COMMON_HELP = {
    "--params": "parameter file (TOML): one of params/ or your own",
    "--json": "print JSON instead of `key: value` lines",
    "--plant": "the simulated robot: derived (Euler-Lagrange, default), paper (Eq. 3 + 8 as "
               "printed) or mujoco (an independent engine, from the parameter file)",
    "--loop": "coupled (the real closed loop, default) or cascade (the paper's Eq. 12 construction)",
    "--controller": "python (the generated module, default) or c (the generated C through ctypes)",
    "--runs": "number of simulated runs (default %(default)s)",
    "--seed": "random seed: the same seed gives the same runs (default %(default)s)",
    "--duration": "run length, s (default %(default)s)",
    "--theta0": "initial tilt, degrees (default %(default)s)",
    "--model": "derived (Euler-Lagrange, default) or paper (as printed)",
    "--design": "design (default %(default)s)",
    "--out": "where to write (default %(default)s)",
}


def _fill_help(parser: argparse.ArgumentParser) -> None:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for command in sub.choices.values():
        for action in command._actions:
            if action.option_strings and action.help is None:
                action.help = COMMON_HELP.get(action.option_strings[0])


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="balance",
        description="UXA-90 one-leg-stance balance controller: derive, generate, simulate.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = _add(sub, "derive", cmd_derive, "print a model's equations (Euler-Lagrange or the paper's)")
    p.add_argument("--model", choices=MODELS, default="derived")
    style = p.add_mutually_exclusive_group()
    style.add_argument("--latex", action="store_true", help="LaTeX instead of pretty-print")
    style.add_argument("--markdown", action="store_true",
                       help="markdown with $$ display math (as in docs/derivation.md)")

    p = _add(sub, "audit", cmd_audit, "compare the published equations with the derived model")
    p.add_argument("--json", action="store_true")

    p = _add(sub, "design", cmd_design, "controller design numbers for one parameter file")
    p.add_argument("--params", required=True, type=Path)
    group = p.add_mutually_exclusive_group()
    group.add_argument("--design", choices=DESIGNS,
                       help=f"{DEFAULT_DESIGN} (default), paper, corrected")
    group.add_argument("--model", choices=MODELS,
                       help="older spelling: paper = --design paper, derived = --design corrected")
    p.add_argument("--json", action="store_true")

    p = _add(sub, "report", cmd_report,
             "run what README.md and docs/ quote and write it (docs/results.md, docs/guide.md's tables)")
    p.add_argument("--out", type=Path, default=Path("docs"),
                   help="docs folder, relative to the repository (default docs)")
    p.add_argument("--check", action="store_true",
                   help="render into memory and fail with a diff where the committed text differs")
    p.add_argument("--long", action="store_true",
                   help=f"also rerun the long studies (the {3600} s noise study) and store them")

    codegen_commands.register(sub, _add)
    sim_commands.register(sub, _add)
    flash.register(sub, _add)
    board_commands.register(sub, _add)
    fit_commands.register(sub, _add)
    _fill_help(parser)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
    print(f"warning: {message}", file=sys.stderr)


def _terminate(signum: int, frame: object) -> None:
    """SIGTERM unwinds like an exception, so staging and temporary folders are removed."""
    raise SystemExit(128 + signum)


def main(argv: Sequence[str] | None = None) -> int:
    """The one place a BalanceError becomes one line on stderr and its exit code."""
    import signal

    signal.signal(signal.SIGTERM, _terminate)
    warnings.showwarning = _show_warning
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except BalanceError as exc:
        print(f"balance {args.command}: {exc}", file=sys.stderr)
        return exc.exit_code
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:  # every folder and process was let go on the way up
        print(f"balance {args.command}: interrupted (Ctrl-C); nothing was half-written",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
