"""The STM32F405 on the UXA-90's actuator board, as data: its memory, its peripherals and
where they sit (RM0090 table 1), and what the robot wires to which pin. `Machine` builds the
part from this table, connects the devices of devices.py, loads an ELF and keeps the guest
time. A second part is a second table."""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

from derive.contract import LINK_BAUD
from derive.params import SCHEMA
from sim.board.twin.core import Core, TwinFault
from sim.board.twin.devices import Encoder, Motor, Mpu6000
from sim.board.twin.peripherals import (
    FlashInterface,
    Gpio,
    Iwdg,
    Peripheral,
    Rcc,
    Spi,
    Timer,
    Usart,
)

_K = 1024


@dataclass(frozen=True)
class Pin:
    port: str
    pin: int
    af: int | None = None   # the alternate function the signal needs; None: a GPIO output


@dataclass(frozen=True)
class Part:
    """A microcontroller: memory (base, bytes), bus windows the peripherals decode, the
    peripherals (name, model, base, options) and the NVIC's size."""

    name: str
    memory: tuple[tuple[int, int], ...]
    bus: tuple[tuple[int, int], ...]
    peripherals: tuple[tuple[str, type[Peripheral], int, dict], ...]
    irqs: int
    priority_bits: int
    flash_base: int
    lsi_hz: float


GPIO_RESET = {"GPIOA": {0x00: 0xA8000000, 0x04: 0, 0x08: 0x0C000000, 0x0C: 0x64000000},
              "GPIOB": {0x00: 0x00000280, 0x08: 0x000000C0, 0x0C: 0x00000100}}

STM32F405 = Part(
    name="STM32F405",
    memory=((0x08000000, 1024 * _K), (0x20000000, 128 * _K), (0x10000000, 64 * _K)),
    bus=((0x40000000, 0x8000), (0x40010000, 0x8000), (0x40020000, 0x60000)),
    peripherals=(
        ("TIM2", Timer, 0x40000000, {"clock": ("APB1ENR", 0), "bits": 32, "apb": 1}),
        ("TIM3", Timer, 0x40000400, {"clock": ("APB1ENR", 1), "bits": 16, "apb": 1}),
        ("IWDG", Iwdg, 0x40003000, {}),
        ("USART2", Usart, 0x40004400, {"clock": ("APB1ENR", 17), "irq": 38, "apb": 1}),
        ("PWR", Peripheral, 0x40007000, {}),
        ("USART1", Usart, 0x40011000, {"clock": ("APB2ENR", 4), "irq": 37, "apb": 2}),
        ("SPI1", Spi, 0x40013000, {"clock": ("APB2ENR", 12), "apb": 2}),
        *((f"GPIO{port}", Gpio, 0x40020000 + 0x400 * i,
           {"port": i, "reset": GPIO_RESET.get(f"GPIO{port}", {})}) for i, port in enumerate("ABCDEFGHI")),
        ("RCC", Rcc, 0x40023800, {}),
        ("FLASH", FlashInterface, 0x40023C00, {}),
    ),
    irqs=82, priority_bits=4, flash_base=0x08000000, lsi_hz=32_000.0,
)


TWINS = {"cortex-m4f": STM32F405}  # codegen/firmware.py's targets whose part has a twin


@dataclass(frozen=True)
class Wiring:
    """The actuator board's wiring and the robot's own numbers the board file must match:
    which pin carries which signal, the encoder's metres per count (the parameter file's
    [hardware] encoder_resolution), the motor driver's force at full duty, the crystal, and
    the baud each far end listens at."""

    link: tuple[str, Pin, Pin] = ("USART1", Pin("A", 9, 7), Pin("A", 10, 7))
    servo: tuple[str, Pin, Pin] = ("USART2", Pin("A", 2, 7), Pin("A", 3, 7))
    imu_spi: tuple[str, Pin, Pin, Pin] = ("SPI1", Pin("A", 5, 5), Pin("A", 6, 5), Pin("A", 7, 5))
    imu_cs: Pin = Pin("A", 4)
    encoder: tuple[str, Pin, Pin] = ("TIM2", Pin("A", 0, 1), Pin("A", 1, 1))
    motor_pwm: tuple[str, Pin] = ("TIM3", Pin("B", 4, 2))
    motor_dir: Pin = Pin("B", 5)
    hse_hz: int = 8_000_000
    link_baud: int = LINK_BAUD
    servo_baud: int = 115_200
    encoder_m_per_count: float = SCHEMA["hardware"]["encoder_resolution"]  # type: ignore[assignment]
    motor_force_at_full_duty: float = 20.0
    motor_dir_high_is_negative: bool = True
    imu_who_am_i: int = 0x68


