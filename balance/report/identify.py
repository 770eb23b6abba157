"""`balance report`'s tables for issue 22: the experiment on the board, identification of
three robots, the retuned controller, and the bench records (interval coverage over 50
robots, the sweep's speed-up), each keyed by its probe (balance/records.py)."""

from __future__ import annotations

import hashlib
import tempfile
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from balance import records
from balance.records import COVERAGE_RECORD, SCALING_RECORD, SOURCES_RECORD
from codegen.paths import shipped_params
from derive.designs import DEFAULT_DESIGN


def _setup(**changes):  # noqa: ANN202
    return records.setup(theta0_deg=0.5, **changes)


def experiment_table(progress: Callable[[str], None], fmt, table) -> str:  # noqa: ANN001
    """The 60 s plan `balance experiment` makes for scenario 1, and a 3 s cut of it run by
    the flight image over the emulated UART (`balance hil --io uart --plan`)."""
    from sim.board.hil import hil
    from sim.ident.experiment import design

    progress("report: the experiment plan, and on the board")
    setup = _setup()
    plan = design(setup, DEFAULT_DESIGN, 60.0)
    found = plan.checked
    with tempfile.TemporaryDirectory(prefix="balance-report-experiment-") as tmp:
        board = hil(replace(setup, duration=3.0), Path(tmp), io="uart",
                    plan=replace(plan, duration=3.0))
    rows = [["u_c", plan.u_c.amplitude, plan.u_c.hold, plan.u_c.bits],
            ["tau", plan.tau.amplitude, plan.tau.hold, plan.tau.bits]]
    text = table(["command", "PRBS amplitude (N, N m)", "hold (samples)", "register bits"], rows, 4)
    e = board["experiment"]
    return text + (
        f"\nSized at {fmt(found['share_of_bounds'])} of the bounds: over 60 s the simulated "
        f"robot's |theta| stays below {fmt(found['max_abs_theta_deg'])} degrees (bound "
        f"{plan.theta_bound_deg}) and the cart {fmt(found['cart_room_m'])} m inside its rails "
        f"(margin {plan.cart_margin_m}). On the flight image (3 s): {e['excited_samples']} of "
        f"{board['steps']} samples excited from sample {e['first_excited_sample']}, stopped: "
        f"{'no' if e['stopped_at_sample'] is None else e['stopped_at_sample']}; max |theta "
        f"difference| from the host's excited run {fmt(board['max_abs_diff_vs_sim'])} rad.\n")


def identify_tables(progress: Callable[[str], None], fmt, table) -> dict[str, str]:  # noqa: ANN001
    """The three SHOWCASE robots fitted from 60 s logs (truth, estimate, interval), and
    robot B retuned (sim/ident/retune.py's numbers before and after)."""
    from codegen.generate import generate_params
    from codegen.outputs import generated_folder
    from derive.params import load
    from sim.ident.experiment import design, run
    from sim.ident.identify import identify, write_identified
    from sim.ident.identify_study import SHOWCASE
    from sim.ident.log import log_of, write_columns
    from sim.ident.retune import numbers, uncertainty
    from sim.ident.sources import on_robot
    from sim.loop.simulate import Setup

    setup = _setup()
    plan = design(setup, DEFAULT_DESIGN, 60.0)
    rows, fits = [], {}
    for i, (name, truth) in enumerate(SHOWCASE.items()):
        progress(f"report: identify robot {name}")
        log = log_of(run(on_robot(setup, truth, seed=10 + i), plan))
        fit = identify(setup.params, log)
        fits[name] = (fit, log)
        rows += _fit_rows(name, truth, fit, fmt)
    header = ["robot", "key", "truth", "estimate", "95 % interval", "error", "inside"]
    tables = {"identify": table(header, rows, 4),
              "identify-servo": table(header, _servo_rows(progress, fmt), 4)}
    progress("report: retune robot B")
    fit, log = fits["B"]
    with tempfile.TemporaryDirectory(prefix="balance-report-retune-") as tmp:
        log_path = write_columns(Path(tmp) / "robot-B.csv", log)
        digest = hashlib.sha256(log_path.read_bytes()).hexdigest()
        robot_file = write_identified(fit, shipped_params()[0], Path(tmp) / "robot-B.toml",
                                      log_path, digest)
        robot = load(robot_file)
        generate_params([robot], Path(tmp) / "generated", (DEFAULT_DESIGN,))
        new = generated_folder(robot_file, DEFAULT_DESIGN, Path(tmp) / "generated")
        drawn = uncertainty(fit)
        sides = [numbers(Setup(params=robot, generated=g), new, drawn, 100)
                 for g in (setup.generated, new)]
    from balance.fit_commands import ROWS

    tables["retune"] = table(["robot B, identified", "before (scenario1.toml's controller)",
                              "after (regenerated for robot-B.toml)"],
                             [[label, *(fmt.format(s[key]) if key == "stand_rate_identified"
                                        else s[key] for s in sides)] for key, label, fmt in ROWS])
    return tables


