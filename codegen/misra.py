"""MISRA C:2012 on the generated C, through cppcheck's misra addon.

cppcheck names rules by number only (the rule texts are licensed and not shipped), so the
categories are listed here from the standard. A rule not listed as advisory counts as
mandatory or required: an unknown rule fails the check instead of passing it.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from collections import Counter
from pathlib import Path

from derive.errors import ToolFailure, require_tool

ADVISORY = frozenset({
    "1.2", "2.3", "2.4", "2.5", "2.6", "2.7", "4.2", "5.9", "8.7", "8.9", "8.11", "8.13",
    "10.5", "11.4", "11.5", "12.1", "12.3", "12.4", "13.3", "13.4", "15.1", "15.4", "15.5",
    "17.5", "17.8", "18.4", "18.5", "19.2", "20.1", "20.5", "20.10", "21.12",
})
# The deviation record: every advisory rule the generated C still reports, and why.
DEVIATIONS = {
    "2.5": "balance.h defines the interface constants (BALANCE_TS_S, BALANCE_F_MAX_N, ...) "
           "for the code that calls balance_step; balance.c itself needs none of them",
    "8.7": "balance_init has external linkage because the firmware calls it from main.c; "
           "cppcheck sees one translation unit at a time",
}
_RULE = re.compile(r"\[misra-c2012-(\d+\.\d+)\]")


def cppcheck() -> str:
    return require_tool("cppcheck", "cppcheck")


def violations(c_dir: Path) -> Counter[str]:
    """Rule -> number of reports, for balance.c and balance.h of one generated c/ folder."""
    with tempfile.TemporaryDirectory(prefix="balance-misra-") as tmp:
        for name in ("balance.c", "balance.h"):
            shutil.copyfile(c_dir / name, Path(tmp) / name)
        run = subprocess.run([cppcheck(), "--addon=misra", "--std=c99", "--quiet",
                              "--error-exitcode=0", "balance.c", "balance.h"],
                             cwd=tmp, capture_output=True, text=True)
    broken = re.search(r"Bailing out|addon.*failed|failed.*addon", run.stderr, re.I)
    if run.returncode != 0 or broken:
        raise ToolFailure(f"cppcheck on {c_dir}: {run.stderr.strip()[:300]}")
    return Counter(_RULE.findall(run.stderr))


def category(rule: str) -> str:
    return "advisory" if rule in ADVISORY else "required"


def required(found: Counter[str]) -> dict[str, int]:
    """The reports of mandatory or required rules (none is allowed)."""
    return {rule: n for rule, n in sorted(found.items()) if category(rule) != "advisory"}
