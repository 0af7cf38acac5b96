"""The reference closed loop: the paper's equations written again, in numpy on Pinocchio's numerics.

Independent of ospnn's own code on purpose: it reads the configuration (:mod:`ospnn.core.config`)
and nothing else of ospnn, so that the compiled loop agreeing with it means two implementations
agree. From the URDF and the configuration it builds, in its own code:

* the robot: ``pin.buildModelFromXML`` (locked joints by ``pin.buildReducedModel``), the drive
  armature G² Jm and the friction of eq. (6) from its own reading of the ``<ospnn:drive>``
  elements and ``[model.drives]`` (viscous G² B, Coulomb |G| Tc with the motor's Tc+ / Tc− swapped for a negative gear
  ratio, stiction ``friction.stiction_ratio`` × Coulomb, Stribeck decay 1 / v_s², sgn as
  tanh(q̇ / v_s)), or the URDF's ``<dynamics damping friction>`` without drive data;
* the plant: the payload appended to the end-effector frame's body (``Model.appendBodyToJoint``);
* the model: the inertial parameters (``toDynamicParameters``) with ``[model_error]``'s scales,
  then the seeded relative perturbation, redrawn until M(q) is positive definite at the check
  poses (the neutral pose, the trajectory's centre, 300 seeded poses within the limits);
* the circle (quintic speed ramp), the initial state (inverse kinematics of the start point,
  with the null-space pull to the rest posture for a redundant arm, continued around the circle
  for the RK4 steps the plant's fastest mode needs), the three controllers of the
  paper and the posture term, the NN's state layout, network inputs and seeded first layers, the
  sampled loop (zero-order hold, RK4 substeps, logging, the divergence rules).

Ideal sensing only. For a redundant arm (more joints than task rows) Khatib's terms come from
numpy (Mx = (J M⁻¹ Jᵀ)⁻¹, J̄ = M⁻¹ Jᵀ Mx, Nᵀ = I − Jᵀ J̄ᵀ) and the NN's posture term goes through
I − J⁺ J. Tests compare the compiled loop with it; the benchmark times it as the peer.
"""

from __future__ import annotations

import math
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ospnn.core.config import Config

ROBOTS = Path(__file__).resolve().parent.parent / "symbolic" / "robots"
"""The shipped URDFs (``model.robot`` is one of their stems or a path)."""
DRIVE = "{https://ospnn.invalid/urdf-extensions}drive"
NETWORKS = ("M", "B", "g", "f")
TASK_ROWS = {"pose": 6, "position": 3}
PLANES = {"xy": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)), "yz": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
          "xz": ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0))}
COMPLETED, NONFINITE, JOINT_LIMIT, TORQUE = "completed", "non-finite value", "joint-limit excursion", "torque blow-up"


@dataclass
class ReferenceRun:
    """One reference run, logged every ``simulation.log_decimation`` periods (SI units)."""

    controller: str
    t: np.ndarray        # (N,) s
    q: np.ndarray        # (N, n) rad
    dq: np.ndarray       # (N, n) rad/s
    x: np.ndarray        # (N, 3) m
    xd: np.ndarray       # (N, 3) m
    e: np.ndarray        # (N, 6) m, rad
    tau: np.ndarray      # (N, n) N m, applied
    diag: np.ndarray     # (N, 9 (+ the NN's hidden nodes)): ‖Ŵ‖, ‖V̂‖ of M, B, g, f; ‖r‖; the NN's σ̂
    status: str
    t_stop: float
    s_final: np.ndarray
    wall_s: float


# ----------------------------------------------------------------------------- the robot


