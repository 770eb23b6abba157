"""The run log (derive/contract.py LOG_COLUMNS): one CSV row per controller sample with a
header row, written from a simulated run and read back from any source (a log need not come
from this toolchain). Extra columns are ignored; a log that cannot be used is one UserError."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from codegen.paths import whole
from derive.contract import LOG_COLUMNS, LOG_SERVO_COLUMN
from derive.errors import UserError

NAMES = tuple(name for name, *_ in LOG_COLUMNS)
SERVO = LOG_SERVO_COLUMN[0]  # a position servo's log has it too


def log_of(result, run: int = 0) -> dict[str, np.ndarray]:  # noqa: ANN001 (sim.loop.simulate.Result)
    """The measured tilt and cart position and the commanded u_c and tau of one run, up to
    its fall (a fallen run's held samples are not measurements); with a position servo, the
    position its driver commanded from (SERVO)."""
    steps = len(result.t)
    if result.fell[run]:
        steps = min(steps, int(round(result.t_fall[run] / (result.t[1] - result.t[0]))))
    columns = {"t": result.t, "theta": result.theta_measured[:, run], "y": result.y_measured[:, run],
               "u_c": result.u_c[:, run], "tau": result.tau[:, run]}
    if result.servo_position is not None:
        columns[SERVO] = result.servo_position[:, run]
    return {n: np.asarray(c[:steps], dtype=float) for n, c in columns.items()}


def write_log(path: Path, result, run: int = 0) -> Path:  # noqa: ANN001 (sim.loop.simulate.Result)
    """log_of(result, run) as CSV."""
    return write_columns(path, log_of(result, run))


def write_columns(path: Path, columns: dict[str, np.ndarray]) -> Path:
    """A log's columns (NAMES, and SERVO where it has one) as CSV, replacing `path` only
    once it is whole."""
    names = (*NAMES, *((SERVO,) if SERVO in columns else ()))

    def fill(part: Path) -> None:
        with part.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(names)
            writer.writerows([[repr(float(columns[n][k])) for n in names]
                              for k in range(len(columns["t"]))])

    return whole(path, fill)


def read_log(path: Path, extra: tuple[str, ...] = (), gaps: bool = False) -> dict[str, np.ndarray]:
    """The LOG_COLUMNS of a log as arrays, and those of `extra` the log has; t must rise by
    a constant step, or with `gaps` by whole multiples of its shortest step (rows lost)."""
    try:
        with Path(path).open(newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror})") from None
    if not rows:
        raise UserError(f"{path}: empty; a log starts with the header {','.join(NAMES)}")
    header = [h.strip() for h in rows[0]]
    missing = [n for n in NAMES if n not in header]
    if missing:
        raise UserError(f"{path}: no column {', '.join(missing)} (a log has {', '.join(NAMES)})")
    names = [*NAMES, *(n for n in extra if n in header and n not in NAMES)]
    index = [header.index(n) for n in names]
    try:
        data = np.array([[float(row[i]) for i in index] for row in rows[1:]], dtype=float)
    except (ValueError, IndexError):
        raise UserError(f"{path}: a row that is not {len(header)} numbers") from None
    if len(data) < 2 or not np.isfinite(data[:, :len(NAMES)]).all():
        raise UserError(f"{path}: needs at least two rows of finite numbers")
    steps = np.diff(data[:, 0])
    ratio = steps / steps.min() if steps.min() > 0 else steps
    off = np.abs(ratio - np.round(ratio)) if gaps else np.ptp(steps) / steps.mean()
    if steps.min() <= 0 or np.max(off) > 1e-6:
        raise UserError(f"{path}: t must rise by one sample time per row"
                        + (" (or whole sample times where rows were lost)" if gaps else ""))
    return {n: data[:, i] for i, n in enumerate(names)}
