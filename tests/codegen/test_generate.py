import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from codegen import generate as gen
from codegen.outputs import record_of
from codegen.programs import design
from codegen.provenance import PROGRAM_DIR
from derive.designs import DESIGNS, spec
from derive.params import load
from derive.record import ControllerRecord
from sim.loop.controllers import CController, load_python_module, python_controller
from sim.loop.sil import VALUES, run

from ..conftest import PARAMS, REPO
from .reference import ReferenceController

GOLDEN = Path(__file__).parent / "golden"
FIXTURE = Path(__file__).parent / "fixture.toml"
# The float32 build against float64 Python, both fed the same float32-rounded inputs, per
# output relative to that output's largest value over the run. Measured (5000 random-walk
# steps, seeds 1-2, the four scenarios): at most 1.1e-5 for corrected and ankle-assist; up to
# 1.2e-3 for paper, whose plain Eq. 37 law (no projection, no freezing while u_c saturates)
# lets the adaptive gains amplify rounding (scenario 2, seed 2).


@pytest.fixture(scope="module")
def generated(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("gen")
    gen.generate(PARAMS, out)
    return out


def _random_inputs(y_eq: float, seed: int, steps: int = 5000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    theta = np.cumsum(rng.normal(0, 2e-4, steps)).clip(-0.1, 0.1)
    y = (y_eq + np.cumsum(rng.normal(0, 5e-4, steps))).clip(0.0, 0.15)
    y_dot = rng.normal(0, 0.05, steps)
    theta_dot = rng.normal(0, 0.05, steps)
    return np.column_stack([theta, y, y_dot, theta_dot])


@pytest.mark.slow
def test_committed_generated_has_no_drift():
    run_ = subprocess.run([sys.executable, "-m", "balance", "check"], capture_output=True, text=True,
                          cwd=REPO)
    assert run_.returncode == 0, run_.stdout[-2000:] + run_.stderr


@pytest.mark.parametrize("path", PARAMS, ids=lambda p: p.stem)
@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("name", DESIGNS)
def test_back_to_back_python_c_numpy(generated, path, seed, name):
    d = design(load(path), name)
    inputs = _random_inputs(d.first.y_eq, seed).astype(np.float32).astype(np.float64)
    folder = generated / gen.folder(path.stem, name)
    ref = run(ReferenceController(d), inputs)
    py = run(python_controller(folder), inputs)
    c64 = run(CController(folder, double=True), inputs)
    c32 = run(CController(folder, double=False), inputs)
    tol = spec(name).reference_rtol
    np.testing.assert_allclose(py, ref, rtol=tol, atol=tol * np.abs(ref).max())
    np.testing.assert_allclose(c64, py, rtol=1e-12, atol=1e-12)
    scale = np.maximum(np.abs(py[:, VALUES]).max(axis=0), 1e-9)
    assert np.all(np.abs(c32[:, VALUES] - py[:, VALUES]).max(axis=0) <= spec(name).float_rtol * scale)
    assert np.mean(c32[:, 3] != py[:, 3]) < 0.01  # saturation flags may flip right at a bound


def test_generation_is_byte_identical(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    gen.generate(PARAMS[:1], a)
    gen.generate(PARAMS[:1], b)
    assert gen.tree_text(a) == gen.tree_text(b)


def test_every_file_has_banner_and_op_count(generated):
    for path in PARAMS:
        p = load(path)
        for rel in gen.FILES:
            head = (generated / "paper" / path.stem / rel).read_text().splitlines()[:2]
            assert "DO NOT EDIT" in head[0] and p.sha256[:16] in head[0]
            assert "operations" in head[1]
        c = (generated / "paper" / path.stem / "c" / "balance.c").read_text()
        for eq in ("Eq. 11, 16", "Eq. 7, 10", "Eq. 13-15", "Eq. 20", "Eq. 37", "Eq. 18"):
            assert f"/* {eq}:" in c


def test_float_build_has_no_double_literal_or_call(generated):
    c = (generated / "paper" / "scenario1" / "c" / "balance.c").read_text()
    body = c.split("#endif", 1)[1]
    for call in ("fmin(", "fmax(", "fabs(", "sqrt("):
        assert call not in body.replace("BALANCE_F", "")
    import re

    assert not re.search(r"(?<![\w(])\d+\.\d+(?![\w)])", body.split("void balance_init")[1])


@pytest.mark.slow
def test_failed_generation_leaves_output_untouched(tmp_path, monkeypatch):
    out = tmp_path / "out"
    gen.generate(PARAMS, out)
    before = gen.tree_text(out)
    real = gen.compile_check

    def fail_after_compiling(*c_dirs):
        real(*c_dirs)  # every folder is staged and compiles; the stage still fails
        raise gen.CompileError("injected compiler failure")

    monkeypatch.setattr(gen, "compile_check", fail_after_compiling)
    changed = tmp_path / "changed.toml"
    changed.write_text(PARAMS[0].read_text().replace("b = 4.0", "b = 5.0"))
    with pytest.raises(gen.CompileError):
        gen.generate([changed, *PARAMS], out)
    assert gen.tree_text(out) == before


def test_template_error_leaves_output_untouched(tmp_path, monkeypatch):
    """StrictUndefined turns a template's unknown name into an error before anything is written."""
    import jinja2

    out = tmp_path / "out"
    gen.generate(PARAMS[:1], out)
    before = gen.tree_text(out)
    templates = tmp_path / "templates"
    shutil.copytree(gen.TEMPLATES, templates)
    (templates / "balance.h.jinja").write_text("{{ no_such_name }}\n")
    monkeypatch.setattr(gen, "TEMPLATES", templates)
    monkeypatch.setattr(gen, "environment", lambda: jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(templates)), undefined=jinja2.StrictUndefined))
    with pytest.raises(jinja2.UndefinedError):
        gen.generate(PARAMS[:1], out)
    assert gen.tree_text(out) == before


def test_bad_params_leave_output_untouched(tmp_path):
    out = tmp_path / "out"
    gen.generate(PARAMS[:1], out)
    before = gen.tree_text(out)
    bad = tmp_path / "scenario1.toml"
    bad.write_text(PARAMS[0].read_text().replace("M = 2.0 ", "M = -2.0 "))
    run_ = subprocess.run([sys.executable, "-m", "balance", "generate", "--params", str(bad),
                           "--out", str(out)], capture_output=True, text=True, cwd=REPO)
    assert run_.returncode == 2 and "robot.M" in run_.stderr and "Traceback" not in run_.stderr
    assert gen.tree_text(out) == before


def _split_shared(tree: dict[str, str]) -> tuple[dict[str, str], dict[str, str]]:
    """(the design folders, generated/program/ and generated/link/), which every parameter
    file shares."""
    shared = {k: v for k, v in tree.items() if k.split("/")[0] in (PROGRAM_DIR, gen.LINK_DIR)}
    return {k: v for k, v in tree.items() if k not in shared}, shared


def test_golden_fixture(tmp_path, update_golden):
    """The fixture's design folders against their golden copies; the program and the link it
    generates are the committed generated/'s, which `balance check` guards (no golden copy)."""
    gen.generate([FIXTURE], tmp_path)
    fresh, shared = _split_shared(gen.tree_text(tmp_path))
    if update_golden:
        shutil.rmtree(GOLDEN, ignore_errors=True)
        gen.write_tree(GOLDEN, fresh)
    assert gen.tree_text(GOLDEN) == fresh, "golden files differ: rerun with --update-golden"
    assert shared == _split_shared(gen.tree_text(REPO / "generated"))[1]


def test_design_json_is_written(generated):
    rec = record_of(generated / "paper" / "scenario1")
    assert rec.operations_per_step > 0 and len(rec.loop.gains["K_d"]) == 2
    assert rec.linear.inputs == ("u_c", "tau") and not rec.linear.column("tau").any()
    assert ControllerRecord.from_json(rec.to_json()) == rec


VARIANTS = [{"dead_zone": 0.002}, {"projection": False}, {"freeze_when_saturated": False},
            {"gain_bounds": (0.5, 0.2, 0.5), "projection_epsilon": 0.5}]


@pytest.mark.parametrize("name", ["corrected", "ankle-assist"])
@pytest.mark.parametrize("variant", VARIANTS, ids=lambda v: ",".join(v))
def test_adaptation_options_back_to_back(tmp_path, name, variant):
    """Dead zone, plain law, no freezing, tight bounds: the generated code agrees with numpy."""
    p = load(PARAMS[0]).replace(**variant)
    folder = gen.generate_params([p], tmp_path, (name,))[0]
    d = design(p, name)
    inputs = _random_inputs(d.first.y_eq, 7, steps=2000)
    ref = run(ReferenceController(d), inputs)
    np.testing.assert_allclose(run(python_controller(folder), inputs), ref, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(run(CController(folder, double=True), inputs), ref, rtol=1e-11,
                               atol=1e-11)


@pytest.mark.slow
def test_comments_and_docstrings_in_derive_change_no_generated_file(tmp_path):
    """Banners hash what produced a file, not derive/'s text: a copy of the repository with a
    comment added to derive/lagrange.py and a docstring edited in derive/controller.py still
    passes `balance check`."""
    copy = tmp_path / "repo"
    for part in ("balance", "derive", "codegen", "sim", "generated", "params"):
        shutil.copytree(REPO / part, copy / part, ignore=shutil.ignore_patterns("__pycache__"))
    lagrange = copy / "derive" / "lagrange.py"
    lagrange.write_text(lagrange.read_text() + "\n# A note for the reader: theta leans toward the cart.\n")
    controller = copy / "derive" / "controller.py"
    text = controller.read_text()
    controller.write_text(text.replace('"""The discrete controller', '"""(Reworded.) The controller', 1))
    env = {**os.environ, "PYTHONPATH": str(copy)}
    run_ = subprocess.run([sys.executable, "-c", "import codegen.paths as p; print(p.REPO)"],
                          capture_output=True, text=True, cwd=copy, env=env)
    assert run_.stdout.strip() == str(copy)  # the copy is what runs
    run_ = subprocess.run([sys.executable, "-m", "balance", "check"], capture_output=True, text=True,
                          cwd=copy, env=env)
    assert run_.returncode == 0, run_.stdout[-2000:] + run_.stderr


def test_compile_check_names_the_folder_that_fails(tmp_path):
    good, bad = tmp_path / "good", tmp_path / "bad"
    for folder, text in ((good, "int balance_ok(void);\n"), (bad, "int f(void) { return 1.5; }\n")):
        folder.mkdir()
        (folder / "balance.c").write_text(text)
    gen.compile_check(good)
    with pytest.raises(gen.CompileError, match=r"bad/balance.c: does not compile"):
        gen.compile_check(good, bad)


def _wck_copy(tmp_path: Path) -> Path:
    """Scenario 1 with the wCK-1413 preset: the ankle a position servo."""
    path = tmp_path / "scenario1-wck.toml"
    preset = (REPO / "params" / "hardware" / "wck-1413.toml").as_posix()
    path.write_text(PARAMS[0].read_text() + f'\n[hardware]\npreset = "{preset}"\n')
    return path


def test_a_position_servo_is_driven_by_the_generated_controller(tmp_path):
    """With ankle_interface = "position" the generated C and Python command the servo position
    q + tau/k from its reading q, tau within the stall torque, as sim/loop/hardware.py's Servo does
    before it rounds to the servo's counts; the C in float32 matches the Python."""
    import ctypes

    from sim.loop.hardware import Servo, quantise

    p = load(_wck_copy(tmp_path))
    folder = gen.generate_params([p], tmp_path / "generated", ("ankle-assist",))[0]
    header = (folder / "c" / "balance.h").read_text()
    assert "#define BALANCE_ANKLE_POSITION 1u" in header
    assert "#define BALANCE_SERVO_STIFFNESS_NM_PER_RAD 17.0f" in header
    assert "#define BALANCE_SERVO_STALL_NM 1.27f" in header
    module = load_python_module(folder)
    servo = Servo.of(p)
    rng = np.random.default_rng(3)
    tau = np.concatenate([rng.uniform(-3.0, 3.0, 500), [0.0, 1.27, -1.27, 2.5, -2.5]])
    q = quantise(rng.uniform(-0.3, 0.3, tau.size), np.asarray(servo.resolution))
    wanted = q + np.clip(tau, -1.27, 1.27) / 17.0
    np.testing.assert_allclose(module.ankle_position(tau, q), wanted, rtol=0, atol=1e-15)
    in_stall = np.abs(tau) <= 1.27
    np.testing.assert_array_equal(
        quantise(module.ankle_position(tau, q), np.asarray(servo.resolution))[in_stall],
        servo.command(q, tau)[in_stall])
    c = CController(folder)
    f = c.lib.balance_ankle_position
    f.restype, f.argtypes = ctypes.c_float, [ctypes.c_float, ctypes.c_float]
    f32 = np.float32
    got = np.array([f(float(t), float(x)) for t, x in zip(tau, q, strict=True)], dtype=f32)
    expected = f32(q) + np.clip(f32(tau), f32(-1.27), f32(1.27)) / f32(17.0)
    np.testing.assert_array_equal(got, expected)


def test_a_torque_ankle_has_no_servo_driver(generated):
    folder = generated / "ankle-assist" / "scenario1"
    header = (folder / "c" / "balance.h").read_text()
    assert "#define BALANCE_ANKLE_POSITION 0u" in header
    assert "balance_ankle_position(" not in header
    assert not hasattr(load_python_module(folder), "ankle_position")
