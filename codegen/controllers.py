"""The three controllers and the plant as CasADi Functions, ready for code generation.

Every controller has the same signature, so one compiled loop drives any of them::

    ctrl(q, dq, t, s) -> (tau, s_next, diag)

q, dq are the joint state the controller sees (rad, rad/s), t the time (s), s the controller's
own state (integral of the error, NN weights) and s_next its value one control period later
(explicit Euler at the control rate). diag = (‖Ŵ‖ of the M, B, g, f networks, ‖V̂‖ of the
same, ‖r‖), zeros for the model-based controllers.

The plant is one RK4 step of the friction-inclusive forward dynamics::

    plant_step(q, dq, tau) -> (q_next, dq_next)

and ``observe(q, t) -> (x, xd, e)`` gives the true end-effector position, the desired one and
the 6-D pose error, for logging.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ospnn.symbolic.trajectory import Circle, circle
from ospnn.core.config import InverseDynamicsConfig, NNConfig, PDGravityConfig
from ospnn.symbolic.model import SymbolicModel
from ospnn.symbolic.problem import N_DIAG, NETWORKS, nn_initial_state, nn_layout



@dataclass(frozen=True)
class ControllerFunction:
    """A controller's CasADi Function and the initial value of its state."""

    name: str
    function: ca.Function
    s0: np.ndarray


def _tracking(model: SymbolicModel, q, dq, t, traj: Circle):
    """e, ė, ẍd, ẋ, ẋd and J at (q, dq, t): the quantities every controller starts from."""
    f = model.functions
    p_d, v_d, a_d = circle(t, traj, ca)
    pose = f["fk"](q)
    e = f["pose_error"](q, p_d, ca.DM(traj.R_des))
    J = f["J"](q)
    xdot = J @ dq
    xdot_d = ca.vertcat(v_d, ca.DM.zeros(3))
    xddot_d = ca.vertcat(a_d, ca.DM.zeros(3))
    return {"e": e, "e_dot": xdot_d - xdot, "xdot": xdot, "xdot_d": xdot_d,
            "xddot_d": xddot_d, "J": J, "pose": pose}


def _symbols(model: SymbolicModel, ns: int):
    n = model.nv
    return ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("t"), ca.SX.sym("s", ns)


def _function(q, dq, t, s, tau, s_next, diag) -> ca.Function:
    return ca.Function(
        "ctrl", [q, dq, t, s], [tau, s_next, diag], ["q", "dq", "t", "s"], ["tau", "s_next", "diag"]
    )


def inverse_dynamics(model: SymbolicModel, traj: Circle, cfg: InverseDynamicsConfig) -> ControllerFunction:
    """Operational-space inverse dynamics with the exact model, no friction compensation."""
    q, dq, t, s = _symbols(model, 1)
    k = _tracking(model, q, dq, t, traj)
    f = model.functions
    a_cmd = k["xddot_d"] + ca.DM(cfg.kv) * k["e_dot"] + ca.DM(cfg.kp) * k["e"]
    F = f["Mx"](q) @ a_cmd + f["Bx"](q, dq) @ k["xdot"] + f["gx"](q)
    tau = k["J"].T @ F
    return ControllerFunction("id", _function(q, dq, t, s, tau, s, ca.SX.zeros(N_DIAG)), np.zeros(1))


def pd_gravity(model: SymbolicModel, traj: Circle, cfg: PDGravityConfig) -> ControllerFunction:
    """PD in the operational space plus the model's joint gravity: τ = Jᵀ(Kp e + Kv ė) + g(q)."""
    q, dq, t, s = _symbols(model, 1)
    k = _tracking(model, q, dq, t, traj)
    tau = k["J"].T @ (ca.DM(cfg.kp) * k["e"] + ca.DM(cfg.kv) * k["e_dot"]) + model.functions["g"](q)
    return ControllerFunction("pdg", _function(q, dq, t, s, tau, s, ca.SX.zeros(N_DIAG)), np.zeros(1))


def _sigmoid(x):
    return 1 / (1 + ca.exp(-x))


