"""The IMU as the board reads it: an MPU-6000 on the STM32F405 board, mounted on the body at
`mount_height` above the ankle D and `lateral_offset` toward the cart's side.

- What each channel reads (`specific_force`, sympy): the accelerometer measures specific
  force at its mount point, the acceleration of that point minus gravity, from the same
  kinematics as the plant (derive/lagrange.py axes); the gyro measures the body's rate.
  The body's acceleration comes from the full equations of motion, so the cart's reaction
  and the ankle torque reach the accelerometer.
- The board's tilt filter (`FILTER`): a complementary filter on the raw counts, stated once
  as a straight-line float32 program that codegen/imu.py prints to C (the firmware) and to
  numpy (the simulator). Only IEEE operations that round the same in both languages are
  used: + - * /, comparisons and selections; the arctangent is a polynomial
  (Abramowitz & Stegun 4.4.49, |error| <= 1.2e-5 rad), not a library call, so the C and the
  Python filter agree bit for bit.

The numbers of the MPU-6000 come from its product specification (PS-MPU-6000A-00 rev 3.4)
and register map (RM-MPU-6000A-00 rev 4.2): noise densities, full scales, LSBs and the
DLPF table. Two are estimates of this robot, marked so: the mount height and the residual
biases after calibration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

MODELS = ("mpu6000", "white_tilt")  # white_tilt: [hardware] theta_noise, theta_bias, theta_lag

# RM-MPU-6000A-00 register 26 (CONFIG) DLPF_CFG -> (accel bandwidth Hz, accel delay s,
# gyro bandwidth Hz, gyro delay s)
DLPF = {0: (260.0, 0.0, 256.0, 0.98e-3), 1: (184.0, 2.0e-3, 188.0, 1.9e-3),
        2: (94.0, 3.0e-3, 98.0, 2.8e-3), 3: (44.0, 4.9e-3, 42.0, 4.8e-3),
        4: (21.0, 8.5e-3, 20.0, 8.3e-3), 5: (10.0, 13.8e-3, 10.0, 13.4e-3),
        6: (5.0, 19.0e-3, 5.0, 18.6e-3)}
# register 28 AFS_SEL: full scale g -> LSB per g; register 27 FS_SEL: deg/s -> LSB per deg/s
ACCEL_LSB_PER_G = {2: 16384.0, 4: 8192.0, 8: 4096.0, 16: 2048.0}
GYRO_LSB_PER_DPS = {250: 131.0, 500: 65.5, 1000: 32.8, 2000: 16.4}
STANDARD_GRAVITY = 9.80665  # m/s^2 per g, as the datasheet's g
COUNTS = (-32768, 32767)    # the 16-bit output registers
# The burst read from ACCEL_XOUT_H (register 59) to GYRO_ZOUT_L (72): seven big-endian int16s.
# The STM32F405 board file filters the tilt from this burst, read over SPI1 or, in HIL, sent
# by the host (the link's sensors_imu frame).
BURST_FIRST_REGISTER = 0x3B
BURST = ("accel_x", "accel_y", "accel_z", "temperature", "gyro_x", "gyro_y", "gyro_z")
BURST_BYTES = 2 * len(BURST)


def burst_bytes(readings: dict[str, int]) -> bytes:
    """The burst's bytes as the MPU-6000 sends them; a register not in `readings` reads 0."""
    import struct

    return struct.pack(f">{len(BURST)}h", *(int(readings.get(name, 0)) for name in BURST))

