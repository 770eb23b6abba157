"""Sections on the closed loop: every scenario, design, plant and loop, and the effort."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from balance.report.format import DEFAULT, _fmt, _folder, _table
from codegen.paths import shipped_params
from derive.designs import DESIGNS


def _closed_loop_cases() -> list[tuple[str, str, str, bool]]:
    """(design, plant, loop, ideal hardware): the cascade on ideal hardware as the paper ran
    it, the coupled loop on the default hardware, and the ankle design on ideal hardware too
    (what its effort would be without the hardware's noise, delay and lags)."""
    from sim.loop.simulate import CASCADE_DESIGNS, DERIVED_PLANTS, LOOPS

    cases = [(d, plant, loop, loop == "cascade") for d in DESIGNS for plant in DERIVED_PLANTS
             for loop in LOOPS if loop == "coupled" or d in CASCADE_DESIGNS]
    return [*cases, (DEFAULT, "derived", "coupled", True)]


CLOSED_LOOP_HEADER = ["scenario", "design", "plant", "loop", "hardware", "10 s from 2 degrees",
                      "linearised loop: slowest mode, gains held (1/s)", "settling (s)",
                      "steady theta (rad)", "max abs tau (N m)", "cart range (m)"]


def closed_loop_runs(progress: Callable[[str], None], paths: list[Path] | None = None
                     ) -> list[tuple[list[object], dict]]:
    """(scenario, design, plant, loop, hardware) and the run's summary, for every case."""
    from derive.params import load
    from sim.loop.hardware import Hardware
    from sim.loop.simulate import Setup, simulate, summary
    from sim.study.linear import analyse

    runs = []
    for path in shipped_params() if paths is None else paths:
        progress(f"report: closed loop, {path.stem}")
        for design, plant, loop, ideal in _closed_loop_cases():
            hw = Hardware.ideal() if ideal else None
            folder = _folder(design, path.stem)
            s = summary(simulate(Setup(params=load(path), generated=folder,
                                       plant=plant, loop=loop, hardware=hw)))
            if loop == "coupled" and plant == "derived":
                s["linear"] = analyse(load(path), folder, hw)
            runs.append(([path.stem, design, plant, loop, "ideal" if hw else "default"], s))
    return runs


def closed_loop_rows(runs: list[tuple[list[object], dict]]) -> list[list[object]]:
    rows = []
    for case, s in runs:
        lin = s.get("linear")
        if s["fell"]:
            outcome = f"falls at {s['t_fall']:.2f} s ({s['fall_reason']})"
        else:  # standing needs the linearised loop stable too (sim/study/linear.py)
            outcome = "stands" if lin is None or lin["stable"] else "up for 10 s, linear loop unstable"
        mode = "-" if lin is None else f"{_fmt(lin['slowest_mode_gains_held_per_s'])}" + (
            "" if lin["stable"] else " (unstable)")
        rows.append([*case, outcome, mode, s["settling_time"], s["theta_steady"], s["max_abs_tau"],
                     s["y_range"]])
    return rows


EFFORT_HEADER = ["scenario", "design", "plant", "loop", "hardware",
                 "tau rms (N m)", "tau peak (N m)", "tau sign changes/s", "tau rate rms (N m/s)",
                 "u_c rms (N)", "u_c peak (N)", "u_c sign changes/s", "u_c rate rms (N/s)"]


def effort_rows(runs: list[tuple[list[object], dict]]) -> list[list[object]]:
    """The standing runs' actuator effort over the second half of the run (sim/loop/simulate.py)."""
    rows = []
    for case, s in runs:
        e = s["effort"]
        if e is None:
            continue
        rows.append([*case, *(e[a][k] for a in ("tau", "u_c")
                              for k in ("rms", "peak", "sign_changes_per_s", "rate_rms"))])
    return rows


def _closed_loop_tables(progress: Callable[[str], None], paths: list[Path]) -> dict[str, object]:
    """The closed-loop runs of some scenarios (the groups split them; _group joins them)."""
    return {"closed-loop-runs": closed_loop_runs(progress, paths)}


def _loop_tables(loop_runs: list[tuple[list[object], dict]]) -> dict[str, str]:
    loop_rows = closed_loop_rows(loop_runs)
    return {"closed-loop": _table(CLOSED_LOOP_HEADER, loop_rows),
            "closed-loop-scenario1": _table(CLOSED_LOOP_HEADER[1:],
                                            [r[1:] for r in loop_rows if r[0] == "scenario1"]),
            "effort": _table(EFFORT_HEADER, effort_rows(loop_runs))}
