"""Sections on margins: the hardware margins, the linear loop, the wCK servo, the ankle
loop's trade-off."""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from balance.records import WCK_PRESET, wck_text
from balance.report.format import POLE_PLACED_ANKLE, _fmt, _folder, _table
from codegen.generate import generate_params
from codegen.outputs import record_of
from codegen.paths import REPO, shipped_params
from derive.designs import DESIGNS


def margins_table(progress: Callable[[str], None]) -> tuple[str, str, str]:
    """The simulated margins, and the linear analysis beside them (`balance margins`)."""
    from derive.params import load
    from sim.loop.simulate import Setup
    from sim.study.margins import margins

    results, analyses = {}, {}
    for design in DESIGNS:
        progress(f"report: margins, {design}")
        setup = Setup(params=load(shipped_params()[0]), generated=_folder(design, "scenario1"))
        results[design] = margins(setup)
        analyses[design] = results[design]["linear"]
    first = next(iter(results.values()))
    rows = []
    for key in first["margins"]:  # the keys searched for the file's IMU model (margins keys_of)
        row: list[object] = [key, first["defaults"][key], first["worse_when"][key]]
        for r in results.values():
            value = r["margins"][key]
            row.append("falls at the defaults" if value is None else
                       f"{_fmt(value)}{' (search bound)' if key in r['at_search_bound'] else ''}")
        rows.append(row)
    rows.append(["delay_steps, cart_coulomb = 0 (30 s runs)", 1, "larger",
                 *(r["friction"]["delay_steps_at_zero_friction"] if "friction" in r
                   else "falls at the defaults" for r in results.values())])
    return (_table(["key", "default", "worse when", *DESIGNS], rows), _linear_table(analyses),
            wck_table(progress, results))



def wck_table(progress: Callable[[str], None], default_margins: dict[str, dict]) -> str:
    """Each design with the default [hardware] (a torque-commanded ankle) beside the same file
    with the wCK-1413 preset (a position servo), and for the design that uses the ankle the
    preset with the stall torque raised to the sole's bound: outcome, torque bound,
    recoverable tilt and the simulated margins."""
    from derive.params import load
    from sim.loop.hardware import Hardware
    from sim.loop.simulate import Setup, simulate, summary
    from sim.study.margins import margins
    from sim.study.sweep import recoverable_tilt

    p_default = load(shipped_params()[0])
    noise = "gyro_sigma" if Hardware.of(p_default).imu else "theta_noise"  # the IMU model's
    sole = p_default.cop_margin * (p_default.M + p_default.m) * p_default.g * p_default.half_width
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        variants = {}
        raised = f"servo_stall_torque = {sole}\n"
        for name, extra in (("wCK-1413 position servo", ""),
                            (f"wCK-1413 with a {sole:.3g} N m stall torque", raised)):
            path = Path(tmp) / f"scenario1-wck{len(variants)}.toml"
            path.write_text(wck_text((REPO / WCK_PRESET).as_posix(), extra))
            p = load(path)
            variants[name] = (p, generate_params([p], Path(tmp) / path.stem, tuple(DESIGNS)))
        for i, design in enumerate(DESIGNS):
            cases = [("torque (default)", p_default, _folder(design, "scenario1"), default_margins[design])]
            cases += [(name, p, folders[i], None) for name, (p, folders) in variants.items()
                      if "stall" not in name or record_of(folders[i]).bounds["tau"] > 0]
            for label, p, where, m in cases:
                progress(f"report: wCK, {design}, {label}")
                setup = Setup(params=p, generated=where)
                m = m if m is not None else margins(setup)
                s = summary(simulate(setup), 0, setup.theta0_deg)
                tau_max = record_of(where).bounds["tau"]
                margin = m["margins"]
                rows.append([design, label, tau_max or "-",
                             f"falls at {s['t_fall']} s ({s['fall_reason']})" if s["fell"] else "stands",
                             recoverable_tilt(setup)["recoverable_tilt_deg"],
                             *(("falls at the defaults" if margin[k] is None else margin[k])
                               for k in ("delay_steps", "ankle_lag", noise)),
                             m["friction"]["delay_steps_at_zero_friction"] if "friction" in m else "-"])
    return _table(["design", "ankle", "torque bound (N m)", "10 s from 2 degrees", "recoverable tilt (deg)",
                   "delay_steps margin", "ankle_lag margin (s)", f"{noise} margin (rad or rad/s)",
                   "delay_steps, cart_coulomb = 0"], rows)


