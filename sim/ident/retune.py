"""A controller judged on an identified robot (`balance retune`, issue 22 section 4): the
numbers `retune` prints for the file's controller (before) and the regenerated one (after),
both on the robot and hardware the log showed, and over what is still uncertain about it
(the identification's covariance, not the fixed +-20 % boxes)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.ident.identify import UNKNOWNS, Fit
from sim.loop.simulate import Setup, effort, simulate, summary
from sim.study.linear import analyse
from sim.study.margins import delay_margin
from sim.study.sweep import Gaussian, sweep


def uncertainty(fit: Fit) -> Gaussian:
    """The identified parameters as a normal distribution (estimate, covariance), kept at or
    above each one's physical lower bound."""
    std = np.array([fit.std[k] for k in fit.free])
    cov = fit.correlation * np.outer(std, std)
    lower = [UNKNOWNS[k].lower * fit.estimate[k] if UNKNOWNS[k].relative else UNKNOWNS[k].lower
             for k in fit.free]
    return Gaussian(tuple(fit.free), tuple(float(fit.estimate[k]) for k in fit.free),
                    tuple(map(tuple, cov.tolist())), tuple(float(x) for x in lower))


def numbers(setup: Setup, robot_folder: Path, drawn: Gaussian, runs: int, seed: int = 0
            ) -> dict[str, object]:
    """The controller of setup.generated on the robot of setup.params (whose design is in
    robot_folder): the run, the linear loop and its margins, the delay margin without
    friction, and the stand rate over `runs` robots drawn from `drawn`."""
    result = simulate(setup)
    run = summary(result, 0, setup.theta0_deg)
    steady = effort(result, 0) if not result.fell[0] else None
    linear = analyse(setup.params, setup.generated, robot=robot_folder)
    disk = linear["mimo_disk_margin"]
    over = sweep(setup, runs, seed, drawer=drawn)
    return {"stands": not run["fell"], "t_fall": run.get("t_fall"),
            "settling_time_s": run.get("settling_time"),
            "steady_tau_rms_Nm": steady["tau"]["rms"] if steady else None,
            "steady_u_c_rms_N": steady["u_c"]["rms"] if steady else None,
            "linear_stable": linear["stable"], "slowest_mode_per_s": linear["slowest_mode_per_s"],
            "disk_margin_db": disk["disk_gain_db"], "disk_margin_deg": disk["disk_phase_deg"],
            "delay_margin_linear_samples": linear["loops"]["u_c"]["delay_margin_samples"],
            "delay_margin_no_friction_samples": delay_margin(setup, cart_coulomb=0.0),
            "stand_rate_identified": over["success_rate"], "runs": runs}
