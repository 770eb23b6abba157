"""Hardware in the loop, emulated: the flight image balances the simulated robot.

The image is the one `balance firmware` builds (start-up, main.c's SysTick loop,
balance_step, the HAL interface, the linker script) with the simulation board file
codegen/firmware_src/hal_sim.c in place of the user's. It runs under qemu-system-arm with
-icount (virtual time from the instruction count, idle time skipped), so a tick costs no
wall time. Every tick it blocks for a sensor frame and answers with an actuator frame
through two named pipes, and the host's coupled loop (sim/simulate.py: the derived plant
and the [hardware] models) advances one sample per exchange, in lockstep.
"""

from __future__ import annotations

import contextlib
import os
import select
import struct
import subprocess
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from codegen.firmware import DEFAULT_TARGET, Image, build, controller_functions
from derive.controller import INPUT_NAMES, OUTPUT_NAMES, OUTPUTS
from derive.errors import ToolFailure
from sim.pil import qemu_command
from sim.simulate import Setup, simulate, summary

# The frames hal_sim.c exchanges, from the I/O contract: the inputs in their order, then the
# commands main.c hands the HAL (u_c, tau) and the status word, all 32-bit little-endian.
SENSOR_FIELDS = INPUT_NAMES
ACTUATOR_FIELDS = ("u_c", "tau", "status")
_CODES = {name: "f" if kind == "real" else "I" for name, kind, *_ in OUTPUTS}
SENSOR_FRAME = struct.Struct("<" + "f" * len(SENSOR_FIELDS))
ACTUATOR_FRAME = struct.Struct("<" + "".join(_CODES[name] for name in ACTUATOR_FIELDS))
REPLY_TIMEOUT_S = 20.0
ICOUNT = ["-icount", "shift=0,align=off,sleep=off"]


class HilFailure(ToolFailure):
    """The image under QEMU stopped answering or ended with an error."""


