"""The STM32F405's peripherals the board file drives, each a small model of its registers
after RM0090 (rev 19): what the firmware writes, what it reads back, and what the robot's
side (machine.py) sees on the pins. Offsets are the manual's; unmodelled offsets of a
modelled block read back what was written, as plain storage.

Each model keeps `touched`, the offsets the image read or wrote: the gate's proof that a
board file drives its sensors and its motor at all.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

from sim.board.twin.core import TwinFault


class Peripheral:
    """A block of 32-bit registers at `base`; byte and halfword accesses act on the word."""

    clock: tuple[str, int] | None = None   # (RCC enable register, bit): no clock, no access
    irq: int | None = None

    def __init__(self, name: str, base: int, **options: object) -> None:
        self.name, self.base = name, base
        self.options = options
        self.touched: set[int] = set()
        self.rcc: Rcc | None = None
        self.reset()

    def reset(self) -> None:
        self.regs: dict[int, int] = dict(self.reset_values())

    def reset_values(self) -> dict[int, int]:
        return {}

    def clocked(self) -> bool:
        return self.clock is None or self.rcc is None or self.rcc.enabled(*self.clock)

    def read(self, address: int, size: int) -> int:
        offset = address - self.base
        self.touched.add(offset & ~3)
        if not self.clocked():
            return 0
        word = self.load(offset & ~3)
        return (word >> (8 * (offset & 3))) & ((1 << (8 * size)) - 1)

    def write(self, address: int, size: int, value: int) -> None:
        offset = address - self.base
        self.touched.add(offset & ~3)
        if not self.clocked():
            return
        if size < 4:
            shift = 8 * (offset & 3)
            mask = ((1 << (8 * size)) - 1) << shift
            value = (self.regs.get(offset & ~3, 0) & ~mask) | ((value << shift) & mask)
        self.store(offset & ~3, value & 0xFFFFFFFF)

    def load(self, offset: int) -> int:
        return self.regs.get(offset, 0)

    def store(self, offset: int, value: int) -> None:
        self.regs[offset] = value

    def line(self) -> bool:
        return False


class Rcc(Peripheral):
    """Reset and clock control (RM0090 7.3): ready bits follow their enables (HSE only with
    a crystal), the switch status follows SW, and the clock the part ends up with follows
    the PLL's M, N and P."""

    HSI_HZ = 16_000_000

    CSR_FLAGS = {"power-on": 0x0C000000, "SYSRESETREQ": 0x10000000, "IWDG": 0x20000000}  # RM0090 7.3.21

    def reset_values(self) -> dict[int, int]:
        return {0x00: 0x00000083, 0x04: 0x24003010, 0x08: 0, 0x74: 0x0E000000}

    def reset_by(self, why: str) -> None:
        """A system reset keeps CSR's reset flags (only RMVF or a power-on clears them) and
        adds the one of this reset."""
        flags = self.regs.get(0x74, 0) & 0xFE000000 if why != "power-on" else 0
        self.reset()
        self.regs[0x74] = flags | self.CSR_FLAGS.get(why, 0)

    def store(self, offset: int, value: int) -> None:
        if offset == 0x74:  # RMVF clears every reset flag
            value = (value & 0x1) | (0 if value & 0x01000000 else self.regs.get(0x74, 0) & 0xFE000000)
        elif offset == 0x00:  # HSIRDY, HSERDY and PLLRDY follow HSION, HSEON and PLLON
            value &= ~0x02020002
            if value & 0x1:
                value |= 0x2
            if value & 0x10000 and self.options.get("hse_hz"):
                value |= 0x20000
            if value & 0x01000000 and self.pll_hz() is not None:
                value |= 0x02000000
        elif offset == 0x08:
            sw = value & 0x3
            value = (value & ~0xC) | (sw << 2 if self._source_ready(sw) else self.regs[0x08] & 0xC)
        super().store(offset, value)
        self.options["on_clock"](self.sysclk_hz())  # type: ignore[operator]

    def _source_ready(self, sw: int) -> bool:
        cr = self.regs[0x00]
        return {0: True, 1: bool(cr & 0x20000), 2: bool(cr & 0x02000000)}.get(sw, False)

    def pll_hz(self) -> int | None:
        cfg = self.regs[0x04]
        m, n, p = cfg & 0x3F, (cfg >> 6) & 0x1FF, 2 * (((cfg >> 16) & 0x3) + 1)
        source = self.options.get("hse_hz") if cfg & 0x400000 else self.HSI_HZ
        if not source or m < 2 or not 50 <= n <= 432:
            return None
        vco = source * n // m
        return vco // p if 100_000_000 <= vco <= 432_000_000 else None

    def sysclk_hz(self) -> int:
        sws = (self.regs[0x08] >> 2) & 0x3
        if sws == 1:
            return int(self.options["hse_hz"])  # type: ignore[arg-type]
        if sws == 2:
            return self.pll_hz() or self.HSI_HZ
        return self.HSI_HZ

    def apb_hz(self, bus: int) -> int:
        """APB1 (bus 1) or APB2 (bus 2), from CFGR's PPRE1 and PPRE2."""
        bits = (self.regs[0x08] >> (10 if bus == 1 else 13)) & 0x7
        return self.sysclk_hz() >> (bits - 3 if bits & 0x4 else 0)

    def timer_hz(self, bus: int) -> int:
        """The timers of an APB run at twice its clock when it is divided (RM0090 7.2)."""
        hz = self.apb_hz(bus)
        return hz if hz == self.sysclk_hz() else 2 * hz

    def enabled(self, register: str, bit: int) -> bool:
        offset = {"AHB1ENR": 0x30, "APB1ENR": 0x40, "APB2ENR": 0x44}[register]
        return bool(self.regs.get(offset, 0) >> bit & 1)