def nn_adaptive(model: SymbolicModel, traj: Circle, cfg: NNConfig, control_period: float) -> ControllerFunction:
    """The paper's NN controller (14)-(15) with weight laws (38)-(45); uses no model knowledge.

    It reads only q, q̇ (through the forward kinematics and Jacobian that every operational
    space controller needs to measure x and ẋ), the trajectory and its own weights.
    """
    n = model.nv
    layout = nn_layout(n, cfg)
    sl = layout.slices()
    q, dq, t, s = _symbols(model, sl["size"])
    k = _tracking(model, q, dq, t, traj)
    lam, lam_i, kv = ca.DM(cfg.lam), ca.DM(cfg.lam_i), ca.DM(cfg.kv)
    eint = s[sl["eint"]]
    e, e_dot = k["e"], k["e_dot"]
    r = e_dot + lam * e + lam_i * eint                         # (15)
    xdot_r = k["xdot_d"] + lam * e + lam_i * eint
    xddot_r = k["xddot_d"] + lam * e_dot + lam_i * e
    r_norm = ca.sqrt(ca.sumsqr(r) + 1e-30)  # smooth at r = 0, equal to ‖r‖ to 1e-15
    one = ca.DM.ones(1)
    z = {"M": ca.vertcat(one, q), "B": ca.vertcat(one, q, dq), "g": ca.vertcat(one, q), "f": ca.vertcat(one, dq)}
    # what each network multiplies: M̂x ẍr, B̂x ẋr, ĝx, f̂x
    regressor = {"M": ca.vec(r @ xddot_r.T), "B": ca.vec(r @ xdot_r.T), "g": r, "f": r}

    F = kv * r
    ds_parts = [e]
    diag_w, diag_v = [], []
    for idx, net in enumerate(NETWORKS):
        kh, l, m = layout.hidden[idx], layout.inputs[idx], layout.outputs[idx]
        W = ca.reshape(s[sl[f"W_{net}"]], kh, m)
        V = ca.reshape(s[sl[f"V_{net}"]], l, kh)
        sigma = _sigmoid(V.T @ z[net])                        # hidden layer, (18)-(20)
        sigma_prime = sigma * (1 - sigma)
        y = W.T @ sigma
        if net == "M":
            F += ca.reshape(y, n, n) @ xddot_r
        elif net == "B":
            F += ca.reshape(y, n, n) @ xdot_r
        else:
            F += y
        Fg, Gg = cfg.F[idx], cfg.G[idx]
        dW = Fg * (sigma @ regressor[net].T - cfg.kappa * r_norm * W)                  # (38) (40) (42) (44)
        dV = Gg * (z[net] @ (sigma_prime * (W @ regressor[net])).T - cfg.kappa * r_norm * V)  # (39) (41) (43) (45)
        ds_parts += [ca.vec(dW), ca.vec(dV)]
        diag_w.append(ca.norm_fro(W))
        diag_v.append(ca.norm_fro(V))
    tau = k["J"].T @ F
    s_next = s + control_period * ca.vertcat(*ds_parts)
    diag = ca.vertcat(*diag_w, *diag_v, ca.norm_2(r))
    return ControllerFunction("nn", _function(q, dq, t, s, tau, s_next, diag), nn_initial_state(n, cfg))


def plant_step(model: SymbolicModel, h: float) -> ca.Function:
    """One classical RK4 step of length h (s) of q̈ = aba(q, q̇, τ − τf(q̇)), τ held."""
    n = model.nv
    q, dq, tau = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("tau", n)
    fd = model.functions["forward_dynamics"]

    def rate(x, v):
        return v, fd(x, v, tau)

    k1q, k1v = rate(q, dq)
    k2q, k2v = rate(q + h / 2 * k1q, dq + h / 2 * k1v)
    k3q, k3v = rate(q + h / 2 * k2q, dq + h / 2 * k2v)
    k4q, k4v = rate(q + h * k3q, dq + h * k3v)
    q_next = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
    dq_next = dq + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return ca.Function("plant_step", [q, dq, tau], [q_next, dq_next], ["q", "dq", "tau"], ["q_next", "dq_next"])


def observe(model: SymbolicModel, traj: Circle) -> ca.Function:
    """observe(q, t) -> (x, xd, e): true position (m), desired position (m), pose error (m, rad)."""
    q, t = ca.SX.sym("q", model.nv), ca.SX.sym("t")
    p_d, _, _ = circle(t, traj, ca)
    x = model.functions["fk"](q)[0:3, 3]
    e = model.functions["pose_error"](q, p_d, ca.DM(traj.R_des))
    return ca.Function("observe", [q, t], [x, p_d, e], ["q", "t"], ["x", "xd", "e"])


def zero_torque(model: SymbolicModel) -> ControllerFunction:
    """τ = 0: the free plant, for conservation checks."""
    q, dq, t, s = _symbols(model, 1)
    return ControllerFunction("zero", _function(q, dq, t, s, ca.SX.zeros(model.nv), s, ca.SX.zeros(N_DIAG)), np.zeros(1))


def controller_function(name: str, model: SymbolicModel, traj: Circle, config) -> ControllerFunction:
    """The named controller ('id', 'pdg', 'nn' or 'zero') built from the configuration."""
    c = config.controllers
    if name == "id":
        return inverse_dynamics(model, traj, c.id)
    if name == "pdg":
        return pd_gravity(model, traj, c.pdg)
    if name == "nn":
        return nn_adaptive(model, traj, c.nn, 1.0 / config.simulation.control_rate)
    if name == "zero":
        return zero_torque(model)
    raise ValueError(f"unknown controller {name!r} (known: id, pdg, nn, zero)")
