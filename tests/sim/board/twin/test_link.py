"""The flight image, built from the STM32F405 board file, on the register-level twin: the
closed loop through the modelled registers, lockstep, the drivers, the faults, and the wrong
board files (issue 35)."""

import hashlib
import json
import multiprocessing
import struct
from dataclasses import replace

import numpy as np
import pytest

from codegen.firmware import build
from derive.designs import DEFAULT_DESIGN
from derive.imu import BURST, GYRO_LSB_PER_DPS
from derive.params import load
from derive.safety import SUPERVISOR_BIT, safety_constants
from sim.board.hil import hil
from sim.board.hil_faults import TWIN_FAULTS, Fault
from sim.board.twin.boards import WRONG_BOARDS, write_board
from sim.board.twin.link import TwinLink
from sim.loop.simulate import Setup, simulate, summary

from ....conftest import REPO

pytestmark = pytest.mark.toolchain

GENERATED = REPO / "generated" / DEFAULT_DESIGN / "scenario1"
PARAMS = load(REPO / "params" / "scenario1.toml")
ARM = int(safety_constants(PARAMS)["arm_samples"])


def _setup(duration: float = 10.0) -> Setup:
    return Setup(params=PARAMS, generated=GENERATED, duration=duration, theta0_deg=2.0)


@pytest.fixture(scope="module")
def filled(tmp_path_factory):
    folder = tmp_path_factory.mktemp("filled")
    return build(GENERATED, folder / "build", "flight", board=write_board(folder / "board"))


@pytest.fixture(scope="module")
def closed_loop(filled, tmp_path_factory):
    board = write_board(tmp_path_factory.mktemp("board"))
    return hil(_setup(), tmp_path_factory.mktemp("twin"), board=board, io="twin")


@pytest.mark.slow
def test_the_filled_in_board_balances_the_robot_10_s_through_the_registers(closed_loop):
    r = closed_loop
    assert not r["fell"] and r["steps"] == 1000 and r["overruns"] == 0
    twin = r["twin"]
    assert twin["touched"] == {"imu": True, "encoder": True, "motor": True}
    assert [x["why"] for x in twin["resets"]] == ["power-on"]
    assert twin["core_clock_hz"] == 168_000_000 and r["hello"]["core_clock_hz"] == 168_000_000
    # the board's commands are the host C's on the very inputs it read, bit for bit
    assert twin["commands_vs_host_c"] == {"compared_ticks": 1000, "differing_ticks": 0}
    # what the pins drive is the command within one PWM step (20 N / 4200), below it
    assert 0.0 < twin["max_abs_force_vs_command_n"] < 20.0 / 4200
    assert twin["imu_clock_violations"] == 0 and twin["servo_checksum_errors"] == 0


def _run(elf_dir: str, busy: int) -> str:
    """One 2000-tick closed loop beside `busy` spinning processes: the sha256 of its
    telemetry and of the plant's trajectory."""
    from pathlib import Path

    from codegen.firmware import Image

    spinners = [multiprocessing.Process(target=_spin, daemon=True) for _ in range(busy)]
    for p in spinners:
        p.start()
    try:
        elf = Path(elf_dir) / "balance.elf"
        image = Image(elf, elf.with_suffix(".bin"), elf.with_suffix(".hex"), 0, 0, 0, {},
                      "cortex-m4f", b"")
        link = TwinLink(image, PARAMS.Ts, arm_samples=ARM)
        result = simulate(replace(_setup(duration=(2001 - ARM) * PARAMS.Ts), runs=1, external=link))
        assert link.periods == 2000
        frames = json.dumps(link.telemetry, sort_keys=True, default=str).encode()
        plant = np.ascontiguousarray(np.column_stack([result.theta[:, 0], result.y[:, 0]])).tobytes()
        return hashlib.sha256(frames).hexdigest() + hashlib.sha256(plant).hexdigest()
    finally:
        for p in spinners:
            p.terminate()


