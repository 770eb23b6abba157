"""One definition of a fall: derive/safety.py, read by the simulator and written into balance.h."""

import math
import re

import numpy as np

from derive import safety
from derive.params import load
from sim.loop import simulate as sim

from ..conftest import PARAMS, REPO


def test_the_simulator_judges_by_the_same_numbers():
    assert sim.FALL_THETA == safety.FALL_THETA_RAD == math.radians(30.0)


def test_balance_h_carries_the_fall_and_arming_criteria_of_its_parameter_file():
    for path in PARAMS:
        p = load(path)
        header = (REPO / "generated" / "ankle-assist" / p.stem / "c" / "balance.h").read_text()
        defines = dict(re.findall(r"#define BALANCE_(\w+) (\S+?)[uf]? ", header))
        for key, value in safety.safety_constants(p).items():
            assert float(defines[key.upper()]) == np.float32(value), key
        for name, value, _ in safety.SUPERVISOR_STATUS:
            assert f"#define BALANCE_STATUS_{name} 0x{value:05X}u" in header


def test_status_bits_do_not_overlap_and_decode():
    from derive.contract import STATUS

    values = [v for _, v, *_ in STATUS] + [v for _, v, _ in safety.SUPERVISOR_STATUS]
    assert len(set(values)) == len(values) and max(values) < 1 << safety.OVERRUN_SHIFT
    word = safety.SUPERVISOR_BIT["CUT_OFF"] | safety.SUPERVISOR_BIT["FALL_TILT"] | 0x01 | (7 << 24)
    assert safety.decode(word) == ["INPUT_NONFINITE", "CUT_OFF", "FALL_TILT"]
    assert safety.overruns(word) == 7


def test_the_tipping_limit_needs_more_than_tip_time():
    """A torque at the sole's limit for TIP_TIME_S is not yet a fall; one sample more is."""
    p = load(PARAMS[0])
    rec = sim._Recorder(10, 1)
    x = np.array([[0.0, 0.0, p.y_min + 0.05, 0.0]])
    sole = np.array([1.0])
    n = safety.samples(safety.TIP_TIME_S, p.Ts)
    for k in range(n):
        rec.judge(k, x, p, np.array([1.0]), sole)
    assert not rec.fell[0]
    rec.judge(n, x, p, np.array([1.0]), sole)
    assert rec.fell[0] and rec.reason[0] == "tipping_onset"
