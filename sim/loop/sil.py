"""Software in the loop: the generated C (host build) and Python on one input sequence."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from derive.contract import OUTPUT_NAMES, VALUE_OUTPUTS
from sim.loop.controllers import CController, python_controller


def input_sequence(y_eq: float, duration: float = 10.0, Ts: float = 0.01,
                   seed: int = 1) -> np.ndarray:
    """A reproducible (steps, 4) sequence of the inputs (theta, y, y_dot, theta_dot) around
    the balance point: a decaying 2-degree tilt and its rate, a wandering cart and
    sensor-like noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(round(duration / Ts)) * Ts
    theta = np.deg2rad(2.0) * np.exp(-0.3 * t) * np.cos(2.0 * t) + rng.normal(0, 2e-4, t.size)
    y = y_eq + 0.02 * np.sin(0.7 * t) + 0.005 * np.sin(3.1 * t + 1.0) + rng.normal(0, 1e-4, t.size)
    y_dot = 0.014 * np.cos(0.7 * t) + 0.0155 * np.cos(3.1 * t + 1.0) + rng.normal(0, 1e-3, t.size)
    decay = np.deg2rad(2.0) * np.exp(-0.3 * t)
    theta_dot = -decay * (0.3 * np.cos(2.0 * t) + 2.0 * np.sin(2.0 * t)) + rng.normal(0, 1e-3, t.size)
    return np.column_stack([theta, y, y_dot, theta_dot])


VALUE_NAMES = VALUE_OUTPUTS
VALUES = [OUTPUT_NAMES.index(name) for name in VALUE_NAMES]  # columns of run()
STATUS_COLUMN = OUTPUT_NAMES.index("status")


def run(ctrl, inputs: np.ndarray) -> np.ndarray:  # noqa: ANN001
    ctrl.reset()
    return np.array([ctrl.step(*map(float, row)) for row in inputs], dtype=float)


def relative_difference(a: np.ndarray, reference: np.ndarray) -> dict[str, float]:
    """Per output: max |a - reference| / max |reference| over the run; an output that is zero
    throughout (tau of the cart-only designs) is compared absolutely."""
    out = {}
    for name, col in zip(VALUE_NAMES, VALUES, strict=True):
        scale = np.abs(reference[:, col]).max()
        diff = np.abs(a[:, col] - reference[:, col]).max()
        out[name] = float(diff / scale if scale > 0 else diff)
    return out


def _ordered(x: np.ndarray) -> np.ndarray:
    """float32 bit patterns mapped onto integers in the order of the values they encode."""
    bits = np.asarray(x, dtype=np.float32).view(np.int32).astype(np.int64)
    return np.where(bits < 0, -(bits & 0x7FFFFFFF), bits)


def ulp_difference(single: np.ndarray, double: np.ndarray) -> dict[str, int]:
    """Per output: the largest distance, in float32 ULPs, between the float build and the double
    build rounded to float32."""
    return {name: int(np.abs(_ordered(single[:, col]) - _ordered(double[:, col])).max())
            for name, col in zip(VALUE_NAMES, VALUES, strict=True)}


def compare(generated: Path, y_eq: float, double: bool = False) -> dict[str, object]:
    """The C build against the Python module on one input sequence (float32-rounded, so both
    see what a float32 board would), and the float build against the double build in ULPs."""
    inputs = input_sequence(y_eq).astype(np.float32).astype(np.float64)
    c_out = run(CController(generated, double), inputs)
    py_out = run(python_controller(generated), inputs)
    c32 = c_out if not double else run(CController(generated, False), inputs)
    c64 = c_out if double else run(CController(generated, True), inputs)
    diff = np.abs(c_out[:, VALUES] - py_out[:, VALUES])
    return {"max_abs_diff": float(diff.max()), "max_rel_diff": relative_difference(c_out, py_out),
            "max_ulp_vs_double": ulp_difference(c32, c64),
            "status_mismatches": int(np.sum(c_out[:, STATUS_COLUMN] != py_out[:, STATUS_COLUMN])),
            "steps": int(inputs.shape[0]), "build": "double" if double else "float",
            "inputs": "float32-rounded, the same for every build"}