class Robot:
    """Pinocchio numerics of one set of inertial parameters, with eq. (6)'s friction."""

    def __init__(self, model: pin.Model, frame: str, friction: dict):
        self.model, self.data = model, model.createData()
        self.fid = model.getFrameId(frame)
        self.friction = friction

    def pose_J(self, q):
        """End-effector position (m), rotation and frame Jacobian (LOCAL_WORLD_ALIGNED) at ``q``."""
        pin.framesForwardKinematics(self.model, self.data, q)
        pose = self.data.oMf[self.fid]
        J = pin.computeFrameJacobian(self.model, self.data, q, self.fid, pin.LOCAL_WORLD_ALIGNED)
        return pose.translation.copy(), pose.rotation.copy(), J

    def mass(self, q):
        """The joint-space inertia M(q) (Pinocchio's crba, symmetrised)."""
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def operational(self, q, dq, J):
        """Mx, μ, gx of the task rows ``J`` and the dynamically consistent Nᵀ (zero when J is square);
        μ = Bx ẋ for a square J, J̄ᵀ C q̇ − Mx J̇ q̇ of the whole q̇ for a redundant one."""
        M = self.mass(q)
        C = pin.computeCoriolisMatrix(self.model, self.data, q, dq)
        g = pin.computeGeneralizedGravity(self.model, self.data, q)
        pin.computeJointJacobiansTimeVariation(self.model, self.data, q, dq)
        pin.updateFramePlacements(self.model, self.data)
        Jdot = pin.getFrameJacobianTimeVariation(self.model, self.data, self.fid, pin.LOCAL_WORLD_ALIGNED)[: len(J)]
        if J.shape[0] == J.shape[1]:
            Jinv = np.linalg.inv(J)
            Mx = Jinv.T @ M @ Jinv
            return Mx, (Jinv.T @ C - Mx @ Jdot) @ Jinv @ (J @ dq), Jinv.T @ g, np.zeros_like(M)
        Minv_JT = np.linalg.solve(M, J.T)
        Mx = np.linalg.inv(J @ Minv_JT)
        Jbar = Minv_JT @ Mx
        return Mx, Jbar.T @ C @ dq - Mx @ Jdot @ dq, Jbar.T @ g, np.eye(len(M)) - J.T @ Jbar.T

    def gravity(self, q):
        """The gravity torque g(q) (N m)."""
        return pin.computeGeneralizedGravity(self.model, self.data, q)

    def coriolis(self, q, dq):
        """The Coriolis matrix C(q, q̇)."""
        return pin.computeCoriolisMatrix(self.model, self.data, q, dq)

    def acceleration(self, q, dq, tau):
        """The joint acceleration (aba) under ``tau`` less eq. (6)'s friction at ``dq``."""
        return pin.aba(self.model, self.data, q, dq, tau - friction_torque(dq, self.friction))


def urdf_path(robot: str) -> Path:
    """A shipped robot's URDF, a file of the installed example-robot-data package, or the path itself."""
    if robot.startswith("example-robot-data:"):
        import importlib.metadata

        share = importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share")
        return Path(str(share)) / "example-robot-data" / "robots" / robot.split(":", 1)[1]
    shipped = ROBOTS / f"{robot}.urdf"
    return shipped if "/" not in robot and shipped.is_file() else Path(robot)


def build_model(config: Config) -> tuple[pin.Model, dict, ET.Element]:
    """The Pinocchio model of ``config``'s robot (locks applied, armature set) and its friction."""
    text = urdf_path(config.model.robot).read_text()
    root = ET.fromstring(text)
    model = pin.buildModelFromXML(text)
    if config.model.locked_joints:
        reference = pin.neutral(model)
        ids = []
        for name, value in config.model.locked_joints.items():
            j = model.getJointId(name)
            reference[model.idx_qs[j]] = value
            ids.append(j)
        model = pin.buildReducedModel(model, ids, reference)
    drives = {d.get("joint"): {k: float(v) for k, v in d.attrib.items() if k != "joint"} for d in root.iter(DRIVE)}
    drives.update({joint: d.model_dump() for joint, d in config.model.drives.items()})  # the configuration's, over the URDF's
    names = list(model.names[1:])
    fc = config.friction
    viscous, c_pos, c_neg, armature = [], [], [], []
    for k, name in enumerate(names):
        d = drives.get(name, {})
        G = d.get("gear_ratio", 1.0)
        armature.append(G * G * d.get("motor_inertia", 0.0))
        # friction the drive does not give is the URDF's own <dynamics damping friction>, symmetric
        viscous.append(G * G * d["motor_viscous"] if d.get("motor_viscous") is not None else float(model.damping[k]))
        if d.get("motor_coulomb_pos") is None or d.get("motor_coulomb_neg") is None:
            c_pos.append(float(model.friction[k]))
            c_neg.append(float(model.friction[k]))
            continue
        # the motor turns at G q̇: with G < 0, positive joint motion is the motor's negative motion
        forward, backward = (d["motor_coulomb_neg"], d["motor_coulomb_pos"]) if G < 0 else \
            (d["motor_coulomb_pos"], d["motor_coulomb_neg"])
        c_pos.append(abs(G) * abs(forward))
        c_neg.append(abs(G) * abs(backward))
    model.armature[:] = np.array(armature)
    c_pos, c_neg = np.array(c_pos), np.array(c_neg)
    friction = {"enabled": fc.enabled, "viscous": np.array(viscous), "coulomb_pos": c_pos, "coulomb_neg": c_neg,
                "stiction_pos": fc.stiction_ratio * c_pos, "stiction_neg": fc.stiction_ratio * c_neg,
                "decay": 1.0 / fc.stribeck_velocity**2, "smoothing": fc.sign_smoothing_velocity}
    return model, friction, root


