"""The three controllers, the plant and the observation as CasADi Functions with parameters.

Every controller has the same signature, so one compiled loop drives any of them::

    ctrl(q, dq, t, s, p) -> (tau, s_next, diag)

q, dq are the joint state the controller sees (rad, rad/s), t the time (s), s the controller's
own state (integral of the error, NN weights) and s_next its value one control period later
(explicit Euler at the control rate). diag = (‖Ŵ‖ of the M, B, g, f networks, ‖V̂‖ of the
same, ‖r‖), zeros for the model-based controllers; the NN's goes on with the hidden layers σ̂ of
its four networks (:func:`ospnn.symbolic.problem.hidden_layer_columns`). p is the controller's parameter vector:
its gains, the trajectory and, for the model-based controllers, the model's dynamic
parameters π_model (:func:`controller_layout`; :mod:`ospnn.codegen.layout` says which
values are parameters and which are structure).

The plant is one RK4 step of the friction-inclusive forward dynamics at π_plant::

    plant_step(q, dq, tau, p) -> (q_next, dq_next)

and ``observe(q, t, p) -> (x, xd, e)`` gives the true end-effector position, the desired one and
the 6-D pose error, for logging. Each ``*_values`` function gives the numbers of one
configuration as ``{entry name: value}`` for the layout's :meth:`~ParameterLayout.pack`.

With ``reference="external"`` (``ospnn export --reference external``) the desired motion is an
input instead of the circle of the parameters: ``ctrl(q, dq, t, s, ref, p)``, ``ref`` as
:class:`ExternalReference` lays it out, and the layout loses its ``traj.*`` entries; the
simulation loop always uses the builtin circle. :func:`controller_monitor` gives the pose error
and J Jᵀ at q on the same parameter vector, for the exported step's singularity check.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ospnn.codegen.layout import (
    FUNCTION_OPTIONS,
    Entry,
    LoopStructure,
    ParameterLayout,
    ParametricFunction,
    dynamic_parameter_count,
    scalar,
    vector,
)
from ospnn.core.config import Config, ConfigError, NNConfig
from ospnn.symbolic.description import FrictionParameters
from ospnn.symbolic.friction import FrictionSymbols, friction_expression
from ospnn.symbolic.model import SymbolicModel
from ospnn.symbolic.problem import N_DIAG, NETWORKS, network_inputs, nn_initial_state, nn_layout
from ospnn.symbolic.trajectory import Circle, SymbolicCircle, circle

CONTROLLER_KINDS = ("id", "pdg", "nn", "zero")
"""For a redundant arm (more joints than task rows, nv > m) inverse dynamics and PD + gravity add
Nᵀ τ₀, the posture torque τ₀ = −K₀ (q − q_rest) − D₀ q̇ through the dynamically consistent
projector Nᵀ = I − Jᵀ J̄ᵀ of the model at π_model (Khatib 1987), and the NN controller, which
knows no model, adds (I − J⁺ J) τ₀, the kinematic projector; its networks keep task-space
outputs (m x m, m). For nv = m nothing is added and the Functions are today's."""


# ----------------------------------------------------------------------------- the model's dynamics at π


def _operational(model: SymbolicModel, q, dq, pi) -> dict[str, ca.SX]:
    """Mx, Bx, gx (eqs. 2-4) at (q, dq) for the dynamic parameters ``pi``."""
    f = model.functions
    return {"Mx": f["Mx_p"](q, pi), "Bx": f["Bx_p"](q, dq, pi), "gx": f["gx_p"](q, pi)}


# ----------------------------------------------------------------------------- trajectory


def trajectory_entries(ramped: bool) -> tuple[Entry, ...]:
    """The circle's parameters, in ``ctrl`` and ``observe``."""
    return (
        vector("traj.centre", 3, "m", "centre of the circle, base frame"),
        scalar("traj.radius", "m"),
        scalar("traj.period", "s", "one revolution at full speed"),
        *((scalar("traj.ramp_time", "s", "quintic ramp of the angular speed"),) if ramped else ()),
        vector("traj.a", 3, "", "first base vector of the plane (start direction)"),
        vector("traj.b", 3, "", "second base vector of the plane, orthonormal to a"),
        Entry("traj.R_des", (3, 3), "", "desired orientation, rotation matrix"),
    )


