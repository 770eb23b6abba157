"""The flight image on the twin as the controller of one simulated run (the interface of
sim/board/hil.py HilLink and sim/board/hil_uart.py UartLink).

Lockstep: every plant sample is exactly one control period of guest execution, counted in
the part's cycles from a SysTick wrap, so nothing of the host's speed reaches the board. At
the start of sample k the robot's side is set: a new MPU-6000 sample from the simulator's
counts, the encoder's channels walked edge by edge to the cart's y, and the servo's reply
to the last command on USART2. The image then runs one period. What the plant gets is what
the pins drive at the period's end: the motor force from TIM3's duty and the direction pin,
the ankle from the last wCK command on the servo bus. The telemetry frames on USART1 say
what the firmware itself computed and reported.
"""

from __future__ import annotations

import numpy as np

from codegen.firmware import Image
from derive.contract import GAINS, OUTPUT_NAMES
from derive.imu import BURST, COUNT_INPUTS
from derive.safety import SUPERVISOR_BIT, decode
from sim.board.hil_faults import ARMING_LIMIT, TWIN_GLITCH_M, Fault, hold_until_armed
from sim.board.hil_uart import BOARD_SERVO, board_servo_count, driven_servo_count, wck_commands, wck_count
from sim.board.link import Frame, Receiver
from sim.board.twin.core import TwinFault
from sim.board.twin.machine import STM32F405, Machine, Part, Wiring
from sim.loop.hardware import Servo

BOOT_LIMIT_S = 0.5      # s of guest time from reset to the main loop's first WFI
WCK_REPLY_BYTES = 2