def friction_torque(dq: np.ndarray, f: dict) -> np.ndarray:
    """Eq. (6) per joint (N m): τvis q̇ + [τcou + τsti exp(−τdec q̇²)] sgn(q̇), each level c+ for q̇ > 0
    and −c− for q̇ < 0, joined smoothly through 0 by the same quadratic in the (smoothed) sign."""
    if not f["enabled"]:
        return np.zeros_like(dq)
    s = np.tanh(dq / f["smoothing"]) if f["smoothing"] > 0 else np.sign(dq)

    def level(pos, neg):  # pos at s = 1, −neg at s = −1, 0 at s = 0
        return (pos + neg) / 2 * s + (pos - neg) / 2 * s * s

    return (f["viscous"] * dq + level(f["coulomb_pos"], f["coulomb_neg"])
            + level(f["stiction_pos"], f["stiction_neg"]) * np.exp(-f["decay"] * dq * dq))


def _inertia(v: np.ndarray) -> pin.Inertia:
    """A body's inertia from its 10 numbers (m, m c, I about the joint frame), also when massless."""
    if v[0] != 0.0:
        return pin.Inertia.FromDynamicParameters(v)
    body = pin.Inertia.Zero()
    xx, xy, yy, xz, yz, zz = v[4:]
    body.inertia = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    return body


def _with_parameters(model: pin.Model, values: np.ndarray) -> pin.Model:
    out = pin.Model(model)
    for j in range(1, out.njoints):
        out.inertias[j] = _inertia(values[10 * (j - 1):10 * j])
    out.armature[:] = values[10 * (out.njoints - 1):]
    return out


def _min_eigenvalue(model: pin.Model, poses) -> float:
    data = model.createData()
    low = np.inf
    for q in poses:
        M = pin.crba(model, data, q)
        low = min(low, float(np.linalg.eigvalsh(np.triu(M) + np.triu(M, 1).T)[0]))
        if not low > 0:
            break
    return low


def model_parameters(model: pin.Model, config: Config) -> np.ndarray:
    """The controllers' inertial parameters: the robot's, with ``[model_error]``'s scales on each
    body's m, m c and inertia entries, then each number times (1 + σ N(0, 1)) from the seed, drawn
    again (up to 100 times) while M(q) is not positive definite at the check poses."""
    nominal = np.concatenate([*(model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)),
                              np.asarray(model.armature, dtype=float)])
    err = config.model_error
    bodies = model.njoints - 1
    values = nominal.copy()
    for scale, part in ((err.mass_scale, slice(0, 1)), (err.first_moment_scale, slice(1, 4)),
                        (err.inertia_scale, slice(4, 10))):
        factors = np.broadcast_to(np.asarray(scale, dtype=float), (bodies,))
        for j in range(bodies):
            values[10 * j:10 * j + 10][part] *= factors[j]
    if err.relative_std == 0:
        return values
    lower, upper = np.clip(model.lowerPositionLimit, -np.pi, np.pi), np.clip(model.upperPositionLimit, -np.pi, np.pi)
    poses = [pin.neutral(model), np.asarray(config.trajectory.centre_configuration, dtype=float),
             *np.random.default_rng(560).uniform(lower, upper, size=(300, model.nq))]
    rng = np.random.default_rng(err.seed)
    for _ in range(100):
        drawn = values * (1.0 + err.relative_std * rng.standard_normal(values.size))
        if _min_eigenvalue(_with_parameters(model, drawn), poses) > 0:
            return drawn
    raise ValueError("no positive-definite model-error draw")