def _symbolic_circle(views: dict, ramped: bool) -> SymbolicCircle:
    return SymbolicCircle(centre=views["traj.centre"], radius=views["traj.radius"], period=views["traj.period"],
                          ramp_time=views["traj.ramp_time"] if ramped else None, a=views["traj.a"],
                          b=views["traj.b"], R_des=views["traj.R_des"])


def trajectory_values(c: Circle) -> dict[str, object]:
    """The values of :func:`trajectory_entries` for a circle."""
    return {"traj.centre": c.centre, "traj.radius": c.radius, "traj.period": c.period,
            **({"traj.ramp_time": c.ramp_time} if c.ramped else {}),
            "traj.a": c.a, "traj.b": c.b, "traj.R_des": c.R_des}


REFERENCES = ("builtin", "external")
"""Where the desired motion comes from: the circle of the parameters, or an input (export only)."""


@dataclass(frozen=True)
class ExternalReference:
    """The desired motion as one input ``ref`` of the controller (``reference="external"``).

    ``ref`` = [p_d (3, m), vec(R_d) (9, column-major rotation matrix), ẋ_d (m rows), ẍ_d (m
    rows)], m the task's rows: linear then angular velocity (m/s, rad/s) and acceleration
    (m/s², rad/s²) for the pose task, the linear rows alone for the position task (R_d unused).
    """

    ref: ca.SX
    p_d: ca.SX
    R_d: ca.SX
    xdot_d: ca.SX
    xddot_d: ca.SX

    @staticmethod
    def size(m: int) -> int:
        """Numbers in ``ref`` for m task rows."""
        return 12 + 2 * m

    @classmethod
    def symbols(cls, m: int) -> ExternalReference:
        """Symbols of the reference input for ``m`` task rows: ``ref`` and its views."""
        ref = ca.SX.sym("ref", cls.size(m))
        return cls(ref, ref[0:3], ca.reshape(ref[3:12], 3, 3), ref[12:12 + m], ref[12 + m:12 + 2 * m])


def _reference(kind: str, m: int) -> ExternalReference | None:
    if kind not in REFERENCES:
        raise ConfigError(f"unknown reference {kind!r} (known: {', '.join(REFERENCES)})")
    return ExternalReference.symbols(m) if kind == "external" else None


def _desired(views: dict, structure: LoopStructure, reference: ExternalReference | None):
    """The external reference, or the circle of the parameters."""
    return reference if reference is not None else _symbolic_circle(views, structure.ramped)


def _tracking(model: SymbolicModel, q, dq, t, traj: SymbolicCircle | ExternalReference):
    """e, ė, ẍd, ẋ, ẋd and J at (q, dq, t): the quantities every controller starts from, in the
    task's m rows (all six for the pose task, the position's three for the position task)."""
    f = model.functions
    if isinstance(traj, ExternalReference):
        m = model.task_dim
        e = f["pose_error"](q, traj.p_d, traj.R_d)[:m]
        J = f["J"](q)[:m, :]
        xdot = J @ dq
        return {"e": e, "e_dot": traj.xdot_d - xdot, "xdot": xdot, "xdot_d": traj.xdot_d,
                "xddot_d": traj.xddot_d, "J": J}
    p_d, v_d, a_d = circle(t, traj, ca)
    e = f["pose_error"](q, p_d, traj.R_des)
    J = f["J"](q)
    xdot_d = ca.vertcat(v_d, ca.DM.zeros(3))
    xddot_d = ca.vertcat(a_d, ca.DM.zeros(3))
    m = model.task_dim
    if m != 6:  # the position task: the linear rows
        e, J, xdot_d, xddot_d = e[:m], J[:m, :], xdot_d[:m], xddot_d[:m]
    xdot = J @ dq
    return {"e": e, "e_dot": xdot_d - xdot, "xdot": xdot, "xdot_d": xdot_d, "xddot_d": xddot_d, "J": J}


# ----------------------------------------------------------------------------- null-space posture


def redundant(model: SymbolicModel) -> bool:
    """More joints than task rows (nv > task_dim): the controllers add the posture term."""
    return model.nv > model.task_dim


