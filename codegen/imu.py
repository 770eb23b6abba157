"""The board's tilt filter (derive/imu.py filter_program) printed to C (float32, for the
firmware: c/balance_imu.{h,c}) and to numpy (float32, for the simulator:
python/balance_imu.py). Both print the same lines in the same order with the same float32
constants; with -ffp-contract=off every operation rounds alike, so the two agree bit for
bit (tests/codegen/test_imu.py)."""

from __future__ import annotations

from codegen.printers import float32_text
from derive.imu import COUNT_INPUTS, OUTPUTS, STATE, STATE_NEXT, FilterProgram, Op

CONFIGURED = (*STATE, "sign")  # what the filter's struct holds: its state and the mount's sign
_C_BINARY = {"add": "+", "sub": "-", "mul": "*", "div": "/", "gt": ">", "lt": "<"}


def _c(op: Op, local: set[str]) -> str:
    kind, args = op.kind, op.args
    if kind == "var":
        return args[0] if args[0] in local or args[0].isupper() else f"imu->{args[0]}"
    if kind == "const":
        return float32_text(args[0]) + "f"
    if kind == "float":
        return f"(float){_c(args[0], local)}"
    if kind == "neg":
        return f"(-{_c(args[0], local)})"
    if kind == "abs":
        return f"fabsf({_c(args[0], local)})"
    if kind == "select":
        return f"(({_c(args[0], local)}) ? {_c(args[1], local)} : {_c(args[2], local)})"
    return f"({_c(args[0], local)} {_C_BINARY[kind]} {_c(args[1], local)})"


def _py(op: Op) -> str:
    kind, args = op.kind, op.args
    if kind == "var":
        return f"state[{args[0]!r}]" if args[0] in CONFIGURED else args[0]
    if kind == "const":
        return f"_f32({float32_text(args[0])})"
    if kind == "float":
        return f"_np.asarray({_py(args[0])}, dtype=_np.int16).astype(_np.float32)"
    if kind == "neg":
        return f"(-{_py(args[0])})"
    if kind == "abs":
        return f"_np.abs({_py(args[0])})"
    if kind == "select":
        return f"_np.where({_py(args[0])}, {_py(args[1])}, {_py(args[2])}).astype(_np.float32)"
    return f"({_py(args[0])} {_C_BINARY[kind]} {_py(args[1])})"


def context(program: FilterProgram) -> dict[str, object]:
    """What the balance_imu templates print: constants, lines in C and in numpy."""
    local = {name for name, _ in program.lines} | set(COUNT_INPUTS)
    return {
        "constants": [{"name": n, "f32": float32_text(v) + "f", "py": float32_text(v), "value": v}
                      for n, v in program.constants],
        "c_lines": [f"const {'bool' if op.kind in ('gt', 'lt') else 'float'} {name} = {_c(op, local)};"
                    for name, op in program.lines],
        "py_lines": [f"{name} = {_py(op)}" for name, op in program.lines],
        "inputs": COUNT_INPUTS, "state": STATE, "outputs": OUTPUTS,
        "state_next": [(name, _c(_value(v), local), _py(_value(v))) for name, v in STATE_NEXT.items()],
        "operations": sum(_count(op) for _, op in program.lines),
    }


def _value(v: str | float) -> Op:
    return Op("var", (v,)) if isinstance(v, str) else Op("const", (float(v),))


def _count(op: Op) -> int:
    if op.kind in ("var", "const"):
        return 0
    return 1 + sum(_count(a) for a in op.args if isinstance(a, Op))
