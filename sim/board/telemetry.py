"""The board's telemetry as a log: one CSV row per telemetry frame (derive/contract.py
LINK_FRAMES "telemetry"). The first columns are the run log's (LOG_COLUMNS: t, theta, y as
measured, u_c, tau as commanded), so `balance identify` and `balance plot-log` read a board's
log as they read a simulated one; the others carry the frame's remaining fields, named as
`balance simulate --series` names them where it has them."""

from __future__ import annotations

import csv
import time
from collections.abc import Iterable
from pathlib import Path

from codegen.paths import whole
from derive.contract import BOARD_STATUS, LINK_FRAMES, LINK_REQUEST, LOG_COLUMNS
from derive.errors import ToolchainMissing, UserError
from sim.board.link import REQUEST_REPEAT_S, SCHEMA, Frame, Receiver, encode

LOG_NAMES = tuple(name for name, *_ in LOG_COLUMNS)
_FIELDS = next(fields for name, _, _, _, fields in LINK_FRAMES if name == "telemetry")
COLUMNS = (*LOG_NAMES, *(f for f, _ in _FIELDS if f not in LOG_NAMES))


def board_status_names(bits: int) -> list[str]:
    return [name for name, value, _ in BOARD_STATUS if bits & value]


def rows(frames: Iterable[dict[str, object]], times: Iterable[float]) -> list[dict[str, object]]:
    return [{"t": t, **{k: v for k, v in f.items()}} for f, t in zip(frames, times, strict=True)]


def write(path: Path, records: list[dict[str, object]]) -> Path:
    """The records as CSV (COLUMNS), written whole or not at all."""
    def fill(part: Path) -> None:
        with part.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(COLUMNS)
            for r in records:
                writer.writerow([repr(float(r[c])) if isinstance(r[c], float) else str(r[c])
                                 for c in COLUMNS])

    try:
        whole(path, fill)
    except OSError as exc:
        raise UserError(f"{path}: cannot write ({exc.strerror})") from None
    return path


def hello_json(frame: Frame) -> dict[str, object]:
    v = frame.values
    return {"schema": f"0x{v['schema']:08x}", "schema_matches": v["schema"] == SCHEMA,
            "build_id": bytes(v["build_id"]).hex(), "core_clock_hz": v["core_clock_hz"],
            "control_hz": v["control_hz"], "board_status": board_status_names(int(v["board_status"]))}


def open_port(port: str, baud: int):  # noqa: ANN201 (a pyserial Serial)
    """A serial device, a pty, or any pyserial URL (socket://HOST:PORT for QEMU's chardev)."""
    try:
        import serial
    except ImportError:
        raise ToolchainMissing("balance telemetry needs pyserial: pip install pyserial "
                               "(the [board] extra)") from None
    try:
        return serial.serial_for_url(port, baudrate=baud, timeout=0.05)
    except (serial.SerialException, ValueError) as exc:
        raise UserError(f"--port {port}: cannot open ({exc})") from None


def board_build_id(port: str, baud: int = 921_600, timeout: float = 3.0) -> bytes | None:
    """The build ID of the board on `port` (its hello, asked for), None if it sends none."""
    link = open_port(port, baud)
    receiver = Receiver(mid_stream=True)
    try:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            link.write(encode("request", 0, what=LINK_REQUEST["hello"]))
            stop = time.monotonic() + REQUEST_REPEAT_S
            while time.monotonic() < stop:
                for frame in receiver.feed(link.read(4096)):
                    if frame.kind == "hello":
                        return bytes(frame.values["build_id"])
    finally:
        link.close()
    return None


def listen(port: str, duration: float, baud: int, Ts: float) -> dict[str, object]:
    """Ask the board for its hello (again every REQUEST_REPEAT_S until it answers: a request
    sent as the port opens can be lost), and read telemetry for `duration` s; t is the
    board's tick count from the first frame read, times the hello's 1/control_hz (Ts
    without one)."""
    link = open_port(port, baud)
    receiver, hello, frames = Receiver(mid_stream=True), None, []
    try:
        end, ask = time.monotonic() + duration, 0.0
        while time.monotonic() < end:
            if hello is None and time.monotonic() >= ask:
                link.write(encode("request", 0, what=LINK_REQUEST["hello"]))
                ask = time.monotonic() + REQUEST_REPEAT_S
            for frame in receiver.feed(link.read(4096)):
                if frame.kind == "hello":
                    hello = frame
                elif frame.kind == "telemetry":
                    frames.append(frame.values)
    finally:
        link.close()
    if hello is not None:
        Ts = 1.0 / float(hello.values["control_hz"])
    tick0 = int(frames[0]["tick"]) if frames else 0
    times = [(int(f["tick"]) - tick0) * Ts for f in frames]
    return {"hello": hello_json(hello) if hello else None, "frames": len(frames),
            "frames_bad": receiver.bad,
            "bytes_skipped": receiver.skipped, "records": rows(frames, times)}