def posture_entries(model: SymbolicModel) -> tuple[Entry, ...]:
    """K₀, D₀, q_rest of the posture term τ₀ = −K₀ (q − q_rest) − D₀ q̇; none for nv = task_dim
    (structure: the square robots' layouts are unchanged)."""
    if not redundant(model):
        return ()
    n = model.nv
    return (vector("posture.k0", n, "N m/rad", "null-space posture stiffness K₀ per joint"),
            vector("posture.d0", n, "N m s/rad", "null-space posture damping D₀ per joint"),
            vector("posture.q_rest", n, "rad", "rest posture"))


def _posture_torque(q, dq, v):
    """τ₀ = −K₀ (q − q_rest) − D₀ q̇."""
    return -v["posture.k0"] * (q - v["posture.q_rest"]) - v["posture.d0"] * dq


def kinematic_null_space_projector(J):
    """I − J⁺ J with J⁺ = Jᵀ (J Jᵀ)⁻¹ (symmetric, so it is also its transpose)."""
    n = J.shape[1]
    return ca.SX.eye(n) - J.T @ ca.solve(J @ J.T, J)


def _task_gains(gains, m: int) -> tuple[float, ...]:
    """The task's gains: all six per operational axis for the pose task, the first three
    (x, y, z) for the position task."""
    return tuple(gains)[:m]


def posture_values(config: Config, n: int) -> dict[str, object]:
    """The numbers of :func:`posture_entries` for ``n`` joints: a single K₀ or D₀ for every joint,
    q_rest empty for the trajectory's centre configuration."""
    p = config.controllers.posture
    out = {}
    for key, values in (("k0", p.k0), ("d0", p.d0)):
        if isinstance(values, float):
            values = (values,) * n
        if len(values) != n:
            raise ConfigError(f"'controllers.posture.{key}' needs one number or {n} (one per joint), "
                              f"got {list(values)!r}")
        out[f"posture.{key}"] = np.asarray(values, dtype=float)
    q_rest = p.q_rest or config.trajectory.centre_configuration
    if len(q_rest) != n:
        key = "controllers.posture.q_rest" if p.q_rest else "trajectory.centre_configuration"
        raise ConfigError(f"'{key}' needs {n} values (one per joint) for the rest posture, got {list(q_rest)!r}")
    out["posture.q_rest"] = np.asarray(q_rest, dtype=float)
    return out


def _config_dims(config: Config) -> tuple[int, int]:
    """(n, m) as the configuration gives them: the joints of ``trajectory.centre_configuration``
    (checked against the model by the scenario) and the task rows of ``model.task``."""
    return len(config.trajectory.centre_configuration), (6 if config.model.task == "pose" else 3)


# ----------------------------------------------------------------------------- controllers


def controller_layout(model: SymbolicModel, structure: LoopStructure, reference: str = "builtin") -> ParameterLayout:
    """The parameter layout of ``ctrl`` for ``structure.controller`` (no ``traj.*`` entries with
    an external reference)."""
    _reference(reference, model.task_dim)
    traj = trajectory_entries(structure.ramped) if reference == "builtin" else ()
    kind = structure.controller
    m = model.task_dim
    if kind in ("id", "pdg"):
        unit_p, unit_v = ("1/s^2", "1/s") if kind == "id" else ("N/m, N m/rad", "N s/m, N m s/rad")
        integral = (vector("ki", m, "N/(m s), N m/(rad s)", "integral gain per operational axis"),
                    scalar("dt", "s", "control period: the Euler step of ∫e")) if kind == "pdg" else ()
        entries = (vector("kp", m, unit_p, "stiffness per operational axis"),
                   vector("kv", m, unit_v, "damping per operational axis"), *integral,
                   vector("pi_model", dynamic_parameter_count(model), "kg, kg m, kg m^2",
                          "the model's dynamic parameters"),
                   *traj, *posture_entries(model))
    elif kind == "nn":
        entries = (vector("kv", m, "N s/m, N m s/rad"), vector("lam", m, "1/s", "Λ"),
                   vector("lam_i", m, "1/s^2", "Λi"), vector("F", len(NETWORKS), "", "F_M, F_B, F_g, F_f"),
                   vector("G", len(NETWORKS), "", "G_M, G_B, G_g, G_f"), scalar("kappa", "", "e-modification κ"),
                   scalar("dt", "s", "control period: the Euler step of ∫e and the weights"), *traj,
                   *posture_entries(model))
    elif kind == "zero":
        entries = ()
    else:
        raise ConfigError(f"unknown controller {kind!r} (known: {', '.join(CONTROLLER_KINDS)})")
    return ParameterLayout("ctrl", entries)


