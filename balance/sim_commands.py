"""Subcommands of `balance` that judge the generated code: sil, simulate, figures, sweep,
recoverable, margins, noise-study, pil."""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from pathlib import Path

from balance.codegen_commands import add_design, add_target, checked_out_dir
from balance.progress import progress_printer
from codegen.outputs import Generated, generated_folder, record_of
from codegen.paths import BUILD_DIR, shipped_params, whole
from derive.designs import ADAPTIVE, DESIGNS
from derive.errors import UsageError, UserError
from derive.imu import MODELS as IMU_MODELS
from derive.params import MAX_DELAY_STEPS, check_scalar


def robot_overrides(pairs: list[str] | None) -> tuple[dict[str, float], dict[str, float]]:
    """--robot KEY=VALUE: the simulated robot differs from the one the design assumed, in its
    body (robot keys) or in its hardware (the [hardware] table's numbers)."""
    from sim.loop.hardware import KEYS as HARDWARE_KEYS
    from sim.loop.plant import ROBOT_KEYS

    robot: dict[str, float] = {}
    hardware: dict[str, float] = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep or key not in (*ROBOT_KEYS, *HARDWARE_KEYS):
            raise UsageError(f"--robot {pair}: expected KEY=VALUE with KEY in "
                             f"{', '.join((*ROBOT_KEYS, *HARDWARE_KEYS))}")
        try:
            number = float(value)
        except ValueError:
            raise UsageError(f"--robot {pair}: {value!r} is not a number") from None
        if key in ROBOT_KEYS:
            robot[key] = check_scalar("--robot", f"robot.{key}", number)
        elif key == "delay_steps" and not (number.is_integer() and 0 <= number <= MAX_DELAY_STEPS):
            raise UsageError(f"--robot {pair}: a whole number of samples in [0, {MAX_DELAY_STEPS}]")
        else:
            hardware[key] = check_scalar("--robot", f"hardware.{key}", number)
    return robot, hardware


MAX_RUNS = 10_000_000


def _check_options(args: argparse.Namespace) -> None:
    """Every numeric option, refused with one line before anything runs."""
    from sim.loop.simulate import FALL_DEG

    def finite(name: str) -> float:
        value = getattr(args, name, None)
        if value is not None and not math.isfinite(value):
            raise UsageError(f"--{name.replace('_', '-')} {value}: must be finite")
        return value

    if getattr(args, "duration", None) is not None and not finite("duration") > 0:
        raise UsageError(f"--duration {args.duration}: must be positive")
    if getattr(args, "theta0", None) is not None and not abs(finite("theta0")) < FALL_DEG:
        raise UsageError(f"--theta0 {args.theta0}: must be within the fall angle, +-{FALL_DEG} degrees")
    for name in ("noise_theta", "noise_y"):
        if getattr(args, name, None) is not None and finite(name) < 0:
            raise UsageError(f"--{name.replace('_', '-')} {getattr(args, name)}: must not be negative")
    finite("disturbance")
    runs = getattr(args, "runs", None)
    if runs is not None and not 1 <= runs <= MAX_RUNS:
        raise UsageError(f"--runs {runs}: must be in [1, {MAX_RUNS}]")
    if getattr(args, "largest", None) is not None and not 0 < finite("largest") < FALL_DEG:
        raise UsageError(f"--largest {args.largest}: must be in (0, {FALL_DEG}) degrees")


def _emit(result: dict[str, object], as_json: bool) -> None:
    """JSON, or one `key: value` line per entry (time series only in the JSON)."""
    if as_json:
        print(json.dumps(result, indent=2))
        return
    for k, v in result.items():
        if k != "series":
            print(f"{k}: {v}")


def cmd_sil(args: argparse.Namespace) -> int:
    from sim.loop.sil import compare

    folder = generated_folder(args.params, args.design)
    y_eq = record_of(folder).y_eq
    result = compare(folder, y_eq, double=args.double)
    _emit(result, args.json)
    return 0


