"""Grey-box identification of the robot's physical parameters from a log (`balance identify`,
issue 22 section 3).

The model fitted is the model simulated: the log's commands are replayed through the
simulator's own plant and hardware step (sim/loop/simulate.py hold_stepper: the derived plant, the
delay, the actuators' lags and slew limit, the cart's Coulomb friction) and the file's IMU
model: white_tilt's lagged tilt and its bias, or the MPU-6000's noise-free readings through
the board's filter (derive/discrete.py complementary). The filter's state is its last output,
which the log holds, so the tilt is predicted one sample on from the log's last tilt: its
residual is then this sample's accelerometer and gyro noise through the filter, white as the
intervals assume, and not the noise the filter has integrated since the segment began. So a
log of the simulator is fitted by the equations that made it (the MPU-6000's counts and the
filter's float32 atan aside).

Multiple shooting: the log is cut into SEGMENT-sample segments, each with its own initial
state (theta, theta_dot, y, y_dot) as unknowns, so the open-loop unstable robot is never
replayed for long; the actuators' applied force and torque at a segment's start come from
integrating their lags over the WARM_UP samples before it (sim/loop/csrc/hold.c hold_warm_up),
and the IMU's lagged tilt and rate from a second-order expansion behind its state
(_lags_on_track), whose tilt is compared from one IMU lag after the start (tilt_settle).
A position servo's applied torque follows the robot's true tilt, which no log holds, so it is
a fifth unknown of each segment; its command is replayed from the log's servo_position (the
position the driver commanded from) through the file's driver. Every segment is one run of the
vectorised simulator, and so is every finite-difference column of the Jacobian.

The solver is scipy's least_squares (trust-region reflective; the trust-region steps by
LSMR on the sparse Jacobian, whose segment columns touch their own segment's rows only, to
the exact steps' solution within 1e-5 at a third of the time on a 20 s log), started with the
tilt's weight loosened (_continued):
the residual is the simulator itself (numpy), which CasADi could not differentiate without
a second, hand-kept copy of the hardware models; the bounds keep the lags and masses
physical; and its Jacobian at the solution gives the covariance. The delay is a whole number
of samples, chosen by the fit's cost over a range of candidates (a profile), then fixed.

The 95 % intervals are +-1.96 sigma, sigma the larger of two covariances of the fit weighted
by the noise each channel's residuals show: (J^T W J)^-1, right for white residuals, and the
sandwich clustered on the shooting segments, right however a mode or an actuator the model
lacks correlates them within a segment (_covariances); then widened by the model-error term
(identify). Only the log's t, theta, y, u_c and tau are read,
and with a position servo its servo_position."""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy import sparse

from codegen.paths import whole
from derive import discrete
from derive.contract import BOARD_STATUS
from derive.errors import UserError
from derive.params import Params
from derive.safety import FALL_THETA_RAD, FALL_WHY
from sim.ident.log import SERVO, read_log
from sim.loop import hold as compiled_hold
from sim.loop.hardware import KEYS as HARDWARE_KEYS
from sim.loop.hardware import LAG_KEYS, Hardware, Lag, Servo, direct, shortest_lag, substeps
from sim.loop.plant import ROBOT_KEYS, Plant, rk4
from sim.loop.simulate import (
    SUBSTEPS,
    Z_IMU,
    Z_IMU_RATE,
    HoldStep,
    ImuSignals,
    hardware_rates,
    hold_stepper,
    lags_of,
    measured_tilt,
)

SEGMENT = 50          # samples per shooting segment (0.5 s at 100 Hz)
WARM_UP = 50          # samples the actuator lags integrate before a segment starts
DELAY_SCAN = 1000     # samples (from the start) the delay profile is fitted on
CLOSE = 3.0           # a second-best delay within this factor of the best is fitted too
MAX_SECONDS = 180.0   # the command's time cap (identify --max-seconds); none in the library
PROGRESS_EVERY = 2.0  # s between progress lines
Z95 = 1.959963984540054
WARN_RELATIVE = 0.10  # a 95 % half-width beyond this share of the estimate is a warning
WARN_CORRELATION = 0.98
START_TILT_SIGMA = 1e-3  # rad: the tilt's weight the fit starts with (_continued),
LOOSE_EVALUATIONS = 15   # for at most this many evaluations: it finds the valley, not its floor
# s: the lags' lower bound; a lag this short on a 1 N step moves the cart by 2 um in a sample,
# a seventh of the encoder's count, so the log resolves no shorter one (the hold integrates it
# in 16 RK4 steps a sample, sim/loop/hardware.py substeps)
LAG_FLOOR = 5e-4
STATE_SCALE = np.array([0.01, 0.05, 0.01, 0.05])  # rad, rad/s, m, m/s: unknowns of order one
# N m: with a position servo a segment's fifth unknown, the ankle's applied torque at its start
# (the torque the servo aims at follows the robot's true tilt, which no log holds)
SERVO_TORQUE_SCALE = 0.1


@dataclass(frozen=True)
class Unknown:
    """A parameter the fit may free: its table, unit, the scale that makes it of order one,
    its physical bounds and the excitation that identifies it."""

    table: str
    unit: str
    scale: float          # absolute, or 0: the file's value
    lower: float          # absolute, or relative to the file's value where `relative`
    upper: float
    helps: str
    relative: bool = False


UNKNOWNS: dict[str, Unknown] = {
    "m": Unknown("robot", "kg", 0.0, 0.2, 5.0, "more tilt motion: a larger ankle-torque PRBS, or "
                 "slower cart bits that swing the body", relative=True),
    "M": Unknown("robot", "kg", 0.0, 0.2, 5.0, "more cart acceleration: a larger cart-force PRBS",
                 relative=True),
    "y_m": Unknown("robot", "m", 0.0, 0.2, 5.0, "the cart driven over more of its rail (the body's "
                   "offset is the gravity torque the cart's position balances)", relative=True),
    "b": Unknown("robot", "N s/m", 0.0, 0.0, 5.0, "more cart speed: longer cart PRBS bits",
                 relative=True),
    "L": Unknown("robot", "m", 0.0, 0.5, 2.0, "more tilt motion: a larger ankle-torque PRBS",
                 relative=True),
    "h": Unknown("robot", "m", 0.05, 0.0, 0.5, "fast cart accelerations while tilted"),
    "I_c": Unknown("robot", "kg m^2", 0.01, 0.0, 0.5, "tilt accelerations at several cart "
                   "positions: a larger ankle-torque PRBS"),
    "cart_coulomb": Unknown("hardware", "N", 0.5, 0.0, 20.0, "cart reversals at low speed: a "
                            "smaller cart PRBS as well as a large one"),
    "theta_bias": Unknown("hardware", "rad", 0.01, -0.2, 0.2, "cart-force excitation (the cart's "
                          "weight along the tilted rail shows the true tilt)"),
    "cart_lag": Unknown("hardware", "s", 0.02, LAG_FLOOR, 0.1, "faster cart PRBS bits (hold 1-2 samples)"),
    "ankle_lag": Unknown("hardware", "s", 0.02, LAG_FLOOR, 0.1, "faster ankle PRBS bits (hold 1-2 "
                         "samples)"),
    "servo_stiffness": Unknown("hardware", "N m/rad", 0.0, 0.2, 5.0, "a larger ankle-torque PRBS "
                               "(more counts of position offset)", relative=True),
    "servo_damping": Unknown("hardware", "N m s/rad", 0.05, 0.0, 2.0, "more tilt rate: a larger "
                             "ankle-torque PRBS, or faster cart bits that swing the body"),
}
DEFAULT_FREE = ("m", "M", "y_m", "b", "cart_coulomb", "theta_bias", "cart_lag", "ankle_lag")
SERVO_FREE = ("servo_stiffness", "servo_damping")  # also free by default with a position servo
DELAY_HELPS = "PRBS bit edges on both actuators (the delay shows as the lag of every edge)"


def default_free(params: Params) -> tuple[str, ...]:
    """What identify frees unless told: DEFAULT_FREE, and a position servo's SERVO_FREE."""
    return DEFAULT_FREE + (SERVO_FREE if params.ankle_interface == "position" else ())


