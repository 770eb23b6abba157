"""Cross-compile a generated controller with Debian's arm-none-eabi toolchain.

Three images, each source compiled to its own object file and linked with the target's
linker script:
- flight: start-up, the vector table (the part's, with its device interrupts, where the
  target has a board support package; else the core's), main.c's SysTick loop, the
  supervisor (arming, fall cut-off, sensor faults), balance.o, the link's framing and
  payloads, the wCK servo protocol, the build ID note and the board file (the HAL);
- hil: the same objects and script with the simulation board file hal_sim.c instead;
- pil: start-up, balance.o and pil_main.c (semihosting file I/O, no HAL).
Outputs ELF, .bin and .hex into the build folder.
"""

from __future__ import annotations

import hashlib
import re
import shutil
import string
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

from codegen import tool_cache
from codegen.paths import whole
from derive.errors import ToolchainMissing, ToolFailure, UserError, require_tool


@dataclass(frozen=True)
class Target:
    """A processor the images are built for, and the QEMU machine that boots it."""

    cflags: tuple[str, ...]
    machine: str             # qemu-system-arm -M
    flash: tuple[int, int]   # origin, length (bytes)
    ram: tuple[int, int]
    systick_hz: int          # the emulated part's SysTick clock (the HIL board file's tick)
    usual_clock_hz: int      # a usual core clock of such a part (the target table in docs/results.md)
    part: str                # the real part the image is for (and QEMU's machine runs)
    openocd: str             # openocd's target script for such a part (balance flash)
    board: str | None = None  # firmware_src/boards/<board>/: the part's board support


_K = 1024
TARGETS = {
    "cortex-m4f": Target(("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"),
                         "netduinoplus2", (0x08000000, 1024 * _K), (0x20000000, 128 * _K),
                         168_000_000, 168_000_000, "STM32F405 (netduinoplus2)", "target/stm32f4x.cfg",
                         "stm32f405"),
    "cortex-m7": Target(("-mcpu=cortex-m7", "-mthumb", "-mfpu=fpv5-sp-d16", "-mfloat-abi=hard"),
                        "mps2-an500", (0x00000000, 4096 * _K), (0x20000000, 4096 * _K),
                        25_000_000, 216_000_000, "Cortex-M7 (MPS2 AN500; an STM32F7 runs 216 MHz)",
                        "target/stm32f7x.cfg"),
    "cortex-m3": Target(("-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft"),
                        "mps2-an385", (0x00000000, 4096 * _K), (0x20000000, 4096 * _K),
                        25_000_000, 72_000_000, "Cortex-M3 (MPS2 AN385; an STM32F103 runs 72 MHz)",
                        "target/stm32f1x.cfg"),
    "cortex-m0": Target(("-mcpu=cortex-m0", "-mthumb", "-mfloat-abi=soft"),
                        "microbit", (0x00000000, 256 * _K), (0x20000000, 16 * _K),
                        16_000_000, 16_000_000, "nRF51822 (micro:bit)", "target/nrf51.cfg"),
}
DEFAULT_TARGET = "cortex-m4f"
IMAGES = ("flight", "hil", "pil", "pil-imu")  # pil-imu: the board's tilt filter alone
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-Wdouble-promotion",
          "-ffunction-sections", "-fdata-sections", "-ffp-contract=off",
          "-g"]  # debug information only (no change to the code): the twin's line coverage


@dataclass(frozen=True)
class Image:
    elf: Path
    bin: Path
    hex: Path
    text: int
    data: int
    bss: int
    objects: dict[str, Path]  # source name -> its object file (balance.c -> balance.o)
    target: str
    build_id: bytes

    @property
    def controller(self) -> Path:
        """balance.o, the generated controller's object file."""
        return self.objects["balance.c"]


def tool(name: str) -> str:
    return require_tool(f"arm-none-eabi-{name}", "gcc-arm-none-eabi and libnewlib-arm-none-eabi")


def _run(cmd: list[str]) -> str:
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        first = (run.stderr.strip().splitlines() or ["no output"])[0]
        raise ToolFailure(f"{Path(cmd[0]).name} failed: {first}")
    return run.stdout


_ERROR = re.compile(r"error|undefined reference|multiple definition|overflow", re.I)


def _run_board(cmd: list[str], board: Path, what: str) -> None:
    """A step that fails because of the board file: the user's input, one line and exit 2,
    with the tool's first error."""
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        lines = run.stderr.strip().splitlines() or ["no output"]
        first = next((line for line in lines if _ERROR.search(line)), lines[0])
        raise UserError(f"{board}: {what}: {first.strip()}")


def size(elf: Path) -> tuple[int, int, int]:
    out = _run([tool("size"), str(elf)]).splitlines()[1].split()
    return int(out[0]), int(out[1]), int(out[2])


