"""The gyro-LQG loop (derive/lqg.py): one estimator on the board's tilt, the gyro's rate and
the cart position drives both the cart force and the ankle torque. Designed at `balance
generate` on the sampled derived model with the file's delay, lags and IMU; the cart's
MRAC is not used (the loop commands u_c itself), and the integral of the ankle torque is
regulated, so the cart takes the steady load."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from derive.designs.spec import MRAC_STATE, Loop

GROUP = "gyro_lqg"


@dataclass(frozen=True)
class GyroLqgGroup:
    """The design (derive/lqg.py) and the bound on the ankle torque: the sole's, or the
    position servo's stall torque, the smaller."""

    lqg: Any
    tau_max: float


@dataclass(frozen=True)
class GyroLqg(Loop):
    def lines(self, mech: Any, y_eq: Any) -> list[tuple[str, str, Any]]:  # noqa: ANN401
        import sympy as sp

        from derive import ankle
        from derive.imu import accel_tilt_linear, mount_symbols
        from derive.lagrange import derived_model
        from derive.program import linearisation

        r, _ = mount_symbols()
        rename = {r: sp.Symbol("r_imu")}
        d_theta, d_theta_ddot = (sp.sympify(e).subs(rename) for e in accel_tilt_linear())
        return [(GROUP, "accel_d_theta", d_theta), (GROUP, "accel_d_theta_ddot", d_theta_ddot),
                (GROUP, "tau_max", ankle.torque_limit()),
                *linearisation(derived_model(ankle=True), y_eq, with_tau=True)]

    def own(self, p: Any, numbers: dict[str, float] | None,  # noqa: ANN401
            groups: dict[str, dict[str, float]] | None = None) -> GyroLqgGroup:
        import numpy as np

        from derive.groups import Linearisation
        from derive.lqg import Weights, design

        lin = Linearisation.of(groups["linearisation"])
        B = np.column_stack([lin.B[:, 0], lin.B_tau])
        tau_max = numbers["tau_max"]
        if p.ankle_interface == "position":  # the sole's bound or the servo's
            tau_max = min(tau_max, p.servo_stall_torque)
        return GyroLqgGroup(design(lin.A, B, p, (numbers["accel_d_theta"],
                                                 numbers["accel_d_theta_ddot"]), Weights.of(p)),
                            tau_max)

    def state_of(self, d: Any) -> tuple[str, ...]:  # noqa: ANN401
        c = d.own_loop.lqg
        return (*(f"xi{i}" for i in range(c.n)), *_ring(c.delay), "z_tau", "tilt_prev")

    def initial(self, d: Any) -> dict[str, float]:  # noqa: ANN401
        return dict.fromkeys(self.state_of(d), 0.0)

    def blocks(self, d: Any) -> list[Any]:  # noqa: ANN401
        import sympy as sp

        from derive.controller import Block, S, clamp, num

        c, p, f = d.own_loop.lqg, d.params, d.first
        names = self.state_of(d)
        S.allow((*names, "tilt_acc", "tau_max", *(f"xs{i}" for i in range(c.n)),
                 *(f"m{j}" for j in range(3)), "u_c_raw", "tau_raw", "u_applied_c", "u_applied_t"))
        xi = [S[f"xi{i}"] for i in range(c.n)]
        ring = [S[n] for n in _ring(c.delay)]
        started = S["started"] > num(0.5)
        if c.blend > 0:  # undo the board's filter: the accelerometer's tilt
            a = c.blend
            tilt = sp.Piecewise(((S["theta"] - num(a) * (S["tilt_prev"] + num(p.Ts) * S["theta_dot"]))
                                 / num(1.0 - a), started), (S["theta"], True))
        else:
            tilt = S["theta"]
        m = [S["m0"], S["m1"], S["m2"]]
        used = [sp.Piecewise((xi[i], started), (num(c.xi_start[i, 0]) * S["theta"]
                                                + num(c.xi_start[i, 1]) * S["m1"], True))
                for i in range(c.n)]

        def dot(row: Any, values: list) -> Any:  # noqa: ANN401
            return sp.Add(*(num(float(w)) * v for w, v in zip(row, values, strict=True) if w != 0.0))

        raw = [dot(c.H_xi[k], [S[f"xs{i}"] for i in range(c.n)]) + dot(c.H_m[k], m)
               + dot(c.H_ring[k], ring) + num(float(c.H_z[k, 0])) * S["z_tau"] for k in range(2)]
        tau_max = S["tau_max"]
        applied = ([S["u_c"], S["tau"]] if c.delay == 0 else ring[-2:])
        xs = [S[f"xs{i}"] for i in range(c.n)]
        return [
            Block("LQG (in)", "the measurements: the accelerometer's tilt from the board's filter, "
                  "y - y_eq, the gyro; the bumpless start", (
                      ("tilt_acc", tilt), ("m0", S["tilt_acc"]), ("m1", S["y"] - num(f.y_eq)),
                      ("m2", S["theta_dot"]),
                      *((f"xs{i}", used[i]) for i in range(c.n)))),
            Block("LQG (u)", "u = -K [x_hat, ring, z], saturated to +-F_max and +-tau_max", (
                ("u_c_raw", raw[0]), ("u_c", clamp(S["u_c_raw"], -S["F_max"], S["F_max"])),
                ("u_c_saturated", sp.Abs(S["u_c_raw"]) > S["F_max"]),
                ("tau_raw", raw[1]), ("tau", clamp(S["tau_raw"], -tau_max, tau_max)),
                ("tau_saturated", sp.Abs(S["tau_raw"]) > tau_max),
                ("y_ref", num(f.y_eq)), ("y_ref_saturated", sp.false), ("v", sp.Integer(0)))),
            Block("LQG (x)", f"the estimator in its {c.basis} basis, the delay ring and the "
                  "torque's integral", (
                      *((f"xi{i}_next", dot(c.Lambda[i], xs) + dot(c.B_m[i], m)
                         + dot(c.B_u[i], applied)) for i in range(c.n)),
                      *_ring_next(c.delay),
                      ("z_tau_next", S["z_tau"] + num(p.Ts) * S["tau"]),
                      ("tilt_prev_next", S["theta"]),
                      ("started_next", sp.Integer(1)),
                      *((f"{k}_next", S[k]) for k in MRAC_STATE))),
        ]

    def tunables(self, d: Any) -> list[Any]:  # noqa: ANN401
        from derive.controller import LIMIT_RANGE, tunable

        return [tunable("tau_max", "N m", self.tau_max(d), LIMIT_RANGE,
                        "bound on the ankle torque tau, inside the sole")]

    def gains(self, d: Any) -> tuple[str, dict[str, Any]]:  # noqa: ANN401
        from derive.lqg import Weights

        c = d.own_loop.lqg
        return ("gyro LQG: discrete LQR (scipy solve_discrete_are) and a current-estimator "
                "Kalman gain on the sampled derived model with the file's delay, lags and IMU "
                "(derive/lqg.py)"), {
            "lambda": 0.0, "K": c.K.tolist(), "L": c.L.tolist(), "weights": Weights.of(d.params).__dict__,
            "basis": c.basis, "basis_condition": c.condition, "order": c.n, "delay": c.delay,
            "filter_blend": c.blend,
            "closed_loop_poles_per_s": sorted(([float(z.real), float(z.imag)] for z in c.closed_loop),
                                              key=lambda z: -z[0]),
            "estimator_poles_per_s": sorted(([float(z.real), float(z.imag)] for z in c.estimator),
                                            key=lambda z: -z[0])}

    def tau_max(self, d: Any) -> float:  # noqa: ANN401
        return d.own_loop.tau_max

    def held_loop(self, d: Any) -> tuple[Any, float]:  # noqa: ANN401
        return None, 0.0

    def sensitivity(self, d: Any) -> dict[str, Any]:  # noqa: ANN401
        return {"loop": "gyro LQG (u_c and tau from theta, theta_dot and y)", "peak": None,
                "rhp_zero": None, "rhp_pole": None, "lower_bound": 1.0}


def _ring(delay: int) -> tuple[str, ...]:
    return tuple(f"ring{k}_{c}" for k in range(1, delay + 1) for c in ("u_c", "tau"))


def _ring_next(delay: int) -> tuple[tuple[str, Any], ...]:
    from derive.controller import S

    names = _ring(delay)
    sources = ["u_c", "tau", *names[:-2]]
    return tuple((f"{n}_next", S[src]) for n, src in zip(names, sources, strict=True))


LOOP = GyroLqg("gyro-lqg", "gyro LQG (u_c and tau from the board's tilt, the gyro and y)", (),
               cascade=False, group=GROUP, poles_key="lqg.q_theta", held_output="tau",
               drives_cart=True)
