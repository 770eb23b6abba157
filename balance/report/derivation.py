"""Sections on the derivation: the hardware defaults, the audit, the design numbers, the
supervisor's constants, and docs/derivation.md."""

from __future__ import annotations

from collections.abc import Callable

from balance.report.format import _table
from codegen.paths import shipped_params
from derive.designs import DESIGNS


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


def safety_table() -> str:
    from derive import safety
    from derive.params import load

    p = load(shipped_params()[0])
    return _table(["constant (balance.h BALANCE_...)", "scenario 1"],
                  [[key.upper(), value] for key, value in safety.safety_constants(p).items()], 4)


def _derivation(progress: Callable[[str], None]) -> dict[str, str]:
    from derive.report import derivation_markdown

    progress("report: the derivation")
    return {"derivation": derivation_markdown()}
