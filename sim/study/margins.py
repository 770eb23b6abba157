"""`balance margins`: how much of each hardware imperfection a design survives.

For each [hardware] key, with the other keys at the parameter file's values (the shipped
defaults where a file has no [hardware] table), the largest imperfection at which the
design still stands from 2 degrees for 10 s on the derived plant, coupled loop. A bracket
[still stands, falls] is narrowed by trying BRACKET_POINTS values inside it per round, every
key and every value in one vectorised batch; one seeded run per value, every run with the
same noise sequence (so values differ only in the key, not in their luck). A key the design
survives up to its search bound is reported as that bound and listed in at_search_bound.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sim.loop.hardware import KEYS, Hardware
from sim.loop.simulate import Setup, simulate

# (search bound, direction): the value searched toward, and whether larger or smaller is worse
SEARCH = {"delay_steps": (20, "larger"), "cart_lag": (0.5, "larger"), "ankle_lag": (0.5, "larger"),
          "cart_coulomb": (20.0, "larger"), "ankle_rate_max": (0.1, "smaller"),
          "theta_noise": (0.05, "larger"), "theta_bias": (0.2, "larger"),
          "theta_lag": (0.5, "larger"), "encoder_resolution": (0.01, "larger")}
# With the MPU-6000 model the tilt's white noise and bias are not the sensor's: its own keys
# (derive/imu.py Imu, SI units per sample) are searched instead, the DLPF's lag as theta_lag.
IMU_SEARCH = {"gyro_sigma": (0.1, "larger"), "accel_sigma": (2.0, "larger"),
              "gyro_bias": (0.2, "larger"), "accel_bias": (2.0, "larger"),
              "mount_height": (1.0, "larger")}
WHITE_TILT_ONLY = ("theta_noise", "theta_bias")
BRACKET_POINTS = 7
ROUNDS = 3


def keys_of(hw: Hardware) -> tuple[str, ...]:
    """The keys searched: [hardware]'s, and with the MPU-6000 its own in place of the
    white-noise tilt's."""
    if hw.imu is None:
        return KEYS
    return (*(k for k in KEYS if k not in WHITE_TILT_ONLY), *IMU_SEARCH)


def search_of(key: str) -> tuple[float, str]:
    return SEARCH[key] if key in SEARCH else IMU_SEARCH[key]


def value_of(hw: Hardware, key: str) -> float:
    return float(np.asarray(getattr(hw.imu, key) if key in IMU_SEARCH else getattr(hw, key)))


def _batch(setup: Setup, trials: list[tuple[str, float]]) -> np.ndarray:
    """Stands (bool per trial): each trial changes one key from the setup's hardware."""
    base = setup.hardware or Hardware.of(setup.params)
    n = len(trials)
    values = {k: np.full(n, value_of(base, k)) for k in (*KEYS, *(IMU_SEARCH if base.imu else ()))}
    for i, (key, value) in enumerate(trials):
        values[key][i] = value
    imu = replace(base.imu, **{k: values.pop(k) for k in IMU_SEARCH}) if base.imu else None
    hw = base.with_values(**values, imu=imu)  # the servo kept
    result = simulate(replace(setup, runs=n, hardware=hw, theta0=None, robot={},
                              run_seeds=np.zeros(n, dtype=int)))
    return ~result.fell


def _candidates(key: str, good: float, bad: float) -> list[float]:
    points = np.linspace(good, bad, BRACKET_POINTS + 2)[1:-1]
    if key == "delay_steps":
        return sorted({float(v) for v in np.round(points)} - {good, bad})
    return [float(v) for v in points]


def _narrowed(bracket: list[float], values: list[float], stood: list[bool]) -> list[float]:
    """The new [still stands, falls]: around the first value, from the good end, that fell."""
    good, bad = bracket
    for value, ok in zip(values, stood, strict=True):
        if not ok:
            return [good, value]
        good = value
    return [good, bad]


def margins(setup: Setup, progress=None) -> dict[str, object]:  # noqa: ANN001
    base = setup.hardware or Hardware.of(setup.params)
    keys = keys_of(base)
    defaults = {k: value_of(base, k) for k in keys}
    first = [("delay_steps", defaults["delay_steps"])] + [(k, search_of(k)[0]) for k in keys]
    stands = _batch(setup, first)
    out: dict[str, object] = {"stands_at_defaults": bool(stands[0]),
                              "theta0_deg": setup.theta0_deg, "duration": setup.duration,
                              "plant": setup.plant, "loop": setup.loop, "defaults": defaults,
                              "search_bounds": {k: search_of(k)[0] for k in keys},
                              "worse_when": {k: search_of(k)[1] for k in keys},
                              "linear": linear(setup)}
    if not stands[0]:
        return out | {"margins": dict.fromkeys(keys), "at_search_bound": [],
                      "note": "falls at the defaults: no margin to search"}
    bracket = {k: [defaults[k], search_of(k)[0]] for k in keys}
    at_bound = [k for k, ok in zip(keys, stands[1:], strict=True) if ok]
    open_keys = [k for k in keys if k not in at_bound]
    for round_ in range(ROUNDS):
        if progress:
            progress(f"margins: round {round_ + 1}/{ROUNDS}")
        tried = {k: _candidates(k, *bracket[k]) for k in open_keys}
        trials = [(k, v) for k in open_keys for v in tried[k]]
        if not trials:
            break
        outcome = iter(_batch(setup, trials))
        for key in open_keys:
            bracket[key] = _narrowed(bracket[key], tried[key], [next(outcome) for _ in tried[key]])
    values = {k: (search_of(k)[0] if k in at_bound else bracket[k][0]) for k in keys}
    return out | {"margins": values, "at_search_bound": at_bound,
                  "falls_at": {k: bracket[k][1] for k in open_keys},
                  "friction": {"cart_coulomb": defaults["cart_coulomb"],
                               "delay_steps_at_zero_friction": delay_margin(setup, cart_coulomb=0.0),
                               "note": FRICTION_NOTE}}


