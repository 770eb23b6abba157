"""The Python API in one script: load a parameter file, design, simulate, sweep, plot, and
export the design to python-control. Run from the repository root:

    .venv/bin/python examples/api_tour.py [--out out/example]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import control

from codegen.outputs import generated_folder
from codegen.programs import design
from derive.designs import DEFAULT_DESIGN
from derive.params import load
from sim.loop.simulate import Setup, effort, simulate, summary
from sim.study import export
from sim.study.figures import plot_run
from sim.study.sweep import recoverable_tilt, sweep

PARAMS = Path("params/scenario1.toml")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/example"), help="folder for the plot")
    args = parser.parse_args()

    p = load(PARAMS)                                   # one clear line on a bad file
    d = design(p, DEFAULT_DESIGN)                      # the numbers, typed (derive/groups.py)
    print(f"{d.name}: y_eq = {d.first.y_eq:.4f} m; {d.spec.summary}")

    folder = generated_folder(PARAMS, d.name)          # refuses a stale controller
    setup = Setup(params=p, generated=folder, duration=5.0)   # the file's [hardware]
    result = simulate(setup)
    print("simulate:", {k: summary(result)[k] for k in ("fell", "t_fall", "max_abs_tau")})
    print("effort:", effort(result)["tau"])

    drawn = sweep(replace(setup, duration=3.0), runs=20, seed=1)
    print(f"sweep: {drawn['success_rate']:.0%} of 20 drawn robots stand")
    tilt = recoverable_tilt(replace(setup, duration=3.0), runs=20)["recoverable_tilt_deg"]
    print(f"recoverable tilt (3 s runs, 20-point grid): {tilt:.2f} deg")

    print("plot:", plot_run(result, setup, args.out, design=d.name))

    print("plant poles (1/s):", sorted(round(float(s.real), 3)
                                       for s in control.poles(export.continuous_plant(folder))))
    plant, ctrl = export.plant(p, folder), export.controller(folder)
    loop = control.feedback(plant, ctrl, sign=1)       # the loop `balance margins` analyses
    print(f"{ctrl.name}: {ctrl.ninputs} measurements to {ctrl.noutputs} commands at Ts = "
          f"{ctrl.dt} s; closed loop of {loop.nstates} states")


if __name__ == "__main__":
    main()
