import re
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from derive.params import ParamError, load

from ..conftest import PARAMS, REPO

GOOD = (REPO / "params" / "scenario1.toml").read_text()


def _variant(tmp_path: Path, old: str, new: str) -> Path:
    assert old in GOOD, old
    path = tmp_path / "bad.toml"
    path.write_text(GOOD.replace(old, new, 1))
    return path


BAD = [
    ("M = 2.0 ", "", "robot.M", "missing"),
    ("M = 2.0 ", "M = 2.0\nmass = 3.0 ", "robot.mass", "unknown key"),
    ("[limits]", "[limit]\nx = 1\n[limits]", "limit", "unknown table"),
    ("L = 0.42", "L = -0.42", "robot.L", "positive"),
    ("m = 4.1", "m = 0.0", "robot.m", "positive"),
    ("M = 2.0 ", "M = -1.0 ", "robot.M", "positive"),
    ("Ts = 0.01", "Ts = 0.0", "design.Ts", "positive"),
    ("poles = [-4.5, -4.5]", "poles = [-4.5, 0.0]", "design.poles", "right half plane"),
    ("poles = [-4.5, -4.5]", "poles = [-4.5, 3.0]", "design.poles", "right half plane"),
    ("observer_pole = -10.0", "observer_pole = 1.0", "design.observer_pole", "left half plane"),
    ("Q = [[1.0, 0.0], [0.0, 1.0]]", "Q = [[1.0, 0.5], [0.0, 1.0]]", "mrac.Q", "symmetric"),
    ("Q = [[1.0, 0.0], [0.0, 1.0]]", "Q = [[1.0, 0.0], [0.0, -1.0]]", "mrac.Q", "positive definite"),
    ("Gamma_x = [[10000.0, 0.0], [0.0, 2000.0]]", "Gamma_x = [[1.0, 2.0], [2.0, 1.0]]",
     "mrac.Gamma_x", "positive definite"),
    ("Gamma_r = 10.0", "Gamma_r = -1.0", "mrac.Gamma_r", "positive"),
    ("Gamma_r = 10.0", "Gamma_r = \"ten\"", "mrac.Gamma_r", "number"),
    ("y_max = 0.15", "y_max = -0.5", "limits.y_max", "greater"),
    ("projection = true", "projection = 1", "mrac.projection", "true or false"),
    ("gain_bounds = [60.0, 20.0, 60.0]", "gain_bounds = [60.0, 20.0]", "mrac.gain_bounds", "three"),
    ("gain_bounds = [60.0, 20.0, 60.0]", "gain_bounds = [60.0, 0.0, 60.0]", "mrac.gain_bounds",
     "positive"),
    ("dead_zone = 0.0 ", "dead_zone = -0.001 ", "mrac.dead_zone", "negative"),
    ("omega_m = 8.0", "omega_m = 0.0", "mrac.omega_m", "positive"),
    ("half_width = 0.04", "half_width = 0.0", "foot.half_width", "positive"),
    ("half_width = 0.04", "width = 0.04", "foot.width", "unknown key"),
    ("poles = [-6.0, -6.0]", "poles = [-6.0, 6.0]", "ankle.poles", "right half plane"),
    ("balance_pole = -0.5", "balance_pole = 0.5", "ankle.balance_pole", "left half plane"),
]


@pytest.mark.parametrize(("old", "new", "key", "words"), BAD, ids=[b[2] + ":" + b[3] for b in BAD])
def test_bad_input_names_the_key(tmp_path, old, new, key, words):
    path = _variant(tmp_path, old, new)
    with pytest.raises(ParamError) as info:
        load(path)
    assert info.value.key == key
    assert str(path) in str(info.value) and words in str(info.value)


@pytest.mark.parametrize(("old", "new", "key", "words"), BAD[:4] + BAD[7:8], ids=lambda x: str(x)[:12])
def test_cli_bad_input_exits_2_with_one_line(tmp_path, old, new, key, words):
    path = _variant(tmp_path, old, new)
    run = subprocess.run([sys.executable, "-m", "balance", "design", "--params", str(path), "--json"],
                         capture_output=True, text=True, cwd=REPO)
    assert run.returncode == 2
    assert run.stdout == ""
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and str(path) in lines[0]
    assert "Traceback" not in run.stderr


