"""MISRA C:2012 (cppcheck's misra addon) and clang -Weverything on every committed C file."""

import subprocess

import pytest

from codegen import misra
from codegen.paths import shipped_folders, shipped_params
from derive.designs import DESIGNS

from ..conftest import REPO

pytestmark = pytest.mark.toolchain

C_DIRS = [folder / "c" for folder in shipped_folders()]
CLANG = ["clang", "-std=c99", "-Weverything", "-Wno-declaration-after-statement",
         "-Wno-padded", "-Werror", "-fsyntax-only"]


def test_every_design_and_scenario_is_checked():
    assert len(C_DIRS) == len(DESIGNS) * len(shipped_params()) == 16
    assert all((c_dir / "balance.c").is_file() for c_dir in C_DIRS)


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


@pytest.fixture(scope="module")
def firmware():
    return misra.firmware_violations(REPO / "generated" / "ankle-assist" / "scenario1" / "c")


def test_the_flight_and_hil_images_report_no_required_rule(firmware):
    assert misra.required(firmware["flight"]) == {} and misra.required(firmware["hil"]) == {}
    assert misra.required(firmware["pil"]) == {"21.6": 1}  # the PIL test image's stdio


def test_every_firmware_report_has_a_deviation_record(firmware):
    found = set().union(*firmware.values())
    assert found <= set(misra.FIRMWARE_DEVIATIONS)
    assert set(misra.FIRMWARE_DEVIATIONS) == found, "a deviation recorded for a rule not reported"


def test_a_board_file_of_ones_own_is_checked_too(tmp_path):
    board = tmp_path / "hal_board.c"
    board.write_text((REPO / "codegen" / "firmware_src" / "hal_board.c").read_text().replace(
        "void hal_watchdog_kick(void) { IWDG_KR = IWDG_RELOAD; }",
        "static uint32_t kicks;\nvoid hal_watchdog_kick(void)\n{\n    if (kicks < 10u)\n"
        "        kicks++;\n    IWDG_KR = IWDG_RELOAD;\n}\n"))
    found = misra.firmware_violations(REPO / "generated" / "ankle-assist" / "scenario1" / "c", board)
    assert "15.6" in misra.required(found["flight"])


def test_a_file_cppcheck_cannot_parse_is_a_failure(tmp_path):
    (tmp_path / "balance.h").write_text("float balance_f(float x);\n")
    (tmp_path / "balance.c").write_text('#include "balance.h"\nfloat balance_f(float x) { return x +; }\n')
    with pytest.raises(misra.ToolFailure, match="could not analyse"):
        misra.violations(tmp_path)


def test_an_addon_that_did_not_run_is_a_failure(tmp_path, monkeypatch):
    """The canary's known violation must be reported; here the canary has none."""
    monkeypatch.setattr(misra, "CANARY", ("misra_canary.c", "int misra_canary(void);\n"))
    with pytest.raises(misra.ToolFailure, match="did not run"):
        misra.violations(C_DIRS[0])


def test_an_unknown_rule_counts_as_required():
    assert misra.category("99.9") == "required"
    assert misra.category("15.6") == "required" and misra.category("15.5") == "advisory"


@pytest.mark.parametrize("build", [[], ["-DBALANCE_DOUBLE"]], ids=["float", "double"])
@pytest.mark.parametrize("c_dir", C_DIRS, ids=lambda p: f"{p.parent.parent.name}/{p.parent.name}")
def test_clang_weverything_is_silent(c_dir, build):
    run = subprocess.run([*CLANG, *build, str(c_dir / "balance.c")], capture_output=True,
                         text=True)
    assert run.returncode == 0 and run.stderr == "", run.stderr
