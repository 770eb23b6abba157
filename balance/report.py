"""`balance report`: run what README.md and docs/ quote, and write it.

Writes docs/results.md (every table), docs/figures/ (the figures it refers to) and the
tables of README.md and docs/guide.md between `<!-- report:NAME -->` and `<!-- /report:NAME
-->` markers (MARKED). Every
run is seeded, so the output is the same each time; `--check` renders into a temporary
folder and fails with a diff where the committed text differs at its printed precision.

The long study (the 3600 s noise study) is not run by default: it is stored in
docs/records/ with the hash of the code that produced it, `--check` flags a stale record,
and `--long` refreshes it.
"""

from __future__ import annotations

import json
import re
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from balance import report_identify
from balance.records import NOISE_DURATIONS_S, NOISE_RECORD, noise_probe
from codegen.generate import generate_params, tree_diff
from codegen.outputs import record_of
from codegen.paths import GENERATED_DIR, REPO, shipped_params
from derive.designs import DEFAULT_DESIGN, DESIGNS
from derive.errors import UserError

DOCS = Path("docs")  # relative to the repository unless given absolute (--out)
README = "README.md"
GUIDE = "docs/guide.md"  # the long form; its tables between markers, as README's would be
MARKED = (README, GUIDE)
MARKER = re.compile(r"(<!-- report:(?P<name>[\w-]+) -->\n)(.*?)(<!-- /report:(?P=name) -->)", re.S)
ROBUSTNESS_RUNS = {"ankle-assist": 100, "ankle-assist, cop_margin = 1.0": 100, "paper": 20}


def _fmt(x: object, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int | np.integer):
        return str(int(x))
    if isinstance(x, float | np.floating):
        if not np.isfinite(x):
            return str(x)
        if 10**digits <= abs(x) < 1e7:
            return f"{x:.0f}"
        return f"{x:.{digits}g}"
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_fmt(v, digits) for v in x) + "]"
    return str(x)


def _table(header: list[str], rows: list[list[object]], digits: int = 3) -> str:
    out = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    out += ["| " + " | ".join(_fmt(c, digits) for c in row) + " |" for row in rows]
    return "\n".join(out) + "\n"


def _folder(design: str, stem: str) -> Path:
    return GENERATED_DIR / design / stem


def hardware_table() -> str:
    from derive.params import SCHEMA
    from sim.loop.hardware import KEYS, REASONS, UNITS

    return _table(["key", "default", "unit", "why"],
                  [[k, SCHEMA["hardware"][k], UNITS[k], REASONS[k]] for k in KEYS])


def audit_table() -> str:
    from derive.audit import audit_json

    report = audit_json()
    rows = []
    for e in report["equations"]:
        terms = ", ".join(f"`{d['term']}`" for d in e["differences"]) or "-"
        rows.append([f"Eq. {e['equation']}", e["title"], e["agrees"], len(e["differences"]), terms])
    mirrored = ", ".join(report["summary"]["differ_with_mirrored_y_convention"])
    return (_table(["equation", "what", "agrees", "differences", "terms that differ"], rows)
            + f"\nWith y and y_m measured the other way, these still differ: Eq. {mirrored}.\n")


def design_table() -> str:
    from codegen.programs import design_json
    from derive.params import load

    rows = []
    for path in shipped_params():
        for name in DESIGNS:
            d = design_json(load(path), name)
            s, gains = d["sensitivity"], d["loop"]["gains"]
            rows.append([path.stem, name, *(gains.get(k) for k in ("K", "K_d", "Ke_d")),
                         s["peak"], s["lower_bound"], s["rhp_zero"], s["rhp_pole"],
                         d["linear"]["y_eq"]])
    return _table(["scenario", "design", "K (continuous)", "K_d (discrete)", "K_e,d",
                   "sensitivity peak", "RHP-zero bound", "RHP zero (rad/s)", "unstable pole (rad/s)",
                   "y_eq (m)"], rows, 4)


def _closed_loop_cases() -> list[tuple[str, str, str, bool]]:
    """(design, plant, loop, ideal hardware): the cascade on ideal hardware as the paper ran
    it, the coupled loop on the default hardware, and the ankle design on ideal hardware too
    (what its effort would be without the hardware's noise, delay and lags)."""
    from sim.loop.simulate import CASCADE_DESIGNS, DERIVED_PLANTS, LOOPS

    cases = [(d, plant, loop, loop == "cascade") for d in DESIGNS for plant in DERIVED_PLANTS
             for loop in LOOPS if loop == "coupled" or d in CASCADE_DESIGNS]
    return [*cases, ("ankle-assist", "derived", "coupled", True)]


CLOSED_LOOP_HEADER = ["scenario", "design", "plant", "loop", "hardware", "10 s from 2 degrees",
                      "linearised loop: slowest mode, gains held (1/s)", "settling (s)",
                      "steady theta (rad)", "max abs tau (N m)", "cart range (m)"]


def closed_loop_runs(progress: Callable[[str], None], paths: list[Path] | None = None
                     ) -> list[tuple[list[object], dict]]:
    """(scenario, design, plant, loop, hardware) and the run's summary, for every case."""
    from derive.params import load
    from sim.loop.hardware import Hardware
    from sim.loop.simulate import Setup, simulate, summary
    from sim.study.linear import analyse

    runs = []
    for path in shipped_params() if paths is None else paths:
        progress(f"report: closed loop, {path.stem}")
        for design, plant, loop, ideal in _closed_loop_cases():
            hw = Hardware.ideal() if ideal else None
            folder = _folder(design, path.stem)
            s = summary(simulate(Setup(params=load(path), generated=folder,
                                       plant=plant, loop=loop, hardware=hw)))
            if loop == "coupled" and plant == "derived":
                s["linear"] = analyse(load(path), folder, hw)
            runs.append(([path.stem, design, plant, loop, "ideal" if hw else "default"], s))
    return runs


def closed_loop_rows(runs: list[tuple[list[object], dict]]) -> list[list[object]]:
    rows = []
    for case, s in runs:
        lin = s.get("linear")
        if s["fell"]:
            outcome = f"falls at {s['t_fall']:.2f} s ({s['fall_reason']})"
        else:  # standing needs the linearised loop stable too (sim/study/linear.py)
            outcome = "stands" if lin is None or lin["stable"] else "up for 10 s, linear loop unstable"
        mode = "-" if lin is None else f"{_fmt(lin['slowest_mode_gains_held_per_s'])}" + (
            "" if lin["stable"] else " (unstable)")
        rows.append([*case, outcome, mode, s["settling_time"], s["theta_steady"], s["max_abs_tau"],
                     s["y_range"]])
    return rows


