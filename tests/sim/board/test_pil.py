"""Processor in the loop under QEMU: real cross compiler, real emulator (no skipping)."""

import tempfile
from pathlib import Path

import numpy as np
import pytest

from codegen.firmware import TARGETS, build, controller_functions, double_precision_routines
from sim.board.pil import PilFailure, _run_qemu, pil

from ...conftest import REPO

pytestmark = pytest.mark.toolchain

GENERATED = REPO / "generated" / "paper" / "scenario1"
# The instruction count is deterministic; the bounds are issue 12's goals (measured 156.1,
# 236.5 and 262.5 on scenario 1, counting every routine balance_step calls). The PIL output against float64
# Python is bounded at 5x the measured max |difference| (1.05e-5, 6.1e-5, 5.3e-5).
# The live parameter table costs each step its loads, and the paper and corrected designs the
# division by 1 - lam (k1 + k2 K_e) that CasADi folded while k1 and k2 were constants:
# measured 171 (paper, 158 before the table), 251 (corrected) and 270 (ankle-assist, 259).
INSTRUCTION_GOAL = {"paper/scenario1": 180, "corrected/scenario1": 300, "ankle-assist/scenario1": 300}
PYTHON_TOLERANCE = {"paper/scenario1": 5e-5, "corrected/scenario1": 3e-4, "ankle-assist/scenario1": 2.7e-4}


@pytest.fixture(scope="module", params=list(INSTRUCTION_GOAL))
def report(request, tmp_path_factory):
    out = pil(REPO / "generated" / request.param, 0.10045, tmp_path_factory.mktemp("pil"))
    return {**out, "folder": request.param}


def test_target_is_bit_exact_with_host_build(report):
    assert report["bit_exact_vs_host"] and report["max_abs_diff_vs_host"] == 0.0


def test_target_matches_python_within_float_tolerance(report):
    assert report["max_abs_diff_vs_python"] < PYTHON_TOLERANCE[report["folder"]]


def test_no_double_precision_soft_float(report):
    assert report["double_precision_routines"] == []


def test_measured_goals(report):
    assert 0 < report["instructions_per_step"] <= INSTRUCTION_GOAL[report["folder"]]
    assert report["controller_flash_bytes"] <= 2048
    assert report["param_table_flash_bytes"] <= 1024
    assert report["state_bytes"] <= 128


def test_every_scenario_flight_image_builds(tmp_path):
    for stem in ("paper/scenario1", "paper/scenario2", "paper/scenario3", "paper/scenario4",
                 "corrected/scenario1",
                 "ankle-assist/scenario4"):
        image = build(REPO / "generated" / stem, tmp_path / stem)
        assert image.bin.stat().st_size > 0 and image.hex.read_text().startswith(":")
        assert double_precision_routines(image.elf) == []


def test_a_failing_image_ends_with_a_status_not_a_hang(tmp_path):
    image = build(GENERATED, tmp_path, "pil")
    with tempfile.TemporaryDirectory() as empty, pytest.raises(PilFailure, match="exit status"):
        _run_qemu(image, Path(empty), [])  # no pil_in.bin: main returns 2


def test_instruction_count_is_repeatable(report, tmp_path):
    from sim.board.pil import instructions_per_step
    from sim.loop.sil import input_sequence

    image = build(REPO / "generated" / report["folder"], tmp_path, "pil")
    again = instructions_per_step(image, input_sequence(0.10045)[:100], tmp_path)
    assert again == report["instructions_per_step"]
    assert np.isfinite(again)


# Every target, ankle-assist scenario 1: the PIL output is bit-exact with the host build on
# each (soft-float included), and the instructions per step count the routines balance_step
# calls (on the 2 s input sequence). Measured about 270, 269, 4334 and 8534 with the live
# parameter table (262, 261, 4145 and 7950 before it); the bounds are those plus 5 %.
TARGET_INSTRUCTIONS = {"cortex-m4f": 284, "cortex-m7": 283, "cortex-m3": 4550, "cortex-m0": 8960}
ANKLE = REPO / "generated" / "ankle-assist" / "scenario1"


@pytest.fixture(scope="module", params=list(TARGETS))
def on_target(request, tmp_path_factory):
    out = pil(ANKLE, 0.10045, tmp_path_factory.mktemp("pil"), duration=2.0,
              target_name=request.param)
    return {**out, "name": request.param}


def test_targets_cover_the_issue():
    assert set(TARGETS) == {"cortex-m4f", "cortex-m7", "cortex-m3", "cortex-m0"}
    assert set(TARGET_INSTRUCTIONS) == set(TARGETS)


def test_every_target_is_bit_exact_with_the_host(on_target):
    assert on_target["bit_exact_vs_host"], on_target["name"]
    assert on_target["machine"] == TARGETS[on_target["name"]].machine


def test_the_boards_tilt_filter_is_bit_exact_with_the_python_one_on_every_target(on_target):
    """c/balance_imu.c on the target (soft float on the M0 and M3) against python/balance_imu.py,
    every tilt and rate bit for bit, the edge cases of its counts included."""
    imu = on_target["imu_filter"]
    assert imu["bit_exact_vs_python"] and imu["steps"] == 1005, on_target["name"]
    assert 0 < imu["instructions_per_step"] < on_target["instructions_per_step"]


def test_a_changed_filter_bit_is_caught(tmp_path, monkeypatch):
    """The comparison can fail: a Python filter one ulp off in its blend is not bit-exact."""
    from codegen.outputs import Generated
    from sim.board import pil as pil_module

    real = Generated.imu_module

    def skewed(self):  # noqa: ANN001, ANN202
        module = real(self)
        monkeypatch.setattr(module, "BLEND", np.nextafter(module.BLEND, np.float32(0)))
        return module

    monkeypatch.setattr(Generated, "imu_module", skewed)
    assert not pil_module.imu_pil(ANKLE, tmp_path)["bit_exact_vs_python"]


def test_every_target_counts_its_instructions(on_target):
    assert 0 < on_target["instructions_per_step"] <= TARGET_INSTRUCTIONS[on_target["name"]]


def test_no_target_links_double_precision_routines(on_target):
    assert on_target["double_precision_routines"] == []


def test_fpu_less_targets_count_their_soft_float_routines(tmp_path):
    for name in ("cortex-m3", "cortex-m0"):
        called = controller_functions(build(ANKLE, tmp_path / name, "flight", name))
        assert {"__aeabi_fmul", "__aeabi_fcmplt"} <= set(called), name
    assert set(controller_functions(build(ANKLE, tmp_path / "m4f", "flight"))) == {
        "balance_step", "balance_init"}
