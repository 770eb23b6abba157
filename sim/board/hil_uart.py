"""HIL over the emulated UART: the flight image, with the STM32F405 board file unchanged,
under QEMU's netduinoplus2, and the host on its USART1 (the link) and USART2 (the wCK servo
bus), each a QEMU pipe chardev.

The run is in lockstep, so that its bytes are the same whatever the host's load: after the
board's boot hello the host sends the lockstep request (taken only while disarmed), the board
resets into lockstep and says so in its next boot hello, and the host checks that hello's
schema and build ID. Then every sample is one turn: the servo's answer to the board's last
wCK command, drained from its pipe before anything is sent on the link; any live parameter
write; the sensor frame; the sync that ends the turn. The board's tick clock stops from the
start of its sensor wait until the sync, so the host's time never reaches the board: it sees
what it would on the robot, whose sensors answer within the tick. Its telemetry frame for the
tick carries the commands the robot gets. Frame faults are real bytes on the wire: a flipped
byte, a frame not sent, a frame sent twice; the sync still ends the turn, as a real board's
bounded wait would end it."""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import select
import subprocess
import termios
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codegen.firmware import Image, target
from derive.contract import BOARD_STATUS, GAINS, INPUT_NAMES, LINK_REQUEST, OUTPUT_NAMES
from derive.errors import ToolFailure, UsageError
from derive.imu import burst_bytes
from derive.safety import decode
from sim.board.hil_faults import ARMING_LIMIT, LOST_FRAMES, hold_until_armed, sensor_values
from sim.board.link import SCHEMA, Frame, Receiver, encode
from sim.board.live_params import RESULT_NAME, f32, table_crc
from sim.board.pil import qemu
from sim.loop.hardware import Servo

WCK_HEADER, WCK_POSITION_MAX = 0xFF, 254
BOARD_BIT = {name: value for name, value, _ in BOARD_STATUS}
REPLY_TIMEOUT_S = 20.0  # s: a board that stopped answering (a hang guard, not a deadline of the run)
HELLO_TIMEOUT_S = 5.0   # s: QEMU boots the image to its hello in well under one, loaded or not
ICOUNT = ["-icount", "shift=0,align=off,sleep=off"]
@dataclass(frozen=True)
class ParamWrite:
    """`balance hil --set NAME=VALUE@T`: a param_set sent with sample T's sensor frame, as
    given (the board's own bounds check is under test); bad_crc sends a wrong table CRC."""

    t: float
    name: str
    value: float
    bad_crc: bool = False

    @classmethod
    def parse(cls, text: str) -> ParamWrite:
        assignment, sep, when = text.rpartition("@")
        name, eq, value = assignment.partition("=")
        try:
            if not (sep and eq):
                raise ValueError
            return cls(float(when), name.strip(), float(value))
        except ValueError:
            raise UsageError(f"--set {text}: expected NAME=VALUE@T (T in s)") from None


class UartFailure(ToolFailure):
    """The board under QEMU stopped answering, or answered out of step."""


class NoHello(UartFailure):
    """The board file never says hello on USART1: the wrong board file for the link (exit 2)."""

    exit_code = 2


def wck_checksum(data: bytes) -> int:
    x = 0
    for b in data:
        x ^= b
    return x & 0x7F


def wck_commands(data: bytes) -> tuple[list[tuple[int, int, int]], int]:
    """The (mode, id, position) of every whole wCK position command in `data`, and the
    number of 4-byte commands that failed their checksum."""
    out, bad, i = [], 0, 0
    while i + 4 <= len(data):
        if data[i] != WCK_HEADER:
            i += 1
            continue
        body = data[i + 1:i + 3]
        if wck_checksum(body) == data[i + 3]:
            out.append((body[0] >> 5, body[0] & 0x1F, body[1]))
        else:
            bad += 1
        i += 4
    return out, bad


