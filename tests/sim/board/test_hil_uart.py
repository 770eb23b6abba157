"""balance hil --io uart: the flight image with the STM32F405 board file under QEMU, the host
on its USART1 (link frames) and USART2 (the wCK ankle servo), in lockstep."""

import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from codegen.firmware import BOARD_START, build
from codegen.outputs import record_of
from derive.designs import DEFAULT_DESIGN, DESIGNS
from derive.params import load
from sim.board.hil import AFTER_FALL_S, Fault, hil
from sim.board.hil_uart import BOARD_SERVO, wck_checksum, wck_commands
from sim.board.telemetry import COLUMNS
from sim.ident.log import read_log
from sim.loop.simulate import Setup, simulate

from ...conftest import REPO, free_port, qemu_board

pytestmark = pytest.mark.toolchain


def _setup(design: str, scenario: str = "scenario1", duration: float = 2.0) -> Setup:
    return Setup(params=load(REPO / "params" / f"{scenario}.toml"),
                 generated=REPO / "generated" / design / scenario, duration=duration)


@pytest.fixture(scope="module", params=[(DEFAULT_DESIGN, f"scenario{i}") for i in (1, 2, 3, 4)]
                + [(d, "scenario1") for d in DESIGNS if d != DEFAULT_DESIGN])
def run(request, tmp_path_factory):
    design, scenario = request.param
    log = tmp_path_factory.mktemp("log") / "telemetry.csv"
    out = hil(_setup(design, scenario), tmp_path_factory.mktemp("uart"), io="uart", log=log)
    return {**out, "design": design, "scenario": scenario, "log_path": log}


def test_the_board_over_its_uart_matches_the_host_simulation_exactly(run):
    assert run["max_abs_diff_vs_sim"] == 0.0 and run["first_differing_sample"] is None
    assert run["t_fall"] == run["sim_t_fall"]
    assert run["design"] != DEFAULT_DESIGN or not run["fell"]  # the default stands in all four


def test_the_board_filters_the_tilt_from_the_imus_burst_itself(run):
    """Under the MPU-6000 the host sends the IMU's burst read (sensors_imu frames) and the
    board's own IMU path filters it, the arming ticks included; the exact match above is then
    the generated C filter against the Python one, in the loop."""
    assert run["sensor_frames"] == "sensors_imu"


def test_a_board_file_with_its_imu_sign_negated_falls_in_the_uart_hil(tmp_path):
    """The tilt negated in the board file's IMU path (issue 35): the board reads its own
    burst through that path, so the robot falls where the host's run stands."""
    board = tmp_path / "hal_board.c"
    text = BOARD_START.read_text()
    assert text.count("#define IMU_SIGN 1.0f") == 1
    board.write_text(text.replace("#define IMU_SIGN 1.0f", "#define IMU_SIGN -1.0f"))
    out = hil(_setup(DEFAULT_DESIGN), tmp_path / "uart", io="uart", board=board)
    assert out["sensor_frames"] == "sensors_imu"
    assert out["fell"] and out["sim_t_fall"] is None
    assert out["first_differing_sample"] is not None and out["max_abs_diff_vs_sim"] > 0.1


def test_the_handshake_names_the_image_and_the_emulated_clock(run):
    """QEMU leaves RCC unimplemented: HSERDY and PLLRDY never rise, and the board says so."""
    hello = run["hello"]
    assert hello["build_id"] == run["build_id"]
    # the hello of the boot into lockstep: before any servo command, so no SERVO_SILENT
    assert set(hello["board_status"]) == {"HSE_FAILED", "PLL_FAILED", "SENSORS_FROM_LINK",
                                          "LOCKSTEP"}
    assert hello["core_clock_hz"] == 16_000_000


def test_a_clean_run_has_no_link_or_servo_fault(run):
    counters = run["link_counters"]
    assert all(counters[k] == 0 for k in ("frames_bad", "frames_duplicate", "frames_lost",
                                          "servo_missing", "servo_bad", "host_frames_bad",
                                          "servo_checksum_errors", "overruns"))
    assert run["overruns"] == 0


