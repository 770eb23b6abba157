"""balance flash: the gate before the probe, step by step, and its refusals."""

import pytest

from balance.flash import Gate, GateRefused
from codegen.firmware import BOARD_GENERIC, BOARD_START, FILL_IN
from derive.designs import DEFAULT_DESIGN
from sim.board.twin.boards import write_board
from sim.study.margins import GATE, gate_required, gate_shortfalls

from ..conftest import PARAMS, free_port, qemu_board
from .test_cli import _balance, _one_line

pytestmark = pytest.mark.toolchain


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    """The starting point with every FILL IN part marked done (it still drives nothing)."""
    path = tmp_path_factory.mktemp("board") / "hal_board.c"
    path.write_text(BOARD_START.read_text().replace(FILL_IN, "done"))
    return path


def _flash(*args):
    return _balance("flash", "--params", str(PARAMS[0]), *args)


def test_ankle_assist_passes_the_gate_with_a_filled_in_board(board):
    run = _flash("--board", str(board), "--dry-run")
    assert run.returncode == 0, run.stderr
    lines = run.stdout.strip().splitlines()
    assert [line.split(":")[0] for line in lines] == [
        "[1/6] fresh", "[2/6] board", "[3/6] simulate", "[4/6] margins", "[5/6] hil", "[6/6] flash"]
    hil, flash = lines[4], lines[5]
    assert "image to program sha256" in hil and "image that ran sha256" in hil
    programmed = hil.split("image to program sha256 ")[1][:16]
    assert f"sha256 {programmed}" in flash and "--dry-run" in flash


def test_a_board_file_with_its_imu_sign_negated_is_refused_at_the_hil(tmp_path):
    """Step 5 runs the image it programs on the twin, the board file's drivers on the
    modelled registers: a tilt the board file negates throws the robot over there (issue 35)."""
    run = _flash("--board", str(write_board(tmp_path, "tilt-negated")), "--dry-run")
    assert "refused at step 5 (hil): the image falls in the twin at t = 0.43 s" in _one_line(run, 2)


@pytest.mark.parametrize("name, reason", [("motor-reversed", "falls in the twin at t = 0.3"),
                                          ("counts-per-metre", "falls in the twin at t = 0.3"),
                                          ("encoder-swapped", "did not arm")])
def test_the_wrong_board_files_are_refused_at_step_5_with_the_reason(name, reason, tmp_path):
    """Steps 3 and 4 do not read the board file, so the gate's own steps 1, 2 and 5 run here."""
    gate = Gate(PARAMS[0], DEFAULT_DESIGN, "cortex-m4f", write_board(tmp_path, name), say=lambda _: None)
    gate.fresh()
    gate.board_file()
    with pytest.raises(GateRefused, match=r"refused at step 5 \(hil\)") as refused:
        gate.hil()
    assert reason in str(refused.value)


def test_a_board_file_edited_during_the_gate_is_refused_as_a_stale_image(board, tmp_path):
    """The image built at step 5 (here --force's build) is of the board file as it was; an
    edit before step 6 makes it another build, and step 6 will not program it."""
    mine = tmp_path / "hal_board.c"
    mine.write_text(board.read_text())
    gate = Gate(PARAMS[0], DEFAULT_DESIGN, "cortex-m4f", mine, say=lambda _: None)
    gate.fresh()
    gate.build_only()
    mine.write_text(mine.read_text() + "\n/* edited while the gate ran */\n")
    with pytest.raises(GateRefused, match=r"refused at step 6 \(flash\): .* a stale image"):
        gate.flash(dry_run=True)


def test_a_filled_in_stub_that_drives_nothing_is_refused_at_step_2(tmp_path):
    stub = tmp_path / "stub.c"
    stub.write_text(BOARD_GENERIC.read_text().replace(FILL_IN, "done"))
    line = _one_line(_flash("--board", str(stub), "--dry-run"), 2)
    assert "refused at step 2 (board)" in line and "never reads the IMU (SPI1 DR)" in line


def test_a_target_without_a_twin_is_refused_as_unproven_unless_told(board):
    gate = Gate(PARAMS[0], DEFAULT_DESIGN, "cortex-m7", board, say=lambda _: None)
    gate.fresh()
    with pytest.raises(GateRefused, match="has no twin, so .* is unproven"):
        gate.hil()


