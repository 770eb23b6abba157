"""balance hil: the flight image under QEMU balancing the simulated robot, in lockstep."""

import json
import subprocess
import sys

import pytest

from derive.designs import DEFAULT_DESIGN, DESIGNS
from derive.params import load
from derive.safety import FALL_BIT
from sim.board.hil import AFTER_FALL_S, hil
from sim.loop.simulate import Setup

from ...conftest import REPO

pytestmark = pytest.mark.toolchain

PARAMS = REPO / "params" / "scenario1.toml"


@pytest.fixture(scope="module", params=DESIGNS)
def run(request, tmp_path_factory):
    setup = Setup(params=load(PARAMS), generated=REPO / "generated" / request.param / "scenario1",
                  duration=2.0)
    return {**hil(setup, tmp_path_factory.mktemp("hil")), "design": request.param}


def test_the_board_matches_the_host_simulation_exactly(run):
    """The controller is bit-exact and the plant exchange is float32 both ways."""
    assert run["max_abs_diff_vs_sim"] == 0.0 and run["first_differing_sample"] is None
    assert run["t_fall"] == run["sim_t_fall"]


def test_only_the_board_file_differs_from_the_flight_image(run):
    assert run["identical_objects"] == ["startup.o", "vectors.o", "main.o", "supervisor.o",
                                        "balance.o", "balance_imu.o", "balance_link.o", "link.o",
                                        "wck.o",
                                        "build_id.o", "params.o", "experiment.o"]
    assert run["differing_objects"] == ["hal_board.o (flight) / hal_sim.o (hil)"]
    assert run["linker_script_identical"]


def test_the_board_stands_or_falls_as_the_host_simulation_does(run):
    assert run["fell"] == (run["sim_t_fall"] is not None)
    if run["fell"]:
        assert run["steps"] == round((run["t_fall"] + AFTER_FALL_S) / 0.01)
    else:
        assert run["steps"] == 200
    if run["design"] == "paper":
        assert run["fell"] and 0.6 < run["t_fall"] < 0.8  # 0.72 s, as balance simulate
    if run["design"] == DEFAULT_DESIGN:
        assert not run["fell"]


def test_the_board_arms_before_it_drives(run):
    """Held still at 2 degrees, the board drives nothing for ARM_TIME_S, then arms."""
    assert run["arming_samples"] == 49 and run["max_command_before_arming"] == 0.0
    assert run["nan_commands"] == 0 and run["nonzero_commands_after_cut_off"] == 0


def test_a_fall_cuts_the_actuators_off(run):
    """Paper and corrected fall (theta) and the board cuts off; a design that stands is never
    cut off (ankle-assist under the MPU-6000 ends saturated in its limit cycle, no more)."""
    if run["fell"]:
        assert {"CUT_OFF", "FALL_TILT"} <= set(run["status_final"])
    else:
        assert set(run["status_final"]) <= {"TAU_SATURATED"}


def test_the_step_is_counted_on_the_board(run):
    """Measured 168-171 (paper), 307 (corrected), 270 (ankle-assist), 515 (gyro-lqg)
    instructions per step on the M4F, with the live parameter table."""
    assert 100 < run["instructions_per_step"] < 600


