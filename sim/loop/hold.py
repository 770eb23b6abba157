"""The simulator's hold step compiled for the host: sim/loop/csrc/hold.c with the generated
plant C (generated/program/plant_<model>.c, printed from the same sympy expressions as the
numpy plant), through ctypes.

It is sim/loop/simulate.py hold_step operation for operation, and is proven against it
(tests/sim/loop/test_hold.py): the same bits, except that numpy's tanh (the cart's Coulomb
friction) and the C library's may differ in the last place. A 10 s run spends most of its
time in this step in numpy (eight evaluations of the plant and its hardware per sample, each
a few dozen array operations); compiled, the step is a few microseconds. sim/loop/simulate.py
hold_stepper uses it where a host C compiler is found, and the numpy hold_step otherwise or
with BALANCE_HOLD=numpy. CompiledHold.path steps many samples in one call, its runs shared
among threads() threads: an identification's Jacobian is a few thousand runs of 50 samples.
"""

from __future__ import annotations

import ctypes
import os
import shutil
from collections.abc import Mapping
from functools import cache
from pathlib import Path

import numpy as np

from codegen.paths import GENERATED_DIR
from codegen.programs import plant_c_sources, plant_module
from derive.program import ROBOT_INPUTS
from sim.loop.controllers import HOST_CFLAGS, host_library
from sim.loop.hardware import CART_STICTION_SPEED, Servo, shortest_lag
from sim.loop.hardware import substeps as rk4_steps

SOURCE = Path(__file__).parent / "csrc" / "hold.c"
PROGRAM_DIR = GENERATED_DIR / "program"
HARDWARE = ("cart_lag", "ankle_lag", "ankle_rate_max", "theta_lag", "cart_coulomb")
SERVO = ("stiffness", "damping", "stall_torque", "no_load_speed")
_P = ctypes.c_void_p


class HoldModel(ctypes.Structure):
    """hold_model_t of sim/loop/csrc/hold.c: its fields, in order."""

    _fields_ = [("dynamics", _P), ("robot_inputs", ctypes.c_size_t), ("constants", ctypes.c_size_t),
                ("robot", _P), ("c", _P), *((name, _P) for name in HARDWARE), ("servo", ctypes.c_int),
                *((f"servo_{name}", _P) for name in SERVO),
                ("stiction_speed", ctypes.c_double), ("substeps", _P), ("threads", ctypes.c_size_t)]


def threads() -> int:
    """The threads a call of the hold shares its runs among: OMP_NUM_THREADS where it is set
    (sim/study/parallel.py one_blas_thread sets 1 in a process that shares the cores with
    others), else the cores this process may run on."""
    wanted = os.environ.get("OMP_NUM_THREADS", "")
    if wanted.isdigit() and int(wanted) > 0:
        return int(wanted)
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _sources() -> list[Path]:
    plants = [PROGRAM_DIR / name for name in plant_c_sources()]
    return [SOURCE, *plants, *(path.with_suffix(".h") for path in plants)]


def build() -> Path | None:
    """The host library (built once per content, in build/host/), or None without gcc."""
    gcc = shutil.which("gcc")
    if gcc is None:
        return None
    sources = _sources()
    return host_library("hold", [path for path in sources if path.suffix == ".c"], sources,
                        [*HOST_CFLAGS, "-pthread"], [PROGRAM_DIR], lambda: gcc)


@cache
def library() -> ctypes.CDLL | None:
    """The compiled hold step, or None: no host compiler, or BALANCE_HOLD=numpy."""
    if os.environ.get("BALANCE_HOLD", "compiled") == "numpy":
        return None
    path = build()
    if path is None:
        return None
    lib = ctypes.CDLL(str(path))
    lib.hold_step.argtypes = [_P, ctypes.c_size_t, _P, _P, _P, _P, _P, _P, _P, ctypes.c_size_t,
                              _P, ctypes.c_size_t]
    lib.hold_step.restype = None
    lib.hold_path.argtypes = [_P, ctypes.c_size_t, ctypes.c_size_t, _P, _P, _P, _P, _P]
    lib.hold_path.restype = None
    lib.hold_constants.argtypes = [_P, ctypes.c_size_t, _P, ctypes.c_size_t, _P, ctypes.c_size_t]
    lib.hold_constants.restype = None
    lib.hold_warm_up.argtypes = [ctypes.c_size_t, _P, ctypes.c_size_t, ctypes.c_long, _P, _P, _P, _P,
                                 _P, _P, _P, _P, ctypes.c_size_t]
    lib.hold_warm_up.restype = None
    return lib


def _address(a: np.ndarray) -> int:
    return a.__array_interface__["data"][0]


def _vector(x: object, n: int) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape == (n,) and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(np.broadcast_to(a, (n,)))