# boards/stm32f405/hal_board.c's servo defaults (the wCK-1413 preset, params/hardware/);
# tests/sim/board/test_hil_uart.py reads them back from the board file
BOARD_SERVO = {"SERVO_STIFFNESS_NM_PER_RAD": 17.0, "SERVO_RESOLUTION_RAD": 0.0185,
               "SERVO_CENTRE_COUNT": 127, "SERVO_ID": 0}


def wck_count(angle: float, resolution: float, centre: int = 127) -> int:
    """wck.c's wck_position_count, in float32 as the board computes it."""
    f = np.float32
    count = f(centre) + f(angle) / f(resolution)
    if not count > 0:
        return 0
    return WCK_POSITION_MAX if count >= WCK_POSITION_MAX else int(count + f(0.5))


def board_servo(board: Path) -> dict[str, float]:
    """The servo's numbers a board file defines (SERVO_ID, SERVO_CENTRE_COUNT, and for a
    torque design its stiffness and resolution), the shipped ones for any it leaves out: the
    host's servo answers as the board file says its servo does."""
    found = {m.group(1): float(m.group(2)) for m in re.finditer(
        r"^#define (SERVO_[A-Z_]+) ([0-9.]+)[fu]?\b", board.read_text(errors="replace"), re.M)}
    return {**BOARD_SERVO, **{k: v for k, v in found.items() if k in BOARD_SERVO}}


def board_servo_count(theta: float, tau: float, constants: dict[str, float] = BOARD_SERVO) -> int:
    """The count the board file commands for a tick's tilt and torque (a design for a
    torque-commanded ankle: the board file's own stiffness, from the tilt)."""
    f = np.float32
    angle = f(theta) + f(tau) / f(constants["SERVO_STIFFNESS_NM_PER_RAD"])
    return wck_count(float(angle), constants["SERVO_RESOLUTION_RAD"], int(constants["SERVO_CENTRE_COUNT"]))


def driven_servo_count(servo: Servo, reading: int | None, theta: float, tau: float,
                       centre: int = 127) -> int:
    """The count the board commands with a position design: the generated
    balance_ankle_position from the servo's last reply (`reading`; the tilt without one),
    in float32 as the board computes it."""
    f = np.float32
    q = f(theta) if reading is None else (f(reading) - f(centre)) * f(servo.resolution)
    stall = f(servo.stall_torque)
    angle = q + np.clip(f(tau), -stall, stall) / f(servo.stiffness)
    return wck_count(float(angle), float(f(servo.resolution)), centre)


class _Pipe:
    """One QEMU pipe chardev (NAME.in, NAME.out) from the host's side."""

    def __init__(self, workdir: Path, name: str) -> None:
        for suffix in (".in", ".out"):
            os.mkfifo(workdir / f"{name}{suffix}")
        self.rx = os.open(workdir / f"{name}.out", os.O_RDONLY | os.O_NONBLOCK)
        self.tx = os.open(workdir / f"{name}.in", os.O_RDWR)

    def read_available(self, wait: float = 0.0) -> bytes:
        data = b""
        ready, _, _ = select.select([self.rx], [], [], wait)
        while ready:
            try:
                chunk = os.read(self.rx, 65536)
            except BlockingIOError:
                break
            if not chunk:
                break
            data += chunk
            ready, _, _ = select.select([self.rx], [], [], 0)
        return data

    def drain(self, deadline: float) -> None:
        """Wait until QEMU has taken every byte written (it takes one at a time, as the
        guest's USART reads them): what the board has by then comes before what follows."""
        while _unread(self.tx):
            if time.monotonic() > deadline:
                raise UartFailure("the board did not read the servo's reply")
            select.select([], [], [], 0.0002)

    def close(self) -> None:
        os.close(self.tx)
        os.close(self.rx)


def _unread(fd: int) -> int:
    return int.from_bytes(fcntl.ioctl(fd, termios.FIONREAD, b"\0\0\0\0"), "little")


