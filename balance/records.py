"""The stored records, whose studies are too long for CI: the noise study, the interval
coverage of `balance identify`, and the sweep's speed-up. Each is keyed by the numbers of a
short run of its own study (its probe), floats to 10 significant digits: a record is stale
when the code it runs would print other numbers, not when a file it reads was edited."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path

from codegen.paths import GENERATED_DIR, REPO, shipped_params
from derive.designs import DEFAULT_DESIGN

RECORDS = "docs/records"
NOISE_RECORD = f"{RECORDS}/noise-study.json"
COVERAGE_RECORD = f"{RECORDS}/identify-coverage.json"
SCALING_RECORD = f"{RECORDS}/sweep-scaling.json"
PUSH_RECORD = f"{RECORDS}/push-bound.json"
SOURCES_RECORD = f"{RECORDS}/identify-sources.json"
# the second coverage record: the same study on MuJoCo's plant with the foot free
COVERAGE_SOURCE = "mujoco-free"
COVERAGE_FREE_RECORD = f"{RECORDS}/identify-coverage-{COVERAGE_SOURCE}.json"
SOURCE_PROBE_S = 2.0    # s: each source's log in the sources record's probe

NOISE_DURATIONS_S = (600.0, 3600.0)
NOISE_PROBE_S = 5.0     # s: the short noise study
COVERAGE_PROBE_S = 8.0  # s: the plan of the short coverage study, one robot
SCALING_PROBE_RUNS = 40  # runs of the short sweep
PUSH_PROBE_NS = 0.5      # N s: the push of the one recovery solved


def rounded(value: object) -> object:
    if isinstance(value, float):
        return float(f"{value:.10g}")
    if isinstance(value, dict):
        return {k: rounded(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [rounded(v) for v in value]
    return value


def _digest(numbers: object) -> str:
    return hashlib.sha256(json.dumps(rounded(numbers), sort_keys=True).encode()).hexdigest()


def setup(**changes):  # noqa: ANN201 (sim.loop.simulate.Setup, imported late)
    """Scenario 1 with the default design: what every record studies."""
    from derive.params import load
    from sim.loop.simulate import Setup

    path = shipped_params()[0]
    return Setup(params=load(path), generated=GENERATED_DIR / DEFAULT_DESIGN / path.stem,
                 **changes)


def noise_probe() -> str:
    """A noise study of NOISE_PROBE_S, both laws, the record's settings."""
    from derive.params import load
    from sim.study.noise_study import Study, noise_study

    study = noise_study(Study(params=load(shipped_params()[0]), duration=NOISE_PROBE_S),
                        parallel=False)
    study.pop("params")  # the checkout's path
    return _digest({"durations": NOISE_DURATIONS_S, "study": study})


def coverage_probe(source: str = "simulator") -> str:
    """The first robot of bench/identify_coverage.py's stream 0 on `source`, through a plan
    of COVERAGE_PROBE_S designed as the bench designs its 60 s one, fitted and judged."""
    from sim.ident.experiment import design
    from sim.ident.identify_study import attempt

    robot = setup(theta0_deg=0.5)
    trial = attempt(robot, design(robot, DEFAULT_DESIGN, COVERAGE_PROBE_S), seed=0, index=0,
                    source=source)
    if trial is not None:
        trial.pop("seconds")
    return _digest(trial)


def sources_probe() -> str:
    """Each source's log of a SOURCE_PROBE_S cut of the 60 s plan (sim/board/sources.py), and
    the coverage probe's fit: what the sources record's logs and fits come from."""
    from dataclasses import replace

    from sim.board.sources import SOURCES
    from sim.ident.experiment import design
    from sim.ident.identify_study import SHOWCASE

    robot = setup(theta0_deg=0.5)
    plan = replace(design(robot, DEFAULT_DESIGN, 60.0), duration=SOURCE_PROBE_S)
    logs = {}
    for name, source in SOURCES.items():
        log, failed, truth = source.log(robot, plan, dict(SHOWCASE["A"]), 20)
        logs[name] = {"failed": failed, "truth": truth,
                      "log": {k: [float(x) for x in v[::10]] for k, v in log.items()}}
    return _digest({"logs": logs, "fit": coverage_probe()})