def _setup(args: argparse.Namespace):  # noqa: ANN202
    from sim.loop.hardware import Hardware
    from sim.loop.simulate import Setup, check_setup

    _check_options(args)
    check_setup(args.design, args.plant, args.foot, args.loop, args.noise_theta > 0 or args.noise_y > 0)
    robot, hardware = robot_overrides(args.robot)
    ideal = args.ideal or args.loop == "cascade"
    if ideal and hardware:
        raise UsageError(f"--robot {', '.join(hardware)}: a hardware value, but --ideal (or the "
                         "cascade) runs without hardware")
    if ideal and args.imu:
        raise UsageError(f"--imu {args.imu}: an IMU model, but --ideal (or the cascade) runs "
                         "without hardware")
    controller = Generated.fresh(args.params, args.design)
    params = controller.params
    sensed = params.replace(imu_model=args.imu) if args.imu else params
    return Setup(params=params, generated=controller.folder,
                 plant=args.plant, foot=args.foot, loop=args.loop, duration=args.duration,
                 theta0_deg=args.theta0, controller=args.controller,
                 noise_theta_deg=args.noise_theta, noise_y=args.noise_y,
                 disturbance=args.disturbance, robot=robot,
                 hardware=Hardware.ideal() if ideal else
                 Hardware.of(sensed).with_values(**hardware) if hardware or args.imu else None)


def _hardware_json(setup) -> dict[str, object]:  # noqa: ANN001
    from sim.loop.hardware import Hardware

    hw = setup.hardware or Hardware.of(setup.params)
    return {"ideal": hw.is_ideal(), **hw.to_json()}


def cmd_simulate(args: argparse.Namespace) -> int:
    from sim.loop.simulate import series, simulate, summary, verdict

    if args.plot:
        checked_out_dir(args.plot, "--plot")
    if args.log is not None and not args.log.parent.is_dir():
        raise UsageError(f"--log {args.log}: no folder {args.log.parent}")
    setup = _setup(args)
    result = simulate(setup)
    out = {"params": str(args.params), "design": args.design, "plant": args.plant,
           **({"foot": args.foot} if args.plant == "mujoco" else {}), "loop": args.loop,
           "controller": args.controller, "duration": args.duration,
           "theta0_deg": args.theta0, "robot_overrides": {**setup.robot, **robot_overrides(args.robot)[1]},
           "hardware": _hardware_json(setup), **summary(result, 0, args.theta0)}
    if not args.json:
        print(verdict(out, args.duration, args.theta0))
    if args.series:
        out["series"] = series(result)
    if args.log is not None:
        from sim.ident.log import write_log

        out["log"] = str(write_log(args.log, result))
    if args.plot:
        from sim.study.figures import plot_run

        out["plot"] = str(plot_run(result, setup, args.plot, design=args.design))
    _emit(out, args.json)
    return 0


def cmd_experiment(args: argparse.Namespace) -> int:
    """A plan (.json), or with --simulate its run's log (.csv) on the simulated robot."""
    from sim.ident.experiment import check, design, judged, run, unsafe_reason
    from sim.ident.log import write_log

    _check_options(args)
    suffix = args.out.suffix
    if suffix not in (".json", ".csv"):
        raise UsageError(f"--out {args.out}: name it .json (the plan) or .csv (the log, --simulate)")
    if suffix == ".csv" and not args.simulate:
        raise UsageError(f"--out {args.out}: a log needs --simulate (on the robot, the board runs "
                         "the plan and `balance telemetry` writes the log)")
    if not args.out.parent.is_dir():
        raise UsageError(f"--out {args.out}: no folder {args.out.parent}")
    setup = _setup(args)
    if args.plan is not None:
        plan = _read_plan(args.plan, setup.params)
        found = check(setup, plan)
    else:
        nominal = replace(setup, robot={}, hardware=setup.hardware if args.ideal else None)
        plan = design(nominal, args.design, args.duration, args.seed)
        found = check(setup, plan) if args.robot else plan.checked
    out = {"plan": plan.to_json(), "on_this_robot": found}
    if suffix == ".json":
        whole(args.out, lambda part: part.write_text(json.dumps(plan.to_json(), indent=2) + "\n"))
    else:
        result = run(setup, plan)
        if result.fell[0]:
            raise UserError(f"--out {args.out}: not written: the simulated robot falls at "
                            f"{result.t_fall[0]:g} s ({result.fall_reason[0]}) under the plan, and "
                            "a fall is no log to identify from (a smaller plan: --duration or a "
                            "plan of your own, --plan)")
        found = judged(setup, plan, result)
        if not found["safe"]:
            kept = write_log(args.out.with_name(f"{args.out.stem}.unsafe.csv"), result)
            raise UserError(f"--out {args.out}: not written: the plan is unsafe on this robot "
                            f"({unsafe_reason(plan, found)}); its log is kept as {kept.name}, "
                            "for a look, not to identify from")
        write_log(args.out, result)
    out["out"] = str(args.out)
    _emit(out, args.json)
    return 0 if found["safe"] else 2


