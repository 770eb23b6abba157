"""A generated controller is used only while it is the parameter file's and today's."""

import json
import os
import shutil
import subprocess
import sys

import pytest

from codegen import provenance
from codegen.generate import generate
from codegen.provenance import StaleController, fresh_folder
from derive.designs import DEFAULT_DESIGN, DESIGNS
from derive.params import SCHEMA, SERVO_KEYS, SHAPING_HARDWARE

from ..balance.test_cli import _balance, _one_line
from ..conftest import PARAMS, REPO


@pytest.fixture()
def robot(tmp_path):
    """A robot of the user's own, generated (ankle-assist) into its own generated/ folder."""
    path = tmp_path / "pytest-robot-not-yours.toml"
    shutil.copyfile(PARAMS[0], path)
    root = tmp_path / "generated"
    generate([path], root, ("ankle-assist",))
    return path, root


@pytest.mark.parametrize("design", DESIGNS)
def test_every_committed_controller_is_fresh(design):
    for path in PARAMS:
        assert fresh_folder(path, design) == REPO / "generated" / design / path.stem


def test_the_check_needs_neither_sympy_nor_casadi():
    code = ("import sys; from codegen.outputs import generated_folder; from pathlib import Path; "
            "generated_folder(Path('params/scenario1.toml'), 'ankle-assist'); "
            "print(sorted(m for m in ('sympy', 'casadi', 'jinja2') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 0 and done.stdout.strip() == "[]", done.stderr


def test_a_changed_key_is_named_with_old_and_new_values_and_the_fix(robot):
    path, root = robot
    path.write_text(path.read_text().replace("m = 4.1 ", "m = 3.0 ").replace("b = 4.0 ", "b = 5.0 "))
    with pytest.raises(StaleController) as info:
        fresh_folder(path, "ankle-assist", root)
    line = str(info.value)
    assert "ankle-assist/pytest-robot-not-yours/ is stale" in line and str(path) in line
    assert "robot.m 4.1 -> 3.0" in line and "robot.b 4.0 -> 5.0" in line
    assert f"balance generate --params {path} --design ankle-assist" in line


def test_comments_and_the_hardware_table_do_not_make_a_controller_stale(robot):
    """[hardware] is read by the simulated loop only; the controller is the same."""
    path, root = robot
    assert "hardware" in SCHEMA and "hardware" not in provenance.CONTROLLER_TABLES
    path.write_text(path.read_text() + "\n# a note\n[hardware]\ndelay_steps = 3\n")
    assert fresh_folder(path, "ankle-assist", root) == root / "ankle-assist" / "pytest-robot-not-yours"


@pytest.mark.parametrize("key, value", [("preset", '"hardware/wck-1413.toml"'),
                                        ("ankle_interface", '"position"\npreset = "hardware/wck-1413.toml"'),
                                        *((k, "1.5") for k in SERVO_KEYS)])
def test_each_hardware_key_that_shapes_the_c_makes_the_controller_stale(robot, key, value):
    """ankle_interface, the preset and the servo's keys shape balance.h (issue 35 section 4):
    appending one after generating is named, with the fix."""
    path, root = robot
    assert f"hardware.{key}" in SHAPING_HARDWARE
    preset = REPO / "params" / "hardware" / "wck-1413.toml"
    (path.parent / "hardware").mkdir(exist_ok=True)
    shutil.copyfile(preset, path.parent / "hardware" / "wck-1413.toml")
    path.write_text(path.read_text() + f"\n[hardware]\n{key} = {value}\n")
    with pytest.raises(StaleController, match=rf"is stale for .*hardware\.{key} "):
        fresh_folder(path, "ankle-assist", root)


def test_another_producer_is_stale(robot):
    path, root = robot
    manifest = root / "ankle-assist" / "pytest-robot-not-yours" / "design.json"
    data = json.loads(manifest.read_text())
    data["provenance"]["producer"] = "0" * 64
    manifest.write_text(json.dumps(data))
    with pytest.raises(StaleController, match="made by producer 0000000000000000"):
        fresh_folder(path, "ankle-assist", root)


def test_a_record_of_an_older_toolchain_is_stale_with_the_fix(robot):
    """design.json before the record had a schema (no "schema" key): one line, the command."""
    path, root = robot
    manifest = root / "ankle-assist" / "pytest-robot-not-yours" / "design.json"
    data = json.loads(manifest.read_text())
    data.pop("schema")
    manifest.write_text(json.dumps(data))
    with pytest.raises(StaleController) as info:
        fresh_folder(path, "ankle-assist", root)
    line = str(info.value)
    assert "record schema None, this toolchain reads 1" in line and "\n" not in line
    assert f"balance generate --params {path} --design ankle-assist" in line


@pytest.mark.slow
def test_a_folder_never_generated_is_one_line(tmp_path):
    mine = tmp_path / "pytest-robot-not-yours.toml"
    shutil.copyfile(PARAMS[0], mine)
    for command in (("simulate",), ("sil",), ("margins",), ("firmware",), ("pil",), ("hil",),
                    ("sweep", "--runs", "2"), ("recoverable", "--runs", "2"),
                    ("animate", "--out", str(tmp_path / "a.gif")), ("flash", "--dry-run")):
        line = _one_line(_balance(command[0], "--params", str(mine), *command[1:]), 2)
        assert f"generated/{DEFAULT_DESIGN}/pytest-robot-not-yours/: never generated" in line, command
        assert f"balance generate --params {mine} --design {DEFAULT_DESIGN}" in line


def test_a_file_named_like_a_shipped_one_is_not_given_its_controller(tmp_path):
    mine = tmp_path / "scenario1.toml"
    mine.write_text(PARAMS[0].read_text().replace("m = 4.1 ", "m = 3.0 "))
    line = _one_line(_balance("simulate", "--params", str(mine)), 2)
    assert "was generated for params/scenario1.toml" in line
    refused = _one_line(_balance("generate", "--params", str(mine)), 2)
    assert "belongs to params/scenario1.toml" in refused


@pytest.mark.toolchain
@pytest.mark.slow
def test_no_command_leaves_a_temporary_folder(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {**os.environ, "TMPDIR": str(tmp)}
    p = str(PARAMS[0])
    for args in (("simulate", "--params", p, "--duration", "0.5", "--controller", "c"),
                 ("sil", "--params", p), ("pil", "--params", p), ("hil", "--params", p,
                 "--duration", "0.5"), ("firmware", "--params", p, "--out", str(tmp_path / "b")),
                 ("recoverable", "--params", p, "--runs", "3", "--duration", "0.5"),
                 ("check", "--params", p, "--design", "paper")):
        done = subprocess.run([sys.executable, "-m", "balance", *args], capture_output=True,
                              text=True, cwd=REPO, env=env)
        assert done.returncode == 0, (args, done.stderr)
    assert list(tmp.iterdir()) == []
