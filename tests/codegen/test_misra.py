"""MISRA C:2012 (cppcheck's misra addon) and clang -Weverything on every committed C file."""

import subprocess

import pytest

from codegen import misra

from ..conftest import REPO

C_DIRS = sorted((REPO / "generated").glob("*/*/c"))
CLANG = ["clang", "-std=c99", "-Weverything", "-Wno-declaration-after-statement",
         "-Wno-padded", "-Werror", "-fsyntax-only"]


def test_every_design_and_scenario_is_checked():
    assert len(C_DIRS) == 12


@pytest.mark.parametrize("c_dir", C_DIRS, ids=lambda p: f"{p.parent.parent.name}/{p.parent.name}")
def test_no_mandatory_or_required_rule_is_violated(c_dir):
    found = misra.violations(c_dir)
    assert misra.required(found) == {}
    assert set(found) <= set(misra.DEVIATIONS), "an advisory rule without a deviation record"


def test_the_deviation_record_lists_only_what_is_reported():
    found = set().union(*(misra.violations(c_dir) for c_dir in C_DIRS[:3]))
    assert set(misra.DEVIATIONS) == found
    assert all(misra.category(rule) == "advisory" for rule in misra.DEVIATIONS)


def test_the_check_can_fail(tmp_path):
    """A brace-less if (15.6, required) and a float compared to an int (10.4, required)."""
    (tmp_path / "balance.h").write_text("float balance_f(float x);\n")
    (tmp_path / "balance.c").write_text(
        '#include "balance.h"\nfloat balance_f(float x)\n{\n    float y = x;\n'
        "    if (x > 1.0f) y = 2.0f;\n    return (y != 0) ? y : 1.0f;\n}\n")
    found = misra.required(misra.violations(tmp_path))
    assert {"15.6", "10.4"} <= set(found)


def test_an_unknown_rule_counts_as_required():
    assert misra.category("99.9") == "required"
    assert misra.category("15.6") == "required" and misra.category("15.5") == "advisory"


@pytest.mark.parametrize("build", [[], ["-DBALANCE_DOUBLE"]], ids=["float", "double"])
@pytest.mark.parametrize("c_dir", C_DIRS, ids=lambda p: f"{p.parent.parent.name}/{p.parent.name}")
def test_clang_weverything_is_silent(c_dir, build):
    run = subprocess.run([*CLANG, *build, str(c_dir / "balance.c")], capture_output=True,
                         text=True)
    assert run.returncode == 0 and run.stderr == "", run.stderr
