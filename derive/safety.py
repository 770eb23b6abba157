"""What a fall is, and when the flight image may drive the actuators: defined once.

The simulator judges its runs by FALL (sim/loop/simulate.py), `balance report` quotes it, and
the flight image's supervisor (codegen/firmware_src/supervisor.c) cuts the actuators off
by it, through the BALANCE_FALL_* and BALANCE_ARM_* constants that balance.h carries for
each parameter file (safety_constants). The supervisor's status bits share balance.h's
status word with the controller's (derive/controller.py STATUS): they start at 0x100.

A fall, any one of:
- |theta| > FALL_THETA_DEG;
- the cart outside its travel [limits.y_min, limits.y_max] (at a rail end);
- |tau| at or beyond the foot's tipping limit (M + m) g foot.half_width for more than
  TIP_TIME_S: the onset of tipping, so the conservative rule (reason "tipping_onset"): a
  foot on its edge may come back. The simulator compares the torque the ankle applies with the simulated
  robot's sole; the firmware compares the torque it commands with the designed robot's.
  With foot.cop_margin < 1 the controller's own clamp keeps the command inside the sole,
  so on the board this criterion trips only where cop_margin = 1.

With a foot free on a floor (the MuJoCo plant, sim/loop/mujoco_plant.py) the third criterion is
the foot itself: rolled beyond FOOT_ROLL_FALL_DEG (reason "foot_roll"), past the angle at
which the body's centre of mass, about 0.42 m up, crosses the 4 cm sole's edge (5.4 deg).
"""

from __future__ import annotations

import math

from derive.errors import UserError

FALL_THETA_DEG = 30.0
FALL_THETA_RAD = math.radians(FALL_THETA_DEG)
TIP_TIME_S = 0.02  # the foot may sit on its edge this long (two samples at 100 Hz)
FOOT_ROLL_FALL_DEG = 10.0
FOOT_ROLL_FALL_RAD = math.radians(FOOT_ROLL_FALL_DEG)
FALL_REASONS = ("theta", "cart_travel", "tipping_onset", "foot_roll")
FALL_WHY = {  # each reason as `balance simulate` says it
    "theta": f"|theta| beyond {FALL_THETA_DEG:g} degrees",
    "cart_travel": "the cart at a rail end (outside [limits.y_min, limits.y_max])",
    "tipping_onset": f"the ankle torque at the sole's tipping limit for over {1e3 * TIP_TIME_S:g} ms",
    "foot_roll": f"the foot rolled beyond {FOOT_ROLL_FALL_DEG:g} degrees",
}
# The supervisor's status bit for each reason the board can see (it measures no foot roll)
FALL_BIT = {"theta": "FALL_TILT", "cart_travel": "FALL_CART", "tipping_onset": "FALL_TIP"}

# Arming: the actuators stay at zero until ARM_TIME_S of consecutive valid samples with
# |theta| below ARM_THETA_DEG and the cart inside its travel (the robot held upright).
ARM_THETA_DEG = 3.0
ARM_TIME_S = 0.5
# Sensor faults the supervisor latches (actuators cut off until reset):
SENSOR_LOSS_TIME_S = 0.05  # invalid or lost sensor samples in a row (5 at 100 Hz)
IMU_STUCK_TIME_S = 0.5     # the tilt bit-identical this long: a fused IMU at 100 Hz never is
ENCODER_JUMP_M = 0.02      # per sample: 2 m/s, beyond any speed F_max can give the cart
WATCHDOG_TIME_S = 0.05     # the independent watchdog resets the part after this without a kick
# The tick interrupt turns both outputs off while the main loop is more than this many ticks
# behind: one overrun is allowed, a second missed tick is a stuck loop. It acts long before
# the IWDG (the backstop for a lost tick interrupt); a bench HIL frame later than this also
# finds the outputs off until the loop commands again.
DEADMAN_SAMPLES = 2