class HilLink:
    """The image under QEMU as a controller of one run: step() sends a sensor frame and
    returns the outputs the actuator frame carries (the others do not leave the board: NaN)."""

    def __init__(self, image: Image, workdir: Path, count_instructions: bool = True) -> None:
        self.workdir = workdir
        for name in ("hil_in", "hil_out"):
            os.mkfifo(workdir / name)
        self.rx = os.open(workdir / "hil_out", os.O_RDONLY | os.O_NONBLOCK)
        self.tx = os.open(workdir / "hil_in", os.O_RDWR)  # never blocks; the image reads it
        extra = list(ICOUNT)
        if count_instructions:
            ranges = ",".join(f"{hex(a & ~1)}+{hex(n)}" for a, n in controller_functions(image).values())
            extra += ["-singlestep", "-d", "exec,nochain", "-dfilter", ranges, "-D", "exec.log"]
        self.proc = subprocess.Popen(qemu_command(image, extra), cwd=workdir,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self.steps = 0

    def step(self, *inputs):  # noqa: ANN002, ANN201
        os.write(self.tx, SENSOR_FRAME.pack(*(float(x[0]) for x in inputs)))
        reply = dict(zip(ACTUATOR_FIELDS, ACTUATOR_FRAME.unpack(self._read(ACTUATOR_FRAME.size)),
                         strict=True))
        self.steps += 1
        return tuple(np.array([float(reply.get(name, np.nan))]) for name in OUTPUT_NAMES)

    def gains(self) -> np.ndarray:
        return np.full((1, 3), np.nan)  # the adaptive gains stay on the board

    def _read(self, size: int) -> bytes:
        data = b""
        deadline = time.monotonic() + REPLY_TIMEOUT_S
        while len(data) < size:
            if self.proc.poll() is not None:
                raise HilFailure(f"QEMU ended (status {self.proc.returncode}) at step {self.steps}: "
                                 f"{self.proc.stderr.read().decode(errors='replace')[:300]}")
            left = deadline - time.monotonic()
            if left <= 0:
                raise HilFailure(f"no actuator frame within {REPLY_TIMEOUT_S:.0f} s at step "
                                 f"{self.steps}")
            ready, _, _ = select.select([self.rx], [], [], min(left, 0.5))
            if ready:
                with contextlib.suppress(BlockingIOError):
                    data += os.read(self.rx, size - len(data))
        return data

    def close(self) -> int:
        """End the run (the image sees the end of hil_in and exits); QEMU's status."""
        os.close(self.tx)
        try:
            status = self.proc.wait(timeout=REPLY_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            status = self.proc.wait()
        os.close(self.rx)
        return status

    def instructions(self) -> int:
        log = self.workdir / "exec.log"
        if not log.exists():
            return 0
        with log.open() as fh:
            return sum(1 for line in fh if line.startswith("Trace"))


def _first_difference(apart: np.ndarray, result, host) -> dict[str, object] | None:  # noqa: ANN001
    """Where the board's run leaves the host's, and what each controller commanded there:
    equal commands point at the plant exchange, different ones at the controller."""
    if apart.size == 0:
        return None
    k = int(apart[0])
    return {"sample": k, "t": float(result.t[k]), "theta_hil": float(result.theta[k, 0]),
            "theta_sim": float(host.theta[k, 0]),
            "u_c_before": [float(result.u_c[k - 1, 0]), float(host.u_c[k - 1, 0])] if k else None,
            "tau_before": [float(result.tau[k - 1, 0]), float(host.tau[k - 1, 0])] if k else None}


def object_comparison(flight: Image, hil: Image) -> dict[str, list[str]]:
    """Which object files of the two images are byte-identical and which differ."""
    same, differ = [], []
    for (source, a), (other, b) in zip(flight.objects.items(), hil.objects.items(), strict=True):
        if source == other and a.read_bytes() == b.read_bytes():
            same.append(a.name)
        else:
            differ.append(f"{a.name} (flight) / {b.name} (hil)")
    return {"identical_objects": same, "differing_objects": differ,
            "linker_script_identical": (flight.elf.parent / "linker.ld").read_text()
            == (hil.elf.parent / "linker.ld").read_text()}


def hil(setup: Setup, build_dir: Path | None = None, target_name: str = DEFAULT_TARGET,
        board: Path | None = None) -> dict[str, object]:
    """One coupled run of `setup` with the HIL image as the controller, and the same run
    with the host build of the C (balance simulate --controller c) to compare against."""
    from codegen.firmware import BOARD_START

    build_dir = build_dir or Path(tempfile.mkdtemp(prefix="balance-hil-"))
    flight = build(setup.generated, build_dir / "flight", "flight", target_name,
                   board or BOARD_START)
    image = build(setup.generated, build_dir / "hil", "hil", target_name)
    with tempfile.TemporaryDirectory(prefix="balance-hil-run-") as tmp:
        link = HilLink(image, Path(tmp))
        start = time.perf_counter()
        try:
            result = simulate(replace(setup, runs=1, external=link))
        finally:
            status = link.close()
        wall = time.perf_counter() - start
        executed = link.instructions()
    if status != 0:
        raise HilFailure(f"{image.elf.name}: QEMU exit status {status} after {link.steps} steps")
    host = simulate(replace(setup, runs=1, controller="c"))
    n = min(len(result.theta), len(host.theta))
    apart = np.flatnonzero(result.theta[:n, 0] != host.theta[:n, 0])
    s = summary(result, 0, setup.theta0_deg)
    return {
        "fell": s["fell"], "t_fall": s["t_fall"], "fall_reason": s["fall_reason"],
        "theta_final": s["theta_final"], "settling_time": s["settling_time"],
        "steps": link.steps,
        "max_abs_diff_vs_sim": float(np.abs(result.theta[:n, 0] - host.theta[:n, 0]).max()),
        "sim_t_fall": None if np.isnan(host.t_fall[0]) else float(host.t_fall[0]),
        "first_differing_sample": _first_difference(apart, result, host),
        "instructions_per_step": executed / max(link.steps, 1),
        "elf": str(image.elf), "flight_elf": str(flight.elf), "target": target_name,
        "wall_s": wall, **object_comparison(flight, image),
    }
