"""The host's end of the serial link (derive/contract.py LINK_FRAMES): COBS framing with a
CRC-16, and the payloads packed as the generated balance_link.c packs them.

A frame is [kind u8][seq u16][payload][crc u16], little-endian, CRC-16/CCITT-FALSE over
everything before the CRC, COBS-encoded, ended by one 0x00 byte."""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass

from derive.contract import LINK_FRAMES, link_schema, link_type_size

SCHEMA = link_schema()
REQUEST_REPEAT_S = 0.25  # s between repeats of an unanswered request (balance telemetry's hello)
_CODES = {"f32": "f", "u32": "I", "u16": "H", "u8": "B"}


def _format(fields: tuple[tuple[str, str], ...]) -> str:
    return "<" + "".join(f"{link_type_size(t)}s" if t.startswith("u8[") else _CODES[t]
                         for _, t in fields)


@dataclass(frozen=True)
class FrameKind:
    name: str
    code: int
    sender: str
    fields: tuple[str, ...]
    layout: struct.Struct

    def pack(self, **values: object) -> bytes:
        return self.layout.pack(*(values[name] for name in self.fields))

    def unpack(self, payload: bytes) -> dict[str, object]:
        return dict(zip(self.fields, self.layout.unpack(payload), strict=True))


KINDS = {name: FrameKind(name, code, sender, tuple(f for f, _ in fields), struct.Struct(_format(fields)))
         for name, code, sender, _, fields in LINK_FRAMES}
BY_CODE = {k.code: k for k in KINDS.values()}


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (polynomial 0x1021, initial 0xFFFF), as link.c computes it."""
    return binascii.crc_hqx(data, 0xFFFF)


def cobs_encode(raw: bytes) -> bytes:
    out, block = bytearray(), bytearray()
    for byte in raw:
        if byte == 0:
            out += bytes([len(block) + 1]) + block
            block.clear()
        else:
            block.append(byte)
            if len(block) == 254:
                out += b"\xff" + block
                block.clear()
    return bytes(out + bytes([len(block) + 1]) + block)


def cobs_decode(data: bytes) -> bytes | None:
    out, i = bytearray(), 0
    while i < len(data):
        code = data[i]
        if code == 0 or i + code > len(data) or 0 in data[i + 1:i + code]:
            return None
        out += data[i + 1:i + code]
        i += code
        if code < 0xFF and i < len(data):
            out.append(0)
    return bytes(out)


def encode(kind: str, seq: int, **values: object) -> bytes:
    """One delimited frame."""
    k = KINDS[kind]
    raw = struct.pack("<BH", k.code, seq & 0xFFFF) + k.pack(**values)
    return cobs_encode(raw + struct.pack("<H", crc16(raw))) + b"\0"


@dataclass(frozen=True)
class Frame:
    kind: str
    seq: int
    values: dict[str, object]


class Receiver:
    """Bytes in, frames out; a frame that does not decode, fails its CRC or has the wrong
    size for its kind is counted in `bad` and dropped. A receiver that joins a stream already
    running (`mid_stream`) drops the bytes before the first delimiter, the tail of a frame it
    never saw the start of, and counts them in `skipped`, not as a bad frame."""

    def __init__(self, mid_stream: bool = False) -> None:
        self.buffer = bytearray()
        self.bad = 0
        self.skipped = 0
        self.synced = not mid_stream

    def feed(self, data: bytes) -> list[Frame]:
        frames = []
        for byte in data:
            if byte:
                self.buffer.append(byte)
                continue
            if not self.synced:
                self.skipped += len(self.buffer)
                self.synced = True
            elif self.buffer:
                frame = decode(bytes(self.buffer))
                if frame is None:
                    self.bad += 1
                else:
                    frames.append(frame)
            self.buffer.clear()
        return frames


def decode(encoded: bytes) -> Frame | None:
    raw = cobs_decode(encoded)
    if raw is None or len(raw) < 5 or crc16(raw[:-2]) != int.from_bytes(raw[-2:], "little"):
        return None
    kind = BY_CODE.get(raw[0])
    if kind is None or len(raw) - 5 != kind.layout.size:
        return None
    return Frame(kind.name, int.from_bytes(raw[1:3], "little"), kind.unpack(raw[3:-2]))
