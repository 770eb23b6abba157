"""balance retune end to end: a simulated log of another robot in, its parameter file, its
regenerated and checked controller, and both controllers judged on it out."""

import json
import shutil
from dataclasses import replace

import pytest

from derive.designs import DEFAULT_DESIGN
from derive.params import load
from sim.ident.experiment import design, run
from sim.ident.log import write_log
from sim.ident.sources import on_robot
from sim.loop.simulate import Setup

from ..conftest import REPO
from ..sim.ident.test_identify import TRUTH
from .test_cli import _balance, _one_line

PARAMS = REPO / "params" / "scenario1.toml"


@pytest.mark.slow
def test_retune_identifies_regenerates_checks_and_judges(tmp_path):
    setup = Setup(params=load(PARAMS), generated=REPO / "generated" / DEFAULT_DESIGN / "scenario1",
                  theta0_deg=0.5)
    plan = replace(design(setup, DEFAULT_DESIGN, 20.0), duration=20.0)
    log = write_log(tmp_path / "robot.csv", run(on_robot(setup, TRUTH, seed=4), plan))
    generated = tmp_path / "generated"
    shutil.copytree(REPO / "generated", generated)
    out = tmp_path / "robot.toml"
    result = _balance("retune", "--log", str(log), "--params", str(PARAMS), "--out", str(out),
                      "--generated", str(generated), "--runs", "20", "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["check"] == "matches the derivation"
    assert (generated / DEFAULT_DESIGN / "robot" / "c" / "balance.c").exists()
    assert load(out).m == pytest.approx(TRUTH["m"], rel=0.05)
    assert report["identified"]["delay_steps"]["estimate"] == TRUTH["delay_steps"]
    for side in ("before", "after"):
        numbers = report[side]
        assert numbers["runs"] == 20 and 0.0 <= numbers["stand_rate_identified"] <= 1.0
        assert isinstance(numbers["linear_stable"], bool)
    assert report["uncertainty"]["kind"] == "gaussian"
    assert set(report["uncertainty"]["mean"]) == set(report["identified"]["parameters"])
    _a_saved_fit_is_the_fit_again(tmp_path, report, log, out)


def _a_saved_fit_is_the_fit_again(tmp_path, report, log, out):
    """retune --fit: identify's JSON of this log gives the same identified file and the same
    uncertainty without fitting again; of another log, or not identify's, it is refused."""
    from balance.fit_commands import reuse_identify
    from sim.ident.retune import uncertainty

    saved = tmp_path / "fit.json"
    saved.write_text(json.dumps(report["identified"]))
    again = tmp_path / "again.toml"
    _, found = reuse_identify(saved, log, PARAMS, again)
    assert again.read_text() == out.read_text()
    assert uncertainty(found).to_json() == report["uncertainty"]
    other = tmp_path / "other.csv"
    other.write_text("".join(log.read_text().splitlines(keepends=True)[:-1]))  # a row shorter
    refused = _balance("retune", "--log", str(other), "--params", str(PARAMS), "--fit", str(saved),
                       "--out", str(tmp_path / "x.toml"))
    assert "a fit of another log" in _one_line(refused, 2)
    saved.write_text("{}")
    refused = _balance("retune", "--log", str(log), "--params", str(PARAMS), "--fit", str(saved),
                       "--out", str(tmp_path / "x.toml"))
    assert "not the output of `balance identify --json`" in _one_line(refused, 2)


def test_retune_refuses_an_out_that_is_not_a_parameter_file(tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("t,theta,y,u_c,tau\n0,0,0,0,0\n0.01,0,0,0,0\n")
    result = _balance("retune", "--log", str(log), "--params", str(PARAMS),
                      "--out", str(tmp_path / "robot.txt"))
    assert "the identified parameter file is named .toml" in _one_line(result, 2)
