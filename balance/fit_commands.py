"""Subcommands of `balance` that go from a robot's log to its parameters: identify (and
retune, which regenerates and proves the controller for what identify found)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from balance.codegen_commands import checked_out_dir
from derive.errors import UsageError


def free_keys(text: str | None) -> tuple[str, ...]:
    from sim.identify import DEFAULT_FREE, UNKNOWNS

    if text is None:
        return DEFAULT_FREE
    keys = tuple(k.strip() for k in text.split(",") if k.strip())
    unknown = [k for k in keys if k not in UNKNOWNS]
    if unknown or not keys or len(set(keys)) != len(keys):
        raise UsageError(f"--free {text}: a comma-separated list of distinct keys from "
                         f"{', '.join(UNKNOWNS)}")
    return keys


def _check_out(out: Path | None, option: str) -> None:
    if out is None:
        return
    if out.suffix != ".toml":
        raise UsageError(f"{option} {out}: the identified parameter file is named .toml")
    if not out.parent.is_dir():
        raise UsageError(f"{option} {out}: no folder {out.parent}")


def run_identify(log_path: Path, params_path: Path, free: tuple[str, ...], out: Path | None
                 ) -> tuple[dict[str, object], object]:
    """The fit as JSON (and the Fit), and the identified file written to `out` if given."""
    from derive.params import load
    from sim.identify import identify, read, to_json, write_identified

    params = load(params_path)
    log, log_hash = read(log_path)
    fit = identify(params, log, free)
    result = to_json(fit, log_path, log_hash)
    if out is not None:
        write_identified(fit, params_path, out, log_path, log_hash)
        result["out"] = str(out)
    return result, fit


def cmd_identify(args: argparse.Namespace) -> int:
    free = free_keys(args.free)
    _check_out(args.out, "--out")
    if args.plot is not None:
        checked_out_dir(args.plot, "--plot")
    result, fit = run_identify(args.log, args.params, free, args.out)
    if args.plot is not None:
        from sim.figures import plot_fit

        result["plot"] = str(plot_fit(fit, args.plot, args.log.stem))
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(identify_table(result))
    return 0


def identify_table(result: dict[str, object]) -> str:
    rows = [f"identified from {result['log']} ({result['samples']} samples, "
            f"{result['segments']} segments; {result['fit']['seconds']} s)",
            f"{'key':<13} {'file':>10} {'estimate':>11} {'95 % interval':>25}  unit"]
    for key, p in result["parameters"].items():
        lo, hi = p["interval_95"]
        rows.append(f"{key:<13} {p['file']:>10.4g} {p['estimate']:>11.5g} "
                    f"{f'[{lo:.5g}, {hi:.5g}]':>25}  {p['unit']}")
    delay = result["delay_steps"]
    rows.append(f"{'delay_steps':<13} {delay['file']:>10} {delay['estimate']:>11}"
                f" {'(profile over ' + ', '.join(delay['cost_by_delay']) + ')':>25}  samples")
    noise = result["noise"]
    rows.append(f"noise the log shows: theta {noise['theta_rms_rad']:.3g} rad, "
                f"y {noise['y_rms_m']:.3g} m rms")
    rows += [f"warning: {w}" for w in result["warnings"]]
    if "out" in result:
        rows.append(f"wrote {result['out']}")
    return "\n".join(rows)


def register(sub: argparse._SubParsersAction, add) -> None:  # noqa: ANN001
    from sim.identify import DEFAULT_FREE, UNKNOWNS

    p = add(sub, "identify", cmd_identify,
            "fit the robot's physical parameters to a log (grey-box, on the derived plant), "
            "with 95 % intervals, and write them as a parameter file")
    p.add_argument("--log", type=Path, required=True,
                   help="CSV with t (s), theta (rad), y (m) as measured, u_c (N), tau (N m) as "
                        "commanded; extra columns are ignored")
    p.add_argument("--params", type=Path, required=True,
                   help="the parameter file the robot was run with (its values start the fit)")
    p.add_argument("--free", metavar="KEYS",
                   help=f"comma-separated keys to fit, from {', '.join(UNKNOWNS)} "
                        f"(default {','.join(DEFAULT_FREE)}); the delay is always fitted")
    p.add_argument("--out", type=Path, help="write the identified parameter file (.toml)")
    p.add_argument("--plot", type=Path, metavar="DIR",
                   help="draw measured against replayed theta and y, and the residuals")
    p.add_argument("--json", action="store_true")
