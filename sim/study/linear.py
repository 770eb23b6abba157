"""The coupled loop linearised about the balance point, at a [hardware] table's linear parts,
and its margins: what a control engineer checks before the robot.

The loop, sample by sample at T_s, as sim/loop/simulate.py runs it:
- the plant: the full model linearised about y_eq (the record's A and B, both columns), with the
  actuators' first-order lags and the IMU filter as states, held over the sample (exact
  zero-order hold); a position servo at the ankle (sim/loop/hardware.py Servo) aims its torque at
  k (q_cmd - q) - d q_dot, with the driver's q_cmd = q + tau/k taken at the command's sample;
- the commands reach the plant delay_steps whole samples later;
- the sensors: the IMU-filtered tilt, the encoder's y and, where the encoder has a
  resolution, y_dot differenced from it;
- the controller: the generated Python module's kernel, linearised about the balance point
  (central differences: exact for its linear pieces), the MRAC's gains and reference model
  included as states.
What is left out is not linear: the Coulomb friction (near rest it acts as a stiff damper of
cart_coulomb / CART_STICTION_SPEED, which is why the simulated delay margin depends on it),
the torque slew limit, the saturations, the noise, the bias and the quantisation.

Margins: each loop broken at one point with the others closed; L = -(the return transfer),
S = 1/(1 + L), T = L/(1 + L). Gain and phase margins at every crossover, the delay margin in
samples (the smallest phase margin / (crossover * T_s)), the peak |S| and |T|, the disk
margin (skew 0: alpha = 1/max|S - 1/2|) and, at the plant inputs together, the MIMO disk
margin for independent perturbations of each input: alpha = 1/max mu(S - I/2), mu the
structured singular value for diagonal complex uncertainty (mu_peak: the D-scaled bound,
exact for two blocks), not the unstructured sigma_max. The gain margin at the Nyquist
frequency, where the response is real, is found there (the grid stops short of it).

Stability counts the modes the robot's state or the commands see. The linearised MRAC has
modes at exactly z = 1 that nothing sees (at the balance point y_dot = 0, so k_x2 does not
move; k_x1 and k_r move together, so their difference does not either): they are reported as
hidden_modes, not as instability.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codegen.outputs import record_of
from codegen.programs import IMU_MODULE, committed
from derive import discrete
from derive.contract import GAINS, INPUT_NAMES, VALUE_OUTPUTS
from derive.params import Params
from derive.record import COMMANDS, LinearModel
from sim.loop.controllers import load_python_module
from sim.loop.hardware import Hardware

GRID = 4000           # frequency points on (0, pi/T_s), log-spaced, before refinement
FD_STEP = 1e-6        # central-difference step of the controller linearisation
MAX_DELAY = 20        # samples: the delay search's bound, as sim/study/margins.py SEARCH
HIDDEN = 1e-9         # a mode the robot's state and the commands do not see (relative size)
BREAKS = {"u_c": "the cart force command, at the plant input",
          "tau": "the ankle torque command, at the plant input",
          "theta": "the measured tilt, at the controller input"}


@dataclass(frozen=True)
class System:
    """x+ = A x + B w, z = C x + D w, discrete at Ts."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Ts: float
    physical: np.ndarray | None = None  # rows giving the robot's state and the commands

    def response(self, omega: np.ndarray) -> np.ndarray:
        """(len(omega), outputs, inputs) frequency response at z = exp(j omega Ts)."""
        z = np.exp(1j * omega * self.Ts)
        n = self.A.shape[0]
        resolvent = z[:, None, None] * np.eye(n) - self.A
        return self.C @ np.linalg.solve(resolvent, np.broadcast_to(self.B, (len(z), *self.B.shape))) + self.D


