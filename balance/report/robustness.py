"""Sections on robustness: pushes, MuJoCo, the sweep, the noise study."""

from __future__ import annotations

import json
import re
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from balance.records import NOISE_DURATIONS_S, NOISE_RECORD, noise_probe
from balance.report.format import DEFAULT, PUBLISHED, _folder, _table, write
from codegen.generate import generate_params
from codegen.paths import REPO, shipped_params
from derive.designs import DEFAULT_DESIGN, DESIGNS
from derive.errors import UserError


def push_table(progress: Callable[[str], None]) -> str:
    """sim/study/sweep.py push_recovery per design, scenario 1 at its [hardware]."""
    from derive.params import load
    from sim.loop.simulate import Setup
    from sim.study.sweep import push_recovery

    rows = []
    for design in DESIGNS:
        progress(f"report: push recovery, {design}")
        r = push_recovery(Setup(params=load(shipped_params()[0]), generated=_folder(design, "scenario1")))
        rows.append([design, *(("falls unpushed" if r[k] is None else r[k])
                               for k in ("toward_cart_Ns", "away_from_cart_Ns"))])
    return _table(["design", "toward the cart's side (N s)", "away from it (N s)"], rows)


MUJOCO_FEET = (("derived", "free", "derived plant, tipping-onset rule"),
               ("mujoco", "pinned", "MuJoCo, foot pinned, tipping-onset rule"),
               ("mujoco", "free", "MuJoCo, foot free on the floor, foot-roll rule"))


def mujoco_table(progress: Callable[[str], None]) -> str:
    """The derived plant against MuJoCo (sim/loop/mujoco_plant.py), scenario 1 at its [hardware]:
    the open-loop agreement, each design's outcome, and the body mass that stands."""
    from derive.params import load
    from sim.loop.mujoco_plant import open_loop
    from sim.loop.plant import ROBOT_KEYS
    from sim.loop.simulate import Setup, simulate, summary
    from sim.study.sweep import standing_range

    p = load(shipped_params()[0])
    robot = {k: np.array([float(getattr(p, k))]) for k in ROBOT_KEYS}
    y_eq = p.m * p.y_m / p.M
    agreement = open_loop(robot, p.half_width, np.array([np.deg2rad(2.0), -0.02, y_eq + 0.01, 0.05]))
    rows = []
    for design in DESIGNS:
        for plant, foot, name in MUJOCO_FEET:
            progress(f"report: mujoco, {design}, {name}")
            setup = Setup(params=p, generated=_folder(design, "scenario1"), plant=plant, foot=foot)
            s = summary(simulate(setup), 0, setup.theta0_deg)
            outcome = f"falls at {s['t_fall']} s ({s['fall_reason']})" if s["fell"] else "stands"
            rows.append([design, name, outcome, s["theta_final"]])
    ranges = []
    for plant, foot, name in MUJOCO_FEET:
        progress(f"report: mujoco, standing mass range, {name}")
        r = standing_range(Setup(params=p, generated=_folder(DEFAULT_DESIGN, "scenario1"),
                                 plant=plant, foot=foot))
        ranges.append([name, *r["stands"], max(r["resolution"])])
    return "\n".join([
        f"Open loop, foot pinned, {agreement['duration_s']:g} s from 2 degrees with u_c = 1.5 N and "
        f"tau = 0.2 N m held (the robot falls {np.rad2deg(agreement['theta_travel_rad']):.3g} degrees): "
        f"max |theta_derived - theta_MuJoCo| = {agreement['max_theta_difference_rad']:.2g} rad "
        "(tests/sim/loop/test_mujoco_plant.py holds it under 1e-6).\n",
        _table(["design", "plant", "10 s from 2 degrees", "theta at the end (rad)"], rows),
        f"The body mass m (designed {p.m} kg) inside which {DEFAULT_DESIGN} stands, every run "
        "with the same noise (sim/study/sweep.py standing_range, bisection):\n",
        _table(["plant and fall rule", "lightest that stands (kg)", "heaviest that stands (kg)",
                "bisection resolution (kg)"], ranges)])