def scaling_probe() -> str:
    """The sweep's outcome over SCALING_PROBE_RUNS runs in one process (what the bench
    checks every other way of running it against)."""
    from sim.study.sweep import sweep

    result = sweep(setup(), SCALING_PROBE_RUNS, seed=0)
    result.pop("peak_rss_bytes")
    return _digest(result)


def push_probe() -> str:
    """One recovery of the push bound's (sim/study/push_bound.py), PUSH_PROBE_NS toward the
    cart, at the record's limits: whether it is found and its cost, to 6 digits (IPOPT's last
    digits follow the BLAS it runs on)."""
    from codegen.outputs import record_of
    from derive.params import load
    from sim.study import push_bound

    path = shipped_params()[0]
    p = load(path)
    y_eq, tau_max, sole = push_bound.limits(record_of(GENERATED_DIR / DEFAULT_DESIGN / path.stem))
    ok, status, cost = push_bound.recoverable(p, y_eq, tau_max, PUSH_PROBE_NS)
    settings = [push_bound.HORIZON_S, push_bound.SUBSTEPS, push_bound.BISECTIONS, push_bound.UPPER_NS]
    return _digest({"ok": ok, "status": status, "cost": float(f"{cost:.6g}"), "settings": settings,
                    "variants": list(push_bound.variants(p, tau_max, sole))})


MAKERS = {COVERAGE_RECORD: "bench/identify_coverage.py", SCALING_RECORD: "bench/sweep_scaling.py",
          PUSH_RECORD: "bench/push_bound.py --record",
          COVERAGE_FREE_RECORD: f"bench/identify_coverage.py --source {COVERAGE_SOURCE}",
          SOURCES_RECORD: "bench/identify_sources.py"}  # the noise study's: `balance report --long`


def stored(rel: str) -> tuple[dict[str, object] | None, str]:
    """A bench's stored record, and a line saying it is missing or stale ('' when fresh)."""
    from codegen.paths import REPO

    path, command = REPO / rel, MAKERS[rel]
    if not path.exists():
        return None, f"\n**No record**: run `.venv/bin/python {command}`.\n"
    record = json.loads(path.read_text())
    stale = record.get("probe_sha256") != PROBES[rel]()
    return record, (f"\n**The record is stale**: the code it was produced with has changed "
                    f"since; run `.venv/bin/python {command}`.\n" if stale else "")


PROBES: dict[str, Callable[[], str]] = {NOISE_RECORD: noise_probe,
                                        COVERAGE_RECORD: coverage_probe,
                                        SCALING_RECORD: scaling_probe,
                                        PUSH_RECORD: push_probe,
                                        COVERAGE_FREE_RECORD: lambda: coverage_probe(COVERAGE_SOURCE),
                                        SOURCES_RECORD: sources_probe}


WCK_PRESET = Path("params") / "hardware" / "wck-1413.toml"  # the servo the UXA-90 likely has


def wck_text(preset: str, extra: str = "") -> str:
    """Scenario 1 with the wCK-1413 preset (a position servo), `preset` its path as the file
    names it, and `extra` more [hardware] lines."""
    return shipped_params()[0].read_text() + f'\n[hardware]\npreset = "{preset}"\n{extra}'


def wck_setup(folder, **changes):  # noqa: ANN001, ANN201 (Path; sim.loop.simulate.Setup)
    """setup() with the wCK-1413 preset: wck_text as `folder`/scenario1-wck.toml, its default
    design generated in `folder`/generated."""
    from codegen.generate import generate_params
    from derive.params import load
    from sim.loop.simulate import Setup

    path = Path(folder) / "scenario1-wck.toml"
    path.write_text(wck_text((REPO / WCK_PRESET).as_posix()))
    p = load(path)
    generated = generate_params([p], Path(folder) / "generated", (DEFAULT_DESIGN,))[0]
    return Setup(params=p, generated=generated, **changes)
