"""`balance report`: run what README.md and docs/ quote, and write it.

Writes docs/results.md (every table), docs/figures/ (the figures it refers to) and the
tables of README.md and docs/guide.md between `<!-- report:NAME -->` and `<!-- /report:NAME
-->` markers (MARKED). Every
run is seeded, so the output is the same each time; `--check` renders into a temporary
folder and fails with a diff where the committed text differs at its printed precision.

The long study (the 3600 s noise study) is not run by default: it is stored in
docs/records/ with the hash of the code that produced it, `--check` flags a stale record,
and `--long` refreshes it."""

from __future__ import annotations

import re
import tempfile
from collections.abc import Callable
from pathlib import Path

from balance.records import COVERAGE_FREE_RECORD
from balance.report import identify as report_identify
from balance.report.board import board_table, hil_table, link_table, params_table, uart_table
from balance.report.closed_loop import _closed_loop_tables, _loop_tables
from balance.report.code import code_table, firmware_misra_table, misra_table, target_table
from balance.report.derivation import _derivation, audit_table, design_table, hardware_table, safety_table
from balance.report.figures import figures
from balance.report.format import (  # noqa: F401 (write: balance/cli.py)
    DEFAULT,
    DOCS,
    ONE_PER_LOOP,
    PAPER_LOOP_DERIVED,
    POLE_PLACED_ANKLE,
    PUBLISHED,
    Section,
    _fmt,
    _table,
    write,
)
from balance.report.gate import fault_table, gate_text, refusals_table
from balance.report.goals import goals_table, push_bound_table
from balance.report.imu import imu_keys_table, imu_sensitivity_table, imu_table
from balance.report.margins import margins_table, tradeoff_table
from balance.report.robustness import (
    mujoco_table,
    noise_record,
    noise_table,
    push_table,
    robustness_table,
)
from balance.report.twin import twin_tables
from codegen.generate import tree_diff
from codegen.paths import REPO, shipped_params
from derive.designs import DESIGNS
from derive.errors import UserError

README = "README.md"
GUIDE = "docs/guide.md"  # the long form; its tables between markers, as README's would be
MARKED = (README, GUIDE)


MARKER = re.compile(r"(<!-- report:(?P<name>[\w-]+) -->\n)(.*?)(<!-- /report:(?P=name) -->)", re.S)