def _symbols(model: SymbolicModel, ns: int):
    n = model.nv
    return ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("t"), ca.SX.sym("s", ns)


def _function(q, dq, t, s, p, tau, s_next, diag, reference: ExternalReference | None = None) -> ca.Function:
    if reference is not None:
        return ca.Function("ctrl", [q, dq, t, s, reference.ref, p], [tau, s_next, diag],
                           ["q", "dq", "t", "s", "ref", "p"], ["tau", "s_next", "diag"], FUNCTION_OPTIONS)
    return ca.Function("ctrl", [q, dq, t, s, p], [tau, s_next, diag],
                       ["q", "dq", "t", "s", "p"], ["tau", "s_next", "diag"], FUNCTION_OPTIONS)


def _inverse_dynamics(model: SymbolicModel, structure: LoopStructure, layout: ParameterLayout,
                      reference: ExternalReference | None = None) -> ca.Function:
    """Operational-space inverse dynamics with the model at π_model, no friction compensation."""
    q, dq, t, s = _symbols(model, 1)
    p, v = layout.symbols()
    k = _tracking(model, q, dq, t, _desired(v, structure, reference))
    a_cmd = k["xddot_d"] + v["kv"] * k["e_dot"] + v["kp"] * k["e"]
    if redundant(model):
        # τ = Jᵀ Mx (a − J̇ q̇) + C q̇ + g + Nᵀ τ₀, i.e. Jᵀ (Mx a + μ + p) + Nᵀ (τ₀ + C q̇ + g) with μ of
        # the whole q̇: Bx ẋ (eq. 3') sees only the task-consistent velocity, so the self-motion's
        # Coriolis terms would reach the task, and Nᵀ g left out would pull the self-motion down.
        pi, J = v["pi_model"], k["J"]
        f = model.functions
        Jdot = f["Jdot"](q, dq)[: model.task_dim, :]
        tau = (J.T @ (f["Mx_p"](q, pi) @ (a_cmd - Jdot @ dq)) + f["rnea_p"](q, dq, ca.SX.zeros(model.nv), pi)
               + f["N_T_p"](q, pi) @ _posture_torque(q, dq, v))  # Nᵀ: the model's dynamically consistent projector
    else:
        op = _operational(model, q, dq, v["pi_model"])
        tau = k["J"].T @ (op["Mx"] @ a_cmd + op["Bx"] @ k["xdot"] + op["gx"])
    return _function(q, dq, t, s, p, tau, s, ca.SX.zeros(N_DIAG), reference)


def _pd_gravity(model: SymbolicModel, structure: LoopStructure, layout: ParameterLayout,
                reference: ExternalReference | None = None) -> ca.Function:
    """PD (PID with ki > 0) in the operational space plus the model's joint gravity:
    τ = Jᵀ(Kp e + Kv ė + Ki ∫e) + g(q; π_model); the state s is ∫e (m), Euler-integrated."""
    q, dq, t, s = _symbols(model, model.task_dim)
    p, v = layout.symbols()
    k = _tracking(model, q, dq, t, _desired(v, structure, reference))
    F = v["kp"] * k["e"] + v["kv"] * k["e_dot"] + v["ki"] * s
    tau = k["J"].T @ F + model.functions["g_p"](q, v["pi_model"])
    if redundant(model):  # + Nᵀ τ₀, the dynamically consistent projector of the model
        tau += model.functions["N_T_p"](q, v["pi_model"]) @ _posture_torque(q, dq, v)
    return _function(q, dq, t, s, p, tau, s + v["dt"] * k["e"], ca.SX.zeros(N_DIAG), reference)


def _sigmoid(x):
    return 1 / (1 + ca.exp(-x))