FIRMWARE_SRC = Path(__file__).parent / "firmware_src"  # start-up, linker script, HAL, main loops
BOARD_GENERIC = FIRMWARE_SRC / "hal_board.c"          # a board file's starting point, any part
BOARD_SIM = FIRMWARE_SRC / "hal_sim.c"                # the HIL board file: the robot on the host
LOOP_SOURCES = ("startup.c", "main.c", "supervisor.c")
SUPPORT_SOURCES = ("link.c", "wck.c", "build_id.c", "params.c", "experiment.c")  # link, servo,
# build ID, live table, experiment plan


def board_dir(target_name: str) -> Path | None:
    """firmware_src/boards/<part>/ of a target with a board support package."""
    name = target(target_name).board
    return FIRMWARE_SRC / "boards" / name if name else None


def board_start(target_name: str) -> Path:
    """Where a board file for the target starts from: its part's board support, if any."""
    part = board_dir(target_name)
    return part / "hal_board.c" if part else BOARD_GENERIC


BOARD_START = FIRMWARE_SRC / "boards" / "stm32f405" / "hal_board.c"  # the default target's


def default_board(target_name: str) -> Path:
    """The board file a command uses without --board, the same for all of them (flash,
    param, firmware, hil): yours at board/hal_board.c once `--init-board` wrote it, else the
    target's start (which `balance flash` refuses as unedited)."""
    from codegen.paths import BOARD_FILE

    return BOARD_FILE if BOARD_FILE.is_file() else board_start(target_name)


FILL_IN = "FILL IN"  # the starting point marks every part a board file must write


def init_board(path: Path, target_name: str = DEFAULT_TARGET) -> Path:
    """The starting point of a board file for the target, written to `path` (never over an
    existing file)."""
    start = board_start(target_name)
    if path.exists():
        raise UserError(f"--init-board {path}: exists; the board file is yours and is never "
                        "written over")
    try:
        whole(path, lambda part: shutil.copyfile(start, part))
    except OSError as exc:
        raise UserError(f"--init-board {path}: cannot write ({exc.strerror})") from None
    return path


def board_status(path: Path) -> str:
    """'missing', 'the unedited starting point', 'not filled in (N FILL IN parts left)' or
    'filled in'."""
    if not path.is_file():
        return "missing"
    text = path.read_bytes()
    if text in (BOARD_START.read_bytes(), BOARD_GENERIC.read_bytes()):
        return "the unedited starting point"
    left = text.decode(errors="replace").count(FILL_IN)
    return f"not filled in ({left} {FILL_IN} parts left)" if left else "filled in"


def target(name: str) -> Target:
    if name not in TARGETS:
        raise UserError(f"--target: unknown target {name!r}; expected one of {', '.join(TARGETS)}")
    return TARGETS[name]


def linker_script(t: Target, out: Path) -> Path:
    """firmware_src/linker.ld.in with the target's memory filled in."""
    text = string.Template((FIRMWARE_SRC / "linker.ld.in").read_text()).substitute(
        flash_origin=hex(t.flash[0]), flash_length=hex(t.flash[1]), ram_origin=hex(t.ram[0]),
        ram_length=hex(t.ram[1]), part=t.part)
    path = out / "linker.ld"
    path.write_text(text)
    return path


def vectors(target_name: str) -> Path:
    part = board_dir(target_name)
    return part / "vectors.c" if part else FIRMWARE_SRC / "vectors_core.c"


def link_dir(generated: Path) -> Path:
    """generated/link/ (the link's payloads, one for every design) beside a controller's
    generated/<design>/<stem>/."""
    return generated.parent.parent / "link"


def _sources(generated: Path, image: str, board: Path, target_name: str) -> list[Path]:
    c = generated / "c"
    start = [FIRMWARE_SRC / "startup.c", vectors(target_name)]
    loop = [*start, *(FIRMWARE_SRC / name for name in LOOP_SOURCES[1:]), c / "balance.c",
            c / "balance_imu.c", link_dir(generated) / "balance_link.c",
            *(FIRMWARE_SRC / name for name in SUPPORT_SOURCES)]
    return {"flight": [*loop, board],
            "hil": [*loop, BOARD_SIM],
            "pil": [*start, c / "balance.c", FIRMWARE_SRC / "pil_main.c"],
            "pil-imu": [*start, c / "balance_imu.c", FIRMWARE_SRC / "pil_imu_main.c"]}[image]


def firmware_sources() -> list[Path]:
    """Every file of firmware_src/ (start-up, loops, HALs, board support, linker script)."""
    return sorted(p for p in FIRMWARE_SRC.rglob("*") if p.is_file() and p.suffix in (".c", ".h", ".in"))


