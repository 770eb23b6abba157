"""balance hil --io uart: the flight image with the STM32F405 board file under QEMU, the host
on its USART1 (link frames) and USART2 (the wCK ankle servo), in lockstep."""

import re
from dataclasses import replace

import numpy as np
import pytest

from codegen.firmware import BOARD_START, build
from derive.params import load
from sim.hil import AFTER_FALL_S, Fault, hil
from sim.hil_uart import BOARD_SERVO, wck_checksum, wck_commands
from sim.log import read_log
from sim.simulate import Setup, simulate
from sim.telemetry import COLUMNS

from ..conftest import REPO

pytestmark = pytest.mark.toolchain


def _setup(design: str, scenario: str = "scenario1", duration: float = 2.0) -> Setup:
    return Setup(params=load(REPO / "params" / f"{scenario}.toml"),
                 generated=REPO / "generated" / design / scenario, duration=duration)


@pytest.fixture(scope="module", params=[("ankle-assist", f"scenario{i}") for i in (1, 2, 3, 4)]
                + [("paper", "scenario1"), ("corrected", "scenario1")])
def run(request, tmp_path_factory):
    design, scenario = request.param
    log = tmp_path_factory.mktemp("log") / "telemetry.csv"
    out = hil(_setup(design, scenario), tmp_path_factory.mktemp("uart"), io="uart", log=log)
    return {**out, "design": design, "scenario": scenario, "log_path": log}


def test_the_board_over_its_uart_matches_the_host_simulation_exactly(run):
    assert run["max_abs_diff_vs_sim"] == 0.0 and run["first_differing_sample"] is None
    assert run["t_fall"] == run["sim_t_fall"]
    assert run["fell"] == (run["design"] != "ankle-assist")  # ankle-assist stands in all four


def test_the_handshake_names_the_image_and_the_emulated_clock(run):
    """QEMU leaves RCC unimplemented: HSERDY and PLLRDY never rise, and the board says so."""
    hello = run["hello"]
    assert hello["build_id"] == run["build_id"]
    assert hello["board_status"] == ["HSE_FAILED", "PLL_FAILED", "SENSORS_FROM_LINK"]
    assert hello["core_clock_hz"] == 16_000_000


def test_a_clean_run_has_no_link_or_servo_fault(run):
    counters = run["link_counters"]
    assert all(counters[k] == 0 for k in ("frames_bad", "frames_duplicate", "frames_lost",
                                          "servo_missing", "servo_bad", "host_frames_bad",
                                          "servo_checksum_errors"))


def test_the_servo_bus_carries_the_commanded_torque(run):
    """Every tick one wCK position command, the count of theta + tau / stiffness."""
    assert run["servo_commands"] == run["steps"] + run["arming_samples"]
    assert run["servo_positions_match"]


def test_the_telemetry_log_is_the_simulated_run(run):
    """The log's columns are the run log's (balance simulate --log) and the series': the
    measured inputs as float32 on the wire, the commands bit for bit."""
    setup = _setup(run["design"], run["scenario"])
    host = simulate(replace(setup, controller="c", after_fall=AFTER_FALL_S))
    log = read_log(run["log_path"], extra=COLUMNS)
    n = run["compared_samples"]
    f32 = np.float32
    assert np.array_equal(log["theta"][:n], host.theta_measured[:n, 0].astype(f32))
    assert np.array_equal(log["y"][:n], host.y_measured[:n, 0].astype(f32))
    for name in ("u_c", "tau", "y_ref", "v"):
        assert np.array_equal(log[name][:n], getattr(host, name)[:n, 0].astype(f32)), name
    assert np.allclose(log["t"][:n], host.t[:n], rtol=0, atol=1e-12)
    assert np.array_equal(log["k_x1"][:n], host.gains[:n, 0, 0].astype(f32))


@pytest.fixture(scope="module")
def faulted(tmp_path_factory):
    setup = _setup("ankle-assist")
    return {kind: hil(setup, tmp_path_factory.mktemp(kind), io="uart",
                      faults=(Fault.parse(f"{kind}@1.0"),))
            for kind in ("corrupt", "drop", "duplicate", "servo-silent", "servo-bad")}