# The report's work as jobs, longest first (their time alone here, in seconds): a pool of
# WORKERS processes takes the next whenever one is free. A job's sections run in order in one
# process: the two that share the report's scratch folder (gate, refusals), and the three that
# share the PIL runs of goals.py pil_of (code, goals, imu). Each section declares the tables it
# writes (TITLES), the commands whose output it quotes and the designs it covers (from the
# registry, balance/report/format.py).
ALL = DESIGNS
WORKERS = 2
CLOSED_LOOP = (("closed-loop", "closed-loop-scenario1", "effort"), ("balance simulate",), ALL)
JOBS = (
    (Section(*CLOSED_LOOP, lambda pr: _closed_loop_tables(pr, shipped_params()[2:])),),  # 110
    (Section(("identify", "identify-servo", "retune"), ("balance identify", "balance retune"), (DEFAULT,),
             lambda pr: report_identify.identify_tables(pr, _fmt, _table)),),  # 100
    (Section(("misra",), ("cppcheck --addon=misra",), ALL, lambda pr: {"misra": misra_table(pr)}),),
    (Section(("hil",), ("balance hil", "balance hil --io uart"), (PUBLISHED, DEFAULT),
             lambda pr: {"hil": hil_table(pr)}),),  # 75
    (Section(("mujoco",), ("balance simulate --plant mujoco",), ALL,
             lambda pr: {"mujoco": mujoco_table(pr)}),),  # 70
    (Section(("gate",), ("balance flash --dry-run",), (DEFAULT, PUBLISHED),
             lambda pr: {"gate": gate_text(pr)}),
     Section(("refusals",), ("balance design", "balance simulate", "balance flash"), (PAPER_LOOP_DERIVED,),
             lambda pr: {"refusals": refusals_table(pr)})),  # 65
    (Section(("code",), ("balance pil", "balance sil"), ALL, lambda pr: {"code": code_table(pr)}),
     Section(("goals",), ("balance simulate", "balance margins", "balance sweep", "balance pil"), ALL,
             lambda pr: {"goals": goals_table(pr)}),
     Section(("imu-keys", "imu", "imu-sensitivity"), ("balance simulate --imu", "balance margins --imu"),
             ALL, lambda pr: {"imu-keys": imu_keys_table(), "imu": imu_table(pr),
                              "imu-sensitivity": imu_sensitivity_table(pr)})),  # 60
    (Section(("margins", "linear-margins", "wck"), ("balance margins", "balance recoverable"), ALL,
             lambda pr: dict(zip(("margins", "linear-margins", "wck"), margins_table(pr), strict=True))),),
    (Section(*CLOSED_LOOP, lambda pr: _closed_loop_tables(pr, shipped_params()[:2])),),  # 50
    (Section(("misra-firmware",), ("cppcheck --addon=misra",), (DEFAULT,),
             lambda pr: {"misra-firmware": firmware_misra_table(pr)}),),  # 45
    (Section(("uart", "board", "link", "params"), ("balance hil --io uart", "balance firmware"),
             (DEFAULT, PUBLISHED, *ONE_PER_LOOP),
             lambda pr: {"uart": uart_table(pr), "board": board_table(pr), "link": link_table(),
                         "params": params_table()}),),  # 35
    (Section(("experiment", "identify-coverage", "identify-coverage-free", "identify-sources",
              "sweep-scaling", "push-bound"),
             ("balance experiment", "balance hil --io uart --plan", "bench/identify_coverage.py",
              "bench/sweep_scaling.py", "bench/push_bound.py"), (DEFAULT,),
             lambda pr: {"experiment": report_identify.experiment_table(pr, _fmt, _table),
                         "identify-coverage": report_identify.coverage_table(_fmt, _table),
                         "identify-coverage-free": report_identify.coverage_table(
                             _fmt, _table, COVERAGE_FREE_RECORD),
                         "identify-sources": report_identify.sources_tables(_fmt, _table),
                         "sweep-scaling": report_identify.scaling_table(_fmt, _table),
                         "push-bound": push_bound_table()}),),  # 25
    (Section(("targets",), ("balance pil --target",), (DEFAULT,),
             lambda pr: {"targets": target_table(pr)}),),  # 18
    (Section(("ankle-tradeoff",), ("bench/ankle_tradeoff.py", "balance simulate"), (POLE_PLACED_ANKLE,),
             lambda pr: {"ankle-tradeoff": tradeoff_table(pr)}),),  # 17
    (Section(("robustness",), ("balance sweep --report",), (DEFAULT, PUBLISHED),
             lambda pr: {"robustness": robustness_table(pr)}),),  # 16
    (Section(("hardware", "audit", "design", "safety"), ("balance audit", "balance design --json"),
             ALL, lambda pr: {"hardware": hardware_table(), "audit": audit_table(),
                              "design": design_table(), "safety": safety_table()}),),  # 10
    (Section(("derivation",), ("balance derive",), (), _derivation),),  # 9
    (Section(("pushes",), ("balance sweep",), ALL, lambda pr: {"pushes": push_table(pr)}),),  # 8
    (Section(("faults",), ("balance hil --fault",), (DEFAULT,), lambda pr: {"faults": fault_table(pr)}),),
    (Section(("twin", "twin-boards", "twin-faults", "twin-coverage"),
             ("balance hil --io twin", "balance flash --dry-run"), (DEFAULT,), twin_tables),),
)
SECTIONS = tuple(section for job in JOBS for section in job)
FIGURES_AFTER = 9  # the figures (about 40 s) take their place among the jobs by their time


