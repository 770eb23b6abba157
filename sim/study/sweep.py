"""Monte-Carlo sweeps around a parameter file, vectorised over runs (one numpy array per
quantity, one simulation loop for all runs).

`sweep` draws everything at once; `robustness` runs one batch per kind of trouble
(mass, friction, y_m error, noise, pushes, sampling jitter, then all of them together)
and reports a success rate for each. The controller is always the one designed for the
nominal parameter file; only the simulated robot and its environment change.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from derive.safety import FALL_REASONS
from sim.loop.hardware import Hardware
from sim.loop.plant import ROBOT_KEYS
from sim.loop.simulate import Setup, effort, settling_time, simulate, steady_state

SPREAD = {"m": 0.10, "M": 0.10, "b": 0.20, "y_m": 0.10}  # relative, uniform
NOISE = {"noise_theta_deg": 0.05, "noise_y": 1e-4}        # 1 sigma, y_dot from the noisy y
PUSH = {"start": (2.0, 6.0), "duration": 0.1, "force": 5.0}  # s, s, N (uniform +-force)
THETA0_DEG = (0.5, 3.0)                                   # |theta0| drawn uniformly, random sign
JITTER = 1e-3                                              # s, 1 sigma of the sample instant
KINDS = {
    "mass +-20%": {"robot": {"m": 0.2, "M": 0.2}},
    "friction +-20%": {"robot": {"b": 0.2}},
    "y_m +-10%": {"robot": {"y_m": 0.1}},
    "sensor noise": {"noise": True},
    "pushes": {"pushes": True},
    "sampling jitter": {"jitter": True},
    "all of the above": {"robot": {"m": 0.2, "M": 0.2, "b": 0.2, "y_m": 0.1}, "noise": True,
                         "pushes": True, "jitter": True},
}


def _uniform(rng: np.random.Generator, centre: float, spread: float, runs: int) -> np.ndarray:
    return centre * rng.uniform(1 - spread, 1 + spread, runs)


def _theta0(rng: np.random.Generator, runs: int) -> np.ndarray:
    return np.deg2rad(rng.uniform(*THETA0_DEG, runs)) * rng.choice([-1.0, 1.0], runs)


@dataclass(frozen=True)
class Box:
    """Robots drawn uniformly within +-spread of the file's values (SPREAD)."""

    spread: tuple[tuple[str, float], ...] = tuple(SPREAD.items())

    def draw(self, setup: Setup, runs: int, rng: np.random.Generator) -> Setup:
        p = setup.params
        robot = {k: _uniform(rng, getattr(p, k), s, runs) for k, s in self.spread}
        return replace(setup, runs=runs, robot=robot, theta0=_theta0(rng, runs))

    def to_json(self) -> dict[str, object]:
        return {"kind": "box", "spread": dict(self.spread)}


@dataclass(frozen=True)
class Gaussian:
    """Robots drawn from a multivariate normal over robot and [hardware] keys (an
    identification's estimate and covariance), kept inside `lower` (a draw below is redrawn
    at the bound: masses, lengths, friction and lags are not negative)."""

    keys: tuple[str, ...]
    mean: tuple[float, ...]
    cov: tuple[tuple[float, ...], ...]
    lower: tuple[float, ...]

    def draw(self, setup: Setup, runs: int, rng: np.random.Generator) -> Setup:
        x = rng.multivariate_normal(np.array(self.mean), np.array(self.cov), runs, method="cholesky")
        x = np.maximum(x, np.array(self.lower))
        values = dict(zip(self.keys, x.T, strict=True))
        robot = {k: v for k, v in values.items() if k in ROBOT_KEYS}
        hardware = {k: v for k, v in values.items() if k not in ROBOT_KEYS}
        base = setup.hardware or Hardware.of(setup.params)
        return replace(setup, runs=runs, robot=robot, theta0=_theta0(rng, runs),
                       hardware=base.with_values(**hardware) if hardware else setup.hardware)

    def to_json(self) -> dict[str, object]:
        std = np.sqrt(np.diag(np.array(self.cov)))
        return {"kind": "gaussian", "mean": dict(zip(self.keys, self.mean, strict=True)),
                "std": dict(zip(self.keys, std.tolist(), strict=True))}


