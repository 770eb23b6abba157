"""Software in the loop: the generated C (host build) and Python on one input sequence."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.controllers import CController, python_controller


def input_sequence(y_eq: float, duration: float = 10.0, Ts: float = 0.01,
                   seed: int = 1) -> np.ndarray:
    """A reproducible (steps, 3) sequence of theta, y, y_dot around the balance point:
    a decaying 2-degree tilt, a wandering cart and sensor-like noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(round(duration / Ts)) * Ts
    theta = np.deg2rad(2.0) * np.exp(-0.3 * t) * np.cos(2.0 * t) + rng.normal(0, 2e-4, t.size)
    y = y_eq + 0.02 * np.sin(0.7 * t) + 0.005 * np.sin(3.1 * t + 1.0) + rng.normal(0, 1e-4, t.size)
    y_dot = 0.014 * np.cos(0.7 * t) + 0.0155 * np.cos(3.1 * t + 1.0) + rng.normal(0, 1e-3, t.size)
    return np.column_stack([theta, y, y_dot])


VALUES = [0, 1, 2, 4]  # u_c, y_ref, v, tau in the rows of run(); column 3 is the status


def run(ctrl, inputs: np.ndarray) -> np.ndarray:  # noqa: ANN001
    ctrl.reset()
    return np.array([ctrl.step(*map(float, row)) for row in inputs], dtype=float)


def compare(generated: Path, y_eq: float, double: bool = False) -> dict[str, float | int]:
    inputs = input_sequence(y_eq)
    c_out = run(CController(generated, double), inputs)
    py_out = run(python_controller(generated), inputs)
    diff = np.abs(c_out[:, VALUES] - py_out[:, VALUES])
    scale = np.maximum(np.abs(py_out[:, VALUES]), 1e-6)
    return {"max_abs_diff": float(diff.max()), "max_rel_diff": float((diff / scale).max()),
            "status_mismatches": int(np.sum(c_out[:, 3] != py_out[:, 3])),
            "steps": int(inputs.shape[0]), "build": "double" if double else "float"}
