"""The controller's run-time contract, defined once and free of sympy: its inputs, outputs
and status bits, and what an input fault resets. balance.h, balance.c, the Python module,
the ctypes structs, the PIL and HIL decoders, design.json and the tests are all built from it;
the simulator and the firmware code import it without the symbolic toolchain."""

from __future__ import annotations

INPUTS = (("theta", "rad", "stance-leg tilt from the vertical, + toward the cart's side"),
          ("y", "m", "cart position from B"),
          ("y_dot", "m/s", "cart velocity"))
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
RESTART_ON_FAULT = {"started": 0.0}  # state set on an input fault; the rest is held
GAINS = ("k_x1", "k_x2", "k_r")      # the adaptive gains of Eq. 20, in the state

INPUT_NAMES = tuple(name for name, *_ in INPUTS)
OUTPUT_NAMES = tuple(name for name, *_ in OUTPUTS)
VALUE_OUTPUTS = tuple(name for name, kind, *_ in OUTPUTS if kind == "real")
STATUS_BIT = {name: value for name, value, *_ in STATUS}
FLAGS = tuple(flag for *_, flag, _ in STATUS if flag)
BLOCK_OUTPUTS = (*VALUE_OUTPUTS, *FLAGS)  # what the blocks must compute


def io_json() -> dict[str, object]:
    """The contract as design.json records it."""
    return {"inputs": [{"name": n, "unit": u, "what": w} for n, u, w in INPUTS],
            "outputs": [{"name": n, "type": k, "unit": u, "what": w} for n, k, u, w in OUTPUTS],
            "status": [{"name": f"BALANCE_STATUS_{n}", "value": v, "what": w}
                       for n, v, _, w in STATUS]}
