"""The controller's run-time contract, defined once and free of sympy: its inputs, outputs
and status bits, and what an input fault resets. balance.h, balance.c, the Python module,
the ctypes structs, the PIL and HIL decoders, design.json and the tests are all built from it;
the simulator and the firmware code import it without the symbolic toolchain."""

from __future__ import annotations

from dataclasses import dataclass

from derive.imu import BURST_BYTES

# balance_input_t in order (theta_dot last, so the older fields keep their offsets)
INPUTS = (("theta", "rad", "stance-leg tilt from the vertical, + toward the cart's side"),
          ("y", "m", "cart position from B"),
          ("y_dot", "m/s", "cart velocity"),
          ("theta_dot", "rad/s", "tilt rate from the gyro, + toward the cart's side (designs "
           "that do not use it ignore it)"))
# balance_output_t in order (tau after status, so the older fields keep their offsets)
OUTPUTS = (("u_c", "real", "N", "cart force command"),
           ("y_ref", "real", "m", "cart reference"),
           ("v", "real", "-", "virtual control of Eq. 10"),
           ("status", "uint32", "bits", "BALANCE_STATUS_* below"),
           ("tau", "real", "N m", "ankle torque command (0 without an ankle loop)"))
# status bits: name, value, the block flag that raises it (None: raised by balance_step itself)
STATUS = (("INPUT_NONFINITE", 0x01, None, "NaN or Inf in an input: u_c = 0, state held"),
          ("INPUT_RANGE", 0x02, None, "input outside its physical range: as above"),
          ("Y_REF_SATURATED", 0x04, "y_ref_saturated", "y_ref clipped to [y_min, y_max]"),
          ("U_C_SATURATED", 0x08, "u_c_saturated", "u_c clipped to +-F_max"),
          ("STATE_RESET", 0x10, None, "internal state went non-finite and was reset"),
          ("TAU_SATURATED", 0x20, "tau_saturated", "ankle torque clipped to +-BALANCE_TAU_MAX_NM"))
GAINS = ("k_x1", "k_x2", "k_r")      # the adaptive gains of Eq. 20, in the state

# The log of one run, one CSV row per controller sample: what the sensors measured and what
# the actuators were commanded (excitation included). `balance simulate --log` writes it and
# the board's telemetry log has the same columns; readers ignore any others.
LOG_COLUMNS = (("t", "s", "time of the sample"),
               ("theta", "rad", "measured tilt"),
               ("y", "m", "measured cart position"),
               ("u_c", "N", "commanded cart force"),
               ("tau", "N m", "commanded ankle torque"))
# ... and with a position-servo ankle (hardware.ankle_interface = "position") one more: the
# reading its driver turned tau into a position command from, so a fit can replay the command
LOG_SERVO_COLUMN = ("servo_position", "rad", "the position the ankle's driver commanded from "
                    "this sample: the servo's reported position (the tilt until it answers; "
                    "0 where the board has no position servo)")

INPUT_NAMES = tuple(name for name, *_ in INPUTS)
OUTPUT_NAMES = tuple(name for name, *_ in OUTPUTS)
VALUE_OUTPUTS = tuple(name for name, kind, *_ in OUTPUTS if kind == "real")
STATUS_BIT = {name: value for name, value, *_ in STATUS}
FLAGS = tuple(flag for *_, flag, _ in STATUS if flag)
BLOCK_OUTPUTS = (*VALUE_OUTPUTS, *FLAGS)  # what the blocks must compute


# What balance_step does around the blocks, stated once: balance.c, the Python module and
# the tests' reference controller all follow these tables.
THETA_VALID = 1.5707963267948966  # rad: the leg cannot pass horizontal
RAIL_MARGIN = 0.02                # m the encoder may read beyond either rail end
Y_DOT_VALID = 10.0                # m/s the cart cannot reach
THETA_DOT_VALID = 8.0             # rad/s: inside the gyro's +-500 deg/s (8.73 rad/s), so a
                                  # saturated gyro is a fault
RESTART_ON_FAULT = {"started": 0.0}  # state set on an input fault; the rest is held


def input_limits(y_min: float, y_max: float) -> dict[str, tuple[float, float]]:
    """Physically possible readings, per input, as [lo, hi]; anything else is a fault."""
    return {"theta": (-THETA_VALID, THETA_VALID), "y": (y_min - RAIL_MARGIN, y_max + RAIL_MARGIN),
            "y_dot": (-Y_DOT_VALID, Y_DOT_VALID), "theta_dot": (-THETA_DOT_VALID, THETA_DOT_VALID)}


