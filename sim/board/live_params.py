"""The board's live parameter table from the host (derive/controller.py tunables; the
firmware's params.c): the table as design.json lists it, its CRC as the board computes it,
and the param_get and param_set exchanges over a link."""

from __future__ import annotations

import math
import struct
import time
from pathlib import Path

from codegen.outputs import record_of
from derive.contract import PARAM_RESULT
from derive.errors import ToolFailure, UsageError
from sim.board.link import Receiver, crc16, encode

RESULT_NAME = {v: k for k, v in PARAM_RESULT.items()}
REPLY_TIMEOUT_S = 2.0


def table(generated: Path) -> list[dict[str, object]]:
    """The design's live parameters, in index order (design.json's tunables)."""
    return [dict(t) for t in record_of(generated).tunables]


def entry(generated: Path, name: str) -> dict[str, object]:
    rows = {row["name"]: row for row in table(generated)}
    if name not in rows:
        raise UsageError(f"{name}: not a live parameter of this design; it has {', '.join(rows)}")
    return rows[name]


def assignment(text: str, generated: Path) -> tuple[dict[str, object], float]:
    """NAME=VALUE, checked against the table's bounds (the host refuses first)."""
    name, sep, value = text.partition("=")
    if not sep:
        raise UsageError(f"{text}: expected NAME=VALUE")
    row = entry(generated, name.strip())
    try:
        number = float(value)
    except ValueError:
        raise UsageError(f"{text}: {value!r} is not a number") from None
    if not (math.isfinite(number) and row["lo"] <= number <= row["hi"]):
        raise UsageError(f"{text}: outside {row['name']}'s bounds [{row['lo']:.6g}, {row['hi']:.6g}] "
                         f"{row['unit']}")
    return row, number


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def table_crc(values: list[float]) -> int:
    """params.c params_table_crc: CRC-16/CCITT-FALSE over the values as float32, in order."""
    return crc16(b"".join(struct.pack("<f", v) for v in values))


class ParamPort:
    """param_get and param_set over a byte link with write(bytes) and read(n) (pyserial)."""

    def __init__(self, link) -> None:  # noqa: ANN001
        self.link, self.receiver, self.seq = link, Receiver(), 0

    def _ask(self, frame: bytes, index: int) -> dict[str, object]:
        self.link.write(frame)
        end = time.monotonic() + REPLY_TIMEOUT_S
        while time.monotonic() < end:
            for got in self.receiver.feed(self.link.read(4096)):
                if got.kind == "param_value" and got.values["index"] == index:
                    v = dict(got.values)
                    v["result"] = RESULT_NAME.get(int(v["result"]), str(v["result"]))
                    return v
        raise ToolFailure(f"no param_value reply from the board within {REPLY_TIMEOUT_S:g} s")

    def get(self, index: int) -> dict[str, object]:
        self.seq += 1
        return self._ask(encode("param_get", self.seq, index=index), index)

    def set(self, index: int, value: float, crc: int) -> dict[str, object]:
        self.seq += 1
        return self._ask(encode("param_set", self.seq, index=index, value=value, table_crc=crc), index)

    def values(self, count: int) -> list[float]:
        return [float(self.get(i)["value"]) for i in range(count)]
