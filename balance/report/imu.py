"""Sections on the IMU: the [imu] table's numbers and where each comes from, and what every
design does under each IMU model (derive/imu.py MODELS)."""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from balance.records import WCK_PRESET
from balance.report.format import _fmt, _folder, _table
from codegen.generate import generate_params
from codegen.paths import REPO, shipped_params
from derive.designs import DESIGNS
from derive.imu import MODELS, TABLE


def imu_keys_table() -> str:
    return _table(["key", "default", "unit", "where it comes from"],
                  [[k, default, unit, why] for k, (default, unit, why) in TABLE.items()])


def _variant(tmp: str, name: str, extra: str) -> Path:
    """Scenario 1 with `extra` TOML appended, as tmp/name/scenario1.toml."""
    path = Path(tmp) / name / shipped_params()[0].name
    path.parent.mkdir()
    path.write_text(shipped_params()[0].read_text() + extra)
    return path


MPU6000 = '\n[imu]\nmodel = "mpu6000"\n'


def imu_table(progress: Callable[[str], None]) -> str:
    """Each design, scenario 1 at its [hardware], under each IMU model (`balance simulate
    --imu`, `balance margins --imu`), generated from the file with that [imu] model (the
    gyro-LQG is designed for its IMU; the others do not depend on it): the run from 2
    degrees and its effort over 5-10 s, and the loop linearised with the IMU and the board's
    filter in it, without friction and with the cart's friction as a damper."""
    from derive.params import load
    from sim.loop.hardware import Hardware
    from sim.study.linear import FRICTION_NS_M

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for model in MODELS:
            p = load(_variant(tmp, f"file-{model}", f'\n[imu]\nmodel = "{model}"\n'))
            folders = generate_params([p], Path(tmp) / model, DESIGNS)
            for design, folder in zip(DESIGNS, folders, strict=True):
                progress(f"report: imu, {design}, {model}")
                rows.append([design, model, *_row(p, folder, Hardware.of(p))])
    rows.sort(key=lambda r: (DESIGNS.index(r[0]), r[1]))
    return _table(["design", "IMU", "run from 2 degrees", "tau rms (N m)", "tau peak (N m)",
                   "tau sign changes per s, +-0.01 N m band", "u_c rms (N)", "linear loop",
                   "slowest mode (1/s)", "MIMO disk margin (dB / deg)",
                   f"with friction ({FRICTION_NS_M:g} N s/m)", "delay limit (samples)"], rows)


def loop_numbers(p, folder: Path, hw=None) -> dict[str, object]:  # noqa: ANN001
    """The run from 2 degrees at `hw` (default: the file's), its effort, and the loop
    linearised there without friction and with the cart's friction as a damper; each disk
    margin as (dB, deg), None where the loop is unstable."""
    from codegen.outputs import record_of
    from sim.loop.simulate import Setup, effort, simulate, summary
    from sim.study.linear import FRICTION_NS_M, analyse, with_cart_damping

    setup = Setup(params=p, generated=folder, hardware=hw)
    result = simulate(setup)
    linear = analyse(p, folder, hw)
    damped = analyse(p, folder, hw,
                     plant=with_cart_damping(record_of(folder).linear, FRICTION_NS_M))

    def disk(a: dict) -> tuple[float, float] | None:
        m = a["mimo_disk_margin"]
        return (m["disk_gain_db"], m["disk_phase_deg"]) if a["stable"] else None

    return {"setup": setup, "summary": summary(result, 0, setup.theta0_deg),
            "effort": effort(result), "linear": linear, "disk": disk(linear),
            "disk_friction": disk(damped)}


