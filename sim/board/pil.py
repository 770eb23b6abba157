"""Processor in the loop: the generated controller on a target's instruction set under QEMU
(codegen/firmware.py TARGETS: the Cortex-M4F of the netduinoplus2 by default), against the
same C built for the host."""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

import numpy as np

from codegen.firmware import (
    DEFAULT_TARGET,
    IMU_ROOTS,
    PARAM_ROOTS,
    Image,
    build,
    code_bytes,
    controller_functions,
    double_precision_routines,
    target,
)
from derive.contract import OUTPUT_NAMES, OUTPUTS
from derive.errors import ToolFailure, require_tool
from derive.imu import COUNTS
from sim.loop.controllers import CController, load_python_module, python_controller
from sim.loop.sil import VALUES, input_sequence, run

QEMU_OPTIONS = ["-nographic", "-monitor", "none", "-serial", "none", "-semihosting-config",
                "enable=on,target=native"]
TIMEOUT_S = 60
# pil_main.c writes balance_output_t as it lies in memory: float32 and uint32 fields, no padding
OUTPUT_DTYPE = np.dtype([(name, "<f4" if kind == "real" else "<u4") for name, kind, *_ in OUTPUTS])


# pil_imu_main.c's records: the IMU's counts in, the filter's tilt and rate out
IMU_IN_DTYPE = np.dtype([(name, "<i2") for name in ("accel_y", "accel_z", "gyro_x", "reserved")])
IMU_OUT_DTYPE = np.dtype([("theta", "<f4"), ("theta_dot", "<f4")])


class PilFailure(ToolFailure):
    """The image ran under QEMU and did not finish cleanly."""


def qemu() -> str:
    return require_tool("qemu-system-arm", "qemu-system-arm")


def qemu_command(image: Image, extra: list[str]) -> list[str]:
    return [qemu(), "-M", target(image.target).machine, *QEMU_OPTIONS, "-kernel", str(image.elf),
            *extra]