def _linear_table(analyses: dict[str, dict]) -> str:
    """One row per design and hardware: the modes, each loop's margins, the MIMO disk margin."""
    def loop(r: dict, name: str) -> str:
        m = r["loops"].get(name)
        if m is None:
            return "-"
        pm, dm = m["phase_margin_deg"], m["delay_margin_samples"]
        shown = [_fmt(x) if x is not None else "-" for x in (pm, dm)]
        return f"PM {shown[0]} deg, delay {shown[1]}, peak S {_fmt(m['peak_S'])}"

    from derive.designs import spec

    rows = []
    for design, both in analyses.items():
        plant = "Eq. 9's" if spec(design).model == "paper" else "derived"
        for label, r in (("ideal", both["as_designed"]), ("[hardware]", both["at_hardware"])):
            d = r["mimo_disk_margin"]
            stable = r["stable"]
            rows.append([design, plant, label, "stable" if stable else "unstable",
                         _fmt(r["slowest_mode_gains_held_per_s"]), _fmt(r["slowest_mode_per_s"]),
                         *((loop(r, k) if stable else "unstable") for k in ("u_c", "tau", "theta")),
                         f"+-{_fmt(d['disk_gain_db'])} dB / +-{_fmt(d['disk_phase_deg'])} deg"
                         if stable else "unstable",
                         r["delay_steps_stable_up_to"] if r["delay_steps_stable_up_to"] is not None else "-"])
    return _table(["design", "plant (its record's)", "hardware", "linear loop",
                   "slowest mode, gains held (1/s)", "slowest mode (1/s)", "u_c loop", "tau loop",
                   "theta loop", "MIMO disk margin", "stable up to delay_steps"], rows)


TRADEOFF_POLES = (-5.0, -6.0, -8.0)             # 1/s, the ankle loop's double pole


TRADEOFF_OBSERVER = (-10.0, -15.0, -20.0, -30.0, -40.0)  # 1/s, its observer pole


TRADEOFF_SIMULATED_POLE = -6.0                  # the row also simulated (the shipped pole)


TRADEOFF_MASS_RUNS = 100                        # as the robustness table's "mass +-20%" row


def tradeoff_table(progress: Callable[[str], None]) -> str:
    """The ankle loop's trade-off on scenario 1 at its [hardware], white-noise tilt: IMU-noise torque, MIMO
    disk margin and delay limit (linear, sim/study/linear.py) for each pole pair and observer pole,
    each controller generated for real; the shipped pole's row also simulated."""
    from codegen.generate import generate_params
    from derive.params import load
    from sim.loop.hardware import Hardware
    from sim.loop.simulate import Setup, simulate, summary
    from sim.study.linear import analyse, noise_rms
    from sim.study.sweep import recoverable_tilt, trouble

    base = load(shipped_params()[0]).replace(imu_model="white_tilt")
    rows = []
    with tempfile.TemporaryDirectory(prefix="balance-tradeoff-") as tmp:
        for pole in TRADEOFF_POLES:
            progress(f"report: the ankle trade-off, poles {pole:g}")
            for s_a in TRADEOFF_OBSERVER:
                p = base.replace(ankle_poles=(pole, pole), ankle_observer_pole=s_a)
                folder = generate_params([p], Path(tmp) / f"{pole}{s_a}", (POLE_PLACED_ANKLE,))[0]
                r = analyse(p, folder, Hardware.of(p).with_values(cart_coulomb=0.0))
                d = r["mimo_disk_margin"]
                shipped = (pole, pole) == tuple(base.ankle_poles) and s_a == base.ankle_observer_pole
                row = [pole, s_a, "yes" if shipped else "",
                       noise_rms(p, folder)["tau"],
                       f"+-{_fmt(d['disk_gain_db'])} dB / +-{_fmt(d['disk_phase_deg'])} deg",
                       r["delay_steps_stable_up_to"]]
                if pole == TRADEOFF_SIMULATED_POLE:
                    setup = Setup(params=p, generated=folder)
                    s = summary(simulate(setup))
                    e = s["effort"]
                    mass = simulate(trouble(setup, "mass +-20%", TRADEOFF_MASS_RUNS))
                    row += [e["tau"]["rms"] if e else "falls",
                            e["tau"]["sign_changes_per_s"] if e else "-", s["settling_time"],
                            recoverable_tilt(setup)["recoverable_tilt_deg"],
                            f"{np.mean(~mass.fell):.0%}"]
                else:
                    row += ["", "", "", "", ""]
                rows.append(row)
    return _table(["ankle poles (1/s)", "observer pole (1/s)", "shipped",
                   "tau from IMU noise, rms (N m, linear)", "MIMO disk margin",
                   "stable up to delay_steps (friction 0)", "tau rms, simulated (N m)",
                   "tau sign changes/s, simulated", "settling from 2 degrees (s)",
                   "recoverable tilt (deg)", f"mass +-20 % stands ({TRADEOFF_MASS_RUNS} runs)"], rows)