def _fit_rows(name: str, truth: dict[str, float], fit, fmt) -> list[list[object]]:  # noqa: ANN001
    """The identify table's rows of one robot: each free key, then the delay."""
    rows = []
    for key in fit.free:
        lo, hi = fit.interval(key)
        rows.append([name, key, truth[key], fit.estimate[key], f"[{fmt(lo, 4)}, {fmt(hi, 4)}]",
                     f"{100 * (fit.estimate[key] - truth[key]) / truth[key]:+.3f} %",
                     bool(lo <= truth[key] <= hi)])
    rows.append([name, "delay_steps", truth["delay_steps"], fit.delay, "-",
                 "exact" if fit.delay == truth["delay_steps"] else "WRONG", "-"])
    return rows


def _servo_rows(progress: Callable[[str], None], fmt) -> list[list[object]]:  # noqa: ANN001
    """The wCK-1413 robot of SERVO_SHOWCASE fitted from a 60 s simulated log (its
    servo_position column replays the driver's command)."""
    from sim.ident.experiment import design, run
    from sim.ident.identify import identify
    from sim.ident.identify_study import SERVO_SEED, SERVO_SHOWCASE
    from sim.ident.log import log_of
    from sim.ident.sources import on_robot

    progress("report: identify the wCK-1413 robot")
    name, truth = "S", SERVO_SHOWCASE["S"]
    with tempfile.TemporaryDirectory(prefix="balance-report-servo-") as tmp:
        setup = records.wck_setup(tmp, theta0_deg=0.5)
        result = run(on_robot(setup, truth, seed=SERVO_SEED), design(setup, DEFAULT_DESIGN, 60.0))
        if result.fell[0]:
            return [[name, "-", "-", "-", "-", f"the plan is not safe: falls at {result.t_fall[0]} s",
                     "-"]]
        return _fit_rows(name, truth, identify(setup.params, log_of(result)), fmt)


def _calibration(trials: list[dict], key: str) -> tuple[int, float]:
    """How many of the trials' intervals missed the truth, and the mean square of the
    standardised error (estimate - truth) / sigma, sigma the white residuals' (std_noise):
    1 where the noise alone explains the errors."""
    import numpy as np

    from sim.ident.identify import Z95

    z, missed = [], 0
    for t in trials:
        p = t["parameters"][key]
        sigma = p.get("std_noise", (p["interval_95"][1] - p["interval_95"][0]) / (2 * Z95))
        z.append((p["estimate"] - p["truth"]) / sigma)
        missed += not p["inside"]
    return missed, float(np.mean(np.array(z) ** 2))


def coverage_table(fmt, table, rel: str = COVERAGE_RECORD) -> str:  # noqa: ANN001
    """A coverage record's table: the fit's own simulator's logs (COVERAGE_RECORD), or a
    source's of sim/ident/sources.py (COVERAGE_FREE_RECORD)."""
    record, note = records.stored(rel)
    if record is None:
        return note
    s, trials = record["summary"], record["trials"]
    rows, inside = [], 0
    for key in s["coverage_95"]:
        missed, z2 = _calibration(trials, key)
        inside += len(trials) - missed
        rows.append([key, f"{100 * s['coverage_95'][key]:.0f} %", missed, z2,
                     f"{100 * s['worst_error_relative'][key]:.3g} %"])
    pooled = inside / (len(trials) * len(rows))
    source = record.get("source", "simulator")
    return table(["key", "95 % intervals holding the truth", "missed", "mean square of "
                  "(estimate - truth) / sigma_noise", "worst |error|"], rows) + (
        f"\nLogs from {source}: {record.get('source_what', SIMULATOR_WHAT)}. "
        f"{s['trials']} robots drawn within +-30 % of scenario 1 in every fitted parameter "
        f"(delay 1 or 2 samples); the plan was safe on {record['robots_safe']} of the "
        f"{record['robots_drawn']} drawn (the others were redrawn). Pooled over the "
        f"{len(rows)} parameters, {100 * pooled:.1f} % of the intervals hold the truth "
        f"(goal 85-99 % each); the intervals carry the segments' sandwich and the model-error "
        f"term, and a mean square near 1 says the white residuals' sigma alone explains the "
        f"errors (above 1: it does not). Delay "
        f"exact in every trial: {fmt(s['delay_exact'])}; masses, y_m and b within "
        f"{fmt(100 * s['accurate_within'])} %: {fmt(s['accurate'])}. Longest identify: "
        f"{s['seconds_max']:.1f} s for a 60 s log (`{record['command']}`, "
        f"{record.get('workers', 1)} trial(s) at a time).\n" + note)


