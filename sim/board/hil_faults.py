"""The faults `balance hil` injects, for both links (sim/board/hil.py, sim/board/hil_uart.py)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from derive.contract import INPUT_NAMES
from derive.errors import UsageError

ARMING_LIMIT = 4  # times the arming samples: a board that has not armed by then never will


def hold_until_armed(link, exchange, limit: int) -> tuple[dict, bool]:  # noqa: ANN001
    """Hold the robot still, the first sample's readings repeated (`exchange()`), until the
    board arms or `limit` samples have passed: the last reply and whether it armed. Counts the
    link's arming_samples and its largest command while disarmed, and marks where the run's
    telemetry starts (arming_telemetry) on a link that keeps telemetry."""
    from derive.safety import SUPERVISOR_BIT

    reply: dict = {}
    armed = False
    for _ in range(limit):
        reply = exchange()
        armed = not int(reply["status"]) & SUPERVISOR_BIT["DISARMED"]
        if armed:
            break
        link.arming_samples += 1
        link.disarmed_commands = max(link.disarmed_commands,
                                     abs(float(reply["u_c"])) + abs(float(reply["tau"])))
    if hasattr(link, "telemetry"):
        link.arming_telemetry = len(link.telemetry) - 1
    return reply, armed
# faults on the wire: --io uart only
WIRE_FAULTS = {
    "corrupt": "one sensor frame has one byte flipped on the wire (its CRC fails)",
    "drop": "one sensor frame is not sent",
    "duplicate": "the previous sensor frame is sent again in place of this one",
    "servo-silent": "the ankle servo does not answer one command",
    "servo-bad": "the ankle servo answers one command with a position above 254",
}


@dataclass(frozen=True)
class Fault:
    """One fault `balance hil --fault KIND@T` injects at t = T s (FAULTS says what each does)."""

    kind: str
    t: float

    @classmethod
    def parse(cls, text: str) -> Fault:
        kind, sep, when = text.partition("@")
        if not sep or kind not in FAULTS:
            raise UsageError(f"--fault {text}: expected KIND@T with KIND in {', '.join(FAULTS)}")
        try:
            t = float(when)
        except ValueError:
            raise UsageError(f"--fault {text}: {when!r} is not a time in s") from None
        if not (math.isfinite(t) and t >= 0.0):
            raise UsageError(f"--fault {text}: T must be a time in s, at least 0")
        return cls(kind, t)


# faults at the register level: --io twin only (sim/board/twin/link.py injects them)
TWIN_GLITCH_M = 0.02       # encoder-glitch: the channels jump this far within one tick
TWIN_FAULTS = {
    "who-am-i": "the MPU-6000 answers WHO_AM_I with 0x70, not 0x68 (from power-on)",
    "spi-bitflip": "one bit (bit 6 of ACCEL_ZOUT_H, 1 g at +-2 g) flips on the SPI bus in one burst",
    "imu-stuck": "the MPU-6000's data registers stop updating",
    "data-ready-missed": "the MPU-6000 skips one sample: its registers keep the last one",
    "encoder-glitch": f"the encoder's channels run {TWIN_GLITCH_M} m within one tick and stay off",
    "servo-bus-silent": "the wCK servo stops answering its commands",
    "main-loop-stuck": "the main loop stops where it is (interrupts still run): nothing kicks the "
                       "IWDG until it resets the part",
    "tick-lost": "SysTick no longer reaches the core, so the main loop waits for ever: no "
                 "deadman runs, the PWM holds its duty until the IWDG resets the part",
}
LOST_FRAMES = 3            # lost: this many sensor frames in a row
ENCODER_JUMP_M = 0.03      # encoder: the count jumps by this much and stays off
PUSH = (0.3, 30.0)         # push: s, N on the body at hip height (the robot falls)
FAULTS = {
    "lost": f"{LOST_FRAMES} sensor frames in a row are not read (hal_read_sensors is false)",
    "nan": "one sample's tilt is NaN",
    "stuck": "the IMU sticks: the tilt stays at its value at T",
    "encoder": f"the cart encoder jumps by {ENCODER_JUMP_M} m and stays off",
    "late": "one sensor frame arrives after the next tick (the tick overruns)",
    "push": f"a push of {PUSH[1]} N on the body for {PUSH[0]} s: the robot falls",
    **WIRE_FAULTS,
    **TWIN_FAULTS,
}
TWIN_PLANT_FAULTS = ("push",)  # the one host-side fault the twin takes: it acts on the plant


# The faults on the filtered tilt itself: with one, the host sends the tilt (sensors frames),
# not the IMU's burst for the board to filter (sensors_imu)
TILT_FAULTS = ("nan", "stuck")


def sensor_values(faults: tuple[Fault, ...], Ts: float, k: int, stuck: tuple[float, float] | None,
                  *values: float) -> tuple[tuple[float, ...], tuple[float, float] | None]:
    """Sample k's sensor readings (INPUT_NAMES order) with the value faults (nan, stuck,
    encoder) applied, and the stuck IMU's tilt and rate held since the stuck fault."""
    read = dict(zip(INPUT_NAMES, values, strict=True))
    for f in faults:
        k0 = int(round(f.t / Ts))
        if f.kind == "nan" and k == k0:
            read["theta"] = math.nan
        elif f.kind == "stuck" and k >= k0:
            stuck = (read["theta"], read["theta_dot"]) if stuck is None else stuck
            read["theta"], read["theta_dot"] = stuck
        elif f.kind == "encoder" and k >= k0:
            read["y"] += ENCODER_JUMP_M
    return tuple(read.values()), stuck
