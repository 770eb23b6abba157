"""What the robot wires to the part's pins: the MPU-6000 on SPI1, the cart encoder's two
quadrature channels, the motor driver's PWM and direction inputs, and the wCK servo on the
USART. Each is a small model of its datasheet; machine.py connects them to peripherals."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from derive.imu import BURST, BURST_FIRST_REGISTER

WHO_AM_I, PWR_MGMT_1, INT_STATUS = 0x75, 0x6B, 0x3A
GYRO_CONFIG, ACCEL_CONFIG = 0x1B, 0x1C
SPI_MODES = (0, 3)              # the MPU-6000 latches on the rising edge: CPOL = CPHA
SPI_WRITE_HZ = 1_000_000        # PS-MPU-6000A 6.5: every register at 1 MHz, data reads at 20
SPI_READ_HZ = 20_000_000


class Mpu6000:
    """The MPU-6000's SPI slave (PS-MPU-6000A 7.5 and RM-MPU-6000A): the first byte of a
    transaction is the register and the read bit, the next ones read or write from it on,
    incrementing. The data registers hold the last sample: zero while asleep (PWR_MGMT_1
    resets to SLEEP); DATA_RDY in INT_STATUS is set by each new sample and cleared by reading
    it. Faults: `who_am_i` answers another identity; `flip` (register, bit) flips one bit of
    the next read of it on the bus; `stuck` keeps the last sample; `missed` skips one."""

    def __init__(self, who_am_i: int = 0x68) -> None:
        self.identity = who_am_i
        self.flip: tuple[int, int] | None = None
        self.stuck = False
        self.missed = False
        self.clock_violations = 0
        self.reset()

    def reset(self) -> None:
        self.regs = bytearray(128)
        self.regs[PWR_MGMT_1] = 0x40
        self.regs[WHO_AM_I] = self.identity
        self.address: int | None = None
        self.reading = False
        self.samples = 0

    def deselect(self) -> None:
        self.address = None

    def full_scales(self) -> tuple[int, int]:
        """(accel g, gyro deg/s) as configured now."""
        return 2 << ((self.regs[ACCEL_CONFIG] >> 3) & 0x3), 250 << ((self.regs[GYRO_CONFIG] >> 3) & 0x3)

    def transfer(self, mode: int, hz: int, byte: int) -> int | None:
        if mode not in SPI_MODES:
            return None
        if self.address is None:
            self.address, self.reading = byte & 0x7F, bool(byte & 0x80)
            return 0x00
        address = self.address
        self.address = (address + 1) & 0x7F
        if not self.reading:
            if hz > SPI_WRITE_HZ:
                self.clock_violations += 1
            elif address not in (WHO_AM_I,):
                self.regs[address] = byte
            return 0x00
        if hz > (SPI_READ_HZ if BURST_FIRST_REGISTER - 1 <= address < 0x49 else SPI_WRITE_HZ):
            self.clock_violations += 1
            return 0xFF
        value = self.regs[address]
        if address == INT_STATUS:
            self.regs[INT_STATUS] &= ~0x1
        if self.flip is not None and self.flip[0] == address:
            value ^= 1 << self.flip[1]
            self.flip = None
        return value

    def sample(self, counts: dict[str, int]) -> None:
        """A new sample of the sensors, in counts at the full scales they were made for."""
        if self.regs[PWR_MGMT_1] & 0x40 or self.stuck:
            return
        if self.missed:
            self.missed = False
            return
        for i, name in enumerate(BURST):
            value = int(np.clip(counts.get(name, 0), -32768, 32767)) & 0xFFFF
            self.regs[BURST_FIRST_REGISTER + 2 * i] = value >> 8
            self.regs[BURST_FIRST_REGISTER + 2 * i + 1] = value & 0xFF
        self.regs[INT_STATUS] |= 0x1
        self.samples += 1


QUADRATURE = ((False, False), (True, False), (True, True), (False, True))  # A leads B counting up


class Encoder:
    """An incremental encoder's A and B channels: each count of the cart's travel is one edge,
    A leading B when y grows. `edge(channel)` is called for every toggle, in order. The board
    powers up with the cart at B (its homing position: count 0 is y = 0), and the cart is
    then walked to where the run starts."""

    def __init__(self, m_per_count: float, edge) -> None:  # noqa: ANN001
        self.m_per_count, self.edge = m_per_count, edge
        self.count = 0
        self.jump = 0   # counts added once, as an impossible jump of the channels (a glitch)

    def move_to(self, y: float) -> list[int]:
        """The channels that toggle, in order, as the cart goes to y (each also to `edge`,
        when given)."""
        target = int(round(y / self.m_per_count)) + self.jump
        channels = []
        while self.count != target:
            step = 1 if target > self.count else -1
            before, after = QUADRATURE[self.count % 4], QUADRATURE[(self.count + step) % 4]
            channels.append(0 if before[0] != after[0] else 1)
            self.count += step
        if self.edge is not None:
            for channel in channels:
                self.edge(channel)
        return channels


@dataclass(frozen=True)
class Motor:
    """The cart's H-bridge: force = duty x force at full duty, toward -y while DIR is high."""

    force_at_full_duty: float
    dir_high_is_negative: bool = True

    def force(self, duty: float, dir_high: bool) -> float:
        sign = -1.0 if dir_high == self.dir_high_is_negative else 1.0
        return sign * duty * self.force_at_full_duty