SLOW_DURATION_S = 30.0  # a slow instability (+0.3 1/s at delay 3, friction 0) outlasts 10 s
FRICTION_NOTE = ("near rest the smoothed Coulomb friction acts as a damper of cart_coulomb / "
                 "CART_STICTION_SPEED (sim/loop/hardware.py), so the simulated delay margin leans on it")


def delay_margin(setup: Setup, **changes: float) -> int | None:
    """The most whole samples of delay the design stands, with `changes` to the hardware;
    None if it falls without any delay."""
    base = (setup.hardware or Hardware.of(setup.params)).with_values(**changes)
    bound = int(SEARCH["delay_steps"][0])
    long = replace(setup, hardware=base, duration=max(setup.duration, SLOW_DURATION_S))
    stood = _batch(long, [("delay_steps", float(d)) for d in range(bound + 1)])
    if not stood[0]:
        return None
    return int(np.argmin(stood)) - 1 if not stood.all() else bound


def linear(setup: Setup) -> dict[str, object]:
    """sim/study/linear.py's analysis as designed (ideal hardware) and at the file's [hardware]."""
    from sim.study.linear import analyse

    return {"as_designed": analyse(setup.params, setup.generated, Hardware.ideal()),
            "at_hardware": analyse(setup.params, setup.generated, setup.hardware)}


# What `balance flash` asks of each margin before it programs a board: the worst value a
# design still stands at must be at least this far beyond the key's value in the file.
# ("plus", n): n more; ("times", f): f times (larger is worse) or 1/f times (smaller is worse).
GATE = {
    "delay_steps": ("plus", 2),       # two more samples: a bus retry or a late IMU read
    "cart_lag": ("times", 2.0),       # motor and belt: the lag doubles over temperature and wear
    "ankle_lag": ("times", 2.0),      # servo: the same
    "cart_coulomb": ("times", 2.0),   # rail friction doubles with dirt and a dry belt
    "ankle_rate_max": ("times", 2.0),  # a servo at low battery slews half as fast
    "theta_noise": ("times", 3.0),    # an IMU on a vibrating body: three times the bench noise
    "theta_bias": ("times", 2.0),     # mounting after a knock, gyro bias with temperature
    "theta_lag": ("times", 2.0),      # a stronger filter chosen against vibration
    "encoder_resolution": ("times", 4.0),  # a coarser encoder or a slipping belt
    # the MPU-6000's own keys, in place of theta_noise and theta_bias:
    "gyro_sigma": ("times", 3.0),     # the gyro on a vibrating body: three times the datasheet's
    "accel_sigma": ("times", 3.0),    # the accelerometer the same
    "gyro_bias": ("times", 2.0),      # the zero-rate output drifts with temperature
    "accel_bias": ("times", 2.0),     # the mount after a knock
    "mount_height": ("plus", 0.05),   # m: the board mounted 5 cm higher than measured
}


def gate_required(key: str, default: float) -> float:
    """The margin `balance flash` requires of a key whose value in the file is `default`."""
    how, amount = GATE[key]
    if how == "plus":
        return default + amount
    return default * amount if search_of(key)[1] == "larger" else default / amount


def gate_shortfalls(result: dict[str, object]) -> list[str]:
    """Every key whose margin falls short of GATE, as `key margin < required` (empty: passes)."""
    if not result["stands_at_defaults"]:
        return ["falls at the file's [hardware] values"]
    short = []
    at_hardware = result["linear"]["at_hardware"]
    if not at_hardware["stable"]:
        short.append(f"the linearised loop is unstable at the file's [hardware] (slowest mode "
                     f"{at_hardware['slowest_mode_per_s']:+.3g} 1/s)")
    for key, margin in result["margins"].items():
        need = gate_required(key, result["defaults"][key])
        worse_larger = result["worse_when"][key] == "larger"
        if (margin < need) if worse_larger else (margin > need):
            short.append(f"{key} {margin:.4g} {'<' if worse_larger else '>'} {need:.4g}")
    return short
