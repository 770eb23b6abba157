"""Which lines of the board file the twin executed: the flight ELF's line table (its DWARF,
`-g`, which changes no code) maps each instruction to a line of the source, inlined
helpers included, and a line is covered when the twin's core entered a block holding one of
its instructions. The lines are grouped by the function of the board file they are in."""

from __future__ import annotations

import re
from pathlib import Path

from codegen.firmware import Image, _run, tool
from sim.board.twin.core import WIDE, Core

_INSN = re.compile(r"^\s*([0-9a-f]+):\s+(?:[0-9a-f]{4}\s?){1,2}\s+(\S+)")
_FUNCTION = re.compile(r"^(?:static\s+)?(?:[A-Za-z_][\w\s\*]*?)\b([A-Za-z_]\w*)\s*\([^;]*\)\s*(\{.*)?$")
# The board file's drivers: what touches the part and the robot's devices (the rest of the
# file is the HIL link's protocol, which the UART HIL runs)
DRIVERS = ("ring_put", "ring_get", "ring_clear", "usart_irq", "USART1_IRQHandler",
           "USART2_IRQHandler", "usart_send", "usart_init", "wait_set", "clock_init", "bus_hz",
           "apb1_hz", "apb2_hz", "gpio_af", "gpio_output", "pins_init", "spi_byte", "imu_transfer",
           "imu_write", "imu_init", "be16", "imu_filter_burst", "imu_tilt", "encoder_init",
           "encoder_y", "motor_init", "servo_collect", "hal_init", "hal_motor_force_n",
           "hal_ankle_torque_nm", "hal_watchdog_kick", "hal_outputs_off")


def functions(source: str) -> dict[int, str]:
    """line number (1-based) -> the function of the source it is in, for every line inside
    a function definition."""
    out, current = {}, None
    for number, line in enumerate(source.splitlines(), start=1):
        m = _FUNCTION.match(line)
        if m and not line.rstrip().endswith(";") and current is None:
            current = m.group(1)
            if line.rstrip().endswith("}"):
                out[number] = current
                current = None
                continue
        if current is not None:
            out[number] = current
            if line.startswith("}"):
                current = None
    return out


def line_table(image: Image, board: Path) -> dict[int, int]:
    """instruction address -> line of the board file, for every instruction of the board
    file's (literal pools and alignment padding left out)."""
    rows = []
    for line in _run([tool("objdump"), "--dwarf=decodedline", str(image.elf)]).splitlines():
        parts = line.split()
        if len(parts) >= 3 and parts[1].isdigit() and parts[2].startswith("0x"):
            rows.append((int(parts[2], 16), parts[0] == board.name, int(parts[1])))
    rows.sort(key=lambda r: r[0])  # stable: at one address the last row is the line
    starts = [r[0] for r in rows]
    table = {}
    for line in _run([tool("objdump"), "-d", str(image.elf)]).splitlines():
        m = _INSN.match(line)
        if not m or m.group(2).startswith(".") or m.group(2) == "nop":
            continue
        address = int(m.group(1), 16)
        i = _last_at_or_below(starts, address)
        if i is not None and rows[i][1]:
            table[address] = rows[i][2]
    return table


def _last_at_or_below(starts: list[int], address: int) -> int | None:
    import bisect

    i = bisect.bisect_right(starts, address) - 1
    return i if i >= 0 else None


def executed(core: Core) -> set[int]:
    """The addresses of the instructions in every block the core entered."""
    out: set[int] = set()
    for address, size in core.blocks_entered():
        code = bytes(core.uc.mem_read(address, size))
        i = 0
        while i < size:
            out.add(address + i)
            i += 4 if code[i + 1] >> 3 in WIDE else 2
    return out


def coverage(image: Image, board: Path, cores: list[Core]) -> dict[str, object]:
    """Per function of the board file: its lines with code, and those the twin executed in
    any of the runs; the drivers' share (DRIVERS) and the whole file's."""
    hit: set[int] = set()
    for core in cores:
        hit |= executed(core)
    table = line_table(image, board)
    covered: dict[int, bool] = {}
    for address, line in table.items():
        covered[line] = covered.get(line, False) or address in hit
    owner = functions(board.read_text())
    rows: dict[str, dict[str, int]] = {}
    for line, done in sorted(covered.items()):
        row = rows.setdefault(owner.get(line, "(outside a function)"), {"lines": 0, "executed": 0})
        row["lines"] += 1
        row["executed"] += int(done)
    drivers = [r for name, r in rows.items() if name in DRIVERS]
    d_lines, d_done = sum(r["lines"] for r in drivers), sum(r["executed"] for r in drivers)
    a_lines, a_done = sum(r["lines"] for r in rows.values()), sum(r["executed"] for r in rows.values())
    return {"functions": rows, "driver_lines": d_lines, "driver_executed": d_done,
            "driver_share": d_done / d_lines if d_lines else 0.0,
            "lines": a_lines, "executed": a_done, "share": a_done / a_lines if a_lines else 0.0}
