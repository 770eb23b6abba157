"""How well `balance identify` recovers a robot it did not design for: simulated experiments
on robots that differ from the parameter file, fitted, and judged against the truth.

A trial draws a robot within +-SPREAD of the file in each fitted parameter (and a delay of
DELAYS samples), runs the experiment plan on it (sim/ident/experiment.py, with the trial's own
noise stream), fits the log (sim/ident/identify.py) and compares. A robot the nominal controller
cannot carry the plan out on is not a log anyone would fit: it is redrawn, and counted."""

from __future__ import annotations

import numpy as np

from sim.ident.experiment import Plan
from sim.ident.identify import default_free, identify, warnings_of
from sim.ident.sources import SOURCES
from sim.loop.simulate import Setup

SPREAD = 0.30                 # relative, uniform, in each fitted parameter
DELAYS = (1, 2)               # samples, drawn uniformly
ACCURATE = ("m", "M", "y_m", "b")  # within TOLERANCE of the truth (issue 22 section 3)
TOLERANCE = 0.05


def draw_truth(setup: Setup, rng: np.random.Generator, free: tuple[str, ...] | None = None
               ) -> dict[str, float]:
    p = setup.params
    free = default_free(p) if free is None else free
    truth = {k: float(getattr(p, k)) * rng.uniform(1 - SPREAD, 1 + SPREAD) for k in free}
    truth["delay_steps"] = int(rng.choice(DELAYS))
    return truth


def trial(setup: Setup, truth: dict[str, float], log: dict[str, np.ndarray], seed: int,
          free: tuple[str, ...] | None = None, delays: range | None = None,
          judged: tuple[str, ...] | None = None) -> dict[str, object]:
    """The fit of `log`, a log of `truth` with noise stream `seed`, judged against it on the
    keys `judged` (all of `free` if None); `delays`: the candidates of the delay profile,
    identify's default range if None."""
    fit = identify(setup.params, log, free, delays)
    rows = {}
    for k in fit.free:
        lo, hi = fit.interval(k)
        row = {"estimate": fit.estimate[k], "interval_95": [lo, hi],
               "std_noise": fit.std_noise[k], "std_segments": fit.std_segments[k],
               "model_error": fit.model_error.get(k, 0.0)}
        if judged is None or k in judged:
            row |= {"truth": truth[k], "inside": bool(lo <= truth[k] <= hi),
                    "error_relative": (fit.estimate[k] - truth[k]) / truth[k] if truth[k] else None}
        rows[k] = row
    return {"seed": seed, "parameters": rows,
            "delay_steps": {"truth": truth["delay_steps"], "estimate": fit.delay},
            "warnings": warnings_of(fit), "seconds": fit.seconds, "samples": fit.samples}


def attempt(setup: Setup, plan: Plan, seed: int, index: int, free: tuple[str, ...] | None = None,
            source: str = "simulator") -> dict[str, object] | None:
    """Robot `index` of stream `seed` on `source` (sim/ident/sources.py): its trial (noise
    stream 1000 + index) if the plan's run on it was safe, else None (a log nobody would fit:
    the experiment failed)."""
    truth = draw_truth(setup, np.random.default_rng([seed, index]), free)
    log, failed, truth = SOURCES[source].log(setup, plan, truth, 1000 + index)
    if failed:
        return None
    found = trial(setup, truth, log, 1000 + index, free, judged=SOURCES[source].judged)
    found["delay_steps"]["judged"] = SOURCES[source].delay_judged
    return found


def study(setup: Setup, plan: Plan, count: int, seed: int, workers: int = 1,
          progress=None, source: str = "simulator") -> tuple[list[dict[str, object]], int]:  # noqa: ANN001
    """The trials of the first `count` robots of stream `seed` the plan is safe on, and how
    many robots that took; the same whatever `workers` (robots are tried in waves)."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    from sim.study.parallel import one_blas_thread

    results: dict[int, dict | None] = {}
    wave = 2 * workers
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn"),
                             initializer=one_blas_thread) as pool:
        while sum(r is not None for r in results.values()) < count:
            if len(results) > 20 * count:
                raise RuntimeError(f"the plan is safe on too few of {len(results)} robots drawn")
            first = len(results)
            futures = {i: pool.submit(attempt, setup, plan, seed, i, source=source)
                       for i in range(first, first + wave)}
            results |= {i: f.result() for i, f in futures.items()}
            if progress:
                progress(f"{sum(r is not None for r in results.values())} of {count} safe "
                         f"robots after {len(results)} drawn")
    kept = [i for i in sorted(results) if results[i] is not None][:count]
    return [results[i] for i in kept], kept[-1] + 1


def judge(trials: list[dict[str, object]]) -> dict[str, object]:
    """Coverage of each interval, the worst relative errors and whether the delay was exact."""
    keys = [k for k, row in trials[0]["parameters"].items() if "inside" in row]
    inside = {k: float(np.mean([t["parameters"][k]["inside"] for t in trials])) for k in keys}
    worst = {k: float(max(abs(t["parameters"][k]["error_relative"] or 0.0) for t in trials))
             for k in keys}
    return {"trials": len(trials), "coverage_95": inside, "worst_error_relative": worst,
            "accurate_within": TOLERANCE, "accurate": all(worst[k] <= TOLERANCE for k in ACCURATE
                                                          if k in worst),
            "delay_exact": all(t["delay_steps"]["truth"] == t["delay_steps"]["estimate"]
                               for t in trials if t["delay_steps"].get("judged", True)),
            "seconds_max": float(max(t["seconds"] for t in trials))}


# Three robots the report identifies (issue 22's closing note): within +-30 % of scenario 1
# in every fitted parameter, each one the plan stays safe on; B has a delay of 2 samples.
SHOWCASE = {
    "A": {"m": 5.33, "M": 2.182, "y_m": 0.041209, "b": 3.844, "cart_coulomb": 0.6425,
          "theta_bias": 0.006195, "cart_lag": 0.02414, "ankle_lag": 0.0187, "delay_steps": 1},
    "B": {"m": 4.6494, "M": 2.37, "y_m": 0.038808, "b": 4.512, "cart_coulomb": 0.6045,
          "theta_bias": 0.004705, "cart_lag": 0.02064, "ankle_lag": 0.01976, "delay_steps": 2},
    "C": {"m": 3.2144, "M": 2.032, "y_m": 0.041895, "b": 3.98, "cart_coulomb": 0.516,
          "theta_bias": 0.00382, "cart_lag": 0.02438, "ankle_lag": 0.01734, "delay_steps": 1},
}
# A robot with the wCK-1413 position servo (balance/records.py wck_setup) the report and the
# tests identify: within 10 % of the file, its servo too, on which the plan sized for the
# file is safe on noise stream 4 (on stream 3 it leaves the cart's travel: on the wCK the
# plan is near its edge); and one within 5 % for the flight image's float32 controller
SERVO_SHOWCASE = {
    "S": {"m": 4.4, "M": 2.2, "y_m": 0.045, "b": 4.3, "cart_coulomb": 0.55, "theta_bias": 0.002,
          "cart_lag": 0.021, "ankle_lag": 0.019, "delay_steps": 1, "servo_stiffness": 15.5,
          "servo_damping": 0.08},
    "S-board": {"m": 4.25, "M": 2.1, "y_m": 0.047, "b": 4.15, "cart_coulomb": 0.52,
                "theta_bias": 0.001, "cart_lag": 0.0205, "ankle_lag": 0.0195, "delay_steps": 1,
                "servo_stiffness": 16.2, "servo_damping": 0.06},
}
SERVO_SEED = 4