BOX = Box()


def draw(setup: Setup, runs: int, seed: int, drawer: Box | Gaussian = BOX) -> Setup:
    return replace(drawer.draw(setup, runs, np.random.default_rng(seed)), seed=seed)


def _pct(x: np.ndarray) -> dict[str, float | None]:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"p5": None, "p50": None, "p95": None}
    return {f"p{q}": float(np.percentile(x, q)) for q in (5, 50, 95)}


def _fall_reasons(result) -> dict[str, int]:  # noqa: ANN001
    return {r: int(sum(1 for x in result.fall_reason if x == r))
            for r in FALL_REASONS}


# The steady-state actuator effort (sim/loop/simulate.py effort) the sweep reports, over its
# standing runs: key -> (actuator, figure).
STEADY_EFFORT = {"tau_rms": ("tau", "rms"), "tau_sign_changes_per_s": ("tau", "sign_changes_per_s"),
                 "u_c_rms": ("u_c", "rms"), "u_c_sign_changes_per_s": ("u_c", "sign_changes_per_s")}
CHUNK = 2000  # runs per vectorised batch: memory stays flat however many runs are asked for


def _chunks(runs: int) -> list[tuple[int, int]]:
    return [(start, min(CHUNK, runs - start)) for start in range(0, runs, CHUNK)]


def chunk(setup: Setup, seed: int, index: int, start: int, n: int,
          drawer: Box | Gaussian = BOX) -> dict[str, object]:
    """Runs start..start+n-1 of a sweep: chunk `index` draws its robots from a seed made of
    (seed, index), each run its noise from its global index, so a run is the same whichever
    process or machine simulates it. Also the process's peak resident memory (bytes)."""
    drawn = replace(draw(setup, n, seed * 1_000_003 + index, drawer),
                    run_seeds=np.arange(start, start + n))
    result = simulate(drawn)
    stood = ~result.fell
    efforts = [effort(result, i) for i in np.flatnonzero(stood)]
    return {"stood": stood,
            "settle": np.array([_settling(result, drawn, i) for i in np.flatnonzero(stood)], dtype=float),
            "travel": np.abs(result.y - result.y[0]).max(axis=0),
            "force": np.abs(result.u_c).max(axis=0),
            "steady": {key: np.array([e[actuator][figure] for e in efforts], dtype=float)
                       for key, (actuator, figure) in STEADY_EFFORT.items()},
            "reasons": _fall_reasons(result), "peak_rss": peak_rss()}


def peak_rss() -> int:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: kB


def sweep(setup: Setup, runs: int, seed: int = 0, progress=None,  # noqa: ANN001
          drawer: Box | Gaussian = BOX, workers: int = 1, scheduler: str | None = None
          ) -> dict[str, object]:
    """`runs` drawn runs, simulated CHUNK at a time (sim/study/parallel.py: in this process, in
    `workers` processes, or on the Dask cluster at `scheduler`; the same runs either way).
    Memory is one chunk's working set per worker plus 25 bytes a run for the exact
    percentiles (settling, travel, force and standing)."""
    from sim.study.parallel import map_chunks

    chunks = _chunks(runs)
    jobs = [(setup, seed, index, start, n, drawer) for index, (start, n) in enumerate(chunks)]
    labels = [f"sweep: runs {start + 1}-{start + n} of {runs}" for start, n in chunks]
    parts = map_chunks(chunk, jobs, workers, scheduler, progress, labels)
    reasons = dict.fromkeys(FALL_REASONS, 0)
    for part in parts:
        for why, count in part["reasons"].items():
            reasons[why] += count
    joined = lambda key: np.concatenate([part[key] for part in parts])  # noqa: E731
    return {"runs": runs, "success_rate": float(joined("stood").mean()),
            "draw": drawer.to_json(), "theta0_deg_abs_range": list(THETA0_DEG),
            "theta0_sign": "random",
            "noise_theta_deg": setup.noise_theta_deg, "noise_y": setup.noise_y,
            "settling_time": _pct(joined("settle")),
            "peak_cart_travel": _pct(joined("travel")),
            "peak_force": _pct(joined("force")), "fall_reasons": reasons,
            "steady_effort": {key: _pct(np.concatenate([part["steady"][key] for part in parts]))
                              for key in STEADY_EFFORT},
            "chunk": CHUNK, "peak_rss_bytes": max(part["peak_rss"] for part in parts)}