def _row(p, folder: Path, hw) -> list[object]:  # noqa: ANN001
    n = loop_numbers(p, folder, hw)
    s, e, linear = n["summary"], n["effort"], n["linear"]
    tau = e["tau"] if e and e["tau"]["peak"] > 0 else None

    def disk(m: tuple[float, float] | None) -> str:
        return f"{_fmt(m[0])} / {_fmt(m[1])}" if m else "unstable"

    return [f"falls at {s['t_fall']} s" if s["fell"] else "stands",
            _fmt(tau["rms"]) if tau else "-", _fmt(tau["peak"]) if tau else "-",
            f"{_fmt(tau['sign_changes_beyond_band_per_s'])} ({_fmt(tau['sign_changes_per_s'])} raw)"
            if tau else "-", _fmt(e["u_c"]["rms"]) if e else "-",
            "stable" if linear["stable"] else "UNSTABLE", linear["slowest_mode_per_s"],
            disk(n["disk"]), disk(n["disk_friction"]), linear["delay_steps_stable_up_to"]]


GYRO_FACTORS = (1.0, 3.0, 10.0)
MOUNT_HEIGHTS_M = (0.3, 0.4, 0.46, 0.55)


def imu_sensitivity_table(progress: Callable[[str], None]) -> str:
    """The designs that read the gyro, generated for the MPU-6000 at scenario 1's nominal
    figures, on robots whose IMU differs (`balance simulate --imu mpu6000` on a file with the
    changed [imu] key): 10 s from rest at its [hardware], the torque's rms over 5-10 s, at
    1, 3 and 10 times the datasheet's gyro noise and at mount heights from 0.3 to 0.55 m."""
    from dataclasses import replace

    from derive.params import load
    from sim.loop.hardware import Hardware
    from sim.loop.simulate import Setup, effort, simulate

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        p = load(_variant(tmp, "file-mpu6000", MPU6000))
        readers = [d for d in DESIGNS if _reads_rate(_folder(d, shipped_params()[0].stem))]
        folders = generate_params([p], Path(tmp) / "gen", tuple(readers))
        base = Hardware.of(p)
        cases = [(f"gyro noise x{k:g}", replace(base.imu, gyro_sigma=k * base.imu.gyro_sigma))
                 for k in GYRO_FACTORS]
        cases += [(f"mount height {h:g} m", replace(base.imu, mount_height=h)) for h in MOUNT_HEIGHTS_M]
        for design, folder in zip(readers, folders, strict=True):
            for label, imu in cases:
                progress(f"report: imu sensitivity, {design}, {label}")
                result = simulate(Setup(params=p, generated=folder, theta0_deg=0.0,
                                        hardware=base.with_values(imu=imu)))
                e = effort(result)
                rows.append([design, label, "falls" if e is None else "stands",
                             _fmt(e["tau"]["rms"]) if e else "-", _fmt(e["u_c"]["rms"]) if e else "-"])
        q = load(_variant(tmp, "file-wck", MPU6000 + '\n[hardware]\npreset = '
                          f'"{(REPO / WCK_PRESET).as_posix()}"\n'))  # the servo the UXA-90 likely has
        floor = q.servo_stiffness * q.servo_resolution / np.sqrt(12.0)
        for design, folder in zip(readers, generate_params([q], Path(tmp) / "wck", tuple(readers)),
                                  strict=True):
            progress(f"report: imu sensitivity, {design}, wCK-1413")
            e = effort(simulate(Setup(params=q, generated=folder, theta0_deg=0.0)))
            rows.append([design, f"the wCK-1413 preset, designed for it (its counts alone: "
                         f"{_fmt(floor)} N m rms)", "falls" if e is None else "stands",
                         _fmt(e["tau"]["rms"]) if e else "-", _fmt(e["u_c"]["rms"]) if e else "-"])
    return _table(["design", "the robot's IMU", "10 s from rest", "tau rms (N m)", "u_c rms (N)"], rows)


def _reads_rate(folder: Path) -> bool:
    """Whether the generated controller responds to theta_dot at all (its linearisation)."""
    from codegen.outputs import record_of
    from derive.contract import INPUT_NAMES
    from sim.study.linear import controller_matrices

    _, Bc, _, Dc = controller_matrices(folder, record_of(folder).y_eq)
    rate = INPUT_NAMES.index("theta_dot")
    return bool(np.any(Bc[:, rate] != 0) or np.any(Dc[:, rate] != 0))