EFFORT_HEADER = ["scenario", "design", "plant", "loop", "hardware",
                 "tau rms (N m)", "tau peak (N m)", "tau sign changes/s", "tau rate rms (N m/s)",
                 "u_c rms (N)", "u_c peak (N)", "u_c sign changes/s", "u_c rate rms (N/s)"]


def effort_rows(runs: list[tuple[list[object], dict]]) -> list[list[object]]:
    """The standing runs' actuator effort over the second half of the run (sim/loop/simulate.py)."""
    rows = []
    for case, s in runs:
        e = s["effort"]
        if e is None:
            continue
        rows.append([*case, *(e[a][k] for a in ("tau", "u_c")
                              for k in ("rms", "peak", "sign_changes_per_s", "rate_rms"))])
    return rows


def code_table(progress: Callable[[str], None]) -> str:
    from sim.board.pil import pil
    from sim.loop.sil import compare

    rows = []
    for design in DESIGNS:
        progress(f"report: generated code, {design}")
        folder = _folder(design, "scenario1")
        rec = record_of(folder)
        with tempfile.TemporaryDirectory(prefix="balance-report-pil-") as tmp:
            target = pil(folder, rec.y_eq, Path(tmp))
        sil = compare(folder, rec.y_eq)
        rows.append([design, rec.operations_per_step, target["instructions_per_step"],
                     target["controller_flash_bytes"], target["state_bytes"],
                     f"{target['text']} / {target['bss']}", target["bit_exact_vs_host"],
                     target["max_abs_diff_vs_python"], max(sil["max_rel_diff"].values()),
                     max(sil["max_ulp_vs_double"].values())])
    return _table(["design", "ops/step (native, after CSE)", "M4F instructions/step (QEMU)",
                   "controller flash (B)",
                   "state (B)", "flight image text / bss (B)", "PIL bit-exact with host",
                   "PIL vs Python, max abs", "SIL C vs Python, max rel", "float vs double, max ULP"],
                  rows)


def target_table(progress: Callable[[str], None]) -> str:
    """PIL of ankle-assist (scenario 1) on every target; the period share assumes one
    instruction per cycle, a lower bound (soft-float calls and flash wait states add cycles)."""
    from codegen.firmware import TARGETS
    from sim.board.pil import pil

    folder = _folder("ankle-assist", "scenario1")
    y_eq = record_of(folder).y_eq
    rows = []
    for name, t in TARGETS.items():
        progress(f"report: PIL on {name}")
        with tempfile.TemporaryDirectory(prefix="balance-report-pil-") as tmp:
            r = pil(folder, y_eq, Path(tmp), target_name=name)
        share = r["instructions_per_step"] / (t.usual_clock_hz * 0.01)
        rows.append([name, t.machine, r["instructions_per_step"], r["controller_flash_bytes"],
                     r["text"], r["data"] + r["bss"], f"{t.usual_clock_hz / 1e6:g} MHz",
                     f"{100 * share:.2g} %", r["bit_exact_vs_host"]])
    return _table(["target", "QEMU machine", "instructions/step", "controller flash (B)",
                   "flight image flash (B)", "static RAM (B)", "usual clock",
                   "share of a 100 Hz period", "PIL bit-exact with host"], rows)


def hil_table(progress: Callable[[str], None]) -> str:
    """`balance hil` for paper and ankle-assist on every scenario, default target."""
    from derive.params import load
    from sim.board.hil import hil
    from sim.loop.simulate import Setup

    rows = []
    for path in shipped_params():
        for design in ("paper", "ankle-assist"):
            progress(f"report: HIL, {path.stem}, {design}")
            setup = Setup(params=load(path), generated=_folder(design, path.stem))
            with tempfile.TemporaryDirectory(prefix="balance-report-hil-") as tmp:
                r = hil(setup, Path(tmp))
                u = hil(setup, Path(tmp) / "uart", io="uart")
            same = "yes" if (u["fell"], u["t_fall"]) == (r["fell"], r["t_fall"]) else "NO"
            rows.append([path.stem, design, "falls" if r["fell"] else "stands", r["t_fall"],
                         r["sim_t_fall"], r["theta_final"], r["settling_time"], r["steps"],
                         r["max_abs_diff_vs_sim"], r["instructions_per_step"], same,
                         u["max_abs_diff_vs_sim"], sum(u["link_counters"].values())])
    return _table(["scenario", "design", "10 s from 2 degrees", "t_fall (s)",
                   "t_fall in balance simulate (s)", "theta at the end (rad)", "settling (s)",
                   "steps", "max abs theta diff vs simulate (rad)", "M4F instructions/step",
                   "same outcome over the UART", "max abs theta diff over the UART (rad)",
                   "link and servo faults counted over the UART"], rows)


def link_table() -> str:
    """The link's frames (derive/contract.py LINK_FRAMES) as balance_link.h lays them out."""
    from codegen.generate import link_context

    ctx = link_context()
    rows = [[f["name"], f"0x{f['code']:02x}", f"{f['sender']} -> {f['receiver']}", f["size"],
             f["size"] + ctx["overhead"], f["size"] + ctx["overhead"] + 2,
             ", ".join(f"{x['name']} {x['kind']}{x['array']}" for x in f["fields"])]
            for f in ctx["frames"]]
    return _table(["frame", "kind", "direction", "payload bytes", "frame bytes (kind, seq, CRC)",
                   "on the wire, at most (COBS, 0x00)", "payload fields, in order"], rows)


