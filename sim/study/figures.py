"""Figures: the paper's Figs. 6-13 reproduced beside the derived robot, single runs, the three
designs side by side, and the frontal-plane animation. File names carry the design, plant
and loop, so no figure overwrites another; a fallen run's curves stop at the fall and the
axes stay on a physical scale."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from codegen.outputs import record_of
from codegen.paths import whole
from derive.designs import DEFAULT_DESIGN
from derive.params import Params
from sim.loop.simulate import FALL_DEG, Result, Setup

THETA_AXIS_DEG = 1.2 * FALL_DEG  # the tilt axis never leaves the physical range
GIF_DPI = 100  # 6.4 in: 640 px wide


def pyplot():  # noqa: ANN202
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _alive(result: Result, run: int = 0) -> slice:
    """Samples up to and including the fall (the whole run if it stands)."""
    if not result.fell[run]:
        return slice(0, len(result.t))
    return slice(0, max(1, int(round(result.t_fall[run] / (result.t[1] - result.t[0])))))


def save(fig, path: Path) -> Path:  # noqa: ANN001
    whole(path, lambda part: fig.savefig(part, dpi=100, metadata={"Software": None}))
    pyplot().close(fig)
    return path


def _outcome(result: Result, run: int = 0) -> str:
    return f"falls at {result.t_fall[run]:.2f} s ({result.fall_reason[run]})" if result.fell[run] \
        else "stands"


def _physical_tilt(ax, theta_deg: np.ndarray) -> None:  # noqa: ANN001
    ax.set_ylim(*(np.array([-1, 1]) * min(THETA_AXIS_DEG, max(2.5, 1.2 * np.abs(theta_deg).max()))))


def _limits(setup: Setup) -> dict[str, float]:
    """The design's actuator bounds and the foot's tipping limit, from its record."""
    rec = record_of(setup.generated)
    return {"F_max": setup.params.F_max, "tau_max": float(rec.bounds["tau"]),
            "tip": float(rec.safety["fall_tip_tau_nm"]),
            "lambda": float(rec.loop.gains["lambda"])}


def _bounds(ax, values: tuple[float, ...], label: str, style: str = ":", color: str = "grey") -> None:  # noqa: ANN001
    for i, v in enumerate(values):
        ax.axhline(v, ls=style, color=color, lw=0.8, label=label if i == 0 else None)


def plot_run(result: Result, setup: Setup, out_dir: Path, run: int = 0,
             design: str = DEFAULT_DESIGN, title: str | None = None, name: str | None = None) -> Path:
    """theta in degrees with the fall threshold; X1 where it differs from theta (lambda != 0);
    the cart with its rail ends; u_c with +-F_max; tau with its clamp and the tipping limit."""
    plt = pyplot()
    sl, t = _alive(result, run), result.t
    lim, p = _limits(setup), setup.params
    show_x1 = lim["lambda"] != 0.0 and not np.array_equal(result.X1, result.theta, equal_nan=True)
    fig, axes = plt.subplots(5 if show_x1 else 4, 1, figsize=(7.5, 10.5 if show_x1 else 9.0),
                             sharex=True)
    ax = iter(axes)
    a = next(ax)
    a.plot(t[sl], np.rad2deg(result.theta[sl, run]), label="theta")
    _physical_tilt(a, np.rad2deg(result.theta[sl, run]))
    shown = a.get_ylim()[1] >= FALL_DEG
    _bounds(a, (FALL_DEG, -FALL_DEG), f"fall: |theta| > {FALL_DEG:g} deg{'' if shown else ' (off scale)'}",
            "--", "tab:red")
    a.set_ylim(*a.get_ylim())
    a.set_ylabel("theta (deg)")
    a.legend(loc="upper right", fontsize=8)
    if show_x1:
        a = next(ax)
        a.plot(t[sl], np.rad2deg(result.X1[sl, run]))
        a.set_ylabel("X1 = theta - lam v (deg)")
        _physical_tilt(a, np.rad2deg(result.X1[sl, run]))
    a = next(ax)
    a.plot(t[sl], result.y[sl, run] * 100, label="cart y")
    a.plot(t[sl], result.y_ref[sl, run] * 100, "--", label="reference y_ref")
    _bounds(a, (p.y_min * 100, p.y_max * 100), "rail ends", "-")
    a.set_ylabel("cart position (cm)")
    a.legend(loc="upper right", fontsize=8)
    a = next(ax)
    a.plot(t[sl], result.u_c[sl, run])
    _bounds(a, (lim["F_max"], -lim["F_max"]), f"+-F_max = {lim['F_max']:g} N")
    a.set_ylabel("u_c (N)")
    a.legend(loc="upper right", fontsize=8)
    a = next(ax)
    a.plot(t[sl], result.tau[sl, run])
    if lim["tau_max"] > 0:
        _bounds(a, (lim["tau_max"], -lim["tau_max"]), f"clamp +-{lim['tau_max']:.3g} N m")
    if lim["tip"] > 0:
        _bounds(a, (lim["tip"], -lim["tip"]), f"tipping +-{lim['tip']:.3g} N m", "--", "tab:red")
    a.set_ylabel("ankle tau (N m)")
    a.set_xlabel("time (s)")
    a.set_xlim(0, t[-1])
    a.legend(loc="upper right", fontsize=8)
    fig.suptitle(title or f"{p.stem}, {design} design: {setup.loop} loop on the "
                 f"{setup.plant} plant, {_outcome(result, run)}")
    for a in axes:
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    return save(fig, out_dir / (name or f"{design}-{p.stem}-{setup.plant}-{setup.loop}.png"))


def plot_log(log: dict[str, np.ndarray], setup: Setup, out_dir: Path, name: str,
             design: str = DEFAULT_DESIGN) -> Path:
    """A run log (sim/ident/log.py, or a board's telemetry) with plot_run's panels: theta and y as
    measured, u_c and tau as commanded; y_ref where the log has it. A telemetry log's first
    cut-off (status CUT_OFF) is where the drawing stops, as a simulated run's fall."""
    from derive.safety import SUPERVISOR_BIT

    n = len(log["t"])
    col = lambda key: log.get(key, np.full(n, np.nan)).reshape(n, 1)  # noqa: E731
    status = log.get("status", np.zeros(n)).astype(np.int64)
    cut = np.flatnonzero(status & SUPERVISOR_BIT["CUT_OFF"])
    fell = bool(cut.size)
    result = Result(t=log["t"], theta=col("theta"), y=col("y"), y_ref=col("y_ref"), u_c=col("u_c"),
                    v=col("v"), X1=col("theta"), status=status.reshape(n, 1),
                    fell=np.array([fell]), t_fall=np.array([log["t"][cut[0]] if fell else np.nan]),
                    fall_reason=["cut off" if fell else None], tau=col("tau"))
    outcome = f"cut off at {result.t_fall[0]:.2f} s" if fell else "no cut-off"
    return plot_run(result, setup, out_dir, design=design, name=f"{name}.png",
                    title=f"log {name} ({design}, {setup.params.stem}): measured theta and y, "
                          f"commanded u_c and tau; {outcome}")


def plot_paper_figure(reproduction: Result, derived: Result, params: Params, out_dir: Path) -> Path:
    """The paper's layout (an X1 and cart-tracking panel, then u_c): left, the reproduction
    under the paper's own assumptions (the cascade on Eq. 9, no rail or force limits); right,
    the same scenario on the derived plant with the coupled loop, the shipped limits and the
    default hardware."""
    plt = pyplot()
    fig, axes = plt.subplots(3, 2, figsize=(11.0, 8.0), sharex=True)
    for col, (r, title) in enumerate((
            (reproduction, "reproduction: cascade on Eq. 9, no rail or force limits"),
            (derived, "derived plant, coupled loop, shipped limits, default hardware"))):
        sl, t = _alive(r), r.t
        axes[0, col].plot(t[sl], np.rad2deg(r.X1[sl, 0]), label="X1")
        axes[0, col].plot(t[sl], np.rad2deg(r.theta[sl, 0]), "--", label="theta")
        axes[0, col].set_ylabel("X1, theta (deg)")
        axes[0, col].set_ylim(-THETA_AXIS_DEG, THETA_AXIS_DEG)
        axes[0, col].legend(loc="best", fontsize=8)
        axes[0, col].set_title(f"{title}\n{_outcome(r)}", fontsize=9)
        axes[1, col].plot(t[sl], r.y[sl, 0] * 100, label="cart y")
        axes[1, col].plot(t[sl], r.y_ref[sl, 0] * 100, "--", label="desired y_ref")
        _bounds(axes[1, col], (params.y_min * 100, params.y_max * 100), "shipped rail ends", "-")
        axes[1, col].set_ylabel("cart position (cm)")
        axes[1, col].legend(loc="best", fontsize=8)
        axes[2, col].plot(t[sl], r.u_c[sl, 0])
        axes[2, col].set_ylabel("u_c (N)")
        axes[2, col].set_xlabel("time (s)")
        axes[2, col].set_xlim(0, t[-1])
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    figs = {"scenario1": "6-7", "scenario2": "8-9", "scenario3": "10-11", "scenario4": "12-13"}
    fig.suptitle(f"Reproduction of the paper's Figs. {figs.get(params.stem, '6-13')} "
                 f"({params.stem}, y_m = {params.y_m} m), paper design")
    fig.text(0.01, 0.005, "Left: the reproduction stands with the real cart off its rail: Eq. 18 "
             "as printed has DC gain -b/M, so the MRAC drives the cart to the other side of its "
             "reference; with no rail the cascade never notices.", fontsize=8)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return save(fig, out_dir / f"paper-figs-{params.stem}.png")


def plot_comparison(runs: dict[str, Result], params: Params, out_dir: Path) -> Path:
    """paper, corrected and ankle-assist on the derived plant, coupled loop, side by side."""
    plt = pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 9.0), sharex=True)
    for name, r in runs.items():
        sl = _alive(r)
        axes[0].plot(r.t[sl], np.rad2deg(r.theta[sl, 0]), label=f"{name} ({_outcome(r)})")
        axes[1].plot(r.t[sl], r.y[sl, 0] * 100)
        axes[2].plot(r.t[sl], r.u_c[sl, 0])
        axes[3].plot(r.t[sl], r.tau[sl, 0])
    axes[0].set_ylabel("theta (deg)")
    axes[0].set_ylim(-THETA_AXIS_DEG, THETA_AXIS_DEG)
    axes[0].legend(loc="best", fontsize=8)
    axes[1].set_ylabel("cart y (cm)")
    for y in (params.y_min, params.y_max):
        axes[1].axhline(y * 100, color="grey", lw=0.5)
    axes[2].set_ylabel("u_c (N)")
    axes[3].set_ylabel("ankle tau (N m)")
    axes[3].set_xlabel("time (s)")
    axes[3].set_xlim(0, next(iter(runs.values())).t[-1])
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{params.stem}: the three designs on the derived plant, coupled, 2 degrees")
    fig.tight_layout()
    return save(fig, out_dir / f"compare-{params.stem}.png")