class CompiledHold:
    """hold_step(z, plant, hw, lags, commands, hold, push, disturbance, servo) with the plant,
    the hardware and the servo bound once, for n runs."""

    def __init__(self, lib: ctypes.CDLL, model: str, robot: Mapping[str, object],
                 hw: Mapping[str, np.ndarray], servo: Servo | None, n: int, substeps: int) -> None:
        stem = plant_module(model)
        self.lib, self.n = lib, n
        count = ctypes.c_size_t.in_dll(lib, f"{stem}_constant_count").value
        self._robot = np.ascontiguousarray(np.column_stack(
            [np.broadcast_to(np.asarray(robot[k], dtype=float), (n,)) for k in ROBOT_INPUTS]))
        self._c = np.empty((n, count))
        lib.hold_constants(ctypes.cast(getattr(lib, f"{stem}_constants"), _P), n,
                           _address(self._robot), len(ROBOT_INPUTS), _address(self._c), count)
        self._hw = {k: _vector(hw[k], n) for k in HARDWARE}
        self._servo = {k: _vector(getattr(servo, k) if servo else 0.0, n) for k in SERVO}
        self.model = HoldModel(ctypes.cast(getattr(lib, f"{stem}_dynamics"), _P).value,
                               len(ROBOT_INPUTS), count, _address(self._robot), _address(self._c),
                               *(_address(self._hw[k]) for k in HARDWARE), int(servo is not None),
                               *(_address(self._servo[k]) for k in SERVO), CART_STICTION_SPEED,
                               None, threads())
        self._model_address = ctypes.addressof(self.model)
        self._least, self._shortest = substeps, shortest_lag(self._hw)

    def __call__(self, z: np.ndarray, commands: tuple[np.ndarray, np.ndarray], hold: np.ndarray,
                 push: np.ndarray | float = 0.0, disturbance: np.ndarray | float = 0.0
                 ) -> tuple[np.ndarray, np.ndarray]:
        n = self.n
        work = z if (z.dtype == np.float64 and z.flags.c_contiguous) else np.ascontiguousarray(z, float)
        z_new, peak = np.empty_like(work), np.empty(n)
        u, ankle, hold = (_vector(x, n) for x in (*commands, hold))
        steps = rk4_steps(self._least, self._shortest, hold)  # kept alive through the call
        self.model.substeps = _address(steps)
        push, disturbance = (np.asarray(x, dtype=float).ravel() for x in (push, disturbance))
        self.lib.hold_step(self._model_address, n, _address(work), _address(z_new), _address(peak),
                           _address(u), _address(ankle), _address(hold),
                           _address(push), int(push.size > 1), _address(disturbance),
                           int(disturbance.size > 1))
        if work is not z:
            z[...] = work
        return z_new, peak

    def path(self, z: np.ndarray, u: np.ndarray, ankle: np.ndarray, hold: np.ndarray) -> np.ndarray:
        """The state at each of len(u) + 1 samples (samples, n, 8) from z at the first, each
        as this step's z before its call, under the commands u and ankle (samples - 1, n),
        with no push or disturbance: the step's bits, sample after sample (hold.c hold_path)."""
        n, samples = self.n, len(u) + 1
        work = np.array(z, dtype=float, order="C")
        u, ankle = (np.ascontiguousarray(np.broadcast_to(np.asarray(c, dtype=float), (samples - 1, n)))
                    for c in (u, ankle))
        held = _vector(hold, n)
        steps = rk4_steps(self._least, self._shortest, held)
        self.model.substeps = _address(steps)
        path = np.empty((samples, n, work.shape[1]))
        self.lib.hold_path(self._model_address, n, samples, _address(work), _address(path),
                           _address(u), _address(ankle), _address(held))
        return path


def warm_up(lib: ctypes.CDLL, first: np.ndarray, samples: int, delay: int, u: np.ndarray,
            tau: np.ndarray, hw: Mapping[str, np.ndarray], hold: np.ndarray,
            substeps: np.ndarray) -> np.ndarray:
    """hold.c hold_warm_up: sim/ident/identify.py _warm_up (a torque ankle) for n runs, the same
    bits (tests/sim/ident/test_identify.py)."""
    n = len(first)
    starts = np.ascontiguousarray(first, dtype=np.int_)
    if np.dtype(np.int_).itemsize != ctypes.sizeof(ctypes.c_long):
        raise RuntimeError("hold_warm_up takes C longs")
    commands = [np.ascontiguousarray(np.nan_to_num(np.asarray(c, dtype=float))) for c in (u, tau)]
    lags = [_vector(hw[k], n) for k in ("cart_lag", "ankle_lag", "ankle_rate_max")]
    held = _vector(hold, n)
    steps = np.ascontiguousarray(substeps, dtype=np.uint32)
    applied = np.empty((n, 2))
    lib.hold_warm_up(n, _address(starts), samples, delay, *(_address(c) for c in commands),
                     *(_address(a) for a in lags), _address(held), _address(steps), _address(applied),
                     threads())
    return applied