def test_the_servo_bus_carries_the_commanded_torque(run):
    """Every tick one wCK position command, the count of theta + tau / stiffness."""
    assert run["servo_commands"] == run["steps"] + run["arming_samples"]
    assert run["servo_positions_match"]


def test_the_telemetry_log_is_the_simulated_run(run):
    """The log's columns are the run log's (balance simulate --log) and the series': the
    measured inputs as float32 on the wire, the commands bit for bit."""
    setup = _setup(run["design"], run["scenario"])
    # the host's filter runs over the arming ticks too, as the board's did (sim/board/hil.py)
    host = simulate(replace(setup, controller="c", after_fall=AFTER_FALL_S,
                            imu_preroll=run["arming_samples"]))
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
    setup = _setup(DEFAULT_DESIGN)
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
    assert "OVERRUN" not in outcome["status_bits"] and counters["overruns"] == 0
    assert outcome["recovered"] and not run["fell"]
    assert run["max_abs_diff_vs_sim"] == 0.0  # compared up to the fault


@pytest.mark.parametrize(("kind", "counter"), [("servo-silent", "servo_missing"),
                                               ("servo-bad", "servo_bad")])
def test_a_servo_fault_is_counted(faulted, kind, counter):
    run = faulted[kind]
    assert run["link_counters"][counter] == 1 and not run["fell"]
    assert run["link_counters"]["overruns"] == 0  # the board does not wait for a reply that is not coming
    other = {"servo_missing", "servo_bad"} - {counter}
    assert run["link_counters"][other.pop()] == 0


def test_a_run_beside_two_busy_processes_is_the_run_alone_byte_for_byte(tmp_path):
    """Lockstep keeps the host's speed from the board: a run with a lost frame and a silent
    servo, once alone and once beside two processes that keep both cores busy, gives the same
    telemetry log and the same outcomes, the board's ticks and overruns included."""
    setup = _setup(DEFAULT_DESIGN, duration=1.5)
    faults = (Fault.parse("drop@0.5"), Fault.parse("servo-silent@0.7"))

    def run(name: str) -> dict:
        return hil(setup, tmp_path / name, io="uart", faults=faults, log=tmp_path / f"{name}.csv")

    alone = run("alone")
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        loaded = run("loaded")
    finally:
        for proc in busy:
            proc.kill()
            proc.wait()
    assert (tmp_path / "alone.csv").read_bytes() == (tmp_path / "loaded.csv").read_bytes()
    where = {"wall_s", "log", "elf", "flight_elf"}  # the run's time and its paths
    assert {k: v for k, v in alone.items() if k not in where} == \
        {k: v for k, v in loaded.items() if k not in where}
    assert alone["link_counters"]["frames_lost"] == 1 and alone["link_counters"]["servo_missing"] == 1