def safe_outputs(y_eq: float) -> dict[str, float]:
    """What a fault outputs: no force, no torque, the cart asked to stay at the equilibrium."""
    return {"u_c": 0.0, "y_ref": y_eq, "v": 0.0, "tau": 0.0}


@dataclass(frozen=True)
class Fault:
    """One way balance_step refuses to run, or to keep, the blocks' result; earlier rows
    take precedence. `state` is "restart" (held, with RESTART_ON_FAULT set: the observer
    starts again bumplessly from the next valid sample) or "initial" (balance_init). The
    outputs are safe_outputs() with the status bit; "initial" keeps the blocks' flags.
    `passes`: for an input fault, the test of the inputs that rules it out (the generated
    C's inputs_<passes>(), the Python module's <passes>); both render the order from here.
    Each input fault's test implies the earlier ones' (in range implies finite: every
    comparison is false for NaN), so the C tests from the last and runs the blocks on one."""

    status: str
    when: str
    state: str
    passes: str = ""


FAULTS = (Fault("INPUT_NONFINITE", "an input is NaN or Inf", "restart", passes="finite"),
          Fault("INPUT_RANGE", "an input is finite and outside input_limits()", "restart",
                passes="in_range"),
          Fault("STATE_RESET", "the inputs are valid and the sum of the next state is not finite "
                "(a state is NaN or infinite, or past about 1e37)", "initial"))
FAULT = {f.status: f for f in FAULTS}


def io_json() -> dict[str, object]:
    """The contract as design.json records it."""
    return {"inputs": [{"name": n, "unit": u, "what": w} for n, u, w in INPUTS],
            "outputs": [{"name": n, "type": k, "unit": u, "what": w} for n, k, u, w in OUTPUTS],
            "status": [{"name": f"BALANCE_STATUS_{n}", "value": v, "what": w}
                       for n, v, _, w in STATUS]}


