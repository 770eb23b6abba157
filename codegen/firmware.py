"""Cross-compile generated/<stem>/firmware with Debian's arm-none-eabi toolchain.

Two images: the flight image (SysTick control loop, HAL) and the processor-in-the-loop
image (semihosting file I/O). Outputs ELF, .bin and .hex into the build folder.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from derive.errors import ToolchainMissing, ToolFailure, UserError

TARGETS = {
    "cortex-m4f": ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"],
}
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-Wdouble-promotion",
          "-ffunction-sections", "-fdata-sections", "-ffp-contract=off"]


@dataclass(frozen=True)
class Image:
    elf: Path
    bin: Path
    hex: Path
    text: int
    data: int
    bss: int
    controller: Path  # balance.o, the generated controller's object file


def tool(name: str) -> str:
    path = shutil.which(f"arm-none-eabi-{name}")
    if path is None:
        raise ToolchainMissing(f"arm-none-eabi-{name} not found: install gcc-arm-none-eabi and "
                               "libnewlib-arm-none-eabi (make setup does)")
    return path


def _run(cmd: list[str]) -> str:
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        first = (run.stderr.strip().splitlines() or ["no output"])[0]
        raise ToolFailure(f"{Path(cmd[0]).name} failed: {first}")
    return run.stdout


def size(elf: Path) -> tuple[int, int, int]:
    out = _run([tool("size"), str(elf)]).splitlines()[1].split()
    return int(out[0]), int(out[1]), int(out[2])


FIRMWARE_SRC = Path(__file__).parent / "firmware_src"  # start-up, linker script, HAL, main loops
BOARD_START = FIRMWARE_SRC / "hal_board.c"            # the starting point of a user's board file


def board_file(path: Path) -> tuple[Path, bool]:
    """The user's board file at `path`, written from the starting point where none exists
    (never overwritten). Returns (path, whether it was just written)."""
    if path.exists():
        return path, False
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(BOARD_START, path)
    except OSError as exc:
        raise UserError(f"{path}: cannot write the board file ({exc.strerror})") from None
    return path, True


def build(generated: Path, out: Path, pil: bool = False, target: str = "cortex-m4f",
          board: Path = BOARD_START) -> Image:
    """The flight image (main.c's SysTick loop with `board` as the HAL) or the PIL image, from
    the generated c/ and the toolchain's firmware_src/."""
    c = generated / "c"
    out.mkdir(parents=True, exist_ok=True)
    name = "pil" if pil else "balance"
    sources = [FIRMWARE_SRC / "startup.c", c / "balance.c"]
    if pil:
        sources.append(FIRMWARE_SRC / "pil_main.c")
        link = ["-DBALANCE_SEMIHOSTING", "--specs=rdimon.specs", "-Wl,--start-group", "-lc",
                "-lrdimon", "-lm", "-Wl,--end-group"]
    else:
        sources += [FIRMWARE_SRC / "main.c", board]
        link = ["--specs=nano.specs", "-lm"]
    elf = out / f"{name}.elf"
    controller = out / "balance.o"
    _run([tool("gcc"), *TARGETS[target], *CFLAGS, "-c", str(c / "balance.c"), "-o", str(controller)])
    sources[sources.index(c / "balance.c")] = controller
    _run([tool("gcc"), *TARGETS[target], *CFLAGS, "-nostartfiles", "-I", str(c), "-I",
          str(FIRMWARE_SRC), "-T", str(FIRMWARE_SRC / "linker.ld"), "-Wl,--gc-sections",
          f"-Wl,-Map={out / name}.map", *map(str, sources), *link, "-o", str(elf)])
    _run([tool("objcopy"), "-O", "binary", str(elf), str(out / f"{name}.bin")])
    _run([tool("objcopy"), "-O", "ihex", str(elf), str(out / f"{name}.hex")])
    text, data, bss = size(elf)
    return Image(elf, out / f"{name}.bin", out / f"{name}.hex", text, data, bss, controller)


def symbols(elf: Path) -> dict[str, tuple[int, int]]:
    """name -> (address, size) of every function symbol."""
    table = {}
    for line in _run([tool("nm"), "-S", "--defined-only", str(elf)]).splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in "tT":
            table[parts[3]] = (int(parts[0], 16), int(parts[1], 16))
    return table


def controller_functions(image: Image) -> dict[str, tuple[int, int]]:
    """The functions balance_step runs on the target, name -> (address, size): those of
    balance.o and every routine they call, transitively (libm, the soft-float library)."""
    table = symbols(image.elf)
    own = [line.split()[-1] for line in _run([tool("nm"), "--defined-only",
                                              str(image.controller)]).splitlines()
           if line.split()[-2] in "tT"]
    listing = _run([tool("objdump"), "-d", "--no-show-raw-insn", str(image.elf)])
    bodies = dict(re.findall(r"<([\w.]+)>:\n(.*?)(?:\n\n|\Z)", listing, re.S))
    found: set[str] = set()
    stack = [n for n in own if n in table]
    while stack:
        name = stack.pop()
        if name not in found:
            found.add(name)
            stack += [callee for callee in re.findall(r"\bb(?:l|lx|x)?(?:\.[nw])?\s+[0-9a-f]+ <([\w.]+)>",
                                                      bodies.get(name, ""))
                      if callee in table and callee not in found]
    return {name: table[name] for name in sorted(found)}


def double_precision_routines(elf: Path) -> list[str]:
    names = _run([tool("nm"), str(elf)])
    return sorted(set(re.findall(r"__aeabi_d\w+", names)))
