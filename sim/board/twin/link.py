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

from dataclasses import dataclass

import numpy as np

from codegen.firmware import Image
from derive.contract import GAINS, OUTPUT_NAMES
from derive.imu import BURST
from derive.safety import SUPERVISOR_BIT, decode
from sim.board.hil_faults import ARMING_LIMIT
from sim.board.hil_uart import BOARD_SERVO, wck_commands, wck_count
from sim.board.link import Frame, Receiver
from sim.board.twin.core import TwinFault
from sim.board.twin.machine import STM32F405, Machine, Part, Wiring
from sim.loop.hardware import Servo

BOOT_LIMIT_S = 0.5      # s of guest time from reset to the main loop's first WFI
WCK_REPLY_BYTES = 2


@dataclass(frozen=True)
class TwinFaultPlan:
    """A fault at the register level, from sample k on (sim/board/twin/faults.py names them)."""

    kind: str
    k: int


class TwinLink:
    """The image on the twin, in lockstep with the plant; step_imu() is one sample."""

    filters_imu = True   # the board reads the MPU-6000's registers and filters them itself

    def __init__(self, image: Image, Ts: float, wiring: Wiring | None = None, part: Part = STM32F405,
                 arm_samples: int = 1, servo: Servo | None = None,
                 faults: tuple[TwinFaultPlan, ...] = ()) -> None:
        self.image, self.Ts, self.arm_samples = image, Ts, arm_samples
        self.wiring = wiring or Wiring()
        self.ankle_servo = servo
        self.faults = faults
        self.machine = Machine(part, self.wiring)
        self.machine.load(image.elf)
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
        self.steps = 0
        self.periods = 0
        self.arming_samples = 0
        self.disarmed_commands = 0.0
        self.record: dict[str, list] = {"u_c": [], "tau": [], "status": [], "u_c_board": []}
        self.last: dict[str, object] = {}
        self.last_gains = np.full((1, 3), np.nan)
        self.burst_counts: dict[str, int] = {}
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
        wrap = core.systick.next_wrap(core.cycles)
        core.run(wrap)
        self._anchor = (0, core.cycles, core.clock_hz)
        if not self.hellos:
            raise TwinFault("the board sent no hello on USART1 at boot: its board file has no "
                            "link (the generic start), or the link's pins or baud are not the "
                            "board's wiring")
        return self.hellos[0]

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
                self.machine.reset(core.resets[-1][1])
        self.periods += 1
        self._collect()

    # --- the robot's side of the pins ---
    def _apply_faults(self, k: int) -> None:
        imu = self.machine.imu
        for f in self.faults:
            if f.kind == "who_am_i" and k == -1:
                imu.identity = 0x70
            elif f.kind == "spi_bitflip" and k == f.k:
                imu.flip = (0x3D, 6)   # ACCEL_YOUT_H's bit 6: a tilt of about 0.1 g
            elif f.kind == "imu_stuck" and k == f.k:
                imu.stuck = True
            elif f.kind == "data_ready_missed" and k == f.k:
                imu.missed = True
            elif f.kind == "watchdog_starved" and k == f.k:
                self.machine.blocks["IWDG"].starved = True  # type: ignore[attr-defined]
            elif f.kind == "encoder_glitch" and k == f.k:
                self.machine.encoder.jump += int(round(0.02 / self.wiring.encoder_m_per_count))

    def _silent(self, k: int) -> bool:
        return any(f.kind == "servo_silent" and k >= f.k for f in self.faults)

    def _robot(self, k: int, counts: dict[str, int], y: float) -> None:
        self._apply_faults(k)
        self.machine.imu.sample(counts)
        self.machine.encoder.move_to(y)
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
        before = len(self.telemetry)
        self._robot(k, counts, y)
        self._period()
        fresh = self.telemetry[before:]
        reply: dict[str, object] = dict(fresh[-1]) if fresh else {
            "u_c": 0.0, "tau": 0.0, "status": SUPERVISOR_BIT["DISARMED"],
            "theta": float("nan"), "theta_dot": float("nan"), **{g: float("nan") for g in GAINS}}
        reply["u_c_board"] = reply["u_c"]
        reply["u_c"] = self.machine.motor_force()
        self.last = reply
        return reply

    def _arm(self, counts: dict[str, int], y: float) -> dict[str, object]:
        disarmed = SUPERVISOR_BIT["DISARMED"]
        for _ in range(ARMING_LIMIT * self.arm_samples):
            reply = self._exchange(0, counts, y)
            if not int(reply["status"]) & disarmed:
                self.arming_telemetry = len(self.telemetry) - 1
                return reply
            self.arming_samples += 1
            self.disarmed_commands = max(self.disarmed_commands,
                                         abs(float(reply["u_c"])) + abs(float(reply["tau"])))
        raise TwinFault(f"the board did not arm within {ARMING_LIMIT * self.arm_samples} samples "
                        f"(status {', '.join(decode(int(reply['status'])))})")

    def step_imu(self, readings: tuple[np.ndarray, ...], y, y_dot):  # noqa: ANN001, ANN201
        """One sample: the MPU-6000's counts (accel_y, accel_z, gyro_x) and the cart's y; the
        board differences y_dot from its encoder itself."""
        values = (int(np.asarray(r).ravel()[0]) for r in readings)
        self.burst_counts = dict(zip(("accel_y", "accel_z", "gyro_x"), values, strict=True))
        counts = {name: self.burst_counts.get(name, 0) for name in BURST}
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

    def instructions(self) -> int:
        return 0