def _nn_adaptive(model: SymbolicModel, structure: LoopStructure, layout: ParameterLayout,
                 reference: ExternalReference | None = None) -> ca.Function:
    """The paper's NN controller (14)-(15) with weight laws (38)-(45); uses no model knowledge.

    It reads only q, q̇ (through the forward kinematics and Jacobian that every operational
    space controller needs to measure x and ẋ), the trajectory and its own weights.
    """
    n, m_task = model.nv, model.task_dim
    nl = nn_layout(n, NNConfig(hidden=structure.hidden, friction_input=structure.friction_input), m_task)
    sl = nl.slices()
    q, dq, t, s = _symbols(model, sl["size"])
    p, v = layout.symbols()
    k = _tracking(model, q, dq, t, _desired(v, structure, reference))
    lam, lam_i, kv, kappa = v["lam"], v["lam_i"], v["kv"], v["kappa"]
    eint = s[sl["eint"]]
    e, e_dot = k["e"], k["e_dot"]
    r = e_dot + lam * e + lam_i * eint                         # (15)
    xdot_r = k["xdot_d"] + lam * e + lam_i * eint
    xddot_r = k["xddot_d"] + lam * e_dot + lam_i * e
    r_norm = ca.sqrt(ca.sumsqr(r) + 1e-30)  # smooth at r = 0, equal to ‖r‖ to 1e-15
    signals = {"q": q, "dq": dq}
    z = {net: ca.vertcat(ca.DM.ones(1), *(signals[x] for x in names))
         for net, names in network_inputs(structure.friction_input).items()}
    # what each network multiplies: M̂x ẍr, B̂x ẋr, ĝx, f̂x
    regressor = {"M": ca.vec(r @ xddot_r.T), "B": ca.vec(r @ xdot_r.T), "g": r, "f": r}

    F = kv * r
    ds_parts = [e]
    diag_w, diag_v, hidden_layers = [], [], []
    for idx, net in enumerate(NETWORKS):
        kh, l, m = nl.hidden[idx], nl.inputs[idx], nl.outputs[idx]
        W = ca.reshape(s[sl[f"W_{net}"]], kh, m)
        V = ca.reshape(s[sl[f"V_{net}"]], l, kh)
        sigma = _sigmoid(V.T @ z[net])                        # hidden layer, (18)-(20)
        sigma_prime = sigma * (1 - sigma)
        y = W.T @ sigma
        if net == "M":
            F += ca.reshape(y, m_task, m_task) @ xddot_r
        elif net == "B":
            F += ca.reshape(y, m_task, m_task) @ xdot_r
        else:
            F += y
        Fg, Gg = v["F"][idx], v["G"][idx]
        dW = Fg * (sigma @ regressor[net].T - kappa * r_norm * W)                  # (38) (40) (42) (44)
        dV = Gg * (z[net] @ (sigma_prime * (W @ regressor[net])).T - kappa * r_norm * V)  # (39) (41) (43) (45)
        ds_parts += [ca.vec(dW), ca.vec(dV)]
        diag_w.append(ca.norm_fro(W))
        diag_v.append(ca.norm_fro(V))
        hidden_layers.append(sigma)
    tau = k["J"].T @ F
    if redundant(model):  # + (I − J⁺ J) τ₀: the kinematic projector, since the NN knows no model
        tau += kinematic_null_space_projector(k["J"]) @ _posture_torque(q, dq, v)
    s_next = s + v["dt"] * ca.vertcat(*ds_parts)
    diag = ca.vertcat(*diag_w, *diag_v, ca.norm_2(r), *hidden_layers)
    return _function(q, dq, t, s, p, tau, s_next, diag, reference)


def _zero_torque(model: SymbolicModel, structure: LoopStructure, layout: ParameterLayout,
                 reference: ExternalReference | None = None) -> ca.Function:
    """τ = 0: the free plant, for conservation checks."""
    q, dq, t, s = _symbols(model, 1)
    p, _ = layout.symbols()
    return _function(q, dq, t, s, p, ca.SX.zeros(model.nv), s, ca.SX.zeros(N_DIAG), reference)


_BUILDERS = {"id": _inverse_dynamics, "pdg": _pd_gravity, "nn": _nn_adaptive, "zero": _zero_torque}