def uart_table(progress: Callable[[str], None]) -> str:
    """`balance hil --io uart` with one wire fault or live parameter write each, ankle-assist,
    scenario 1, 3 s: what the board counted and did."""
    from derive.params import load
    from sim.board.hil import WIRE_FAULTS, Fault, hil
    from sim.board.hil_uart import ParamWrite
    from sim.loop.simulate import Setup

    setup = Setup(params=load(shipped_params()[0]), generated=_folder("ankle-assist", "scenario1"),
                  duration=3.0)
    cases = [(f"{kind}@1", {"faults": (Fault(kind, 1.0),)}) for kind in WIRE_FAULTS]
    cases += [("--set k1_a=75@1", {"param_writes": (ParamWrite(1.0, "k1_a", 75.0),)}),
              ("--set k2_a=100@1 (outside its bounds)", {"param_writes": (ParamWrite(1.0, "k2_a", 100.0),)}),
              ("--set k2_a=14@1 with a wrong table CRC",
               {"param_writes": (ParamWrite(1.0, "k2_a", 14.0, bad_crc=True),)})]
    rows = []
    for label, extra in cases:
        progress(f"report: HIL over the UART, {label}")
        with tempfile.TemporaryDirectory(prefix="balance-report-uart-") as tmp:
            r = hil(setup, Path(tmp), io="uart", **extra)
        counted = ", ".join(f"{k} {v}" for k, v in r["link_counters"].items()
                            if v and k != "overruns") or "-"
        what = ", ".join(r["faults"][0]["status_bits"]) if r["faults"] else "-"
        what = what or "-"
        write = r["param_writes"][0] if r["param_writes"] else None
        board = (f"{write['result']}" + (f", swapped in at sample {write['swap_sample']}"
                                         if write["swap_sample"] is not None else "")) if write else what
        rows.append([label, counted, r["link_counters"]["overruns"], board,
                     "falls" if r["fell"] else "stands", r["compared_samples"],
                     r["max_abs_diff_vs_sim"]])
    return _table(["at 1 s", "the board counted", "overruns", "status bits from then on, or the "
                   "write's fate", "3 s run", "samples compared with the host C",
                   "max abs theta diff (rad)"], rows)


def board_table(progress: Callable[[str], None]) -> str:
    """The flight image with the STM32F405 board file, beside the generic starting point, and
    what it says about itself under QEMU (balance hil --io uart's handshake)."""
    from codegen.firmware import BOARD_GENERIC, BOARD_START, build
    from derive.params import load
    from sim.board.hil import hil
    from sim.loop.simulate import Setup

    rows = []
    for design in ("ankle-assist", "paper"):
        for label, board in (("STM32F405 board support", BOARD_START), ("generic start", BOARD_GENERIC)):
            progress(f"report: the flight image, {design}, {label}")
            with tempfile.TemporaryDirectory(prefix="balance-report-board-") as tmp:
                image = build(_folder(design, "scenario1"), Path(tmp), "flight", "cortex-m4f", board)
            rows.append([design, label, image.text + image.data, image.data + image.bss,
                         image.text, image.data, image.bss])
    setup = Setup(params=load(shipped_params()[0]), generated=_folder("ankle-assist", "scenario1"),
                  duration=0.1)
    with tempfile.TemporaryDirectory(prefix="balance-report-board-") as tmp:
        hello = hil(setup, Path(tmp), io="uart")["hello"]
    # SERVO_SILENT depends on how long the board ran before the host's HIL request: left out
    shown = [name for name in hello["board_status"] if name != "SERVO_SILENT"]
    return _table(["design", "board file", "flash (bytes)", "RAM (bytes)", "text", "data", "bss"],
                  rows) + (f"\nUnder QEMU's netduinoplus2 the board's hello reports core clock "
                           f"{hello['core_clock_hz']} Hz and board status "
                           f"{', '.join(shown)}: QEMU 7.2 leaves RCC unimplemented "
                           "(it reads 0), so HSERDY and PLLRDY never rise; the bounded waits give "
                           "up and the board runs on the HSI, and says so.\n")


def params_table() -> str:
    rows = []
    for design in ("ankle-assist", "corrected"):
        for t in record_of(_folder(design, "scenario1")).tunables:
            rows.append([design, t["index"], t["name"], t["unit"], t["default"], t["lo"], t["hi"],
                         t["what"]])
    return _table(["design", "index", "name", "unit", "default", "lo", "hi", "what"], rows, 4)


def misra_table(progress: Callable[[str], None]) -> str:
    """The deviation record: each rule cppcheck's misra addon still reports, summed over the
    shipped parameter files' generated C folders (tests/codegen/test_misra.py checks every one;
    a user's own generated/<design>/<robot>/ is not the report's)."""
    from codegen import misra
    from codegen.paths import shipped_folders

    found: dict[str, int] = {}
    folders = [folder / "c" for folder in shipped_folders()]
    for c_dir in folders:
        progress(f"report: MISRA, {c_dir.parent.parent.name}/{c_dir.parent.name}")
        for rule, n in misra.violations(c_dir).items():
            found[rule] = found.get(rule, 0) + n
    rows = [[f"Rule {rule}", misra.category(rule), n, misra.DEVIATIONS.get(rule, "NO DEVIATION RECORD")]
            for rule, n in sorted(found.items(), key=lambda kv: [int(x) for x in kv[0].split(".")])]
    rows.append(["mandatory and required rules", "-", sum(n for r, n in found.items()
                                                           if misra.category(r) != "advisory"),
                 f"over {len(folders)} folders of balance.c and balance.h"])
    return _table(["rule", "category", "reports", "reason"], rows)


def firmware_misra_table(progress: Callable[[str], None]) -> str:
    """The firmware sources per image (ankle-assist's balance.h beside them)."""
    from codegen import misra

    progress("report: MISRA, the firmware images")
    found = misra.firmware_violations(_folder("ankle-assist", "scenario1") / "c")
    rules = sorted(set().union(*found.values()), key=lambda r: [int(x) for x in r.split(".")])
    rows = [[f"Rule {rule}", misra.category(rule), *(found[image].get(rule, 0) for image in found),
             misra.FIRMWARE_DEVIATIONS.get(rule, "NO DEVIATION RECORD")] for rule in rules]
    rows.append(["mandatory and required rules", "-",
                 *(sum(misra.required(found[image]).values()) for image in found), "-"])
    return _table(["rule", "category", *(f"{image} image" for image in found), "reason"], rows)


def safety_table() -> str:
    from derive import safety
    from derive.params import load

    p = load(shipped_params()[0])
    return _table(["constant (balance.h BALANCE_...)", "scenario 1"],
                  [[key.upper(), value] for key, value in safety.safety_constants(p).items()], 4)


REPORT_DIR = Path("build") / "report"  # scratch files the report's commands read (gitignored)


def _report_board() -> Path:
    """A board file with every FILL IN marked done (it drives nothing): the gate's step 2."""
    from codegen.firmware import BOARD_START, FILL_IN

    path = REPO / REPORT_DIR / "hal_board.c"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(BOARD_START.read_text().replace(FILL_IN, "marked done for the report"))
    return path