class FlashInterface(Peripheral):
    """FLASH_ACR (RM0090 3.5.1): a core clock above what the wait states allow at 2.7-3.6 V
    (30 MHz per wait state) reads the flash wrong; the twin stops there instead."""

    def check(self, sysclk_hz: int) -> None:
        latency = self.regs.get(0x00, 0) & 0x7
        if sysclk_hz > 30_000_000 * (latency + 1):
            raise TwinFault(f"the core runs at {sysclk_hz / 1e6:.0f} MHz with {latency} flash wait "
                            f"states (RM0090 table 10 needs {sysclk_hz // 30_000_001} or more): "
                            "the part would read its flash wrong")


class Gpio(Peripheral):
    """A GPIO port (RM0090 8.4): MODER, ODR, BSRR (set in the low half, reset in the high)
    and the alternate-function registers; IDR reads the output latch and the inputs the
    machine drives."""

    def __init__(self, name: str, base: int, **options: object) -> None:
        self.clock = ("AHB1ENR", int(options["port"]))  # type: ignore[arg-type]
        self.inputs = 0
        super().__init__(name, base, **options)

    def reset_values(self) -> dict[int, int]:
        return dict(self.options.get("reset", {}))  # type: ignore[arg-type]

    def store(self, offset: int, value: int) -> None:
        if offset == 0x18:
            odr = self.regs.get(0x14, 0)
            odr = (odr | (value & 0xFFFF)) & ~(value >> 16)
            super().store(0x14, odr)
        else:
            super().store(offset, value)
        changed = self.options.get("changed")
        if changed is not None:
            changed(self)  # type: ignore[operator]

    def load(self, offset: int) -> int:
        if offset == 0x10:
            return (self.regs.get(0x14, 0) & self._outputs()) | (self.inputs & ~self._outputs())
        return 0 if offset == 0x18 else super().load(offset)

    def _outputs(self) -> int:
        moder = self.regs.get(0x00, 0)
        return sum(1 << pin for pin in range(16) if (moder >> (2 * pin)) & 0x3 == 0x1)

    def mode(self, pin: int) -> int:
        return (self.regs.get(0x00, 0) >> (2 * pin)) & 0x3

    def alternate(self, pin: int) -> int | None:
        """The pin's alternate function, or None when it is not in AF mode."""
        if self.mode(pin) != 0x2:
            return None
        register = 0x20 if pin < 8 else 0x24
        return (self.regs.get(register, 0) >> (4 * (pin % 8))) & 0xF

    def level(self, pin: int) -> bool:
        """The level the pin drives: its output latch in output mode (else None-like False)."""
        return self.mode(pin) == 0x1 and bool(self.regs.get(0x14, 0) >> pin & 1)

    def driven(self, pin: int) -> bool:
        return self.mode(pin) == 0x1