def test_singular_algebraic_loop_is_an_error():
    """Choose the observer pole that makes 1 - lam*(k1 + k2*K_e) vanish."""
    from codegen.programs import design

    p = load(PARAMS[0])
    d0 = design(p, "paper")
    k1, k2 = d0.tilt_loop.K
    s_o = -(1.0 / d0.first.lam - k1) / k2
    with pytest.raises(ParamError) as info:
        design(p.replace(observer_pole=s_o), "paper")
    assert info.value.key == "design.poles" and "singular" in str(info.value)


def test_a_near_singular_loop_is_refused_below_the_margin():
    """|1 - lam*(k1 + k2*K_e)| a little under LOOP_MARGIN is refused; the shipped paper
    scenario 4 (0.066) is not."""
    from codegen.programs import design
    from derive.designs.loops.cart_tilt import LOOP_MARGIN

    p = load(PARAMS[0])
    d0 = design(p, "paper")
    k1, k2 = d0.tilt_loop.K
    s_o = -((1.0 - 0.9 * LOOP_MARGIN) / d0.first.lam - k1) / k2
    with pytest.raises(ParamError) as info:
        design(p.replace(observer_pole=s_o), "paper")
    assert info.value.key == "design.poles" and "LOOP_MARGIN" in str(info.value)
    assert abs(design(load(PARAMS[3]), "paper").tilt_loop.loop_d) > LOOP_MARGIN


def test_gains_beyond_the_bound_are_refused_at_the_design_stage(tmp_path):
    """The corrected design at h = 14.96 mm: Eq. 11's b nearly vanishes and K reaches 1.1e4."""
    path = _variant(tmp_path, "h = 0.0 ", "h = 0.01496 ")
    run = subprocess.run([sys.executable, "-m", "balance", "design", "--params", str(path),
                          "--design", "corrected"], capture_output=True, text=True, cwd=REPO)
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert "design.poles: near singular" in run.stderr and "GAIN_BOUND" in run.stderr


def test_slow_observer_is_a_warning(tmp_path):
    path = _variant(tmp_path, "observer_pole = -10.0", "observer_pole = -2.0")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load(path)
    assert any("design.observer_pole" in str(w.message) for w in caught)


def test_slow_ankle_observer_is_a_warning(tmp_path):
    path = _variant(tmp_path, "observer_pole = -40.0", "observer_pole = -3.0")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load(path)
    assert any("ankle.observer_pole" in str(w.message) for w in caught)


def test_unreadable_file(tmp_path):
    with pytest.raises(ParamError) as info:
        load(tmp_path / "nope.toml")
    assert info.value.key == "file"


@pytest.mark.parametrize("path", PARAMS, ids=lambda p: p.stem)
def test_shipped_files_load(path):
    assert load(path).stem == path.stem


HARDWARE_BAD = [
    ("delay_steps = 1.5", "hardware.delay_steps", "whole number"),
    ("delay_steps = -1", "hardware.delay_steps", "[0, 100]"),
    ("delay_steps = true", "hardware.delay_steps", "whole number"),
    ("cart_lag = -0.01", "hardware.cart_lag", "negative"),
    ("ankle_lag = \"fast\"", "hardware.ankle_lag", "number"),
    ("cart_coulomb = -1.0", "hardware.cart_coulomb", "negative"),
    ("ankle_rate_max = 0.0", "hardware.ankle_rate_max", "positive"),
    ("theta_noise = -1e-3", "hardware.theta_noise", "negative"),
    ("theta_bias = nan", "hardware.theta_bias", "finite"),
    ("theta_lag = -0.005", "hardware.theta_lag", "negative"),
    ("encoder_resolution = -1e-5", "hardware.encoder_resolution", "negative"),
    ("encoder = 1e-5", "hardware.encoder", "unknown key"),
]


@pytest.mark.parametrize(("line", "key", "words"), HARDWARE_BAD,
                         ids=[b[1] + ":" + b[2] for b in HARDWARE_BAD])
def test_bad_hardware_names_the_key(tmp_path, line, key, words):
    path = tmp_path / "bad.toml"
    path.write_text(GOOD + f"\n[hardware]\n{line}\n")
    with pytest.raises(ParamError) as info:
        load(path)
    assert info.value.key == key and words in str(info.value)