# The [imu] table: key -> (default, unit, where the number comes from). `balance report`
# writes this table into docs/guide.md.
TABLE = {
    "model": ("mpu6000", "-", "mpu6000: the board's IMU (the STM32F405 board file reads it), "
              "the keys below; white_tilt: the simpler model, the tilt with [hardware] "
              "theta_noise, theta_bias and theta_lag, the gyro's rate with white noise"),
    "mount_height": (0.46, "m", "ESTIMATE: the actuator board on the torso's back, 4 cm above "
                     "the hip B (L = 0.42 m above the ankle)"),
    "lateral_offset": (0.0, "m", "ESTIMATE: on the leg's axis (+ toward the cart's side)"),
    "accel_noise_density": (400.0, "ug/sqrt(Hz)", "datasheet: accelerometer noise spectral "
                            "density, 400 ug/sqrt(Hz)"),
    "gyro_noise_density": (0.005, "deg/s/sqrt(Hz)", "datasheet: gyro rate noise spectral "
                           "density, 0.005 deg/s/sqrt(Hz)"),
    "accel_bias": (5.0, "mg", "ESTIMATE: residual on the tilt axis after the mount is "
                   "levelled (datasheet: +-50 mg before calibration); 5 mg is 5 mrad of tilt"),
    "gyro_bias": (0.1, "deg/s", "ESTIMATE: residual after a start-up calibration at rest "
                  "(datasheet: +-20 deg/s before calibration)"),
    "gyro_bias_drift": (0.001, "deg/s per s", "ESTIMATE: warm-up drift of the zero-rate output "
                        "(datasheet: +-20 deg/s over -40 to 85 C)"),
    "dlpf": (3, "DLPF_CFG", "the board file writes CONFIG = 3: accel 44 Hz (4.9 ms), gyro 42 Hz "
             "(4.8 ms)"),
    "accel_full_scale": (2, "g", "the board file leaves ACCEL_CONFIG at its reset value, +-2 g "
                         "(16384 LSB per g)"),
    "gyro_full_scale": (500, "deg/s", "the board file writes GYRO_CONFIG = 0x08, +-500 deg/s "
                        "(65.5 LSB per deg/s)"),
    "sample_rate": (1000.0, "Hz", "the sensors' output rate with the DLPF on (SMPLRT_DIV 0); "
                    "the board reads the latest at each control tick"),
    "filter_time_constant": (0.5, "s", "the board's complementary filter: below 1/(2 pi 0.5 s) "
                             "the tilt follows the accelerometer, above it the gyro"),
}


@dataclass(frozen=True)
class Imu:
    """One IMU model's numbers, in SI units (rad, m/s^2, s)."""

    mount_height: float
    lateral_offset: float
    accel_sigma: float      # m/s^2 per sample, each axis
    gyro_sigma: float       # rad/s per sample
    accel_bias: float       # m/s^2 on the Y (tilt) axis
    gyro_bias: float        # rad/s
    gyro_bias_drift: float  # rad/s per s
    lag: float              # s, the DLPF as a first-order lag (both channels)
    accel_lsb: float        # m/s^2 per count
    gyro_lsb: float         # rad/s per count
    filter_time_constant: float
    g: float                # m/s^2, the gravity it reads at rest (the robot's g)

    @classmethod
    def of(cls, values: dict[str, object], g: float) -> Imu:
        """From the [imu] table's values (datasheet units) and the robot's g."""
        accel_hz, _, gyro_hz, gyro_delay = DLPF[int(values["dlpf"])]
        nyquist = float(values["sample_rate"]) / 2.0
        deg = math.pi / 180.0
        return cls(
            mount_height=float(values["mount_height"]),
            lateral_offset=float(values["lateral_offset"]),
            accel_sigma=float(values["accel_noise_density"]) * 1e-6 * STANDARD_GRAVITY
            * noise_bandwidth(accel_hz, nyquist) ** 0.5,
            gyro_sigma=float(values["gyro_noise_density"]) * deg * noise_bandwidth(gyro_hz, nyquist) ** 0.5,
            accel_bias=float(values["accel_bias"]) * 1e-3 * STANDARD_GRAVITY,
            gyro_bias=float(values["gyro_bias"]) * deg,
            gyro_bias_drift=float(values["gyro_bias_drift"]) * deg,
            lag=dlpf_lag(int(values["dlpf"])),
            accel_lsb=STANDARD_GRAVITY / ACCEL_LSB_PER_G[int(values["accel_full_scale"])],
            gyro_lsb=deg / GYRO_LSB_PER_DPS[int(values["gyro_full_scale"])],
            filter_time_constant=float(values["filter_time_constant"]),
            g=float(g),
        )