ORDER = ("hardware", "imu-keys", "imu", "imu-sensitivity", "goals", "push-bound", "audit", "design",
         "closed-loop", "closed-loop-scenario1", "effort", "code",
         "misra", "misra-firmware", "safety", "gate", "faults", "refusals", "targets", "hil",
         "uart", "board", "link", "params", "twin", "twin-boards", "twin-faults", "twin-coverage",
         "margins", "linear-margins", "wck", "ankle-tradeoff", "pushes", "mujoco", "robustness", "noise",
         "experiment", "identify", "identify-servo", "identify-sources", "identify-coverage",
         "identify-coverage-free", "retune", "sweep-scaling")


def _job(index: int) -> dict[str, object]:
    from balance.progress import progress_printer

    progress = progress_printer()
    return {k: v for section in JOBS[index] for k, v in section(progress).items()}


def _figures_job(docs: Path, out: Path) -> list[Path]:
    from balance.progress import progress_printer

    return figures(progress_printer(), docs, out)


def build(long: bool, progress: Callable[[str], None], docs: Path = DOCS) -> dict[str, str]:
    """The text files, relative to the repository -> their text."""
    return build_with_figures(long, progress, docs)[0]


def build_with_figures(long: bool, progress: Callable[[str], None], docs: Path = DOCS,
                       figures_into: Path | None = None) -> tuple[dict[str, str], dict[str, Path]]:
    """build(), and with `figures_into` the figures drawn there too (what --check compares).
    The long noise study runs first, on its own; then the JOBS, longest first, in WORKERS
    processes, each taking the next job when it is free, the figures among them."""
    from concurrent.futures import ProcessPoolExecutor

    from sim.study.parallel import one_blas_thread

    noise = noise_table(noise_record(long, progress))
    with ProcessPoolExecutor(max_workers=WORKERS, initializer=one_blas_thread) as pool:
        jobs = [pool.submit(_job, i) for i in range(FIGURES_AFTER)]
        drawing = pool.submit(_figures_job, docs, figures_into) if figures_into else None
        jobs += [pool.submit(_job, i) for i in range(FIGURES_AFTER, len(JOBS))]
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
    "imu-keys": "The IMU model (`[imu]`, derive/imu.py): the MPU-6000 the STM32F405 board reads, "
                "and where each number comes from",
    "imu": "Every design under each IMU model, scenario 1 at its `[hardware]` (`balance simulate "
           "--imu`, `balance margins --imu`): white_tilt, the tilt with white noise; mpu6000, the "
           "accelerometer's specific force and the gyro at the mount height through the board's "
           "complementary filter; the linear loop with the IMU and the filter in it",
    "imu-sensitivity": "The designs that read the gyro, generated for the MPU-6000's nominal figures, "
                       "on robots whose IMU differs, scenario 1 at its `[hardware]`, 10 s from rest; "
                       "and generated for the wCK-1413 position servo",
    "push-bound": "The largest push any controller could recover, scenario 1 (sim/study/push_bound.py: "
                  "an open-loop recovery IPOPT finds, with the push and the state known; "
                  "bench/push_bound.py, docs/records/push-bound.json): the file's limits, then one "
                  "relaxed at a time",
    "goals": "The hardware goals for every design (issue 34), scenario 1 at its `[hardware]` "
             "and `[imu]` (the MPU-6000): the run from 2 degrees, the linear loop, the simulated "
             "delay margin, `balance recoverable`, the sweep's mass trouble, the push search "
             "(sim/study/sweep.py push_recovery) and PIL; a missed goal in bold",
    "audit": "The audit: the paper's equations against the Euler-Lagrange model (`balance audit`)",
    "design": "Design numbers (`balance design --json`)",
    "closed-loop": "Closed loop (`balance simulate`; default hardware in the coupled loop, "
                   "the paper's ideal construction in the cascade)",
    "closed-loop-scenario1": "Closed loop, scenario 1",
    "effort": "Actuator effort of the standing runs, over the second half of the run "
              "(`balance simulate --json`, `effort`)",
    "code": "Generated code, scenario 1 (`balance pil`, `balance sil`)",
    "targets": f"Target processors, {DEFAULT}, scenario 1 (`balance pil --target`)",
    "hil": "Hardware in the loop: the flight image under QEMU balancing the simulated robot "
           "(`balance hil`: the HIL image with hal_sim.c over semihosting; and `--io uart`: the "
           "flight image itself, the STM32F405 board file on USART1 and USART2)",
    "uart": "HIL over the emulated UART (`balance hil --io uart`): wire faults and live parameter "
            f"writes, {DEFAULT}, scenario 1, in lockstep (the overruns are the board's own)",
    "twin": f"The flight image on the register-level twin of the STM32F405 (`balance hil --io twin`), "
            f"{DEFAULT}, scenario 1, the STM32F405 start filled in: 10 s from 2 degrees, every sensor "
            "and actuator through the modelled registers, in lockstep",
    "twin-boards": "Wrong board files (sim/board/twin/boards.py, each one or two lines off the "
                   f"filled-in start) at the gate (`balance flash --dry-run`), {DEFAULT}, scenario 1",
    "twin-faults": f"Faults at the register level (`balance hil --io twin --fault KIND@1 --duration 2`), "
                   f"{DEFAULT}, scenario 1: what the board file's drivers detect",
    "twin-coverage": "The board file's lines the twin executed, by function (the flight ELF's line "
                     "table against the blocks the twin entered; inlined helpers are their own "
                     "lines), over the 10 s run, the fault runs above and a boot without the "
                     "crystal; the HIL link's lines run in `balance hil --io uart`, not here",
    "board": "The flight image for the STM32F405 (`balance firmware`), scenario 1",
    "link": "The serial link's frames (derive/contract.py LINK_FRAMES; balance_link.h, sim/board/link.py)",
    "params": "The live parameter table (derive/controller.py tunables; balance_params_t, "
              "`balance param`), scenario 1",
    "misra": "MISRA C:2012, cppcheck's misra addon on the generated C: the deviation record",
    "misra-firmware": "MISRA C:2012 on the firmware sources (codegen/firmware_src/), per image",
    "safety": "The supervisor's fall, arming and fault criteria (derive/safety.py, in balance.h)",
    "gate": "The pre-flash gate (`balance flash --dry-run`), scenario 1",
    "faults": f"Faults injected in HIL (`balance hil --fault KIND@2 --duration 4`), {DEFAULT}, "
              "scenario 1",
    "refusals": "Refusals: one line, exit 2",
    "margins": "Hardware margins, scenario 1 (`balance margins`; the MPU-6000's keys, SI units "
               "per sample, in place of theta_noise and theta_bias)",
    "linear-margins": "The coupled loop linearised, scenario 1 (`balance margins`, sim/study/linear.py): "
                      "as designed (ideal hardware) and at the file's `[hardware]`",
    "wck": "The ankle servo the UXA-90 likely has: the wCK-1413 preset (params/hardware/wck-1413.toml, "
           "a position servo) beside the default torque-commanded ankle, scenario 1 (`balance margins`, "
           "`balance recoverable`)",
    "ankle-tradeoff": "The ankle loop's trade-off, scenario 1 at its `[hardware]` with the "
                      "white-noise tilt, the model it was made on (under the MPU-6000 the "
                      "shipped poles' loop is unstable: the IMU table); bench/ankle_tradeoff.py "
                      "prints the linear columns for any grid",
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
    "identify-servo": "Identification of a robot with the wCK-1413 position servo (scenario 1 with "
                      "params/hardware/wck-1413.toml) within 10 % of the file, from a 60 s simulated "
                      "log with its servo_position column (`balance identify`)",
    "identify-coverage": "Interval coverage over robots drawn within +-30 % (bench/identify_coverage.py, "
                         "docs/records/identify-coverage.json)",
    "identify-sources": "Identification on logs its own code did not make (bench/identify_sources.py, "
                        "docs/records/identify-sources.json)",
    "identify-coverage-free": "Interval coverage on MuJoCo's plant with the foot free "
                              "(bench/identify_coverage.py --source mujoco-free, "
                              "docs/records/identify-coverage-mujoco-free.json)",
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