def _run_cli(*argv: str) -> tuple[int, str, str]:
    """`balance ARGV` as a user runs it, from the repository."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "balance", *argv], capture_output=True,
                          text=True, cwd=REPO)
    return done.returncode, done.stdout, done.stderr


def gate_text(progress: Callable[[str], None]) -> str:
    """`balance flash --dry-run` for ankle-assist and paper, scenario 1."""
    board = str(_report_board().relative_to(REPO))
    parts = []
    for design in ("ankle-assist", "paper"):
        progress(f"report: the pre-flash gate, {design}")
        argv = ("flash", "--params", "params/scenario1.toml", "--design", design, "--board", board,
                "--dry-run")
        code, out, err = _run_cli(*argv)
        parts.append(f"$ balance {' '.join(argv)}\n{out}{err}(exit {code})\n")
    return "```\n" + "\n".join(parts) + "```\n"


def fault_table(progress: Callable[[str], None]) -> str:
    """`balance hil --fault KIND@2 --duration 4`, ankle-assist, scenario 1, one run per fault."""
    from derive.params import load
    from sim.board.hil import FAULTS, WIRE_FAULTS, Fault, hil
    from sim.loop.simulate import Setup

    rows = []
    for kind in (k for k in FAULTS if k not in WIRE_FAULTS):  # the wire's: uart_table
        progress(f"report: HIL fault {kind}")
        setup = Setup(params=load(shipped_params()[0]), generated=_folder("ankle-assist", "scenario1"),
                      duration=4.0)
        with tempfile.TemporaryDirectory(prefix="balance-report-fault-") as tmp:
            r = hil(setup, Path(tmp), faults=(Fault(kind, 2.0),))
        f = r["faults"][0]
        outcome = ("recovered, stands" if f["recovered"] else
                   f"cut off at {_fmt(f['t_cut_off'])} s" if f["cut_off"] else "?")
        if r["fell"]:
            outcome += f"; the robot falls at {_fmt(r['t_fall'])} s ({r['fall_reason']})"
        rows.append([kind, f["what"], ", ".join(f["status_bits"]) or "-", f["samples_to_safe"],
                     outcome, r["nan_commands"], r["nonzero_commands_after_cut_off"]])
    return _table(["fault at 2 s", "what", "status bits from then on",
                   "samples to zero commands", "outcome", "NaN commands",
                   "non-zero commands after the cut-off"], rows)


def refusals_table(progress: Callable[[str], None]) -> str:
    """What the toolchain refuses, and the one line it prints (each command run here)."""
    progress("report: refusals")
    scratch = REPO / REPORT_DIR
    scratch.mkdir(parents=True, exist_ok=True)
    text = (REPO / "params" / "scenario1.toml").read_text()
    (scratch / "mybot.toml").write_text(text)
    (scratch / "scenario1.toml").write_text(text.replace("m = 4.1 ", "m = 3.0 "))
    (scratch / "nearly.toml").write_text(text.replace("h = 0.0 ", "h = 0.01496 "))
    stub = scratch / "stub_board.c"
    from codegen.firmware import BOARD_START

    stub.write_bytes(BOARD_START.read_bytes())
    r = str(REPORT_DIR)
    cases = [
        ("a controller never generated", ("simulate", "--params", f"{r}/mybot.toml")),
        ("a file named like a shipped one", ("firmware", "--params", f"{r}/scenario1.toml")),
        ("a near-singular design", ("design", "--params", f"{r}/nearly.toml", "--design", "corrected")),
        ("the unedited board file", ("flash", "--params", "params/scenario1.toml", "--board",
                                     f"{r}/stub_board.c", "--dry-run")),
        ("a board file that does not exist", ("flash", "--params", "params/scenario1.toml",
                                              "--board", f"{r}/typo.c", "--dry-run")),
        ("an unwritable output folder", ("simulate", "--params", "params/scenario1.toml",
                                         "--plot", "/proc/nope")),
        ("a bad fault", ("hil", "--params", "params/scenario1.toml", "--fault", "smoke@1")),
    ]
    rows = []
    for what, argv in cases:
        code, _, err = _run_cli(*argv)
        rows.append([what, f"`balance {' '.join(argv)}`", code, err.strip().splitlines()[-1]])
    return _table(["refused", "command", "exit", "the line it prints"], rows)


def margins_table(progress: Callable[[str], None]) -> tuple[str, str, str]:
    """The simulated margins, and the linear analysis beside them (`balance margins`)."""
    from derive.params import load
    from sim.loop.hardware import KEYS
    from sim.loop.simulate import Setup
    from sim.study.margins import margins

    results, analyses = {}, {}
    for design in DESIGNS:
        progress(f"report: margins, {design}")
        setup = Setup(params=load(shipped_params()[0]), generated=_folder(design, "scenario1"))
        results[design] = margins(setup)
        analyses[design] = results[design]["linear"]
    first = next(iter(results.values()))
    rows = []
    for key in KEYS:
        row: list[object] = [key, first["defaults"][key], first["worse_when"][key]]
        for r in results.values():
            value = r["margins"][key]
            row.append("falls at the defaults" if value is None else
                       f"{_fmt(value)}{' (search bound)' if key in r['at_search_bound'] else ''}")
        rows.append(row)
    rows.append(["delay_steps, cart_coulomb = 0 (30 s runs)", 1, "larger",
                 *(r["friction"]["delay_steps_at_zero_friction"] if "friction" in r
                   else "falls at the defaults" for r in results.values())])
    return (_table(["key", "default", "worse when", *DESIGNS], rows), _linear_table(analyses),
            wck_table(progress, results))


WCK_PRESET = Path("params") / "hardware" / "wck-1413.toml"


def wck_table(progress: Callable[[str], None], default_margins: dict[str, dict]) -> str:
    """Each design with the default [hardware] (a torque-commanded ankle) beside the same file
    with the wCK-1413 preset (a position servo), and for the design that uses the ankle the
    preset with the stall torque raised to the sole's bound: outcome, torque bound,
    recoverable tilt and the simulated margins."""
    from derive.params import load
    from sim.loop.simulate import Setup, simulate, summary
    from sim.study.margins import margins
    from sim.study.sweep import recoverable_tilt

    p_default = load(shipped_params()[0])
    sole = p_default.cop_margin * (p_default.M + p_default.m) * p_default.g * p_default.half_width
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        variants = {}
        raised = f"servo_stall_torque = {sole}\n"
        for name, extra in (("wCK-1413 position servo", ""),
                            (f"wCK-1413 with a {sole:.3g} N m stall torque", raised)):
            path = Path(tmp) / f"scenario1-wck{len(variants)}.toml"
            path.write_text(shipped_params()[0].read_text()
                            + f'\n[hardware]\npreset = "{(REPO / WCK_PRESET).as_posix()}"\n{extra}')
            p = load(path)
            variants[name] = (p, generate_params([p], Path(tmp) / path.stem, tuple(DESIGNS)))
        for i, design in enumerate(DESIGNS):
            cases = [("torque (default)", p_default, _folder(design, "scenario1"), default_margins[design])]
            cases += [(name, p, folders[i], None) for name, (p, folders) in variants.items()
                      if "stall" not in name or record_of(folders[i]).bounds["tau"] > 0]
            for label, p, where, m in cases:
                progress(f"report: wCK, {design}, {label}")
                setup = Setup(params=p, generated=where)
                m = m if m is not None else margins(setup)
                s = summary(simulate(setup), 0, setup.theta0_deg)
                tau_max = record_of(where).bounds["tau"]
                margin = m["margins"]
                rows.append([design, label, tau_max or "-",
                             f"falls at {s['t_fall']} s ({s['fall_reason']})" if s["fell"] else "stands",
                             recoverable_tilt(setup)["recoverable_tilt_deg"],
                             *(("falls at the defaults" if margin[k] is None else margin[k])
                               for k in ("delay_steps", "ankle_lag", "theta_noise")),
                             m["friction"]["delay_steps_at_zero_friction"] if "friction" in m else "-"])
    return _table(["design", "ankle", "torque bound (N m)", "10 s from 2 degrees", "recoverable tilt (deg)",
                   "delay_steps margin", "ankle_lag margin (s)", "theta_noise margin (rad)",
                   "delay_steps, cart_coulomb = 0"], rows)


def _linear_table(analyses: dict[str, dict]) -> str:
    """One row per design and hardware: the modes, each loop's margins, the MIMO disk margin."""
    def loop(r: dict, name: str) -> str:
        m = r["loops"].get(name)
        if m is None:
            return "-"
        pm, dm = m["phase_margin_deg"], m["delay_margin_samples"]
        shown = [_fmt(x) if x is not None else "-" for x in (pm, dm)]
        return f"PM {shown[0]} deg, delay {shown[1]}, peak S {_fmt(m['peak_S'])}"

    rows = []
    for design, both in analyses.items():
        for label, r in (("ideal", both["as_designed"]), ("[hardware]", both["at_hardware"])):
            d = r["mimo_disk_margin"]
            rows.append([design, label, "stable" if r["stable"] else "unstable",
                         _fmt(r["slowest_mode_gains_held_per_s"]), _fmt(r["slowest_mode_per_s"]),
                         loop(r, "u_c"), loop(r, "tau"), loop(r, "theta"),
                         f"+-{_fmt(d['disk_gain_db'])} dB / +-{_fmt(d['disk_phase_deg'])} deg",
                         r["delay_steps_stable_up_to"] if r["delay_steps_stable_up_to"] is not None else "-"])
    return _table(["design", "hardware", "linear loop", "slowest mode, gains held (1/s)",
                   "slowest mode (1/s)", "u_c loop", "tau loop", "theta loop", "MIMO disk margin",
                   "stable up to delay_steps"], rows)


