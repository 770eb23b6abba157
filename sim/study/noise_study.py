"""The long noisy run of issue 6: the same design with the robust adaptive law
(projection, freezing, dead zone as configured) and with the plain Eq. 37 law.

Sensor noise on theta and y, y_dot differentiated from the noisy y, a constant force
on the cart, the coupled loop on the derived plant, through the [hardware] models.
Reports how far each adaptive gain wandered from its Eq. 23 matching value and how fast
it was still moving at the end.
theta_rms and the drift are taken over the steady state, the run's second half
(steady_window_s), so the 2-degree start does not enter them.

The study is of the cart's MRAC, so it runs a design whose loop adapts (ADAPTIVE), and of
its own white tilt noise (noise_theta_deg), so with the white_tilt IMU model.
"""

from __future__ import annotations

import tempfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from derive.designs import ADAPTIVE
from derive.params import Params
from sim.loop.simulate import Setup, simulate, summary

GAIN_NAMES = ("k_x1", "k_x2", "k_r")


@dataclass(frozen=True)
class Study:
    params: Params
    design: str = ADAPTIVE[-1]
    duration: float = 600.0
    noise_theta_deg: float = 0.05
    noise_y: float = 1e-4
    disturbance: float = 0.2
    seed: int = 0


def laws(p: Params) -> dict[str, Params]:
    plain = p.replace(projection=False, freeze_when_saturated=False, dead_zone=0.0)
    return {"robust": p, "plain": plain}


def _run(study: Study, law: str, p: Params) -> dict[str, object]:
    from codegen.generate import generate_params

    with tempfile.TemporaryDirectory(prefix=f"balance-noise-{law}-") as tmp:
        folder = generate_params([p], Path(tmp), (study.design,))[0]
        setup = Setup(params=p, generated=folder, duration=study.duration,
                      noise_theta_deg=study.noise_theta_deg, noise_y=study.noise_y,
                      disturbance=study.disturbance, seed=study.seed)
        result = simulate(setup)
        matching = np.array([result.gains[0, 0, i] for i in range(3)])
    gains = result.gains[:, 0, :]
    half = len(result.t) // 2
    slope = np.polyfit(result.t[half:], gains[half:], 1)[0]  # per second, last half
    s = summary(result)
    return {
        "law": law, "adaptation": "plain Eq. 37" if law == "plain" else _robust_label(p),
        "fell": s["fell"], "t_fall": s["t_fall"], "theta_final": s["theta_final"],
        "theta_rms": float(np.sqrt(np.mean(result.theta[half:, 0] ** 2))),
        "theta_rms_about_steady": float(np.std(result.theta[half:, 0])),
        "steady_window_s": [float(result.t[half]), float(result.t[-1])],
        "max_abs_gain": s["max_abs_gain"], "final_gains": s["final_gains"],
        "max_gain_offset": {n: float(np.abs(gains[:, i] - matching[i]).max())
                            for i, n in enumerate(GAIN_NAMES)},
        "gain_bounds": dict(zip(GAIN_NAMES, p.gain_bounds, strict=True)) if p.projection else None,
        "drift_per_hour_at_end": {n: float(slope[i] * 3600) for i, n in enumerate(GAIN_NAMES)},
        "max_abs_u": s["max_abs_u"], "max_abs_tau": s["max_abs_tau"],
    }


def _robust_label(p: Params) -> str:
    parts = ["projection" if p.projection else "no projection"]
    if p.freeze_when_saturated:
        parts.append("frozen while u_c saturates")
    if p.dead_zone > 0:
        parts.append(f"dead zone {p.dead_zone} m")
    return "Eq. 37 with " + ", ".join(parts)


def noise_study(study: Study, parallel: bool = True) -> dict[str, object]:
    variants = laws(study.params.replace(imu_model="white_tilt"))
    if parallel:
        with ProcessPoolExecutor(max_workers=2) as pool:
            futures = {law: pool.submit(_run, study, law, p) for law, p in variants.items()}
            runs = {law: f.result() for law, f in futures.items()}
    else:
        runs = {law: _run(study, law, p) for law, p in variants.items()}
    return {"params": study.params.path, "design": study.design, "duration": study.duration,
            "noise_theta_deg": study.noise_theta_deg, "noise_y": study.noise_y,
            "y_dot": "differentiated from the noisy y", "disturbance": study.disturbance,
            "loop": "coupled", "plant": "derived", **runs}
