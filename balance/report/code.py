"""Sections on the generated code: operations, PIL and SIL, the targets, MISRA."""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

from balance.report.format import DEFAULT, _folder, _table
from balance.report.goals import pil_of
from codegen.outputs import record_of
from derive.designs import DESIGNS


def code_table(progress: Callable[[str], None]) -> str:
    from sim.loop.sil import compare

    rows = []
    for design in DESIGNS:
        progress(f"report: generated code, {design}")
        folder = _folder(design, "scenario1")
        rec = record_of(folder)
        target = pil_of(design)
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
    """PIL of the default design (scenario 1) on every target; the period share assumes one
    instruction per cycle, a lower bound (soft-float calls and flash wait states add cycles)."""
    from codegen.firmware import TARGETS
    from sim.board.pil import pil

    folder = _folder(DEFAULT, "scenario1")
    y_eq = record_of(folder).y_eq
    rows = []
    for name, t in TARGETS.items():
        progress(f"report: PIL on {name}")
        with tempfile.TemporaryDirectory(prefix="balance-report-pil-") as tmp:
            r = pil(folder, y_eq, Path(tmp), target_name=name)
        share = r["instructions_per_step"] / (t.usual_clock_hz * 0.01)
        rows.append([name, t.machine, r["instructions_per_step"], r["controller_flash_bytes"],
                     r["text"], r["data"] + r["bss"], f"{t.usual_clock_hz / 1e6:g} MHz",
                     f"{100 * share:.2g} %", r["bit_exact_vs_host"],
                     r["imu_filter"]["instructions_per_step"], r["imu_filter"]["bit_exact_vs_python"]])
    return _table(["target", "QEMU machine", "instructions/step", "controller flash (B)",
                   "flight image flash (B)", "static RAM (B)", "usual clock",
                   "share of a 100 Hz period", "PIL bit-exact with host",
                   "tilt filter instructions/step", "filter bit-exact with Python"], rows)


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
    found = misra.firmware_violations(_folder(DEFAULT, "scenario1") / "c")
    rules = sorted(set().union(*found.values()), key=lambda r: [int(x) for x in r.split(".")])
    rows = [[f"Rule {rule}", misra.category(rule), *(found[image].get(rule, 0) for image in found),
             misra.FIRMWARE_DEVIATIONS.get(rule, "NO DEVIATION RECORD")] for rule in rules]
    rows.append(["mandatory and required rules", "-",
                 *(sum(misra.required(found[image]).values()) for image in found), "-"])
    return _table(["rule", "category", *(f"{image} image" for image in found), "reason"], rows)