def _read_plan(path: Path, params):  # noqa: ANN001, ANN202
    """An experiment plan file, made for this parameter file's sample time."""
    from sim.ident.experiment import Plan

    try:
        plan = Plan.from_json(json.loads(path.read_text()))
    except (OSError, ValueError) as exc:
        raise UsageError(f"--plan {path}: cannot read ({exc})") from None
    if abs(plan.Ts - params.Ts) > 1e-12:
        raise UsageError(f"--plan {path}: made for Ts = {plan.Ts} s, the file has {params.Ts} s")
    return plan


def cmd_figures(args: argparse.Namespace) -> int:
    _check_options(args)
    checked_out_dir(args.out, "--out")
    from derive.params import load
    from sim.loop.simulate import CASCADE_DESIGNS, DERIVED_PLANTS, LOOPS, Setup, simulate
    from sim.study.figures import plot_run

    for path in shipped_params():
        for plant in DERIVED_PLANTS:
            for loop in LOOPS:
                if loop == "cascade" and args.design not in CASCADE_DESIGNS:
                    continue
                setup = Setup.fresh(path, args.design, plant=plant, loop=loop,
                                    duration=args.duration)
                print(plot_run(simulate(setup), setup, args.out, design=args.design))
    if args.paper:
        from sim.study.figures import paper_figure

        for path in shipped_params():
            print(paper_figure(load(path), generated_folder(path, "paper"), args.out))
    if args.compare:
        from sim.study.figures import plot_comparison

        for path in shipped_params():
            runs = {}
            for name in DESIGNS:
                setup = Setup.fresh(path, name, plant="derived", loop="coupled",
                                    duration=args.duration)
                runs[name] = simulate(setup)
            print(plot_comparison(runs, load(path), args.out))
    return 0


def cmd_animate(args: argparse.Namespace) -> int:
    from sim.loop.simulate import Setup, simulate
    from sim.study.figures import animate

    _check_options(args)
    if args.out.suffix.lower() != ".gif":
        raise UsageError(f"--out {args.out}: the animation is a GIF (name it .gif)")
    checked_out_dir(args.out.parent, "--out", args.out)
    setup = Setup.fresh(args.params, args.design, plant=args.plant, duration=args.duration,
                        theta0_deg=args.theta0)
    p = setup.params
    result = simulate(setup)
    title = f"{p.stem}, {args.design} design, {args.plant} plant, coupled loop"
    try:
        print(animate(result, p, args.out, title))
    except OSError as exc:
        raise UsageError(f"--out {args.out}: cannot write ({exc.strerror})") from None
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from sim.study.sweep import CHUNK, robustness, sweep

    setup = _setup(args)
    if args.report and args.runs > CHUNK:
        raise UsageError(f"--runs {args.runs}: --report runs one batch per kind, at most {CHUNK}")
    if args.workers < 1:
        raise UsageError(f"--workers {args.workers}: must be at least 1")
    if args.report and (args.workers > 1 or args.scheduler):
        raise UsageError("--report runs one batch per kind in this process; --workers and "
                         "--scheduler split a plain sweep's chunks")
    if args.report:
        result = robustness(setup, args.runs, args.seed)
    else:
        result = sweep(setup, args.runs, args.seed, progress=progress_printer(),
                       workers=args.workers, scheduler=args.scheduler)
    if args.report and not args.json:
        _robustness_lines(result)
        return 0
    _emit({**result, "hardware": _hardware_json(setup)}, args.json)
    return 0


def _robustness_lines(result: dict[str, object]) -> None:
    """sweep --report as a table (the JSON has everything)."""
    print(f"{result['runs_per_kind']} runs per kind, {result['duration']} s from "
          f"{result['theta0_deg']} degrees")
    print(f"{'trouble':>18}  {'stands':>6}  {'falls (why)':<34}  steady tau rms p50 (N m)")
    for name, r in result["kinds"].items():
        falls = ", ".join(f"{n} {why}" for why, n in r["fall_reasons"].items() if n) or "-"
        tau = r["steady_tau_rms"]["p50"]
        print(f"{name:>18}  {r['success_rate']:>6.0%}  {falls:<34}  "
              f"{'-' if tau is None else f'{tau:.3g}'}")


def cmd_recoverable(args: argparse.Namespace) -> int:
    from sim.study.sweep import recoverable_tilt

    setup = _setup(args)
    progress_printer()(f"recoverable: one batch of {args.runs} runs, {setup.duration} s each")
    result = {"params": str(args.params), "design": args.design,
              **recoverable_tilt(setup, args.runs, args.largest), "hardware": _hardware_json(setup)}
    _emit(result, args.json)
    return 0