def plant_model(model: pin.Model, config: Config) -> pin.Model:
    """The robot with the payload (a rigid body about its centre of mass, in the end-effector
    frame) appended to the frame's body."""
    out = pin.Model(model)
    p = config.plant.payload
    if p.mass > 0 or any(v != 0 for v in p.inertia):
        frame = out.frames[out.getFrameId(config.model.frame)]
        ixx, ixy, ixz, iyy, iyz, izz = p.inertia
        body = pin.Inertia(p.mass, np.array(p.com), np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
        out.appendBodyToJoint(frame.parentJoint, body, frame.placement)
    return out


# ----------------------------------------------------------------------------- the trajectory


@dataclass(frozen=True)
class Circle:
    """The reference circle in numpy: centre, radius (m), period and ramp (s), the plane's
    orthonormal axes ``a``, ``b`` and the desired rotation ``R``.
    """
    centre: np.ndarray
    radius: float
    period: float
    ramp: float
    a: np.ndarray
    b: np.ndarray
    R: np.ndarray

    def at(self, t: float):
        """Desired position, velocity, acceleration (m, m/s, m/s²): the phase φ = ω ∫ρ, ρ the
        quintic 10u³ − 15u⁴ + 6u⁵ of u = t / ramp (ρ = 1 after the ramp)."""
        w = 2 * math.pi / self.period
        if self.ramp == 0:
            phi, dphi, ddphi = w * t, w, 0.0
        else:
            T = self.ramp
            u = min(max(t / T, 0.0), 1.0)
            phi = w * (T * (2.5 * u**4 - 3 * u**5 + u**6) + max(t - T, 0.0))
            dphi = w * (10 * u**3 - 15 * u**4 + 6 * u**5)
            ddphi = w * (30 * u**2 - 60 * u**3 + 30 * u**4) / T
        radial = self.a * math.cos(phi) + self.b * math.sin(phi)
        tangent = -self.a * math.sin(phi) + self.b * math.cos(phi)
        return (self.centre + self.radius * radial, self.radius * dphi * tangent,
                self.radius * (ddphi * tangent - dphi**2 * radial))


def make_circle(robot: Robot, config: Config) -> Circle:
    """The configured circle for this robot: centred on the frame's position at
    ``trajectory.centre_configuration``, the desired orientation the one there.
    """
    tr = config.trajectory
    p, R, _ = robot.pose_J(np.asarray(tr.centre_configuration, dtype=float))
    a, b = (np.array(v) for v in PLANES[tr.plane])
    return Circle(p, tr.radius, tr.period, tr.ramp_time, a, b, R)


def pose_error(robot: Robot, q, p_d, R_d):
    """The pose error (position m, rotation vector of R_d Rᵀ rad) at ``q`` and the Jacobian there."""
    p, R, J = robot.pose_J(q)
    return np.concatenate([p_d - p, pin.log3(R_d @ R.T)]), J


def solve_ik(robot: Robot, target, R, seed, rest, m: int) -> np.ndarray:
    """Newton steps on the task rows (damped 1e-6) from ``seed``, for a redundant arm each with half
    the null-space distance to ``rest``, until both vanish (1e-12)."""
    q = np.asarray(seed, dtype=float).copy()
    for _ in range(100):
        e, J = pose_error(robot, q, target, R)
        e, J = e[:m], J[:m]
        null = 0.0 if len(q) == m else (np.eye(len(q)) - np.linalg.pinv(J) @ J) @ (0.5 * (rest - q))
        if np.linalg.norm(e) < 1e-12 and np.linalg.norm(null) < 1e-12:
            break
        q = q + J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(m), e) + null
    return q


