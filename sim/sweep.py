"""Monte-Carlo sweep around a parameter file, vectorised over runs (one numpy array per
quantity, one simulation loop for all runs)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sim.simulate import Setup, settling_time, simulate

SPREAD = {"m": 0.10, "M": 0.10, "b": 0.20, "y_m": 0.10}  # relative 1-sigma-ish uniform spread


def draw(setup: Setup, runs: int, seed: int) -> Setup:
    rng = np.random.default_rng(seed)
    p = setup.params
    robot = {k: getattr(p, k) * rng.uniform(1 - s, 1 + s, runs) for k, s in SPREAD.items()}
    theta0 = np.deg2rad(rng.uniform(0.5, 3.0, runs)) * rng.choice([-1.0, 1.0], runs)
    return replace(setup, runs=runs, robot=robot, theta0=theta0, seed=seed)


def sweep(setup: Setup, runs: int, seed: int = 0) -> dict[str, object]:
    drawn = draw(setup, runs, seed)
    result = simulate(drawn)
    ok = ~result.fell
    settle = []
    for i in np.flatnonzero(ok):
        band = 0.02 * abs(drawn.theta0[i])
        s = settling_time(result.t, result.theta[:, i], band)
        settle.append(np.nan if s is None else s)
    travel = np.abs(result.y - result.y[0]).max(axis=0)
    force = np.abs(result.u_c).max(axis=0)

    def pct(x: np.ndarray) -> dict[str, float | None]:
        x = np.asarray(x, dtype=float)
        x = x[np.isfinite(x)]
        if x.size == 0:
            return {"p5": None, "p50": None, "p95": None}
        return {f"p{q}": float(np.percentile(x, q)) for q in (5, 50, 95)}

    return {"runs": runs, "success_rate": float(ok.mean()),
            "spread": SPREAD, "theta0_deg_range": [-3.0, 3.0],
            "noise_theta_deg": setup.noise_theta_deg, "noise_y": setup.noise_y,
            "settling_time": pct(np.array(settle)), "peak_cart_travel": pct(travel),
            "peak_force": pct(force),
            "fall_reasons": {r: int(sum(1 for x in result.fall_reason if x == r))
                             for r in ("theta", "cart_travel")}}