# The supervisor's status bits: name, value, meaning. Bits 24-31 count overruns (saturating).
SUPERVISOR_STATUS = (
    ("DISARMED", 0x0100, "not armed yet: both commands are zero"),
    ("ARM_WAIT_TILT", 0x0200, "arming waits: |theta| not below the arming tilt, or an input invalid"),
    ("ARM_WAIT_CART", 0x0400, "arming waits: the cart is outside its travel"),
    ("CUT_OFF", 0x0800, "actuators cut off and latched until reset (a fall or a fault below)"),
    ("FALL_TILT", 0x1000, "fall: |theta| beyond the fall tilt"),
    ("FALL_CART", 0x2000, "fall: the cart at a rail end"),
    ("FALL_TIP", 0x4000, "fall: the ankle torque at the foot's tipping limit too long"),
    ("FAULT_SENSOR", 0x8000, "invalid or lost sensor samples for longer than the limit"),
    ("FAULT_IMU_STUCK", 0x10000, "the tilt did not change for longer than the limit"),
    ("FAULT_ENCODER_JUMP", 0x20000, "the cart position jumped further than the cart can move"),
    ("FRAME_LOST", 0x40000, "this sample's sensor frame was not read: commands zero"),
    ("OVERRUN", 0x80000, "the previous tick's work ran into this tick"),
)
OVERRUN_SHIFT = 24
SUPERVISOR_BIT = {name: value for name, value, _ in SUPERVISOR_STATUS}


def samples(seconds: float, Ts: float) -> int:
    """A time as a whole number of samples, at least one."""
    return max(1, math.ceil(seconds / Ts - 1e-9))


def tipping_torque(M: float, m: float, g: float, half_width: float) -> float:
    """N m: the ankle torque that puts the centre of pressure at the sole's edge."""
    return (M + m) * g * half_width


def longest_tick_s(Ts: float) -> float:
    """s: the longest a main-loop pass may take between two watchdog kicks on a real board. In
    the bench HIL it waits up to LINK_WAIT_TICKS ticks for the sensor frame and one more for
    the servo's reply, and then does its tick's work, which is shorter than a tick."""
    from derive.contract import LINK_WAIT_TICKS

    return (LINK_WAIT_TICKS + 2) * Ts


def check_watchdog(Ts: float) -> None:
    """The IWDG must not reset a board doing what the design allows."""
    if longest_tick_s(Ts) > WATCHDOG_TIME_S + 1e-12:
        raise UserError(f"Ts = {Ts} s: a bench HIL pass may take {longest_tick_s(Ts) * 1e3:.0f} ms, "
                        f"longer than the {WATCHDOG_TIME_S * 1e3:.0f} ms watchdog (derive/safety.py)")


def safety_constants(p) -> dict[str, float | int]:  # noqa: ANN001 (derive.params.Params)
    """The numbers balance.h carries for the supervisor, for one parameter file."""
    check_watchdog(p.Ts)
    return {"fall_theta_rad": FALL_THETA_RAD, "fall_y_min_m": p.y_min, "fall_y_max_m": p.y_max,
            "fall_tip_tau_nm": tipping_torque(p.M, p.m, p.g, p.half_width),
            "fall_tip_samples": samples(TIP_TIME_S, p.Ts) + 1,
            "arm_theta_rad": math.radians(ARM_THETA_DEG), "arm_samples": samples(ARM_TIME_S, p.Ts),
            "sensor_loss_samples": samples(SENSOR_LOSS_TIME_S, p.Ts),
            "imu_stuck_samples": samples(IMU_STUCK_TIME_S, p.Ts),
            "encoder_jump_m": ENCODER_JUMP_M,
            "deadman_samples": DEADMAN_SAMPLES, "watchdog_ms": round(WATCHDOG_TIME_S * 1000)}


def decode(status: int) -> list[str]:
    """The names of the supervisor's and the controller's bits set in a status word."""
    from derive.contract import STATUS

    names = [name for name, value, *_ in STATUS if status & value]
    return names + [name for name, value, _ in SUPERVISOR_STATUS if status & value]


def overruns(status: int) -> int:
    return (status >> OVERRUN_SHIFT) & 0xFF