def circle_poses(robot: Robot, circle: Circle, config: Config) -> np.ndarray:
    """Inverse kinematics of ``trajectory.samples_checked`` + 1 points around the circle, each from
    the previous one (the first from the centre configuration, the rest posture throughout)."""
    m = TASK_ROWS[config.model.task]
    rest = np.asarray(config.trajectory.centre_configuration, dtype=float)
    k = config.trajectory.samples_checked
    seed, out = rest, []
    for angle in 2 * np.pi * np.arange(k + 1) / k:
        seed = solve_ik(robot, circle.centre + circle.radius * (np.cos(angle) * circle.a + np.sin(angle) * circle.b),
                        circle.R, seed, rest, m)
        out.append(seed)
    return np.array(out)


def substeps(model: pin.Model, friction: dict, poses: np.ndarray, config: Config) -> int:
    """RK4 steps per period: the configured, or as many as keep h λ ≤ 2.785 / 2 for the fastest
    pole −λ of the plant linearised at q̇ = 0 (λ: the largest eigenvalue of M(q)⁻¹ D over the poses,
    D the friction's slopes τvis + (mean Coulomb + mean stiction level) / v_s), up to 32."""
    slope = friction["viscous"].copy() if friction["enabled"] else np.zeros(model.nv)
    if friction["enabled"] and friction["smoothing"] > 0:
        slope += ((friction["coulomb_pos"] + friction["coulomb_neg"]) / 2
                  + (friction["stiction_pos"] + friction["stiction_neg"]) / 2) / friction["smoothing"]
    data = model.createData()
    rate = 0.0
    for q in poses:
        M = pin.crba(model, data, q)
        rate = max(rate, float(np.max(np.linalg.eigvals(np.linalg.solve(np.triu(M) + np.triu(M, 1).T,
                                                                           np.diag(slope))).real)))
    sim = config.simulation
    needed = max(1, math.ceil(rate / sim.control_rate / (2.785293563405282 * 0.5)))
    if needed > sim.substeps and (not sim.auto_substeps or needed > 32):
        raise ValueError(f"the plant needs {needed} substeps")
    return max(sim.substeps, needed)


# ----------------------------------------------------------------------------- the controllers


def _gains(values, n: int) -> np.ndarray:
    return np.full(n, values) if isinstance(values, float) else np.array(values, dtype=float)


def nn_initial_weights(n: int, m: int, config: Config) -> tuple[np.ndarray, dict]:
    """s0 of the NN controller and where each part sits: ∫e (m numbers), then per network M, B,
    g, f its W (hidden × outputs) and V (inputs × hidden), column-major; W = 0, V uniform in
    ±v_init from the seed, drawn network by network."""
    cfg = config.controllers.nn
    inputs = {"M": 1 + n, "B": 1 + 2 * n, "g": 1 + n, "f": 1 + (2 * n if cfg.friction_input == "position-velocity" else n)}
    outputs = {"M": m * m, "B": m * m, "g": m, "f": m}
    parts, offset = {"eint": slice(0, m)}, m
    for net, k in zip(NETWORKS, cfg.hidden):
        parts[f"W_{net}"] = (slice(offset, offset + k * outputs[net]), (k, outputs[net]))
        offset += k * outputs[net]
        parts[f"V_{net}"] = (slice(offset, offset + inputs[net] * k), (inputs[net], k))
        offset += inputs[net] * k
    s0 = np.zeros(offset)
    rng = np.random.default_rng(cfg.seed)
    for net in NETWORKS:
        part = parts[f"V_{net}"][0]
        s0[part] = rng.uniform(-cfg.v_init, cfg.v_init, part.stop - part.start)
    return s0, parts