def controller_matrices(generated: Path, y_eq: float, held: tuple[str, ...] = (),
                        tuned: dict[str, float] | None = None) -> tuple[np.ndarray, ...]:
    """(Ac, Bc, Cc, Dc) of the generated controller about the balance point: state its state
    without `started` (held at 1) and without `held` (kept at the balance point's values),
    inputs INPUT_NAMES (theta, y, y_dot, theta_dot) as deviations, outputs (u_c, tau); `tuned`
    sets live parameters
    (the module's PARAMS) away from their defaults."""
    module = load_python_module(generated)
    names = [n for n in module.STATE if n not in ("started", *held)]
    point = {**module.INITIAL, "started": 1.0}
    x0 = np.array([point[n] for n in names])
    m0 = np.array([y_eq if name == "y" else 0.0 for name in INPUT_NAMES])
    picks = [VALUE_OUTPUTS.index(c) for c in COMMANDS]

    def kernel(x: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        state = point | dict(zip(names, x, strict=True))
        outs, new = module.kernel(*(state[n] for n in module.STATE), *m, **(tuned or {}))
        nxt = dict(zip(module.STATE, new, strict=True))
        return np.array([nxt[n] for n in names], dtype=float), np.array([outs[i] for i in picks], dtype=float)

    def jacobian(wrt: str) -> tuple[np.ndarray, np.ndarray]:
        size = len(x0) if wrt == "x" else len(m0)
        dx, dy = np.zeros((len(x0), size)), np.zeros((len(COMMANDS), size))
        for i in range(size):
            step = np.zeros(size)
            step[i] = FD_STEP * max(1.0, abs((x0 if wrt == "x" else m0)[i]))
            plus = kernel(x0 + step, m0) if wrt == "x" else kernel(x0, m0 + step)
            minus = kernel(x0 - step, m0) if wrt == "x" else kernel(x0, m0 - step)
            dx[:, i] = (plus[0] - minus[0]) / (2 * step[i])
            dy[:, i] = (plus[1] - minus[1]) / (2 * step[i])
        return dx, dy

    (Ac, Cc), (Bc, Dc) = jacobian("x"), jacobian("m")
    return Ac, Bc, Cc, Dc


def _accel(hw: Hardware) -> tuple[float, float]:
    """The accelerometer tilt's d/d theta and d/d theta_ddot (generated/program/imu_readings.py)."""
    if hw.imu is None:
        return 1.0, 0.0
    return committed(IMU_MODULE).accel_tilt_linear(hw.imu.mount_height, hw.imu.g)


def _columns(plant: LinearModel) -> tuple[np.ndarray, np.ndarray]:
    return np.array(plant.A), np.column_stack([plant.column("u_c"), plant.column("tau")])


def sampled_plant(plant: LinearModel, hw: Hardware, Ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """derive/discrete.py sampled_plant of a record's linear model: (Phi, Gamma, C_meas)."""
    return discrete.sampled_plant(*_columns(plant), hw, Ts, _accel(hw))


def measured_plant(plant: LinearModel, hw: Hardware, Ts: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """derive/discrete.py measured_plant of a record's linear model: (A, B, C), inputs the
    commands (u_c, tau), outputs the measurements (INPUT_NAMES)."""
    return discrete.measured_plant(*_columns(plant), hw, Ts, _accel(hw))


delayed = discrete.delayed


def open_loops(plant: LinearModel, hw: Hardware, controller: tuple[np.ndarray, ...], Ts: float
               ) -> dict[str, System]:
    """The loop broken at the commands (inputs and outputs u_c, tau) and at the measured
    tilt (input: what the controller sees, output: what the sensor gives)."""
    A_p, W_p, meas_p = measured_plant(plant, hw, Ts)
    Ac, Bc, Cc, Dc = controller
    n_m, n_c = A_p.shape[0], Ac.shape[0]
    n = n_m + n_c
    K = slice(n_m, n)
    meas_x = np.zeros((len(INPUT_NAMES), n))
    meas_x[:, :n_m] = meas_p
    A = np.zeros((n, n))
    W = np.zeros((n, 2))             # where the commands w enter
    A[:n_m, :n_m], W[:n_m] = A_p, W_p
    A[K, :] += Bc @ meas_x
    A[K, K] += Ac
    cmd_x = Cc @ np.eye(n)[K] + Dc @ meas_x  # commands = cmd_x @ x
    physical = np.vstack([np.eye(n)[:4], cmd_x])
    loops = {"commands": System(A, W, cmd_x, np.zeros((2, 2)), Ts, physical)}
    # the tilt loop: the commands fed back, the controller's theta input broken off
    E_K = np.zeros((n, n_c))
    E_K[K, :] = np.eye(n_c)
    theta_row = meas_x[:1]
    A_t = A - E_K @ Bc[:, :1] @ theta_row + W @ (cmd_x - Dc[:, :1] @ theta_row)
    B_t = E_K @ Bc[:, :1] + W @ Dc[:, :1]
    loops["theta"] = System(A_t, B_t, theta_row, np.zeros((1, 1)), Ts)
    return loops


def _siso(L: System, omega: np.ndarray) -> dict[str, object]:
    """Margins of a single loop L(z) (negative feedback)."""
    def value(w: np.ndarray) -> np.ndarray:
        return L.response(np.atleast_1d(w))[:, 0, 0]

    def refine(f, a: float, b: float) -> float:  # noqa: ANN001
        fa = f(a)
        for _ in range(60):
            m = 0.5 * (a + b)
            fm = f(m)
            if np.sign(fm) == np.sign(fa):
                a, fa = m, fm
            else:
                b = m
        return 0.5 * (a + b)

    Lw = value(omega)
    gain = np.log(np.abs(Lw))
    crossings = [refine(lambda w: float(np.log(np.abs(value(w)[0]))), omega[i], omega[i + 1])
                 for i in np.nonzero(np.diff(np.sign(gain)))[0]]
    phase_margins = []
    for w in crossings:
        pm = float(np.degrees(np.angle(-value(w)[0])))  # angle from -1: 180 + arg L
        phase_margins.append((w, pm))
    imag = Lw.imag
    phase_crossings = [refine(lambda w: float(value(w)[0].imag), omega[i], omega[i + 1])
                       for i in np.nonzero(np.diff(np.sign(imag)))[0] if Lw[i].real < 0]
    gm = [1.0 / abs(value(w)[0]) for w in phase_crossings if value(w)[0].real < 0]
    nyquist = value(np.array([np.pi / L.Ts]))[0]  # z = -1: real, a phase crossing the grid misses
    if nyquist.real < 0 and abs(nyquist.imag) <= 1e-9 * abs(nyquist):
        gm.append(1.0 / abs(nyquist))
    up = [g for g in gm if g > 1.0]
    down = [g for g in gm if g < 1.0]
    delays = [np.radians(pm % 360.0) / (w * L.Ts) for w, pm in phase_margins]
    S = 1.0 / (1.0 + Lw)
    return {
        "gain_margin_db": [20 * np.log10(max(down)) if down else None,
                           20 * np.log10(min(up)) if up else None],
        "phase_margin_deg": min((pm for _, pm in phase_margins), key=abs) if phase_margins else None,
        "crossover_rad_s": [float(w) for w, _ in phase_margins],
        "delay_margin_samples": float(min(delays)) if delays else None,
        "peak_S": float(np.abs(S).max()), "peak_T": float(np.abs(1.0 - S).max()),
        **_disk(np.abs(S - 0.5).max()),
    }


def _disk(peak: float) -> dict[str, float]:
    """Disk margin of skew 0 from max |S - I/2| (sigma_max for several loops)."""
    alpha = 1.0 / peak
    gain = np.inf if alpha >= 2 else 20 * np.log10((2 + alpha) / (2 - alpha))
    return {"disk_alpha": float(alpha), "disk_gain_db": float(gain),
            "disk_phase_deg": float(np.degrees(2 * np.arctan(alpha / 2)))}


def frequencies(Ts: float) -> np.ndarray:
    return np.logspace(-3, np.log10(np.pi / Ts * (1 - 1e-9)), GRID)


def stable_with(params: Params, generated: Path, tuned: dict[str, float],
                hw: Hardware | None = None) -> dict[str, object]:
    """Whether the loop linearised at `hw` (default: the file's [hardware]) stays stable with
    the live parameters `tuned`: its slowest mode, and the design's for comparison."""
    hw = hw if hw is not None else Hardware.of(params)
    rec = record_of(generated)
    modes = [loop_modes(open_loops(rec.linear, hw, controller_matrices(generated, rec.y_eq,
                                                                tuned=t), params.Ts)["commands"])
             for t in ({}, tuned)]
    return {"stable": modes[1]["stable"], "slowest_mode_per_s": modes[1]["slowest"],
            "design_slowest_mode_per_s": modes[0]["slowest"]}


def with_cart_damping(plant: LinearModel, c: float) -> LinearModel:
    """The linear model with a viscous c N s/m on the cart, as the cart's Coulomb friction
    linearised near rest acts (a force -c y_dot where u_c enters)."""
    A, B = np.array(plant.A), np.array(plant.B)
    A = A + np.outer(plant.column("u_c"), [0.0, 0.0, 0.0, -c])
    return LinearModel.of(plant.y_eq, plant.alpha, A, B)


def analyse(params: Params, generated: Path, hw: Hardware | None = None,
            robot: Path | None = None, plant: LinearModel | None = None) -> dict[str, object]:
    """The linear loop at `hw` (default: the file's [hardware]): closed-loop eigenvalues,
    each break point's margins and the MIMO disk margin at the plant inputs. The plant is the
    one `generated` was designed for, that of the generated folder `robot` (another robot's
    record: the controller of `generated` on that robot), or `plant` itself."""
    hw = hw if hw is not None else Hardware.of(params)
    rec = record_of(generated)
    if plant is None:
        plant = record_of(robot).linear if robot is not None else rec.linear
    Ts = params.Ts
    controller = controller_matrices(generated, rec.y_eq)
    loops = open_loops(plant, hw, controller, Ts)
    commands = loops["commands"]
    modes = loop_modes(commands)
    held = loop_modes(open_loops(plant, hw, controller_matrices(generated, rec.y_eq, GAINS),
                             Ts)["commands"])
    used = [c for c in COMMANDS if rec.bounds[c] > 0]  # a command with no authority is not a loop
    omega = frequencies(Ts)
    out: dict[str, object] = {
        "hardware": {k: v for k, v in hw.to_json().items()
                     if k in ("delay_steps", "cart_lag", "ankle_lag", "theta_lag", "encoder_resolution")}
        | {"imu": "mpu6000 through the board's filter" if hw.imu else "white_tilt"},
        "left_out": "Coulomb friction, torque slew limit, saturations, noise, bias, quantisation"
                    + (" (the position servo's counts, stall torque and speed derating too)"
                       if hw.servo else ""),
        "stable": modes["stable"], "slowest_mode_per_s": modes["slowest"],
        "slowest_mode_gains_held_per_s": held["slowest"],
        "eigenvalues_per_s": modes["eigenvalues"], "hidden_modes": modes["hidden"],
        "delay_steps_stable_up_to": _delay_limit(plant, hw, controller, Ts),
        "loops": {},
    }
    for i, name in enumerate(COMMANDS):
        if name not in used:
            continue
        single = _single(commands, i)
        out["loops"][name] = {"where": BREAKS[name], **_siso(single, omega)}
    out["loops"]["theta"] = {"where": BREAKS["theta"], **_siso(_negated(loops["theta"]), omega)}
    G = commands.response(omega)[:, :len(used), :len(used)]
    S = np.linalg.inv(np.eye(len(used)) - G)   # L = -G
    out["mimo_disk_margin"] = {"where": "the plant inputs " + ", ".join(used) + ", together, "
                               "each perturbed independently", **_disk(mu_peak(S - 0.5 * np.eye(len(used))))}
    return out


def _delay_limit(plant: LinearModel, hw: Hardware, controller: tuple[np.ndarray, ...], Ts: float
                 ) -> int | None:
    """The most whole samples of delay_steps (both commands, as the simulator delays them)
    at which the linear loop is still stable; None if it is unstable without delay."""
    for d in range(MAX_DELAY + 1):
        loops = open_loops(plant, hw.with_values(delay_steps=d), controller, Ts)
        if not loop_modes(loops["commands"])["stable"]:
            return d - 1 if d > 0 else None
    return MAX_DELAY


def loop_modes(commands: System) -> dict[str, object]:
    """The closed loop's modes that the robot's state or the commands see, as s = ln(z)/T_s."""
    z, vectors = np.linalg.eig(commands.A + commands.B @ commands.C)
    seen = np.linalg.norm(commands.physical @ vectors, axis=0) > HIDDEN * np.linalg.norm(vectors, axis=0)
    live = seen & (np.abs(z) > 1e-12)    # the delay line's zeros are no modes
    s = np.log(z[live].astype(complex)) / commands.Ts
    return {"stable": bool(np.abs(z[seen]).max() < 1.0), "slowest": float(s.real.max()),
            "eigenvalues": sorted(([float(e.real), float(e.imag)] for e in s), key=lambda e: -e[0])[:8],
            "hidden": int((~seen).sum())}


def mu_peak(M: np.ndarray) -> float:
    """max over frequency of mu(M) for diagonal complex scalar uncertainty: the D-scaled
    bound inf_D sigma_max(D M D^-1), which is exact for up to three blocks. M: (freq, n, n),
    n = 1 or 2."""
    if M.shape[1] == 1:
        return float(np.abs(M[:, 0, 0]).max())
    logs = np.linspace(-8.0, 8.0, 161)

    def scaled(log_d: np.ndarray) -> np.ndarray:  # sigma_max of diag(d, 1) M diag(1/d, 1)
        d = np.exp(log_d)[:, None]
        m = M[None, :, :, :].copy() * np.ones((len(log_d), 1, 1, 1))
        m[:, :, 0, 1] *= d
        m[:, :, 1, 0] /= d
        return sigma_max_2x2(m)

    values = scaled(logs)                       # (len(logs), freq)
    best = np.argmin(values, axis=0)
    lo, hi = logs[np.maximum(best - 1, 0)], logs[np.minimum(best + 1, len(logs) - 1)]
    for _ in range(40):                         # golden section per frequency
        a, b = lo + 0.382 * (hi - lo), lo + 0.618 * (hi - lo)
        fa, fb = _scaled_each(M, a), _scaled_each(M, b)
        hi = np.where(fa < fb, b, hi)
        lo = np.where(fa < fb, lo, a)
    return float(_scaled_each(M, 0.5 * (lo + hi)).max())


def _scaled_each(M: np.ndarray, log_d: np.ndarray) -> np.ndarray:
    d = np.exp(log_d)
    m = M.copy()
    m[:, 0, 1] *= d
    m[:, 1, 0] /= d
    return sigma_max_2x2(m)


def sigma_max_2x2(m: np.ndarray) -> np.ndarray:
    """The largest singular value of each 2 x 2 matrix in m (..., 2, 2), in closed form: the
    larger root of s^4 - |m|_F^2 s^2 + |det m|^2 = 0, in place of a batched SVD."""
    frobenius = (np.abs(m) ** 2).sum(axis=(-2, -1))
    det = np.abs(m[..., 0, 0] * m[..., 1, 1] - m[..., 0, 1] * m[..., 1, 0])
    return np.sqrt(0.5 * (frobenius + np.sqrt(np.maximum(frobenius ** 2 - 4.0 * det ** 2, 0.0))))


def _negated(system: System) -> System:
    return System(system.A, system.B, -system.C, -system.D, system.Ts)


def _single(commands: System, i: int) -> System:
    """Command i broken, the other command's loop closed: L = -(return from i to i)."""
    other = 1 - i
    A = commands.A + commands.B[:, [other]] @ commands.C[[other], :]
    return System(A, commands.B[:, [i]], -commands.C[[i], :], np.zeros((1, 1)), commands.Ts)


def noise_rms(params: Params, generated: Path, hw: Hardware | None = None) -> dict[str, float]:
    """Steady rms of u_c and tau driven by the IMU's white noise alone (sensor_noise: the
    white-noise tilt's, or the MPU-6000's accelerometer and gyro), from the closed loop's
    discrete Lyapunov equation."""
    hw = hw if hw is not None else Hardware.of(params)
    rec = record_of(generated)
    return controller_noise_rms(rec.linear, hw, controller_matrices(generated, rec.y_eq), params.Ts)


def loop_figures(plant: LinearModel, hw: Hardware, controller: tuple[np.ndarray, ...], Ts: float,
                 delay_limit: bool = True) -> dict[str, object]:
    """Any linear controller (Ac, Bc, Cc, Dc; inputs INPUT_NAMES; outputs u_c, tau) on the
    plant of a record at `hw`: stability, MIMO disk margin at both inputs, the delay limit
    (the linear loop has no Coulomb friction; None when not asked for, the slow part) and the
    IMU-noise rms of both commands."""
    commands = open_loops(plant, hw, controller, Ts)["commands"]
    modes = loop_modes(commands)
    if not modes["stable"]:
        return {"stable": False}
    G = commands.response(frequencies(Ts))[:, :2, :2]
    S = np.linalg.inv(np.eye(2) - G)
    return {"stable": True, "slowest_mode_per_s": modes["slowest"],
            "mimo_disk_margin": _disk(mu_peak(S - 0.5 * np.eye(2))),
            "delay_steps_stable_up_to": _delay_limit(plant, hw, controller, Ts) if delay_limit else None,
            "noise_rms": controller_noise_rms(plant, hw, controller, Ts)}


def sensor_noise(hw: Hardware, n_plant: int, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """(N_x, N_m): how the sensors' white noise enters the measured plant's state and the
    measurements (INPUT_NAMES rows), one column per source of unit variance: the tilt, the
    gyro and the encoder. White-noise tilt: theta_noise on theta, gyro_noise on theta_dot.
    MPU-6000: the accelerometer's tilt noise (accel_sigma/g) and the gyro's through the
    board's filter, whose state is the measured plant's last (measured_plant), and the gyro's
    on theta_dot. The encoder: its quantisation (a count/sqrt(12)) on y, on y_prev and so on
    the differenced y_dot."""
    N_x, N_m = np.zeros((n_plant, 3)), np.zeros((len(INPUT_NAMES), 3))
    theta, y, y_dot, rate = (INPUT_NAMES.index(k) for k in ("theta", "y", "y_dot", "theta_dot"))
    counts = float(hw.encoder_resolution) / np.sqrt(12.0)
    if counts > 0:
        N_m[y, 2], N_m[y_dot, 2] = counts, counts / Ts
        N_x[n_plant - 1 - (hw.imu is not None), 2] = counts  # y_prev holds the noisy reading
    if hw.imu is None:
        N_m[theta, 0], N_m[rate, 1] = float(hw.theta_noise), float(hw.gyro_noise)
        return N_x, N_m
    a = discrete.filter_blend(hw.imu, Ts)
    accel, gyro = hw.imu.accel_sigma / hw.imu.g, hw.imu.gyro_sigma
    N_m[theta, :2] = (1.0 - a) * accel, a * Ts * gyro
    N_m[rate, 1] = gyro
    N_x[-1, :2] = N_m[theta, :2]
    return N_x, N_m


FRICTION_NS_M = 100.0  # N s/m: the cart's 0.5 N Coulomb friction smoothed over 5 mm/s, near rest


def friction_regimes(plant: LinearModel) -> dict[str, LinearModel]:
    """The plant without friction and with the cart's Coulomb friction linearised near rest."""
    return {"no friction": plant, "friction": with_cart_damping(plant, FRICTION_NS_M)}


def both_regimes(plant: LinearModel, hw: Hardware, controller: tuple[np.ndarray, ...], Ts: float,
                 delay_limit: bool = True) -> dict[str, object]:
    """The criterion a design is judged by: loop_figures without friction and with the cart's
    Coulomb friction linearised near rest (a FRICTION_NS_M damper), and the worse of each
    figure; unstable if the loop is unstable in either (a loop that holds only without
    friction falls on the robot, whose friction is not a damper far from rest, and one that
    holds only with it falls when the cart moves)."""
    runs = {name: loop_figures(regime, hw, controller, Ts, delay_limit)
            for name, regime in friction_regimes(plant).items()}
    if not all(r["stable"] for r in runs.values()):
        return {"stable": False, "regimes": runs}
    worst = {"stable": True, "regimes": runs,
             "slowest_mode_per_s": max(r["slowest_mode_per_s"] for r in runs.values()),
             "mimo_disk_margin": min((r["mimo_disk_margin"] for r in runs.values()),
                                     key=lambda m: m["disk_alpha"]),
             "noise_rms": {k: max(r["noise_rms"][k] for r in runs.values()) for k in ("u_c", "tau")}}
    limits = [r["delay_steps_stable_up_to"] for r in runs.values()]
    worst["delay_steps_stable_up_to"] = (None if None in limits else min(limits)) if delay_limit else None
    return worst


def _noise_loop(plant: LinearModel, hw: Hardware, controller: tuple[np.ndarray, ...], Ts: float
                ) -> tuple[np.ndarray, ...] | None:
    """The closed loop from the sensors' unit white noises (sensor_noise's columns) to the
    commands (u_c, tau): (A, B, C, D), or None when the loop is unstable."""
    c = open_loops(plant, hw, controller, Ts)["commands"]
    Ac, Bc, Cc, Dc = controller
    n, n_c = c.A.shape[0], Ac.shape[0]
    N_x, N_m = sensor_noise(hw, n - n_c, Ts)
    E_K = np.vstack([np.zeros((n - n_c, n_c)), np.eye(n_c)])
    B_n = np.vstack([N_x, np.zeros((n_c, N_x.shape[1]))]) + E_K @ Bc @ N_m + c.B @ Dc @ N_m
    if not loop_modes(c)["stable"]:
        return None
    return c.A + c.B @ c.C, B_n, c.C, Dc @ N_m


def controller_noise_series(plant: LinearModel, hw: Hardware, controller: tuple[np.ndarray, ...],
                            Ts: float, samples: int, seed: int = 0) -> np.ndarray | None:
    """The commands (samples x [u_c, tau]) the sensors' noise alone drives in the linear loop,
    one seeded realisation from rest (the first second dropped); None when unstable."""
    import scipy.signal

    loop = _noise_loop(plant, hw, controller, Ts)
    if loop is None:
        return None
    settle = int(round(1.0 / Ts))
    noise = np.random.default_rng(seed).standard_normal((samples + settle, loop[1].shape[1]))
    _, out, _ = scipy.signal.dlsim((*loop, Ts), noise)
    return out[settle:]


def controller_noise_rms(plant: LinearModel, hw: Hardware, controller: tuple[np.ndarray, ...], Ts: float
                         ) -> dict[str, float]:
    """noise_rms for any linear controller (as loop_figures takes it)."""
    from scipy.linalg import solve_discrete_lyapunov

    loop = _noise_loop(plant, hw, controller, Ts)
    if loop is None:
        return {"u_c": float("inf"), "tau": float("inf")}
    closed, B_n, C_n, D_n = loop
    P = solve_discrete_lyapunov(closed, B_n @ B_n.T)
    var = np.diag(C_n @ P @ C_n.T + D_n @ D_n.T)
    return {"u_c": float(np.sqrt(var[0])), "tau": float(np.sqrt(var[1]))}