def test_hardware_defaults_are_the_same_for_every_file(tmp_path):
    """A file without [hardware] gets the code's defaults; a partial table keeps the rest."""
    from derive.params import SCHEMA

    defaults = [{k: getattr(load(p), k) for k in SCHEMA["hardware"]} for p in PARAMS]
    assert all(d == defaults[0] for d in defaults) and defaults[0] == SCHEMA["hardware"]
    path = tmp_path / "partial.toml"
    path.write_text(GOOD + "\n[hardware]\ndelay_steps = 3\ntheta_bias = -0.01\n")
    p = load(path)
    assert p.delay_steps == 3 and p.theta_bias == -0.01 and p.cart_lag == SCHEMA["hardware"]["cart_lag"]


def test_an_unknown_key_suggests_the_nearest_known_one(tmp_path):
    path = _variant(tmp_path, "m = 4.1 ", "mm = 4.1 ")
    with pytest.raises(ParamError, match=r"robot\.mm: unknown key \(did you mean m\?\)"):
        load(path)
    path = _variant(tmp_path, "[robot]", "[robo]")
    with pytest.raises(ParamError, match=r"robo: unknown table \(did you mean robot\?\)"):
        load(path)


def _with_hardware(tmp_path, table: str, preset: str | None = None):
    if preset is not None:
        (tmp_path / "hardware").mkdir(exist_ok=True)
        (tmp_path / "hardware" / "servo.toml").write_text(preset)
    path = tmp_path / "robot.toml"
    path.write_text(PARAMS[0].read_text() + "\n[hardware]\n" + table)
    return path


WCK = (REPO / "params" / "hardware" / "wck-1413.toml").read_text()


def test_a_preset_fills_the_hardware_table_and_the_file_wins(tmp_path):
    path = _with_hardware(tmp_path, 'preset = "hardware/servo.toml"\nservo_damping = 0.2\n', WCK)
    p = load(path)
    assert (p.ankle_interface, p.servo_stall_torque, p.servo_damping) == ("position", 1.27, 0.2)
    plain = load(_with_hardware(tmp_path, "servo_damping = 0.2\n"))
    assert plain.ankle_interface == "torque" and plain.sha256 != p.sha256  # the hash covers the preset


def test_a_shipped_preset_resolves_from_a_file_outside_params(tmp_path):
    """The README's `preset = "hardware/wck-1413.toml"` in robots/mybot.toml: not beside the
    file, so from the shipped params/; a name in neither is refused naming both places."""
    p = load(_with_hardware(tmp_path, 'preset = "hardware/wck-1413.toml"\n'))
    assert p.ankle_interface == "position"
    places = (tmp_path / "hardware" / "nope.toml", REPO / "params" / "hardware" / "nope.toml")
    with pytest.raises(ParamError, match=re.escape(f"neither {places[0]} nor {places[1]}")):
        load(_with_hardware(tmp_path, 'preset = "hardware/nope.toml"\n'))


@pytest.mark.parametrize(("table", "preset", "message"), [
    ('ankle_interface = "current"\n', None, "hardware.ankle_interface: must be one of torque, position"),
    ('ankle_interface = "position"\n', None, "hardware.servo_stiffness: must be positive"),
    ('preset = "hardware/servo.toml"\nservo_bus_time = 0.02\n', WCK,
     "hardware.servo_bus_time: 0.02 s is more"),
    ('preset = "hardware/none.toml"\n', None, "hardware.preset: "),
    ('preset = "hardware/servo.toml"\n', "[robot]\nm = 1.0\n", "must hold one [hardware] table"),
])
def test_bad_servo_tables_are_refused_by_key(tmp_path, table, preset, message):
    with pytest.raises(ParamError, match=re.escape(message)):
        load(_with_hardware(tmp_path, table, preset))


def test_the_robot_keys_have_one_home():
    """derive/params.py SCHEMA["robot"]: the programs' inputs, the plants' robot[] and the
    sympy symbols are its keys, in its order."""
    from derive import program, symbols
    from derive.params import ROBOT_KEYS
    from sim.loop.plant import ROBOT_KEYS as PLANT_KEYS

    assert ROBOT_KEYS == ("L", "m", "M", "y_m", "b", "g", "I_c", "h")
    assert tuple(symbols.ROBOT) == ROBOT_KEYS == PLANT_KEYS == program.ROBOT_INPUTS
    assert program.INPUT_NAMES[: len(ROBOT_KEYS)] == ROBOT_KEYS
