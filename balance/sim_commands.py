"""Subcommands of `balance` that judge the generated code: sil, simulate, figures, sweep,
recoverable, margins, noise-study, pil."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from codegen.generate import generated_folder
from codegen.paths import BUILD_DIR, shipped_params
from derive.errors import UsageError
from derive.program import DESIGNS


def robot_overrides(pairs: list[str] | None) -> dict[str, float]:
    """--robot KEY=VALUE: the simulated robot differs from the one the design assumed."""
    from sim.plant import ROBOT_KEYS

    out: dict[str, float] = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep or key not in ROBOT_KEYS:
            raise UsageError(f"--robot {pair}: expected KEY=VALUE with KEY in {', '.join(ROBOT_KEYS)}")
        try:
            out[key] = float(value)
        except ValueError:
            raise UsageError(f"--robot {pair}: {value!r} is not a number") from None
    return out


def _emit(result: dict[str, object], as_json: bool) -> None:
    """JSON, or one `key: value` line per entry (time series only in the JSON)."""
    if as_json:
        print(json.dumps(result, indent=2))
        return
    for k, v in result.items():
        if k != "series":
            print(f"{k}: {v}")


def cmd_sil(args: argparse.Namespace) -> int:
    from sim.sil import compare

    folder = generated_folder(args.params, args.design)
    y_eq = json.loads((folder / "design.json").read_text())["y_eq"]
    result = compare(folder, y_eq, double=args.double)
    _emit(result, args.json)
    return 0


def _setup(args: argparse.Namespace):  # noqa: ANN202
    from derive.params import load
    from sim.hardware import Hardware
    from sim.simulate import CASCADE_DESIGNS, Setup

    if args.loop == "cascade" and args.design not in CASCADE_DESIGNS:
        raise UsageError(f"--loop cascade is the paper's Eq. 12 construction; "
                         f"--design {args.design} runs --loop coupled")
    if args.loop == "cascade" and (args.noise_theta > 0 or args.noise_y > 0):
        raise UsageError("--loop cascade is the paper's noise-free construction on ideal "
                         "hardware; --noise-theta and --noise-y run in --loop coupled")
    robot = robot_overrides(args.robot)
    ideal = args.ideal or args.loop == "cascade"
    return Setup(params=load(args.params), generated=generated_folder(args.params, args.design),
                 plant=args.plant, loop=args.loop, duration=args.duration,
                 theta0_deg=args.theta0, controller=args.controller,
                 noise_theta_deg=args.noise_theta, noise_y=args.noise_y,
                 disturbance=args.disturbance, robot=robot,
                 hardware=Hardware.ideal() if ideal else None)


def _hardware_json(setup) -> dict[str, object]:  # noqa: ANN001
    from sim.hardware import Hardware

    hw = setup.hardware or Hardware.of(setup.params)
    return {"ideal": hw.is_ideal(), **hw.to_json()}


def cmd_simulate(args: argparse.Namespace) -> int:
    from sim.simulate import series, simulate, summary

    setup = _setup(args)
    result = simulate(setup)
    out = {"params": str(args.params), "design": args.design, "plant": args.plant,
           "loop": args.loop, "controller": args.controller, "duration": args.duration,
           "theta0_deg": args.theta0, "robot_overrides": setup.robot,
           "hardware": _hardware_json(setup), **summary(result, 0, args.theta0)}
    if args.series:
        out["series"] = series(result)
    if args.plot:
        from sim.figures import plot_run

        out["plot"] = str(plot_run(result, setup, args.plot))
    _emit(out, args.json)
    return 0


def cmd_figures(args: argparse.Namespace) -> int:
    from derive.params import load
    from sim.figures import plot_run
    from sim.simulate import CASCADE_DESIGNS, LOOPS, PLANTS, Setup, simulate

    for path in shipped_params():
        for plant in PLANTS:
            for loop in LOOPS:
                if loop == "cascade" and args.design not in CASCADE_DESIGNS:
                    continue
                setup = Setup(params=load(path), generated=generated_folder(path, args.design),
                              plant=plant, loop=loop, duration=args.duration)
                print(plot_run(simulate(setup), setup, args.out, design=args.design))
    if args.compare:
        from sim.figures import plot_comparison

        for path in shipped_params():
            runs = {}
            for name in DESIGNS:
                setup = Setup(params=load(path), generated=generated_folder(path, name),
                              plant="derived", loop="coupled", duration=args.duration)
                runs[name] = simulate(setup)
            print(plot_comparison(runs, load(path), args.out))
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from sim.sweep import robustness, sweep

    setup = _setup(args)
    result = (robustness if args.report else sweep)(setup, args.runs, args.seed)
    _emit({**result, "hardware": _hardware_json(setup)}, args.json)
    return 0


def cmd_recoverable(args: argparse.Namespace) -> int:
    from sim.sweep import recoverable_tilt

    setup = _setup(args)
    result = {"params": str(args.params), "design": args.design,
              **recoverable_tilt(setup, args.runs, args.largest), "hardware": _hardware_json(setup)}
    _emit(result, args.json)
    return 0


def cmd_margins(args: argparse.Namespace) -> int:
    from derive.params import load
    from sim.margins import margins
    from sim.simulate import Setup

    setup = Setup(params=load(args.params), generated=generated_folder(args.params, args.design))
    result = {"params": str(args.params), "design": args.design, **margins(setup)}
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"{args.design}: {'stands' if result['stands_at_defaults'] else 'falls'} at the "
          f"hardware defaults (from {setup.theta0_deg} degrees, {setup.duration} s, derived plant, "
          f"coupled loop)")
    for key, value in result["margins"].items():
        flag = " (search bound: survives all of it)" if key in result["at_search_bound"] else ""
        worse = result["worse_when"][key]
        print(f"  {key:>18}: {value}{flag}  [default {result['defaults'][key]}, {worse} is worse]")
    return 0


def cmd_noise_study(args: argparse.Namespace) -> int:
    from derive.params import load
    from sim.noise_study import Study, noise_study

    study = Study(params=load(args.params), design=args.design, duration=args.duration,
                  noise_theta_deg=args.noise_theta, noise_y=args.noise_y,
                  disturbance=args.disturbance, seed=args.seed)
    result = noise_study(study)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for law in ("robust", "plain"):
            r = result[law]
            print(f"{law:>6} ({r['adaptation']}): fell {r['fell']}, max |k - k*| "
                  f"{r['max_gain_offset']}, drift/h at the end {r['drift_per_hour_at_end']}")
    return 0


def cmd_pil(args: argparse.Namespace) -> int:
    from sim.pil import pil

    folder = generated_folder(args.params, args.design)
    y_eq = json.loads((folder / "design.json").read_text())["y_eq"]
    result = pil(folder, y_eq, BUILD_DIR / args.design / folder.name / "pil")
    _emit(result, args.json)
    return 0


def _add_sim_options(p: argparse.ArgumentParser) -> None:
    from sim.simulate import LOOPS, PLANTS

    p.add_argument("--params", type=Path, required=True)
    p.add_argument("--design", choices=DESIGNS, default="paper")
    p.add_argument("--plant", choices=PLANTS, default="derived")
    p.add_argument("--loop", choices=LOOPS, default="coupled")
    p.add_argument("--duration", type=float, default=10.0, help="s")
    p.add_argument("--theta0", type=float, default=2.0, help="initial tilt, degrees (default 2)")
    p.add_argument("--controller", choices=["python", "c"], default="python")
    p.add_argument("--noise-theta", type=float, default=0.0, help="tilt noise, degrees (1 sigma)")
    p.add_argument("--noise-y", type=float, default=0.0, help="cart position noise, m (1 sigma)")
    p.add_argument("--disturbance", type=float, default=0.0, help="constant force on the cart, N")
    p.add_argument("--robot", action="append", metavar="KEY=VALUE",
                   help="simulate a robot that differs from the design's (repeatable), "
                        "e.g. --robot y_m=0.0539")
    p.add_argument("--ideal", action="store_true",
                   help="ideal hardware: no delay, lag, friction, sensor noise, bias or "
                        "quantisation (default: the file's [hardware], or its defaults)")


def register(sub: argparse._SubParsersAction, add) -> None:  # noqa: ANN001
    p = add(sub, "sil", cmd_sil, "run the generated C (host) and Python on one 10 s input sequence")
    p.add_argument("--params", type=Path, required=True)
    p.add_argument("--design", choices=DESIGNS, default="paper")
    p.add_argument("--double", action="store_true", help="compare the double build of the C")
    p.add_argument("--json", action="store_true")

    p = add(sub, "simulate", cmd_simulate, "simulate a generated controller on a plant")
    _add_sim_options(p)
    p.add_argument("--json", action="store_true")
    p.add_argument("--series", action="store_true", help="add the time series to the JSON")
    p.add_argument("--plot", type=Path, help="write a PNG of the run into this folder")

    p = add(sub, "figures", cmd_figures, "PNGs of every scenario, both loops, both plants")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--design", choices=DESIGNS, default="paper")
    p.add_argument("--compare", action="store_true",
                   help="also one figure per scenario with paper, corrected and ankle-assist "
                        "on the derived plant (coupled)")

    p = add(sub, "pil", cmd_pil, "run the controller on the Cortex-M4F under QEMU vs the host build")
    p.add_argument("--params", type=Path, default=Path("params/scenario1.toml"))
    p.add_argument("--design", choices=DESIGNS, default="paper")
    p.add_argument("--json", action="store_true")

    p = add(sub, "recoverable", cmd_recoverable,
            "largest initial tilt a design recovers from (log grid, one vectorised batch)")
    _add_sim_options(p)
    p.add_argument("--runs", type=int, default=60)
    p.add_argument("--largest", type=float, default=10.0, help="top of the grid, degrees")
    p.add_argument("--json", action="store_true")

    p = add(sub, "margins", cmd_margins,
            "per [hardware] key, the worst value at which a design still stands (bisection)")
    p.add_argument("--params", type=Path, required=True)
    p.add_argument("--design", choices=DESIGNS, default="paper")
    p.add_argument("--json", action="store_true")

    p = add(sub, "noise-study", cmd_noise_study,
            "long noisy coupled run: robust adaptive law against the plain Eq. 37 law")
    p.add_argument("--params", type=Path, default=Path("params/scenario1.toml"))
    p.add_argument("--design", choices=[d for d in DESIGNS if d != "paper"], default="ankle-assist")
    p.add_argument("--duration", type=float, default=600.0, help="s (default 600)")
    p.add_argument("--noise-theta", type=float, default=0.05, help="degrees, 1 sigma")
    p.add_argument("--noise-y", type=float, default=1e-4, help="m, 1 sigma")
    p.add_argument("--disturbance", type=float, default=0.2, help="constant cart force, N")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true")

    p = add(sub, "sweep", cmd_sweep, "Monte-Carlo runs around a parameter file (vectorised)")
    _add_sim_options(p)
    p.add_argument("--runs", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--report", action="store_true",
                   help="robustness report: one batch per kind of trouble (mass and friction "
                        "+-20%%, y_m error, noise, pushes, sampling jitter, all together)")
    p.add_argument("--json", action="store_true")
