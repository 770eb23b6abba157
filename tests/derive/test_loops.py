"""Loop kinds are plug-ins (derive/designs/loops/): a new kind of loop is one file, and a
design that uses it one more; every command takes it without another edit."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from derive.designs import REGISTRY
from derive.designs.loops import LOOPS

from ..conftest import REPO
from .test_designs import _copy_of_the_repository

TOY = REPO / "tests" / "derive" / "toy_loop"
P = ("--params", "params/scenario1.toml", "--design", "toy-static")


def test_every_design_s_loop_is_a_registered_kind():
    assert set(LOOPS) == {"cart-tilt", "ankle", "gyro-lqg"}
    assert all(LOOPS[s.loop.kind] is s.loop for s in REGISTRY.values())


@pytest.mark.slow
def test_a_new_loop_kind_is_one_file_and_its_design_one_more(tmp_path):
    """In a copy of the repository, a static state feedback v = -K [theta, y - y_eq] (one
    plug-in) and a design that uses it (one design file): generate, check, sil, simulate,
    margins, firmware, pil, hil (semihosting and UART) and the report's design table run on
    it. It falls: a static loop does not hold this robot, and the commands say so."""
    repo = _copy_of_the_repository(tmp_path / "repo")
    (repo / "derive" / "designs" / "loops" / "static_feedback.py").write_bytes(
        (TOY / "static_feedback.py").read_bytes())
    (repo / "derive" / "designs" / "toy_static.py").write_bytes((TOY / "toy_static.py").read_bytes())

    def run(*args: str, module: tuple[str, ...] = ("-m", "balance")) -> str:
        done = subprocess.run([sys.executable, *module, *args], cwd=repo, capture_output=True,
                              text=True, env={"PYTHONPATH": str(repo), "PATH": "/usr/bin:/bin"})
        assert done.returncode == 0, (args, done.stderr[-2000:])
        return done.stdout

    run("generate", *P)
    record = json.loads((repo / "generated" / "toy-static" / "scenario1" / "design.json").read_text())
    assert record["loop"]["kind"] == "static-feedback" and record["bounds"]["tau"] == 0.0
    assert [t["name"] for t in record["tunables"]][-2:] == ["k_theta", "k_y"]
    assert "matches the derivation" in run("check", *P)
    sil = json.loads(run("sil", *P, "--json"))
    assert sil["status_mismatches"] == 0 and max(sil["max_rel_diff"].values()) < 5e-5
    assert "fell: True" in run("simulate", *P, "--duration", "3")
    margins = json.loads(run("margins", *P, "--json"))
    assert margins["linear"]["as_designed"]["stable"] is False
    assert "balance.elf" in run("firmware", *P)
    assert json.loads(run("pil", *P, "--json"))["bit_exact_vs_host"] is True
    assert json.loads(run("hil", *P, "--duration", "1", "--json"))["design"] == "toy-static"
    uart = json.loads(run("hil", *P, "--duration", "1", "--io", "uart", "--json"))
    assert uart["overruns"] == 0
    table = run("-c", "from balance import report; print(report.design_table())", module=())
    assert "| scenario1 | toy-static |" in table
    assert not (REPO / "generated" / "toy-static").exists()