def controller_function(model: SymbolicModel, structure: LoopStructure, reference: str = "builtin") -> ParametricFunction:
    """``ctrl(q, dq, t, s, p)`` of ``structure.controller`` ('id', 'pdg', 'nn' or 'zero');
    ``ctrl(q, dq, t, s, ref, p)`` with ``reference="external"`` (:class:`ExternalReference`)."""
    layout = controller_layout(model, structure, reference)
    ref = _reference(reference, model.task_dim)
    return ParametricFunction(_BUILDERS[structure.controller](model, structure, layout, ref), layout)


def controller_monitor(model: SymbolicModel, structure: LoopStructure, reference: str = "builtin") -> ParametricFunction:
    """``monitor(q, t, p) -> (e, gram)`` on ``ctrl``'s parameter vector (``monitor(q, t, ref, p)``
    with an external reference): the 6-D pose error xd − x at q (m, rad), as ``observe`` gives
    it, and J Jᵀ of the task's rows of J (m x m), whose eigenvalues give cond(J) for the
    exported step's singularity check."""
    layout = controller_layout(model, structure, reference)
    ref = _reference(reference, model.task_dim)
    q, t = ca.SX.sym("q", model.nv), ca.SX.sym("t")
    p, v = layout.symbols()
    f = model.functions
    if ref is None:
        traj = _symbolic_circle(v, structure.ramped)
        e = f["pose_error"](q, circle(t, traj, ca)[0], traj.R_des)
    else:
        e = f["pose_error"](q, ref.p_d, ref.R_d)
    J = f["J"](q)[:model.task_dim, :]
    inputs, names = ([q, t, p], ["q", "t", "p"]) if ref is None else ([q, t, ref.ref, p], ["q", "t", "ref", "p"])
    monitor = ca.Function("monitor", inputs, [e, J @ J.T], names, ["e", "gram"], FUNCTION_OPTIONS)
    return ParametricFunction(monitor, layout)


def controller_values(controller: str, config: Config, traj: Circle, pi_model) -> dict[str, object]:
    """The numbers of :func:`controller_layout` for ``config`` (``pi_model``: π of the model)."""
    c = config.controllers
    n, m = _config_dims(config)
    posture = posture_values(config, n) if n > m else {}
    if controller == "id":
        return {"kp": _task_gains(c.id.kp, m), "kv": _task_gains(c.id.kv, m), "pi_model": pi_model,
                **trajectory_values(traj), **posture}
    if controller == "pdg":
        return {"kp": _task_gains(c.pdg.kp, m), "kv": _task_gains(c.pdg.kv, m), "ki": _task_gains(c.pdg.ki, m),
                "dt": 1.0 / config.simulation.control_rate, "pi_model": pi_model, **trajectory_values(traj),
                **posture}
    if controller == "nn":
        nn = c.nn
        return {"kv": _task_gains(nn.kv, m), "lam": _task_gains(nn.lam, m),
                "lam_i": _task_gains(nn.lam_i, m), "F": nn.F, "G": nn.G, "kappa": nn.kappa,
                "dt": 1.0 / config.simulation.control_rate, **trajectory_values(traj), **posture}
    if controller == "zero":
        return {}
    raise ConfigError(f"unknown controller {controller!r} (known: {', '.join(CONTROLLER_KINDS)})")


def controller_initial_state(controller: str, n: int, config: Config) -> np.ndarray:
    """s0: the NN's zero integral and seeded weights (:func:`~ospnn.symbolic.problem.nn_initial_state`);
    PD + gravity's zero integral ∫e (m); one unused zero for the controllers without state."""
    m = _config_dims(config)[1]
    if controller == "nn":
        return nn_initial_state(n, config.controllers.nn, m)
    return np.zeros(m) if controller == "pdg" else np.zeros(1)


# ----------------------------------------------------------------------------- plant and observation


def plant_layout(model: SymbolicModel, structure: LoopStructure) -> ParameterLayout:
    """The parameter layout of ``plant_step``: the RK4 step, the friction values, π_plant."""
    n = model.nv
    friction = ()
    if structure.friction:
        friction = (vector("friction.viscous", n, "N m s/rad"), vector("friction.coulomb_pos", n, "N m"),
                    vector("friction.coulomb_neg", n, "N m", "magnitude"),
                    vector("friction.stiction_pos", n, "N m"),
                    vector("friction.stiction_neg", n, "N m", "magnitude"),
                    scalar("friction.decay", "s^2/rad^2", "Stribeck: exp(-decay dq^2)"),
                    *(() if structure.exact_sign else
                      (scalar("friction.sign_smoothing_velocity", "rad/s", "sgn(v) = tanh(v / this)"),)))
    return ParameterLayout("plant_step", (
        scalar("h", "s", "RK4 step: control period / substeps"), *friction,
        vector("pi_plant", dynamic_parameter_count(model), "kg, kg m, kg m^2", "the plant's dynamic parameters"),
    ))