def build_id(generated: Path, board: Path, target_name: str) -> bytes:
    """BUILD_ID_BYTES of sha256 over what makes the image: the derivation program
    (generated/program/), the parameter file's hash and the producer hash (the templates and
    the printer) that design.json records, the generated C, the firmware sources, the board
    file and the target. No time, no path: two builds of one tree have one ID."""
    from derive.contract import BUILD_ID_BYTES

    digest = hashlib.sha256(target_name.encode())
    program = generated.parent.parent / "program"
    inputs = [*sorted(program.glob("*.py")), generated / "design.json",
              *sorted((generated / "c").glob("*")), *sorted(link_dir(generated).glob("*")),
              *firmware_sources(), board]
    for path in inputs:
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.digest()[:BUILD_ID_BYTES]


def _replace_with_copy(source: Path, path: Path) -> None:
    """`path` becomes a copy of `source` at once: a reader (QEMU, the twin, a second build)
    sees the old file or the new one, never half of one."""
    whole(path, lambda part: shutil.copyfile(source, part))


def build(generated: Path, out: Path, image: str = "flight", target_name: str = DEFAULT_TARGET,
          board: Path | None = None) -> Image:
    """One image (IMAGES) of the controller in `generated` for a target, into `out`; the
    flight image's board file is the part's board support unless `board` names another."""
    t = target(target_name)
    board = board or board_start(target_name)
    out.mkdir(parents=True, exist_ok=True)
    name = {"flight": "balance", "hil": "hil", "pil": "pil", "pil-imu": "pil_imu"}[image]
    ident = build_id(generated, board, target_name)  # the hil image's too: only its HAL differs
    defines = [f"-DBALANCE_CORE_CLOCK_HZ={t.systick_hz}u",
               "-DBALANCE_BUILD_ID_INIT=" + ",".join(f"0x{b:02x}u" for b in ident)]
    includes = ["-I", str(generated / "c"), "-I", str(link_dir(generated)), "-I", str(FIRMWARE_SRC)]
    if board_dir(target_name):
        includes += ["-I", str(board_dir(target_name))]
    if image in ("pil", "pil-imu"):
        defines.append("-DBALANCE_SEMIHOSTING")
        link = ["--specs=rdimon.specs", "-Wl,--start-group", "-lc", "-lrdimon", "-lm",
                "-Wl,--end-group"]
    else:
        link = ["--specs=nano.specs", "-lm"]
    sources = _sources(generated, image, board, target_name)
    objects = {source.name: out / f"{source.stem}.o" for source in sources}
    outputs = {**{o.name: o for o in objects.values()}, "linker.ld": out / "linker.ld",
               **{f"{name}{suffix}": out / f"{name}{suffix}" for suffix in (".elf", ".bin", ".hex", ".map")}}
    digest = tool_cache.key("image", [ident, image.encode(),
                                      " ".join([*t.cflags, *CFLAGS, *defines, *link]).encode(),
                                      tool_cache.version(tool("gcc")).encode(),
                                      Path(__file__).read_bytes()])
    with tool_cache.claimed("image", digest) as stored:
        if stored is not None:  # these bytes were built before, by this compiler and these flags
            for file_name, path in outputs.items():
                _replace_with_copy(stored / file_name, path)
        else:  # built in a folder of its own: a build beside it into `out` cannot mix in
            with tempfile.TemporaryDirectory(prefix=f".{out.name}-", dir=out.parent) as tmp:
                staged = {file_name: Path(tmp) / file_name for file_name in outputs}
                for source in sources:
                    compile_ = [tool("gcc"), *t.cflags, *CFLAGS, *defines, *includes, "-c", str(source),
                                "-o", str(staged[objects[source.name].name])]
                    if source == board:
                        _run_board(compile_, board, "does not compile")
                    else:
                        _run(compile_)
                elf_out = staged[f"{name}.elf"]
                linking = [tool("gcc"), *t.cflags, *CFLAGS, "-nostartfiles", "-T",
                           str(linker_script(t, Path(tmp))), "-Wl,--gc-sections",
                           f"-Wl,-Map={staged[f'{name}.map']}",
                           *(str(staged[o.name]) for o in objects.values()), *link, "-o", str(elf_out)]
                if image == "flight":  # the board file is in it: a link error is the user's
                    _run_board(linking, board, "the image does not link")
                else:
                    _run(linking)
                _run([tool("objcopy"), "-O", "binary", str(elf_out), str(staged[f"{name}.bin"])])
                _run([tool("objcopy"), "-O", "ihex", str(elf_out), str(staged[f"{name}.hex"])])
                tool_cache.store("image", digest, staged)
                for file_name, path in outputs.items():
                    _replace_with_copy(staged[file_name], path)
    elf = outputs[f"{name}.elf"]
    text, data, bss = size(elf)
    return Image(elf, out / f"{name}.bin", out / f"{name}.hex", text, data, bss, objects,
                 target_name, ident)