TRADEOFF_POLES = (-5.0, -6.0, -8.0)             # 1/s, the ankle loop's double pole
TRADEOFF_OBSERVER = (-10.0, -15.0, -20.0, -30.0, -40.0)  # 1/s, its observer pole
TRADEOFF_SIMULATED_POLE = -6.0                  # the row also simulated (the shipped pole)
TRADEOFF_MASS_RUNS = 100                        # as the robustness table's "mass +-20%" row


def tradeoff_table(progress: Callable[[str], None]) -> str:
    """The ankle loop's trade-off on scenario 1 at its [hardware]: IMU-noise torque, MIMO
    disk margin and delay limit (linear, sim/study/linear.py) for each pole pair and observer pole,
    each controller generated for real; the shipped pole's row also simulated."""
    from codegen.generate import generate_params
    from derive.designs import DEFAULT_DESIGN
    from derive.params import load
    from sim.loop.hardware import Hardware
    from sim.loop.simulate import Setup, simulate, summary
    from sim.study.linear import analyse, noise_rms
    from sim.study.sweep import recoverable_tilt, trouble

    base = load(shipped_params()[0])
    rows = []
    with tempfile.TemporaryDirectory(prefix="balance-tradeoff-") as tmp:
        for pole in TRADEOFF_POLES:
            progress(f"report: the ankle trade-off, poles {pole:g}")
            for s_a in TRADEOFF_OBSERVER:
                p = base.replace(ankle_poles=(pole, pole), ankle_observer_pole=s_a)
                folder = generate_params([p], Path(tmp) / f"{pole}{s_a}", (DEFAULT_DESIGN,))[0]
                r = analyse(p, folder, Hardware.of(p).with_values(cart_coulomb=0.0))
                d = r["mimo_disk_margin"]
                shipped = (pole, pole) == tuple(base.ankle_poles) and s_a == base.ankle_observer_pole
                row = [pole, s_a, "yes" if shipped else "",
                       noise_rms(p, folder)["tau"],
                       f"+-{_fmt(d['disk_gain_db'])} dB / +-{_fmt(d['disk_phase_deg'])} deg",
                       r["delay_steps_stable_up_to"]]
                if pole == TRADEOFF_SIMULATED_POLE:
                    setup = Setup(params=p, generated=folder)
                    s = summary(simulate(setup))
                    e = s["effort"]
                    mass = simulate(trouble(setup, "mass +-20%", TRADEOFF_MASS_RUNS))
                    row += [e["tau"]["rms"] if e else "falls",
                            e["tau"]["sign_changes_per_s"] if e else "-", s["settling_time"],
                            recoverable_tilt(setup)["recoverable_tilt_deg"],
                            f"{np.mean(~mass.fell):.0%}"]
                else:
                    row += ["", "", "", "", ""]
                rows.append(row)
    return _table(["ankle poles (1/s)", "observer pole (1/s)", "shipped",
                   "tau from IMU noise, rms (N m, linear)", "MIMO disk margin",
                   "stable up to delay_steps (friction 0)", "tau rms, simulated (N m)",
                   "tau sign changes/s, simulated", "settling from 2 degrees (s)",
                   "recoverable tilt (deg)", f"mass +-20 % stands ({TRADEOFF_MASS_RUNS} runs)"], rows)


