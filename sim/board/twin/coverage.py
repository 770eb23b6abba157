"""Which of the board file's instructions the twin executed: the flight ELF's disassembly of
every function the board file's object defines, against the blocks the twin's core entered.
Without debug information in the image an instruction stands for a line; a function the
compiler inlined is counted inside its caller."""

from __future__ import annotations

import re
from pathlib import Path

from codegen.firmware import Image, _run, symbols, tool
from sim.board.twin.core import WIDE, Core

_INSN = re.compile(r"^\s*([0-9a-f]+):\s+(?:[0-9a-f]{4}\s?){1,2}\s+(\S+)")


def board_functions(image: Image, board: Path) -> dict[str, tuple[int, int]]:
    """name -> (address, size) in the ELF of each function the board file's object defines."""
    obj = image.objects[board.name]
    names = {line.split()[-1] for line in _run([tool("nm"), "--defined-only", str(obj)]).splitlines()
             if len(line.split()) == 3 and line.split()[1] in "tT"}
    table = symbols(image.elf)
    return {name: (table[name][0] & ~1, table[name][1]) for name in sorted(names) if name in table}


def instructions(image: Image, start: int, size: int) -> list[int]:
    """The addresses of the instructions in [start, start + size), literal pools left out."""
    text = _run([tool("objdump"), "-d", f"--start-address={start:#x}",
                 f"--stop-address={start + size:#x}", str(image.elf)])
    out = []
    for line in text.splitlines():
        m = _INSN.match(line)
        if m and not m.group(2).startswith("."):
            out.append(int(m.group(1), 16))
    return out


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
    """Per function of the board file and in all: instructions, and those executed in any run."""
    hit: set[int] = set()
    for core in cores:
        hit |= executed(core)
    rows, total, covered = {}, 0, 0
    for name, (start, size) in board_functions(image, board).items():
        insns = instructions(image, start, size)
        done = sum(1 for a in insns if a in hit)
        rows[name] = {"instructions": len(insns), "executed": done}
        total, covered = total + len(insns), covered + done
    return {"functions": rows, "instructions": total, "executed": covered,
            "share": covered / total if total else 0.0}