def noise_bandwidth(bandwidth_hz: float, nyquist_hz: float) -> float:
    """Hz: the equivalent noise bandwidth of the DLPF taken as first order (pi/2 of its
    -3 dB bandwidth), within the output rate's Nyquist band."""
    return min(math.pi / 2.0 * bandwidth_hz, nyquist_hz)


def dlpf_lag(cfg: int) -> float:
    """s: the DLPF as one first-order lag for both channels, its time constant the gyro's
    delay (the datasheet gives delays; the accelerometer's is within 1 ms of it)."""
    return DLPF[cfg][3]


@cache
def specific_force() -> tuple[object, object]:
    """(f_y, f_z): specific force at the mount point along the IMU's Y and Z axes, in theta,
    theta_dot, theta_ddot, the mount (r, d) and g. Z runs along the leg (z2), Y across it
    away from the cart (-y2), so that at rest f_y = g sin(theta) and f_z = g cos(theta)."""
    import sympy as sp

    from derive.lagrange import axes
    from derive.symbols import g, t, to_plain

    r, d = mount_symbols()
    e_z2, e_y2 = axes()
    point = r * e_z2 + d * e_y2
    f = point.diff(t, 2) + sp.Matrix([0, g])
    return (sp.simplify(to_plain(-f.dot(e_y2))), sp.simplify(to_plain(f.dot(e_z2))))


@cache
def accel_tilt_linear() -> tuple[object, object]:
    """The accelerometer's tilt atan2(f_y, f_z) to first order about rest:
    d/d theta and d/d theta_ddot (theta_dot enters at second order only)."""
    import sympy as sp

    from derive.symbols import theta, theta_d, theta_dd

    f_y, f_z = specific_force()
    tilt = sp.atan2(f_y, f_z)
    rest = {theta: 0, theta_d: 0, theta_dd: 0}
    return tuple(sp.simplify(sp.diff(tilt, s).subs(rest)) for s in (theta, theta_dd))


def mount_symbols() -> tuple[object, object]:
    """r_imu, d_imu: the mount height above the ankle and the lateral offset."""
    import sympy as sp

    return sp.Symbol("r_imu", positive=True), sp.Symbol("d_imu", real=True)


# --- the board's complementary filter, one straight-line float32 program -----------------

@dataclass(frozen=True)
class Op:
    """One node of the filter: `kind` is var, const, add, sub, mul, div, neg, abs, gt, lt,
    select (a ? b : c) or float (an int16 count as float32)."""

    kind: str
    args: tuple = ()

    def __add__(self, o: Op) -> Op:
        return Op("add", (self, _op(o)))

    def __radd__(self, o: object) -> Op:
        return Op("add", (_op(o), self))

    def __sub__(self, o: object) -> Op:
        return Op("sub", (self, _op(o)))

    def __rsub__(self, o: object) -> Op:
        return Op("sub", (_op(o), self))

    def __mul__(self, o: object) -> Op:
        return Op("mul", (self, _op(o)))

    def __rmul__(self, o: object) -> Op:
        return Op("mul", (_op(o), self))

    def __truediv__(self, o: object) -> Op:
        return Op("div", (self, _op(o)))

    def __neg__(self) -> Op:
        return Op("neg", (self,))


def _op(x: object) -> Op:
    return x if isinstance(x, Op) else Op("const", (float(x),))


def var(name: str) -> Op:
    return Op("var", (name,))


def select(cond: Op, a: object, b: object) -> Op:
    return Op("select", (cond, _op(a), _op(b)))


def gt(a: object, b: object) -> Op:
    return Op("gt", (_op(a), _op(b)))