def cmd_margins(args: argparse.Namespace) -> int:
    from sim.loop.hardware import Hardware
    from sim.loop.simulate import Setup
    from sim.study.margins import margins

    setup = Setup.fresh(args.params, args.design)
    if args.imu:
        setup.hardware = Hardware.of(setup.params.replace(imu_model=args.imu))
    result = {"params": str(args.params), "design": args.design,
              **margins(setup, progress=progress_printer())}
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
    if "friction" in result:
        f = result["friction"]
        print(f"  the delay margin with cart_coulomb = 0 (not {f['cart_coulomb']} N): "
              f"{f['delay_steps_at_zero_friction']} samples; {f['note']}")
    for label, r in (("as designed (ideal hardware)", result["linear"]["as_designed"]),
                     ("at the file's [hardware]", result["linear"]["at_hardware"])):
        _print_linear(label, r)
    return 0


def _print_linear(label: str, r: dict) -> None:  # noqa: ANN001
    print(f"linearised coupled loop, {label}: {'stable' if r['stable'] else 'UNSTABLE'}, slowest "
          f"mode {r['slowest_mode_per_s']:.3g} 1/s ({r['slowest_mode_gains_held_per_s']:.3g} with the "
          f"adaptive gains held); left out: {r['left_out']}")
    if not r["stable"]:  # margins of an unstable loop say nothing
        print("  margins: none, the loop is unstable")
        return
    for name, m in r["loops"].items():
        low, high = m["gain_margin_db"]
        gm = f"{low:.3g}" if low is not None else "-inf"
        gm += f"/+{high:.3g}" if high is not None else "/+inf"
        pm = f"{m['phase_margin_deg']:.3g}" if m["phase_margin_deg"] is not None else "-"
        dm = f"{m['delay_margin_samples']:.3g}" if m["delay_margin_samples"] is not None else "-"
        print(f"  {name:>5} ({m['where']}): gain margin {gm} dB, phase margin {pm} deg, delay "
              f"margin {dm} samples, peak |S| {m['peak_S']:.3g}, |T| {m['peak_T']:.3g}, disk "
              f"+-{m['disk_gain_db']:.3g} dB / +-{m['disk_phase_deg']:.3g} deg")
    d = r["mimo_disk_margin"]
    print(f"  MIMO disk margin ({d['where']}): +-{d['disk_gain_db']:.3g} dB / "
          f"+-{d['disk_phase_deg']:.3g} deg; stable up to delay_steps = {r['delay_steps_stable_up_to']}")


def cmd_noise_study(args: argparse.Namespace) -> int:
    _check_options(args)
    from derive.params import load
    from sim.study.noise_study import Study, noise_study

    study = Study(params=load(args.params), design=args.design, duration=args.duration,
                  noise_theta_deg=args.noise_theta, noise_y=args.noise_y,
                  disturbance=args.disturbance, seed=args.seed)
    progress_printer()(f"noise-study: the robust and the plain law, {study.duration} s each, "
                       "in two processes")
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
    from sim.board.pil import pil

    folder = generated_folder(args.params, args.design)
    y_eq = record_of(folder).y_eq
    result = pil(folder, y_eq, BUILD_DIR / args.design / folder.name / "pil" / args.target,
                 target_name=args.target)
    _emit(result, args.json)
    return 0


HIL_DURATION_S, HIL_THETA0_DEG = 10.0, 2.0  # hil's run without a plan


