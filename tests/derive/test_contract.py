"""derive/contract.py: the run-time contract needs none of the symbolic toolchain."""

from __future__ import annotations

import subprocess
import sys

import pytest

from derive.contract import FAULT, FAULTS, INPUT_NAMES, STATUS_BIT, input_limits, safe_outputs

from ..conftest import REPO


def test_the_simulator_and_the_firmware_code_import_no_sympy():
    code = ("import sys; import derive.contract, derive.params, derive.errors, derive.designs, "
            "sim.loop.simulate, sim.board.hil, sim.study.linear, codegen.firmware, codegen.programs; "
            "print(sorted(m for m in ('sympy', 'casadi', 'jinja2') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 0 and done.stdout.strip() == "[]", done.stderr


def test_every_fault_has_a_status_bit_and_an_action():
    assert [f.status for f in FAULTS] == ["INPUT_NONFINITE", "INPUT_RANGE", "STATE_RESET"]
    assert all(f.status in STATUS_BIT and f.state in ("restart", "initial") for f in FAULTS)
    assert FAULT["STATE_RESET"].state == "initial"


def test_limits_cover_every_input_and_the_safe_outputs_hold_the_cart():
    limits = input_limits(-0.05, 0.15)
    assert tuple(limits) == INPUT_NAMES and limits["y"] == pytest.approx((-0.07, 0.17))
    assert safe_outputs(0.1) == {"u_c": 0.0, "y_ref": 0.1, "v": 0.0, "tau": 0.0}