def lt(a: object, b: object) -> Op:
    return Op("lt", (_op(a), _op(b)))


ATAN_A = (0.9998660, -0.3302995, 0.1801410, -0.0851330, 0.0208351)  # A&S 4.4.49, odd powers 1-9
ATAN_ERROR = 1.2e-5  # rad on [0, 1], with the coefficients to 7 digits (tests/derive/test_imu.py)


@dataclass(frozen=True)
class FilterProgram:
    """The filter's step: `lines` (name, Op) in order, reading the raw counts (COUNT_INPUTS),
    the state (STATE) and the constants (`constants`: name -> value, float32 in both
    languages); the outputs are the named lines OUTPUTS and the next state STATE_NEXT."""

    lines: tuple[tuple[str, Op], ...]
    constants: tuple[tuple[str, float], ...]


COUNT_INPUTS = ("accel_y", "accel_z", "gyro_x")   # int16 counts, in the board's mount sign
STATE = ("tilt", "started")                         # float32; started is 0 or 1
OUTPUTS = ("theta", "theta_dot")
STATE_NEXT = {"tilt": "theta", "started": 1.0}  # a line's name, or a constant


def filter_program(imu: Imu, Ts: float) -> FilterProgram:
    """The complementary filter of the board: rate = sign gyro_x lsb_g;
    tilt_acc = sign atan2(accel_y, accel_z); tilt = a (tilt + rate T_s) + (1 - a) tilt_acc
    with a = tau/(tau + T_s), and tilt = tilt_acc at the first sample."""
    lines: list[tuple[str, Op]] = []

    def let(name: str, value: Op) -> Op:
        lines.append((name, value))
        return var(name)

    ay, az, gx = (let(f"{n}_f", Op("float", (var(n),))) for n in COUNT_INPUTS)
    sign = var("sign")
    rate = let("rate", sign * (gx * var("GYRO_RAD_S_PER_COUNT")))
    aay = let("abs_y", Op("abs", (ay,)))
    aaz = let("abs_z", Op("abs", (az,)))
    steep = let("steep", gt(aay, aaz))
    big = let("big", select(steep, aay, aaz))
    small = let("small", select(steep, aaz, aay))
    ratio = let("ratio", select(gt(big, 0.0), small / select(gt(big, 0.0), big, 1.0), 0.0))
    sq = let("ratio_sq", ratio * ratio)
    poly: Op = var("ATAN_A9")
    for name in ("ATAN_A7", "ATAN_A5", "ATAN_A3", "ATAN_A1"):
        poly = poly * sq + var(name)
    first = let("atan_first", poly * ratio)
    octant = let("atan_octant", select(steep, let("atan_steep", var("HALF_PI") - first), first))
    half = let("atan_half", select(lt(az, 0.0), let("atan_back", var("PI") - octant), octant))
    signed = let("atan_full", select(lt(ay, 0.0), let("atan_below", -half), half))
    acc = let("tilt_acc", sign * signed)
    blended = let("blended", var("BLEND") * (var("tilt") + rate * var("TS"))
                  + var("ONE_MINUS_BLEND") * acc)
    let("theta", select(gt(var("started"), 0.0), blended, acc))
    let("theta_dot", rate)
    blend = imu.filter_time_constant / (imu.filter_time_constant + Ts)
    constants = (("GYRO_RAD_S_PER_COUNT", imu.gyro_lsb), ("TS", Ts), ("BLEND", blend),
                 ("ONE_MINUS_BLEND", 1.0 - blend), ("HALF_PI", math.pi / 2), ("PI", math.pi),
                 *((f"ATAN_A{2 * i + 1}", a) for i, a in enumerate(ATAN_A)))
    return FilterProgram(tuple(lines), constants)


def counts(value: object, lsb: float) -> object:
    """A reading in whole counts of the 16-bit register, saturated at full scale."""
    import numpy as np

    return np.clip(np.round(np.asarray(value) / lsb), *COUNTS).astype(np.int16)
