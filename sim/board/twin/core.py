"""The Cortex-M4 of the twin: unicorn executes the instructions, and this module adds what an
instruction-set emulator leaves out of an M-profile part (ARMv7-M ARM, B1.5 and B3):

- the exception model: entry with the basic or the FP-extended frame (8-byte aligned, the
  stacked xPSR's bit 9 marking the alignment), EXC_RETURN, tail-chaining and preemption by
  priority, PRIMASK, and a HardFault for a bus error;
- the System Control Space: SysTick, the NVIC's enable, pending, active and priority
  registers, and the SCB's VTOR, AIRCR (SYSRESETREQ), SHPR and CPACR;
- the guest clock: one cycle per instruction, counted per translated block (the Cortex-M4
  retires most instructions in one cycle; loads, branches and divides take more, so a tick's
  work here is a lower bound of the part's).

The device's peripherals (peripherals.py) sit on the bus (machine.py) this core calls.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

from unicorn import (
    UC_ARCH_ARM,
    UC_HOOK_BLOCK,
    UC_HOOK_INTR,
    UC_MODE_MCLASS,
    UC_MODE_THUMB,
    UC_PROT_ALL,
    Uc,
    UcError,
)
from unicorn import arm_const as arm

from derive.errors import ToolFailure

HARDFAULT, SYSTICK, IRQ0 = 3, 15, 16
EXCP_EXCEPTION_EXIT = 8            # unicorn's interrupt number for a branch to EXC_RETURN
WFI = 0xBF30                       # the Thumb encoding of WFI
SPIN = 0xE7FE                      # `b .`: a loop that waits for nothing but a reset
BASIC_FRAME, FP_FRAME = 0x20, 0x68
_CORE = [getattr(arm, f"UC_ARM_REG_{r}") for r in ("R0", "R1", "R2", "R3", "R12", "LR")]
_FP = [getattr(arm, f"UC_ARM_REG_S{i}") for i in range(16)]
_PC, _SP, _XPSR = arm.UC_ARM_REG_PC, arm.UC_ARM_REG_SP, arm.UC_ARM_REG_XPSR
_CONTROL, _PRIMASK, _FPSCR = arm.UC_ARM_REG_CONTROL, arm.UC_ARM_REG_PRIMASK, arm.UC_ARM_REG_FPSCR
FPCA = 0x4                         # CONTROL.FPCA: the thread's FP context is live


class TwinFault(ToolFailure):
    """The image did something the part would not survive, or that the twin does not model."""


WIDE = (0x1D, 0x1E, 0x1F)  # a halfword's top five bits that start a 32-bit Thumb-2 instruction


def thumb_lengths(code: bytes) -> int:
    """Instructions in a block of Thumb-2 code."""
    n, i = 0, 0
    while i < len(code):
        i += 4 if code[i + 1] >> 3 in WIDE else 2
        n += 1
    return n


class SysTick:
    """The core's 24-bit down-counter (ARMv7-M B3.3), clocked by the core clock (CLKSOURCE 1)
    or the STM32's HCLK / 8: a wrap 1 -> 0 sets COUNTFLAG and, with TICKINT, pends SysTick."""

    def __init__(self, core: Core) -> None:
        self.core = core
        self.reset()

    def reset(self) -> None:
        self.csr, self.rvr = 0, 0
        self.origin = 0            # the cycle the counter was last cleared (CVR written)
        self.flag_from = 0         # COUNTFLAG covers wraps after this cycle

    @property
    def divider(self) -> int:
        return 1 if self.csr & 0x4 else 8

    def period(self) -> int:
        return (self.rvr + 1) * self.divider

    def running(self) -> bool:
        return bool(self.csr & 0x1) and self.rvr > 0

    def next_wrap(self, after: int) -> int | None:
        """The first cycle > after at which the counter reaches 0."""
        if not self.running():
            return None
        first = self.origin + self.divider * (1 + self.rvr)
        if after < first:
            return first
        return first + ((after - first) // self.period() + 1) * self.period()

    def wrapped(self, start: int, end: int) -> bool:
        if not self.running():
            return False
        w = self.next_wrap(start)
        return w is not None and w <= end

    def read(self, offset: int) -> int:
        now = self.core.cycles
        if offset == 0x0:
            value = self.csr | (0x10000 if self.wrapped(self.flag_from, now) else 0)
            self.flag_from = now
            return value
        if offset == 0x4:
            return self.rvr
        if offset == 0x8:
            if not self.running():
                return 0
            ticks = (now - self.origin) // self.divider
            return 0 if ticks == 0 else self.rvr - ((ticks - 1) % (self.rvr + 1))
        if offset == 0xC:
            return 0x40000000 | (self.core.clock_hz // 8 // 100 - 1)  # TENMS at HCLK / 8
        return 0

    def write(self, offset: int, value: int) -> None:
        now = self.core.cycles
        if offset == 0x0:
            was = self.running()
            self.csr = value & 0x7
            if self.running() and not was:
                self.origin = now
        elif offset == 0x4:
            self.rvr = value & 0xFFFFFF
        elif offset == 0x8:
            self.origin, self.flag_from = now, now


class Nvic:
    """Enable, pending, active and priority state of the exceptions (B3.4), level-sensitive
    device lines: a line still asserted when its handler returns is pending again."""

    def __init__(self, irqs: int, priority_bits: int) -> None:
        self.irqs, self.mask = irqs, (0xFF << (8 - priority_bits)) & 0xFF
        self.reset()

    def reset(self) -> None:
        self.enabled: set[int] = set()
        self.pending: set[int] = set()
        self.active: list[int] = []
        self.priority = [0] * (IRQ0 + self.irqs)
        self.priority[HARDFAULT] = -1

    def set_priority(self, exception: int, value: int) -> None:
        if exception != HARDFAULT:
            self.priority[exception] = value & self.mask

    def execution_priority(self, primask: bool) -> int:
        levels = [self.priority[e] for e in self.active]
        if primask:
            levels.append(0)
        return min(levels, default=256)

    def next(self, primask: bool) -> int | None:
        """The pending exception to take now: the most urgent that preempts, or None."""
        ready = [e for e in self.pending if e < IRQ0 or (e - IRQ0) in self.enabled]
        if not ready:
            return None
        best = min(ready, key=lambda e: (self.priority[e], e))
        return best if self.priority[best] < self.execution_priority(primask) else None

    def wakes(self) -> bool:
        """An enabled pending exception (it ends WFI even under PRIMASK)."""
        return any(e < IRQ0 or (e - IRQ0) in self.enabled for e in self.pending)


class Core:
    """The CPU, its memory and the SCS; `bus` maps a peripheral address to (read, write)."""

    def __init__(self, memory: list[tuple[int, int]], bus_regions: list[tuple[int, int]],
                 bus: Callable[[int], object], irqs: int, priority_bits: int,
                 vector_base: int) -> None:
        self.uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB | UC_MODE_MCLASS)
        self.uc.ctl_set_cpu_model(arm.UC_CPU_ARM_CORTEX_M4)
        for base, size in memory:
            self.uc.mem_map(base, size, UC_PROT_ALL)
        self.bus = bus
        for base, size in bus_regions:
            self.uc.mmio_map(base, size, self._bus_read, base, self._bus_write, base)
        self.uc.mmio_map(0xE000E000, 0x1000, self._scs_read, None, self._scs_write, None)
        self.uc.hook_add(UC_HOOK_BLOCK, self._block)
        self.uc.hook_add(UC_HOOK_INTR, self._interrupt)
        self.nvic = Nvic(irqs, priority_bits)
        self.systick = SysTick(self)
        self.vector_base = vector_base
        self.cycles = 0
        self.clock_hz = 16_000_000
        self.deadline = 0
        self.stop: str | None = None
        self.changed = False
        self.systick_blocked = False   # a fault: SysTick stops reaching the core until a reset
        self.thread_stuck = False      # a fault: thread mode makes no progress until a reset
        self.lines: Callable[[], set[int]] = set  # the device lines asserted now
        self.resets: list[tuple[int, str]] = []   # (cycle, why)
        self.reset_request: str | None = None
        self.cpacr = 0
        self.fault: str | None = None
        self._lengths: dict[tuple[int, int], tuple[int, bool]] = {}
        self.pc = 0

    # --- the guest clock ---
    def _block(self, uc: Uc, address: int, size: int, _: object) -> None:
        key = (address, size)
        known = self._lengths.get(key)
        if known is None:
            code = bytes(uc.mem_read(address, size))
            known = (thumb_lengths(code), size == 2 and struct.unpack("<H", code)[0] == SPIN)
            self._lengths[key] = known
        if known[1]:
            self.stop = "spin"
            uc.emu_stop()
            return
        if self.cycles >= self.deadline or self.changed:
            self.stop = "interrupt" if self.changed else "deadline"
            self.changed = False
            uc.emu_stop()
            return
        self.cycles += known[0]

    def blocks_entered(self) -> list[tuple[int, int]]:
        """(address, bytes) of every translated block the core has entered."""
        return list(self._lengths)

    def _interrupt(self, uc: Uc, number: int, _: object) -> None:
        self.stop = "return" if number == EXCP_EXCEPTION_EXIT else f"exception {number}"
        uc.emu_stop()

    def interrupt_changed(self) -> None:
        """A write that may have raised an interrupt (or asked for a reset): it is taken at
        the next block boundary (stopping inside the access would run its instruction twice)."""
        self.changed = True

    # --- the bus ---
    def _bus_read(self, uc: Uc, offset: int, size: int, base: int) -> int:
        return self.bus(base + offset).read(base + offset, size)

    def _bus_write(self, uc: Uc, offset: int, size: int, value: int, base: int) -> None:
        self.bus(base + offset).write(base + offset, size, value)

    def _scs_read(self, uc: Uc, offset: int, size: int, _: object) -> int:
        word = self._scs_word(offset & ~3)
        return (word >> (8 * (offset & 3))) & ((1 << (8 * size)) - 1)

    def _scs_word(self, offset: int) -> int:
        if 0x10 <= offset < 0x20:
            return self.systick.read(offset - 0x10)
        if 0x100 <= offset < 0x200:  # ISER and ICER both read the enables
            return self._bits(self.nvic.enabled, (offset & 0x7F) // 4)
        if 0x200 <= offset < 0x300:
            return self._bits({e - IRQ0 for e in self.nvic.pending if e >= IRQ0}, (offset & 0x7F) // 4)
        if 0x300 <= offset < 0x380:
            return self._bits({e - IRQ0 for e in self.nvic.active if e >= IRQ0}, (offset & 0x7F) // 4)
        if 0x400 <= offset < 0x400 + self.nvic.irqs:
            irq = offset - 0x400
            return sum(self.nvic.priority[IRQ0 + irq + i] << (8 * i) for i in range(4)
                       if irq + i < self.nvic.irqs)
        return {0xD00: 0x410FC241, 0xD08: self.vector_base, 0xD0C: 0xFA050000,
                0xD88: self.cpacr}.get(offset, 0)

    @staticmethod
    def _bits(numbers: set[int], word: int) -> int:
        return sum(1 << (n - 32 * word) for n in numbers if 32 * word <= n < 32 * word + 32)

    def _scs_write(self, uc: Uc, offset: int, size: int, value: int, _: object) -> None:
        if 0x10 <= offset < 0x20:
            self.systick.write(offset - 0x10, value)
            self.interrupt_changed()
        elif 0x100 <= offset < 0x300:
            self._nvic_write(offset, value)
            self.interrupt_changed()
        elif 0x400 <= offset < 0x400 + self.nvic.irqs:
            for i in range(size):
                if offset - 0x400 + i < self.nvic.irqs:
                    self.nvic.set_priority(IRQ0 + offset - 0x400 + i, (value >> (8 * i)) & 0xFF)
        elif offset == 0xD08:
            self.vector_base = value & 0xFFFFFF80
        elif offset == 0xD0C:
            if (value >> 16) == 0x05FA and value & 0x4:
                self.reset_request = "SYSRESETREQ"
                self.interrupt_changed()
        elif 0xD18 <= offset < 0xD24:
            for i in range(size):
                exception = 4 + (offset - 0xD18) + i
                self.nvic.set_priority(exception, (value >> (8 * i)) & 0xFF)
        elif offset == 0xD88:
            self.cpacr = value

    def _nvic_write(self, offset: int, value: int) -> None:
        word = (offset & 0x7F) // 4
        irqs = {32 * word + b for b in range(32) if value >> b & 1 and 32 * word + b < self.nvic.irqs}
        if offset < 0x180:
            self.nvic.enabled |= irqs
        elif offset < 0x200:
            self.nvic.enabled -= irqs
        elif offset < 0x280:
            self.nvic.pending |= {IRQ0 + i for i in irqs}
        else:
            self.nvic.pending -= {IRQ0 + i for i in irqs}

    # --- reset and exceptions ---
    def reset(self, why: str) -> None:
        """The core's reset: SP and PC from the vector table, SCS state cleared (RAM kept)."""
        self.resets.append((self.cycles, why))
        self.nvic.reset()
        self.systick.reset()
        self.vector_base, self.cpacr = 0x08000000, 0
        self.reset_request = None
        self.systick_blocked = self.thread_stuck = False
        sp, pc = struct.unpack("<II", bytes(self.uc.mem_read(self.vector_base, 8)))
        for reg in (*_CORE, *_FP):
            self.uc.reg_write(reg, 0)
        self.uc.reg_write(_CONTROL, 0)
        self.uc.reg_write(_PRIMASK, 0)
        self.uc.reg_write(_SP, sp)
        self.uc.reg_write(_XPSR, 0x01000000)
        self.pc = pc & ~1

    def _read32(self, address: int) -> int:
        return struct.unpack("<I", bytes(self.uc.mem_read(address, 4)))[0]

    def _enter(self, exception: int, return_address: int) -> None:
        """Exception entry (B1.5.6): the frame pushed on the main stack, then the handler."""
        uc = self.uc
        control = uc.reg_read(_CONTROL)
        if control & 0x2:
            raise TwinFault("the image runs its thread on the process stack (CONTROL.SPSEL): "
                            "the twin models the main stack only")
        fp = bool(control & FPCA)
        size = FP_FRAME if fp else BASIC_FRAME
        sp = uc.reg_read(_SP)
        align = sp & 0x4
        sp = (sp - align) - size
        xpsr = uc.reg_read(_XPSR) | (0x200 if align else 0)
        words = [uc.reg_read(r) for r in _CORE] + [return_address, xpsr]
        frame = struct.pack("<8I", *words)
        if fp:
            frame += struct.pack("<16I", *(uc.reg_read(r) for r in _FP))
            frame += struct.pack("<2I", uc.reg_read(_FPSCR), 0)
        try:
            uc.mem_write(sp, frame)
        except UcError as error:
            raise TwinFault(f"exception entry: the stack at 0x{sp:08x} is not memory ({error})") from None
        nested = bool(self.nvic.active)
        exc_return = (0xFFFFFFF1 if nested else 0xFFFFFFF9) & ~(0x10 if fp else 0)
        uc.reg_write(_SP, sp)
        uc.reg_write(arm.UC_ARM_REG_LR, exc_return)
        uc.reg_write(_CONTROL, control & ~FPCA)
        self.nvic.pending.discard(exception)
        self.nvic.active.append(exception)
        handler = self._read32(self.vector_base + 4 * exception)
        self.pc = handler & ~1

    def _return(self, exc_return: int) -> None:
        """Exception return (B1.5.8): the frame popped as the handler left it."""
        uc = self.uc
        if exc_return not in (0xFFFFFFF1, 0xFFFFFFF9, 0xFFFFFFE1, 0xFFFFFFE9) or not self.nvic.active:
            raise TwinFault(f"exception return with EXC_RETURN 0x{exc_return:08x}, which this "
                            "main-stack image cannot have made")
        fp = not exc_return & 0x10
        sp = uc.reg_read(_SP)
        frame = bytes(uc.mem_read(sp, FP_FRAME if fp else BASIC_FRAME))
        words = struct.unpack("<8I", frame[:BASIC_FRAME])
        for reg, value in zip(_CORE, words[:6], strict=True):
            uc.reg_write(reg, value)
        if fp:
            for reg, value in zip(_FP, struct.unpack("<16I", frame[0x20:0x60]), strict=True):
                uc.reg_write(reg, value)
            uc.reg_write(_FPSCR, struct.unpack("<I", frame[0x60:0x64])[0])
        xpsr = words[7]
        sp += (FP_FRAME if fp else BASIC_FRAME) + (4 if xpsr & 0x200 else 0)
        uc.reg_write(_SP, sp)
        uc.reg_write(_XPSR, xpsr & ~0x3FF)
        control = uc.reg_read(_CONTROL)
        uc.reg_write(_CONTROL, (control | FPCA) if fp else (control & ~FPCA))
        self.nvic.active.pop()
        self.pc = words[6] & ~1

    def _pend_lines(self) -> None:
        for irq in self.lines():
            self.nvic.pending.add(IRQ0 + irq)

    def _take(self) -> bool:
        self._pend_lines()
        exception = self.nvic.next(bool(self.uc.reg_read(_PRIMASK) & 1))
        if exception is None:
            return False
        self._enter(exception, self.pc)
        return True

    def pend_systick_wraps(self, start: int, end: int) -> None:
        if self.systick_blocked:
            return
        if self.systick.csr & 0x2 and self.systick.wrapped(start, end):
            self.nvic.pending.add(SYSTICK)

    def run(self, until: int) -> str:
        """Execute to cycle `until` (SysTick's wraps on the way pend its exception):
        "deadline" when it is reached, "reset" at once after a reset request (the machine then
        resets the part). Time spent in WFI (or in a `b .`) with nothing to wake the core is skipped."""
        self.sleeping = False
        while True:
            while self._take():
                pass
            wrap = self.systick.next_wrap(self.cycles)
            self.deadline = until if wrap is None else min(until, wrap)
            if self.cycles >= until:
                return "deadline"
            start = self.cycles
            if self.thread_stuck and not self.nvic.active:  # as if a `b .` at its pc
                self.cycles = self.deadline
                self.pend_systick_wraps(start, self.cycles)
                continue
            self.stop = None
            try:
                self.uc.emu_start(self.pc | 1, 0xFFFFFFFF)
            except UcError as error:
                self.pc = self.uc.reg_read(_PC)
                self.fault = f"{error} at 0x{self.pc:08x}"
                self.nvic.pending.add(HARDFAULT)
                continue
            self.pc = self.uc.reg_read(_PC)
            if self.stop == "spin" or (self.stop is None and self._at_wfi()):
                self._pend_lines()
                if not self.nvic.wakes():
                    self.sleeping = True
                    self.cycles = max(self.cycles, self.deadline)
            self.pend_systick_wraps(start, self.cycles)
            if self.reset_request is not None:  # the machine resets the part (reset_request says why)
                return "reset"
            if self.stop == "return":
                self._return(self.pc | 1)
            elif self.stop not in (None, "interrupt", "deadline", "spin"):
                raise TwinFault(f"{self.stop} at 0x{self.pc:08x}: the twin does not model it")
            if self.nvic.pending:
                self.sleeping = False

    def _at_wfi(self) -> bool:
        return struct.unpack("<H", bytes(self.uc.mem_read(self.pc - 2, 2)))[0] == WFI