class Usart(Peripheral):
    """A USART (RM0090 30.6) as QEMU's netduinoplus2 has it: a written byte leaves at once
    (TXE and TC stay set), a received byte waits in DR with RXNE (one more arriving before
    DR is read is lost: ORE); the line is RXNEIE and RXNE, or TXEIE and TXE. A byte goes out
    only with UE and TE, and reaches the far end only at its baud (within 3 %)."""

    def __init__(self, name: str, base: int, **options: object) -> None:
        self.clock = options["clock"]  # type: ignore[assignment]
        self.irq = int(options["irq"])  # type: ignore[arg-type]
        self.sent: list[int] = []
        self.incoming: deque[int] = deque()
        self.wrong_baud = 0
        super().__init__(name, base, **options)

    def reset_values(self) -> dict[int, int]:
        return {0x00: 0xC0, 0x04: 0, 0x08: 0, 0x0C: 0}

    def baud(self) -> float | None:
        brr = self.regs.get(0x08, 0)
        hz = self.options["pclk"]()  # type: ignore[operator]
        return hz / brr if brr else None

    def _in_step(self) -> bool:
        baud, wanted = self.baud(), float(self.options["baud"])  # type: ignore[arg-type]
        return baud is not None and abs(baud / wanted - 1.0) <= 0.03

    def load(self, offset: int) -> int:
        if offset == 0x04:
            sr = self.regs[0x00]
            byte = self.regs.get(0x04, 0)
            self.regs[0x00] = sr & ~0x28
            self._next()
            return byte
        return super().load(offset)

    def store(self, offset: int, value: int) -> None:
        if offset == 0x04:
            cr1 = self.regs[0x0C]
            if cr1 & 0x2000 and cr1 & 0x8:
                if self._in_step():
                    self.sent.append(value & 0xFF)
                else:
                    self.wrong_baud += 1
            return
        if offset == 0x00:  # rc_w0: RXNE and TC cleared by writing 0
            value = self.regs[0x00] & (value | ~0x60)
        super().store(offset, value)
        if offset in (0x00, 0x0C):
            self.options["changed"]()  # type: ignore[operator]

    def receive(self, data: bytes) -> None:
        """Bytes from the far end; each arrives when DR is free (the host paces them)."""
        if not self._in_step():
            self.wrong_baud += len(data)
            return
        self.incoming.extend(data)
        self._next()

    def _next(self) -> None:
        cr1 = self.regs[0x0C]
        if self.incoming and not self.regs[0x00] & 0x20 and cr1 & 0x2000 and cr1 & 0x4:
            self.regs[0x04] = self.incoming.popleft()
            self.regs[0x00] |= 0x20

    def take_sent(self) -> bytes:
        out, self.sent = bytes(self.sent), []
        return out

    def line(self) -> bool:
        sr, cr1 = self.regs[0x00], self.regs[0x0C]
        return bool((cr1 & 0x20 and sr & 0x20) or (cr1 & 0x80 and sr & 0x80))


class Spi(Peripheral):
    """An SPI master (RM0090 28.5) in full duplex, 8-bit frames: a byte written to DR while
    SPE and MSTR are set is clocked out to the device whose chip select is low, and its
    answer waits in DR with RXNE. `device(mode, hz, byte)` answers; no device answers 0xFF."""

    def __init__(self, name: str, base: int, **options: object) -> None:
        self.clock = options["clock"]  # type: ignore[assignment]
        super().__init__(name, base, **options)

    def reset_values(self) -> dict[int, int]:
        return {0x00: 0, 0x08: 0x2, 0x0C: 0}

    def load(self, offset: int) -> int:
        if offset == 0x0C:
            self.regs[0x08] &= ~0x1
        return super().load(offset)

    def store(self, offset: int, value: int) -> None:
        if offset != 0x0C:
            super().store(offset, value)
            return
        cr1 = self.regs[0x00]
        if not (cr1 & 0x40 and cr1 & 0x4):
            return
        mode = cr1 & 0x3
        hz = self.options["pclk"]() >> (((cr1 >> 3) & 0x7) + 1)  # type: ignore[operator]
        answer = self.options["device"](mode, hz, value & 0xFF)  # type: ignore[operator]
        self.regs[0x0C] = 0xFF if answer is None else answer
        self.regs[0x08] |= 0x3


