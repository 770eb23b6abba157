"""Processor in the loop: the generated controller on the Cortex-M4F instruction set under
QEMU (netduinoplus2, an STM32F405 machine), against the same C built for the host."""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from codegen.firmware import Image, build, controller_functions, double_precision_routines
from derive.controller import OUTPUT_NAMES, OUTPUTS
from derive.errors import ToolchainMissing, ToolFailure
from sim.controllers import CController, python_controller
from sim.sil import VALUES, input_sequence, run

QEMU = ["qemu-system-arm", "-M", "netduinoplus2", "-nographic", "-monitor", "none",
        "-serial", "none", "-semihosting-config", "enable=on,target=native"]
TIMEOUT_S = 60
# pil_main.c writes balance_output_t as it lies in memory: float32 and uint32 fields, no padding
OUTPUT_DTYPE = np.dtype([(name, "<f4" if kind == "real" else "<u4") for name, kind, *_ in OUTPUTS])


class PilFailure(ToolFailure):
    """The image ran under QEMU and did not finish cleanly."""


def qemu() -> str:
    path = shutil.which("qemu-system-arm")
    if path is None:
        raise ToolchainMissing("qemu-system-arm not found: install the Debian package "
                               "qemu-system-arm (make setup does)")
    return path


def _run_qemu(elf: Path, workdir: Path, extra: list[str]) -> None:
    try:
        done = subprocess.run([qemu(), *QEMU[1:], "-kernel", str(elf), *extra], cwd=workdir,
                              capture_output=True, text=True, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise PilFailure(f"{elf.name}: no exit within {TIMEOUT_S} s under QEMU (hang)") from None
    if done.returncode != 0:
        raise PilFailure(f"{elf.name}: exit status {done.returncode} under QEMU (fault or error)"
                         f" {done.stderr.strip()[:300]}")


def run_on_target(elf: Path, inputs: np.ndarray, workdir: Path) -> np.ndarray:
    inputs.astype(np.float32).tofile(workdir / "pil_in.bin")
    _run_qemu(elf, workdir, [])
    rows = np.fromfile(workdir / "pil_out.bin", dtype=OUTPUT_DTYPE)
    return np.column_stack([rows[name].astype(np.float64) for name in OUTPUT_NAMES])


def instructions_per_step(image: Image, inputs: np.ndarray, workdir: Path) -> float:
    """Instructions executed in balance_step and everything it calls, per step (QEMU's
    single-step execution trace, filtered to those functions' addresses)."""
    ranges = ",".join(f"{hex(addr & ~1)}+{hex(size)}"
                      for addr, size in controller_functions(image).values())
    inputs.astype(np.float32).tofile(workdir / "pil_in.bin")
    log = workdir / "exec.log"
    _run_qemu(image.elf, workdir, ["-singlestep", "-d", "exec,nochain", "-dfilter", ranges,
                             "-D", str(log)])
    with log.open() as fh:
        executed = sum(1 for line in fh if line.startswith("Trace"))
    return executed / len(inputs)


def pil(generated: Path, y_eq: float, build_dir: Path | None = None,
        duration: float = 10.0) -> dict[str, object]:
    build_dir = build_dir or Path(tempfile.mkdtemp(prefix="balance-pil-"))
    image = build(generated, build_dir, pil=True)
    flight = build(generated, build_dir / "flight", pil=False)
    inputs = input_sequence(y_eq, duration)
    with tempfile.TemporaryDirectory(prefix="qemu-") as tmp:
        target = run_on_target(image.elf, inputs, Path(tmp))
        count = instructions_per_step(image, inputs[:100], Path(tmp))
    host = run(CController(generated, double=False), inputs.astype(np.float32))
    py = run(python_controller(generated), inputs.astype(np.float32).astype(np.float64))
    controller_flash = sum(size for _, size in controller_functions(flight).values())
    return {
        "max_abs_diff_vs_host": float(np.abs(target - host).max()),
        "max_abs_diff_vs_python": float(np.abs(target[:, VALUES] - py[:, VALUES]).max()),
        "bit_exact_vs_host": bool(np.array_equal(target, host)),
        "instructions_per_step": count, "steps": int(len(inputs)),
        "elf": str(flight.elf), "text": flight.text, "data": flight.data, "bss": flight.bss,
        "controller_flash_bytes": controller_flash,
        "state_bytes": 4 * len(python_controller(generated).state()),
        "double_precision_routines": double_precision_routines(image.elf)
        + double_precision_routines(flight.elf),
    }
