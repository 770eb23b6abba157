"""`balance flash`: the gate a controller passes before the probe programs it.

1 fresh      the generated controller is the parameter file's and today's (codegen/provenance.py)
2 board      the board file exists and is filled in (no FILL IN left), and, on a part with a
             twin (sim/board/twin), its image reads the IMU and the encoder and drives the
             motor's registers there
3 simulate   it stands on the file's [hardware] from 2 degrees and from 80 % of its
             recoverable tilt
4 margins    every [hardware] margin at least its GATE factor beyond the file's value
             (sim/study/margins.py), and the loop linearised at the file's [hardware] stable
             (sim/study/linear.py)
5 hil        the very image step 6 programs, the user's board file in it, stands 10 s from 2
             degrees on the register-level twin of its part, every sensor and actuator through
             the modelled registers; the sha256 of the image to program and of the one that
             ran. A target whose part has no twin is refused as unproven unless
             --unproven-board, and then runs the same objects with hal_sim.c under QEMU
6 flash      the image's build ID (its ELF note) is the checkout's; openocd programs and
             verifies it (skipped with --dry-run); with --port, the board's hello must then
             carry that build ID

Each step prints one line. A failed step refuses the design (exit 2). --force skips steps
3-5, and says so; steps 1 and 2 always run: a stale controller or an empty board file is
never what anyone means to flash.
"""

from __future__ import annotations

import argparse
import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from codegen.paths import BUILD_DIR
from codegen.provenance import repo_relative
from derive.errors import UserError

STEPS = ("fresh", "board", "simulate", "margins", "hil", "flash")
FORCE_SKIPS = ("simulate", "margins", "hil")
BOARD_PROBE_S = 0.05            # s held still after arming: the twin sees what the image drives
START_DEG = 2.0
RECOVERABLE_SHARE = 0.8
DURATION_S = 10.0


class GateRefused(UserError):
    """A gate step failed: the design is not flashed."""


