"""The figures README.md and docs/ show."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from balance.report.format import DEFAULT, DOCS, PUBLISHED, _folder
from codegen.paths import REPO, shipped_params
from derive.designs import DESIGNS


def figures(progress: Callable[[str], None], docs: Path = DOCS, out: Path | None = None) -> list[Path]:
    """The figures the README and docs/results.md show, into docs/figures (or `out`)."""
    from derive.params import load
    from sim.loop.simulate import Setup, simulate
    from sim.study.figures import animate, paper_figure, plot_comparison

    out = out or REPO / docs / "figures"
    written = []
    for path in shipped_params():
        progress(f"report: the paper's figures, {path.stem}")
        written.append(paper_figure(load(path), _folder(PUBLISHED, path.stem), out))
    p = load(shipped_params()[0])
    runs = {d: simulate(Setup(params=p, generated=_folder(d, p.stem))) for d in DESIGNS}
    written.append(plot_comparison(runs, p, out))
    for design in (PUBLISHED, DEFAULT):
        progress(f"report: animation, {design}")
        title = f"{p.stem}, {design} design, derived plant, coupled loop"
        written.append(animate(runs[design], p, out / f"{design}-{p.stem}.gif", title))
    return written
