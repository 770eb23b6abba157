"""PNG figures in the layout of the paper's Figs. 6-13, plus theta, which the paper never plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from derive.params import Params
from sim.simulate import Result, Setup


def plot_run(result: Result, setup: Setup, out_dir: Path, run: int = 0,
             design: str = "paper") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    t = result.t
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 9.0), sharex=True)
    axes[0].plot(t, result.X1[:, run])
    axes[0].set_ylabel("X1 (rad)")
    axes[1].plot(t, result.y[:, run] * 100, label="cart y")
    axes[1].plot(t, result.y_ref[:, run] * 100, "--", label="reference y_ref")
    axes[1].axhline(setup.params.y_min * 100, color="grey", lw=0.5)
    axes[1].axhline(setup.params.y_max * 100, color="grey", lw=0.5)
    axes[1].set_ylabel("cart position (cm)")
    axes[1].legend(loc="best", fontsize=8)
    axes[2].plot(t, result.u_c[:, run])
    axes[2].set_ylabel("u_c (N)")
    axes[3].plot(t, np.rad2deg(result.theta[:, run]))
    axes[3].set_ylabel("theta (deg)")
    axes[3].set_xlabel("time (s)")
    fell = f", fell at {result.t_fall[run]:.2f} s" if result.fell[run] else ""
    fig.suptitle(f"{setup.params.stem}, {design} design: {setup.loop} loop on the "
                 f"{setup.plant} plant{fell}")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    prefix = "" if design == "paper" else f"{design}-"
    path = out_dir / f"{prefix}{setup.params.stem}-{setup.plant}-{setup.loop}.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_comparison(runs: dict[str, Result], params: Params, out_dir: Path) -> Path:
    """paper, corrected and ankle-assist on the derived plant, coupled loop, side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 9.0), sharex=True)
    for name, r in runs.items():
        end = len(r.t) if not r.fell[0] else int(round(r.t_fall[0] / (r.t[1] - r.t[0])))
        label = name + (f" (falls at {r.t_fall[0]:.2f} s)" if r.fell[0] else " (stands)")
        sl = slice(0, max(end, 1))
        axes[0].plot(r.t[sl], np.rad2deg(r.theta[sl, 0]), label=label)
        axes[1].plot(r.t[sl], r.y[sl, 0] * 100)
        axes[2].plot(r.t[sl], r.u_c[sl, 0])
        axes[3].plot(r.t[sl], r.tau[sl, 0])
    axes[0].set_ylabel("theta (deg)")
    axes[0].set_ylim(-10, 10)
    axes[0].legend(loc="best", fontsize=8)
    axes[1].set_ylabel("cart y (cm)")
    for y in (params.y_min, params.y_max):
        axes[1].axhline(y * 100, color="grey", lw=0.5)
    axes[2].set_ylabel("u_c (N)")
    axes[3].set_ylabel("ankle tau (N m)")
    axes[3].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{params.stem}: the three designs on the derived plant, coupled, 2 degrees")
    fig.tight_layout()
    path = out_dir / f"compare-{params.stem}.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
