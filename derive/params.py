"""Parameter files: TOML with the tables [robot], [limits], [design], [mrac], [foot], [ankle]
and the optional [hardware].

Every key is validated here; a bad file raises ParamError naming `table.key`.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from derive import imu
from derive.errors import UserError

REQUIRED = object()

SCHEMA: dict[str, dict[str, object]] = {
    "robot": {"L": REQUIRED, "m": REQUIRED, "M": REQUIRED, "y_m": REQUIRED, "b": REQUIRED,
              "g": 9.81, "I_c": 0.0, "h": 0.0},
    "limits": {"y_min": REQUIRED, "y_max": REQUIRED, "F_max": REQUIRED},
    "design": {"poles": REQUIRED, "observer_pole": REQUIRED, "Ts": REQUIRED},
    "mrac": {"Gamma_x": REQUIRED, "Gamma_r": REQUIRED, "Q": REQUIRED,
             # The toolchain's own designs (corrected, ankle-assist); the paper design keeps
             # Eq. 18 and the plain Eq. 37 law as published and ignores these.
             "omega_m": 8.0, "zeta_m": 1.0, "projection": True, "gain_bounds": [60.0, 20.0, 60.0],
             "projection_epsilon": 0.1, "dead_zone": 0.0, "freeze_when_saturated": True},
    "foot": {"half_width": 0.04, "cop_margin": 0.8},
    "ankle": {"poles": [-6.0, -6.0], "observer_pole": -40.0, "balance_pole": -0.5},
    # The robot's hardware in the simulated loop (sim/loop/hardware.py). The defaults are typical
    # of a small servo-driven humanoid, the same for every file; docs/guide.md states each reason.
    "hardware": {"delay_steps": 1, "cart_lag": 0.02, "ankle_lag": 0.02, "cart_coulomb": 0.5,
                 "ankle_rate_max": 50.0, "theta_noise": 1e-3, "theta_bias": 5e-3,
                 "theta_lag": 5e-3, "encoder_resolution": 5e-5,
                 # The ankle's interface (sim/loop/hardware.py Servo): "torque", a current-controlled
                 # actuator, or "position", a position servo whose stiffness turns a position
                 # command into torque; `preset` names a file whose [hardware] fills in the keys
                 # this table leaves out (params/hardware/wck-1413.toml).
                 "preset": "", "ankle_interface": "torque", "servo_stiffness": 0.0,
                 "servo_damping": 0.0, "servo_resolution": 0.0, "servo_stall_torque": 0.0,
                 "servo_no_load_speed": 0.0, "servo_bus_time": 0.0},
    # The IMU as the board reads it (derive/imu.py TABLE: each number's source).
    "imu": {key: default for key, (default, _, _) in imu.TABLE.items()},
    # The gyro-LQG design (derive/lqg.py Weights): LQR weights on theta, y - y_eq and the
    # ankle torque's integral, and on u_c and tau; the Kalman filter's process noise (a
    # torque and a force at the actuators' inputs, the gyro bias' walk, 1 sigma per sample).
    # Chosen with bench/gyro_lqg_weights.py against the gate's figures in both friction regimes.
    # r_dtau and r_duc weigh the change of each command from one sample to the next (0: off);
    # they trade the disk margin for fewer sign changes (the bench's frontier).
    "lqg": {"q_theta": 0.000214, "q_y": 9350.0, "q_tau_integral": 1.51, "r_u": 2.75,
            "r_tau": 0.63, "w_torque": 122.0, "w_force": 0.2, "w_bias": 2.67e-5,
            "r_dtau": 0.0, "r_duc": 0.0},
}
ANKLE_INTERFACES = ("torque", "position")
SERVO_KEYS = ("servo_stiffness", "servo_damping", "servo_resolution", "servo_stall_torque",
              "servo_no_load_speed", "servo_bus_time")
STRINGS = {"hardware.preset", "hardware.ankle_interface", "imu.model"}
PREFIXED = {"ankle", "imu", "lqg"}  # [ankle] keys become ankle_<key> fields (ankle.poles -> ankle_poles)

POSITIVE = {"robot.L", "robot.m", "robot.M", "robot.y_m", "robot.g", "design.Ts",
            "limits.F_max", "mrac.Gamma_r", "mrac.omega_m", "mrac.zeta_m", "mrac.projection_epsilon",
            "foot.half_width", "imu.mount_height", "imu.sample_rate", "imu.filter_time_constant",
            "lqg.r_u", "lqg.r_tau"}
NON_NEGATIVE = {"robot.b", "robot.I_c", "robot.h", "mrac.dead_zone", "hardware.cart_lag",
                "hardware.ankle_lag", "hardware.cart_coulomb", "hardware.theta_noise",
                "hardware.theta_lag", "hardware.encoder_resolution",
                *(f"hardware.{k}" for k in SERVO_KEYS), "imu.accel_noise_density",
                "imu.gyro_noise_density", "lqg.q_theta", "lqg.q_y", "lqg.q_tau_integral",
                "lqg.w_torque", "lqg.w_force", "lqg.w_bias", "lqg.r_dtau", "lqg.r_duc"}
POSITIVE_HARDWARE = {"hardware.ankle_rate_max"}
INTEGERS = {"hardware.delay_steps"}
CHOICES = {"imu.model": imu.MODELS, "imu.dlpf": tuple(imu.DLPF),
           "imu.accel_full_scale": tuple(int(k) for k in imu.ACCEL_LSB_PER_G),
           "imu.gyro_full_scale": tuple(int(k) for k in imu.GYRO_LSB_PER_DPS)}
MAX_DELAY_STEPS = 100
BOOLEANS = {"mrac.projection", "mrac.freeze_when_saturated"}
NEGATIVE = {"design.observer_pole", "ankle.observer_pole", "ankle.balance_pole"}
MATRICES = {"mrac.Gamma_x", "mrac.Q"}


class ParamError(UserError):
    """A parameter file that cannot be used; str() is the one line shown to the user."""

    def __init__(self, path: str | Path, key: str, message: str) -> None:
        self.path, self.key = str(path), key
        super().__init__(f"{path}: {key}: {message}")


@dataclass(frozen=True)
class Params:
    path: str
    stem: str
    sha256: str
    L: float
    m: float
    M: float
    y_m: float
    b: float
    g: float
    I_c: float
    h: float
    y_min: float
    y_max: float
    F_max: float
    poles: tuple[float, float]
    observer_pole: float
    Ts: float
    Gamma_x: tuple[tuple[float, float], tuple[float, float]]
    Gamma_r: float
    Q: tuple[tuple[float, float], tuple[float, float]]
    omega_m: float = 8.0
    zeta_m: float = 1.0
    projection: bool = True
    gain_bounds: tuple[float, float, float] = (60.0, 20.0, 60.0)
    projection_epsilon: float = 0.1
    dead_zone: float = 0.0
    freeze_when_saturated: bool = True
    half_width: float = 0.04
    cop_margin: float = 0.8
    ankle_poles: tuple[float, float] = (-6.0, -6.0)
    ankle_observer_pole: float = -40.0
    ankle_balance_pole: float = -0.5
    delay_steps: int = SCHEMA["hardware"]["delay_steps"]  # type: ignore[assignment]
    cart_lag: float = SCHEMA["hardware"]["cart_lag"]  # type: ignore[assignment]
    ankle_lag: float = SCHEMA["hardware"]["ankle_lag"]  # type: ignore[assignment]
    cart_coulomb: float = SCHEMA["hardware"]["cart_coulomb"]  # type: ignore[assignment]
    ankle_rate_max: float = SCHEMA["hardware"]["ankle_rate_max"]  # type: ignore[assignment]
    theta_noise: float = SCHEMA["hardware"]["theta_noise"]  # type: ignore[assignment]
    theta_bias: float = SCHEMA["hardware"]["theta_bias"]  # type: ignore[assignment]
    theta_lag: float = SCHEMA["hardware"]["theta_lag"]  # type: ignore[assignment]
    encoder_resolution: float = SCHEMA["hardware"]["encoder_resolution"]  # type: ignore[assignment]
    preset: str = ""
    ankle_interface: str = "torque"
    servo_stiffness: float = 0.0
    servo_damping: float = 0.0
    servo_resolution: float = 0.0
    servo_stall_torque: float = 0.0
    servo_no_load_speed: float = 0.0
    servo_bus_time: float = 0.0
    imu_model: str = SCHEMA["imu"]["model"]  # type: ignore[assignment]
    imu_mount_height: float = SCHEMA["imu"]["mount_height"]  # type: ignore[assignment]
    imu_lateral_offset: float = SCHEMA["imu"]["lateral_offset"]  # type: ignore[assignment]
    imu_accel_noise_density: float = SCHEMA["imu"]["accel_noise_density"]  # type: ignore[assignment]
    imu_gyro_noise_density: float = SCHEMA["imu"]["gyro_noise_density"]  # type: ignore[assignment]
    imu_accel_bias: float = SCHEMA["imu"]["accel_bias"]  # type: ignore[assignment]
    imu_gyro_bias: float = SCHEMA["imu"]["gyro_bias"]  # type: ignore[assignment]
    imu_gyro_bias_drift: float = SCHEMA["imu"]["gyro_bias_drift"]  # type: ignore[assignment]
    imu_dlpf: int = SCHEMA["imu"]["dlpf"]  # type: ignore[assignment]
    imu_accel_full_scale: int = SCHEMA["imu"]["accel_full_scale"]  # type: ignore[assignment]
    imu_gyro_full_scale: int = SCHEMA["imu"]["gyro_full_scale"]  # type: ignore[assignment]
    imu_sample_rate: float = SCHEMA["imu"]["sample_rate"]  # type: ignore[assignment]
    imu_filter_time_constant: float = SCHEMA["imu"]["filter_time_constant"]  # type: ignore[assignment]
    lqg_q_theta: float = SCHEMA["lqg"]["q_theta"]  # type: ignore[assignment]
    lqg_q_y: float = SCHEMA["lqg"]["q_y"]  # type: ignore[assignment]
    lqg_q_tau_integral: float = SCHEMA["lqg"]["q_tau_integral"]  # type: ignore[assignment]
    lqg_r_u: float = SCHEMA["lqg"]["r_u"]  # type: ignore[assignment]
    lqg_r_tau: float = SCHEMA["lqg"]["r_tau"]  # type: ignore[assignment]
    lqg_w_torque: float = SCHEMA["lqg"]["w_torque"]  # type: ignore[assignment]
    lqg_w_force: float = SCHEMA["lqg"]["w_force"]  # type: ignore[assignment]
    lqg_w_bias: float = SCHEMA["lqg"]["w_bias"]  # type: ignore[assignment]
    lqg_r_dtau: float = SCHEMA["lqg"]["r_dtau"]  # type: ignore[assignment]
    lqg_r_duc: float = SCHEMA["lqg"]["r_duc"]  # type: ignore[assignment]

    def robot(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in SCHEMA["robot"]}

    def imu(self) -> dict[str, object]:
        """The [imu] table's values, by key."""
        return {k: getattr(self, f"imu_{k}") for k in SCHEMA["imu"]}

    def replace(self, **changes: object) -> Params:
        fields = {**self.__dict__, **changes}
        return Params(**fields)