def push_table(progress: Callable[[str], None]) -> str:
    """sim/study/sweep.py push_recovery per design, scenario 1 at its [hardware]."""
    from derive.params import load
    from sim.loop.simulate import Setup
    from sim.study.sweep import push_recovery

    rows = []
    for design in DESIGNS:
        progress(f"report: push recovery, {design}")
        r = push_recovery(Setup(params=load(shipped_params()[0]), generated=_folder(design, "scenario1")))
        rows.append([design, *(("falls unpushed" if r[k] is None else r[k])
                               for k in ("toward_cart_Ns", "away_from_cart_Ns"))])
    return _table(["design", "toward the cart's side (N s)", "away from it (N s)"], rows)


MUJOCO_FEET = (("derived", "free", "derived plant, tipping-onset rule"),
               ("mujoco", "pinned", "MuJoCo, foot pinned, tipping-onset rule"),
               ("mujoco", "free", "MuJoCo, foot free on the floor, foot-roll rule"))


def mujoco_table(progress: Callable[[str], None]) -> str:
    """The derived plant against MuJoCo (sim/loop/mujoco_plant.py), scenario 1 at its [hardware]:
    the open-loop agreement, each design's outcome, and the body mass that stands."""
    from derive.params import load
    from sim.loop.mujoco_plant import open_loop
    from sim.loop.plant import ROBOT_KEYS
    from sim.loop.simulate import Setup, simulate, summary
    from sim.study.sweep import standing_range

    p = load(shipped_params()[0])
    robot = {k: np.array([float(getattr(p, k))]) for k in ROBOT_KEYS}
    y_eq = p.m * p.y_m / p.M
    agreement = open_loop(robot, p.half_width, np.array([np.deg2rad(2.0), -0.02, y_eq + 0.01, 0.05]))
    rows = []
    for design in DESIGNS:
        for plant, foot, name in MUJOCO_FEET:
            progress(f"report: mujoco, {design}, {name}")
            setup = Setup(params=p, generated=_folder(design, "scenario1"), plant=plant, foot=foot)
            s = summary(simulate(setup), 0, setup.theta0_deg)
            outcome = f"falls at {s['t_fall']} s ({s['fall_reason']})" if s["fell"] else "stands"
            rows.append([design, name, outcome, s["theta_final"]])
    ranges = []
    for plant, foot, name in MUJOCO_FEET:
        progress(f"report: mujoco, standing mass range, {name}")
        r = standing_range(Setup(params=p, generated=_folder(DEFAULT_DESIGN, "scenario1"),
                                 plant=plant, foot=foot))
        ranges.append([name, *r["stands"], max(r["resolution"])])
    return "\n".join([
        f"Open loop, foot pinned, {agreement['duration_s']:g} s from 2 degrees with u_c = 1.5 N and "
        f"tau = 0.2 N m held (the robot falls {np.rad2deg(agreement['theta_travel_rad']):.3g} degrees): "
        f"max |theta_derived - theta_MuJoCo| = {agreement['max_theta_difference_rad']:.2g} rad "
        "(tests/sim/loop/test_mujoco_plant.py holds it under 1e-6).\n",
        _table(["design", "plant", "10 s from 2 degrees", "theta at the end (rad)"], rows),
        f"The body mass m (designed {p.m} kg) inside which {DEFAULT_DESIGN} stands, every run "
        "with the same noise (sim/study/sweep.py standing_range, bisection):\n",
        _table(["plant and fall rule", "lightest that stands (kg)", "heaviest that stands (kg)",
                "bisection resolution (kg)"], ranges)])


def _robustness_setups(tmp: Path) -> dict[str, tuple[Path, str]]:
    cop = tmp / "scenario1-cop1.toml"
    text = shipped_params()[0].read_text()
    cop.write_text(re.sub(r"cop_margin = 0\.8", "cop_margin = 1.0", text))
    return {"ankle-assist": (shipped_params()[0], "ankle-assist"),
            "ankle-assist, cop_margin = 1.0": (cop, "ankle-assist"),
            "paper": (shipped_params()[0], "paper")}


def robustness_table(progress: Callable[[str], None]) -> str:
    from derive.params import load
    from sim.loop.simulate import Setup
    from sim.study.sweep import KINDS, robustness

    columns = {}
    with tempfile.TemporaryDirectory(prefix="balance-report-gen-") as tmp:
        for label, (path, design) in _robustness_setups(Path(tmp)).items():
            progress(f"report: robustness, {label}")
            p = load(path)
            folder = generate_params([p], Path(tmp) / label.replace(" ", ""), (design,))[0]
            columns[label] = robustness(Setup(params=p, generated=folder),
                                        ROBUSTNESS_RUNS[label], seed=0)["kinds"]
    rows = []
    for kind in KINDS:
        row: list[object] = [kind]
        for kinds in columns.values():
            r = kinds[kind]
            falls = ", ".join(f"{n} {why}" for why, n in r["fall_reasons"].items() if n)
            row.append(f"{100 * r['success_rate']:.0f} %" + (f" ({falls})" if falls else ""))
        rows.append(row)
    header = ["trouble (scenario 1, 10 s from 2 degrees, default hardware)",
              *(f"{label} ({ROBUSTNESS_RUNS[label]} runs)" for label in columns)]
    return _table(header, rows)


def noise_record(refresh: bool, progress: Callable[[str], None]) -> dict[str, object]:
    """The noise studies (600 s and 3600 s, too long for CI), keyed by their probe; `refresh`
    reruns them."""
    from derive.params import load
    from sim.study.noise_study import Study, noise_study

    path = REPO / NOISE_RECORD
    if refresh:
        runs = {}
        for duration in NOISE_DURATIONS_S:
            progress(f"report: the {duration:.0f} s noise study (long)")
            runs[f"{duration:.0f}"] = noise_study(Study(params=load(shipped_params()[0]),
                                                        duration=duration))
        record = {"probe_sha256": noise_probe(), "command": "balance report --long",
                  "runs": runs}
        write({NOISE_RECORD: json.dumps(record, indent=2) + "\n"}, REPO)
    if not path.exists():
        raise UserError(f"{NOISE_RECORD}: no record of the long noise study; run "
                        "`balance report --long`")
    return json.loads(path.read_text())


def noise_table(record: dict[str, object]) -> str:
    rows = []
    for duration, result in record["runs"].items():
        for law in ("robust", "plain"):
            r = result[law]
            rows.append([f"{duration} s", r["adaptation"], r["max_gain_offset"]["k_x2"],
                         r["drift_per_hour_at_end"]["k_x2"], r["fell"], r["theta_rms_about_steady"],
                         f"{r['steady_window_s'][0]:.0f}-{r['steady_window_s'][1]:.0f} s"])
    stale = record.get("probe_sha256") != noise_probe()
    note = ("\n**The record is stale**: the code it was produced with has changed since; "
            "run `balance report --long`.\n" if stale else "")
    return _table(["run", "law", "max abs(k_x2 - k_x2*)", "k_x2 drift at the end (per hour)",
                   "fell", "theta rms about its mean (rad)", "window"], rows) + note


