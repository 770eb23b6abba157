"""Benchmarks (numbers printed, never asserted): design, generate, check, report, the
simulator against solve_ivp, and the sweep's peak memory.

    .venv/bin/python bench/run.py [--runs 1000] [--ivp-runs 10] [--rss-runs 2000 10000]
    .venv/bin/python bench/run.py --rss-only --rss-runs 10000 1000000   # memory only
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
BALANCE = [sys.executable, "-m", "balance"]


def wall(cmd: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, cwd=REPO, check=True, capture_output=True)
    return time.perf_counter() - start


def peak_rss_mib(cmd: list[str]) -> float:
    """Peak resident memory of one command, in its own process."""
    code = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True, "
            "capture_output=True); print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    out = subprocess.run([sys.executable, "-c", code, *cmd], cwd=REPO, check=True,
                         capture_output=True, text=True)
    return int(out.stdout.strip()) / 1024


def one_by_one_solve_ivp(setup, runs: int) -> float:  # noqa: ANN001
    """The same coupled runs (ideal hardware: the controller sees the state, its commands act
    at once), each integrated on its own with solve_ivp between samples."""
    from scipy.integrate import solve_ivp

    from sim.loop.controllers import python_controller
    from sim.loop.plant import Plant

    p = setup.params
    start = time.perf_counter()
    for i in range(runs):
        robot = {k: np.array([v]) for k, v in p.robot().items()}
        plant = Plant("derived", robot)
        ctrl = python_controller(setup.generated)
        x = np.array([np.deg2rad(2.0 + 0.001 * i), 0.0, p.m * p.y_m / p.M, 0.0])
        for _ in range(int(round(setup.duration / p.Ts))):
            u, _, _, _, tau = ctrl.step(x[0], x[2], x[3], x[1])
            sol = solve_ivp(lambda _t, s: plant.coupled(s[None, :], np.array([u]),  # noqa: B023
                                                        np.array([tau]))[0],  # noqa: B023
                            (0.0, p.Ts), x, rtol=1e-8, atol=1e-10)
            x = sol.y[:, -1]
            if abs(x[0]) > np.deg2rad(30.0):
                break
    return (time.perf_counter() - start) / runs


def _rss(sizes: list[int]) -> None:
    params = REPO / "params" / "scenario1.toml"
    for n in sizes:
        sweep = [*BALANCE, "sweep", "--params", str(params), "--design", "ankle-assist",
                 "--runs", str(n), "--json"]
        start = time.perf_counter()
        rss = peak_rss_mib(sweep)
        print(f"balance sweep --runs {n}: peak RSS {rss:.0f} MiB "
              f"({time.perf_counter() - start:.0f} s)", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--ivp-runs", type=int, default=10)
    ap.add_argument("--rss-runs", type=int, nargs="*", default=[2000, 10000],
                    help="sweep sizes whose peak RSS is measured (one process each)")
    ap.add_argument("--rss-only", action="store_true", help="only the sweeps' peak memory")
    ap.add_argument("--sim-only", action="store_true", help="only the simulator's speed")
    args = ap.parse_args()
    sys.path.insert(0, str(REPO))
    if args.rss_only:
        _rss(args.rss_runs)
        return
    params = REPO / "params" / "scenario1.toml"
    if not args.sim_only:
        _commands(params, args.rss_runs)
    _simulator(params, args.runs, args.ivp_runs)


def _commands(params: Path, rss_runs: list[int]) -> None:
    for name in ("paper", "corrected", "ankle-assist"):
        design_cmd = [*BALANCE, 'design', '--params', str(params), '--design', name, '--json']
        print(f"balance design --design {name} (a new process, the committed program): "
              f"{wall(design_cmd):.2f} s")
    print(f"balance generate (4 parameter files x 3 designs): "
          f"{wall([*BALANCE, 'generate', '--out', '/tmp/bench-gen']):.2f} s")
    print(f"balance check: {wall([*BALANCE, 'check']):.2f} s")
    print(f"balance report --check: {wall([*BALANCE, 'report', '--check']):.2f} s")
    _staleness(params)
    _rss(rss_runs)


def _staleness(params: Path) -> None:
    """The check every command makes before it uses a controller, in process and as a refusal."""
    from codegen.provenance import committed_producer, fresh_folder
    from derive.designs import DESIGNS

    times = []
    for _ in range(3):
        committed_producer.cache_clear()
        start = time.perf_counter()
        for path in sorted((REPO / "params").glob("*.toml")):
            for name in DESIGNS:
                fresh_folder(path, name)
        times.append((time.perf_counter() - start) / 12)
    print(f"staleness check (codegen/provenance.py), one controller, producer hash included: "
          f"{1000 * float(np.median(times)):.1f} ms (median of 3 over the 12 shipped)")
    start = time.perf_counter()
    subprocess.run([*BALANCE, "simulate", "--params", "/nonexistent/mybot.toml"], cwd=REPO,
                   capture_output=True)
    print(f"balance simulate refusing a file that does not exist (a new process): "
          f"{time.perf_counter() - start:.2f} s")


def _simulator(params: Path, runs: int, ivp_runs: int) -> None:
    from derive.params import load
    from sim.loop.hardware import Hardware
    from sim.loop.simulate import Setup, simulate

    ankle = REPO / "generated" / "ankle-assist" / "scenario1"
    simulate(Setup(params=load(params), generated=ankle, duration=0.1, runs=2))  # warm up
    standing = Setup(params=load(params), generated=ankle, duration=10.0, runs=runs)
    print(f"vectorised, ankle-assist, default hardware: {runs} coupled 10 s runs in "
          f"{_median_wall(lambda: simulate(standing)):.2f} s (median of 3)")
    ideal = replace(standing, hardware=Hardware.ideal(),
                    theta0=np.deg2rad(2.0 + 0.001 * np.arange(runs)))
    vec = _median_wall(lambda: simulate(ideal))
    print(f"vectorised, ankle-assist, ideal hardware: {runs} coupled 10 s runs in "
          f"{vec:.2f} s (median of 3)")
    per_run = one_by_one_solve_ivp(ideal, ivp_runs)
    print(f"solve_ivp one by one, the same runs: {per_run:.3f} s per run (mean of "
          f"{ivp_runs}), {per_run * runs:.1f} s for {runs}; ratio "
          f"{per_run * runs / vec:.0f}x")


def _median_wall(run) -> float:  # noqa: ANN001
    times = []
    for _ in range(3):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


if __name__ == "__main__":
    main()