def start_board(image: Image, workdir: Path) -> tuple[subprocess.Popen, _Pipe, _Pipe]:
    """The image under QEMU, its USART1 (the link) and USART2 (the servo bus) on pipes in
    `workdir`, opened before QEMU starts so that no byte the board sends is missed."""
    link, servo = _Pipe(workdir, "link"), _Pipe(workdir, "servo")
    proc = subprocess.Popen(
        [qemu(), "-M", target(image.target).machine, "-nographic", "-monitor", "none",
         "-kernel", str(image.elf), *ICOUNT, "-serial", "pipe:link", "-serial", "pipe:servo"],
        cwd=workdir, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    return proc, link, servo


class UartLink:
    """The flight image under QEMU as the controller of one run (the interface of
    sim/board/hil.py HilLink): step() plays the sample's turn and returns the outputs of the tick's
    telemetry frame; gains() the adaptive gains it carries."""

    def __init__(self, image: Image, workdir: Path, faults: tuple = (), Ts: float = 0.01,
                 arm_samples: int = 1, tunables: list[dict] | None = None,
                 param_writes: tuple[ParamWrite, ...] = (),
                 experiment: dict[str, float | int] | None = None, servo: Servo | None = None,
                 filters_imu: bool = False, board_constants: dict[str, float] = BOARD_SERVO) -> None:
        self.arming_limit = ARMING_LIMIT
        # the board filters the tilt from the IMU's burst (sensors_imu frames, step_imu), as on
        # the robot; else it takes the filtered tilt and rate from the host (sensors frames)
        self.filters_imu = filters_imu
        self.burst: bytes | None = None
        self.ankle_servo = servo  # a position design's servo; None: the board file's stand-in
        self.board_constants = board_constants  # the board file's servo numbers (board_servo)
        self.image, self.faults, self.Ts, self.arm_samples = image, faults, Ts, arm_samples
        self.proc, self.link, self.servo = start_board(image, workdir)
        self.receiver = Receiver()
        self.pending: list[Frame] = []
        self.seq = 0
        self.steps = 0
        self.arming_samples = 0
        self.disarmed_commands = 0.0
        self.stuck_imu: tuple[float, float] | None = None
        self.record: dict[str, list] = {"u_c": [], "tau": [], "status": []}
        self.telemetry: list[dict[str, object]] = []
        self.servo_commands: list[tuple[int, int, int]] = []
        self.servo_replies: list[int | None] = []  # the position answered to each command
        self.foot_angle: float | None = None   # the servo's own position (servo_reading)
        self.reply_due: tuple[bool, float] | None = None  # (a bad reply, the tilt seen)
        self.servo_checksum_errors = 0
        self.last_sent: bytes | None = None
        self.tunables = tunables or []
        self.param_values = [f32(float(t["default"])) for t in self.tunables]
        self.param_writes = param_writes
        self.param_replies: list[dict[str, object]] = []
        self.param_sent: list[dict[str, object]] = []
        self.param_seq = 0
        try:
            self.hello = self._handshake()
        except BaseException:
            self.close()  # no QEMU is left running behind a refused handshake
            raise
        if experiment is not None:  # staged now; the board starts it at its first armed tick
            self.param_seq += 1
            os.write(self.link.tx, encode("experiment", self.param_seq, **experiment))

    # --- the wire ---
    def _frames(self, wait: float) -> None:
        if self.proc.poll() is not None:
            raise UartFailure(f"QEMU ended (status {self.proc.returncode}) at step {self.steps}: "
                              f"{self.proc.stderr.read().decode(errors='replace')[:300]}")
        self.pending += self.receiver.feed(self.link.read_available(wait))

    def _next(self, kind: str, accept=lambda f: True, timeout: float = REPLY_TIMEOUT_S) -> Frame:  # noqa: ANN001
        deadline = time.monotonic() + timeout
        while True:
            while self.pending:
                frame = self.pending.pop(0)
                if frame.kind == "param_value":
                    self.param_replies.append(dict(frame.values))
                if frame.kind == kind and accept(frame):
                    return frame
            if time.monotonic() > deadline:
                raise UartFailure(f"no {kind} frame from the board within {timeout:.0f} s "
                                  f"at step {self.steps}")
            self._frames(0.2)

    def _handshake(self) -> dict[str, object]:
        """The lockstep request, sent once the boot hello shows the board's USART is on (so
        no byte of it is lost), and the hello of the boot into lockstep it answers with."""
        try:
            self._next("hello", timeout=HELLO_TIMEOUT_S)
        except UartFailure:
            raise NoHello(f"no boot hello from the board within {HELLO_TIMEOUT_S:.0f} s: its "
                          "board file sends none on USART1 (the generic start has no link; "
                          "start from the STM32F405 board support: balance firmware "
                          "--init-board FILE)") from None
        os.write(self.link.tx, encode("request", 0, what=LINK_REQUEST["hil_lockstep"]))
        hello = self._next("hello")
        v = hello.values
        if v["schema"] != SCHEMA:
            raise UartFailure(f"the board's link schema 0x{v['schema']:08x} is not the host's "
                              f"0x{SCHEMA:08x}: rebuild the image from this checkout")
        if bytes(v["build_id"]) != self.image.build_id:
            raise UartFailure(f"the board's build ID {bytes(v['build_id']).hex()} is not the "
                              f"image's {self.image.build_id.hex()}")
        wanted = BOARD_BIT["SENSORS_FROM_LINK"] | BOARD_BIT["LOCKSTEP"]
        bits = int(v["board_status"])
        if bits & wanted != wanted:
            said = ", ".join(n for n, b in BOARD_BIT.items() if bits & b) or "no status bit"
            raise UartFailure(f"the board did not take the lockstep request (its hello: {said}): "
                              "a board file older than it needs the lockstep request and wait of "
                              "codegen/firmware_src/boards/stm32f405/hal_board.c")
        return {"build_id": bytes(v["build_id"]).hex(), "core_clock_hz": v["core_clock_hz"],
                "board_status": [n for n, b in BOARD_BIT.items() if v["board_status"] & b]}

    def _fault_at(self, kind: str, k: int) -> bool:
        return any(f.kind == kind and k == int(round(f.t / self.Ts)) for f in self.faults)

    def _send_turn(self, k: int, values: tuple[float, ...]) -> bool:
        """The sample's turn, ended by the sync; True when the board should find a fresh
        sensor frame in it."""
        self._answer_servo()
        for write in self.param_writes:
            if k == int(round(write.t / self.Ts)) and self.telemetry:
                self._send_param(k, write)
        fresh = self._send_sensors(k, values)
        os.write(self.link.tx, encode("request", 0, what=LINK_REQUEST["sync"]))
        return fresh

    def _send_sensors(self, k: int, values: tuple[float, ...]) -> bool:
        """The sample's sensor frame as the fault plan has it; True when the board should
        find a fresh frame."""
        self.seq = (self.seq + 1) & 0xFFFF
        read = dict(zip(INPUT_NAMES, values, strict=True))
        frame = encode("sensors", self.seq, **read) if self.burst is None else \
            encode("sensors_imu", self.seq, y=read["y"], y_dot=read["y_dot"], imu=self.burst)
        lost = any(f.kind == "lost" and 0 <= k - int(round(f.t / self.Ts)) < LOST_FRAMES
                   for f in self.faults)
        if self._fault_at("drop", k) or lost:
            return False
        if self._fault_at("duplicate", k) and self.last_sent is not None:
            os.write(self.link.tx, self.last_sent)
            return False
        self.last_sent = frame
        if self._fault_at("corrupt", k):
            flipped = bytearray(frame)
            i = len(flipped) // 2
            flipped[i] = flipped[i] ^ 0x55 or 0x01
            os.write(self.link.tx, bytes(flipped))
            return False
        os.write(self.link.tx, frame)
        return True

    def _send_param(self, k: int, write: ParamWrite) -> None:
        names = [t["name"] for t in self.tunables]
        if write.name not in names:
            raise UsageError(f"--set {write.name}: not a live parameter; the design has "
                             f"{', '.join(names)}")
        index = names.index(write.name)
        values = list(self.param_values)
        values[index] = f32(write.value)
        crc = table_crc(values) ^ (0x5A5A if write.bad_crc else 0)
        self.param_seq += 1  # a sequence of their own: the sensor frames' stays unbroken
        os.write(self.link.tx, encode("param_set", self.param_seq, index=index,
                                      value=write.value, table_crc=crc))
        self.param_sent.append({"sample": k, "name": write.name, "index": index,
                                "value": write.value, "bad_crc": write.bad_crc,
                                "expected_crc": table_crc(values), "values": values})

    def param_outcomes(self) -> list[dict[str, object]]:
        """Each write: the board's answer, and the first sample whose telemetry shows the
        table it staged (None if it never did)."""
        out = []
        first = getattr(self, "arming_telemetry", 0)
        for sent, reply in zip(self.param_sent, self.param_replies, strict=False):
            result = _result(reply)
            swap = next((i - first for i, t in enumerate(self.telemetry)
                         if i - first > sent["sample"] - 1 and t["params_crc"] == sent["expected_crc"]),
                        None) if result == "staged" else None
            before = self.telemetry[first + swap - 1]["params_crc"] if swap else None
            out.append({"sample": sent["sample"], "name": sent["name"], "value": sent["value"],
                        "bad_crc": sent["bad_crc"], "result": result,
                        "swap_sample": swap, "crc_before_swap": before,
                        "crc_after_swap": sent["expected_crc"] if swap is not None else None})
        return out

    def _settle_params(self) -> None:
        """A staged write is the table the next writes build on."""
        for sent, reply in zip(self.param_sent, self.param_replies, strict=False):
            if _result(reply) == "staged":
                self.param_values = sent["values"]

    def _servo(self, k: int, theta: float) -> None:
        """The board's wCK command of this tick, and the servo's answer (sent before the
        next sensor frame)."""
        commands, bad = wck_commands(self.servo.read_available(0.0))
        self.servo_checksum_errors += bad
        if not commands:
            return
        self.servo_commands.append(commands[-1])
        if self._fault_at("servo-silent", k) or commands[-1][1] != int(self.board_constants["SERVO_ID"]):
            self.servo_replies.append(None)
            return
        self.reply_due = (self._fault_at("servo-bad", k), theta)

    def _answer_servo(self) -> None:
        """The servo's reply to the last command, sent before the next sensor frame. A
        position design's servo reports its own position (servo_reading, from the simulator:
        the board's next command builds on it); else the tilt the board saw, which it ignores."""
        if self.reply_due is None:
            return
        bad, theta = self.reply_due
        self.reply_due = None
        servo = self.ankle_servo
        centre = int(self.board_constants["SERVO_CENTRE_COUNT"])
        if servo is None or self.foot_angle is None:
            angle, resolution = theta, self.board_constants["SERVO_RESOLUTION_RAD"]
        else:
            angle, resolution = self.foot_angle, servo.resolution
        position = 0xFF if bad else wck_count(angle, resolution, centre)
        self.servo_replies.append(None if bad else position)
        os.write(self.servo.tx, bytes([0, position]))
        self.servo.drain(time.monotonic() + REPLY_TIMEOUT_S)

    # --- a position servo driven over the bus (sim/loop/simulate.py _ankle_command) ---
    def servo_reading(self, theta: np.ndarray) -> None:
        """The servo's position now (the foot flat: the tilt), which its next reply reports."""
        self.foot_angle = float(np.asarray(theta).ravel()[0])

    def servo_position(self) -> float:
        """Where the board last commanded the servo (rad); the servo holds it until the next
        command, and stands where it is until the first."""
        servo = self.ankle_servo
        if servo is None or not self.servo_commands:
            return self.foot_angle or 0.0
        return (self.servo_commands[-1][2] - self.board_constants["SERVO_CENTRE_COUNT"]) * servo.resolution

    def _exchange(self, k: int, values: tuple[float, ...]) -> dict[str, object]:
        fresh = self._send_turn(k, values)
        seq = self.seq
        tele = self._next("telemetry")
        if fresh and tele.values["sensor_seq"] != seq:  # lockstep makes this a board fault
            raise UartFailure(f"board and host out of step at step {self.steps}: telemetry for "
                              f"sensor frame {tele.values['sensor_seq']}, sent {seq}")
        self.telemetry.append(tele.values)
        self._settle_params()
        self._servo(k, values[0] if self.burst is None else float(tele.values["theta"]))
        return tele.values

    # --- the controller interface of sim/loop/simulate.py ---
    def step(self, *inputs):  # noqa: ANN002, ANN201
        k = self.steps
        values, self.stuck_imu = sensor_values(self.faults, self.Ts, k, self.stuck_imu,
                                               *(float(x[0]) for x in inputs))
        reply = self._arm(values) if k == 0 else self._exchange(k, values)
        for name in self.record:
            self.record[name].append(reply[name])
        self.steps += 1
        self.last_gains = np.array([[float(reply[g]) for g in GAINS]])
        return tuple(np.array([float(reply[name])]) for name in OUTPUT_NAMES)

    def step_imu(self, readings: tuple[np.ndarray, ...], y, y_dot):  # noqa: ANN001, ANN201
        """step() with the IMU's counts (accel_y, accel_z, gyro_x: sim/loop/simulate.py
        ImuReadings.counts) in place of the tilt and its rate: the board's own IMU path filters
        them. measured() is then what it read."""
        accel_y, accel_z, gyro_x = (int(np.asarray(r).ravel()[0]) for r in readings)
        self.burst = burst_bytes({"accel_y": accel_y, "accel_z": accel_z, "gyro_x": gyro_x})
        return self.step(np.array([0.0]), y, y_dot, np.array([0.0]))

    @property
    def sent_imu(self) -> bool:
        return self.burst is not None

    def measured(self) -> tuple[np.ndarray, np.ndarray]:
        """The tilt and rate the board's IMU path gave this sample (its telemetry)."""
        last = self.telemetry[-1]
        return np.array([float(last["theta"])]), np.array([float(last["theta_dot"])])

    def _arm(self, values: tuple[float, ...]) -> dict[str, object]:
        reply, armed = hold_until_armed(self, lambda: self._exchange(0, values),
                                        self.arming_limit * self.arm_samples)
        if armed:
            return reply
        raise UartFailure(f"the board did not arm within {self.arming_limit * self.arm_samples} "
                          f"samples (status {', '.join(decode(int(reply['status'])))})")

    def gains(self) -> np.ndarray:
        return self.last_gains

    def counters(self) -> dict[str, int]:
        """The board's link and servo counters: since its boot into lockstep, the run's."""
        last = self.telemetry[-1] if self.telemetry else {}
        out = {n: int(last.get(n, 0)) for n in COUNTERS}
        return out | {"host_frames_bad": self.receiver.bad,
                      "servo_checksum_errors": self.servo_checksum_errors}

    def close(self) -> int:
        self.proc.kill()
        status = self.proc.wait()
        self.link.close()
        self.servo.close()
        with contextlib.suppress(Exception):
            self.proc.stderr.close()
        return 0 if status in (0, -9) else status

    def instructions(self) -> int:
        return 0


def _result(reply: dict[str, object]) -> str:
    return RESULT_NAME.get(int(reply["result"]), str(reply["result"]))


COUNTERS = ("frames_bad", "frames_duplicate", "frames_lost", "servo_missing", "servo_bad", "overruns",
            "params_refused")