ROBOT_KEYS = tuple(SCHEMA["robot"])  # the robot's keys: the programs' and the plants' inputs
CONTROLLER_TABLES = tuple(t for t in SCHEMA if t != "hardware")  # [hardware] is the simulated loop's
# ... but for the keys that shape the generated C: the ankle's interface and its servo
# (balance.h's BALANCE_ANKLE_POSITION, the torque bound, balance_ankle_position)
SHAPING_HARDWARE = ("hardware.preset", "hardware.ankle_interface", *(f"hardware.{k}" for k in SERVO_KEYS))


def values(p: Params) -> dict[str, object]:
    """Every key of a loaded file as `table.key` -> value (lists for tuples), defaults filled in."""
    def plain(v: object) -> object:
        return [plain(x) for x in v] if isinstance(v, tuple) else v

    return {f"{table}.{key}": plain(getattr(p, _field(f"{table}.{key}")))
            for table, keys in SCHEMA.items() for key in keys}


def load(path: str | Path) -> Params:
    path = Path(path)
    try:
        raw_bytes = path.read_bytes()
    except OSError as exc:
        raise ParamError(path, "file", f"cannot read ({exc.strerror})") from None
    try:
        raw = tomllib.loads(raw_bytes.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ParamError(path, "file", f"not valid TOML ({exc})") from None
    preset_bytes = _with_preset(path, raw)
    values = _flatten(path, raw)
    _check_values(path, values)
    return Params(
        path=str(path), stem=path.stem, sha256=hashlib.sha256(raw_bytes + preset_bytes).hexdigest(),
        **{_field(k): v for k, v in values.items()},
    )


SHIPPED_PARAMS = Path(__file__).resolve().parent.parent / "params"  # the presets shipped with the toolchain


def _with_preset(path: Path, raw: dict) -> bytes:
    """Fill [hardware] from its `preset` file (relative to this file, else to the shipped
    params/: `hardware/wck-1413.toml` works from robots/ too), keys given here first; returns
    the preset's bytes, which the file's hash covers too."""
    hardware = raw.get("hardware")
    if not isinstance(hardware, dict) or not hardware.get("preset"):
        return b""
    name = hardware["preset"]
    if not isinstance(name, str):
        raise ParamError(path, "hardware.preset", f"must be a file name, got {name!r}")
    places = [path.parent / name, SHIPPED_PARAMS / name]
    preset = next((p for p in places if p.is_file()), places[0])
    try:
        data = preset.read_bytes()
        table = tomllib.loads(data.decode("utf-8"))
    except OSError as exc:
        looked = " nor ".join(str(p) for p in dict.fromkeys(places))
        raise ParamError(path, "hardware.preset", f"{name}: neither {looked} can be read "
                         f"({exc.strerror})" if len(set(places)) > 1 else
                         f"{preset}: cannot read ({exc.strerror})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ParamError(path, "hardware.preset", f"{preset}: not valid TOML ({exc})") from None
    given = table.get("hardware")
    if set(table) != {"hardware"} or not isinstance(given, dict) or "preset" in given:
        raise ParamError(path, "hardware.preset", f"{preset}: must hold one [hardware] table "
                         "and no preset of its own")
    raw["hardware"] = {**given, **hardware}
    return data


def _field(key: str) -> str:
    table, name = key.split(".")
    return f"{table}_{name}" if table in PREFIXED else name


def _flatten(path: Path, raw: dict) -> dict[str, object]:
    for table in raw:
        if table not in SCHEMA:
            raise ParamError(path, table, "unknown table" + _did_you_mean(table, SCHEMA))
    values: dict[str, object] = {}
    for table, keys in SCHEMA.items():
        given = raw.get(table, {})
        if not isinstance(given, dict):
            raise ParamError(path, table, "must be a table")
        for key in given:
            if key not in keys:
                raise ParamError(path, f"{table}.{key}", "unknown key" + _did_you_mean(key, keys))
        for key, default in keys.items():
            if key in given:
                values[f"{table}.{key}"] = given[key]
            elif default is REQUIRED:
                raise ParamError(path, f"{table}.{key}", "missing")
            else:
                values[f"{table}.{key}"] = default
    return values


def _did_you_mean(name: str, known: dict[str, object]) -> str:
    import difflib

    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.5)
    return f" (did you mean {close[0]}?)" if close else f" (known: {', '.join(known)})"


def _number(path: Path, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParamError(path, key, f"must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ParamError(path, key, f"must be finite, got {value!r}")
    return float(value)


def _matrix(path: Path, key: str, value: object) -> tuple[tuple[float, float], tuple[float, float]]:
    if not (isinstance(value, list) and len(value) == 2
            and all(isinstance(row, list) and len(row) == 2 for row in value)):
        raise ParamError(path, key, "must be a 2x2 matrix [[a, b], [c, d]]")
    mat = np.array([[_number(path, key, x) for x in row] for row in value])
    if not np.allclose(mat, mat.T, rtol=1e-12, atol=0.0):
        raise ParamError(path, key, "must be symmetric")
    if np.linalg.eigvalsh(mat).min() <= 0.0:
        raise ParamError(path, key, "must be positive definite")
    return (tuple(mat[0]), tuple(mat[1]))


def _check_values(path: Path, values: dict[str, object]) -> None:
    for key, value in list(values.items()):
        if key in MATRICES:
            values[key] = _matrix(path, key, value)
        elif key in ("design.poles", "ankle.poles"):
            values[key] = _poles(path, key, value)
        elif key in BOOLEANS:
            if not isinstance(value, bool):
                raise ParamError(path, key, f"must be true or false, got {value!r}")
        elif key == "mrac.gain_bounds":
            values[key] = _bounds(path, key, value)
        elif key in INTEGERS:
            values[key] = _count(path, key, value)
        elif key in CHOICES:
            if isinstance(value, bool) or value not in CHOICES[key]:
                raise ParamError(path, key, f"must be one of {', '.join(map(str, CHOICES[key]))}, "
                                 f"got {value!r}")
        elif key in STRINGS:
            if not isinstance(value, str):
                raise ParamError(path, key, f"must be a string, got {value!r}")
        else:
            values[key] = _number(path, key, value)
    for key in POSITIVE | POSITIVE_HARDWARE:
        if values[key] <= 0.0:
            raise ParamError(path, key, f"must be positive, got {values[key]}")
    for key in NON_NEGATIVE:
        if values[key] < 0.0:
            raise ParamError(path, key, f"must not be negative, got {values[key]}")
    if not 0.0 < values["foot.cop_margin"] <= 1.0:
        raise ParamError(path, "foot.cop_margin",
                         f"must be in (0, 1] (a fraction of the sole), got {values['foot.cop_margin']}")
    for key in NEGATIVE:
        if values[key] >= 0.0:
            raise ParamError(path, key, f"must be in the open left half plane, got {values[key]}")
    _check_servo(path, values)
    if values["limits.y_min"] >= values["limits.y_max"]:
        raise ParamError(path, "limits.y_max", "must be greater than limits.y_min")
    for table in ("design", "ankle"):
        observer, poles = values[f"{table}.observer_pole"], values[f"{table}.poles"]
        if observer > min(poles):
            warnings.warn(f"{path}: {table}.observer_pole: {observer} is slower than the "
                          f"controller poles {list(poles)}", stacklevel=2)


def _check_servo(path: Path, values: dict[str, object]) -> None:
    interface = values["hardware.ankle_interface"]
    if interface not in ANKLE_INTERFACES:
        raise ParamError(path, "hardware.ankle_interface",
                         f"must be one of {', '.join(ANKLE_INTERFACES)}, got {interface!r}")
    if interface != "position":
        return
    for key in ("servo_stiffness", "servo_stall_torque", "servo_no_load_speed", "ankle_lag"):
        if values[f"hardware.{key}"] <= 0.0:
            raise ParamError(path, f"hardware.{key}", "must be positive for a position servo "
                             "(ankle_lag: its torque response)")
    bus, Ts = values["hardware.servo_bus_time"], values["design.Ts"]
    if bus > values["hardware.delay_steps"] * Ts:
        raise ParamError(path, "hardware.servo_bus_time", f"{bus} s is more than the "
                         f"{values['hardware.delay_steps']} samples of delay_steps the loop models")


def check_scalar(source: str | Path, key: str, value: object) -> float:
    """One number checked as the parameter file checks it (finite, and its sign where the key
    has one); the command line's --robot uses it with source '--robot'."""
    number = _number(Path(str(source)), key, value)
    if key in POSITIVE | POSITIVE_HARDWARE and number <= 0.0:
        raise ParamError(source, key, f"must be positive, got {number}")
    if key in NON_NEGATIVE and number < 0.0:
        raise ParamError(source, key, f"must not be negative, got {number}")
    return number


def _count(path: Path, key: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ParamError(path, key, f"must be a whole number of samples, got {value!r}")
    if not 0 <= value <= MAX_DELAY_STEPS:
        raise ParamError(path, key, f"must be in [0, {MAX_DELAY_STEPS}], got {value}")
    return value


def _bounds(path: Path, key: str, value: object) -> tuple[float, float, float]:
    if not (isinstance(value, list) and len(value) == 3):
        raise ParamError(path, key, "must be a list of three bounds [k_x1, k_x2, k_r]")
    bounds = tuple(_number(path, key, x) for x in value)
    if min(bounds) <= 0.0:
        raise ParamError(path, key, f"bounds must be positive, got {list(bounds)}")
    return bounds  # type: ignore[return-value]


def _poles(path: Path, key: str, value: object) -> tuple[float, float]:
    if not (isinstance(value, list) and len(value) == 2):
        raise ParamError(path, key, "must be a list of two real poles [mu1, mu2]")
    poles = tuple(_number(path, key, p) for p in value)
    for p in poles:
        if p >= 0.0:
            raise ParamError(path, key, f"pole {p} is in the closed right half plane")
    return poles  # type: ignore[return-value]


def rewrite(path: str | Path, changes: dict[str, tuple[object, str]], header: list[str],
            out: str | Path) -> str:
    """The text of parameter file `path` with `changes` (`table.key` -> (value, comment))
    written in: a key's line keeps its place with the new value and comment, a key the file
    leaves out is added to its table (the table at the end if the file has none), and the
    header's lines open the file as comments. A preset path is kept pointing at the same file
    from `out`'s folder. The caller validates the result (load) before it replaces anything."""
    import os
    import re

    path, out = Path(path), Path(out)
    lines = path.read_text(encoding="utf-8").splitlines()
    pending = dict(changes)
    preset = re.compile(r'^(\s*preset\s*=\s*)"([^"]*)"(.*)$')
    assignment = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*=")
    table, last_line, body = "", {}, []
    for line in lines:
        header_match = re.match(r"^\s*\[([A-Za-z_]+)\]", line)
        if header_match:
            table = header_match.group(1)
        key_match = assignment.match(line)
        key = f"{table}.{key_match.group(1)}" if key_match and table else None
        if key in pending:
            value, comment = pending.pop(key)
            line = f"{key.split('.')[1]} = {_toml_value(value)}  # {comment}"
        elif key == "hardware.preset" and (m := preset.match(line)):
            moved = os.path.relpath((path.parent / m.group(2)).resolve(), out.parent.resolve())
            line = f'{m.group(1)}"{moved}"{m.group(3)}'
        body.append(line)
        if key_match and table:
            last_line[table] = len(body)
    for key, (value, comment) in sorted(pending.items(), key=lambda kv: -last_line.get(
            kv[0].split(".")[0], len(body))):
        table, name = key.split(".")
        entry = f"{name} = {_toml_value(value)}  # {comment}"
        if table in last_line:
            body.insert(last_line[table], entry)
        else:
            body += ["", f"[{table}]", entry]
            last_line[table] = len(body)
    return "\n".join([*(f"# {h}" if h else "#" for h in header), "", *body]) + "\n"


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(float(f"{value:.6g}"))
    raise TypeError(f"no TOML form for {value!r}")