def cmd_hil(args: argparse.Namespace) -> int:
    from derive.safety import ARM_THETA_DEG
    from sim.board.hil import Fault, hil
    from sim.loop.simulate import Setup

    _check_options(args)
    faults = tuple(Fault.parse(text) for text in args.fault or [])
    setup = Setup.fresh(args.params, args.design)
    plan = _read_plan(args.plan, setup.params) if args.plan is not None else None
    # with a plan, its run unless told: the whole plan, from the tilt it was checked from
    duration = args.duration if args.duration is not None else plan.duration if plan else HIL_DURATION_S
    theta0 = args.theta0 if args.theta0 is not None else plan.theta0_deg if plan else HIL_THETA0_DEG
    if not abs(theta0) < ARM_THETA_DEG:
        raise UsageError(f"--theta0 {theta0}: the board arms only below {ARM_THETA_DEG} "
                         "degrees (derive/safety.py), where the robot is held until it does")
    for f in faults:
        if f.t >= duration:
            raise UsageError(f"--fault {f.kind}@{f.t}: T must be inside the run (--duration {duration})")
    setup = replace(setup, duration=duration, theta0_deg=theta0)
    if args.log is not None and args.io != "uart":
        raise UsageError("--log: the telemetry log needs --io uart (the semihosting board "
                         "file sends no telemetry)")
    from codegen.firmware import build_id, default_board

    board = args.board if args.board is not None else default_board(args.target)
    if board is not None and not board.is_file():
        raise UsageError(f"--board {board}: no such board file")
    from sim.board.hil_uart import ParamWrite

    writes = tuple(ParamWrite.parse(text) for text in args.set or [])
    # one folder per build ID: two runs with two board files never share an image
    ident = build_id(setup.generated, board, args.target).hex()[:16]
    result = hil(setup, BUILD_DIR / args.design / setup.generated.name / "hil" / args.target / ident,
                 args.target, board, faults, io=args.io, log=args.log, param_writes=writes,
                 plan=plan)
    _emit({"params": str(args.params), "design": args.design, "duration": duration,
           "theta0_deg": theta0, **result}, args.json)
    return 0


def _add_sim_options(p: argparse.ArgumentParser) -> None:
    from sim.loop.mujoco_plant import FEET
    from sim.loop.simulate import LOOPS, PLANTS

    p.add_argument("--params", type=Path, required=True)
    add_design(p)
    p.add_argument("--plant", choices=PLANTS, default="derived")
    p.add_argument("--foot", choices=FEET, default="free",
                   help="the mujoco plant's foot: free on a floor with friction (default; a fall "
                        "is the foot rolled over) or pinned as the derived plant assumes")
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
    _add_imu(p)


def _add_imu(p: argparse.ArgumentParser) -> None:
    p.add_argument("--imu", choices=IMU_MODELS,
                   help="the simulated IMU (derive/imu.py): mpu6000, the board's MPU-6000 at its "
                        "mount height through the generated tilt filter, or white_tilt, the tilt "
                        "with white noise (default: the file's [imu] model)")