@dataclass
class Problem:
    """A log cut into segments, the parameter file's values and what is free."""

    params: Params
    log: dict[str, np.ndarray]
    free: tuple[str, ...]
    starts: np.ndarray
    sigma: np.ndarray                     # theta (rad), y (m): the residuals' weights
    nominal: dict[str, float] = field(default_factory=dict)
    imu: ImuSignals | None = None         # the MPU-6000 and the board's filter; None: white_tilt
    servo: Servo | None = None            # a position servo (its driver the file's)
    ankle: np.ndarray | None = None       # the ankle command replayed: tau, or the servo's position
    tilt_from: int = 0                    # each segment's first sample whose tilt is compared

    @property
    def n_free(self) -> int:
        return len(self.free)

    def first_compared(self, channel: str) -> int:
        """Each segment's first sample whose residual in `channel` counts (theta or y)."""
        return self.tilt_from if channel == "theta" else 0

    @property
    def state_scale(self) -> np.ndarray:
        """Each segment's unknowns' scales: its state, and a position servo's applied torque."""
        return STATE_SCALE if self.servo is None else np.r_[STATE_SCALE, SERVO_TORQUE_SCALE]

    @property
    def n_states(self) -> int:
        return len(self.state_scale)

    def scale(self, key: str) -> float:
        u = UNKNOWNS[key]
        return u.scale or abs(self.nominal[key]) or 1.0

    def values(self, x: np.ndarray) -> dict[str, float]:
        return {k: self.nominal[k] + self.scale(k) * x[i] for i, k in enumerate(self.free)}

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = [], []
        for k in self.free:
            u, value = UNKNOWNS[k], self.nominal[k]
            a, b = (u.lower * value, u.upper * value) if u.relative else (u.lower, u.upper)
            lo.append((a - value) / self.scale(k))
            hi.append((b - value) / self.scale(k))
        n = self.n_states * len(self.starts)
        return np.r_[lo, np.full(n, -np.inf)], np.r_[hi, np.full(n, np.inf)]


class OutOfTime(Exception):
    """The fit's time cap passed (Budget.check)."""


@dataclass
class Budget:
    """The fit's time cap and its progress line: every evaluation of the residuals counts,
    a line goes to `progress` every PROGRESS_EVERY s, and past `seconds` the solver in
    progress stops where it is (_solve) and every later one returns its start. No cap by
    default: a fit the report, a bench or a test makes must not depend on the host's speed;
    the command sets one (MAX_SECONDS, --max-seconds) and says when it stopped a fit."""

    seconds: float = float("inf")
    progress: Callable[[str], None] | None = None
    began: float = field(default_factory=time.perf_counter)
    evaluations: int = 0
    stage: str = ""
    stopped: str | None = None   # the stage the cap stopped, or None
    _said: float = 0.0

    def elapsed(self) -> float:
        return time.perf_counter() - self.began

    def over(self) -> bool:
        return self.elapsed() > self.seconds

    def counted(self, cost: float) -> None:
        self.evaluations += 1
        now = self.elapsed()
        if self.progress is not None and now - self._said >= PROGRESS_EVERY:
            self._said = now
            self.progress(f"identify: {self.stage}: evaluation {self.evaluations}, cost {cost:.6g}, "
                          f"{now:.0f} s")
        if now > self.seconds:
            self.stopped = self.stopped or self.stage
            raise OutOfTime


def gridded(log: dict[str, np.ndarray], Ts: float) -> dict[str, np.ndarray]:
    """The log on its sample grid from its first t: a sample it lacks (a telemetry frame
    lost) is NaN in every column but t. A log whose steps are not whole samples of the
    parameter file's Ts is a UserError."""
    t = log["t"]
    index = (t - t[0]) / Ts
    whole = np.round(index).astype(int)
    if np.max(np.abs(index - whole)) > 1e-3 or np.any(np.diff(whole) < 1):
        step = float(np.min(np.diff(t)))
        raise UserError(f"the log's sample time is {step:g} s, the parameter file's Ts {Ts:g} s: "
                        "identify replays the log at the file's rate")
    out = {}
    for name, column in log.items():
        full = np.full(whole[-1] + 1, np.nan)
        full[whole] = column
        out[name] = full
    out["t"] = t[0] + Ts * np.arange(whole[-1] + 1)
    return out


def segment_starts(log: dict[str, np.ndarray], samples: int) -> np.ndarray:
    """Each segment's first sample: SEGMENT samples, after WARM_UP whose commands the
    actuators' lags integrate, all of them in the log (none in a gap)."""
    columns = ("theta", "y", "u_c", "tau", *((SERVO,) if SERVO in log else ()))
    present = np.all([np.isfinite(log[c][:samples]) for c in columns], axis=0)
    starts, k = [], 0
    while k + WARM_UP + SEGMENT <= samples:
        window = present[k:k + WARM_UP + SEGMENT]
        if window.all():
            starts.append(k + WARM_UP)
            k += SEGMENT
        else:
            k += int(np.flatnonzero(~window)[-1]) + 1
    return np.array(starts, dtype=int)


def problem(params: Params, log: dict[str, np.ndarray], free: tuple[str, ...],
            samples: int | None = None) -> Problem:
    n = len(log["t"]) if samples is None else min(samples, len(log["t"]))
    starts = segment_starts(log, n)
    if len(starts) < 2:
        raise UserError(f"the log has {len(log['t'])} samples; identification needs at least "
                        f"{WARM_UP + 2 * SEGMENT} ({(WARM_UP + 2 * SEGMENT) * params.Ts:g} s)")
    hw = Hardware.of(params)
    nominal = nominal_values(params)
    imu = ImuSignals(hw.imu, np.asarray(params.g), params.Ts) if hw.imu else None
    tilt = discrete.filter_step_sigma(hw.imu, params.Ts) if hw.imu else hw.theta_noise
    sigma = np.array([tilt or 1e-3, params.encoder_resolution / np.sqrt(12.0) or 1e-5])
    ankle = hw.servo.command_from(log[SERVO], log["tau"]) if hw.servo else log["tau"]
    return Problem(params, log, free, starts, sigma, nominal, imu, hw.servo, ankle,
                   tilt_settle(float(hw.theta_lag), params.Ts))


def tilt_settle(theta_lag: float, Ts: float) -> int:
    """The samples at a segment's start whose tilt is not compared, those within one IMU lag
    of it: the lagged tilt and rate start from a second-order expansion (_lags_on_track), and
    its error, which a torque or force step just before the start makes, decays e-fold a
    lag. Compared from the start, the MPU-6000's tangential acceleration biased the fit on its
    own simulator at a fifth of the IMU's noise (ankle lag +3.8 sigma, m +2.6 sigma with the
    first-order start; ankle lag +1.7 sigma with the second-order one; bench/identify_imu_bias.py)."""
    return int(np.ceil(theta_lag / Ts - 1e-9)) if theta_lag > 0 else 0


def _initial_states(prob: Problem) -> np.ndarray:
    """Each segment's start from the log: tilt less the file's bias, and rates from a
    central difference over two samples either side; with a position servo, the torque it
    applies then (_servo_start)."""
    t, y, Ts = prob.log["theta"], prob.log["y"], prob.params.Ts
    s = prob.starts
    theta = t[s] - prob.nominal["theta_bias"]
    theta_dot = (t[s + 2] - t[s - 2]) / (4 * Ts)
    y_dot = (y[s + 2] - y[s - 2]) / (4 * Ts)
    columns = [theta, theta_dot, y[s], y_dot, *([_servo_start(prob)] if prob.servo else [])]
    return np.column_stack(columns) / prob.state_scale


def _logged_tilt(prob: Problem) -> tuple[np.ndarray, np.ndarray]:
    """The log's tilt (a gap's NaNs zeroed) and its rate by central differences: where a
    position servo's aim is estimated from the log, not from the replay."""
    theta = np.nan_to_num(prob.log["theta"])
    return theta, np.gradient(theta, prob.params.Ts)