def _spin() -> None:
    while True:
        pass


@pytest.mark.slow
def test_lockstep_the_same_2000_ticks_alone_and_beside_one_and_two_busy_loops(filled):
    digests = [_run(str(filled.elf.parent), busy) for busy in (0, 1, 2)]
    assert digests[0] == digests[1] == digests[2]


@pytest.fixture
def link(filled):
    return TwinLink(filled, PARAMS.Ts, arm_samples=ARM)


UPRIGHT = {name: 0 for name in BURST} | {"accel_z": 16384}


@pytest.mark.slow
def test_the_encoder_driver_reads_every_count_through_reversals_and_zero(link):
    """A random walk of the cart, reversing and crossing y = 0 (TIM2's count wraps to
    0xFFFFFFFF): the board's y is the count times ENCODER_M_PER_COUNT in float32, every tick."""
    rng = np.random.default_rng(35)
    count, edges, errors = 0, 0, 0
    for _ in range(2000):
        step = int(rng.integers(-1000, 1001))
        if abs(count + step) > 20_000:
            step = -step
        count += step
        edges += abs(step)
        reply = link.tick(UPRIGHT, count * 5e-5)
        errors += reply["y"] != np.float32(np.float32(count) * np.float32(5e-5))
    assert edges >= 1_000_000 and errors == 0


def test_the_pwm_duty_is_the_boards_command_over_its_full_scale(link):
    for _ in range(ARM + 5):
        reply = link.tick(UPRIGHT | {"accel_y": 300}, 0.1)
    timer = link.machine.blocks["TIM3"]
    arr, ccr = timer.regs[0x2C], timer.regs[0x34]
    assert arr == 2 * 42_000_000 // 20_000 - 1
    f = np.float32
    duty = min(f(abs(f(reply["u_c_board"]))) / f(20.0), f(1.0))
    assert ccr == int(f(duty) * f(arr + 1))
    assert timer.duty() == ccr / (arr + 1)
    assert reply["u_c"] == pytest.approx(np.sign(reply["u_c_board"]) * 20.0 * ccr / (arr + 1), rel=1e-12)
    assert reply["u_c"] == pytest.approx(reply["u_c_board"], abs=20.0 / (arr + 1))


def test_the_imu_driver_scales_the_gyro_as_the_datasheet_at_the_full_scale_it_configures(link):
    link.tick(UPRIGHT, 0.1)
    accel_g, gyro_dps = link.machine.imu.full_scales()
    assert (accel_g, gyro_dps) == (int(PARAMS.imu_accel_full_scale), int(PARAMS.imu_gyro_full_scale))
    reply = link.tick(UPRIGHT | {"gyro_x": 1000}, 0.1)
    per_count = np.float32(np.float32(np.pi / 180.0) / np.float32(GYRO_LSB_PER_DPS[gyro_dps]))
    assert reply["theta_dot"] == pytest.approx(1000 * float(per_count), rel=1e-6)


FAULT_AT = 1.0


@pytest.fixture(scope="module", params=sorted(TWIN_FAULTS))
def faulted(request, tmp_path_factory):
    at = 0.0 if request.param == "who-am-i" else FAULT_AT
    board = write_board(tmp_path_factory.mktemp("board"))
    out = hil(_setup(duration=2.0), tmp_path_factory.mktemp("twin"), board=board, io="twin",
              faults=(Fault(request.param, at),))
    return request.param, out