def test_the_bounded_hil_request_costs_a_silent_host_link_wait_ticks_a_frame(tmp_path):
    """The plain HIL request, a real board's on the bench: the board waits for each sensor
    frame up to BALANCE_LINK_WAIT_TICKS ticks, then for the servo's reply up to one more, and
    goes on without them. A host that sends nothing after the request is one whose timing
    cannot matter: every tick of the board's is then its own."""
    import os
    import time

    from derive.contract import LINK_REQUEST, LINK_WAIT_TICKS
    from derive.safety import SUPERVISOR_BIT
    from sim.board.hil_uart import BOARD_BIT, start_board
    from sim.board.link import Receiver, encode

    def taken(f) -> bool:  # noqa: ANN001
        return f.kind == "hello" and bool(f.values["board_status"] & BOARD_BIT["SENSORS_FROM_LINK"])

    image = build(_folder_of(DEFAULT_DESIGN), tmp_path / "fw")
    proc, link, servo = start_board(image, tmp_path)
    receiver, frames = Receiver(), []
    try:
        deadline = time.monotonic() + 60
        while not any(f.kind == "hello" for f in frames) and time.monotonic() < deadline:
            frames += receiver.feed(link.read_available(0.1))
        os.write(link.tx, encode("request", 0, what=LINK_REQUEST["hil"]))
        while time.monotonic() < deadline:
            hello = next((i for i, f in enumerate(frames) if taken(f)), None)
            if hello is not None and sum(f.kind == "telemetry" for f in frames[hello:]) >= 7:
                break
            frames += receiver.feed(link.read_available(0.1))
    finally:
        proc.kill()
        proc.wait()
        link.close()
        servo.close()
    assert hello is not None and not frames[hello].values["board_status"] & BOARD_BIT["LOCKSTEP"]
    waited = [f.values for f in frames[hello:] if f.kind == "telemetry"][2:]
    assert len(waited) >= 5
    for before, after in zip(waited, waited[1:], strict=False):
        assert after["tick"] - before["tick"] == LINK_WAIT_TICKS + 1
        assert after["overruns"] == before["overruns"] + 1
        assert after["servo_missing"] == before["servo_missing"] + 1
        assert after["status"] & SUPERVISOR_BIT["DISARMED"]


def test_a_board_file_without_the_lockstep_request_is_named_not_run(tmp_path):
    """A board file made before lockstep answers the request with a plain hello: the host
    stops at the handshake and says where the lockstep request lives."""
    from sim.board.hil_uart import UartFailure

    old = tmp_path / "hal_board.c"
    text = BOARD_START.read_text()
    assert "(request.what == BALANCE_LINK_REQUEST_HIL_LOCKSTEP)" in text
    old.write_text(text.replace("(request.what == BALANCE_LINK_REQUEST_HIL_LOCKSTEP)", "false"))
    with pytest.raises(UartFailure, match="did not take the lockstep request .* older than it"):
        hil(_setup(DEFAULT_DESIGN, duration=0.2), tmp_path / "run", io="uart", board=old)
    left = subprocess.run(["pgrep", "-f", str(tmp_path / "run")], capture_output=True, text=True)
    assert left.stdout == "", "a QEMU was left running"


def _left_in(folder) -> list[int]:
    """Processes whose working folder is inside `folder` (QEMU runs in the run's own)."""
    import os

    left = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            if os.readlink(f"/proc/{pid}/cwd").startswith(str(folder)):
                left.append(int(pid))
        except OSError:
            continue
    return left


def test_a_board_that_never_says_hello_is_one_line_exit_2_and_leaves_no_qemu(tmp_path):
    """The generic start has no link: the host says so, with the hint, and ends QEMU."""
    from codegen.firmware import BOARD_GENERIC

    generic = tmp_path / "generic.c"
    generic.write_text(BOARD_GENERIC.read_text())
    run = subprocess.run([sys.executable, "-m", "balance", "hil", "--io", "uart", "--params",
                          str(REPO / "params" / "scenario1.toml"), "--board", str(generic),
                          "--duration", "0.5"], capture_output=True, text=True, cwd=REPO,
                         env={**__import__("os").environ, "TMPDIR": str(tmp_path)})
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert "no boot hello" in run.stderr and "--init-board" in run.stderr
    assert _left_in(tmp_path) == []


