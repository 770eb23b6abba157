"""The serial link: the host's framing (sim/board/link.py) against the board's (firmware_src/link.c
and the generated balance_link.c, built for the host), frame for frame."""

import ctypes
import struct
import subprocess

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from codegen.firmware import FIRMWARE_SRC
from codegen.generate import link_context
from derive.contract import INPUT_NAMES, LINK_FRAMES, link_schema
from sim.board import link

from ...conftest import REPO

C_DIR = REPO / "generated" / "ankle-assist" / "scenario1" / "c"  # balance.h
LINK_DIR = REPO / "generated" / "link"


def test_crc16_is_ccitt_false():
    assert link.crc16(b"123456789") == 0x29B1  # the catalogue's check value


@given(st.binary(max_size=600))
def test_cobs_round_trips_and_has_no_zero(raw):
    encoded = link.cobs_encode(raw)
    assert 0 not in encoded and link.cobs_decode(encoded) == raw


@given(st.integers(0, 0xFFFF), st.lists(st.floats(width=32, allow_nan=False), min_size=4, max_size=4))
def test_a_sensor_frame_decodes_to_what_was_encoded(seq, values):
    frame = link.encode("sensors", seq, **dict(zip(INPUT_NAMES, values, strict=True)))
    (got,) = link.Receiver().feed(frame)
    assert got.kind == "sensors" and got.seq == seq
    assert [got.values[k] for k in INPUT_NAMES] == values


@given(st.integers(0, 1000), st.integers(1, 255))
def test_a_flipped_byte_is_caught(where, flip):
    frame = bytearray(link.encode("sensors", 7, theta=0.01, y=0.1, y_dot=-0.2, theta_dot=0.0))
    i = where % (len(frame) - 1)
    frame[i] ^= flip
    receiver = link.Receiver()
    assert receiver.feed(bytes(frame)) == [] and receiver.bad >= 1


@given(st.integers(1, 1000))
def test_a_listener_that_joins_mid_frame_skips_the_tail_and_counts_no_bad_frame(cut):
    first = link.encode("sensors", 1, theta=0.01, y=0.1, y_dot=-0.2, theta_dot=0.0)
    second = link.encode("sensors", 2, theta=0.02, y=0.1, y_dot=-0.2, theta_dot=0.0)
    tail = first[1 + cut % (len(first) - 2):]  # at least the start byte lost, the delimiter kept
    joined = link.Receiver(mid_stream=True)
    (got,) = joined.feed(tail + second)
    assert got.seq == 2 and joined.bad == 0 and joined.skipped == len(tail) - 1
    from_the_start = link.Receiver()  # the link's own receiver saw every byte: a tail is bad
    assert from_the_start.feed(tail + second)[-1].seq == 2 and from_the_start.bad == 1


def test_the_header_carries_the_schema_of_the_table():
    text = (LINK_DIR / "balance_link.h").read_text()
    assert f"#define BALANCE_LINK_SCHEMA 0x{link_schema():08X}u" in text
    for name, code, *_ in LINK_FRAMES:
        size = link.KINDS[name].layout.size
        assert f"#define BALANCE_LINK_{name.upper()}_SIZE {size}u" in text
        assert f"#define BALANCE_LINK_{name.upper()} 0x{code:02x}u" in text


@pytest.fixture(scope="module")
def board_link(tmp_path_factory):
    """link.c and balance_link.c as the board builds them, in a host library."""
    out = tmp_path_factory.mktemp("link") / "liblink.so"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-shared", "-fPIC",
                    "-I", str(C_DIR), "-I", str(LINK_DIR), "-I", str(FIRMWARE_SRC),
                    str(FIRMWARE_SRC / "link.c"), str(LINK_DIR / "balance_link.c"), "-o", str(out)],
                   check=True)
    lib = ctypes.CDLL(str(out))
    lib.link_encode.restype = ctypes.c_uint32
    lib.link_crc16.restype = ctypes.c_uint16
    lib.link_rx_push.restype = ctypes.c_bool
    return lib


SIZES = link_context()


class Frame(ctypes.Structure):  # link.h link_frame_t
    _fields_ = [("kind", ctypes.c_uint8), ("seq", ctypes.c_uint16), ("size", ctypes.c_uint32),
                ("payload", ctypes.c_uint8 * SIZES["max_payload"])]


class Rx(ctypes.Structure):  # link.h link_rx_t
    _fields_ = [("buffer", ctypes.c_uint8 * SIZES["max_encoded"]), ("used", ctypes.c_uint32),
                ("overflow", ctypes.c_bool), ("bad", ctypes.c_uint32)]


def _telemetry(seed: int) -> dict[str, object]:
    kind = link.KINDS["telemetry"]
    codes = kind.layout.format[1:]
    values = {}
    for i, (name, code) in enumerate(zip(kind.fields, codes, strict=True)):
        values[name] = (struct.unpack("<f", struct.pack("<f", (seed + i) * 0.37 - 5.0))[0]
                        if code == "f" else (seed * 7919 + i) % (1 << (16 if code == "H" else 32)))
    return values


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 10_000), st.integers(0, 0xFFFF))
def test_the_board_encodes_what_the_host_encodes(board_link, seed, seq):
    values = _telemetry(seed)
    payload = link.KINDS["telemetry"].pack(**values)
    out = (ctypes.c_uint8 * SIZES["max_encoded"])()
    n = board_link.link_encode(link.KINDS["telemetry"].code, seq, payload, len(payload), out)
    assert bytes(out[:n]) == link.encode("telemetry", seq, **values)


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 10_000), st.integers(0, 0xFFFF))
def test_the_board_decodes_what_the_host_sends(board_link, seed, seq):
    theta, y, y_dot, theta_dot = (struct.unpack("<f", struct.pack("<f", x))[0] for x in
                                  (seed * 1e-4, seed * 1e-5, -seed * 1e-3, seed * 2e-4))
    rx, frame = Rx(), Frame()
    board_link.link_rx_init(ctypes.byref(rx))
    got = [board_link.link_rx_push(ctypes.byref(rx), b, ctypes.byref(frame))
           for b in link.encode("sensors", seq, theta=theta, y=y, y_dot=y_dot, theta_dot=theta_dot)]
    assert got[-1] and not any(got[:-1]) and rx.bad == 0
    assert (frame.kind, frame.seq, frame.size) == (link.KINDS["sensors"].code, seq, 16)
    assert struct.unpack("<4f", bytes(frame.payload[:16])) == (theta, y, y_dot, theta_dot)


def test_the_board_drops_a_frame_with_a_bad_crc(board_link):
    encoded = bytearray(link.encode("sensors", 1, theta=0.0, y=0.1, y_dot=0.0, theta_dot=0.0))
    encoded[5] ^= 0x10
    rx, frame = Rx(), Frame()
    board_link.link_rx_init(ctypes.byref(rx))
    assert not any(board_link.link_rx_push(ctypes.byref(rx), b, ctypes.byref(frame)) for b in encoded)
    assert rx.bad == 1
