"""A generated controller and the robot it runs on as python-control objects, for your own
analysis (python-control is a dev dependency: `pip install control`). They are the discrete
loop `balance margins` analyses (sim/study/linear.py), so `control.feedback(plant, controller,
sign=1)` closes what it does:

- `plant(params, folder, hardware=None)`: the robot at T_s about its equilibrium with the
  hardware's lags, delay and IMU filter (default: the file's [hardware]); inputs the
  commands u_c and tau as the controller computes them, outputs what it measures (theta, y,
  y_dot, theta_dot: derive/contract.py INPUT_NAMES);
- `controller(folder)`: the generated controller linearised about rest, unsaturated and
  started; inputs INPUT_NAMES as deviations, outputs (u_c, tau);
- `continuous_plant(folder)`: the full model linearised, continuous, state [theta,
  theta_dot, y - y_eq, y_dot], inputs u_c and tau (the record's A and B).
"""

from __future__ import annotations

from pathlib import Path

from codegen.outputs import record_of
from derive.contract import INPUT_NAMES
from derive.errors import ToolchainMissing
from derive.params import Params, load
from derive.record import COMMANDS, STATE
from sim.loop.hardware import Hardware
from sim.study.linear import controller_matrices, measured_plant

MEASUREMENTS = list(INPUT_NAMES)


def _control():  # noqa: ANN202
    try:
        import control
    except ImportError:
        raise ToolchainMissing("python-control is not installed: pip install control") from None
    return control


def _params(params: Params | str | Path) -> Params:
    return params if isinstance(params, Params) else load(Path(params))


def plant(params: Params | str | Path, folder: str | Path, hardware: Hardware | None = None):  # noqa: ANN201
    p = _params(params)
    hw = hardware if hardware is not None else Hardware.of(p)
    A, B, C = measured_plant(record_of(Path(folder)).linear, hw, p.Ts)
    return _control().ss(A, B, C, 0.0, p.Ts, inputs=list(COMMANDS), outputs=MEASUREMENTS,
                         name=f"{Path(folder).parent.name} plant")


def controller(folder: str | Path):  # noqa: ANN201
    folder = Path(folder)
    rec = record_of(folder)
    A, B, C, D = controller_matrices(folder, rec.y_eq)
    return _control().ss(A, B, C, D, rec.Ts, inputs=MEASUREMENTS,
                         outputs=list(COMMANDS), name=f"{folder.parent.name} controller")


def continuous_plant(folder: str | Path):  # noqa: ANN201
    A, B = record_of(Path(folder)).linear.matrices()
    return _control().ss(A, B, [[float(i == j) for j in range(4)] for i in range(4)], 0.0,
                         inputs=list(COMMANDS), outputs=list(STATE), states=list(STATE),
                         name=f"{Path(folder).parent.name} linearisation")