def controller(name: str, robot: Robot, circle: Circle, config: Config):
    """``(ctrl(q, dq, t, s) -> (tau, s_next, diag), s0)`` of the paper's controller ``name`` (``robot``: the model)."""
    cc = config.controllers
    dt = 1.0 / config.simulation.control_rate
    n = robot.model.nv
    m = TASK_ROWS[config.model.task]
    redundant = n > m
    k0, d0 = _gains(cc.posture.k0, n), _gains(cc.posture.d0, n)
    q_rest = np.array(cc.posture.q_rest or config.trajectory.centre_configuration, dtype=float)

    def tracking(q, dq, t):
        p_d, v_d, a_d = circle.at(t)
        e, J = pose_error(robot, q, p_d, circle.R)
        e, J = e[:m], J[:m]
        xdot_d, xddot_d = np.concatenate([v_d, np.zeros(3)])[:m], np.concatenate([a_d, np.zeros(3)])[:m]
        return e, xdot_d - J @ dq, J @ dq, xdot_d, xddot_d, J

    def posture(q, dq):
        return -k0 * (q - q_rest) - d0 * dq

    if name == "zero":
        return (lambda q, dq, t, s: (np.zeros(n), s, np.zeros(9))), np.zeros(1)
    if name == "id":
        kp, kv = np.array(cc.id.kp)[:m], np.array(cc.id.kv)[:m]

        def ctrl(q, dq, t, s):
            e, e_dot, xdot, _, xddot_d, J = tracking(q, dq, t)
            Mx, mu, gx, N_T = robot.operational(q, dq, J)
            tau = J.T @ (Mx @ (xddot_d + kv * e_dot + kp * e) + mu + gx)        # (2)-(4)
            if redundant:  # the null space's own Coriolis and gravity terms compensated too
                tau = tau + N_T @ (posture(q, dq) + robot.coriolis(q, dq) @ dq + robot.gravity(q))
            return tau, s, np.zeros(9)

        return ctrl, np.zeros(1)
    if name == "pdg":
        kp, kv, ki = np.array(cc.pdg.kp)[:m], np.array(cc.pdg.kv)[:m], np.array(cc.pdg.ki)[:m]

        def ctrl(q, dq, t, s):
            e, e_dot, _, _, _, J = tracking(q, dq, t)
            tau = J.T @ (kp * e + kv * e_dot + ki * s) + robot.gravity(q)
            if redundant:
                tau = tau + robot.operational(q, np.zeros(n), J)[3] @ posture(q, dq)
            return tau, s + dt * e, np.zeros(9)

        return ctrl, np.zeros(m)
    if name != "nn":
        raise ValueError(f"unknown controller {name!r}")
    cfg = cc.nn
    s0, parts = nn_initial_weights(n, m, config)
    lam, lam_i, kv = np.array(cfg.lam)[:m], np.array(cfg.lam_i)[:m], np.array(cfg.kv)[:m]

    def ctrl(q, dq, t, s):
        e, e_dot, _, xdot_d, xddot_d, J = tracking(q, dq, t)
        eint = s[parts["eint"]]
        r = e_dot + lam * e + lam_i * eint                                           # (15)
        xdot_r, xddot_r = xdot_d + lam * e + lam_i * eint, xddot_d + lam * e_dot + lam_i * e
        r_norm = math.sqrt(r @ r + 1e-30)
        one = np.ones(1)
        z = {"M": np.concatenate([one, q]), "B": np.concatenate([one, q, dq]), "g": np.concatenate([one, q]),
             "f": np.concatenate([one, q, dq]) if cfg.friction_input == "position-velocity" else np.concatenate([one, dq])}
        # what each network's output multiplies, for its weight law (38)-(45)
        regressor = {"M": np.outer(r, xddot_r).ravel(order="F"), "B": np.outer(r, xdot_r).ravel(order="F"),
                     "g": r, "f": r}
        F = kv * r                                                                   # (14)
        rates, w_norms, v_norms, hidden_layers = [e], [], [], []
        for i, net in enumerate(NETWORKS):
            (ws, wshape), (vs, vshape) = parts[f"W_{net}"], parts[f"V_{net}"]
            W, V = s[ws].reshape(wshape, order="F"), s[vs].reshape(vshape, order="F")
            sigma = 1.0 / (1.0 + np.exp(-(V.T @ z[net])))
            y = W.T @ sigma
            F = F + (y.reshape((m, m), order="F") @ (xddot_r if net == "M" else xdot_r) if net in ("M", "B") else y)
            dW = cfg.F[i] * (np.outer(sigma, regressor[net]) - cfg.kappa * r_norm * W)
            dV = cfg.G[i] * (np.outer(z[net], sigma * (1 - sigma) * (W @ regressor[net])) - cfg.kappa * r_norm * V)
            rates += [dW.ravel(order="F"), dV.ravel(order="F")]
            w_norms.append(np.linalg.norm(W))
            v_norms.append(np.linalg.norm(V))
            hidden_layers.append(sigma)
        tau = J.T @ F
        if redundant:  # the kinematic projector: the NN knows no model
            tau = tau + (np.eye(n) - np.linalg.pinv(J) @ J) @ posture(q, dq)
        return tau, s + dt * np.concatenate(rates), np.concatenate([w_norms, v_norms, [np.linalg.norm(r)], *hidden_layers])

    return ctrl, s0


