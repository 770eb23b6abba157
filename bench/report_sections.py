"""Where `balance report` spends its time: each of its jobs (balance/report/__init__.py JOBS)
and the figures, run as the report runs them (WORKERS processes taking the jobs in order, one
BLAS thread each), with the wall time and this process's CPU time of each (a
section that drives QEMU, the cross compiler or cppcheck spends most of its time in them,
which the CPU column leaves out). The tool cache (build/cache) is used as the report uses it.

    .venv/bin/python bench/report_sections.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from balance import report  # noqa: E402
from sim.study.parallel import one_blas_thread  # noqa: E402


def _quiet(_: str) -> None:
    pass


def _timed(run) -> tuple[list[str], float, float]:  # noqa: ANN001
    wall, cpu = time.perf_counter(), time.process_time()
    names = run()
    return names, time.perf_counter() - wall, time.process_time() - cpu


def job(index: int) -> list[tuple[str, list[str], float, float]]:
    return [(f"job {index}", *_timed(lambda s=section: list(s(_quiet))))
            for section in report.JOBS[index]]


def figures() -> list[tuple[str, list[str], float, float]]:
    with tempfile.TemporaryDirectory() as tmp:
        return [("figures", *_timed(lambda: [p.name for p in report.figures(_quiet, out=Path(tmp))][:1]))]


def main() -> int:
    began = time.perf_counter()
    with ProcessPoolExecutor(report.WORKERS, initializer=one_blas_thread) as pool:
        jobs = [pool.submit(job, i) for i in range(report.FIGURES_AFTER)] + [pool.submit(figures)]
        jobs += [pool.submit(job, i) for i in range(report.FIGURES_AFTER, len(report.JOBS))]
        rows = [row for done in jobs for row in done.result()]
    print(f"{'where':8s} {'wall s':>7s} {'cpu s':>6s}  sections")
    for where, names, wall, cpu in rows:
        print(f"{where:8s} {wall:7.1f} {cpu:6.1f}  {', '.join(names)}")
    print(f"all: {time.perf_counter() - began:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