class Timer(Peripheral):
    """A general-purpose timer (RM0090 18.4), TIM2 to TIM5: an up-counter that the machine
    advances, an encoder interface (SMS 1-3) fed with edges of TI1 and TI2, and PWM mode 1
    and 2 on channel 1 (CCR1 over ARR + 1, polarity CC1P)."""

    def __init__(self, name: str, base: int, **options: object) -> None:
        self.clock = options["clock"]  # type: ignore[assignment]
        self.bits = int(options.get("bits", 16))  # type: ignore[arg-type]
        self.ti = [False, False]   # the levels of TI1 and TI2 at the pins
        super().__init__(name, base, **options)

    def reset_values(self) -> dict[int, int]:
        return {0x2C: (1 << self.bits) - 1, 0x24: 0}

    def store(self, offset: int, value: int) -> None:
        if offset in (0x24, 0x2C, 0x34):
            value &= (1 << self.bits) - 1
        if offset == 0x14 and value & 0x1:  # UG: reload the prescaler and the counter
            super().store(0x24, 0)
            return
        super().store(offset, value)

    def counting(self) -> bool:
        return bool(self.regs.get(0x00, 0) & 0x1) and self.clocked()

    # --- the encoder interface (RM0090 18.3.12, table 95) ---
    def _mapped(self, channel: int) -> tuple[bool, bool]:
        """(the input ICx is mapped on its own TIx, its polarity inverted)."""
        ccmr1, ccer = self.regs.get(0x18, 0), self.regs.get(0x20, 0)
        selection = (ccmr1 >> (0 if channel == 0 else 8)) & 0x3
        inverted = bool(ccer >> (1 if channel == 0 else 5) & 1)
        return selection == 1, inverted

    def tifp(self, channel: int) -> bool | None:
        """TI1FP1 (channel 0) or TI2FP2 (1): the channel's input, polarity applied; None when
        the channel is not an input on its own pin."""
        direct, inverted = self._mapped(channel)
        return (self.ti[channel] ^ inverted) if direct else None

    def edge(self, channel: int) -> None:
        """The pin TI1 (0) or TI2 (1) toggles."""
        before = (self.tifp(0), self.tifp(1))
        self.ti[channel] = not self.ti[channel]
        sms = self.regs.get(0x08, 0) & 0x7
        if not self.counting() or sms not in (1, 2, 3):
            return
        fp, other = self.tifp(channel), before[1 - channel]
        if fp is None or other is None:
            return
        if (sms == 1 and channel != 1) or (sms == 2 and channel != 0) or sms == 3:
            rising = fp
            # table 95: TI1FP1 rising counts down with TI2FP2 high; TI2FP2 rising counts up
            # with TI1FP1 high; a falling edge the other way
            up = (rising != other) if channel == 0 else (rising == other)
            self._count(1 if up else -1)

    def walk(self, channels: list[int]) -> None:
        """edge() for each channel in turn, the timer's configuration read once."""
        sms = self.regs.get(0x08, 0) & 0x7
        (d0, i0), (d1, i1) = self._mapped(0), self._mapped(1)
        if not (self.counting() and sms in (1, 2, 3) and d0 and d1):
            for channel in channels:
                self.edge(channel)
            return
        top = self.regs.get(0x2C, (1 << self.bits) - 1)
        cnt, ti = self.regs.get(0x24, 0), self.ti
        for channel in channels:
            a, b = ti[0] ^ i0, ti[1] ^ i1
            ti[channel] = not ti[channel]
            if channel == 0 and sms != 2:
                cnt += 1 if ((not a) != b) else -1        # TI1FP1 moved, TI2FP2 the other
            elif channel == 1 and sms != 1:
                cnt += 1 if ((not b) == a) else -1        # TI2FP2 moved, TI1FP1 the other
        self.regs[0x24] = cnt % (top + 1) if top else 0

    def _count(self, step: int) -> None:
        top = self.regs.get(0x2C, (1 << self.bits) - 1)
        cnt = self.regs.get(0x24, 0)
        self.regs[0x24] = (cnt + step) % (top + 1) if top else 0

    # --- PWM on channel 1 ---
    def duty(self) -> float:
        """The fraction of each period channel 1's output is active (high after CC1P)."""
        ccmr1, ccer = self.regs.get(0x18, 0), self.regs.get(0x20, 0)
        if not (self.counting() and ccer & 0x1 and (ccmr1 & 0x3) == 0):
            return 0.0
        mode = (ccmr1 >> 4) & 0x7
        arr, ccr = self.regs.get(0x2C, 0), self.regs.get(0x34, 0)
        high = min(ccr, arr + 1) / (arr + 1)
        if mode == 6:
            duty = high
        elif mode == 7:
            duty = 1.0 - high
        else:
            return 0.0
        return 1.0 - duty if ccer & 0x2 else duty

    def pwm_hz(self) -> float:
        psc, arr = self.regs.get(0x28, 0), self.regs.get(0x2C, 0)
        return self.options["clock_hz"]() / ((psc + 1) * (arr + 1))  # type: ignore[operator]


class Iwdg(Peripheral):
    """The independent watchdog (RM0090 21.4), counted down by the LSI: 0xCCCC starts it
    (nothing stops it), 0xAAAA reloads it, 0x5555 unlocks PR and RLR; at 0 it resets the
    part. `expires` is the guest time (s) it runs out at, or None."""

    def reset(self) -> None:
        super().reset()
        self.unlocked = False
        self.expires: float | None = None

    def reset_values(self) -> dict[int, int]:
        return {0x04: 0, 0x08: 0xFFF}

    def timeout_s(self) -> float:
        divider = 4 << min(self.regs[0x04] & 0x7, 6)
        return (self.regs[0x08] + 1) * divider / float(self.options["lsi_hz"])  # type: ignore[arg-type]

    def store(self, offset: int, value: int) -> None:
        now: Callable[[], float] = self.options["now"]  # type: ignore[assignment]
        if offset == 0x00:
            key = value & 0xFFFF
            if key == 0xCCCC or (key == 0xAAAA and self.expires is not None):
                self.expires = now() + self.timeout_s()
            self.unlocked = key == 0x5555
        elif offset in (0x04, 0x08) and self.unlocked:
            super().store(offset, value & (0x7 if offset == 0x04 else 0xFFF))
