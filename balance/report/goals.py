"""The hardware goals (issue 34 section 2) for every design in one table: scenario 1 at its
[hardware] and [imu] (the MPU-6000), each figure from the command that measures it."""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from functools import cache
from pathlib import Path

import numpy as np

from balance.report.format import PUBLISHED, _fmt, _folder, _table
from codegen.paths import shipped_params
from derive.designs import DESIGNS

# name -> (what is measured, the goal, whether a value meets it)
GOALS: dict[str, tuple[str, str, Callable[[object], bool]]] = {
    "tau_rms": ("steady ankle torque from sensor noise, rms over 5-10 s (N m)", "<= 0.05",
                lambda v: v <= 0.05),
    "u_c_rms": ("steady cart force, rms over 5-10 s (N)", "<= 0.3", lambda v: v <= 0.3),
    "sign_changes": ("tau sign changes per s, +-0.01 N m hysteresis (raw)", "<= 5",
                     lambda v: v[0] <= 5.0),
    "disk": ("MIMO disk margin at the plant input, without friction (dB / deg)", ">= 6 / 35",
             lambda v: v[0] >= 6.0 and v[1] >= 35.0),
    "disk_friction": ("the same with the cart's friction as a damper (dB / deg)", ">= 6 / 35",
                      lambda v: v[0] >= 6.0 and v[1] >= 35.0),
    "delay_linear": ("delay limit without friction, linear (samples)", ">= 3", lambda v: v >= 3),
    "delay_simulated": ("delay margin without friction, simulated 30 s (samples)", ">= 3",
                        lambda v: v >= 3),
    "slowest": ("slowest closed-loop mode (1/s)", "<= -0.5", lambda v: v <= -0.5),
    "recoverable": ("recoverable tilt (deg)", ">= 3.35", lambda v: v >= 3.35),
    "mass": ("the +-20 % mass sweep that stands (100 runs)", ">= 99 %", lambda v: v >= 0.99),
    "push": ("largest push recovered at the body's height, toward / away from the cart (N s)",
             ">= 1.3 each", lambda v: min(v) >= 1.3),
    "instructions": ("M4F instructions per step (QEMU)", f"<= 540 ({PUBLISHED} <= 160)",
                     lambda v: v <= 540),
}
PUBLISHED_INSTRUCTIONS = 160  # the published design's goal: its 156 before the live table
MASS_RUNS = 100


@cache
def pil_of(design: str) -> dict[str, object]:
    """sim/board/pil.py on scenario 1's folder of `design` (shared with the code table)."""
    from codegen.outputs import record_of
    from sim.board.pil import pil

    folder = _folder(design, "scenario1")
    with tempfile.TemporaryDirectory(prefix="balance-report-pil-") as tmp:
        return pil(folder, record_of(folder).y_eq, Path(tmp))


def _figures(design: str) -> dict[str, object]:
    from balance.report.imu import loop_numbers
    from derive.params import load
    from sim.loop.simulate import simulate
    from sim.study.margins import delay_margin
    from sim.study.sweep import push_recovery, recoverable_tilt, trouble

    n = loop_numbers(load(shipped_params()[0]), _folder(design, "scenario1"))
    setup, e, linear = n["setup"], n["effort"], n["linear"]
    push = push_recovery(setup)
    mass = simulate(trouble(setup, "mass +-20%", MASS_RUNS))
    return {
        "tau_rms": e["tau"]["rms"] if e else None, "u_c_rms": e["u_c"]["rms"] if e else None,
        "sign_changes": (e["tau"]["sign_changes_beyond_band_per_s"], e["tau"]["sign_changes_per_s"])
        if e else None,
        "disk": n["disk"], "disk_friction": n["disk_friction"],
        "delay_linear": linear["delay_steps_stable_up_to"] if linear["stable"] else None,
        "delay_simulated": delay_margin(setup, cart_coulomb=0.0),
        "slowest": linear["slowest_mode_per_s"],
        "recoverable": recoverable_tilt(setup)["recoverable_tilt_deg"],
        "mass": float(np.mean(~mass.fell)),
        "push": None if None in (push["toward_cart_Ns"], push["away_from_cart_Ns"])
        else (push["toward_cart_Ns"], push["away_from_cart_Ns"]),
        "instructions": pil_of(design)["instructions_per_step"],
    }


def _met(design: str, key: str, value: object) -> bool:
    if value is None:
        return False
    if key == "instructions" and design == PUBLISHED:
        return value <= PUBLISHED_INSTRUCTIONS
    return GOALS[key][2](value)


def _cell(design: str, key: str, value: object) -> str:
    if value is None:
        return "**falls**" if key not in ("disk", "disk_friction", "delay_linear") else "**unstable**"
    if key == "sign_changes":
        text = f"{_fmt(value[0])} ({_fmt(value[1])})"
    elif key in ("disk", "disk_friction", "push"):
        text = f"{_fmt(value[0])} / {_fmt(value[1])}"
    elif key == "mass":
        text = f"{value:.0%}"
    else:
        text = str(_fmt(value))
    return text if _met(design, key, value) else f"**{text}** (missed)"


def goals_table(progress: Callable[[str], None]) -> str:
    rows = []
    for design in DESIGNS:
        progress(f"report: the hardware goals, {design}")
        figures = _figures(design)
        rows.append([design, *(_cell(design, k, figures[k]) for k in GOALS),
                     sum(not _met(design, k, figures[k]) for k in GOALS)])
    rows.append(["goal", *(goal for _, goal, _ in GOALS.values()), 0])
    return _table(["design", *(what for what, _, _ in GOALS.values()), "goals missed"], rows)


def push_bound_table() -> str:
    """The stored bound on the push any controller could recover (bench/push_bound.py)."""
    from balance import records

    record, note = records.stored(records.PUSH_RECORD)
    if record is None:
        return note
    rows = [[r["limits"], _fmt(r["tau_max_Nm"]),
             *(f"{r[k]['recoverable_Ns']:.3f} ({r[k]['none_found_Ns']:.3f}: {r[k]['ipopt']})"
               for k in ("toward_cart", "away_from_cart"))] for r in record["rows"]]
    return _table(["limits", "tau_max (N m)", "toward the cart: found recoverable (none found at: "
                   "IPOPT)", "away from the cart"], rows) + (
        f"\n{record['params']}, from rest at y = {_fmt(record['y_eq_m'])} m: the derived plant with "
        f"{record['delay_steps']} sample(s) of delay and {_fmt(1e3 * record['cart_lag_s'])} / "
        f"{_fmt(1e3 * record['ankle_lag_s'])} ms lags, F_max {_fmt(record['F_max_N'])} N, the rail "
        f"{record['rail_m']} m, at rest within {_fmt(record['horizon_s'])} s; bisection to "
        f"{_fmt(record['resolution_Ns'])} N s (`{record['command']}`, {record['seconds']} s).\n" + note)
