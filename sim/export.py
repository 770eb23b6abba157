"""A design as python-control objects, for your own analysis (python-control is a dev
dependency: `pip install control`):

- `plant(d)`: the full model linearised about its equilibrium (derive/lagrange.py), continuous,
  state [theta, theta_dot, y - y_eq, y_dot], inputs u_c and, with an ankle loop, tau;
- `controller(d)`: the loop that holds theta as generated, discrete at T_s, unsaturated:
  theta -> v (Eq. 16, cart-tilt designs) or theta -> tau (the ankle loop), state eta.
"""

from __future__ import annotations

import numpy as np

from derive.design import Design
from derive.errors import ToolchainMissing
from derive.sensitivity import compensator

STATE = ["theta", "theta_dot", "y", "y_dot"]


def _control():  # noqa: ANN202
    try:
        import control
    except ImportError:
        raise ToolchainMissing("python-control is not installed: pip install control") from None
    return control


def plant(d: Design):  # noqa: ANN201
    lin = d.linearisation
    inputs = ["u_c"] if lin.B_tau is None else ["u_c", "tau"]
    B = lin.B if lin.B_tau is None else np.column_stack([lin.B[:, 0], lin.B_tau])
    return _control().ss(lin.A, B, np.eye(4), np.zeros((4, len(inputs))),
                         inputs=inputs, outputs=STATE, states=STATE, name=f"{d.name} plant")


def controller_matrices(d: Design) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of the held loop's compensator, theta -> command, state eta
    (derive/sensitivity.py compensator)."""
    A, B, C, D = compensator(d.held_loop, d.held_lambda)
    return np.array([[A]]), np.array([[B]]), np.array([[C]]), np.array([[D]])


def controller(d: Design):  # noqa: ANN201
    output = d.spec.loop.held_output
    A, B, C, D = controller_matrices(d)
    return _control().ss(A, B, C, D, d.params.Ts, inputs=["theta"], outputs=[output],
                         states=["eta"], name=f"{d.name} {output} from theta")