def _servo_start(prob: Problem) -> np.ndarray:
    """A position servo's applied torque at each segment's start, for the fit to start from:
    its lag integrated over the WARM_UP samples before, towards the torque it aims at on the
    log's tilt (less the bias) and its rate, at the file's values and delay."""
    runs = {k: np.full(len(prob.starts), v) for k, v in prob.nominal.items()}
    hw = {k: runs[k] for k in HARDWARE_KEYS}
    theta, rate = _logged_tilt(prob)

    def aims(position: np.ndarray, k: np.ndarray) -> np.ndarray:
        return prob.servo.torque(position, theta[k] - runs["theta_bias"], rate[k])

    hold = np.full(len(prob.starts), prob.params.Ts)
    return _warm_up(prob.starts, prob.log["u_c"], prob.ankle, int(prob.params.delay_steps),
                    lags_of(hw)[:2], hw, hold, aims)[:, 1]


def _delayed(command: np.ndarray, k: np.ndarray, delay: int) -> np.ndarray:
    """The command that reaches the actuator at sample k: the one sent `delay` samples
    earlier (zero before the log's first)."""
    i = k - delay
    return np.where(i >= 0, command[np.maximum(i, 0)], 0.0)


# what the actuators' warm-up (_warm_up: the lags, the ankle's slew limit, and the substeps
# that the shortest lag sets) and the hold (sim/loop/hold.py HARDWARE, the plant's robot, a
# position servo's free keys) read of a variant's values
WARM_UP_READS = (*LAG_KEYS, "ankle_rate_max")
HOLD_READS = (*ROBOT_KEYS, *compiled_hold.HARDWARE, *SERVO_FREE)


