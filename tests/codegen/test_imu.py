"""The board's tilt filter: the generated C (float32, as the firmware builds it) and the
generated Python give the same bits, and the filter reads the tilt the accelerometer and the
gyro imply."""

from __future__ import annotations

import ctypes
import importlib.util
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from codegen.generate import environment, imu_context
from derive.imu import ATAN_ERROR, Imu
from derive.params import load

PARAMS = Path(__file__).resolve().parents[2] / "params" / "scenario1.toml"
CFLAGS = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wdouble-promotion",
          "-Wconversion", "-O2", "-fPIC", "-shared", "-ffp-contract=off"]


@pytest.fixture(scope="module")
def filters(tmp_path_factory: pytest.TempPathFactory) -> tuple[object, ctypes.CDLL]:
    """The filter of scenario1.toml rendered, the Python loaded and the C built for the host."""
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("no host C compiler")
    out = tmp_path_factory.mktemp("imu")
    ctx = {**imu_context(load(PARAMS)), "banner": "test"}
    env = environment()
    for name in ("balance_imu.h", "balance_imu.c", "balance_imu.py"):
        (out / name).write_text(env.get_template(f"{name}.jinja").render(**ctx))
    subprocess.run([gcc, *CFLAGS, "-o", str(out / "libimu.so"), str(out / "balance_imu.c"), "-lm"],
                   check=True)
    spec = importlib.util.spec_from_file_location("balance_imu_test", out / "balance_imu.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    lib = ctypes.CDLL(str(out / "libimu.so"))
    return module, lib


class _State(ctypes.Structure):
    _fields_ = [("tilt", ctypes.c_float), ("started", ctypes.c_float), ("sign", ctypes.c_float)]


def _c_run(lib: ctypes.CDLL, counts: np.ndarray, sign: float) -> np.ndarray:
    state, theta, rate = _State(), ctypes.c_float(), ctypes.c_float()
    lib.balance_imu_init(ctypes.byref(state), ctypes.c_float(sign))
    out = np.empty((len(counts), 2), dtype=np.float32)
    for k, (ay, az, gx) in enumerate(counts):
        lib.balance_imu_step(ctypes.byref(state), ctypes.c_int16(int(ay)), ctypes.c_int16(int(az)),
                             ctypes.c_int16(int(gx)), ctypes.byref(theta), ctypes.byref(rate))
        out[k] = theta.value, rate.value
    return out


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_c_and_python_filters_agree_bit_for_bit(filters: tuple, sign: float) -> None:
    module, lib = filters
    rng = np.random.default_rng(7)
    runs, steps = 3, 400
    counts = rng.integers(-32768, 32768, size=(steps, runs, 3)).astype(np.int16)
    counts[:50, :, :2] = 0          # a zero vector: the arctangent's guarded division
    counts[50:60, :, 0] = -32768    # full scale, both signs
    state = module.init(runs, sign)
    python = np.stack([np.stack(module.step(state, *counts[k].T)) for k in range(steps)])
    for run in range(runs):
        c = _c_run(lib, counts[:, run], sign)
        assert python[:, 0, run].tobytes() == c[:, 0].tobytes()
        assert python[:, 1, run].tobytes() == c[:, 1].tobytes()


def test_first_sample_is_the_accelerometers_tilt(filters: tuple) -> None:
    module, _ = filters
    angles = np.linspace(-np.pi, np.pi, 2001)
    ay, az = np.round(16000 * np.sin(angles)), np.round(16000 * np.cos(angles))
    theta, _ = module.step(module.init(len(angles)), ay.astype(np.int16), az.astype(np.int16),
                           np.zeros(len(angles), dtype=np.int16))
    exact = np.arctan2(ay, az)
    wrapped = np.angle(np.exp(1j * (theta.astype(float) - exact)))
    assert np.abs(wrapped).max() <= ATAN_ERROR + 1e-6


def test_gyro_rate_and_blend(filters: tuple) -> None:
    """At rest at 0.1 rad with a constant rate reading, theta_dot is the rate in rad/s and the
    tilt moves by about rate T_s a sample, pulled back toward the accelerometer's tilt."""
    module, _ = filters
    imu = Imu.of(load(PARAMS).imu(), 9.81)
    state = module.init(1)
    ay, az = np.int16(round(16000 * np.sin(0.1))), np.int16(round(16000 * np.cos(0.1)))
    start, _ = module.step(state, ay, az, np.int16(0))
    theta, rate = module.step(state, ay, az, np.int16(1000))
    assert rate[0] == np.float32(np.float32(1000) * np.float32(imu.gyro_lsb))
    blend = imu.filter_time_constant / (imu.filter_time_constant + 0.01)
    assert theta[0] == pytest.approx(blend * (start[0] + rate[0] * 0.01) + (1 - blend) * start[0],
                                     abs=1e-6)
    assert start[0] == pytest.approx(0.1, abs=ATAN_ERROR + 1e-4)  # + a count's rounding