@dataclass
class Gate:
    params: Path
    design: str
    target: str
    board: Path
    say: Callable[[str], None] = print
    generated: Path | None = None
    flight_elf: Path | None = None
    port: str | None = None
    force: bool = False
    root: Path | None = None  # where generated/ is (default: the checkout's)
    unproven_board: bool = False  # a target without a twin: step 5 on hal_sim.c, said so

    def line(self, step: str, text: str) -> None:
        self.say(f"[{STEPS.index(step) + 1}/{len(STEPS)}] {step}: {text}")

    def refuse(self, step: str, text: str) -> None:
        raise GateRefused(f"refused at step {STEPS.index(step) + 1} ({step}): {text}")

    def setup(self, theta0_deg: float = START_DEG):  # noqa: ANN201
        from derive.params import load
        from sim.loop.simulate import Setup

        return Setup(params=load(self.params), generated=self.generated, duration=DURATION_S,
                     theta0_deg=theta0_deg)

    def build_dir(self) -> Path:
        """Where the gate builds: one folder per build ID, so that two board files (two
        gates at once) never write the same image."""
        from codegen.firmware import build_id

        ident = build_id(self.generated, self.board, self.target).hex()[:16]
        return BUILD_DIR / self.design / self.generated.name / "flash" / self.target / ident

    def fresh(self) -> None:
        from codegen.outputs import generated_folder
        from codegen.provenance import committed_producer

        self.generated = (generated_folder(self.params, self.design) if self.root is None
                          else generated_folder(self.params, self.design, self.root))
        self.line("fresh", f"{self.generated.relative_to(self.generated.parents[1])} was generated "
                           f"from {self.params} as it is, by producer "
                           f"{committed_producer(self.design)[:16]}")

    def board_file(self) -> None:
        from codegen.firmware import board_status

        state = board_status(self.board)
        if state == "missing":
            self.refuse("board", f"{repo_relative(self.board)}: no such board file (`balance firmware "
                                 f"--init-board {self.board}` writes the starting point)")
        if state != "filled in":
            self.refuse("board", f"{repo_relative(self.board)} is {state}: fill it in (README, "
                                 "Put it on your robot, step 6)")
        from sim.board.twin.machine import TWINS

        if self.target not in TWINS:
            self.line("board", f"{repo_relative(self.board)} is filled in (target {self.target} has "
                               "no twin: what it drives is not checked)")
            return
        touched = self._twin_drives()
        silent = [what for what, done in touched.items() if not done]
        if silent:
            self.refuse("board", f"{repo_relative(self.board)} is filled in, but its image never "
                                 f"{_never(silent)} in the twin: it drives no robot")
        self.line("board", f"{repo_relative(self.board)} is filled in; in the twin its image reads "
                           "the IMU (SPI1) and the encoder (TIM2) and drives the motor (TIM3, "
                           "direction pin)")

    def _twin_drives(self) -> dict[str, bool]:
        """Boot the flight image on the twin and hold the robot still for a few ticks."""
        from dataclasses import replace

        from codegen.firmware import build
        from sim.board.twin.core import TwinFault
        from sim.board.twin.link import TwinLink
        from sim.loop.simulate import simulate

        out = self.build_dir() / "flight"
        image = build(self.generated, out, "flight", self.target, self.board)
        setup = self.setup()
        try:
            link = TwinLink(image, setup.params.Ts, probe=True)
            simulate(replace(setup, duration=BOARD_PROBE_S, runs=1, external=link))
        except TwinFault as e:
            self.refuse("board", f"{repo_relative(self.board)}: its image does not run in the twin: {e}")
        return link.touched()

    def simulate(self) -> None:
        from sim.loop.simulate import simulate, summary
        from sim.study.sweep import recoverable_tilt

        recoverable = recoverable_tilt(self.setup())["recoverable_tilt_deg"]
        starts = (START_DEG, RECOVERABLE_SHARE * recoverable)
        for theta0 in starts:
            s = summary(simulate(self.setup(theta0)), 0, theta0)
            if s["fell"]:
                self.refuse("simulate", f"falls from {theta0:.3g} degrees at t = {s['t_fall']:.3g} s "
                                        f"({s['fall_reason']}), derived plant, coupled loop, the "
                                        f"file's [hardware]")
        self.line("simulate", f"stands {DURATION_S:g} s from {starts[0]:g} degrees and from "
                              f"{starts[1]:.3g} degrees ({RECOVERABLE_SHARE:.0%} of the recoverable "
                              f"{recoverable:.3g}), the file's [hardware]")

    def margins(self) -> None:
        from sim.study.margins import IMU_SEARCH, gate_required, gate_shortfalls, margins

        result = margins(self.setup())
        short = gate_shortfalls(result)
        if short:
            self.refuse("margins", "short of the gate's factors (sim/study/margins.py GATE): "
                        + ", ".join(short))
        tables = "[hardware] and [imu]" if set(result["margins"]) & set(IMU_SEARCH) else "[hardware]"
        self.line("margins", f"all {len(result['margins'])} {tables} keys at least their factor "
                             "beyond the file's values (delay_steps "
                             f"{result['margins']['delay_steps']:g} >= "
                             f"{gate_required('delay_steps', result['defaults']['delay_steps']):g}, ...); "
                             "the linearised loop is stable at them (slowest mode "
                             f"{result['linear']['at_hardware']['slowest_mode_per_s']:.3g} 1/s)")

    def hil(self) -> None:
        """On a part with a twin, the very image to program on it, the board file's drivers
        in the loop; else (with --unproven-board) the same objects with hal_sim.c for the
        board file, under QEMU over semihosting."""
        from sim.board.hil import hil
        from sim.board.twin.core import TwinFault
        from sim.board.twin.machine import TWINS

        out = self.build_dir()
        twin = self.target in TWINS
        if not twin and not self.unproven_board:
            self.refuse("hil", f"target {self.target} has no twin, so {repo_relative(self.board)} "
                               "is unproven: nothing runs its drivers (--unproven-board runs the "
                               "controller under QEMU with hal_sim.c and flashes it anyway)")
        where = "in the twin" if twin else "under QEMU"
        try:
            r = hil(self.setup(), out, self.target, self.board, io="twin" if twin else "semihosting")
        except TwinFault as e:
            self.refuse("hil", f"the flight image with {repo_relative(self.board)} does not run in "
                               f"the twin: {e}")
        if r["fell"] or r["nonzero_commands_after_cut_off"] or r["nan_commands"]:
            self.refuse("hil", f"the image falls {where} at t = {r['t_fall']} s ({r['fall_reason']}; "
                               f"board status {', '.join(r['status_final']) or 'none'})")
        self.flight_elf = Path(r["flight_elf"])
        programmed = r["sha256"]["flight_bin"][:16]
        if twin:
            ran = (f"image that ran sha256 {programmed} (the flight image itself on the "
                   f"{self.target} twin, its drivers on the modelled registers)")
        else:
            ran = (f"image that ran sha256 {r['sha256']['hil_bin'][:16]} (the same objects, with "
                   "hal_sim.c for the board file; the board file is unproven, --unproven-board)")
        self.line("hil", f"stands {DURATION_S:g} s from {START_DEG:g} degrees {where} "
                         f"({self.target}, armed after {r['arming_samples'] + 1} samples); image "
                         f"to program sha256 {programmed}, {ran}")

    def build_only(self) -> None:
        from codegen.firmware import build

        out = self.build_dir() / "flight"
        self.flight_elf = build(self.generated, out, "flight", self.target, self.board).elf

    def flash(self, dry_run: bool) -> None:
        from codegen.firmware import build_id, elf_build_id, program

        image = self.flight_elf.with_suffix(".bin")
        digest = hashlib.sha256(image.read_bytes()).hexdigest()
        ident = build_id(self.generated, self.board, self.target)
        if elf_build_id(self.flight_elf) != ident:
            self.refuse("flash", f"{repo_relative(self.flight_elf)} carries build ID "
                                 f"{elf_build_id(self.flight_elf).hex() or 'none'}, not this "
                                 f"checkout's {ident.hex()}: a stale image")
        if dry_run:
            self.line("flash", f"--dry-run: would program {repo_relative(self.flight_elf)} "
                               f"(sha256 {digest[:16]}, build ID {ident.hex()})")
        else:
            said = program(self.flight_elf, self.target)
            self.line("flash", f"programmed and verified {repo_relative(self.flight_elf)} "
                               f"(sha256 {digest[:16]}, build ID {ident.hex()}): {said}")
        if self.port is not None:
            self.verify_board(ident)

    def verify_board(self, ident: bytes) -> None:
        from sim.board.telemetry import board_build_id

        found = board_build_id(self.port)
        if found == ident:
            self.line("flash", f"the board on {self.port} says build ID {ident.hex()}: this checkout's")
        elif self.force:
            self.line("flash", f"the board on {self.port} says build ID "
                               f"{found.hex() if found else 'nothing'}, not {ident.hex()} (--force)")
        else:
            self.refuse("flash", f"the board on {self.port} says build ID "
                                 f"{found.hex() if found else 'nothing (no hello)'}, not this "
                                 f"checkout's {ident.hex()}")