# ----------------------------------------------------------------------------- the loop


def reference_run(config: Config, controller_name: str, duration: float) -> ReferenceRun:
    """The closed loop of ``controller_name`` under ``config`` for ``duration`` s: the controller
    sampled at the control rate, its torque held (saturated when limits are set), the plant
    integrated by ``substeps`` RK4 steps per period, a row logged every ``log_decimation``
    periods, the run stopped on a torque above ``blowup_torque``, a non-finite state or a joint
    beyond its limits by more than the margin."""
    sim, sensing = config.simulation, config.sensing
    if sensing.estimator != "ideal" or sensing.quantise or sensing.noise_std or sensing.delay_samples:
        raise ValueError("the reference loop models ideal sensing only (sensing.estimator = 'ideal')")
    model, friction, _ = build_model(config)
    plant = Robot(plant_model(model, config), config.model.frame, friction)
    known = Robot(_with_parameters(model, model_parameters(model, config)), config.model.frame, friction)
    circle = make_circle(plant, config)
    ctrl, s = controller(controller_name, known, circle, config)
    poses = circle_poses(plant, circle, config)
    n_sub = substeps(plant.model, friction, np.vstack([config.trajectory.centre_configuration, poses]), config)
    dt = 1.0 / sim.control_rate
    h = dt / n_sub
    steps = int(round(duration * sim.control_rate))
    q = poses[0]
    dq = np.zeros_like(q)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    limit = np.array(sim.torque_limit) if sim.torque_limit else None
    rows = {k: [] for k in ("t", "q", "dq", "x", "xd", "e", "tau", "diag")}
    status, t_stop = COMPLETED, 0.0
    start = time.perf_counter()
    for k in range(steps + 1):
        t = k * dt
        tau, s_next, diag = ctrl(q, dq, t, s)
        if not np.all(np.isfinite(tau)):
            status = NONFINITE
        elif np.max(np.abs(tau)) > sim.blowup_torque:
            status = TORQUE
        if limit is not None:
            tau = np.clip(tau, -limit, limit)
        if k % sim.log_decimation == 0:
            p_d = circle.at(t)[0]
            x, R, _ = plant.pose_J(q)
            e = np.concatenate([p_d - x, pin.log3(circle.R @ R.T)])
            for name, value in (("t", t), ("q", q), ("dq", dq), ("x", x), ("xd", p_d), ("e", e),
                                ("tau", tau), ("diag", diag)):
                rows[name].append(np.array(value, dtype=float))
        t_stop = t
        if status != COMPLETED or k == steps:
            break
        s = s_next
        for _ in range(n_sub):
            def rate(x, v):
                return v, plant.acceleration(x, v, tau)

            k1q, k1v = rate(q, dq)
            k2q, k2v = rate(q + h / 2 * k1q, dq + h / 2 * k1v)
            k3q, k3v = rate(q + h / 2 * k2q, dq + h / 2 * k2v)
            k4q, k4v = rate(q + h * k3q, dq + h * k3v)
            q, dq = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q), dq + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            status, t_stop = NONFINITE, (k + 1) * dt
            break
        if sim.stop_at_joint_limits and np.any((q < lo - sim.joint_limit_margin) | (q > hi + sim.joint_limit_margin)):
            status, t_stop = JOINT_LIMIT, (k + 1) * dt
            break
    wall = time.perf_counter() - start
    return ReferenceRun(controller=controller_name, status=status, t_stop=t_stop, s_final=s, wall_s=wall,
                        **{k: np.array(v) for k, v in rows.items()})
