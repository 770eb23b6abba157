"""Sections on the IMU: the [imu] table's numbers and where each comes from, and what every
design does under each IMU model (derive/imu.py MODELS)."""

from __future__ import annotations

from collections.abc import Callable

from balance.report.format import _fmt, _folder, _table
from codegen.paths import shipped_params
from derive.designs import DESIGNS
from derive.imu import MODELS, TABLE


def imu_keys_table() -> str:
    return _table(["key", "default", "unit", "where it comes from"],
                  [[k, default, unit, why] for k, (default, unit, why) in TABLE.items()])


def imu_table(progress: Callable[[str], None]) -> str:
    """Each design, scenario 1 at its [hardware], under each IMU model (`balance simulate
    --imu`, `balance margins --imu`): the run from 2 degrees and its effort over 5-10 s, and
    the loop linearised with the IMU and the board's filter in it."""
    from derive.params import load
    from sim.loop.hardware import Hardware
    from sim.loop.simulate import Setup, effort, simulate, summary
    from sim.study.linear import analyse

    p = load(shipped_params()[0])
    rows = []
    for design in DESIGNS:
        for model in MODELS:
            progress(f"report: imu, {design}, {model}")
            hw = Hardware.of(p.replace(imu_model=model))
            setup = Setup(params=p, generated=_folder(design, "scenario1"), hardware=hw)
            result = simulate(setup)
            s = summary(result, 0, setup.theta0_deg)
            e = effort(result)
            lin = analyse(p, setup.generated, hw)
            outcome = f"falls at {s['t_fall']} s" if s["fell"] else "stands"
            tau = e["tau"] if e and e["tau"]["peak"] > 0 else None
            rows.append([design, model, outcome,
                         _fmt(tau["rms"]) if tau else "-", _fmt(tau["peak"]) if tau else "-",
                         f"{_fmt(tau['sign_changes_beyond_band_per_s'])} "
                         f"({_fmt(tau['sign_changes_per_s'])} raw)" if tau else "-",
                         _fmt(e["u_c"]["rms"]) if e else "-",
                         "stable" if lin["stable"] else "UNSTABLE",
                         lin["slowest_mode_per_s"],
                         lin["mimo_disk_margin"]["disk_gain_db"] if lin["stable"] else "unstable",
                         lin["delay_steps_stable_up_to"]])
    return _table(["design", "IMU", "run from 2 degrees", "tau rms (N m)", "tau peak (N m)",
                   "tau sign changes per s, +-0.01 N m band", "u_c rms (N)", "linear loop", "slowest mode (1/s)",
                   "MIMO disk margin (dB)", "delay limit (samples)"], rows)
