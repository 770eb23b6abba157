"""balance hil: the flight image under QEMU balancing the simulated robot, in lockstep."""

import json
import subprocess
import sys

import pytest

from derive.params import load
from sim.hil import hil
from sim.simulate import Setup

from ..conftest import REPO

PARAMS = REPO / "params" / "scenario1.toml"


@pytest.fixture(scope="module", params=["paper", "corrected", "ankle-assist"])
def run(request, tmp_path_factory):
    setup = Setup(params=load(PARAMS), generated=REPO / "generated" / request.param / "scenario1",
                  duration=2.0)
    return {**hil(setup, tmp_path_factory.mktemp("hil")), "design": request.param}


def test_the_board_matches_the_host_simulation_exactly(run):
    """The controller is bit-exact and the plant exchange is float32 both ways."""
    assert run["max_abs_diff_vs_sim"] == 0.0 and run["first_differing_sample"] is None
    assert run["t_fall"] == run["sim_t_fall"]


def test_only_the_board_file_differs_from_the_flight_image(run):
    assert run["identical_objects"] == ["startup.o", "main.o", "balance.o"]
    assert run["differing_objects"] == ["hal_board.o (flight) / hal_sim.o (hil)"]
    assert run["linker_script_identical"]


def test_ankle_assist_stands_and_paper_falls_as_in_the_host_simulation(run):
    if run["design"] == "ankle-assist":
        assert not run["fell"] and run["steps"] == 200
    if run["design"] == "paper":
        assert run["fell"] and 0.6 < run["t_fall"] < 0.8  # 0.72 s, as balance simulate
        assert run["steps"] == round(run["t_fall"] / 0.01)


def test_the_step_is_counted_on_the_board(run):
    """Measured 155-158 (paper), 258 (ankle-assist) instructions per step on the M4F."""
    assert 100 < run["instructions_per_step"] < 300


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
    setup = Setup(params=load(PARAMS), generated=REPO / "generated" / "ankle-assist" / "scenario1",
                  duration=1.0)
    r = hil(setup, tmp_path, target)
    assert r["target"] == target and r["steps"] == 100 and not r["fell"]
    assert r["max_abs_diff_vs_sim"] == 0.0