# The serial link between the board and a host (telemetry, HIL, the handshake): frames of
# [kind u8][seq u16][payload][crc u16], little-endian, CRC-16/CCITT-FALSE over everything
# before it, COBS-encoded and ended by a 0x00 byte. balance_link.{h,c} and sim/board/link.py are
# generated from / built on this table; LINK_SCHEMA hashes it, and the handshake carries it.
# Field types: f32, u32, u16, u8, or u8[N].
LINK_BAUD = 921_600        # USART1: 1 Mbit/s class, so a telemetry frame fits a 1 ms slot
# HIL: ticks the board waits for a sensor frame before it is lost; with the tick's own and one
# more for the servo's reply they fit the watchdog (derive/safety.py check_watchdog)
LINK_WAIT_TICKS = 3
BUILD_ID_BYTES = 16
PRBS_FIELDS = (("amplitude", "f32"), ("hold", "u16"), ("bits", "u8"), ("seed", "u16"))
LINK_FRAMES = (
    ("hello", 0x01, "board", "who the board is: sent at start-up and when asked",
     (("schema", "u32"), ("build_id", f"u8[{BUILD_ID_BYTES}]"), ("core_clock_hz", "u32"),
      ("control_hz", "u32"), ("board_status", "u32"))),
    ("request", 0x02, "host", "ask for the hello (what = 1) or take the sensors from the link "
     "(what = 2: HIL; only while disarmed, until reset)",
     (("what", "u8"),)),
    ("sensors", 0x03, "host", "HIL: this tick's sensor readings, in place of the IMU and encoder",
     tuple((name, "f32") for name in INPUT_NAMES)),
    ("sensors_imu", 0x09, "host", "HIL: this tick's encoder readings and the IMU's burst read "
     "(derive/imu.py BURST), which the board's own IMU path filters, in place of SPI1 and TIM2",
     (("y", "f32"), ("y_dot", "f32"), ("imu", f"u8[{BURST_BYTES}]"))),
    ("telemetry", 0x04, "board", "every tick: what the controller read, did and holds",
     (("tick", "u32"), ("sensor_seq", "u16"),
      *((name, "f32") for name in INPUT_NAMES),
      *((name, "f32" if kind == "real" else "u32") for name, kind, *_ in OUTPUTS),
      *((name, "f32") for name in GAINS), (LOG_SERVO_COLUMN[0], "f32"),
      ("overruns", "u32"), ("board_status", "u32"), ("frames_bad", "u16"),
      ("frames_duplicate", "u16"), ("frames_lost", "u16"), ("servo_missing", "u16"),
      ("servo_bad", "u16"), ("params_crc", "u16"), ("params_refused", "u16"))),
    ("param_set", 0x05, "host", "write one live parameter; staged, and swapped in whole at the "
     "next tick boundary if the staged table's CRC is table_crc",
     (("index", "u8"), ("value", "f32"), ("table_crc", "u16"))),
    ("param_get", 0x06, "host", "read one live parameter", (("index", "u8"),)),
    ("param_value", 0x07, "board", "one live parameter, its bounds, and what became of a write "
     "(result: PARAM_RESULT)",
     (("index", "u8"), ("value", "f32"), ("lo", "f32"), ("hi", "f32"), ("result", "u8"),
      ("table_crc", "u16"))),
    ("experiment", 0x08, "host", "run an experiment plan (sim/ident/experiment.py): from the first "
     "armed tick on, for `ticks` ticks, each command gets its PRBS; stopped for good if the "
     "measured tilt leaves +-theta_bound or the cart [y_low, y_high] (a zero-tick plan stops "
     "a running one)",
     (*((f"u_c_{name}", kind) for name, kind in PRBS_FIELDS),
      *((f"tau_{name}", kind) for name, kind in PRBS_FIELDS),
      ("ticks", "u32"), ("theta_bound", "f32"), ("y_low", "f32"), ("y_high", "f32"))),
)
# The experiment's maximal-length shift registers: bits -> the tap of x^bits + x^tap + 1
PRBS_TAPS = {9: 5, 10: 7, 11: 9}
# hil: the sensors from the link, the board waiting LINK_WAIT_TICKS for each frame (a real
# board on the bench); hil_lockstep: the board resets into a HIL whose clock stops while it
# waits for the host's turn, which the host ends with sync (the emulated board: whatever the
# host's speed, the board sees what it would on the robot)
LINK_REQUEST = {"hello": 1, "hil": 2, "hil_lockstep": 3, "sync": 4}
# param_value's result: what the board did with a param_get or param_set
PARAM_RESULT = {"read": 0, "staged": 1, "out_of_bounds": 2, "bad_crc": 3, "unknown": 4}
# board_status bits (hello and telemetry): what the board file found about itself
BOARD_STATUS = (("HSE_FAILED", 0x1, "the crystal did not start: the PLL runs from the HSI"),
                ("PLL_FAILED", 0x2, "the PLL did not lock: the core runs on the 16 MHz HSI"),
                ("SENSORS_FROM_LINK", 0x4, "HIL: the sensors come from the link's frames"),
                ("SERVO_SILENT", 0x8, "the ankle servo has not answered for BALANCE_SENSOR_LOSS_SAMPLES"),
                ("EXPERIMENT", 0x10, "an experiment plan's excitation is in the commands"),
                ("EXPERIMENT_STOPPED", 0x20, "the last experiment left its bounds or the board "
                 "disarmed, and was stopped before its end"),
                ("EXPERIMENT_REFUSED", 0x40, "the last experiment plan sent is one the board "
                 "cannot run (nothing was staged)"),
                ("LOCKSTEP", 0x80, "HIL in lockstep: the board booted into it, and its tick "
                 "clock stops while it waits for the host's sync"),
                ("WATCHDOG_RESET", 0x100, "the part's last reset was its watchdog's (RCC_CSR "
                 "IWDGRSTF): the main loop stopped kicking it; the board came back disarmed"))
LINK_FRAME_OVERHEAD = 5    # kind, seq, crc


def link_type_size(kind: str) -> int:
    if kind.startswith("u8["):
        return int(kind[3:-1])
    return {"f32": 4, "u32": 4, "u16": 2, "u8": 1}[kind]


def link_schema() -> int:
    """A 32-bit hash of the frame table, the board status bits, the requests and the
    experiment's shift registers: both ends compare it in the handshake."""
    import hashlib

    text = ";".join(f"{name}:{code}:" + ",".join(f"{f}/{t}" for f, t in fields)
                    for name, code, _, _, fields in LINK_FRAMES)
    text += ";" + ",".join(f"{name}={value}" for name, value, _ in BOARD_STATUS)
    text += ";" + ",".join(f"{name}={value}" for name, value in LINK_REQUEST.items())
    text += ";" + ",".join(f"{bits}:{tap}" for bits, tap in sorted(PRBS_TAPS.items()))
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "little")