def _settling(result, drawn: Setup, i: int) -> float:  # noqa: ANN001
    steady, band = steady_state(result.t, result.theta[:, i], drawn.theta0[i])
    s = settling_time(result.t, result.theta[:, i], band, steady)
    return np.nan if s is None else s


def _batch(setup: Setup, kind: dict, runs: int, rng: np.random.Generator) -> Setup:
    p = setup.params
    robot = {k: _uniform(rng, getattr(p, k), s, runs) for k, s in kind.get("robot", {}).items()}
    changes: dict[str, object] = {"runs": runs, "robot": robot, "seed": int(rng.integers(2**31))}
    if kind.get("noise"):
        changes.update(NOISE)
    if kind.get("pushes"):
        start = rng.uniform(*PUSH["start"], runs)
        force = rng.uniform(-PUSH["force"], PUSH["force"], runs)
        changes["pushes"] = np.column_stack([start, np.full(runs, PUSH["duration"]), force])
    if kind.get("jitter"):
        changes["jitter"] = JITTER
    return replace(setup, **changes)


def trouble(setup: Setup, name: str, runs: int, seed: int = 0) -> Setup:
    """The batch of one kind of trouble (KINDS), drawn as robustness() draws its first kind."""
    return _batch(setup, KINDS[name], runs, np.random.default_rng(seed))


def robustness(setup: Setup, runs: int, seed: int = 0) -> dict[str, object]:
    """One batch of `runs` per kind of trouble, each from the setup's initial tilt."""
    rng = np.random.default_rng(seed)
    report: dict[str, object] = {}
    for name, kind in KINDS.items():
        result = simulate(_batch(setup, kind, runs, rng))
        ok = ~result.fell
        final = np.abs(result.theta[-1, ok]) if ok.any() else np.array([])
        report[name] = {"success_rate": float(ok.mean()),
                        "theta_final_within_1mrad": float(np.mean(final < 1e-3)) if ok.any() else 0.0,
                        "peak_abs_tau": _pct(np.abs(result.tau).max(axis=0)),
                        "peak_abs_u": _pct(np.abs(result.u_c).max(axis=0)),
                        "steady_tau_rms": _pct([effort(result, i)["tau"]["rms"]
                                                for i in np.flatnonzero(ok)]),
                        "fall_reasons": _fall_reasons(result)}
    return {"runs_per_kind": runs, "theta0_deg": setup.theta0_deg, "duration": setup.duration,
            "push": PUSH, "noise": NOISE, "jitter_s": JITTER, "kinds": report}


def recoverable_tilt(setup: Setup, runs: int = 60, largest_deg: float = 10.0) -> dict[str, object]:
    """The largest initial tilt from which the robot stays up, on a log grid from 1e-3 degrees
    (one vectorised batch): every smaller tilt of the grid must stand as well."""
    grid = np.logspace(-3, np.log10(largest_deg), runs)
    result = simulate(replace(setup, runs=runs, theta0=np.deg2rad(grid)))
    standing = ~result.fell
    first_fall = int(np.argmin(standing)) if not standing.all() else runs
    return {"recoverable_tilt_deg": float(grid[first_fall - 1]) if first_fall else 0.0,
            "first_falling_tilt_deg": float(grid[first_fall]) if first_fall < runs else None,
            "grid_deg": [float(grid[0]), float(grid[-1])], "runs": runs,
            "duration": setup.duration, "plant": setup.plant, "loop": setup.loop}