@dataclass
class Machine:
    """One part with its devices; `load(elf)` then `core.reset`; the owner runs it."""

    part: Part
    wiring: Wiring
    blocks: dict[str, Peripheral] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._time_base = (0, 0.0)    # (cycles, seconds) at the last clock change
        self.core = Core(list(self.part.memory), list(self.part.bus), self._decode, self.part.irqs,
                         self.part.priority_bits, self.part.flash_base)
        self.imu = Mpu6000(self.wiring.imu_who_am_i)
        self.motor = Motor(self.wiring.motor_force_at_full_duty, self.wiring.motor_dir_high_is_negative)
        self._pages: dict[int, Peripheral] = {}
        for name, model, base, options in self.part.peripherals:
            block = model(name, base, **self._options(name, model, options))
            self.blocks[name] = block
            self._pages[base >> 10] = block
        for block in self.blocks.values():
            block.rcc = self.rcc
        self.encoder = Encoder(self.wiring.encoder_m_per_count, None)
        self.core.lines = self._lines

    # --- construction ---
    def _options(self, name: str, model: type[Peripheral], options: dict) -> dict:
        out = dict(options)
        if model is Usart:
            far = {self.wiring.link[0]: self.wiring.link_baud, self.wiring.servo[0]: self.wiring.servo_baud}
            out |= {"baud": far.get(name, 115_200), "changed": self.core.interrupt_changed,
                    "pclk": lambda bus=options["apb"]: self.rcc.apb_hz(bus)}
        elif model is Spi:
            out |= {"pclk": lambda bus=options["apb"]: self.rcc.apb_hz(bus), "device": self._spi_device}
        elif model is Timer:
            out |= {"clock_hz": lambda bus=options["apb"]: self.rcc.timer_hz(bus)}
        elif model is Rcc:
            out |= {"hse_hz": self.wiring.hse_hz, "on_clock": self._clock_changed}
        elif model is Iwdg:
            out |= {"lsi_hz": self.part.lsi_hz, "now": self.now}
        elif model is Gpio:
            out |= {"changed": self._gpio_changed}
        return out

    @property
    def rcc(self) -> Rcc:
        return self.blocks["RCC"]  # type: ignore[return-value]

    def _decode(self, address: int) -> Peripheral:
        block = self._pages.get(address >> 10)
        if block is None:
            raise TwinFault(f"the image accessed 0x{address:08x}, where the twin's "
                            f"{self.part.name} has no peripheral modelled")
        return block

    def load(self, elf: Path) -> None:
        """The ELF's loadable segments at their load (physical) addresses, as a probe
        programs them."""
        data = elf.read_bytes()
        if data[:4] != b"\x7fELF" or data[4] != 1:
            raise TwinFault(f"{elf}: not a 32-bit ELF")
        phoff, = struct.unpack_from("<I", data, 28)
        phentsize, phnum = struct.unpack_from("<HH", data, 42)
        for i in range(phnum):
            kind, offset, _, paddr, filesz, _, _, _ = struct.unpack_from("<8I", data, phoff + i * phentsize)
            if kind == 1 and filesz:
                self.core.uc.mem_write(paddr, data[offset:offset + filesz])

    def reset(self, why: str) -> None:
        """A system reset: every peripheral and device to its reset state, the core from
        the vector table; RAM keeps its contents."""
        for block in self.blocks.values():
            if block is self.rcc:
                self.rcc.reset_by(why)
            else:
                block.reset()
        self.imu.reset()
        self._time_base = (self.core.cycles, self.now())
        self.core.clock_hz = Rcc.HSI_HZ
        self.core.reset(why)

    # --- time ---
    def now(self) -> float:
        cycles, seconds = self._time_base
        return seconds + (self.core.cycles - cycles) / self.core.clock_hz

    def cycle_at(self, t: float) -> int:
        cycles, seconds = self._time_base
        return cycles + max(0, int(round((t - seconds) * self.core.clock_hz)))

    def _clock_changed(self, hz: int) -> None:
        if hz != self.core.clock_hz:
            self._time_base = (self.core.cycles, self.now())
            self.core.clock_hz = hz
        self.blocks["FLASH"].check(hz)  # type: ignore[attr-defined]

    # --- the wiring ---
    def _pin(self, pin: Pin) -> tuple[Gpio, int]:
        return self.blocks[f"GPIO{pin.port}"], pin.pin  # type: ignore[return-value]

    def routed(self, pin: Pin) -> bool:
        """The pin is configured for the signal the robot wires to it."""
        port, n = self._pin(pin)
        return port.clocked() and (port.alternate(n) == pin.af if pin.af is not None else port.driven(n))

    def _gpio_changed(self, port: Gpio) -> None:
        cs_port, cs = self._pin(self.wiring.imu_cs)
        if port is cs_port and not (self.routed(self.wiring.imu_cs) and not cs_port.level(cs)):
            self.imu.deselect()

    def _spi_device(self, mode: int, hz: int, byte: int) -> int | None:
        name, sck, miso, mosi = self.wiring.imu_spi
        port, cs = self._pin(self.wiring.imu_cs)
        selected = self.routed(self.wiring.imu_cs) and not port.level(cs)
        if not (selected and all(self.routed(p) for p in (sck, miso, mosi))):
            return None
        return self.imu.transfer(mode, hz, byte)

    def move_cart(self, y: float) -> None:
        """The encoder's channels walked, edge by edge, to the cart's y; each edge reaches the
        timer through its pin when the pin is configured for it."""
        name, a, b = self.wiring.encoder
        timer: Timer = self.blocks[name]  # type: ignore[assignment]
        routed = (self.routed(a), self.routed(b))
        channels = self.encoder.move_to(y)
        if all(routed):
            timer.walk(channels)
            return
        for channel in channels:
            if routed[channel]:
                timer.edge(channel)
            else:
                timer.ti[channel] = not timer.ti[channel]

    def motor_force(self) -> float:
        """The cart's force from what the PWM and direction pins drive now."""
        name, pwm = self.wiring.motor_pwm
        timer: Timer = self.blocks[name]  # type: ignore[assignment]
        duty = timer.duty() if self.routed(pwm) else 0.0
        port, n = self._pin(self.wiring.motor_dir)
        return self.motor.force(duty, self.routed(self.wiring.motor_dir) and port.level(n))

    def usart(self, which: str) -> Usart | None:
        """The USART of the link or the servo bus, when its pins are configured for it."""
        name, tx, rx = getattr(self.wiring, which)
        usart: Usart = self.blocks[name]  # type: ignore[assignment]
        return usart if self.routed(tx) and self.routed(rx) else None

    def _lines(self) -> set[int]:
        return {block.irq for block in self.blocks.values() if block.irq is not None and block.line()}
