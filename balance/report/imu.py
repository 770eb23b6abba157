"""Sections on the IMU: the [imu] table's numbers and where each comes from, and what every
design does under each IMU model (derive/imu.py MODELS)."""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

from balance.report.format import _fmt, _table
from codegen.generate import generate_params
from codegen.paths import shipped_params
from derive.designs import DESIGNS
from derive.imu import MODELS, TABLE


def imu_keys_table() -> str:
    return _table(["key", "default", "unit", "where it comes from"],
                  [[k, default, unit, why] for k, (default, unit, why) in TABLE.items()])


FRICTION_NS_M = 100.0  # N s/m: the cart's 0.5 N Coulomb friction linearised near rest


def imu_table(progress: Callable[[str], None]) -> str:
    """Each design, scenario 1 at its [hardware], under each IMU model (`balance simulate
    --imu`, `balance margins --imu`), generated from the file with that [imu] model (the
    gyro-LQG is designed for its IMU; the others do not depend on it): the run from 2
    degrees and its effort over 5-10 s, and the loop linearised with the IMU and the board's
    filter in it, without friction and with the cart's friction as a damper."""
    from derive.params import load
    from sim.loop.hardware import Hardware

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for model in MODELS:
            path = Path(tmp) / "scenario1.toml"
            path.write_text(shipped_params()[0].read_text() + f'\n[imu]\nmodel = "{model}"\n')
            p = load(path)
            folders = generate_params([p], Path(tmp) / model, DESIGNS)
            for design, folder in zip(DESIGNS, folders, strict=True):
                progress(f"report: imu, {design}, {model}")
                rows.append([design, model, *_row(p, folder, Hardware.of(p))])
    rows.sort(key=lambda r: (DESIGNS.index(r[0]), r[1]))
    return _table(["design", "IMU", "run from 2 degrees", "tau rms (N m)", "tau peak (N m)",
                   "tau sign changes per s, +-0.01 N m band", "u_c rms (N)", "linear loop",
                   "slowest mode (1/s)", "MIMO disk margin (dB / deg)",
                   f"with friction ({FRICTION_NS_M:g} N s/m)", "delay limit (samples)"], rows)


def _row(p, folder: Path, hw) -> list[object]:  # noqa: ANN001
    from codegen.outputs import record_of
    from sim.loop.simulate import Setup, effort, simulate, summary
    from sim.study.linear import analyse, with_cart_damping

    setup = Setup(params=p, generated=folder, hardware=hw)
    result = simulate(setup)
    s, e = summary(result, 0, setup.theta0_deg), effort(result)
    linear = analyse(p, folder, hw)
    damped = analyse(p, folder, hw, plant=with_cart_damping(record_of(folder).linear, FRICTION_NS_M))
    tau = e["tau"] if e and e["tau"]["peak"] > 0 else None

    def disk(a: dict) -> str:
        m = a["mimo_disk_margin"]
        return f"{_fmt(m['disk_gain_db'])} / {_fmt(m['disk_phase_deg'])}" if a["stable"] else "unstable"

    return [f"falls at {s['t_fall']} s" if s["fell"] else "stands",
            _fmt(tau["rms"]) if tau else "-", _fmt(tau["peak"]) if tau else "-",
            f"{_fmt(tau['sign_changes_beyond_band_per_s'])} ({_fmt(tau['sign_changes_per_s'])} raw)"
            if tau else "-", _fmt(e["u_c"]["rms"]) if e else "-",
            "stable" if linear["stable"] else "UNSTABLE", linear["slowest_mode_per_s"], disk(linear),
            disk(damped), linear["delay_steps_stable_up_to"]]
