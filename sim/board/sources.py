"""The independent log sources of sim/ident/sources.py, and the one only the board wing can
make: the flight image under QEMU over its UART (`balance hil --io uart --plan --log`), its
telemetry log as the board streams it. The controller and the excitation are the board's
float32 C and its board file's filter; the robot is the simulator's, at the source's truth.
bench/identify_sources.py and the sources record's probe read SOURCES from here."""

from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from sim.ident.experiment import Plan
from sim.ident.identify import read
from sim.ident.sources import ALL, Source, on_robot
from sim.ident.sources import SOURCES as MODEL_SOURCES
from sim.loop.simulate import Setup


def _flight_image(setup: Setup, plan: Plan, truth: dict[str, float], seed: int
                  ) -> tuple[dict[str, np.ndarray], bool]:
    from sim.board.hil import hil

    robot = replace(on_robot(setup, truth, seed), duration=plan.duration)
    with tempfile.TemporaryDirectory(prefix="balance-source-") as tmp:
        path = Path(tmp) / "telemetry.csv"
        out = hil(robot, Path(tmp) / "build", io="uart", log=path, plan=plan)
        log, _ = read(path)
    return log, bool(out["fell"] or out["experiment"]["stopped_at_sample"] is not None)


FLIGHT_IMAGE = Source("flight-image", "the flight image under QEMU over its UART (HIL), its "
                      "telemetry log as `balance telemetry` writes it: the board's float32 "
                      "controller, excitation and filter on the simulator's robot",
                      _flight_image, ALL)

SOURCES = MODEL_SOURCES | {FLIGHT_IMAGE.name: FLIGHT_IMAGE}