ROBUSTNESS_RUNS = {DEFAULT: 100, f"{DEFAULT}, cop_margin = 1.0": 100, PUBLISHED: 20}


def _robustness_setups(tmp: Path) -> dict[str, tuple[Path, str]]:
    cop = tmp / "scenario1-cop1.toml"
    text = shipped_params()[0].read_text()
    cop.write_text(re.sub(r"cop_margin = 0\.8", "cop_margin = 1.0", text))
    return {DEFAULT: (shipped_params()[0], DEFAULT),
            f"{DEFAULT}, cop_margin = 1.0": (cop, DEFAULT),
            PUBLISHED: (shipped_params()[0], PUBLISHED)}


def robustness_table(progress: Callable[[str], None]) -> str:
    from derive.params import load
    from sim.loop.simulate import Setup
    from sim.study.sweep import KINDS, robustness

    columns = {}
    with tempfile.TemporaryDirectory(prefix="balance-report-gen-") as tmp:
        for label, (path, design) in _robustness_setups(Path(tmp)).items():
            progress(f"report: robustness, {label}")
            p = load(path)
            folder = generate_params([p], Path(tmp) / label.replace(" ", ""), (design,))[0]
            columns[label] = robustness(Setup(params=p, generated=folder),
                                        ROBUSTNESS_RUNS[label], seed=0)["kinds"]
    rows = []
    for kind in KINDS:
        row: list[object] = [kind]
        for kinds in columns.values():
            r = kinds[kind]
            falls = ", ".join(f"{n} {why}" for why, n in r["fall_reasons"].items() if n)
            row.append(f"{100 * r['success_rate']:.0f} %" + (f" ({falls})" if falls else ""))
        rows.append(row)
    header = ["trouble (scenario 1, 10 s from 2 degrees, default hardware)",
              *(f"{label} ({ROBUSTNESS_RUNS[label]} runs)" for label in columns)]
    return _table(header, rows)


def noise_record(refresh: bool, progress: Callable[[str], None]) -> dict[str, object]:
    """The noise studies (600 s and 3600 s, too long for CI), keyed by their probe; `refresh`
    reruns them."""
    from derive.params import load
    from sim.study.noise_study import Study, noise_study

    path = REPO / NOISE_RECORD
    if refresh:
        runs = {}
        for duration in NOISE_DURATIONS_S:
            progress(f"report: the {duration:.0f} s noise study (long)")
            runs[f"{duration:.0f}"] = noise_study(Study(params=load(shipped_params()[0]),
                                                        duration=duration))
        record = {"probe_sha256": noise_probe(), "command": "balance report --long",
                  "runs": runs}
        write({NOISE_RECORD: json.dumps(record, indent=2) + "\n"}, REPO)
    if not path.exists():
        raise UserError(f"{NOISE_RECORD}: no record of the long noise study; run "
                        "`balance report --long`")
    return json.loads(path.read_text())


def noise_table(record: dict[str, object]) -> str:
    rows = []
    for duration, result in record["runs"].items():
        for law in ("robust", "plain"):
            r = result[law]
            rows.append([f"{duration} s", r["adaptation"], r["max_gain_offset"]["k_x2"],
                         r["drift_per_hour_at_end"]["k_x2"], r["fell"], r["theta_rms_about_steady"],
                         f"{r['steady_window_s'][0]:.0f}-{r['steady_window_s'][1]:.0f} s"])
    stale = record.get("probe_sha256") != noise_probe()
    note = ("\n**The record is stale**: the code it was produced with has changed since; "
            "run `balance report --long`.\n" if stale else "")
    return _table(["run", "law", "max abs(k_x2 - k_x2*)", "k_x2 drift at the end (per hour)",
                   "fell", "theta rms about its mean (rad)", "window"], rows) + note
