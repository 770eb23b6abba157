"""MISRA C:2012 on the generated C, through cppcheck's misra addon.

cppcheck names rules by number only (the rule texts are licensed and not shipped), so the
categories are listed here from the standard. A rule not listed as advisory counts as
mandatory or required: an unknown rule fails the check instead of passing it.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import tempfile
from collections import Counter
from pathlib import Path

from codegen import tool_cache
from codegen.firmware import SUPPORT_SOURCES
from derive.errors import ToolFailure, require_tool

ADVISORY = frozenset({
    "1.2", "2.3", "2.4", "2.5", "2.6", "2.7", "4.2", "5.9", "8.7", "8.9", "8.11", "8.13",
    "10.5", "11.4", "11.5", "12.1", "12.3", "12.4", "13.3", "13.4", "15.1", "15.4", "15.5",
    "17.5", "17.8", "18.4", "18.5", "19.2", "20.1", "20.5", "20.10", "21.12",
})
# The deviation record: every advisory rule the generated C still reports, and why.
DEVIATIONS = {
    "2.5": "balance.h defines the interface constants (BALANCE_TS_S, BALANCE_F_MAX_N, ...) "
           "for the code that calls balance_step; balance.c itself needs none of them",
    "8.7": "balance_init has external linkage because the firmware calls it from main.c; "
           "cppcheck sees one translation unit at a time",
}
# The firmware sources (codegen/firmware_src/), checked per image as they link together.
# Every rule they still report, and why; the one required rule is in the PIL test image only.
FIRMWARE_DEVIATIONS = {
    "21.6": "pil_main.c (the PIL test image, never flown) reads and writes its recorded "
            "inputs and outputs through newlib's semihosted stdio",
    "11.4": "the Cortex-M and STM32F405 registers (rm0090.h), the linker's section bounds and the "
            "semihosting parameter blocks are reached through their addresses",
    "19.2": "supervisor.c compares two floats bit for bit (the stuck-IMU test), and the "
            "generated balance_link.c sends a float32's bits, each through a union",
    "8.9": "the STM32F405 board file keeps each driver's state (the IMU filter's tilt, the "
           "encoder's last position, the servo's last tilt) at file scope beside the driver",
    "2.5": "balance.h defines the interface constants for every caller; each image uses some",
    "8.7": "HardFault_Handler keeps external linkage: the weak MemManage, BusFault and "
           "UsageFault handlers alias it by name",
}
_SUPPORT = SUPPORT_SOURCES
FIRMWARE_IMAGES = {
    "flight": ("startup.c", "boards/stm32f405/vectors.c", "main.c", "supervisor.c", *_SUPPORT,
               "boards/stm32f405/hal_board.c"),
    "flight-generic": ("startup.c", "vectors_core.c", "main.c", "supervisor.c", *_SUPPORT,
                       "hal_board.c"),
    "hil": ("startup.c", "vectors_core.c", "main.c", "supervisor.c", *_SUPPORT, "hal_sim.c"),
    "pil": ("startup.c", "vectors_core.c", "pil_main.c"),
    "pil-imu": ("startup.c", "vectors_core.c", "pil_imu_main.c"),
}
_RULE = re.compile(r"^(\S+?):\d+:\d+: .*\[misra-c2012-(\d+\.\d+)\]", re.M)
# cppcheck's own findings that mean a file was not analysed (the addon then reports nothing)
_NOT_ANALYSED = re.compile(r"\[(syntaxError|internalAstError|cppcheckError|internalError|"
                           r"preprocessorErrorDirective|unknownMacro)\]|Bailing out|addon.*failed|"
                           r"failed.*addon", re.I)
# A translation unit with a known required violation (15.6, a brace-less if), checked with
# every file: when its report is missing, the addon did not run.
CANARY = ("misra_canary.c", "int misra_canary(int x);\nint misra_canary(int x)\n{\n"
          "    int y = 0;\n    if (x > 1) y = 2;\n    return y;\n}\n")


def cppcheck() -> str:
    return require_tool("cppcheck", "cppcheck")


def check_files(files: list[Path], headers: list[Path]) -> Counter[str]:
    """Rule -> number of reports over `files` (checked together, with `headers` beside them).
    A file cppcheck could not parse, or an addon that did not run, is a ToolFailure. The
    same bytes checked by the same cppcheck before give the stored reports (codegen/tool_cache.py)."""
    named = [(role, path) for role, paths in (("checked", files), ("beside", headers)) for path in paths]
    digest = tool_cache.key("misra", [tool_cache.version(cppcheck()).encode(), Path(__file__).read_bytes(),
                                      "\0".join(CANARY).encode(),
                                      *(f"{role} {path.name}".encode() + b"\0" + path.read_bytes()
                                        for role, path in named)])
    with tool_cache.claimed("misra", digest) as stored:
        if stored is not None:
            return Counter(json.loads((stored / "reports.json").read_text()))
        found = _run_cppcheck(files, headers)
        with tempfile.TemporaryDirectory(prefix="balance-misra-") as tmp:
            reports = Path(tmp) / "reports.json"
            reports.write_text(json.dumps(dict(found), sort_keys=True))
            tool_cache.store("misra", digest, {"reports.json": reports})
    return found


def _run_cppcheck(files: list[Path], headers: list[Path]) -> Counter[str]:
    with tempfile.TemporaryDirectory(prefix="balance-misra-") as tmp:
        for path in [*files, *headers]:
            shutil.copyfile(path, Path(tmp) / path.name)
        (Path(tmp) / CANARY[0]).write_text(CANARY[1])
        names = [path.name for path in files if path.suffix == ".c"] or [files[0].name]
        run = subprocess.run([cppcheck(), "--addon=misra", "--std=c99", "--quiet",
                              "--error-exitcode=0", *names, CANARY[0]],
                             cwd=tmp, capture_output=True, text=True)
    where = ", ".join(path.name for path in files)
    broken = _NOT_ANALYSED.search(run.stderr)
    if run.returncode != 0 or broken:
        why = broken.group(0) if broken else run.stderr.strip()[:300]
        raise ToolFailure(f"cppcheck could not analyse {where}: {why}")
    found = _RULE.findall(run.stderr)
    if (CANARY[0], "15.6") not in found:
        raise ToolFailure(f"cppcheck's misra addon did not run on {where} (its canary reported "
                          "nothing)")
    return Counter(rule for name, rule in found if name != CANARY[0])


def violations(c_dir: Path) -> Counter[str]:
    """Rule -> number of reports, over every C file of one generated c/ folder (the
    controller, balance.{c,h}, and the board's tilt filter, balance_imu.{c,h})."""
    return check_files(sorted(c_dir.glob("*.[ch]")), [])


def firmware_violations(c_dir: Path, board: Path | None = None) -> dict[str, Counter[str]]:
    """Per image, rule -> reports over the firmware sources that image links (the generated
    balance.h beside them); `board` replaces the shipped starting point in the flight image."""
    from codegen.firmware import FIRMWARE_SRC

    link = c_dir.parent.parent.parent / "link"  # generated/link/ beside generated/<design>/
    headers = [c_dir / "balance.h", c_dir / "balance_imu.h", link / "balance_link.h",
               *sorted(FIRMWARE_SRC.glob("*.h")), FIRMWARE_SRC / "boards" / "stm32f405" / "rm0090.h"]
    out = {}
    for image, names in FIRMWARE_IMAGES.items():
        files = [board if (board and name.endswith("hal_board.c") and image == "flight")
                 else FIRMWARE_SRC / name for name in names]
        if not image.startswith("pil"):
            files.append(link / "balance_link.c")
        out[image] = check_files(files, headers)
    return out


def category(rule: str) -> str:
    return "advisory" if rule in ADVISORY else "required"


def required(found: Counter[str]) -> dict[str, int]:
    """The reports of mandatory or required rules (none is allowed)."""
    return {rule: n for rule, n in sorted(found.items()) if category(rule) != "advisory"}
