"""Hardware in the loop, emulated: the flight image balances the simulated robot.

The image is the one `balance firmware` builds (start-up, main.c's SysTick loop,
balance_step, the HAL interface, the linker script) with the simulation board file
codegen/firmware_src/hal_sim.c in place of the user's. It runs under qemu-system-arm with
-icount (virtual time from the instruction count, idle time skipped), so a tick costs no
wall time. Every tick it blocks for a sensor frame and answers with an actuator frame
through two named pipes, and the host's coupled loop (sim/loop/simulate.py: the derived plant
and the [hardware] models) advances one sample per exchange, in lockstep.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import select
import struct
import subprocess
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from codegen.firmware import DEFAULT_TARGET, Image, build, controller_functions
from codegen.outputs import record_of
from derive.contract import INPUT_NAMES, OUTPUT_NAMES, OUTPUTS
from derive.errors import ToolFailure, UsageError
from derive.safety import OVERRUN_SHIFT, SUPERVISOR_BIT, decode, overruns, safety_constants
from sim.board.hil_faults import (  # noqa: F401 (sim.board.hil.Fault and FAULTS, as before)
    ARMING_LIMIT,
    ENCODER_JUMP_M,
    FAULTS,
    LOST_FRAMES,
    PUSH,
    TILT_FAULTS,
    TWIN_FAULTS,
    TWIN_PLANT_FAULTS,
    WIRE_FAULTS,
    Fault,
    hold_until_armed,
    sensor_values,
)
from sim.board.pil import qemu_command
from sim.ident.experiment import frame_fields
from sim.loop.controllers import CController
from sim.loop.hardware import Servo
from sim.loop.simulate import HostC, RetunedC, Setup, simulate, summary

# The frames hal_sim.c exchanges, from the I/O contract: the inputs in their order, the
# host's fault flags and the IMU's counts (read with FRAME_IMU); the commands main.c hands the
# HAL (u_c, tau), the status word and the tilt and rate the controller read, little-endian.
IMU_COUNTS = ("accel_y", "accel_z", "gyro_x", "reserved")
SENSOR_FIELDS = (*INPUT_NAMES, "flags", *IMU_COUNTS)
ACTUATOR_FIELDS = ("u_c", "tau", "status", "theta", "theta_dot")
_CODES = {name: "f" if kind == "real" else "I" for name, kind, *_ in OUTPUTS} | {"theta": "f",
                                                                               "theta_dot": "f"}
SENSOR_FRAME = struct.Struct("<" + "f" * len(INPUT_NAMES) + "I" + "h" * len(IMU_COUNTS))
FRAME_LOST, FRAME_LATE, FRAME_IMU = 0x1, 0x2, 0x4  # hal_sim.c
ACTUATOR_FRAME = struct.Struct("<" + "".join(_CODES[name] for name in ACTUATOR_FIELDS))
REPLY_TIMEOUT_S = 20.0
ICOUNT = ["-icount", "shift=0,align=off,sleep=off"]


class HilFailure(ToolFailure):
    """The image under QEMU stopped answering or ended with an error."""


AFTER_FALL_S = 0.3  # a fallen run goes on this long: what the board did after the fall


class HilLink:
    """The image under QEMU as a controller of one run: step() sends a sensor frame and
    returns the outputs the actuator frame carries (the others do not leave the board: NaN).

    Before the first sample the robot is held still on its initial state, as on a stand,
    and the same frame is sent until the board arms; the first armed sample is the run's
    sample 0. Faults (sensor-side) are applied to the frames from their time on."""

    def __init__(self, image: Image, workdir: Path, count_instructions: bool = True,
                 faults: tuple[Fault, ...] = (), Ts: float = 0.01, arm_samples: int = 1,
                 filters_imu: bool = False) -> None:
        self.workdir = workdir
        self.filters_imu = filters_imu  # step_imu: the image filters the IMU's counts itself
        self.counts: tuple[int, int, int] | None = None
        self.last: dict[str, float] = {}
        for name in ("hil_in", "hil_out"):
            os.mkfifo(workdir / name)
        self.rx = os.open(workdir / "hil_out", os.O_RDONLY | os.O_NONBLOCK)
        self.tx = os.open(workdir / "hil_in", os.O_RDWR)  # never blocks; the image reads it
        extra = list(ICOUNT)
        if count_instructions:
            ranges = ",".join(f"{hex(a & ~1)}+{hex(n)}" for a, n in controller_functions(image).values())
            extra += ["-singlestep", "-d", "exec,nochain", "-dfilter", ranges, "-D", "exec.log"]
        self.proc = subprocess.Popen(qemu_command(image, extra), cwd=workdir,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self.steps = 0
        self.faults, self.Ts, self.arm_samples = faults, Ts, arm_samples
        self.arming_samples = 0
        self.disarmed_commands = 0.0  # the largest |u_c| + |tau| the board sent before arming
        self.stuck_imu: tuple[float, float] | None = None
        self.record: dict[str, list] = {"u_c": [], "tau": [], "status": []}

    def _frame(self, k: int, *inputs: float) -> tuple[float, ...]:
        flags = 0
        for f in self.faults:
            k0 = int(round(f.t / self.Ts))
            if f.kind == "lost" and k0 <= k < k0 + LOST_FRAMES:
                flags |= FRAME_LOST
            elif f.kind == "late" and k == k0:
                flags |= FRAME_LATE
        values, self.stuck_imu = sensor_values(self.faults, self.Ts, k, self.stuck_imu, *inputs)
        if self.counts is None:
            return (*values, flags, 0, 0, 0, 0)
        return (*values, flags | FRAME_IMU, *self.counts, 0)

    def _exchange(self, frame: tuple[float, ...]) -> dict[str, float]:
        os.write(self.tx, SENSOR_FRAME.pack(*frame))
        return dict(zip(ACTUATOR_FIELDS, ACTUATOR_FRAME.unpack(self._read(ACTUATOR_FRAME.size)),
                        strict=True))

    def _arm(self, frame: tuple[float, ...]) -> dict[str, float]:
        """Hold the robot still and repeat the first frame until the board arms."""
        reply, armed = hold_until_armed(self, lambda: self._exchange(frame),
                                        ARMING_LIMIT * self.arm_samples)
        if armed:
            return reply
        raise HilFailure(f"the board did not arm within {ARMING_LIMIT * self.arm_samples} samples "
                         f"held at theta = {frame[0]:.4g} rad, y = {frame[1]:.4g} m (status "
                         f"{', '.join(decode(int(reply['status'])))})")

    def step(self, *inputs):  # noqa: ANN002, ANN201
        frame = self._frame(self.steps, *(float(x[0]) for x in inputs))
        reply = self._arm(frame) if self.steps == 0 else self._exchange(frame)
        for name in self.record:
            self.record[name].append(reply[name])
        self.steps += 1
        self.last = reply
        return tuple(np.array([float(reply.get(name, np.nan))]) for name in OUTPUT_NAMES)

    def step_imu(self, readings: tuple[np.ndarray, ...], y, y_dot):  # noqa: ANN001, ANN201
        """step() with the IMU's counts (accel_y, accel_z, gyro_x) in place of the tilt and its
        rate: the image's generated filter turns them into what the controller reads."""
        self.counts = tuple(int(np.asarray(r).ravel()[0]) for r in readings)
        return self.step(np.array([0.0]), y, y_dot, np.array([0.0]))

    @property
    def sent_imu(self) -> bool:
        return self.counts is not None

    def measured(self) -> tuple[np.ndarray, np.ndarray]:
        """The tilt and rate the image's filter gave this sample (its actuator frame)."""
        return np.array([float(self.last["theta"])]), np.array([float(self.last["theta_dot"])])

    def gains(self) -> np.ndarray:
        return np.full((1, 3), np.nan)  # the adaptive gains stay on the board

    def _read(self, size: int) -> bytes:
        data = b""
        deadline = time.monotonic() + REPLY_TIMEOUT_S
        while len(data) < size:
            if self.proc.poll() is not None:
                raise HilFailure(f"QEMU ended (status {self.proc.returncode}) at step {self.steps}: "
                                 f"{self.proc.stderr.read().decode(errors='replace')[:300]}")
            left = deadline - time.monotonic()
            if left <= 0:
                raise HilFailure(f"no actuator frame within {REPLY_TIMEOUT_S:.0f} s at step "
                                 f"{self.steps}")
            ready, _, _ = select.select([self.rx], [], [], min(left, 0.5))
            if ready:
                with contextlib.suppress(BlockingIOError):
                    data += os.read(self.rx, size - len(data))
        return data

    def close(self) -> int:
        """End the run (the image sees the end of hil_in and exits); QEMU's status."""
        os.close(self.tx)
        try:
            status = self.proc.wait(timeout=REPLY_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            status = self.proc.wait()
        os.close(self.rx)
        return status

    def instructions(self) -> int:
        log = self.workdir / "exec.log"
        if not log.exists():
            return 0
        with log.open() as fh:
            return sum(1 for line in fh if line.startswith("Trace"))


def _first_difference(apart: np.ndarray, result, host) -> dict[str, object] | None:  # noqa: ANN001
    """Where the board's run leaves the host's, and what each controller commanded there:
    equal commands point at the plant exchange, different ones at the controller."""
    if apart.size == 0:
        return None
    k = int(apart[0])
    return {"sample": k, "t": float(result.t[k]), "theta_hil": float(result.theta[k, 0]),
            "theta_sim": float(host.theta[k, 0]),
            "u_c_before": [float(result.u_c[k - 1, 0]), float(host.u_c[k - 1, 0])] if k else None,
            "tau_before": [float(result.tau[k - 1, 0]), float(host.tau[k - 1, 0])] if k else None}


def object_comparison(flight: Image, hil: Image) -> dict[str, list[str]]:
    """Which object files of the two images are byte-identical and which differ."""
    same, differ = [], []
    for (source, a), (other, b) in zip(flight.objects.items(), hil.objects.items(), strict=True):
        if source == other and a.read_bytes() == b.read_bytes():
            same.append(a.name)
        else:
            differ.append(f"{a.name} (flight) / {b.name} (hil)")
    return {"identical_objects": same, "differing_objects": differ,
            "linker_script_identical": (flight.elf.parent / "linker.ld").read_text()
            == (hil.elf.parent / "linker.ld").read_text()}


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def fault_outcome(fault: Fault, record: dict[str, list], Ts: float, fell: bool) -> dict[str, object]:
    """What the board did from a fault's time on: its status bits, whether and how fast both
    commands went to zero, whether it cut off, and whether it recovered (drives again at the
    end, not cut off)."""
    k0 = int(round(fault.t / Ts))
    status = [int(x) for x in record["status"][k0:]]
    u_c, tau = np.asarray(record["u_c"][k0:]), np.asarray(record["tau"][k0:])
    zero = np.flatnonzero((u_c == 0.0) & (tau == 0.0))
    cut_at = np.flatnonzero([bool(w & SUPERVISOR_BIT["CUT_OFF"]) for w in status])
    bits = 0
    for word in status:
        bits |= word & ~(0xFF << OVERRUN_SHIFT)
    cut = SUPERVISOR_BIT["CUT_OFF"]
    cut_off = bool(status) and bool(status[-1] & cut)
    return {"fault": fault.kind, "t": fault.t, "what": FAULTS[fault.kind],
            "status_bits": decode(bits), "actuators_zero": bool(zero.size),
            "samples_to_safe": int(zero[0]) if zero.size else None,
            "t_cut_off": round((k0 + int(cut_at[0])) * Ts, 9) if cut_at.size else None,
            "cut_off": cut_off, "overruns": overruns(status[-1]) if status else 0,
            "recovered": bool(status) and not cut_off and not fell
            and bool(u_c[-1] != 0.0 or tau[-1] != 0.0),
            "fell": fell}


def _controller_steps(record: dict[str, list]) -> int:
    """The samples the board ran balance_step on: every one up to and including the cut-off
    (the supervisor decides after the step), none after it."""
    cut = [bool(int(x) & SUPERVISOR_BIT["CUT_OFF"]) for x in record["status"]]
    return cut.index(True) + 1 if True in cut else len(cut)


def _safety_record(record: dict[str, list]) -> dict[str, int]:
    """The board never commands NaN, and commands nothing once cut off."""
    u_c, tau = np.asarray(record["u_c"]), np.asarray(record["tau"])
    cut = np.array([bool(int(x) & SUPERVISOR_BIT["CUT_OFF"]) for x in record["status"]], dtype=bool)
    after = np.maximum.accumulate(cut) if cut.size else cut
    return {"nan_commands": int(np.sum(~np.isfinite(u_c)) + np.sum(~np.isfinite(tau))),
            "nonzero_commands_after_cut_off": int(np.sum(after & ((u_c != 0.0) | (tau != 0.0))))}


SEMIHOSTING_ONLY = ("late",)  # a frame held past the tick: hal_sim.c's flag, no byte on a wire


@dataclass
class Run:
    """One HIL run as the link that carries it sees it (LINKS)."""

    setup: Setup
    target: str
    board: Path
    flight: Image
    image: Image              # the image that runs: the flight image, or the HIL image
    faults: tuple[Fault, ...]
    arm: int
    workdir: Path
    param_writes: tuple = ()
    plan: object = None
    log: Path | None = None

    @property
    def sensor_faults(self) -> tuple[Fault, ...]:
        return tuple(f for f in self.faults if f.kind != "push")

    @property
    def filters_imu(self) -> bool:
        """The board filters the IMU's counts itself unless a fault is one of the filtered tilt."""
        return not any(f.kind in TILT_FAULTS for f in self.sensor_faults)


class Semihosting:
    """The HIL image (the flight image's objects with hal_sim.c for the board file) under
    QEMU, its frames over semihosted named pipes."""

    image = "hil"
    link_frames = False       # no live parameters, no experiment plans
    faults = tuple(k for k in FAULTS if k not in WIRE_FAULTS and k not in TWIN_FAULTS)

    def usable(self, target_name: str) -> str | None:
        return None

    def open(self, run: Run):  # noqa: ANN201
        return HilLink(run.image, run.workdir, count_instructions=not run.faults,
                       faults=run.sensor_faults, Ts=run.setup.params.Ts, arm_samples=run.arm,
                       filters_imu=run.filters_imu)

    def outcome(self, run: Run, link, executed: int, wall: float) -> dict[str, object]:  # noqa: ANN001
        return {"instructions_per_step": executed / max(_controller_steps(link.record), 1)
                if not run.faults else None,
                "sha256": {"flight_bin": _sha256(run.flight.bin), "hil_bin": _sha256(run.image.bin)},
                **object_comparison(run.flight, run.image)}


class Uart:
    """The flight image under QEMU's netduinoplus2, the host on its USART1 and USART2."""

    image = "flight"
    link_frames = True
    faults = tuple(k for k in FAULTS if k not in SEMIHOSTING_ONLY and k not in TWIN_FAULTS)

    def usable(self, target_name: str) -> str | None:
        from codegen.firmware import board_dir

        if board_dir(target_name) is None:
            return (f"target {target_name} has no board support package; the cortex-m4f "
                    "(STM32F405) has")
        return None

    def open(self, run: Run):  # noqa: ANN201
        from sim.board.hil_uart import UartLink, board_servo

        p = run.setup.params
        tunables = [dict(t) for t in record_of(run.setup.generated).tunables]
        plan = None if run.plan is None else frame_fields(run.plan, (p.y_min, p.y_max))
        return UartLink(run.image, run.workdir, faults=run.sensor_faults, Ts=p.Ts,
                        arm_samples=run.arm, tunables=tunables, param_writes=run.param_writes,
                        experiment=plan, servo=Servo.of(p), filters_imu=run.filters_imu,
                        board_constants=board_servo(run.board))

    def outcome(self, run: Run, link, executed: int, wall: float) -> dict[str, object]:  # noqa: ANN001
        Ts = run.setup.params.Ts
        servo_match = _servo_positions_match(link, Ts)
        if link.servo_commands and not servo_match:
            raise HilFailure("the board's wCK commands are not the counts its own telemetry asks "
                             f"for with the servo numbers {run.board.name} defines "
                             "(SERVO_CENTRE_COUNT, SERVO_RESOLUTION_RAD, SERVO_STIFFNESS_NM_PER_RAD)")
        out = {"sensor_frames": "sensors_imu" if link.sent_imu else "sensors",
               "hello": link.hello, "link_counters": link.counters(),
               "param_writes": link.param_outcomes(), "servo_commands": len(link.servo_commands),
               "servo_positions_match": servo_match, **_flight_numbers(run.flight)}
        if run.log is not None:
            from sim.board.telemetry import rows, write

            first = link.arming_telemetry
            frames = link.telemetry[first:first + link.steps]
            write(run.log, rows(frames, (k * Ts for k in range(len(frames)))))
            out["log"] = str(run.log)
        return out


class Twin:
    """The flight image on the register-level twin of its part (sim/board/twin): every
    sensor and actuator through the modelled registers."""

    image = "flight"
    link_frames = False
    faults = (*TWIN_FAULTS, *TWIN_PLANT_FAULTS)

    def usable(self, target_name: str) -> str | None:
        from sim.board.twin.machine import TWINS

        return None if target_name in TWINS else (f"target {target_name} has no twin; the "
                                                  "cortex-m4f (STM32F405) has")

    def open(self, run: Run):  # noqa: ANN201
        from sim.board.twin.link import TwinLink
        from sim.board.twin.machine import TWINS, Wiring
        from sim.loop.hardware import Hardware

        p = run.setup.params
        if Hardware.of(p).imu is None or run.setup.noise_theta_deg:
            raise UsageError("--io twin: the twin's board reads the MPU-6000's registers: the "
                             "parameter file's [imu] model must be mpu6000, without --noise-theta")
        if not p.encoder_resolution > 0:
            raise UsageError("--io twin: the twin's encoder counts the cart in [hardware] "
                             "encoder_resolution's steps, and the file's is 0")
        return TwinLink(run.image, p.Ts, arm_samples=run.arm, servo=Servo.of(p),
                        faults=run.sensor_faults, part=TWINS[run.target],
                        wiring=Wiring(encoder_m_per_count=p.encoder_resolution))

    def outcome(self, run: Run, link, executed: int, wall: float) -> dict[str, object]:  # noqa: ANN001
        from sim.board.telemetry import board_status_names

        last = link.telemetry[-1] if link.telemetry else {}
        return {"hello": {"build_id": bytes(link.hello["build_id"]).hex(),
                          "core_clock_hz": link.hello["core_clock_hz"]},
                "board_status_final": board_status_names(int(last.get("board_status", 0))),
                "twin": link.report(wall) | {"commands_vs_host_c": link.board_commands(run.setup.generated)},
                "servo_commands": len(link.servo_commands), **_flight_numbers(run.flight)}


LINKS = {"semihosting": Semihosting(), "uart": Uart(), "twin": Twin()}
IOS = tuple(LINKS)


def _flight_numbers(flight: Image) -> dict[str, object]:
    return {"sha256": {"flight_bin": _sha256(flight.bin)},
            "flash_bytes": flight.text + flight.data, "ram_bytes": flight.data + flight.bss}


def _check(kind, io: str, target_name: str, faults: tuple[Fault, ...], param_writes: tuple,  # noqa: ANN001
           plan: object) -> None:
    """What a link cannot carry: its target, others' faults, link frames without a link."""
    for f in faults:
        if f.kind not in kind.faults:
            where = next(name for name, other in LINKS.items() if f.kind in other.faults)
            raise UsageError(f"--fault {f.kind}: not with --io {io} (--io {where} has it)")
    if param_writes and not kind.link_frames:
        raise UsageError("--set: live parameters travel on the link: needs --io uart")
    if plan is not None and not kind.link_frames:
        raise UsageError("--plan: the experiment plan travels on the link: needs --io uart")
    if plan is not None and param_writes:
        raise UsageError("--plan and --set: one at a time (the host's run models either)")
    unusable = kind.usable(target_name)
    if unusable:
        raise UsageError(f"--io {io}: {unusable}")


def hil(setup: Setup, build_dir: Path, target_name: str = DEFAULT_TARGET,
        board: Path | None = None, faults: tuple[Fault, ...] = (), io: str = "semihosting",
        log: Path | None = None, param_writes: tuple = (), plan=None,  # noqa: ANN001
        keep: list | None = None) -> dict[str, object]:
    """One coupled run of `setup` with the board as the controller, and the same run with
    the host build of the C (balance simulate --controller c) to compare against, up to the
    first sensor fault or the fall. The link (LINKS) says how the board runs: "semihosting",
    the HIL image (the flight image with hal_sim.c); "uart", the flight image itself, its
    board file talking over USART1 and USART2; "twin", the flight image on the register-level
    twin. A push is applied to the plant; the other faults to what the link carries. A
    fallen run goes on for AFTER_FALL_S, so the JSON shows the board's cut-off. With an
    experiment `plan` (sim/ident/experiment.py, io "uart") the board runs the plan's
    excitation from its first armed sample, and the host's run adds the same excitation to
    the host build of the C. `keep` gets the link, for a caller that reads it after the run."""
    from codegen.firmware import board_start

    kind = LINKS[io]
    _check(kind, io, target_name, faults, param_writes, plan)
    pushes = [f for f in faults if f.kind == "push"]
    if pushes:
        setup = replace(setup, pushes=np.array([[pushes[0].t, *PUSH]]))
    setup = replace(setup, after_fall=AFTER_FALL_S)
    board = board or board_start(target_name)
    flight = build(setup.generated, build_dir / "flight", "flight", target_name, board)
    image = flight if kind.image == "flight" else build(setup.generated, build_dir / kind.image,
                                                        kind.image, target_name, board)
    arm = int(safety_constants(setup.params)["arm_samples"])
    with tempfile.TemporaryDirectory(prefix="balance-hil-run-") as tmp:
        run = Run(setup, target_name, board, flight, image, faults, arm, Path(tmp), param_writes,
                  plan, log)
        link = kind.open(run)
        if keep is not None:
            keep.append(link)
        start = time.perf_counter()
        try:
            result = simulate(replace(setup, runs=1, external=link))
        finally:
            status = link.close()
        wall = time.perf_counter() - start
        executed = link.instructions()
    if status != 0:
        raise HilFailure(f"{image.elf.name}: QEMU exit status {status} after {link.steps} steps")
    params = link.param_outcomes() if kind.link_frames else []
    swaps = [(w["swap_sample"], w["name"], w["value"]) for w in params if w["swap_sample"] is not None]
    # the host runs the C with the board's live parameter swaps, at the same samples
    host_controller = _host_controller(setup, swaps, plan)
    preroll = link.arming_samples if link.sent_imu else 0
    host = simulate(replace(setup, runs=1, external=host_controller, imu_preroll=preroll))
    Ts = setup.params.Ts
    ends = [int(round(f.t / Ts)) for f in run.sensor_faults]  # the host sees no sensor fault
    ends += [int(round(t / Ts)) for t in (host.t_fall[0], result.t_fall[0]) if not np.isnan(t)]
    n = min(len(result.theta), len(host.theta), link.steps, *ends)
    apart = np.flatnonzero(result.theta[:n, 0] != host.theta[:n, 0])
    s = summary(result, 0, setup.theta0_deg)
    last = int(link.record["status"][-1]) if link.steps else 0
    out = {
        "io": io, "board_filters_imu": link.sent_imu,
        "fell": s["fell"], "t_fall": s["t_fall"], "fall_reason": s["fall_reason"],
        "theta_final": s["theta_final"], "settling_time": s["settling_time"],
        "steps": link.steps, "arming_samples": link.arming_samples,
        "max_command_before_arming": link.disarmed_commands,
        "status_final": decode(last), "overruns": overruns(last),
        **_safety_record(link.record),
        "faults": [fault_outcome(f, link.record, setup.params.Ts, s["fell"]) for f in faults],
        "compared_samples": n,
        "max_abs_diff_vs_sim": float(np.abs(result.theta[:n, 0] - host.theta[:n, 0]).max()) if n else 0.0,
        "sim_t_fall": None if np.isnan(host.t_fall[0]) else float(host.t_fall[0]),
        "first_differing_sample": _first_difference(apart, result, host),
        "elf": str(image.elf), "flight_elf": str(flight.elf), "target": target_name,
        "build_id": flight.build_id.hex(), "wall_s": wall,
    }
    if plan is not None:
        out["experiment"] = _experiment_outcome(link, host_controller.stopped_at)
    return out | kind.outcome(run, link, executed, wall)


def _host_controller(setup: Setup, swaps: list[tuple[int, str, float]], plan):  # noqa: ANN001, ANN202
    """The host build of the C as the board runs it: with the live parameter swaps at the
    board's samples, or with the experiment's excitation in float32 as experiment.c adds it."""
    if plan is None:
        return RetunedC(setup.generated, swaps)
    from sim.ident.experiment import ExcitedController, tau_bound

    p = setup.params
    return ExcitedController(setup.generated, plan, p.F_max, tau_bound(setup), (p.y_min, p.y_max),
                             inner=HostC(CController(setup.generated)), board=True)


def _experiment_outcome(link, host_stopped: int | None) -> dict[str, object]:  # noqa: ANN001
    """What the board's telemetry says of the plan: the samples it excited, and whether and
    where it stopped the plan early."""
    from sim.board.hil_uart import BOARD_BIT

    first = link.arming_telemetry
    words = [int(t["board_status"]) for t in link.telemetry[first:first + link.steps]]
    running = [bool(w & BOARD_BIT["EXPERIMENT"]) for w in words]
    stopped = [bool(w & BOARD_BIT["EXPERIMENT_STOPPED"]) for w in words]
    return {"refused": bool(words) and bool(words[-1] & BOARD_BIT["EXPERIMENT_REFUSED"]),
            "excited_samples": int(sum(running)),
            "first_excited_sample": running.index(True) if True in running else None,
            "stopped_at_sample": stopped.index(True) if True in stopped else None,
            "host_stopped_at_sample": host_stopped}


def _servo_positions_match(link, Ts: float) -> bool:  # noqa: ANN001 (sim.board.hil_uart.UartLink)
    """Every wCK command the board sent is the count the telemetry of its tick asks for, in
    float32 as the board computes it: with a position design, the generated driver's
    q + tau / k from the servo's previous reply; else the board file's theta + tau / stiffness."""
    from sim.board.hil_uart import board_servo_count, driven_servo_count

    pairs = list(zip(link.telemetry, link.servo_commands, strict=False))
    servo, constants = link.ankle_servo, link.board_constants
    thetas, last = [], 0.0  # a tick without a fresh reading commands from the last tilt read
    for t, _ in pairs:
        if not int(t["status"]) & SUPERVISOR_BIT["FRAME_LOST"]:
            last = float(t["theta"])
        thetas.append(last)
    if servo is None:
        return bool(pairs) and all(cmd[2] == board_servo_count(theta, float(t["tau"]), constants)
                                   for theta, (t, cmd) in zip(thetas, pairs, strict=True))
    readings = [None, *link.servo_replies]
    centre = int(constants["SERVO_CENTRE_COUNT"])
    return bool(pairs) and all(
        cmd[2] == driven_servo_count(servo, readings[i], thetas[i], float(t["tau"]), centre)
        for i, (t, cmd) in enumerate(pairs))
