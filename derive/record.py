"""What a generated controller is, as numbers: the one record that design.json holds, that
the templates render from, and that sim/, balance/ and bench/ read back. Free of sympy.

A loop kind owns its part of the record (`LoopRecord.gains`); everything else has the same
shape for every design. SCHEMA_VERSION moves whenever the layout does."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from derive.errors import UserError

SCHEMA_VERSION = 1
STATE = ("theta", "theta_dot", "y", "y_dot")  # the linear model's state, y about y_eq
COMMANDS = ("u_c", "tau")                     # the linear model's input columns


class RecordError(UserError):
    """design.json is not a record this toolchain reads."""


@dataclass(frozen=True)
class LinearModel:
    """x_dot = A x + B [u_c, tau] of the full model about y_eq (Eq. 7), x = [theta,
    theta_dot, y - y_eq, y_dot]; alpha is Eq. 10's v per metre of y - y_eq."""

    y_eq: float
    alpha: float
    A: tuple[tuple[float, ...], ...]
    B: tuple[tuple[float, ...], ...]  # one column per COMMANDS entry, tau's zero without an ankle
    eigenvalues: tuple[tuple[float, float], ...]  # of A, (real, imaginary), by real part
    state: tuple[str, ...] = STATE
    inputs: tuple[str, ...] = COMMANDS

    @classmethod
    def of(cls, y_eq: float, alpha: float, A: np.ndarray, B: np.ndarray) -> LinearModel:
        eig = sorted(np.linalg.eigvals(A), key=np.real)
        return cls(float(y_eq), float(alpha), _rows(A), _rows(B),
                   tuple((float(e.real), float(e.imag)) for e in eig))

    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.A), np.array(self.B)

    def column(self, command: str) -> np.ndarray:
        """B's column for one command: how u_c or tau enters x_dot."""
        return np.array(self.B)[:, self.inputs.index(command)]


@dataclass(frozen=True)
class LoopRecord:
    """The loop that holds theta, as its kind (derive/designs/spec.py) records it."""

    kind: str
    what: str
    gains: Mapping[str, Any]  # the kind's own gains, poles and constants, named as it names them


@dataclass(frozen=True)
class MracRecord:
    """Eq. 18's reference model, Eq. 23's matching gains, Eq. 31's P and the Eq. 37 law."""

    K_x: tuple[float, float]
    K_r: float
    P: tuple[tuple[float, float], tuple[float, float]]
    A_m: tuple[tuple[float, float], tuple[float, float]]
    B_m: tuple[float, float]
    reference_dc_gain: float  # steady y_m / r
    adaptation: Mapping[str, Any]


@dataclass(frozen=True)
class ControllerRecord:
    design: str
    model: str
    params: str               # the parameter file's name
    Ts: float                 # s
    linear: LinearModel
    loop: LoopRecord
    bounds: Mapping[str, float]  # each command's saturation: u_c to +-F_max (N), tau (N m)
    mrac: MracRecord
    sensitivity: Mapping[str, Any]
    io: Mapping[str, Any]        # derive/contract.py io_json()
    safety: Mapping[str, Any]    # derive/safety.py safety_constants()
    tunables: tuple[Mapping[str, Any], ...]  # the live parameter table, in index order
    operations_per_step: int
    provenance: Mapping[str, Any]  # codegen/provenance.py record()
    schema: int = field(default=SCHEMA_VERSION)

    @property
    def y_eq(self) -> float:
        return self.linear.y_eq

    def to_json(self) -> str:
        data = asdict(self)
        return json.dumps({"schema": data.pop("schema"), **data}, indent=2) + "\n"

    @classmethod
    def from_json(cls, text: str, where: str = "design.json") -> ControllerRecord:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise RecordError(f"{where}: not JSON ({exc})") from None
        if not isinstance(data, dict) or data.get("schema") != SCHEMA_VERSION:
            found = data.get("schema") if isinstance(data, dict) else None
            raise RecordError(f"{where}: record schema {found}, this toolchain reads "
                              f"{SCHEMA_VERSION}; regenerate it with `balance generate`")
        try:
            return cls(**{**data, "linear": _typed(LinearModel, data["linear"]),
                          "loop": LoopRecord(**data["loop"]), "mrac": _typed(MracRecord, data["mrac"]),
                          "tunables": tuple(data["tunables"])})
        except (KeyError, TypeError) as exc:
            raise RecordError(f"{where}: not a controller record ({exc})") from None


def _rows(matrix: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in np.atleast_2d(matrix))


def _frozen(value: Any) -> Any:  # noqa: ANN401
    return tuple(_frozen(v) for v in value) if isinstance(value, list) else value


def _typed(cls: type, data: Mapping[str, Any]) -> Any:  # noqa: ANN401
    """A record part from JSON, its lists back to tuples (as written)."""
    names = {f.name for f in fields(cls)}
    return cls(**{k: (_frozen(v) if k in names else v) for k, v in data.items()})