@pytest.mark.parametrize(("kind", "counter"), [("corrupt", "frames_bad"), ("drop", "frames_lost"),
                                               ("duplicate", "frames_duplicate")])
def test_a_frame_fault_is_counted_and_the_supervisor_takes_over(faulted, kind, counter):
    """Each fault costs the board that tick's sensor frame: it counts it, flags FRAME_LOST,
    commands nothing that tick, and goes on standing."""
    run = faulted[kind]
    counters = run["link_counters"]
    assert counters[counter] == 1
    assert counters["frames_lost"] == 1  # the tick's own frame never arrived whole
    outcome = run["faults"][0]
    assert "FRAME_LOST" in outcome["status_bits"] and outcome["samples_to_safe"] == 0
    assert outcome["recovered"] and not run["fell"]
    assert run["max_abs_diff_vs_sim"] == 0.0  # compared up to the fault


@pytest.mark.parametrize(("kind", "counter"), [("servo-silent", "servo_missing"),
                                               ("servo-bad", "servo_bad")])
def test_a_servo_fault_is_counted(faulted, kind, counter):
    run = faulted[kind]
    assert run["link_counters"][counter] == 1 and not run["fell"]
    other = {"servo_missing", "servo_bad"} - {counter}
    assert run["link_counters"][other.pop()] == 0


def test_the_semihosting_only_fault_is_refused_over_the_uart(tmp_path):
    from derive.errors import UsageError

    with pytest.raises(UsageError, match="not with --io uart"):
        hil(_setup("ankle-assist"), tmp_path, io="uart", faults=(Fault.parse("late@1"),))


def test_the_host_servo_uses_the_board_files_constants():
    text = BOARD_START.read_text()
    for name, value in BOARD_SERVO.items():
        found = re.search(rf"#define {name} ([0-9.]+)", text)
        assert found and float(found.group(1)) == value, name


def test_wck_commands_are_parsed_and_checksums_checked():
    good = bytes([0xFF, 0x03, 0x80 & 0x7F, wck_checksum(bytes([0x03, 0x00]))])
    assert wck_commands(good) == ([(0, 3, 0)], 0)
    assert wck_commands(good[:3] + bytes([good[3] ^ 1]))[1] == 1


def test_two_builds_of_one_tree_have_one_build_id_and_a_changed_gain_another(tmp_path):
    import shutil

    from codegen.generate import generate_params

    folder = REPO / "generated" / "ankle-assist" / "scenario1"
    a = build(folder, tmp_path / "a")
    b = build(folder, tmp_path / "b")
    assert a.build_id == b.build_id and a.bin.read_bytes() == b.bin.read_bytes()
    text = (REPO / "params" / "scenario1.toml").read_text()
    (tmp_path / "scenario1.toml").write_text(text.replace("Gamma_r = 10.0", "Gamma_r = 12.0"))
    changed = load(tmp_path / "scenario1.toml")
    assert changed.Gamma_r == 12.0
    shutil.copytree(REPO / "generated" / "program", tmp_path / "gen" / "program")
    (new,) = generate_params([changed], tmp_path / "gen", ("ankle-assist",))
    c = build(new, tmp_path / "c")
    assert c.build_id != a.build_id
    note = c.elf.read_bytes()
    assert c.build_id in note and a.build_id not in note


def test_uart_hil_needs_a_target_with_board_support(tmp_path):
    from derive.errors import UsageError

    with pytest.raises(UsageError, match="no board support"):
        hil(_setup("ankle-assist"), tmp_path, target_name="cortex-m3", io="uart")


def test_the_board_arms_only_after_the_hil_request_and_never_takes_it_armed(run):
    assert run["arming_samples"] == 49 and run["max_command_before_arming"] == 0.0
    assert run["nan_commands"] == 0 and run["nonzero_commands_after_cut_off"] == 0
    if run["fell"]:
        assert {"CUT_OFF", "FALL_TILT"} <= set(run["status_final"])
