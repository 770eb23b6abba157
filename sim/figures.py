"""PNG figures in the layout of the paper's Figs. 6-13, plus theta, which the paper never plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.simulate import Result, Setup


def plot_run(result: Result, setup: Setup, out_dir: Path, run: int = 0) -> Path:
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
    fig.suptitle(f"{setup.params.stem}: {setup.loop} loop on the {setup.plant} plant{fell}")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path = out_dir / f"{setup.params.stem}-{setup.plant}-{setup.loop}.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