def test_paper_is_refused_at_the_simulation(board):
    run = _balance("flash", "--params", str(PARAMS[0]), "--design", "paper", "--board", str(board),
                   "--dry-run")
    line = _one_line(run, 2)
    assert "refused at step 3 (simulate): falls from 2 degrees" in line
    assert len(run.stdout.strip().splitlines()) == 2  # fresh and board passed, nothing after


def test_the_unedited_starting_point_and_a_missing_board_file_are_refused(tmp_path):
    stub = tmp_path / "stub.c"
    stub.write_bytes(BOARD_START.read_bytes())
    assert "refused at step 2 (board)" in _one_line(_flash("--board", str(stub), "--dry-run"), 2)
    stub.write_text(stub.read_text().replace(FILL_IN, "done", 1))
    assert "FILL IN parts left" in _one_line(_flash("--board", str(stub), "--dry-run"), 2)
    typo = tmp_path / "typo.c"
    assert "--init-board" in _one_line(_flash("--board", str(typo), "--dry-run"), 2)
    assert not typo.exists()


def test_force_says_which_steps_it_skipped(board):
    run = _balance("flash", "--params", str(PARAMS[0]), "--design", "paper", "--board", str(board),
                   "--dry-run", "--force")
    assert run.returncode == 0, run.stderr
    skipped = [line for line in run.stdout.splitlines() if "SKIPPED (--force)" in line]
    assert [line.split(":")[0] for line in skipped] == ["[3/6] simulate", "[4/6] margins", "[5/6] hil"]


def _st_link_attached() -> bool:
    import shutil
    import subprocess

    lsusb = shutil.which("lsusb")
    return bool(lsusb) and "0483:37" in subprocess.run([lsusb], capture_output=True, text=True).stdout


@pytest.mark.skipif(_st_link_attached(), reason="an ST-Link is attached: this test would program it")
def test_no_probe_is_exit_3(board):
    """openocd is installed by make; without an ST-Link nothing is programmed."""
    line = _one_line(_flash("--board", str(board), "--force"), 3)
    assert "no probe attached" in line


def test_the_margin_gate_fails_a_key_short_of_its_factor():
    defaults = {k: 1.0 for k in GATE}
    worse = {k: ("smaller" if k == "ankle_rate_max" else "larger") for k in GATE}
    margins = {k: 10.0 for k in GATE} | {"ankle_rate_max": 0.1}
    result = {"stands_at_defaults": True, "defaults": defaults, "worse_when": worse, "margins": margins,
              "linear": {"at_hardware": {"stable": True, "slowest_mode_per_s": -0.9}}}
    assert gate_shortfalls(result) == []
    assert gate_required("delay_steps", 1.0) == 3.0 and gate_required("ankle_rate_max", 50.0) == 25.0
    short = gate_shortfalls(result | {"margins": margins | {"cart_lag": 1.5, "ankle_rate_max": 0.9}})
    assert short == ["cart_lag 1.5 < 2", "ankle_rate_max 0.9 > 0.5"]
    assert gate_shortfalls(result | {"stands_at_defaults": False}) == [
        "falls at the file's [hardware] values"]


def test_with_a_port_the_board_must_carry_the_checkouts_build_id(board, tmp_path):
    """The flight image under QEMU stands in for the board: its hello over USART1 (a TCP
    chardev) says which build it runs. The checkout's passes; another build is refused."""
    import time

    from balance.flash import Gate, GateRefused
    from codegen.firmware import build, build_id

    gate = Gate(PARAMS[0], "ankle-assist", "cortex-m4f", board, say=lambda _: None)
    gate.fresh()
    image = build(gate.generated, tmp_path / "fw", "flight", "cortex-m4f", board)
    port = free_port()
    proc = qemu_board(image.elf, port)
    try:
        time.sleep(0.5)
        gate.port = f"socket://127.0.0.1:{port}"
        ident = build_id(gate.generated, board, "cortex-m4f")
        assert image.build_id == ident
        gate.verify_board(ident)
        with pytest.raises(GateRefused, match=f"says build ID {ident.hex()}, not this checkout"):
            gate.verify_board(bytes(16))
        gate.force = True
        gate.verify_board(bytes(16))  # --force: said, not refused
    finally:
        proc.kill()
        proc.wait()