def figures(progress: Callable[[str], None], docs: Path = DOCS, out: Path | None = None) -> list[Path]:
    """The figures the README and docs/results.md show, into docs/figures (or `out`)."""
    from derive.params import load
    from sim.loop.simulate import Setup, simulate
    from sim.study.figures import animate, paper_figure, plot_comparison

    out = out or REPO / docs / "figures"
    written = []
    for path in shipped_params():
        progress(f"report: the paper's figures, {path.stem}")
        written.append(paper_figure(load(path), _folder("paper", path.stem), out))
    p = load(shipped_params()[0])
    runs = {d: simulate(Setup(params=p, generated=_folder(d, p.stem))) for d in DESIGNS}
    written.append(plot_comparison(runs, p, out))
    for design in ("paper", "ankle-assist"):
        progress(f"report: animation, {design}")
        title = f"{p.stem}, {design} design, derived plant, coupled loop"
        written.append(animate(runs[design], p, out / f"{design}-{p.stem}.gif", title))
    return written


def _closed_loop_tables(progress: Callable[[str], None], paths: list[Path]) -> dict[str, object]:
    """The closed-loop runs of some scenarios (the groups split them; _group joins them)."""
    return {"closed-loop-runs": closed_loop_runs(progress, paths)}


def _loop_tables(loop_runs: list[tuple[list[object], dict]]) -> dict[str, str]:
    loop_rows = closed_loop_rows(loop_runs)
    return {"closed-loop": _table(CLOSED_LOOP_HEADER, loop_rows),
            "closed-loop-scenario1": _table(CLOSED_LOOP_HEADER[1:],
                                            [r[1:] for r in loop_rows if r[0] == "scenario1"]),
            "effort": _table(EFFORT_HEADER, effort_rows(loop_runs))}


def _derivation(progress: Callable[[str], None]) -> dict[str, str]:
    from derive.report import derivation_markdown

    progress("report: the derivation")
    return {"derivation": derivation_markdown()}


# The report's work in two groups of about equal time, one process each; a group's sections
# run in order, so the two that share the report's scratch folder (gate, refusals) never overlap.
GROUPS = (
    (lambda pr: _closed_loop_tables(pr, shipped_params()[:2]), _derivation,
     lambda pr: {"ankle-tradeoff": tradeoff_table(pr)},
     lambda pr: {"robustness": robustness_table(pr)}, lambda pr: {"pushes": push_table(pr)},
     lambda pr: report_identify.identify_tables(pr, _fmt, _table),
     lambda pr: {"experiment": report_identify.experiment_table(pr, _fmt, _table),
                 "identify-coverage": report_identify.coverage_table(_fmt, _table),
                 "sweep-scaling": report_identify.scaling_table(_fmt, _table)}),
    (lambda pr: _closed_loop_tables(pr, shipped_params()[2:]),
     lambda pr: dict(zip(("margins", "linear-margins", "wck"), margins_table(pr), strict=True)),
     lambda pr: {"misra": misra_table(pr)}, lambda pr: {"misra-firmware": firmware_misra_table(pr)},
     lambda pr: {"gate": gate_text(pr)}, lambda pr: {"refusals": refusals_table(pr)},
     lambda pr: {"hil": hil_table(pr)}, lambda pr: {"faults": fault_table(pr)},
     lambda pr: {"uart": uart_table(pr), "board": board_table(pr), "link": link_table(),
                 "params": params_table()},
     lambda pr: {"mujoco": mujoco_table(pr)},
     lambda pr: {"targets": target_table(pr)}, lambda pr: {"code": code_table(pr)},
     lambda pr: {"hardware": hardware_table(), "audit": audit_table(), "design": design_table(),
                 "safety": safety_table()}),
)
ORDER = ("hardware", "audit", "design", "closed-loop", "closed-loop-scenario1", "effort", "code",
         "misra", "misra-firmware", "safety", "gate", "faults", "refusals", "targets", "hil",
         "uart", "board", "link", "params",
         "margins", "linear-margins", "wck", "ankle-tradeoff", "pushes", "mujoco", "robustness", "noise",
         "experiment", "identify", "identify-coverage", "retune", "sweep-scaling")


def _group(index: int) -> dict[str, object]:
    from balance.progress import progress_printer

    progress = progress_printer()
    return {k: v for section in GROUPS[index] for k, v in section(progress).items()}


def _figures_job(docs: Path, out: Path) -> list[Path]:
    from balance.progress import progress_printer

    return figures(progress_printer(), docs, out)


def build(long: bool, progress: Callable[[str], None], docs: Path = DOCS) -> dict[str, str]:
    """The text files, relative to the repository -> their text."""
    return build_with_figures(long, progress, docs)[0]


def build_with_figures(long: bool, progress: Callable[[str], None], docs: Path = DOCS,
                       figures_into: Path | None = None) -> tuple[dict[str, str], dict[str, Path]]:
    """build(), and with `figures_into` the figures drawn there too (what --check compares).
    The long noise study runs first, on its own; the rest in two processes (GROUPS), the
    figures as a third job for whichever finishes first."""
    from concurrent.futures import ProcessPoolExecutor

    from sim.study.parallel import one_blas_thread

    noise = noise_table(noise_record(long, progress))
    with ProcessPoolExecutor(max_workers=len(GROUPS), initializer=one_blas_thread) as pool:
        jobs = [pool.submit(_group, i) for i in range(len(GROUPS))]
        drawing = pool.submit(_figures_job, docs, figures_into) if figures_into else None
        parts = [job.result() for job in jobs]
        drawn = {path.name: path for path in drawing.result()} if drawing else {}
    runs = [run for part in parts for run in part.pop("closed-loop-runs", [])]
    found = {k: v for part in parts for k, v in part.items()} | {"noise": noise} | _loop_tables(runs)
    tables = {name: found[name] for name in ORDER}
    return ({str(docs / "results.md"): results_markdown(tables),
             str(docs / "derivation.md"): found["derivation"],
             **{rel: with_tables(rel, tables) for rel in MARKED}}, drawn)


