"""The figure of an identification's fit (`balance identify --plot`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.ident.identify import SEGMENT, Fit, simulated_fit
from sim.study.figures import pyplot, save


def plot_fit(fit: Fit, out_dir: Path, name: str) -> Path:
    """An identification's fit: measured against replayed theta and y with the fitted
    values, each shooting segment from its own fitted start, and the residuals."""
    d = simulated_fit(fit)
    gap = lambda a: np.insert(a.astype(float), np.arange(SEGMENT, len(a), SEGMENT), np.nan)  # noqa: E731
    t = gap(d["t"])
    plt = pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(11.0, 9.0), sharex=True)
    axes[0].plot(t, np.rad2deg(gap(d["theta"])), ".", ms=2, label="measured")
    axes[0].plot(t, np.rad2deg(gap(d["theta_fit"])), label="replayed, fitted values")
    axes[0].set_ylabel("theta (deg)")
    axes[1].plot(t, 1e3 * gap(d["theta"] - d["theta_fit"]), lw=0.6)
    axes[1].set_ylabel("theta residual (mrad)")
    axes[2].plot(t, 100 * gap(d["y"]), ".", ms=2, label="measured")
    axes[2].plot(t, 100 * gap(d["y_fit"]), label="replayed, fitted values")
    axes[2].set_ylabel("cart y (cm)")
    axes[3].plot(t, 1e3 * gap(d["y"] - d["y_fit"]), lw=0.6)
    axes[3].set_ylabel("y residual (mm)")
    axes[3].set_xlabel("t (s)")
    for ax in (axes[0], axes[2]):
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(f"identification fit, log {name}: {fit.segments} segments of {SEGMENT} samples, "
                 f"delay {fit.delay} samples", fontsize=10)
    fig.tight_layout()
    return save(fig, out_dir / f"{name}-fit.png")