class TwinLink:
    """The image on the twin, in lockstep with the plant; step_imu() is one sample."""

    filters_imu = True   # the board reads the MPU-6000's registers and filters them itself

    def __init__(self, image: Image, Ts: float, wiring: Wiring | None = None, part: Part = STM32F405,
                 arm_samples: int = 1, servo: Servo | None = None,
                 faults: tuple[Fault, ...] = (), probe: bool = False) -> None:
        self.image, self.Ts, self.arm_samples = image, Ts, arm_samples
        self.probe = probe   # only to see what the image drives: no hello and no arming needed
        self.wiring = wiring or Wiring()
        self.ankle_servo = servo
        self.faults = tuple((f.kind, int(round(f.t / Ts))) for f in faults)  # (kind, sample)
        self.machine = Machine(part, self.wiring)
        self.machine.load(image.elf)
        self._applied: set[tuple[str, int]] = set()
        self._apply_faults(-1)
        self.machine.reset("power-on")
        self.receiver = Receiver()
        self.frames: list[Frame] = []
        self.telemetry: list[dict[str, object]] = []
        self.hellos: list[dict[str, object]] = []
        self.servo_commands: list[tuple[int, int, int]] = []
        self.servo_replies: list[int | None] = []
        self.servo_checksum_errors = 0
        self.foot_angle: float | None = None
        self.reply_due = False
        self._reply_read: int | None = None   # the servo's reply the board last collected
        self.steps = 0
        self.periods = 0
        self.arming_samples = 0
        self.disarmed_commands = 0.0
        self.record: dict[str, list] = {"u_c": [], "tau": [], "status": [], "u_c_board": []}
        self.last: dict[str, object] = {}
        self.last_gains = np.full((1, 3), np.nan)
        self.hello = self._boot()

    # --- boot and time ---
    def _boot(self) -> dict[str, object]:
        """Reset to the main loop's first sleep with SysTick running, then to its next wrap:
        sample 0 starts there. The boot hello is the board's first frame."""
        m = self.machine
        core = m.core
        limit = m.cycle_at(m.now() + BOOT_LIMIT_S)
        while not (core.systick.running() and core.sleeping):
            if core.cycles >= limit:
                raise TwinFault(f"the image did not reach its main loop within {BOOT_LIMIT_S} s of "
                                f"guest time (pc 0x{core.pc:08x}): {core.fault or 'no fault'}")
            core.run(min(limit, core.cycles + 100_000))
            self._collect()
        if self._hard_float() and (core.cpacr >> 20) & 0xF != 0xF:
            raise TwinFault("the image runs float code, but its start-up never gave the FPU "
                            "full access (SCB CPACR CP10 and CP11): the part would take a "
                            "UsageFault at the first float instruction")
        wrap = core.systick.next_wrap(core.cycles)
        core.run(wrap)
        self._anchor = (0, core.cycles, core.clock_hz)
        if not self.hellos and not self.probe:
            raise TwinFault("the board sent no hello on USART1 at boot: its board file has no "
                            "link (the generic start), or the link's pins or baud are not the "
                            "board's wiring")
        return self.hellos[0] if self.hellos else {}

    def _hard_float(self) -> bool:
        """The ELF's attributes say VFP registers carry arguments (Tag_ABI_VFP_args)."""
        from codegen.firmware import _run, tool

        return "Tag_ABI_VFP_args: VFP registers" in _run([tool("readelf"), "-A", str(self.image.elf)])

    def _deadline(self, period: int) -> int:
        core = self.machine.core
        k0, c0, hz = self._anchor
        if hz != core.clock_hz:   # a reset changed the clock: count from here
            self._anchor = (period, core.cycles, core.clock_hz)
            k0, c0, hz = self._anchor
        return c0 + (period + 1 - k0) * int(round(self.Ts * hz))

    def _period(self) -> None:
        """One control period of guest execution."""
        core = self.machine.core
        until = self._deadline(self.periods)
        while core.cycles < until:
            iwdg = self.machine.blocks["IWDG"].expires  # type: ignore[attr-defined]
            limit = until if iwdg is None else min(until, self.machine.cycle_at(iwdg))
            if limit <= core.cycles:
                self.machine.reset("IWDG")
                continue
            if core.run(limit) == "reset":
                self.machine.reset(str(core.reset_request))
        self.periods += 1
        self._collect()

    # --- the robot's side of the pins ---
    def _apply_faults(self, k: int) -> None:
        """The faults (sim/board/hil_faults.py TWIN_FAULTS) due at sample k; -1 is power-on."""
        imu = self.machine.imu
        due = [(kind, at) for kind, at in self.faults if (kind, at) not in self._applied
               and (at == k or (kind == "who-am-i" and k == -1))]
        self._applied.update(due)
        for kind, _at in due:
            if kind == "who-am-i":
                imu.identity = 0x70
            elif kind == "spi-bitflip":
                imu.flip = (0x3F, 6)   # ACCEL_ZOUT_H's bit 6: 1 g of the +-2 g scale
            elif kind == "imu-stuck":
                imu.stuck = True
            elif kind == "data-ready-missed":
                imu.missed = True
            elif kind == "main-loop-stuck":
                self.machine.core.thread_stuck = True
            elif kind == "tick-lost":
                self.machine.core.systick_blocked = True
            elif kind == "encoder-glitch":
                self.machine.encoder.jump += int(round(TWIN_GLITCH_M / self.wiring.encoder_m_per_count))

    def _silent(self, k: int) -> bool:
        return any(kind == "servo-bus-silent" and k >= at for kind, at in self.faults)

    def _robot(self, k: int, counts: dict[str, int], y: float) -> None:
        self._apply_faults(k)
        self.machine.imu.sample(counts)
        self.machine.move_cart(y)
        if self.reply_due:
            self.reply_due = False
            self._answer_servo(k)

    def _answer_servo(self, k: int) -> None:
        if self._silent(k):
            self.servo_replies.append(None)
            return
        servo = self.ankle_servo
        if servo is None or self.foot_angle is None:
            theta = float(self.last.get("theta", 0.0)) if self.last else 0.0
            angle, resolution = theta, BOARD_SERVO["SERVO_RESOLUTION_RAD"]
        else:
            angle, resolution = self.foot_angle, servo.resolution
        position = wck_count(angle, resolution)
        self.servo_replies.append(position)
        usart = self.machine.usart("servo")
        if usart is not None:
            usart.receive(bytes([0, position]))

    def _collect(self) -> None:
        link = self.machine.usart("link")
        sent = self.machine.blocks[self.wiring.link[0]].take_sent()  # type: ignore[attr-defined]
        if link is not None:
            for frame in self.receiver.feed(sent):
                if frame.kind == "telemetry":
                    self.telemetry.append(dict(frame.values))
                elif frame.kind == "hello":
                    self.hellos.append(dict(frame.values))
        servo_bytes = self.machine.blocks[self.wiring.servo[0]].take_sent()  # type: ignore[attr-defined]
        if self.machine.usart("servo") is not None and servo_bytes:
            commands, bad = wck_commands(servo_bytes)
            self.servo_checksum_errors += bad
            if commands:
                self.servo_commands.append(commands[-1])
                self.reply_due = True

    # --- the controller interface of sim/loop/simulate.py ---
    def _exchange(self, k: int, counts: dict[str, int], y: float) -> dict[str, object]:
        before, commands, replies = len(self.telemetry), len(self.servo_commands), len(self.servo_replies)
        self._robot(k, counts, y)
        self._period()
        fresh = self.telemetry[before:]
        if fresh and len(self.servo_replies) > replies:
            self._reply_read = self.servo_replies[-1]
        # no frame this period (a hung loop, a reset): the actuators hold what they were given
        reply: dict[str, object] = dict(fresh[-1]) if fresh else dict(self.last) or {
            **{name: 0.0 for name in OUTPUT_NAMES}, "status": SUPERVISOR_BIT["DISARMED"],
            "theta": float("nan"), "theta_dot": float("nan"), **{g: float("nan") for g in GAINS}}
        if not fresh:
            reply["u_c"] = reply.get("u_c_board", 0.0)
            if len(self.servo_commands) > commands and self._pushes_nothing(reply):
                reply["tau"] = 0.0
        reply["u_c_board"] = reply["u_c"]
        reply["u_c"] = self.machine.motor_force()
        self.last = reply
        return reply

    def _pushes_nothing(self, last: dict[str, object]) -> bool:
        """A wCK command sent in a period without a telemetry frame (the deadman's) commands
        the count the board gives a zero torque, from its last tilt and servo reading."""
        theta, count = float(last.get("theta", 0.0)), self.servo_commands[-1][2]
        if self.ankle_servo is None:
            return count == board_servo_count(theta, 0.0)
        return count == driven_servo_count(self.ankle_servo, self._reply_read, theta, 0.0)

    def tick(self, counts: dict[str, int], y: float) -> dict[str, object]:
        """One control period outside a simulated run: the MPU-6000's burst counts (BURST
        names) and the cart's y in; the period's telemetry, u_c the force the pins drive."""
        return self._exchange(self.periods, counts, y)

    def _arm(self, counts: dict[str, int], y: float) -> dict[str, object]:
        reply, armed = hold_until_armed(self, lambda: self._exchange(0, counts, y),
                                        ARMING_LIMIT * self.arm_samples)
        if armed or self.faults or self.probe:  # a board kept disarmed: the run goes on, unheld
            return reply
        raise TwinFault(f"the board did not arm within {ARMING_LIMIT * self.arm_samples} samples "
                        f"(status {', '.join(decode(int(reply['status'])))})")

    def step_imu(self, readings: tuple[np.ndarray, ...], y, y_dot):  # noqa: ANN001, ANN201
        """One sample: the MPU-6000's counts (accel_y, accel_z, gyro_x) and the cart's y; the
        board differences y_dot from its encoder itself."""
        given = dict(zip(COUNT_INPUTS, (int(np.asarray(r).ravel()[0]) for r in readings), strict=True))
        counts = {name: given.get(name, 0) for name in BURST}
        y_now = float(np.asarray(y).ravel()[0])
        k = self.steps
        reply = self._arm(counts, y_now) if k == 0 else self._exchange(k, counts, y_now)
        for name in self.record:
            self.record[name].append(float(reply[name]) if name != "status" else int(reply[name]))
        self.steps += 1
        self.last_gains = np.array([[float(reply.get(g, np.nan)) for g in GAINS]])
        return tuple(np.array([float(reply[name])]) for name in OUTPUT_NAMES)

    def step(self, *inputs):  # noqa: ANN002, ANN201
        raise TwinFault("the twin reads the MPU-6000's registers: the run needs the [imu] "
                        "model mpu6000 and no added tilt noise")

    @property
    def sent_imu(self) -> bool:
        return True

    def measured(self) -> tuple[np.ndarray, np.ndarray]:
        return (np.array([float(self.last.get("theta", np.nan))]),
                np.array([float(self.last.get("theta_dot", np.nan))]))

    def gains(self) -> np.ndarray:
        return self.last_gains

    # --- a position servo driven over the bus (sim/loop/simulate.py _ankle_command) ---
    def servo_reading(self, theta: np.ndarray) -> None:
        self.foot_angle = float(np.asarray(theta).ravel()[0])

    def servo_position(self) -> float:
        servo = self.ankle_servo
        if servo is None or not self.servo_commands:
            return self.foot_angle or 0.0
        return (self.servo_commands[-1][2] - BOARD_SERVO["SERVO_CENTRE_COUNT"]) * servo.resolution

    def close(self) -> int:
        return 0

    # --- what the run showed ---
    def touched(self) -> dict[str, bool]:
        """Whether the image read the IMU (SPI1 DR), the encoder (TIM2 CNT) and drove the
        motor (TIM3 CCR1 and the direction pin's BSRR) at all."""
        b, w = self.machine.blocks, self.wiring
        port = b[f"GPIO{w.motor_dir.port}"]
        return {"imu": 0x0C in b[w.imu_spi[0]].touched, "encoder": 0x24 in b[w.encoder[0]].touched,
                "motor": 0x34 in b[w.motor_pwm[0]].touched and 0x18 in port.touched}

    def board_commands(self, generated) -> dict[str, object]:  # noqa: ANN001
        """The board's commands against the host build of the C on the very inputs the board
        read (its telemetry), from arming to the end or the cut-off: float32 equality."""
        from sim.loop.controllers import CController

        first = getattr(self, "arming_telemetry", None)
        if first is None:
            return {"compared_ticks": 0, "differing_ticks": 0}
        host = CController(generated)
        cut = SUPERVISOR_BIT["CUT_OFF"]
        differing = compared = 0
        for t in self.telemetry[first:first + self.steps]:
            if int(t["status"]) & cut:
                break
            out = dict(zip(OUTPUT_NAMES, host.step(t["theta"], t["y"], t["y_dot"], t["theta_dot"]),
                           strict=True))
            compared += 1
            differing += (np.float32(out["u_c"]) != np.float32(t["u_c"])
                          or np.float32(out["tau"]) != np.float32(t["tau"]))
        return {"compared_ticks": compared, "differing_ticks": int(differing)}

    def report(self, wall_s: float) -> dict[str, object]:
        m = self.machine
        uc, board = np.asarray(self.record["u_c"]), np.asarray(self.record["u_c_board"])
        return {"periods": self.periods, "ticks_per_s": self.periods / wall_s if wall_s > 0 else None,
                "core_clock_hz": m.core.clock_hz,
                "resets": [{"t": round(c / m.core.clock_hz, 6), "why": why} for c, why in m.core.resets],
                "touched": self.touched(),
                "max_abs_force_vs_command_n": float(np.max(np.abs(uc - board))) if uc.size else 0.0,
                "servo_checksum_errors": self.servo_checksum_errors,
                "imu_samples": m.imu.samples, "imu_clock_violations": m.imu.clock_violations}

    def instructions(self) -> int:
        return 0