@pytest.mark.slow
def test_every_register_level_fault_ends_in_zero_commands_and_says_so(faulted):
    kind, r = faulted
    outcome = r["faults"][0]
    assert outcome["actuators_zero"], outcome
    if kind in ("main-loop-stuck", "tick-lost"):   # the IWDG resets the part: disarmed
        # stuck: the tick interrupt's deadman (main.c) zeroes the PWM and holds the servo;
        # a lost tick leaves only the IWDG's 51 ms (derive/safety.py DEADMAN_SAMPLES)
        assert outcome["samples_to_safe"] == (2 if kind == "main-loop-stuck" else 6), outcome
        assert "DISARMED" in outcome["status_bits"]
        assert [x["why"] for x in r["twin"]["resets"]] == ["power-on", "IWDG"]
        assert "WATCHDOG_RESET" in r["board_status_final"]  # RCC_CSR's IWDGRSTF, read at boot
    elif kind == "encoder-glitch":
        assert outcome["samples_to_safe"] <= 2 and "FAULT_ENCODER_JUMP" in outcome["status_bits"]
    elif kind == "who-am-i":
        assert outcome["samples_to_safe"] == 0 and r["max_command_before_arming"] == 0.0
        assert "DISARMED" in outcome["status_bits"]
    else:
        assert outcome["samples_to_safe"] <= 2 and "FRAME_LOST" in outcome["status_bits"]


@pytest.mark.parametrize("name", sorted(WRONG_BOARDS))
def test_each_wrong_board_file_throws_the_robot_over_or_trips_a_check(name, tmp_path):
    image = build(GENERATED, tmp_path / "build", "flight", board=write_board(tmp_path / "b", name))
    link = TwinLink(image, PARAMS.Ts, arm_samples=ARM, faults=())
    try:
        s = summary(simulate(replace(_setup(duration=3.0), runs=1, external=link)), 0, 2.0)
    except Exception as error:  # noqa: BLE001 (the twin's refusal is the outcome)
        assert "did not arm" in str(error)
        return
    disarmed = any(int(w) & SUPERVISOR_BIT["DISARMED"] for w in link.record["status"][1:])
    assert s["fell"] or disarmed


def test_thumb_block_lengths_count_32_bit_instructions_once():
    from sim.board.twin.core import thumb_lengths

    assert thumb_lengths(struct.pack("<HHH", 0x4770, 0xF000, 0xB800)) == 2  # bx lr; b.w


def test_coverage_maps_the_board_files_lines_to_its_functions(filled, link):
    """The line table of the ELF (its -g) against the blocks one boot entered: the drivers'
    start-up ran in full, the HIL link's request handling not at all."""
    from sim.board.twin.coverage import DRIVERS, coverage, functions

    board = next(p for p in filled.objects if p.startswith("hal_board"))
    source = filled.elf.parent.parent / "board" / board
    owner = functions(source.read_text())
    assert set(DRIVERS) <= set(owner.values())
    link.tick(UPRIGHT, 0.1)
    found = coverage(filled, source, [link.machine.core])
    for name in ("imu_init", "encoder_init", "motor_init", "usart_init"):
        assert found["functions"][name]["executed"] == found["functions"][name]["lines"], name
    assert found["functions"]["handle_request"]["executed"] == 0
    assert 0.0 < found["driver_share"] <= 1.0


def test_an_image_that_never_enables_the_fpu_is_refused_at_boot(filled, monkeypatch):
    """The twin's unicorn runs float code either way; the part would fault, so the twin
    checks that the start-up gave CP10 and CP11 full access (here: the write is lost)."""
    from sim.board.twin.core import Core, TwinFault

    write = Core._scs_write

    def lose_cpacr(self, uc, offset, size, value, data):  # noqa: ANN001
        if offset != 0xD88:
            write(self, uc, offset, size, value, data)

    monkeypatch.setattr(Core, "_scs_write", lose_cpacr)
    with pytest.raises(TwinFault, match="never gave the FPU full access"):
        TwinLink(filled, PARAMS.Ts, arm_samples=ARM)


def test_the_twin_needs_an_encoder_resolution(tmp_path):
    from derive.errors import UsageError

    setup = replace(_setup(duration=0.1), params=replace(PARAMS, encoder_resolution=0.0))
    with pytest.raises(UsageError, match="encoder_resolution"):
        hil(setup, tmp_path, io="twin")