PUSH_TEST = {"start": 1.0, "duration": 0.1}  # s: a push 1 s into a run from upright, 0.1 s long
PUSH_GRID_NS = (20.0, 40)  # the coarse grid: up to 20 N s in 40 steps, then 20 finer steps


def push_recovery(setup: Setup) -> dict[str, object]:
    """The largest sideways push at the body's height (a torque F*L about the ankle) that the
    robot recovers from, as an impulse F * duration in N s, from upright, toward the cart's side
    and away from it: a coarse grid, then a fine one between the last impulse that stood and
    the first that fell, each in one batch; every smaller impulse of a grid must stand too."""
    largest, steps = PUSH_GRID_NS
    out: dict[str, object] = {"push_duration_s": PUSH_TEST["duration"], "start_s": PUSH_TEST["start"],
                              "search_bound_Ns": largest}
    for name, sign in (("toward_cart_Ns", 1.0), ("away_from_cart_Ns", -1.0)):
        coarse = np.linspace(0.0, largest, steps + 1)          # 0 N s first: does it stand at all?
        stood = _pushed(setup, sign * coarse)
        if not stood[0]:
            out[name] = None
            continue
        first_fall = int(np.argmin(stood)) if not stood.all() else len(coarse)
        if first_fall == len(coarse):
            out[name] = largest
            continue
        fine = np.linspace(coarse[first_fall - 1], coarse[first_fall], 22)[1:-1]
        stood = _pushed(setup, sign * fine)
        last = int(np.argmin(stood)) - 1 if not stood.all() else len(fine) - 1
        out[name] = float(fine[last]) if last >= 0 else float(coarse[first_fall - 1])
    return out


def _pushed(setup: Setup, impulses: np.ndarray) -> np.ndarray:
    n = len(impulses)
    pushes = np.column_stack([np.full(n, PUSH_TEST["start"]), np.full(n, PUSH_TEST["duration"]),
                              impulses / PUSH_TEST["duration"]])
    result = simulate(replace(setup, runs=n, theta0=np.zeros(n), pushes=pushes, robot={},
                              run_seeds=np.zeros(n, dtype=int)))
    return ~result.fell


RANGE_SEARCH = (0.25, 3.0)  # x the file's value: the bounds searched below and above it
RANGE_STEPS = 9             # bisection steps per edge: 0.3 % and 0.4 % of the value


def standing_range(setup: Setup, key: str = "m") -> dict[str, object]:
    """The interval of one [robot] value, around the file's, inside which the run stands:
    each edge by bisection between the file's value and RANGE_SEARCH, both edges in one batch
    per step, every run with the same noise. An edge at a search bound means it stood there."""
    nominal = float(getattr(setup.params, key))
    inside = np.full(2, nominal)
    outside = nominal * np.array(RANGE_SEARCH)

    def stands(values: np.ndarray) -> np.ndarray:
        runs = len(values)
        return ~simulate(replace(setup, runs=runs, robot={key: values}, theta0=None,
                                 run_seeds=np.zeros(runs, dtype=int))).fell

    first = stands(np.array([nominal, *outside]))
    if not first[0]:
        return {"key": key, "nominal": nominal, "stands": None}
    inside = np.where(first[1:], outside, inside)
    for _ in range(RANGE_STEPS):
        if (inside == outside).all():
            break
        middle = 0.5 * (inside + outside)
        stood = stands(middle)
        inside, outside = np.where(stood, middle, inside), np.where(stood, outside, middle)
    return {"key": key, "nominal": nominal, "stands": [float(inside[0]), float(inside[1])],
            "resolution": [float(abs(outside[0] - inside[0])), float(abs(outside[1] - inside[1]))],
            "plant": setup.plant, "foot": setup.foot if setup.plant == "mujoco" else None}