def _run_qemu(image: Image, workdir: Path, extra: list[str]) -> None:
    elf = image.elf
    try:
        done = subprocess.run(qemu_command(image, extra), cwd=workdir,
                              capture_output=True, text=True, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise PilFailure(f"{elf.name}: no exit within {TIMEOUT_S} s under QEMU (hang)") from None
    if done.returncode != 0:
        raise PilFailure(f"{elf.name}: exit status {done.returncode} under QEMU (fault or error)"
                         f" {done.stderr.strip()[:300]}")


def run_on_target(image: Image, inputs: np.ndarray, workdir: Path) -> np.ndarray:
    inputs.astype(np.float32).tofile(workdir / "pil_in.bin")
    _run_qemu(image, workdir, [])
    rows = np.fromfile(workdir / "pil_out.bin", dtype=OUTPUT_DTYPE)
    return np.column_stack([rows[name].astype(np.float64) for name in OUTPUT_NAMES])


def instructions_per_step(image: Image, inputs: np.ndarray, workdir: Path) -> float:
    """Instructions executed in balance_step and everything it calls, per step (QEMU's
    single-step execution trace, filtered to those functions' addresses)."""
    inputs.astype(np.float32).tofile(workdir / "pil_in.bin")
    return _executed(image, workdir, controller_functions(image)) / len(inputs)


def _executed(image: Image, workdir: Path, functions: dict[str, tuple[int, int]]) -> int:
    """Instructions the image executes inside `functions` on the input already in workdir
    (QEMU's single-step execution trace, filtered to their addresses)."""
    ranges = ",".join(f"{hex(addr & ~1)}+{hex(size)}" for addr, size in functions.values())
    log = workdir / "exec.log"
    _run_qemu(image, workdir, ["-singlestep", "-d", "exec,nochain", "-dfilter", ranges,
                             "-D", str(log)])
    with log.open() as fh:
        return sum(1 for line in fh if line.startswith("Trace"))


def imu_count_sequence(gyro_rad_s_per_count: float, steps: int = 1000, seed: int = 1) -> np.ndarray:
    """A reproducible (steps + 5, 3) sequence of the IMU's counts (accel_y, accel_z, gyro_x): a
    body swaying by up to 4 degrees with sensor-like noise, then the filter's edge cases (no
    gravity read, the accelerometer steeper on Y than on Z, the registers at their ends)."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps) * 0.01
    theta = 0.05 * np.sin(1.3 * t) + 0.02 * np.sin(7.0 * t)
    rate = 0.065 * np.cos(1.3 * t) + 0.14 * np.cos(7.0 * t)
    one_g = 8192.0  # +-4 g full scale
    rows = np.column_stack([one_g * np.sin(theta) + rng.normal(0, 20, steps),
                            one_g * np.cos(theta) + rng.normal(0, 20, steps),
                            rate / gyro_rad_s_per_count + rng.normal(0, 3, steps)])
    edges = [(0, 0, 0), (32767, 100, 0), (COUNTS[0], COUNTS[0], COUNTS[0]),
             (100, -8192, COUNTS[1]), (-5000, 7000, -12)]
    return np.clip(np.vstack([np.round(rows), edges]), *COUNTS).astype(np.int16)


def imu_pil(generated: Path, build_dir: Path, target_name: str = DEFAULT_TARGET) -> dict[str, object]:
    """The board's tilt filter (c/balance_imu.c) on the target against the generated Python
    filter, bit for bit in float32, and its instructions per step."""
    from codegen.outputs import Generated

    module = Generated(generated).imu_module()
    counts = imu_count_sequence(float(module.GYRO_RAD_S_PER_COUNT))
    image = build(generated, build_dir / "pil-imu", "pil-imu", target_name)
    records = np.zeros(len(counts), dtype=IMU_IN_DTYPE)
    for i, name in enumerate(("accel_y", "accel_z", "gyro_x")):
        records[name] = counts[:, i]
    with tempfile.TemporaryDirectory(prefix="qemu-") as tmp:
        work = Path(tmp)
        records.tofile(work / "pil_imu_in.bin")
        _run_qemu(image, work, [])
        on_target = np.fromfile(work / "pil_imu_out.bin", dtype=IMU_OUT_DTYPE)
        records[:100].tofile(work / "pil_imu_in.bin")
        executed = _executed(image, work, controller_functions(image, IMU_ROOTS, "balance_imu.c"))
    state = module.init(1, 1.0)
    host = np.zeros(len(counts), dtype=IMU_OUT_DTYPE)
    for k, (ay, az, gx) in enumerate(counts):
        theta, rate = module.step(state, np.array([ay]), np.array([az]), np.array([gx]))
        host[k] = (theta[0], rate[0])
    same = all(np.array_equal(on_target[n].view(np.uint32), host[n].view(np.uint32))
               for n in ("theta", "theta_dot"))
    return {"bit_exact_vs_python": bool(same and len(on_target) == len(counts)),
            "steps": int(len(counts)), "instructions_per_step": executed / 100}


def pil(generated: Path, y_eq: float, build_dir: Path,
        duration: float = 10.0, target_name: str = DEFAULT_TARGET) -> dict[str, object]:
    image = build(generated, build_dir, "pil", target_name)
    flight = build(generated, build_dir / "flight", "flight", target_name)
    inputs = input_sequence(y_eq, duration)
    with tempfile.TemporaryDirectory(prefix="qemu-") as tmp:
        on_target = run_on_target(image, inputs, Path(tmp))
        count = instructions_per_step(image, inputs[:100], Path(tmp))
    host = run(CController(generated, double=False), inputs.astype(np.float32))
    py = run(python_controller(generated), inputs.astype(np.float32).astype(np.float64))
    controller_flash = code_bytes(controller_functions(flight))
    own = set(controller_functions(flight))
    table_code = code_bytes({k: v for k, v in controller_functions(flight, PARAM_ROOTS).items()
                             if k not in own})
    module = python_controller(generated)
    return {
        "max_abs_diff_vs_host": float(np.abs(on_target - host).max()),
        "max_abs_diff_vs_python": float(np.abs(on_target[:, VALUES] - py[:, VALUES]).max()),
        "bit_exact_vs_host": bool(np.array_equal(on_target, host)),
        "instructions_per_step": count, "steps": int(len(inputs)),
        "target": target_name, "machine": target(target_name).machine,
        "elf": str(flight.elf), "text": flight.text, "data": flight.data, "bss": flight.bss,
        "controller_flash_bytes": controller_flash,
        "param_table_flash_bytes": table_code,  # balance_param_get/set/bounds, the defaults
        "state_bytes": 4 * (len(module.state()) + len(module.params)
                            + len(load_python_module(generated).DERIVED)),  # balance_state_t
        "double_precision_routines": double_precision_routines(image.elf)
        + double_precision_routines(flight.elf),
        "imu_filter": imu_pil(generated, build_dir, target_name),
    }