UNLIMITED = {"y_min": -5.0, "y_max": 5.0, "F_max": 2000.0}  # the paper simulated no limits


def paper_figure(params: Params, generated: Path, out_dir: Path) -> Path:
    """Run both sides of plot_paper_figure for one scenario and draw it."""
    import tempfile

    from codegen.generate import generate_params
    from sim.loop.hardware import Hardware
    from sim.loop.simulate import simulate

    free = params.replace(**UNLIMITED)
    with tempfile.TemporaryDirectory(prefix="balance-figs-") as tmp:
        folder = generate_params([free], Path(tmp), ("paper",))[0]
        reproduction = simulate(Setup(params=free, generated=folder, plant="paper", loop="cascade",
                                      hardware=Hardware.ideal()))
    derived = simulate(Setup(params=params, generated=generated))
    return plot_paper_figure(reproduction, derived, params, out_dir)


def frontal_points(params: Params, theta: float, y: float) -> dict[str, np.ndarray]:
    """D, B, C (body), A (cart) and the rail's ends in the frontal plane (derive/lagrange.py's
    frame: x toward the cart's side, z up)."""
    e_z2 = np.array([np.sin(theta), np.cos(theta)])
    e_y2 = np.array([np.cos(theta), -np.sin(theta)])
    B = params.L * e_z2
    rail = B + params.h * e_z2
    return {"D": np.zeros(2), "B": B, "C": B - params.y_m * e_y2, "A": rail + y * e_y2,
            "rail": np.array([rail + params.y_min * e_y2, rail + params.y_max * e_y2])}