def register(sub: argparse._SubParsersAction, add) -> None:  # noqa: ANN001
    p = add(sub, "sil", cmd_sil, "run the generated C (host) and Python on one 10 s input sequence")
    p.add_argument("--params", type=Path, required=True)
    add_design(p)
    p.add_argument("--double", action="store_true", help="compare the double build of the C")
    p.add_argument("--json", action="store_true")

    p = add(sub, "simulate", cmd_simulate, "simulate a generated controller on a plant")
    _add_sim_options(p)
    p.add_argument("--json", action="store_true")
    p.add_argument("--series", action="store_true", help="add the time series to the JSON")
    p.add_argument("--plot", type=Path, help="write a PNG of the run into this folder")
    p.add_argument("--log", type=Path, metavar="FILE",
                   help="write the run's log (CSV: t, theta, y as measured, u_c, tau as "
                        "commanded; derive/contract.py LOG_COLUMNS)")

    p = add(sub, "experiment", cmd_experiment,
            "an identification experiment the controller carries out safely: a PRBS on the cart "
            "force (and the ankle torque) sized in simulation; the plan, or its simulated log")
    _add_sim_options(p)
    p.set_defaults(duration=60.0, theta0=0.5)
    p.add_argument("--out", type=Path, required=True, help="plan.json, or log.csv with --simulate")
    p.add_argument("--simulate", action="store_true",
                   help="run the plan on the simulated robot (--robot KEY=VALUE for another "
                        "robot than the file's) and write its log")
    p.add_argument("--plan", type=Path, help="run this plan instead of designing one")
    p.add_argument("--seed", type=int, default=1, help="the shift registers' start")
    p.add_argument("--json", action="store_true")

    p = add(sub, "figures", cmd_figures, "PNGs of every scenario, both loops, both plants")
    p.add_argument("--out", type=Path, required=True, help="folder for the PNGs")
    p.add_argument("--duration", type=float, default=10.0)
    add_design(p)
    p.add_argument("--compare", action="store_true",
                   help="also one figure per scenario with paper, corrected and ankle-assist "
                        "on the derived plant (coupled)")
    p.add_argument("--paper", action="store_true",
                   help="also the paper's Figs. 6-13 reproduced, beside the derived robot")

    p = add(sub, "pil", cmd_pil, "run the controller on a target processor under QEMU vs the "
            "host build")
    p.add_argument("--params", type=Path, default=Path("params/scenario1.toml"))
    add_design(p)
    add_target(p)
    p.add_argument("--json", action="store_true")

    from sim.board.hil import IOS

    p = add(sub, "hil", cmd_hil, "close the loop with the flight image under QEMU: the "
            "simulated robot (derived plant, [hardware]) in lockstep with the board")
    p.add_argument("--params", type=Path, required=True)
    add_design(p)
    add_target(p)
    p.add_argument("--duration", type=float,
                   help=f"s (default {HIL_DURATION_S:g}; with --plan, the plan's)")
    p.add_argument("--theta0", type=float,
                   help=f"initial tilt, degrees (default {HIL_THETA0_DEG:g}; with --plan, the tilt "
                        "the plan was checked from)")
    p.add_argument("--io", choices=IOS, default="semihosting",
                   help="semihosting (default): the HIL image, hal_sim.c in place of the board "
                        "file; uart: the flight image with the STM32F405 board file, the host on "
                        "USART1 (link frames) and USART2 (the wCK servo); twin: the flight image "
                        "on the register-level STM32F405 (sim/board/twin), its board file's SPI "
                        "IMU, TIM2 encoder, TIM3 PWM and direction pin, USARTs and IWDG driven "
                        "by the simulated robot")
    p.add_argument("--fault", action="append", metavar="KIND@T",
                   help="inject a fault at T s (repeatable): lost, nan, stuck, encoder, push; "
                        "late (semihosting); corrupt, drop, duplicate, servo-silent, servo-bad "
                        "(uart); push, who-am-i, spi-bitflip, imu-stuck, data-ready-missed, "
                        "encoder-glitch, servo-bus-silent, main-loop-stuck, tick-lost (twin)")
    p.add_argument("--board", type=Path,
                   help="the flight image's board file (default board/hal_board.c, as "
                        "balance flash; the target's start while there is none)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE@T",
                   help="--io uart: write a live parameter at T s (repeatable), sent as given: "
                        "the board checks its bounds and the table's CRC, and swaps it in at "
                        "the next tick; the host's comparison run swaps it at the same sample")
    p.add_argument("--log", type=Path, metavar="FILE",
                   help="--io uart: write the run's telemetry as CSV (the run log's columns "
                        "first, then the frame's others)")
    p.add_argument("--plan", type=Path, metavar="PLAN.json",
                   help="--io uart: send this experiment plan (balance experiment --out "
                        "plan.json) in the link's experiment frame; the board excites from its "
                        "first armed sample, and --log is the experiment's log")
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
    add_design(p)
    _add_imu(p)
    p.add_argument("--json", action="store_true")

    p = add(sub, "noise-study", cmd_noise_study,
            "long noisy coupled run: robust adaptive law against the plain Eq. 37 law")
    p.add_argument("--params", type=Path, default=Path("params/scenario1.toml"))
    p.add_argument("--design", choices=ADAPTIVE, default=ADAPTIVE[-1],
                   help=f"a design whose cart the MRAC drives, with the robust law (default {ADAPTIVE[-1]})")
    p.add_argument("--duration", type=float, default=600.0, help="s (default 600)")
    p.add_argument("--noise-theta", type=float, default=0.05, help="degrees, 1 sigma")
    p.add_argument("--noise-y", type=float, default=1e-4, help="m, 1 sigma")
    p.add_argument("--disturbance", type=float, default=0.2, help="constant cart force, N")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true")

    p = add(sub, "animate", cmd_animate,
            "GIF of a run in the frontal plane: leg, body, cart on its rail, ankle torque")
    p.add_argument("--params", type=Path, required=True)
    add_design(p)
    p.add_argument("--plant", choices=["paper", "derived"], default="derived")
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--theta0", type=float, default=2.0)
    p.add_argument("--out", type=Path, required=True, help="the GIF to write (name it .gif)")

    p = add(sub, "sweep", cmd_sweep, "Monte-Carlo runs around a parameter file (vectorised)")
    _add_sim_options(p)
    p.add_argument("--runs", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--report", action="store_true",
                   help="robustness report: one batch per kind of trouble (mass and friction "
                        "+-20%%, y_m error, noise, pushes, sampling jitter, all together)")
    p.add_argument("--workers", type=int, default=1,
                   help="run the chunks of 2000 runs in this many processes on this machine "
                        "(the same runs as one process)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the chunks on the Dask cluster whose scheduler is at ADDRESS "
                        "(tcp://host:8786; the workers need this checkout at the same path)")
    p.add_argument("--json", action="store_true")