SIMULATOR_WHAT = "the fit's own simulator (the first coverage record's logs)"
ACCURATE = ("m", "M", "y_m", "b")  # within 5 % (issue 36)


def _short(warning: str) -> str:
    """A warning's first clause, for a table cell."""
    quantised = "quantisation" in warning
    for cut in (" (Ljung", " (95 %)", "; ", ": the log does not", ", within a count", " (cost"):
        warning = warning.split(cut)[0]
    return warning + (" (the encoder's counts)" if quantised else "")


def sources_tables(fmt, table) -> str:  # noqa: ANN001
    """docs/records/identify-sources.json: one row per log source, then its parameters."""
    record, note = records.stored(SOURCES_RECORD)
    if record is None:
        return note
    summary, detail = [], []
    for row in record["rows"]:
        if row.get("robot") is None:
            summary.append([row["source"], "-", "no robot the plan is safe on", *["-"] * 6])
            continue
        params = row["parameters"]
        judged = [k for k, p in params.items() if "inside" in p]
        delay = row["delay_steps"]
        summary.append([row["source"], row["robot"], f"{delay['truth']} / {delay['estimate']}"
                        + ("" if delay.get("judged", True) else " (no truth: a second-order drive)"),
                        *(f"{100 * params[k]['error_relative']:+.2f} %" for k in ACCURATE),
                        f"{sum(params[k]['inside'] for k in judged)} of {len(judged)}",
                        f"{row['seconds']:.1f}",
                        "; ".join(_short(w) for w in row["warnings"]) or "none"])
        for k, p in params.items():
            lo, hi = p["interval_95"]
            detail.append([row["source"], k, fmt(p["truth"], 4) if "truth" in p else "no truth",
                           fmt(p["estimate"], 4), f"[{fmt(lo, 4)}, {fmt(hi, 4)}]",
                           "-" if p.get("error_relative") is None else f"{100 * p['error_relative']:+.2f} %",
                           fmt(p["model_error"], 3), fmt(p["inside"]) if "inside" in p else "-"])
    what = "\n".join(f"* **{row['source']}**: {row['what']}." for row in record["rows"])
    return (table(["source", "robot", "delay (truth / fit)", *(f"{k} error" for k in ACCURATE),
                   "intervals holding the truth", "fit (s)", "warnings"], summary)
            + f"\n{what}\n\nEach log is {fmt(record['duration_s'])} s of the experiment plan, "
            f"fitted from scenario 1's values (`{record['command']}`). Per parameter:\n\n"
            + table(["source", "key", "truth", "estimate", "95 % interval", "error",
                     "model-error term", "inside"], detail) + note)


def scaling_table(fmt, table) -> str:  # noqa: ANN001
    record, note = records.stored(SCALING_RECORD)
    if record is None:
        return note
    rows = [[r["how"], r["runs"], r["seconds"], r["speed_up"], r["identical_to_serial"]]
            for r in record["rows"]]
    p = record["projection"]
    return table(["how", "runs", "wall time (s)", "speed-up", "identical to serial"], rows) + (
        f"\nOne chunk of {record['chunk']} runs of {record['duration_s']} s takes "
        f"{fmt(record['seconds_per_chunk'])} s on one core here: 10^7 runs on a {p['cores']}-core "
        f"cluster is {p['chunks']} chunks, {fmt(p['hours'])} h ({fmt(60 * p['hours'])} min) at that speed "
        f"(`{record['command']}`).\n" + note)
