"""Subcommands of `balance` that go from a robot's log to its parameters: identify (and
retune, which regenerates and proves the controller for what identify found)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from balance.codegen_commands import add_design, checked_out_dir
from codegen.paths import GENERATED_DIR
from derive.errors import UsageError

FORCE_HELP = ("fit a log identify refuses (a fall, an experiment the board stopped) anyway; "
              "the fit says so in its warnings")


def free_keys(text: str | None) -> tuple[str, ...] | None:
    """--free's keys; None: identify's default for the file (sim/ident/identify.py default_free)."""
    from sim.ident.identify import UNKNOWNS

    if text is None:
        return None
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


def max_seconds(value: float | None) -> float:
    from sim.ident.identify import MAX_SECONDS

    if value is None:
        return MAX_SECONDS
    if not value > 0:
        raise UsageError(f"--max-seconds {value:g}: the fit's time cap is a positive number of seconds")
    return value


def _progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def run_identify(log_path: Path, params_path: Path, free: tuple[str, ...] | None, out: Path | None,
                 force: bool = False, seconds: float | None = None
                 ) -> tuple[dict[str, object], object]:
    """The fit as JSON (and the Fit), and the identified file written to `out` if given; a
    progress line on stderr every few seconds, and the fit stopped at `seconds`."""
    from derive.params import load
    from sim.ident.identify import Budget, identify, read, to_json, write_identified

    params = load(params_path)
    log, log_hash = read(log_path)
    fit = identify(params, log, free, force=force,
                   budget=Budget(max_seconds(seconds), progress=_progress))
    result = to_json(fit, log_path, log_hash)
    if out is not None:
        write_identified(fit, params_path, out, log_path, log_hash)
        result["out"] = str(out)
    return result, fit


def reuse_identify(fit_path: Path, log_path: Path, params_path: Path, out: Path
                   ) -> tuple[dict[str, object], object]:
    """A fit `identify --json` wrote, of this log from this parameter file, written as the
    identified file without fitting again: as run_identify's result."""
    from derive.params import load
    from sim.ident.identify import Found, nominal_values, read, write_identified

    try:
        data = json.loads(fit_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise UsageError(f"--fit {fit_path}: {getattr(e, 'strerror', None) or e}") from None
    found = Found.from_json(data, f"--fit {fit_path}")
    _, log_hash = read(log_path)
    if found.log_sha256 != log_hash:
        raise UsageError(f"--fit {fit_path}: a fit of another log (sha256 {found.log_sha256[:16]}, "
                         f"{log_path} is {log_hash[:16]})")
    started = nominal_values(load(params_path))
    moved = [k for k in found.free if abs(started[k] - found.nominal[k]) > 1e-9 * abs(found.nominal[k])]
    if moved:
        raise UsageError(f"--fit {fit_path}: it started from another parameter file than "
                         f"{params_path} ({', '.join(moved)} differ)")
    write_identified(found, params_path, out, log_path, log_hash)
    return {**data, "out": str(out), "reused": str(fit_path)}, found


def cmd_identify(args: argparse.Namespace) -> int:
    free = free_keys(args.free)
    _check_out(args.out, "--out")
    if args.plot is not None:
        checked_out_dir(args.plot, "--plot")
    max_seconds(args.max_seconds)
    result, fit = run_identify(args.log, args.params, free, args.out, args.force, args.max_seconds)
    if args.plot is not None:
        from sim.ident.fit_figure import plot_fit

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
    for key, p in result.get("structure", {}).items():
        lo, hi = p["interval_95"]
        related = ", ".join(f"{k} {c:+.2f}" for k, c in p["correlation"].items() if k in ("y_m", "L"))
        rows.append(f"{key:<13} {p['file']:>10.4g} {p['estimate']:>11.5g} "
                    f"{f'[{lo:.5g}, {hi:.5g}]':>25}  {p['unit']}  (freed once more: "
                    f"{'contradicts the file' if p['contradicts_file'] else 'as the file'}"
                    + (f"; correlation with {related}" if related else "") + ")")
    noise = result["noise"]
    rows.append(f"noise the log shows: theta {noise['theta_rms_rad']:.3g} rad, "
                f"y {noise['y_rms_m']:.3g} m rms")
    rows += [f"warning: {w}" for w in result["warnings"]]
    if "out" in result:
        rows.append(f"wrote {result['out']}")
    return "\n".join(rows)


ROWS = (  # retune's table: key, label, format
    ("stands", "stands (10 s from 2 degrees)", "{}"),
    ("settling_time_s", "settling time (s)", "{:.3g}"),
    ("steady_tau_rms_Nm", "steady ankle torque rms (N m)", "{:.3g}"),
    ("steady_u_c_rms_N", "steady cart force rms (N)", "{:.3g}"),
    ("linear_stable", "linearised loop stable", "{}"),
    ("slowest_mode_per_s", "slowest mode (1/s)", "{:.3g}"),
    ("disk_margin_db", "MIMO disk margin (+-dB)", "{:.3g}"),
    ("disk_margin_deg", "MIMO disk margin (+-deg)", "{:.3g}"),
    ("delay_margin_linear_samples", "delay margin at u_c, linear (samples)", "{:.3g}"),
    ("delay_margin_no_friction_samples", "delay margin, no friction, simulated (samples)", "{}"),
    ("stand_rate_identified", "stand rate over the identified uncertainty", "{:.1%}"),
)


def cmd_retune(args: argparse.Namespace) -> int:
    """identify, generate, check, then the file's controller and the regenerated one judged on
    the identified robot (sim/ident/retune.py)."""
    import time

    from codegen.generate import drift, generate
    from codegen.outputs import generated_folder
    from derive.errors import BalanceError
    from derive.params import load
    from sim.ident.retune import numbers, uncertainty
    from sim.loop.simulate import Setup

    began = time.perf_counter()
    free = free_keys(args.free)
    _check_out(args.out, "--out")
    if args.runs < 1:
        raise UsageError(f"--runs {args.runs}: must be at least 1")
    max_seconds(args.max_seconds)
    old_folder = generated_folder(args.params, args.design, args.generated)
    if args.fit is None:
        identified, fit = run_identify(args.log, args.params, free, args.out, args.force,
                                       args.max_seconds)
    else:
        identified, fit = reuse_identify(args.fit, args.log, args.params, args.out)
    steps = {"identify_s": round(time.perf_counter() - began, 1)}
    generate([args.out], args.generated, (args.design,), derive=True)
    steps["generate_s"] = round(time.perf_counter() - began - sum(steps.values()), 1)
    diff = drift([args.out], args.generated, (args.design,))
    if diff:
        raise BalanceError(f"balance check: the regenerated {args.out.stem} differs from its "
                           "derivation (a bug: generate and check disagree)")
    steps["check_s"] = round(time.perf_counter() - began - sum(steps.values()), 1)
    new_folder = generated_folder(args.out, args.design, args.generated)
    robot = load(args.out)
    drawn = uncertainty(fit)
    before = numbers(Setup(params=robot, generated=old_folder), new_folder, drawn, args.runs)
    after = numbers(Setup(params=robot, generated=new_folder), new_folder, drawn, args.runs)
    steps["judge_s"] = round(time.perf_counter() - began - sum(steps.values()), 1)
    out = {"identified": identified, "generated": str(new_folder), "check": "matches the derivation",
           "before": before, "after": after, "uncertainty": drawn.to_json(), "seconds": steps}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(identify_table(identified))
    print(f"generated {new_folder}; balance check: matches the derivation")
    print(f"\n{args.design} on the identified robot ({args.runs} runs over its uncertainty):")
    print(f"{'':<48} {'before (' + args.params.name + ')':>24} {'after (' + args.out.name + ')':>24}")
    for key, label, fmt in ROWS:
        cells = [("-" if r[key] is None else fmt.format(r[key])) for r in (before, after)]
        print(f"{label:<48} {cells[0]:>24} {cells[1]:>24}")
    print(f"times: {', '.join(f'{k[:-2]} {v} s' for k, v in steps.items())}")
    return 0


def register(sub: argparse._SubParsersAction, add) -> None:  # noqa: ANN001
    from sim.ident.identify import DEFAULT_FREE, MAX_SECONDS, SERVO_FREE, UNKNOWNS

    cap = (f"the fit's time cap in s (default {MAX_SECONDS:g}): past it the fit stops where it is "
           "and its warnings say what did not converge")
    p = add(sub, "identify", cmd_identify,
            "fit the robot's physical parameters to a log (grey-box, on the derived plant), "
            "with 95-percent intervals, and write them as a parameter file")
    p.add_argument("--log", type=Path, required=True,
                   help="CSV with t (s), theta (rad), y (m) as measured, u_c (N), tau (N m) as "
                        "commanded, and servo_position (rad) with a position servo; extra columns "
                        "are ignored")
    p.add_argument("--params", type=Path, required=True,
                   help="the parameter file the robot was run with (its values start the fit)")
    p.add_argument("--free", metavar="KEYS",
                   help=f"comma-separated keys to fit, from {', '.join(UNKNOWNS)} "
                        f"(default {','.join(DEFAULT_FREE)}, and {','.join(SERVO_FREE)} with a "
                        "position servo); the delay is always fitted")
    p.add_argument("--out", type=Path, help="write the identified parameter file (.toml)")
    p.add_argument("--plot", type=Path, metavar="DIR",
                   help="draw measured against replayed theta and y, and the residuals")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    p.add_argument("--max-seconds", type=float, metavar="S", help=cap)
    p.add_argument("--json", action="store_true")

    p = add(sub, "retune", cmd_retune,
            "identify the robot from a log, regenerate its controller, check it, and judge the "
            "file's controller and the new one on the identified robot and its uncertainty")
    p.add_argument("--log", type=Path, required=True, help="the experiment's log (as identify)")
    p.add_argument("--params", type=Path, required=True,
                   help="the parameter file the robot was run with (its controller is 'before')")
    p.add_argument("--out", type=Path, required=True,
                   help="the identified parameter file to write (robots/NAME.toml); its "
                        "controller is generated as generated/<design>/NAME/")
    add_design(p)
    p.add_argument("--free", metavar="KEYS", help="as identify --free")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    p.add_argument("--max-seconds", type=float, metavar="S", help=cap)
    p.add_argument("--fit", type=Path, metavar="JSON",
                   help="what `balance identify --json` printed for this log and parameter file: "
                        "its estimates and covariance, used instead of fitting the log again")
    p.add_argument("--runs", type=int, default=200,
                   help="robots drawn from the identified covariance for the stand rate")
    p.add_argument("--generated", type=Path, default=GENERATED_DIR,
                   help="the generated/ folder to read the file's controller from and write the "
                        "new one to (default: the repository's)")
    p.add_argument("--json", action="store_true")