def elf_build_id(elf: Path) -> bytes:
    """The build ID in an image's .note.balance section (build_id.c), b"" without one."""
    with tempfile.TemporaryDirectory() as tmp:
        note = Path(tmp) / "note"
        run = subprocess.run([tool("objcopy"), "-O", "binary", "--only-section=.note.balance",
                              str(elf), str(note)], capture_output=True)
        data = note.read_bytes() if run.returncode == 0 and note.exists() else b""
    if len(data) < 12:
        return b""
    namesz, descsz = int.from_bytes(data[0:4], "little"), int.from_bytes(data[4:8], "little")
    start = 12 + (namesz + 3) // 4 * 4
    return data[start:start + descsz]


def symbols(elf: Path) -> dict[str, tuple[int, int]]:
    """name -> (address, size) of every code symbol, weak ones included (libgcc's soft-float
    entry points are weak aliases); a symbol without a size runs to the next one."""
    rows = [line.split() for line in
            _run([tool("nm"), "-S", "-n", "--defined-only", str(elf)]).splitlines()]
    code = [(int(r[0], 16), int(r[1], 16) if len(r) == 4 else None, r[-1]) for r in rows
            if len(r) in (3, 4) and r[-2] in "tTwW"]
    addresses = sorted({address for address, _, _ in code})
    table = {}
    for address, length, name in code:
        if length is None:
            later = [a for a in addresses if a > address]
            length = (later[0] - address) if later else 0
        table[name] = (address, length)
    return table


CONTROLLER_ROOTS = ("balance_step", "balance_init")
IMU_ROOTS = ("balance_imu_step", "balance_imu_init")  # the board's tilt filter (balance_imu.c)
PARAM_ROOTS = ("balance_param_get", "balance_param_set", "balance_param_bounds",
               "balance_default_params")


def controller_functions(image: Image, roots: tuple[str, ...] = CONTROLLER_ROOTS,
                         source: str = "balance.c") -> dict[str, tuple[int, int]]:
    """The functions balance_step (and balance_init) run on the target, name -> (address,
    size): those roots of balance.o (or of `source`'s object: IMU_ROOTS in balance_imu.o) and
    every routine they call, transitively (the object's own static functions, libm, the
    soft-float library). The live table's accessors
    (balance_param_*) are not among them: PARAM_ROOTS, reported apart."""
    table = symbols(image.elf)
    defined = [line.split()[-1] for line in _run([tool("nm"), "--defined-only",
                                                  str(image.objects[source])]).splitlines()
               if line.split()[-2] in "tT"]
    own = [name for name in defined if name in roots]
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


def code_bytes(functions: dict[str, tuple[int, int]]) -> int:
    """Bytes covered by the functions' address ranges (aliases and fall-through entry points
    such as __aeabi_fsub into __addsf3 overlap: counted once)."""
    total, reached = 0, -1
    for start, length in sorted(((a & ~1, n) for a, n in functions.values())):
        end = start + length
        total += max(0, end - max(start, reached))
        reached = max(reached, end)
    return total


def double_precision_routines(elf: Path) -> list[str]:
    names = _run([tool("nm"), str(elf)])
    return sorted(set(re.findall(r"__aeabi_d\w+", names)))


PROBE = "interface/stlink.cfg"  # an ST-Link (the netduinoplus2's and most STM32 boards' probe)
_NO_PROBE = re.compile(r"open failed|no device found|unable to (open|find)|LIBUSB_ERROR|"
                       r"could not find|No ST-Link", re.I)


class NoProbe(ToolchainMissing):
    """openocd found no probe to program through (nothing was written to any board)."""


def program(elf: Path, target_name: str = DEFAULT_TARGET) -> str:
    """Program and verify the image with openocd over the probe; openocd's last line."""
    openocd = require_tool("openocd", "openocd", "balance flash programs the board with it")
    run = subprocess.run([openocd, "-f", PROBE, "-f", target(target_name).openocd, "-c",
                          f"program {elf} verify reset exit"], capture_output=True, text=True)
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    if run.returncode != 0:
        if _NO_PROBE.search(run.stderr):
            raise NoProbe(f"no probe attached: openocd ({PROBE}) found no ST-Link; nothing was "
                          "programmed")
        errors = [line for line in lines if line.startswith("Error")] or lines or ["no output"]
        raise ToolFailure(f"openocd failed: {errors[0]}")
    return lines[-1] if lines else "programmed"