def test_hil_cli_json_and_a_bad_target(tmp_path):
    cmd = [sys.executable, "-m", "balance", "hil", "--params", str(PARAMS), "--duration", "0.5",
           "--json"]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert {"fell", "t_fall", "theta_final", "settling_time", "steps", "max_abs_diff_vs_sim",
            "instructions_per_step", "elf", "target"} <= set(out)
    assert out["steps"] == 50 and out["target"] == "cortex-m4f"
    bad = subprocess.run([*cmd, "--target", "cortex-a53"], capture_output=True, text=True,
                         cwd=REPO)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    neg = subprocess.run([*cmd[:-3], "--duration", "-1"], capture_output=True, text=True, cwd=REPO)
    assert neg.returncode == 2 and len(neg.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("target", ["cortex-m7", "cortex-m3", "cortex-m0"])
def test_the_loop_closes_on_every_target(tmp_path, target):
    setup = Setup(params=load(PARAMS), generated=REPO / "generated" / DEFAULT_DESIGN / "scenario1",
                  duration=1.0)
    r = hil(setup, tmp_path, target)
    assert r["target"] == target and r["steps"] == 100 and not r["fell"]
    assert r["max_abs_diff_vs_sim"] == 0.0
    # the image's generated filter ran on the IMU's counts: the C filter, compiled for the
    # target (soft float on the M0 and M3), against the Python one, bit for bit in the loop
    assert r["board_filters_imu"]


def test_a_tilt_fault_sends_the_filtered_tilt_not_the_counts(tmp_path):
    """nan and stuck are faults of the filtered tilt: with one, the frames carry the tilt."""
    from sim.board.hil import Fault

    setup = Setup(params=load(PARAMS), generated=REPO / "generated" / DEFAULT_DESIGN / "scenario1",
                  duration=0.5)
    r = hil(setup, tmp_path, faults=(Fault.parse("nan@0.2"),))
    assert not r["board_filters_imu"]


def _faulted(tmp_path, *faults, duration=3.0):
    from sim.board.hil import Fault

    setup = Setup(params=load(PARAMS), generated=REPO / "generated" / DEFAULT_DESIGN / "scenario1",
                  duration=duration)
    r = hil(setup, tmp_path, faults=tuple(Fault.parse(f) for f in faults))
    assert r["nan_commands"] == 0 and r["nonzero_commands_after_cut_off"] == 0
    assert r["max_abs_diff_vs_sim"] == 0.0  # bit-exact with the host up to the fault
    return r, r["faults"][0]


def test_lost_frames_zero_the_commands_and_the_board_recovers(tmp_path):
    r, f = _faulted(tmp_path, "lost@1.5")
    assert f["actuators_zero"] and f["samples_to_safe"] == 0 and "FRAME_LOST" in f["status_bits"]
    assert f["recovered"] and not f["cut_off"] and not r["fell"]


def test_frames_lost_beyond_the_limit_cut_off(tmp_path):
    r, f = _faulted(tmp_path, "lost@1.5", "lost@1.53")  # six in a row; the limit is five
    assert f["cut_off"] and "FAULT_SENSOR" in f["status_bits"]
    assert f["t_cut_off"] == pytest.approx(1.54)


def test_a_nan_tilt_zeroes_one_sample_and_the_board_recovers(tmp_path):
    r, f = _faulted(tmp_path, "nan@1.5")
    assert f["actuators_zero"] and f["samples_to_safe"] == 0 and "INPUT_NONFINITE" in f["status_bits"]
    assert f["recovered"] and not r["fell"]


def test_a_stuck_imu_is_caught_and_cut_off(tmp_path):
    r, f = _faulted(tmp_path, "stuck@1.0")
    assert f["cut_off"] and {"CUT_OFF", "FAULT_IMU_STUCK"} <= set(f["status_bits"])
    assert f["samples_to_safe"] == 50  # IMU_STUCK_TIME_S


def test_an_encoder_jump_cuts_off_at_once(tmp_path):
    r, f = _faulted(tmp_path, "encoder@1.0")
    assert f["cut_off"] and "FAULT_ENCODER_JUMP" in f["status_bits"] and f["samples_to_safe"] == 0


def test_a_late_frame_is_an_overrun_that_is_counted(tmp_path):
    r, f = _faulted(tmp_path, "late@1.0")
    assert f["status_bits"] == ["OVERRUN"] and f["overruns"] == 1 and r["overruns"] == 1
    assert not f["actuators_zero"] and f["recovered"] and not r["fell"]


def test_a_push_that_fells_the_robot_is_cut_off_at_the_fall(tmp_path):
    """The cart runs to its rail end under the push; the board sees it in its encoder."""
    r, f = _faulted(tmp_path, "push@1.0")
    assert r["fell"] and f["cut_off"] and FALL_BIT[r["fall_reason"]] in f["status_bits"]
    assert 0.0 <= f["t_cut_off"] - r["t_fall"] <= 0.02  # the board sees it within two samples


def test_bad_faults_and_tilts_are_one_line(tmp_path):
    for extra, words in ((["--fault", "smoke@1"], "KIND@T"), (["--fault", "lost@x"], "time"),
                         (["--fault", "lost@20"], "inside the run"), (["--theta0", "4"], "arms only")):
        done = subprocess.run([sys.executable, "-m", "balance", "hil", "--params", str(PARAMS),
                               *extra], capture_output=True, text=True, cwd=REPO)
        assert done.returncode == 2 and words in done.stderr
        assert len(done.stderr.strip().splitlines()) == 1


def test_a_loop_that_does_not_kick_the_watchdog_fails_hil(tmp_path, monkeypatch):
    import shutil

    from codegen import firmware
    from sim.board.hil import HilFailure

    src = tmp_path / "firmware_src"
    shutil.copytree(firmware.FIRMWARE_SRC, src)
    main = src / "main.c"
    main.write_text(main.read_text().replace("hal_watchdog_kick();", ""))
    monkeypatch.setattr(firmware, "FIRMWARE_SRC", src)
    monkeypatch.setattr(firmware, "BOARD_SIM", src / "hal_sim.c")
    setup = Setup(params=load(PARAMS), generated=REPO / "generated" / DEFAULT_DESIGN / "scenario1",
                  duration=0.5)
    with pytest.raises(HilFailure, match=r"QEMU ended \(status 1\) at step 0:"):  # the first pass
        hil(setup, tmp_path / "build")


def test_no_pass_the_design_allows_outlasts_the_watchdog():
    """A bench HIL pass waits LINK_WAIT_TICKS for its sensor frame and a tick for the servo's
    reply; with its own work it stays inside the IWDG's time, and a file whose sample time
    would not is refused at generate (issue 35: the watchdog would reset the board)."""
    from derive.contract import LINK_WAIT_TICKS
    from derive.errors import UserError
    from derive.safety import WATCHDOG_TIME_S, check_watchdog, safety_constants

    p = load(PARAMS)
    assert (LINK_WAIT_TICKS + 2) * p.Ts <= WATCHDOG_TIME_S
    assert safety_constants(p)["watchdog_ms"] == 50
    with pytest.raises(UserError, match="longer than the 50 ms watchdog"):
        check_watchdog(WATCHDOG_TIME_S / (LINK_WAIT_TICKS + 1))