def _never(silent: list[str]) -> str:
    verbs = {"imu": "reads the IMU (SPI1 DR)", "encoder": "reads the encoder (TIM2 CNT)",
             "motor": "drives the motor (TIM3 CCR1 and the direction pin)"}
    return " or ".join(verbs[s] for s in silent)


def run(gate: Gate, dry_run: bool = False, force: bool = False) -> None:
    """The gate's steps in order; GateRefused at the first that fails."""
    gate.fresh()
    gate.board_file()
    if force:
        for step in FORCE_SKIPS:
            gate.line(step, "SKIPPED (--force)")
        gate.build_only()
    else:
        gate.simulate()
        gate.margins()
        gate.hil()
    gate.flash(dry_run)


def cmd_flash(args: argparse.Namespace) -> int:
    from codegen.firmware import tool

    tool("gcc")
    run(Gate(args.params, args.design, args.target, args.board, port=args.port, force=args.force,
             unproven_board=args.unproven_board), args.dry_run, args.force)
    return 0


def register(sub: argparse._SubParsersAction, add) -> None:  # noqa: ANN001
    from balance.codegen_commands import add_design, add_target
    from codegen.paths import BOARD_FILE

    p = add(sub, "flash", cmd_flash, "prove a controller (fresh, board file, simulate, margins, "
            "HIL), then program and verify it with openocd")
    p.add_argument("--params", type=Path, required=True)
    add_design(p)
    add_target(p)
    p.add_argument("--board", type=Path, default=BOARD_FILE,
                   help="your board file (default board/hal_board.c)")
    p.add_argument("--dry-run", action="store_true", help="run the gate, stop before the probe")
    p.add_argument("--port", help="the board's serial link (a device, a pty or socket://HOST:PORT): "
                   "after programming, its hello must carry the image's build ID")
    p.add_argument("--unproven-board", action="store_true",
                   help="a target whose part has no twin: flash a board file nothing has run "
                        "(step 5 runs the controller with hal_sim.c under QEMU instead)")
    p.add_argument("--force", action="store_true",
                   help=f"skip the proving steps ({', '.join(FORCE_SKIPS)}); fresh and board always run")