TITLES = {
    "hardware": "The hardware defaults (`[hardware]`, derive/params.py)",
    "audit": "The audit: the paper's equations against the Euler-Lagrange model (`balance audit`)",
    "design": "Design numbers (`balance design --json`)",
    "closed-loop": "Closed loop (`balance simulate`; default hardware in the coupled loop, "
                   "the paper's ideal construction in the cascade)",
    "closed-loop-scenario1": "Closed loop, scenario 1",
    "effort": "Actuator effort of the standing runs, over the second half of the run "
              "(`balance simulate --json`, `effort`)",
    "code": "Generated code, scenario 1 (`balance pil`, `balance sil`)",
    "targets": "Target processors, ankle-assist, scenario 1 (`balance pil --target`)",
    "hil": "Hardware in the loop: the flight image under QEMU balancing the simulated robot "
           "(`balance hil`: the HIL image with hal_sim.c over semihosting; and `--io uart`: the "
           "flight image itself, the STM32F405 board file on USART1 and USART2)",
    "uart": "HIL over the emulated UART (`balance hil --io uart`): wire faults and live parameter "
            "writes, ankle-assist, scenario 1, in lockstep (the overruns are the board's own)",
    "board": "The flight image for the STM32F405 (`balance firmware`), scenario 1",
    "link": "The serial link's frames (derive/contract.py LINK_FRAMES; balance_link.h, sim/board/link.py)",
    "params": "The live parameter table (derive/controller.py tunables; balance_params_t, "
              "`balance param`), scenario 1",
    "misra": "MISRA C:2012, cppcheck's misra addon on the generated C: the deviation record",
    "misra-firmware": "MISRA C:2012 on the firmware sources (codegen/firmware_src/), per image",
    "safety": "The supervisor's fall, arming and fault criteria (derive/safety.py, in balance.h)",
    "gate": "The pre-flash gate (`balance flash --dry-run`), scenario 1",
    "faults": "Faults injected in HIL (`balance hil --fault KIND@2 --duration 4`), ankle-assist, "
              "scenario 1",
    "refusals": "Refusals: one line, exit 2",
    "margins": "Hardware margins, scenario 1 (`balance margins`)",
    "linear-margins": "The coupled loop linearised, scenario 1 (`balance margins`, sim/study/linear.py): "
                      "as designed (ideal hardware) and at the file's `[hardware]`",
    "wck": "The ankle servo the UXA-90 likely has: the wCK-1413 preset (params/hardware/wck-1413.toml, "
           "a position servo) beside the default torque-commanded ankle, scenario 1 (`balance margins`, "
           "`balance recoverable`)",
    "ankle-tradeoff": "The ankle loop's trade-off, scenario 1 at its `[hardware]` "
                      "(bench/ankle_tradeoff.py prints the linear columns for any grid)",
    "pushes": "The largest sideways push recovered from upright, scenario 1 at its `[hardware]`: "
              "an impulse at the body's height, 0.1 s long, 1 s into the run (sim/study/sweep.py "
              "push_recovery)",
    "mujoco": "An independent physics engine: MuJoCo from the parameter file (`balance simulate "
              "--plant mujoco [--foot pinned]`), scenario 1 at its `[hardware]`",
    "robustness": "Robustness (`balance sweep --report`)",
    "noise": "Noise study, ankle-assist, scenario 1 (`balance noise-study`)",
    "experiment": "The identification experiment, ankle-assist, scenario 1 (`balance experiment`; "
                  "on the flight image: `balance hil --io uart --plan`)",
    "identify": "Identification of three robots within +-30 % of scenario 1, from 60 s simulated "
                "logs of the experiment at the default hardware's noise (`balance identify`)",
    "identify-coverage": "Interval coverage over robots drawn within +-30 % (bench/identify_coverage.py, "
                         "docs/records/identify-coverage.json)",
    "retune": "Robot B retuned (`balance retune`): scenario 1's controller and the regenerated "
              "one on the identified robot, and over 100 robots drawn from its covariance",
    "sweep-scaling": "The sweep across processes (`balance sweep --workers`, `--scheduler`; "
                     "bench/sweep_scaling.py, docs/records/sweep-scaling.json)",
}


def results_markdown(tables: dict[str, str]) -> str:
    parts = ["# Results\n", "Written by `balance report`; do not edit. Every number below is "
             "what the named command prints, seeded and re-runnable.\n"]
    for name, text in tables.items():
        parts += [f"## {TITLES[name]}\n", text]
    return "\n".join(parts)


def with_tables(rel: str, tables: dict[str, str]) -> str:
    """The text of `rel` with every `<!-- report:NAME -->` block filled in."""
    text = (REPO / rel).read_text()

    def fill(match: re.Match) -> str:
        name = match.group("name")
        if name not in tables:
            raise UserError(f"{rel}: unknown report marker {name!r}")
        return match.group(1) + tables[name] + match.group(4)

    return MARKER.sub(fill, text)


def write(files: dict[str, str], root: Path) -> None:
    for rel, text in files.items():
        path = root / rel
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
        except OSError as exc:
            raise UserError(f"{path}: cannot write ({exc.strerror})") from None


IMAGE_LINK = re.compile(r"!\[[^\]]*\]\(([^)\s]+\.(?:png|gif|svg))\)")


def check_figures(files: dict[str, str], progress: Callable[[str], None], docs: Path = DOCS,
                  drawn: dict[str, Path] | None = None) -> list[str]:
    """Every image README.md and docs/ link: it exists, and its bytes are what the report
    writes now (rendered into a temporary folder, or `drawn` already; matplotlib's output is
    byte-stable for one version). One line per image that is missing or differs."""
    linked = set()
    for rel, text in files.items():
        base = (REPO / rel).parent
        linked |= {(base / link).resolve() for link in IMAGE_LINK.findall(text)}
    problems = []
    with tempfile.TemporaryDirectory(prefix="balance-report-figures-") as tmp:
        fresh = drawn or {path.name: path for path in figures(progress, docs, Path(tmp))}
        for path in sorted(linked):
            shown = path.relative_to(REPO) if path.is_relative_to(REPO) else path
            if not path.exists():
                problems.append(f"{shown}: linked but missing")
            elif path.name not in fresh:
                problems.append(f"{shown}: linked but not written by balance report")
            elif path.read_bytes() != fresh[path.name].read_bytes():
                problems.append(f"{shown}: differs from what balance report draws now")
    return problems


def check(files: dict[str, str]) -> str:
    old = {rel: (REPO / rel).read_text() for rel in files if (REPO / rel).exists()}
    return tree_diff(old, files)