def predict(prob: Problem, values: list[dict[str, float]], states: np.ndarray, delay: int,
            known: dict[bytes, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The noise-free measured tilt and cart position (SEGMENT, variants * segments) of each
    variant's parameter values, from each segment's initial state (variants * segments,
    n_states: a position servo's applied torque last).

    Variants alike in what the actuators' warm-up reads (WARM_UP_READS) share one warm-up,
    and variants alike in what the hold reads (HOLD_READS) and in their start share one path
    (a Jacobian's column for the tilt's bias is its centre's path): every run is independent
    (sim/loop/csrc/hold.c), so the bits are those of integrating each. `known` holds paths
    already integrated, by _signature; those integrated here are added."""
    Ts, segs = prob.params.Ts, len(prob.starts)
    n = len(values) * segs
    full = [prob.nominal | v for v in values]
    runs = {k: np.repeat([v[k] for v in full], segs) for k in prob.nominal}
    hw = {k: runs[k] for k in HARDWARE_KEYS}
    plant = Plant("derived", {k: runs[k] for k in ROBOT_KEYS})
    servo = prob.servo.with_values(**{k: runs[k] for k in SERVO_FREE}) if prob.servo else None
    hold = np.full(n, Ts)
    starts = np.tile(prob.starts, len(values))
    u, tau = prob.log["u_c"], prob.ankle

    def warm_up(idx: np.ndarray) -> np.ndarray:
        some = {key: a[idx] for key, a in hw.items()}
        return _warm_up(starts[idx], u, tau, delay, lags_of(some)[:2], some, hold[idx])

    applied = _once([_signature(v, WARM_UP_READS, delay) for v in full], segs, warm_up, 0, {})
    if servo is not None:  # the servo's torque is the segment's unknown, not its warm-up's
        applied[:, 1] = states[:, 4]
    before = (_delayed(u, starts - 1, delay), _delayed(tau, starts - 1, delay))
    z = _lags_on_track(states[:, :4], applied, plant, hw, before, servo)
    k = starts + np.arange(SEGMENT - 1)[:, None]
    path = _paths(prob, full, runs, z, (_delayed(u, k, delay), _delayed(tau, k, delay)), hold,
                  delay, {} if known is None else known)
    theta_m, y_m = np.empty((SEGMENT, n)), np.empty((SEGMENT, n))
    for j in range(SEGMENT):
        theta_m[j], y_m[j] = _tilt(prob, path[j], hw, starts + j), path[j][:, 2]
    return theta_m, y_m


def _signature(values: dict[str, float], reads: tuple[str, ...], delay: int,
               start: np.ndarray | None = None) -> bytes:
    """What an integration reads of a variant, as bytes: its values of `reads` (bit for bit:
    -0.0 is not 0.0), the delay, and its segments' start."""
    kept = np.array([values[k] for k in reads if k in values] + [float(delay)])
    return kept.tobytes() + (b"" if start is None else np.ascontiguousarray(start).tobytes())


def _once(kinds: list[bytes], segs: int, integrate: Callable[[np.ndarray], np.ndarray],
          axis: int, known: dict[bytes, np.ndarray]) -> np.ndarray:
    """Every variant's result (its `segs` runs along `axis`, in the variants' order), with
    `integrate` called once, on the runs of each kind's first variant not in `known`; what it
    gives is added to `known`."""
    todo: dict[bytes, int] = {}
    for i, kind in enumerate(kinds):
        if kind not in known:
            todo.setdefault(kind, i)
    if todo:
        runs = (np.asarray(list(todo.values()))[:, None] * segs + np.arange(segs)).ravel()
        done = integrate(runs)
        for j, kind in enumerate(todo):
            known[kind] = done[(slice(None),) * axis + (slice(j * segs, (j + 1) * segs),)]
    return np.concatenate([known[kind] for kind in kinds], axis=axis)


def _paths(prob: Problem, full: list[dict[str, float]], runs: dict[str, np.ndarray],
           z: np.ndarray, commands: tuple[np.ndarray, np.ndarray], hold: np.ndarray, delay: int,
           known: dict[bytes, np.ndarray]) -> np.ndarray:
    """The hold's path (SEGMENT, runs, z) of every variant from z, each distinct variant's
    integrated once (predict), or taken from `known`."""
    segs = len(prob.starts)
    starts = z.reshape(len(full), segs, z.shape[1])

    def integrate(idx: np.ndarray) -> np.ndarray:
        some = {key: a[idx] for key, a in runs.items()}
        servo = prob.servo.with_values(**{k: some[k] for k in SERVO_FREE}) if prob.servo else None
        step = hold_stepper(Plant("derived", {k: some[k] for k in ROBOT_KEYS}),
                            {k: some[k] for k in HARDWARE_KEYS}, servo)
        return np.asarray(_path(step, z[idx], commands[0][:, idx], commands[1][:, idx], hold[idx]))

    kinds = [_signature(v, HOLD_READS, delay, starts[i]) for i, v in enumerate(full)]
    return _once(kinds, segs, integrate, 1, known)


def _path(step: HoldStep, z: np.ndarray, u: np.ndarray, tau: np.ndarray, hold: np.ndarray
          ) -> np.ndarray | list[np.ndarray]:
    """z at each sample of a segment under the commands u and tau (samples - 1, runs): the
    compiled hold's path in one call, its runs shared among the cores, or step after step."""
    if isinstance(step, compiled_hold.CompiledHold):
        return step.path(z, u, tau, hold)
    path = [z.copy()]
    for j in range(len(u)):
        z, _ = step(z, (u[j], tau[j]), hold)
        path.append(z.copy())
    return path


def _lags_on_track(states: np.ndarray, applied: np.ndarray, plant: Plant, hw: dict[str, np.ndarray],
                   before: tuple[np.ndarray, np.ndarray], servo: Servo | None) -> np.ndarray:
    """The hold's z at a segment's start, the IMU's lagged tilt and rate where a first-order
    lag T leaves a smooth signal x: x - T x' + T^2 x'' to second order, with the tilt's
    third derivative from the motion under the commands that acted over the sample before
    (`before`), so the MPU-6000's tangential acceleration, their difference quotient,
    holds from the first sample."""
    lag = hw["theta_lag"]
    lags = lags_of(hw)
    z = np.column_stack([states, applied, states[:, 0], states[:, 1]])

    def rate(z: np.ndarray) -> np.ndarray:
        return hardware_rates(z, plant, hw, before, 0.0, 0.0, lags, servo)

    h = 1e-5
    dz = rate(z)
    jerk = (rate(z + h * dz)[:, 1] - dz[:, 1]) / h
    z[:, Z_IMU] = states[:, 0] - lag * states[:, 1] + lag ** 2 * dz[:, 1]
    z[:, Z_IMU_RATE] = states[:, 1] - lag * dz[:, 1] + lag ** 2 * jerk
    return z


def _tilt(prob: Problem, z: np.ndarray, hw: dict[str, np.ndarray], k: np.ndarray) -> np.ndarray:
    """The measured tilt before its noise: white_tilt's, or the board's filter one sample on
    from its state, the log's last tilt, with the MPU-6000's noise-free readings
    (derive/discrete.py complementary)."""
    if prob.imu is None:
        return measured_tilt(z, hw)
    f_y, f_z, rate = prob.imu(z, hw, k)
    return discrete.complementary(prob.log["theta"][k - 1], f_y, f_z, rate,
                                  discrete.filter_blend(prob.imu.imu, prob.params.Ts), prob.params.Ts)


def _warm_up(starts: np.ndarray, u: np.ndarray, tau: np.ndarray, delay: int, lags: tuple[Lag, Lag],
             hw: dict[str, np.ndarray], hold: np.ndarray,
             servo_torque: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
             ) -> np.ndarray:
    """The applied force and torque at each segment's start: the lags (and the ankle's slew
    limit) integrated over the WARM_UP samples before it, as the simulator integrates them,
    from the command that reached them then (a position servo's: the torque it aims at,
    servo_torque)."""
    cart, ankle = lags
    u, tau = np.nan_to_num(u), np.nan_to_num(tau)  # a gap just before: the lags forget it
    k0 = starts - WARM_UP
    counts = substeps(SUBSTEPS, shortest_lag(hw), hold)
    lib = compiled_hold.library()
    if servo_torque is None and lib is not None:
        return compiled_hold.warm_up(lib, k0, WARM_UP, delay, u, tau, hw, hold, counts)

    def target(k: np.ndarray) -> np.ndarray:
        cmd = _delayed(tau, k, delay)
        return cmd if servo_torque is None else servo_torque(cmd, np.maximum(k, 0))

    a = np.column_stack([_delayed(u, k0 - 1, delay), target(k0 - 1)])
    dt = (hold / counts)[:, None]
    for j in range(WARM_UP):
        k = k0 + j
        cmd_u, cmd_tau = _delayed(u, k, delay), target(k)
        a[:, 0] = direct(cmd_u, a[:, 0], hw["cart_lag"], hold)
        a[:, 1] = direct(cmd_tau, a[:, 1], hw["ankle_lag"], hold, hw["ankle_rate_max"])

        def rate(s: np.ndarray, cu: np.ndarray = cmd_u, ct: np.ndarray = cmd_tau) -> np.ndarray:
            return np.column_stack([cart.rate(cu, s[:, 0]), ankle.rate(ct, s[:, 1])])

        for s in range(int(counts.max())):
            a = np.where((s < counts)[:, None], rk4(rate, a, dt), a)
    return a


def _measured(prob: Problem) -> tuple[np.ndarray, np.ndarray]:
    idx = prob.starts[None, :] + np.arange(SEGMENT)[:, None]
    return prob.log["theta"][idx], prob.log["y"][idx]


class Residuals:
    """The weighted residuals and their finite-difference Jacobian, every column of which is
    one batch of runs of the simulator."""

    def __init__(self, prob: Problem, delay: int, budget: Budget | None = None) -> None:
        self.prob, self.delay, self.budget = prob, delay, budget
        self.theta, self.y = _measured(prob)
        self.segs = len(prob.starts)
        self.known: dict[bytes, np.ndarray] = {}  # the last evaluation's paths (predict)
        self.best: tuple[float, np.ndarray, np.ndarray] | None = None  # cost, x, residuals

    def _split(self, x: np.ndarray) -> tuple[dict[str, float], np.ndarray]:
        g = self.prob.n_free
        return self.prob.values(x[:g]), x[g:].reshape(self.segs, self.prob.n_states) * self.prob.state_scale

    def _weighted(self, theta: np.ndarray, y: np.ndarray) -> np.ndarray:
        theta = np.where(np.arange(SEGMENT)[:, None] < self.prob.tilt_from, self.theta, theta)
        r = np.concatenate([((theta - self.theta) / self.prob.sigma[0]).T,
                            ((y - self.y) / self.prob.sigma[1]).T], axis=1).ravel()
        return np.where(np.isfinite(r), r, 1e6)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        values, states = self._split(x)
        self.known = {}
        r = self._weighted(*predict(self.prob, [values], states, self.delay, self.known))
        cost = 0.5 * float(r @ r)
        if self.best is None or cost < self.best[0]:
            self.best = (cost, x.copy(), r)
        if self.budget is not None:
            self.budget.counted(cost)
        return r

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        g, segs, ns = self.prob.n_free, self.segs, self.prob.n_states
        step = 1e-6
        variants = [x.copy()]
        for i in range(g):
            v = x.copy()
            v[i] += step
            variants.append(v)
        for c in range(ns):
            v = x.copy()
            v[g + c::ns] += step
            variants.append(v)
        split = [self._split(v) for v in variants]
        theta, y = predict(self.prob, [s[0] for s in split], np.concatenate([s[1] for s in split]),
                           self.delay, dict(self.known))  # the centre, as a rule, just evaluated
        r = [self._weighted(theta[:, i * segs:(i + 1) * segs], y[:, i * segs:(i + 1) * segs])
             for i in range(len(variants))]
        rows, n = 2 * SEGMENT, len(r[0])
        dense = np.column_stack([(r[1 + i] - r[0]) / step for i in range(g)]).reshape(n, g)
        own = np.stack([(r[1 + g + c] - r[0]) / step for c in range(ns)], axis=1)  # (n, ns)
        # a segment's residuals depend on the free parameters and on its own states only
        segment = np.repeat(np.arange(segs), rows)
        cols = np.r_[np.tile(np.arange(g), n), (g + ns * segment[:, None] + np.arange(ns)).ravel()]
        where = np.r_[np.repeat(np.arange(n), g), np.repeat(np.arange(n), ns)]
        return sparse.csr_matrix((np.r_[dense.ravel(), own.ravel()], (where, cols)),
                                 shape=(n, len(x)))


STOPPED = -99  # the status of a solve the time cap stopped


def _solve(prob: Problem, delay: int, x0: np.ndarray, max_nfev: int = 50,  # noqa: ANN202
           budget: Budget | None = None):
    """least_squares from x0; past the budget's cap, the best point it reached (status
    STOPPED)."""
    from scipy.optimize import OptimizeResult, least_squares  # 0.4 s to import

    res = Residuals(prob, delay, budget)
    lo, hi = prob.bounds()
    x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
    try:
        if budget is not None and budget.over():
            raise OutOfTime
        return least_squares(res, x0, jac=res.jacobian, bounds=(lo, hi), method="trf",
                             tr_solver="lsmr", tr_options={"atol": 1e-12, "btol": 1e-12},
                             x_scale=1.0, max_nfev=max_nfev, xtol=1e-10,
                             ftol=1e-10, gtol=1e-10), res
    except OutOfTime:
        budget.stopped = budget.stopped or budget.stage  # the cap may pass between evaluations
        if res.best is None:
            res.budget = None
            res(x0)
        cost, x, r = res.best
        return OptimizeResult(x=x, cost=cost, fun=r, nfev=0, status=STOPPED), res


def _loosened(prob: Problem) -> Problem:
    """prob with the tilt weighted as START_TILT_SIGMA where the log's is finer."""
    if prob.sigma[0] >= START_TILT_SIGMA:
        return prob
    return replace(prob, sigma=np.array([START_TILT_SIGMA, prob.sigma[1]]))


def _continued(prob: Problem, delay: int, x0: np.ndarray, max_nfev: int = 50,  # noqa: ANN202
               budget: Budget | None = None):
    """_solve, first with the tilt weighted as START_TILT_SIGMA where the log's is finer (the
    MPU-6000's filter, 15 times finer than white_tilt's 1 mrad, makes the cost so steep in
    the tilt that the fit from the file's values stalls in a valley of the wrong delay and
    lags), then from there with the log's own weight."""
    if prob.sigma[0] < START_TILT_SIGMA:
        x0 = _solve(_loosened(prob), delay, x0, LOOSE_EVALUATIONS, budget)[0].x
    return _solve(prob, delay, x0, max_nfev, budget)


SHORT_LAG = 2.5  # the second start point's lags, in multiples of their lower bound


def start_points(prob: Problem) -> list[np.ndarray]:
    """The free parameters' scaled start points: the file's values, and where lags are free
    the same with short lags (a sample of delay and a lag stand in for each other, so a
    robot whose lags are far shorter than the file's is found from there)."""
    lags = [i for i, k in enumerate(prob.free) if k in ("cart_lag", "ankle_lag")]
    points = [np.zeros(prob.n_free)]
    if lags:
        short = np.zeros(prob.n_free)
        for i in lags:
            k = prob.free[i]
            short[i] = (SHORT_LAG * UNKNOWNS[k].lower - prob.nominal[k]) / prob.scale(k)
        points.append(short)
    return points


def delay_profile(params: Params, log: dict[str, np.ndarray], free: tuple[str, ...],
                  candidates: range, budget: Budget | None = None
                  ) -> tuple[dict[int, float], dict[int, np.ndarray]]:
    """The fit's cost on the log's first DELAY_SCAN samples for each candidate delay, from
    each start point (the best kept), and the free parameters it reached (scaled). The tilt
    is weighted as START_TILT_SIGMA (_loosened): a whole sample of delay shows at that
    weight, and a model error the log's finer weight magnifies does not rank the delays."""
    prob = _loosened(problem(params, log, free, DELAY_SCAN))
    states = _initial_states(prob).ravel()
    costs, reached = {}, {}
    for d in candidates:
        for point in start_points(prob):
            if budget is not None:
                budget.stage = f"delay profile, delay {d}"
            result = _solve(prob, d, np.r_[point, states], 8, budget)[0]
            if d not in costs or result.cost < costs[d]:
                costs[d], reached[d] = float(result.cost), result.x[:prob.n_free]
    return costs, reached


def _finalists(costs: dict[int, float]) -> list[int]:
    """The delays to fit on the whole log: the profile's best, and the next as well when it
    came within CLOSE of it. A lag can stand in for a sample of delay on a short stretch,
    not on the whole log."""
    ranked = sorted(costs, key=costs.get)
    if len(ranked) > 1 and costs[ranked[1]] < CLOSE * costs[ranked[0]]:
        return ranked[:2]
    return ranked[:1]


@dataclass
class Fit:
    free: tuple[str, ...]
    estimate: dict[str, float]
    std: dict[str, float]      # with the model-error term (model_error); intervals use it
    correlation: np.ndarray
    delay: int
    delay_costs: dict[int, float]
    sigma: np.ndarray          # theta, y: the residuals' rms (the noise the log shows)
    cost: float
    iterations: int
    seconds: float
    segments: int
    samples: int
    prob: Problem
    solution: np.ndarray       # the scaled unknowns: free parameters, then segment states
    forced: tuple[str, ...] = ()  # the log's refusals that --force overrode
    # the STRUCTURE keys the file fixes, fitted once more with them free: key -> (estimate,
    # std) for every one (widened), and for those whose 95 % interval excludes the file's value
    # (structure: the model the log contradicts)
    structure: dict[str, tuple[float, float]] = field(default_factory=dict)
    widened: dict[str, tuple[float, float]] = field(default_factory=dict)
    widened_correlation: dict[str, dict[str, float]] = field(default_factory=dict)
    std_noise: dict[str, float] = field(default_factory=dict)    # white residuals alone
    std_segments: dict[str, float] = field(default_factory=dict)  # the segments' sandwich
    model_error: dict[str, float] = field(default_factory=dict)  # |shift| with STRUCTURE freed
    converged: bool = True
    stopped: str | None = None  # the stage the time cap stopped
    lost: tuple[int, int] = (0, 0)  # samples the log lacks, and the gaps they make
    whole_costs: dict[int, float] = field(default_factory=dict)  # the finalists' on the whole log

    def interval(self, key: str) -> tuple[float, float]:
        return interval(self.estimate[key], self.std[key], key, self.prob.nominal[key])


def limits(key: str, nominal: float) -> tuple[float, float]:
    """The physical bounds the fit keeps `key` within (UNKNOWNS)."""
    u = UNKNOWNS[key]
    return (u.lower * nominal, u.upper * nominal) if u.relative else (u.lower, u.upper)


def interval(estimate: float, std: float, key: str, nominal: float) -> tuple[float, float]:
    """The 95 % interval, within the key's physical bounds."""
    lo, hi = limits(key, nominal)
    return max(estimate - Z95 * std, lo), min(estimate + Z95 * std, hi)


def at_bound(fit: Fit, key: str) -> float | None:
    """The bound the estimate of `key` rests on (within a millionth of its scale), or None."""
    edge = 1e-6 * fit.prob.scale(key)
    return next((b for b in limits(key, fit.prob.nominal[key]) if abs(fit.estimate[key] - b) < edge),
                None)


STRUCTURE = ("I_c", "h")  # fixed by the file unless freed: what the model may leave out
STRUCTURE_WHAT = {"I_c": "a body inertia", "h": "the rail's height"}


def identify(params: Params, log: dict[str, np.ndarray], free: tuple[str, ...] | None = None,
             delays: range | None = None, force: bool = False, structure: bool = True,
             budget: Budget | None = None) -> Fit:
    """_identify with BLAS on one thread: the fit's vectors (a few thousand residuals) are too
    short for BLAS's threads to gain (one identification took 110 s on one, 138 s on two
    here), and its rounding, and so the fit's path, then never depends on the machine's
    cores. The hold shares its runs among the cores instead (sim/loop/hold.py threads)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        return _identify(params, log, free, delays, force, structure, budget)


def _identify(params: Params, log: dict[str, np.ndarray], free: tuple[str, ...] | None,
              delays: range | None, force: bool, structure: bool, budget: Budget | None) -> Fit:
    """The grey-box fit of `log`; a log _check_log refuses is a UserError, unless `force`
    (then each refusal is a warning of the fit); `free`: default_free(params) if None.

    The model-error term: with `structure`, the fit is made once more at the delay found
    with the STRUCTURE keys the file fixes freed (a body inertia, the rail's height), from
    the first fit's solution. Each estimate's 95 % half-width is then the larger of its own
    and its shift between the two fits plus the widened fit's (each from the larger of the
    white and the segments' covariance, _covariances): the interval holds both
    models' intervals, so a log the file's structure does not describe widens it by as much
    as that structure moves the estimate (Fit.model_error; Fit.std_noise is the white
    residuals' alone). A key whose widened interval excludes the file's value is a model
    the log contradicts (Fit.structure; warnings_of says so)."""
    budget = budget or Budget()
    began = time.perf_counter()
    free = default_free(params) if free is None else free
    unknown = [k for k in free if k not in UNKNOWNS]
    if unknown:
        raise UserError(f"--free {','.join(unknown)}: identify fits {', '.join(UNKNOWNS)}")
    servo_keys = [k for k in free if k in SERVO_FREE]
    if servo_keys and params.ankle_interface != "position":
        raise UserError(f"--free {','.join(servo_keys)}: {params.path} has no position servo "
                        "(hardware.ankle_interface = \"torque\")")
    if params.ankle_interface == "position" and SERVO not in log:
        raise UserError(f"the log has no {SERVO} column: with a position servo identify replays "
                        "the position its driver commanded from (a telemetry log and `balance "
                        "experiment --simulate` have it)")
    samples = len(log["t"])
    log = gridded(log, params.Ts)
    lost = np.isnan(log["theta"])
    gaps = (int(lost.sum()), int(np.sum(np.diff(lost.astype(int)) == 1)))
    refusals = _check_log(params, log)
    if refusals and not force:
        raise UserError(f"{refusals[0]} (--force fits it anyway)")
    file_delay = int(params.delay_steps)
    delays = delays or range(max(0, file_delay - 2), max(3, file_delay + 2) + 1)
    prob = problem(params, log, free)
    if len(delays) > 1:
        costs, reached = delay_profile(params, log, free, delays, budget)
    else:
        costs, reached = {delays[0]: 0.0}, {delays[0]: np.zeros(prob.n_free)}
    states = _initial_states(prob).ravel()
    fits = {}
    for d in _finalists(costs):
        budget.stage = f"delay {d}, whole log"
        fits[d] = _continued(prob, d, np.r_[reached[d], states], budget=budget)
    delay = min(fits, key=lambda d: fits[d][0].cost)
    result, res = fits[delay]
    # the noise each channel shows, then the fit again weighted by it
    r = result.fun.reshape(len(prob.starts), 2, SEGMENT)
    compared = np.array([SEGMENT - prob.first_compared(c) for c in ("theta", "y")]) * len(prob.starts)
    dof = max(compared.sum() - len(result.x), 1) / compared.sum()
    prob.sigma = prob.sigma * np.sqrt((r ** 2).sum(axis=(0, 2)) / compared / dof)
    converged = result.status > 0
    budget.stage = f"delay {delay}, weighted by the noise the log shows"
    result, res = _solve(prob, delay, result.x, 10, budget)
    g = prob.n_free
    std, robust, corr = _std(prob, res.jacobian(result.x), result.fun, g)
    estimate = prob.values(result.x[:g])
    fit = Fit(free, estimate, {k: max(std[k], robust[k]) for k in std}, corr, delay, costs,
              prob.sigma.copy(), float(result.cost), budget.evaluations, 0.0, len(prob.starts),
              samples, prob, result.x, tuple(refusals), std_noise=dict(std),
              std_segments=dict(robust), converged=converged or result.status > 0,
              lost=gaps, whole_costs={d: float(f[0].cost) for d, f in fits.items()})
    fixed = [k for k in STRUCTURE if k not in free] if structure else []
    if fixed:
        _widen(fit, fixed, budget)
    fit.stopped = budget.stopped
    fit.converged = fit.converged and fit.stopped is None
    fit.iterations, fit.seconds = budget.evaluations, time.perf_counter() - began
    return fit


def _std(prob: Problem, J: sparse.csr_matrix, r: np.ndarray, g: int
         ) -> tuple[dict[str, float], dict[str, float], np.ndarray]:
    """The free parameters' standard deviations from the white residuals' covariance and from
    the segments' sandwich (_covariances), and the former's correlation."""
    cov, robust = _covariances(J, r, g)
    scales = np.array([prob.scale(k) for k in prob.free[:g]])
    d, d_robust = np.sqrt(np.diag(cov)), np.sqrt(np.diag(robust))
    return (dict(zip(prob.free[:g], d * scales, strict=True)),
            dict(zip(prob.free[:g], d_robust * scales, strict=True)), cov / np.outer(d, d))


def _widen(fit: Fit, keys: list[str], budget: Budget) -> None:
    """The fit once more with `keys` freed, from its solution with them at the file's values:
    the model-error term and the structure test (identify)."""
    prob, g = fit.prob, fit.prob.n_free
    wide = problem(prob.params, prob.log, (*prob.free, *keys))
    wide.sigma = prob.sigma.copy()
    budget.stage = f"delay {fit.delay}, {', '.join(keys)} freed"
    result, res = _solve(wide, fit.delay, np.r_[fit.solution[:g], np.zeros(len(keys)),
                                                fit.solution[g:]], 30, budget)
    white, robust, corr = _std(wide, res.jacobian(result.x), result.fun, wide.n_free)
    std = {k: max(white[k], robust[k]) for k in white}
    estimate = wide.values(result.x[:wide.n_free])
    for k in prob.free:
        shift = abs(estimate[k] - fit.estimate[k])
        fit.model_error[k] = shift
        fit.std[k] = max(fit.std[k], (shift + Z95 * std[k]) / Z95)
    for k in keys:
        fit.widened[k] = (estimate[k], std[k])
        row = wide.free.index(k)
        fit.widened_correlation[k] = {other: float(corr[row, j]) for j, other in enumerate(wide.free)
                                      if other != k}
        if abs(estimate[k] - prob.nominal[k]) > Z95 * std[k]:
            fit.structure[k] = (estimate[k], std[k])


def servo_clipped(fit: Fit) -> float:
    """The share of the log's samples on which a position servo, at the fitted values, aims
    at more torque than its stall limit allows (0 for a torque ankle): from the command that
    reached it, on the log's tilt (less the bias) and its rate."""
    prob = fit.prob
    if prob.servo is None:
        return 0.0
    values = prob.nominal | fit.estimate
    servo = prob.servo.with_values(**{k: values[k] for k in SERVO_FREE})
    k = np.arange(len(prob.log["t"]))
    logged, rate = _logged_tilt(prob)
    theta = logged - values["theta_bias"]
    position = _delayed(np.nan_to_num(prob.ankle), k, fit.delay)
    wanted = servo.stiffness * (position - theta) - servo.damping * rate
    return float(np.mean(np.abs(wanted) > np.abs(servo.torque(position, theta, rate)) + 1e-12))


def _covariances(J: sparse.csr_matrix, r: np.ndarray, g: int) -> tuple[np.ndarray, np.ndarray]:
    """The free parameters' block (the segment states eliminated) of two covariances of the
    weighted fit with residuals r: (J^T J)^-1, right when the residuals are white with the
    weights' sigma; and the sandwich clustered on the shooting segments,
    H^-1 (sum_s J_s^T r_s r_s^T J_s) H^-1 with H = J^T J and CR1's small-sample factor, right
    however the residuals are correlated within a segment (a mode or an actuator the model
    lacks colours them over tenths of a second), as the segments are independent shootings."""
    inv = np.linalg.pinv((J.T @ J).toarray(), rcond=1e-14, hermitian=True)
    rows = np.arange(len(r))
    segments = len(r) // (2 * SEGMENT)
    members = sparse.csr_matrix((np.ones(len(r)), (rows // (2 * SEGMENT), rows)),
                                shape=(segments, len(r)))
    scores = (members @ sparse.csr_matrix(J.multiply(r[:, None]))).toarray()
    used, columns = max(np.count_nonzero(r), J.shape[1] + 1), J.shape[1]
    factor = segments / max(segments - 1, 1) * (used - 1) / (used - columns)
    head = inv[:g] @ scores.T
    return inv[:g, :g], factor * (head @ head.T)


EXPERIMENT_STOPPED = next(value for name, value, _ in BOARD_STATUS if name == "EXPERIMENT_STOPPED")


def _check_log(params: Params, log: dict[str, np.ndarray]) -> list[str]:
    """Why the log, on its sample grid (gridded), is no log to identify from (empty: it is
    one): a fall, or an experiment the board stopped (its telemetry's board_status,
    EXPERIMENT_STOPPED)."""
    refusals = []
    fallen = np.abs(np.nan_to_num(log["theta"])) >= FALL_THETA_RAD
    y = np.nan_to_num(log["y"], nan=0.5 * (params.y_min + params.y_max))
    off_rail = (y <= params.y_min) | (y >= params.y_max)
    for where, what in ((fallen, FALL_WHY["theta"]), (off_rail, FALL_WHY["cart_travel"])):
        if where.any():
            t = float(log["t"][int(np.argmax(where))])
            refusals.append(f"the log holds a fall at t = {t:g} s ({what}): identify fits a robot "
                            f"that stands; cut the log before the fall, or run a smaller plan")
    if "board_status" in log:
        stopped = (np.nan_to_num(log["board_status"]).astype(np.int64) & EXPERIMENT_STOPPED) != 0
        if stopped.any():
            t = float(log["t"][int(np.argmax(stopped))])
            refusals.append(f"the board stopped the experiment at t = {t:g} s (EXPERIMENT_STOPPED: "
                            "the measured tilt or the cart left the plan's bounds, or the board "
                            "disarmed): the log is not the plan's; run a smaller plan")
    return refusals


LB_LAGS = 20        # the residual tests' lags (0.2 s at 100 Hz), inside a segment
WHITE_P = 0.01      # a channel whose Ljung-Box p-value is below this is not white


def residual_tests(fit: Fit) -> dict[str, dict[str, float]]:
    """Per channel, the standardised residuals' Ljung-Box test over lags 1..LB_LAGS and their
    largest cross-correlation with each command over lags 0..LB_LAGS, both pooled over the
    segments (no lag crosses a segment's edge); the 95 % band of a correlation is
    1.96/sqrt(N). White residuals are what the intervals assume.

    Fitting each segment's four states takes out of white noise the part its sensitivities
    span, which leaves a small negative autocorrelation (about -0.04 at lag 1 here): each lag's
    is measured from that expectation, -sum H[t, t+k] / sum (1 - H[t, t]) with H each
    segment's hat matrix of its states' Jacobian columns."""
    from scipy.stats import chi2

    d = simulated_fit(fit)
    segs, g = len(fit.prob.starts), fit.prob.n_free
    idx = fit.prob.starts[:, None] + np.arange(SEGMENT)[None, :]
    commands = {k: fit.prob.log[k][idx] for k in ("u_c", "tau")}
    J = Residuals(fit.prob, fit.delay).jacobian(fit.solution).tocsc()
    lags = np.arange(1, LB_LAGS + 1)
    out = {}
    for c, channel in enumerate(("theta", "y")):
        first = fit.prob.first_compared(channel)
        r = (d[channel] - d[f"{channel}_fit"]).reshape(segs, SEGMENT)[:, first:]
        e = (r - r.mean()) / (r.std() or 1.0)
        n, width = e.size, SEGMENT - first
        rho = np.array([np.sum(e[:, k:] * e[:, :width - k]) / n for k in lags])
        expected = _fitted_autocorrelation(J, g, segs, c, lags, first)
        q = n * (n + 2) * np.sum((rho - expected) ** 2 / (n - lags))
        cross = {}
        for name, u in commands.items():
            c = (u[:, first:] - u.mean()) / (u.std() or 1.0)
            cross[name] = float(max(abs(np.sum(e[:, k:] * c[:, :width - k]) / n)
                                    for k in range(LB_LAGS + 1)))
        out[channel] = {"ljung_box_q": float(q), "p_value": float(chi2.sf(q, LB_LAGS)),
                        "lag1_autocorrelation": float(rho[0]),
                        "max_cross_correlation_u_c": cross["u_c"],
                        "max_cross_correlation_tau": cross["tau"],
                        "band_95": float(Z95 / np.sqrt(n))}
    return out


def read(path: Path) -> tuple[dict[str, np.ndarray], str]:
    """The log's columns (and board_status, in a telemetry log) and its SHA-256."""
    log = read_log(path, extra=("board_status", SERVO), gaps=True)
    return log, hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _fitted_autocorrelation(J, g: int, segs: int, channel: int, lags: np.ndarray,  # noqa: ANN001
                            first: int = 0) -> np.ndarray:
    """The autocorrelation per lag that fitting each segment's states leaves in white noise
    over each segment's samples from `first` (residual_tests)."""
    rows = 2 * SEGMENT
    off, diag = np.zeros(len(lags)), 0.0
    for s in range(segs):
        ns = (J.shape[1] - g) // segs
        block = J[s * rows:(s + 1) * rows, g + ns * s:g + ns * (s + 1)].toarray()
        H = block @ np.linalg.pinv(block)
        rows_c = slice(channel * SEGMENT + first, (channel + 1) * SEGMENT)
        h = H[rows_c, rows_c]
        off += [np.trace(h, offset=k) for k in lags]
        diag += SEGMENT - first - np.trace(h)
    return -off / diag


def residual_band(fit: Fit, channel: str) -> tuple[float, float]:
    """Hz: the band where the channel's residual holds most of its excess over white noise,
    from the segments' pooled periodogram: the contiguous bins around the peak above twice
    the median."""
    d = simulated_fit(fit)
    first = fit.prob.first_compared(channel)
    r = (d[channel] - d[f"{channel}_fit"]).reshape(len(fit.prob.starts), SEGMENT)[:, first:]
    power = (np.abs(np.fft.rfft(r - r.mean(axis=1, keepdims=True), axis=1)) ** 2).mean(axis=0)[1:]
    freq = np.fft.rfftfreq(SEGMENT - first, fit.prob.params.Ts)[1:]
    peak, high = int(np.argmax(power)), power > 2.0 * np.median(power)
    lo = hi = peak
    while lo > 0 and high[lo - 1]:
        lo -= 1
    while hi < len(power) - 1 and high[hi + 1]:
        hi += 1
    return float(freq[lo]), float(freq[hi])


def _cause(fit: Fit, channel: str, test: dict[str, float]) -> str:
    """What a channel's coloured residual shows, and what to do about it."""
    lo, hi = residual_band(fit, channel)
    where = f"{lo:.0f} Hz" if lo == hi else f"{lo:.0f}-{hi:.0f} Hz"
    quantum = fit.prob.params.encoder_resolution / np.sqrt(12.0)
    if channel == "y" and quantum > 0 and fit.sigma[1] < 1.5 * quantum:
        return (f"y residual correlated at {where}, within a count of the encoder ({fit.sigma[1]:.2g} m "
                f"rms against the counts' {quantum:.2g}): the quantisation, not white where the cart "
                "moves less than a count a sample, and no model error")
    source = max(("u_c", "tau"), key=lambda u: test[f"max_cross_correlation_{u}"])
    cross = test[f"max_cross_correlation_{source}"]
    driven = (f"; correlated with {source} ({cross:.2f}, band +-{test['band_95']:.2g}): an actuator "
              "the model lacks (a drive of higher order, a dead band, backlash)"
              if cross > 2 * test["band_95"] else "")
    free = ",".join((*fit.free, *[k for k in STRUCTURE if k not in fit.free]))
    return (f"{channel} residual correlated at {where} (Ljung-Box p = {test['p_value']:.2g} over "
            f"{LB_LAGS} lags, lag-1 autocorrelation {test['lag1_autocorrelation']:.2f}): a mode or "
            f"coupling the model lacks (a body inertia, a compliant foot){driven}; the intervals "
            f"carry it (the segments' sandwich, up to {_widest(fit):.2g} times the white "
            "residuals' half-width) and the model-error term; free the structure (--free "
            + free + "), fit a longer log, or excite that band differently")


def _widest(fit: Fit) -> float:
    """The largest ratio of a key's sandwich to its white residuals' standard deviation."""
    return max((fit.std_segments.get(k, 0.0) / fit.std_noise[k] for k in fit.free
                if fit.std_noise.get(k)), default=1.0)


def warnings_of(fit: Fit) -> list[str]:
    """One line per parameter the log cannot pin down, naming the excitation that helps; one
    per channel whose residuals are not white, with its cause; the structure the log
    contradicts; a fit that did not converge."""
    out = []
    if fit.stopped is not None:
        out.append(f"the fit did not converge: its time cap stopped it in the fit of {fit.stopped} "
                   f"after {fit.iterations} evaluations; the estimates are where it stopped, not a "
                   "minimum: raise --max-seconds, fit a shorter log, or start from a parameter file "
                   "nearer the robot")
    elif not fit.converged:
        clipped = servo_clipped(fit)
        out.append(f"the fit did not converge within its evaluations ({fit.iterations}): the "
                   "estimates are where it stopped; " + (
                       f"the servo's stall limit clips its torque on {100 * clipped:.1f} % of the "
                       "samples, which puts kinks in the cost the solver creeps along while the "
                       "estimates hold still: compare with a fit of another log" if clipped else
                       "start from a parameter file nearer the robot"))
    for i, k in enumerate(fit.free):
        value, half = fit.estimate[k], Z95 * fit.std[k]
        ref = abs(value) if UNKNOWNS[k].relative else max(abs(value), UNKNOWNS[k].scale)
        bound = at_bound(fit, k)
        if bound is not None:
            out.append(f"{k}: at its bound {bound:.3g} {UNKNOWNS[k].unit}: the log shows none this "
                       f"model resolves; its interval is one-sided")
        elif half > WARN_RELATIVE * ref:
            out.append(f"{k}: the 95 % interval is +-{half:.3g} {UNKNOWNS[k].unit} "
                       f"({100 * half / ref:.0f} % of {ref:.3g}); the log does not identify it "
                       f"well: {UNKNOWNS[k].helps}")
        partners = [fit.free[j] for j in range(len(fit.free))
                    if j != i and abs(fit.correlation[i, j]) > WARN_CORRELATION]
        if partners:
            out.append(f"{k}: correlated beyond {WARN_CORRELATION} with {', '.join(partners)} "
                       f"(a near-singular information matrix): {UNKNOWNS[k].helps}")
    for channel, test in residual_tests(fit).items():
        if test["p_value"] < WHITE_P:
            out.append(_cause(fit, channel, test))
    for k, (value, std) in fit.structure.items():
        out.append(f"{k}: the log shows {value:.3g} +- {Z95 * std:.2g} {UNKNOWNS[k].unit} (95 %), "
                   f"where the file holds {float(getattr(fit.prob.params, k)):.3g}: the model the "
                   f"file fixes does not describe this log ({STRUCTURE_WHAT[k]}, or an effect it "
                   "stands in for), and the estimates above are biased by it (their intervals "
                   f"carry the shift); fit it too: --free {','.join((*fit.free, k))}")
    out += [f"--force: {why}" for why in fit.forced]
    if fit.lost[0]:
        out.append(f"the log lacks {fit.lost[0]} samples in {fit.lost[1]} gaps (telemetry frames "
                   f"lost): the fit uses the {fit.segments} segments clear of them")
    costs = fit.whole_costs if len(fit.whole_costs) > 1 else fit.delay_costs
    ordered = sorted(costs.values())
    if len(ordered) > 1 and ordered[1] < 1.5 * ordered[0]:
        where = "on the whole log" if costs is fit.whole_costs else "on the profile's first 10 s"
        out.append(f"delay_steps: the next best delay fits almost as well {where} "
                   f"(cost {ordered[1]:.4g} against {ordered[0]:.4g}): {DELAY_HELPS}")
    return out


INTERVALS = ("95 %: +-1.96 sigma of (J^T W J)^-1, each channel weighted by the noise its "
             "residuals show, widened by the model-error term: the half-width is at least the "
             "estimate's shift when the structure the file fixes (I_c, h) is freed plus the "
             "widened fit's own half-width; within the key's physical bounds")


def to_json(fit: Fit, log_path: Path, log_hash: str) -> dict[str, object]:
    params = {}
    for k in fit.free:
        lo, hi = fit.interval(k)
        params[k] = {"estimate": fit.estimate[k], "interval_95": [lo, hi], "std": fit.std[k],
                     "std_noise": fit.std_noise.get(k, fit.std[k]),
                     "std_segments": fit.std_segments.get(k, fit.std[k]),
                     "model_error": fit.model_error.get(k, 0.0), "at_bound": at_bound(fit, k),
                     "unit": UNKNOWNS[k].unit, "file": fit.prob.nominal[k]}
    structure = {k: {"estimate": value, "interval_95": list(interval(value, std, k, fit.prob.nominal[k])),
                     "file": fit.prob.nominal[k], "unit": UNKNOWNS[k].unit,
                     "contradicts_file": k in fit.structure,
                     "correlation": fit.widened_correlation[k]}
                 for k, (value, std) in fit.widened.items()}
    return {"log": str(log_path), "log_sha256": log_hash, "samples": fit.samples,
            "segments": fit.segments, "segment_samples": SEGMENT,
            "lost": {"samples": fit.lost[0], "gaps": fit.lost[1]},
            "delay_steps": {"estimate": fit.delay, "file": int(fit.prob.params.delay_steps),
                            "cost_by_delay": {str(d): c for d, c in fit.delay_costs.items()},
                            "cost_whole_log": {str(d): c for d, c in fit.whole_costs.items()}},
            "parameters": params, "intervals": INTERVALS, "structure": structure,
            "correlation": {"keys": list(fit.free), "matrix": fit.correlation.tolist()},
            "noise": {"theta_rms_rad": float(fit.sigma[0]), "y_rms_m": float(fit.sigma[1])},
            "residuals": residual_tests(fit),
            "warnings": warnings_of(fit),
            "fit": {"solver": "scipy.optimize.least_squares (trf, LSMR steps on the sparse "
                              "Jacobian), multiple shooting",
                    "cost": fit.cost, "evaluations": fit.iterations,
                    "converged": fit.converged, "stopped_in": fit.stopped,
                    "seconds": round(fit.seconds, 2)}}


def simulated_fit(fit: Fit) -> dict[str, np.ndarray]:
    """Measured and replayed theta and y with the fitted values and segment starts."""
    res = Residuals(fit.prob, fit.delay)
    values, states = res._split(fit.solution)
    theta, y = predict(fit.prob, [values], states, fit.delay)
    idx = fit.prob.starts[None, :] + np.arange(SEGMENT)[:, None]
    log = fit.prob.log
    return {"t": log["t"][idx].T.ravel(), "theta": log["theta"][idx].T.ravel(),
            "y": log["y"][idx].T.ravel(), "theta_fit": theta.T.ravel(), "y_fit": y.T.ravel()}




def nominal_values(params: Params) -> dict[str, float]:
    """Where the fit starts: the file's robot and its hardware as the simulator reads them."""
    hw = Hardware.of(params)
    servo = {k: float(getattr(params, k)) for k in SERVO_FREE} if hw.servo else {}
    return ({k: float(getattr(params, k)) for k in ROBOT_KEYS}
            | {k: float(getattr(hw, k)) for k in HARDWARE_KEYS} | servo)


@dataclass(frozen=True)
class Found:
    """What a fit found, as `identify --json` writes it: enough to write the identified file
    and to draw robots from its uncertainty (sim/ident/retune.py) without fitting again."""

    free: tuple[str, ...]
    estimate: dict[str, float]
    std: dict[str, float]
    correlation: np.ndarray
    delay: int
    delay_costs: dict[int, float]
    samples: int
    nominal: dict[str, float]  # the parameter file's values the fit started from
    warnings: tuple[str, ...]
    log_sha256: str

    def interval(self, key: str) -> tuple[float, float]:
        return interval(self.estimate[key], self.std[key], key, self.nominal[key])

    @classmethod
    def of(cls, fit: Fit, log_hash: str) -> Found:
        return cls(fit.free, dict(fit.estimate), dict(fit.std), fit.correlation, fit.delay,
                   dict(fit.delay_costs), fit.samples, {k: fit.prob.nominal[k] for k in fit.free},
                   tuple(warnings_of(fit)), log_hash)

    @classmethod
    def from_json(cls, data: dict, where: str) -> Found:
        """identify --json's output; a UserError naming `where` for anything else."""
        try:
            free = tuple(data["correlation"]["keys"])
            rows = data["parameters"]
            found = cls(free, {k: float(rows[k]["estimate"]) for k in free},
                        {k: float(rows[k]["std"]) for k in free},
                        np.array(data["correlation"]["matrix"], dtype=float),
                        int(data["delay_steps"]["estimate"]),
                        {int(d): float(c) for d, c in data["delay_steps"]["cost_by_delay"].items()},
                        int(data["samples"]), {k: float(rows[k]["file"]) for k in free},
                        tuple(data["warnings"]), str(data["log_sha256"]))
        except (KeyError, TypeError, ValueError) as e:
            raise UserError(f"{where}: not the output of `balance identify --json` ({e})") from None
        if found.correlation.shape != (len(free), len(free)) or set(free) - set(UNKNOWNS):
            raise UserError(f"{where}: its correlation matrix does not match its keys")
        return found


def write_identified(fit: Fit | Found, params_path: Path, out: Path, log_path: Path,
                     log_hash: str) -> Path:
    """The parameter file `params_path` with the estimates in, validated before it replaces
    `out`; its comments record the log's hash and each interval."""
    from derive.params import load, rewrite

    found = fit if isinstance(fit, Found) else Found.of(fit, log_hash)
    changes: dict[str, tuple[object, str]] = {}
    header = [f"Identified by `balance identify` from {log_path.name} (sha256 {log_hash}),",
              f"{found.samples} samples, starting from {params_path.name}; 95 % intervals:"]
    for k in found.free:
        lo, hi = found.interval(k)
        unit = UNKNOWNS[k].unit
        changes[f"{UNKNOWNS[k].table}.{k}"] = (
            float(found.estimate[k]), f"{unit}, identified: 95 % [{lo:.5g}, {hi:.5g}] "
                                    f"(was {found.nominal[k]:.5g})")
        header.append(f"  {k} = {found.estimate[k]:.6g} {unit}, [{lo:.5g}, {hi:.5g}]")
    changes["hardware.delay_steps"] = (found.delay, "samples, identified (cost profile over "
                                       f"{', '.join(map(str, found.delay_costs))})")
    header.append(f"  delay_steps = {found.delay} samples")
    header += [f"  warning: {w}" for w in found.warnings]
    text = rewrite(params_path, changes, header, out)

    def fill(part: Path) -> None:
        part.write_text(text, encoding="utf-8")
        load(part)  # a file that would not load is never written

    return whole(out, fill)