def test_ctrl_c_is_one_line_and_ends_every_process_it_started(tmp_path):
    import os
    import signal
    import time

    # a pytest-xdist worker ignores SIGINT, and a child inherits that: Ctrl-C is the
    # terminal's default disposition, so the command under test gets it back
    proc = subprocess.Popen([sys.executable, "-m", "balance", "hil", "--io", "uart", "--params",
                             str(REPO / "params" / "scenario1.toml"), "--duration", "60"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
                            env={**os.environ, "TMPDIR": str(tmp_path)},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    while not any("qemu" in Path(f"/proc/{pid}/cmdline").read_text(errors="replace")
                  for pid in _left_in(tmp_path)):
        assert time.monotonic() < deadline and proc.poll() is None, "QEMU never started"
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and err.strip().splitlines() == [
        "balance hil: interrupted (Ctrl-C); nothing was half-written"], err
    assert _left_in(tmp_path) == []


def test_the_semihosting_only_fault_is_refused_over_the_uart(tmp_path):
    from derive.errors import UsageError

    with pytest.raises(UsageError, match="not with --io uart"):
        hil(_setup(DEFAULT_DESIGN), tmp_path, io="uart", faults=(Fault.parse("late@1"),))


def test_the_host_servo_answers_as_the_board_file_says_its_servo_does(tmp_path):
    """A user's servo ID and centre count (issue 35 section 4): the host takes them from the
    board file, so the run matches; the board's commands against the shipped numbers would not."""
    from sim.board.hil_uart import board_servo

    mine = tmp_path / "hal_board.c"
    text = BOARD_START.read_text()
    for old, new in (("#define SERVO_ID 0u", "#define SERVO_ID 5u"),
                     ("#define SERVO_CENTRE_COUNT 127u", "#define SERVO_CENTRE_COUNT 120u")):
        assert text.count(old) == 1
        text = text.replace(old, new)
    mine.write_text(text)
    assert board_servo(mine)["SERVO_ID"] == 5 and board_servo(mine)["SERVO_CENTRE_COUNT"] == 120
    out = hil(_setup(DEFAULT_DESIGN, duration=0.5), tmp_path / "run", io="uart", board=mine)
    assert out["servo_positions_match"] and out["link_counters"]["servo_missing"] == 0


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

    folder = REPO / "generated" / DEFAULT_DESIGN / "scenario1"
    a = build(folder, tmp_path / "a")
    b = build(folder, tmp_path / "b")
    assert a.build_id == b.build_id and a.bin.read_bytes() == b.bin.read_bytes()
    text = (REPO / "params" / "scenario1.toml").read_text()
    (tmp_path / "scenario1.toml").write_text(text.replace("Gamma_r = 10.0", "Gamma_r = 12.0"))
    changed = load(tmp_path / "scenario1.toml")
    assert changed.Gamma_r == 12.0
    shutil.copytree(REPO / "generated" / "program", tmp_path / "gen" / "program")
    (new,) = generate_params([changed], tmp_path / "gen", (DEFAULT_DESIGN,))
    c = build(new, tmp_path / "c")
    assert c.build_id != a.build_id
    note = c.elf.read_bytes()
    assert c.build_id in note and a.build_id not in note


def test_uart_hil_needs_a_target_with_board_support(tmp_path):
    from derive.errors import UsageError

    with pytest.raises(UsageError, match="no board support"):
        hil(_setup(DEFAULT_DESIGN), tmp_path, target_name="cortex-m3", io="uart")


def test_the_board_arms_only_after_the_hil_request_and_never_takes_it_armed(run):
    assert run["arming_samples"] == 49 and run["max_command_before_arming"] == 0.0
    assert run["nan_commands"] == 0 and run["nonzero_commands_after_cut_off"] == 0
    if run["fell"]:
        assert {"CUT_OFF", "FALL_TILT"} <= set(run["status_final"])


@pytest.fixture(scope="module")
def retuned(tmp_path_factory):
    from sim.board.hil_uart import ParamWrite

    writes = (ParamWrite(1.0, "k1_a", 75.0), ParamWrite(1.5, "k2_a", 100.0),
              ParamWrite(2.0, "k2_a", 14.0, bad_crc=True), ParamWrite(2.2, "Gamma_r", 20.0))
    return hil(_setup("ankle-assist", duration=3.0), tmp_path_factory.mktemp("params"),
               io="uart", param_writes=writes)


def test_a_live_gain_change_swaps_at_one_tick_and_the_loop_keeps_standing(retuned):
    """The write with sample 100's frame is staged during tick 100 and swapped in whole at
    the start of tick 101; the host's C, swapped at the same sample, is matched bit for bit
    over the whole run."""
    first, _, _, last = retuned["param_writes"]
    assert first["result"] == "staged" and first["swap_sample"] == 101
    assert first["crc_before_swap"] != first["crc_after_swap"]
    assert last["result"] == "staged" and last["swap_sample"] == 221
    assert not retuned["fell"] and retuned["compared_samples"] == 300
    assert retuned["max_abs_diff_vs_sim"] == 0.0


def test_an_out_of_bounds_value_and_a_bad_table_crc_are_refused_and_reported(retuned):
    _, bounds, crc, _ = retuned["param_writes"]
    assert (bounds["result"], crc["result"]) == ("out_of_bounds", "bad_crc")
    assert bounds["swap_sample"] is None and crc["swap_sample"] is None
    assert retuned["link_counters"]["params_refused"] == 2


def test_the_gain_change_matters(tmp_path):
    """The retuned host run leaves the default one: the swapped gain is live."""
    from sim.loop.simulate import RetunedC

    setup = _setup("ankle-assist", duration=3.0)
    default = simulate(replace(setup, controller="c"))
    tuned = simulate(replace(setup, external=RetunedC(setup.generated, [(101, "k1_a", 75.0)])))
    assert np.array_equal(default.tau[:101], tuned.tau[:101])
    assert np.abs(default.tau[101:] - tuned.tau[101:]).max() > 1e-3


@pytest.mark.parametrize("design, name, factor", [("gyro-lqg", "tau_max", 0.9),
                                                  ("ankle-assist", "k1_a", 1.1)])
def test_balance_param_reads_writes_and_refuses(design, name, factor, tmp_path):
    """`balance param` against the flight image under QEMU on a TCP chardev: a read, a
    write the board stages, a write outside the bounds (refused on the host), and for
    ankle-assist, whose loop at scenario 1's [hardware] and MPU-6000 is not stable, a write
    the host refuses for that."""
    import time

    from ...balance.test_cli import _balance

    image = build(_folder_of(design), tmp_path / "fw")
    port = free_port()
    proc = qemu_board(image.elf, port)
    url = f"socket://127.0.0.1:{port}"
    common = ("--port", url, "--params", str(REPO / "params" / "scenario1.toml"), "--design", design)
    try:
        time.sleep(0.5)
        got = _balance("param", "get", name, *common, "--json")
        assert got.returncode == 0, got.stderr
        row = __import__("json").loads(got.stdout)
        assert row["result"] == "read"
        value = row["value"] * factor
        wrote = _balance("param", "set", f"{name}={value}", *common)
        if design == "gyro-lqg":
            assert wrote.returncode == 0 and "staged" in wrote.stdout, wrote.stderr
        else:
            assert wrote.returncode == 2 and "is not stable" in wrote.stderr
        outside = _balance("param", "set", f"{name}={row['hi'] * 3}", *common)
        assert outside.returncode == 2 and "outside" in outside.stderr
        other = _balance("param", "get", name, "--port", url, "--params",
                         str(REPO / "params" / "scenario2.toml"), "--design", design)
        assert other.returncode == 2 and "not this checkout's" in other.stderr
    finally:
        proc.kill()
        proc.wait()


def _folder_of(design: str):
    return REPO / "generated" / design / "scenario1"


def test_balance_telemetry_reads_a_board_and_plot_log_draws_it(tmp_path):
    """`balance telemetry` on the flight image under QEMU (a TCP chardev): the hello's build
    ID is the image's and every frame decodes; `balance plot-log` draws a HIL log."""
    import json
    import time

    from ...balance.test_cli import _balance

    log = tmp_path / "telemetry.csv"
    hil(_setup(DEFAULT_DESIGN, duration=1.0), tmp_path / "hil", io="uart", log=log)
    image = build(_folder_of(DEFAULT_DESIGN), tmp_path / "fw")
    port = free_port()
    proc = qemu_board(image.elf, port)
    try:
        time.sleep(0.5)
        out = tmp_path / "board.csv"
        done = _balance("telemetry", "--port", f"socket://127.0.0.1:{port}", "--duration", "0.5",
                        "--out", str(out), "--json")
    finally:
        proc.kill()
        proc.wait()
    assert done.returncode == 0, done.stderr
    got = json.loads(done.stdout)
    assert got["hello"]["build_id"] == image.build_id.hex() and got["hello"]["schema_matches"]
    assert got["frames"] > 10 and got["frames_bad"] == 0
    assert out.read_text().splitlines()[0].split(",") == list(COLUMNS)
    plotted = _balance("plot-log", str(log), "--params",
                       str(REPO / "params" / "scenario1.toml"), "--out", str(tmp_path / "plots"))
    assert plotted.returncode == 0, plotted.stderr
    assert (tmp_path / "plots" / "telemetry.png").stat().st_size > 10_000


def _plan(setup: Setup, **changes):
    from sim.ident.experiment import design as design_plan

    plan = design_plan(replace(setup, theta0_deg=0.5), DEFAULT_DESIGN, 3.0)
    return replace(plan, **changes)


@pytest.fixture(scope="module")
def excited(tmp_path_factory):
    setup = replace(_setup(DEFAULT_DESIGN, duration=3.0), theta0_deg=0.5)
    log = tmp_path_factory.mktemp("exp") / "experiment.csv"
    out = hil(setup, tmp_path_factory.mktemp("uart-exp"), io="uart", log=log, plan=_plan(setup))
    return out, log


def test_the_flight_image_runs_the_experiment_plan_as_the_simulator_does(excited):
    """The board's experiment.c adds the same PRBS the simulator adds, from the first armed
    sample: the run matches the host's excited run to the bit, every sample excited."""
    out, _ = excited
    assert out["max_abs_diff_vs_sim"] == 0.0 and out["first_differing_sample"] is None
    assert out["experiment"] == {"refused": False, "excited_samples": out["steps"],
                                 "first_excited_sample": 0,
                                 "stopped_at_sample": None, "host_stopped_at_sample": None}
    assert not out["fell"]


def test_the_experiments_telemetry_log_carries_the_excitation(excited, tmp_path):
    """Sample 0 sees the same sensors with and without the plan: the logged command differs
    from the unexcited board's by the PRBS's first value, in float32."""
    from sim.ident.experiment import prbs

    out, log = excited
    got = read_log(log, extra=COLUMNS)
    setup = replace(_setup(DEFAULT_DESIGN, duration=0.2), theta0_deg=0.5)
    hil(setup, tmp_path, io="uart", log=tmp_path / "plain.csv")
    plain = read_log(tmp_path / "plain.csv", extra=COLUMNS)
    plan = _plan(setup)
    record = record_of(setup.generated)
    bound = {"u_c": np.float32(record.bounds["u_c"]), "tau": np.float32(record.bounds["tau"])}
    for name, signal in (("u_c", plan.u_c), ("tau", plan.tau)):
        first = prbs(signal, 1)[0]
        added = np.float32(plain[name][0]) + np.float32(first)
        assert got[name][0] == float(np.clip(added, -bound[name], bound[name]))  # experiment.c
        assert abs(first) == signal.amplitude > 0
    assert len(got["t"]) == out["steps"]


def test_the_board_stops_a_plan_that_leaves_its_tilt_bound_where_the_host_does(tmp_path):
    setup = replace(_setup(DEFAULT_DESIGN, duration=2.0), theta0_deg=0.5)
    tight = _plan(setup, theta_bound_deg=0.45, u_c=replace(_plan(setup).u_c, amplitude=10.0))
    out = hil(setup, tmp_path, io="uart", plan=tight)
    stopped = out["experiment"]["stopped_at_sample"]
    assert stopped is not None and stopped == out["experiment"]["host_stopped_at_sample"]
    assert out["experiment"]["excited_samples"] == stopped
    assert out["max_abs_diff_vs_sim"] == 0.0


def test_a_plan_the_board_cannot_run_is_refused_and_counted(tmp_path):
    from sim.ident.experiment import Signal

    setup = replace(_setup(DEFAULT_DESIGN, duration=0.5), theta0_deg=0.5)
    too_big = _plan(setup, u_c=Signal(25.0, hold=5, bits=10, seed=1))  # beyond F_max = 20 N
    out = hil(setup, tmp_path, io="uart", plan=too_big)
    assert out["experiment"]["excited_samples"] == 0 and out["experiment"]["refused"]
    assert out["link_counters"]["frames_bad"] == 0  # a whole frame, a plan it cannot run


@pytest.fixture(scope="module")
def wck_setup(tmp_path_factory) -> Setup:
    from codegen.generate import generate_params

    tmp = tmp_path_factory.mktemp("wck")
    path = tmp / "scenario1-wck.toml"
    preset = (REPO / "params" / "hardware" / "wck-1413.toml").as_posix()
    path.write_text((REPO / "params" / "scenario1.toml").read_text()
                    + f'\n[hardware]\npreset = "{preset}"\n')
    p = load(path)
    folder = generate_params([p], tmp / "generated", (DEFAULT_DESIGN,))[0]
    return Setup(params=p, generated=folder, duration=1.0)


def test_a_position_design_drives_the_wck_through_the_generated_driver(wck_setup, tmp_path):
    """With the wCK-1413 preset the board commands every tick the generated
    balance_ankle_position from the servo's reply (the tilt after a bad one), and the
    simulated servo moves to the count the board sent: the same run as the host's."""
    setup = wck_setup
    out = hil(setup, tmp_path / "uart", io="uart", faults=(Fault.parse("servo-bad@0.5"),))
    assert out["servo_positions_match"] and out["link_counters"]["servo_bad"] == 1
    assert out["max_abs_diff_vs_sim"] == 0.0 and not out["fell"]
    torque_file = hil(replace(setup, params=load(REPO / "params" / "scenario1.toml"),
                              generated=REPO / "generated" / DEFAULT_DESIGN / "scenario1"),
                      tmp_path / "torque", io="uart")
    assert torque_file["servo_positions_match"]


def test_the_simulated_servo_goes_where_the_board_sends_it(wck_setup, tmp_path, monkeypatch):
    """The plant's ankle follows the board's wCK count, not the host's own driver: a servo
    that lands 2 counts off its command changes the run."""
    from sim.board.hil_uart import UartLink

    commanded = UartLink.servo_position
    monkeypatch.setattr(UartLink, "servo_position",
                        lambda self: commanded(self) + 2 * self.ankle_servo.resolution)
    out = hil(wck_setup, tmp_path, io="uart")
    assert out["max_abs_diff_vs_sim"] > 1e-4


@pytest.mark.toolchain
def test_hil_with_a_plan_runs_the_whole_plan_from_its_tilt(tmp_path):
    """`balance hil --io uart --plan` without --duration or --theta0 runs the plan as it was
    checked: for its duration, from its tilt (from 2 degrees a plan checked from 0.5 leaves
    its 2.5-degree bound and the board stops it)."""
    import json

    from ...balance.test_cli import _balance

    params = str(REPO / "params" / "scenario1.toml")
    plan = tmp_path / "plan.json"
    made = _balance("experiment", "--params", params, "--out", str(plan), "--duration", "3")
    assert made.returncode == 0, made.stderr
    checked = json.loads(plan.read_text())
    run = _balance("hil", "--io", "uart", "--params", params, "--plan", str(plan), "--json")
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert (out["duration"], out["theta0_deg"]) == (checked["duration"], checked["theta0_deg"])
    assert out["experiment"]["excited_samples"] == out["steps"] == 300
    assert out["experiment"]["stopped_at_sample"] is None