def animate(result: Result, params: Params, path: Path, title: str, every: int = 5) -> Path:
    """A GIF of the run in the frontal plane: leg, body mass, cart on its rail and an arrow for
    the ankle torque, with a time stamp (matplotlib.animation, Pillow)."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    plt = pyplot()
    sl = _alive(result)
    frames = list(range(0, sl.stop, every)) + [sl.stop - 1]
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    reach = params.L + params.h + params.y_max
    ax.set_xlim(-reach * 0.8, reach * 0.8)
    ax.set_ylim(-0.08, reach * 1.05)
    ax.set_aspect("equal")
    ax.axhline(0.0, color="k", lw=1)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("x, toward the cart's side (m)")
    ax.set_ylabel("z, up (m)")
    leg, = ax.plot([], [], "k-", lw=3)
    rail, = ax.plot([], [], "-", color="grey", lw=2)
    arm, = ax.plot([], [], "k-", lw=1)
    body, = ax.plot([], [], "o", color="tab:blue", ms=14)
    cart, = ax.plot([], [], "s", color="tab:orange", ms=10)
    stamp = ax.text(0.02, 0.97, "", transform=ax.transAxes, fontsize=8, va="top")
    arrow = ax.annotate("", xy=(0, 0), xytext=(0, 0),
                        arrowprops={"arrowstyle": "->", "color": "tab:red", "lw": 2})
    tau_scale = 0.1 / max(1e-9, float(np.abs(result.tau[sl, 0]).max()) or 1.0)

    def draw(k: int):  # noqa: ANN202
        pts = frontal_points(params, float(result.theta[k, 0]), float(result.y[k, 0]))
        leg.set_data([pts["D"][0], pts["B"][0]], [pts["D"][1], pts["B"][1]])
        rail.set_data(pts["rail"][:, 0], pts["rail"][:, 1])
        arm.set_data([pts["C"][0], pts["B"][0]], [pts["C"][1], pts["B"][1]])
        body.set_data([pts["C"][0]], [pts["C"][1]])
        cart.set_data([pts["A"][0]], [pts["A"][1]])
        tau = float(result.tau[k, 0])
        arrow.set_position((0.0, 0.03))
        arrow.xy = (tau * tau_scale, 0.03)
        fell = " (fallen)" if result.fell[0] and k == sl.stop - 1 else ""
        stamp.set_text(f"t = {result.t[k]:5.2f} s{fell}\ntheta = {np.rad2deg(result.theta[k, 0]):6.2f} deg"
                       f"\ntau = {tau:5.2f} N m")
        return leg, rail, arm, body, cart, stamp, arrow

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    whole(path, lambda part: anim.save(part, writer=PillowWriter(fps=round(1.0 / (every * params.Ts))),
                                       dpi=GIF_DPI))
    plt.close(fig)
    return path