def plant_step(model: SymbolicModel, structure: LoopStructure) -> ParametricFunction:
    """One classical RK4 step of length h of q̈ = aba(q, q̇, τ − τf(q̇); π_plant), τ held."""
    n = model.nv
    layout = plant_layout(model, structure)
    q, dq, tau = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("tau", n)
    p, v = layout.symbols()
    h, pi = v["h"], v["pi_plant"]
    aba = model.functions["aba_p"]
    if structure.friction:
        symbols = FrictionSymbols(
            viscous=v["friction.viscous"], coulomb_pos=v["friction.coulomb_pos"],
            coulomb_neg=v["friction.coulomb_neg"], stiction_pos=v["friction.stiction_pos"],
            stiction_neg=v["friction.stiction_neg"], decay=v["friction.decay"],
            sign_smoothing_velocity=None if structure.exact_sign else v["friction.sign_smoothing_velocity"])

        def rate(x, w):
            return w, aba(x, w, tau - friction_expression(w, symbols), pi)
    else:
        def rate(x, w):
            return w, aba(x, w, tau, pi)

    k1q, k1v = rate(q, dq)
    k2q, k2v = rate(q + h / 2 * k1q, dq + h / 2 * k1v)
    k3q, k3v = rate(q + h / 2 * k2q, dq + h / 2 * k2v)
    k4q, k4v = rate(q + h * k3q, dq + h * k3v)
    q_next = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
    dq_next = dq + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    f = ca.Function("plant_step", [q, dq, tau, p], [q_next, dq_next], ["q", "dq", "tau", "p"], ["q_next", "dq_next"],
                    FUNCTION_OPTIONS)
    return ParametricFunction(f, layout)


def plant_values(structure: LoopStructure, config: Config, friction: FrictionParameters, pi_plant,
                 substeps: int) -> dict[str, object]:
    """The numbers of :func:`plant_layout`: h = control period / ``substeps``, ``friction`` (joint
    side, as :func:`ospnn.symbolic.friction.friction_values` gives them) and π_plant."""
    sim = config.simulation
    values: dict[str, object] = {"h": 1.0 / sim.control_rate / substeps, "pi_plant": pi_plant}
    if structure.friction:
        values.update({
            "friction.viscous": friction.viscous, "friction.coulomb_pos": friction.coulomb_pos,
            "friction.coulomb_neg": friction.coulomb_neg, "friction.stiction_pos": friction.stiction_pos,
            "friction.stiction_neg": friction.stiction_neg, "friction.decay": friction.decay,
        })
        if not structure.exact_sign:
            values["friction.sign_smoothing_velocity"] = friction.sign_smoothing_velocity
    return values


def observe_layout(structure: LoopStructure) -> ParameterLayout:
    """The parameter layout of ``observe``: the trajectory."""
    return ParameterLayout("observe", trajectory_entries(structure.ramped))


def observe(model: SymbolicModel, structure: LoopStructure) -> ParametricFunction:
    """The loop's observation Function ``observe(q, t, p) -> (x, xd, e)``: the true position (m),
    the desired position (m) and the pose error (m, rad)."""
    layout = observe_layout(structure)
    q, t = ca.SX.sym("q", model.nv), ca.SX.sym("t")
    p, v = layout.symbols()
    traj = _symbolic_circle(v, structure.ramped)
    p_d, _, _ = circle(t, traj, ca)
    x = model.functions["fk"](q)[0:3, 3]
    e = model.functions["pose_error"](q, p_d, traj.R_des)
    f = ca.Function("observe", [q, t, p], [x, p_d, e], ["q", "t", "p"], ["x", "xd", "e"], FUNCTION_OPTIONS)
    return ParametricFunction(f, layout)


def observe_values(traj: Circle) -> dict[str, object]:
    """The numbers of :func:`observe_layout`."""
    return trajectory_values(traj)
