"""The symbolic robot model: Pinocchio's algorithms on CasADi SX, cached, with numpy accessors.

``load_model`` runs the pipeline URDF -> :class:`~ospnn.symbolic.description.RobotDescription` ->
native ``ospnn-derive`` (Pinocchio on SX, cached by content) -> friction and operational-space
expressions -> :class:`SymbolicModel`, whose methods return numpy arrays and whose
``functions`` mapping holds the CasADi Functions for code generation.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Mapping

import casadi as ca
import numpy as np

from ospnn.core import progress
from ospnn.core.cache import building_entry, cache_root, content_key, single_builder, verify_manifest, write_manifest
from ospnn.core.config import Config, ModelConfig
from ospnn.core.errors import OspnnError
from ospnn.symbolic import native
from ospnn.symbolic.description import ModelError, RobotDescription, load_description
from ospnn.symbolic.friction import friction_expression
from ospnn.symbolic.operational import operational_terms, pose_error

PARAMETRIC_BY_NATIVE = ("M_p", "C_p", "g_p", "rnea_p", "aba_p")
"""The joint-space Functions with the dynamic parameters pi as their last input: ``M_p(q, pi)``,
``C_p(q, dq, pi)``, ``g_p(q, pi)``, ``rnea_p(q, dq, ddq, pi)``, ``aba_p(q, dq, tau, pi)``.
pi has 10 numbers per body (Pinocchio's ``Inertia.toDynamicParameters()`` order, about the
joint frame) then the nv armatures: layout in :mod:`ospnn.symbolic.dynamic_parameters`."""
DERIVED_BY_NATIVE = ("M", "C", "g", "rnea", "aba", "fk", "J", "Jdot", *PARAMETRIC_BY_NATIVE)
DERIVATION_VERSION = 2  # bump when the meaning of a cached entry changes
OPERATIONAL_FUNCTIONS = ("Mx", "Bx", "gx", "fx", "Mx_dot", "Jbar", "N_T")
"""The operational-space Functions, eqs. (2)-(5), with the dynamically consistent inverse J̄ and
the null-space projector Nᵀ (:mod:`ospnn.symbolic.operational`), of the task's rows of J
(``model.task``: 6 for the pose, 3 for the position): they exist when the robot has at least as
many joints as task rows (nv >= task_dim); for nv = task_dim, J̄ = J⁻¹ and Nᵀ = 0."""
PARAMETRIC_OPERATIONAL_FUNCTIONS = ("Mx_p", "Bx_p", "gx_p")
"""Mx, Bx, gx of the dynamic parameters pi (last input), for the model-based controllers that
use the model's parameters; like :data:`OPERATIONAL_FUNCTIONS`, only for nv >= task_dim."""
PARAMETRIC_NULL_SPACE_FUNCTIONS = ("N_T_p",)
"""Nᵀ = I − Jᵀ J̄ᵀ of the dynamic parameters pi: the projector of the posture term of inverse
dynamics and PD + gravity on redundant arms (:mod:`ospnn.codegen.controllers`); like
:data:`OPERATIONAL_FUNCTIONS`, only for nv >= task_dim (zero for nv = task_dim)."""


class ModelInputError(OspnnError, ValueError):
    """A numeric input (configuration, velocity, torque, ...) has the wrong shape or is not finite."""


class OperationalSpaceError(ModelError, KeyError):
    """The robot has no operational-space terms, and the controllers cannot run it: they need at
    least as many joints as task rows (nv >= task_dim, J of full row rank;
    :func:`require_operational_space`).

    Also a ``KeyError``, so ``model.functions.get("Mx")`` and ``"Mx" in model.functions`` keep
    the mapping protocol (None, False) for such a robot.
    """

    def __init__(self, description: RobotDescription, needs: str, required: str | None = None):
        m = description.task_dim
        required = required or (f"at least {m} (nv >= {m}), since Mx, Bx, gx, fx invert J M⁻¹ Jᵀ "
                                 f"of the {m} x nv task Jacobian")
        self.robot, self.nv, self.required = description.name, description.nv, required
        super().__init__(
            f"robot {description.name!r} ({description.urdf_path}) has {description.nv} joints; "
            f"{needs} {self.required}"
        )

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class SingularPoseError(OspnnError, ValueError):
    """The Jacobian is (near) singular at the requested configuration."""

    def __init__(self, q: np.ndarray, condition: float, limit: float):
        self.q = np.asarray(q)
        self.condition = condition
        super().__init__(
            f"the Jacobian is near-singular at q = {np.array2string(self.q, precision=6)} rad: "
            f"cond(J) = {condition:.3g} exceeds the limit {limit:.3g} "
            "(model.max_jacobian_condition)"
        )


@dataclass(frozen=True)
class SymbolicModel:
    """CasADi Functions of a robot's dynamics with numpy accessors (SI units throughout).

    Joint quantities have shape (nv,) (rad, rad/s, N m); operational quantities shape (6,):
    the end-effector origin's position/velocity (m, m/s) then orientation/angular velocity
    (rad, rad/s) in base axes; operational forces F are (N, N, N, N m, N m, N m).
    The operational-space terms (:data:`OPERATIONAL_FUNCTIONS`) exist for nv >= 6 (for nv > 6
    the redundant forms of Khatib 1987, :mod:`ospnn.symbolic.operational`); for fewer joints
    their accessors and ``functions`` lookups raise :class:`OperationalSpaceError`.

    ``functions`` also holds the parametric forms (:data:`PARAMETRIC_BY_NATIVE`,
    :data:`PARAMETRIC_OPERATIONAL_FUNCTIONS`): the same Functions with the dynamic parameters
    pi, shape (10 (njoints − 1) + nv,), as their last input, for a plant and a model that
    differ at run time; at the robot's nominal pi they equal the nominal ones.
    """

    description: RobotDescription
    functions: Mapping[str, ca.Function]
    max_jacobian_condition: float
    info: dict = field(default_factory=dict)

    # -- joint space ---------------------------------------------------------------------
    def M(self, q) -> np.ndarray:
        """Joint-space inertia M(q), armature included (kg m^2), shape (nv, nv)."""
        return self._call("M", self._q(q))

    def C(self, q, dq) -> np.ndarray:
        """Coriolis/centrifugal matrix C(q, dq) (Christoffel form, Ṁ = C + Cᵀ), shape (nv, nv)."""
        return self._call("C", self._q(q), self._v("dq", dq))

    def g(self, q) -> np.ndarray:
        """Gravity torque g(q) (N m), shape (nv,): the torque that holds the arm still."""
        return self._call("g", self._q(q))

    def rnea(self, q, dq, ddq) -> np.ndarray:
        """Inverse dynamics M ddq + C dq + g (N m), shape (nv,), friction excluded."""
        return self._call("rnea", self._q(q), self._v("dq", dq), self._v("ddq", ddq))

    def aba(self, q, dq, tau) -> np.ndarray:
        """Rigid-body forward dynamics M⁻¹(tau − C dq − g) (rad/s^2), shape (nv,), no friction."""
        return self._call("aba", self._q(q), self._v("dq", dq), self._v("tau", tau))

    def forward_dynamics(self, q, dq, tau) -> np.ndarray:
        """Plant acceleration with friction: aba(q, dq, tau − tau_f(dq)) (rad/s^2), shape (nv,)."""
        return self._call("forward_dynamics", self._q(q), self._v("dq", dq), self._v("tau", tau))

    def tau_f(self, dq) -> np.ndarray:
        """Joint friction torque, eq. (6) (N m), shape (nv,)."""
        return self._call("tau_f", self._v("dq", dq))

    # -- kinematics ----------------------------------------------------------------------
    def fk(self, q) -> np.ndarray:
        """End-effector pose in the base frame, 4x4 homogeneous matrix (m)."""
        return self._call("fk", self._q(q))

    def J(self, q) -> np.ndarray:
        """Geometric Jacobian (LOCAL_WORLD_ALIGNED), shape (6, nv): rows v (m/s), ω (rad/s)."""
        return self._call("J", self._q(q))

    def Jdot(self, q, dq) -> np.ndarray:
        """Time derivative of J along dq, shape (6, nv)."""
        return self._call("Jdot", self._q(q), self._v("dq", dq))

    def jacobian_condition(self, q) -> float:
        """cond of the task's J (:meth:`task_jacobian`; all of J for the pose task) in the 2-norm
        (largest over smallest singular value, also for a wide J); inf where it is singular."""
        return float(np.linalg.cond(self.task_jacobian(q)))

    # -- operational space ---------------------------------------------------------------
    def Mx(self, q) -> np.ndarray:
        """Operational inertia Mx = J⁻ᵀ M J⁻¹, eq. (2), shape (m, m), m = task_dim; J⁻¹ is J̄ for nv > m."""
        return self._call("Mx", self._q_regular(q))

    def Bx(self, q, dq) -> np.ndarray:
        """Operational Coriolis matrix Bx = [J⁻ᵀ C − Mx J̇] J⁻¹, eq. (3), shape (m, m)."""
        return self._call("Bx", self._q_regular(q), self._v("dq", dq))

    def gx(self, q) -> np.ndarray:
        """Operational gravity gx = J⁻ᵀ g, eq. (4), shape (m,)."""
        return self._call("gx", self._q_regular(q))

    def fx(self, q, dq) -> np.ndarray:
        """Operational friction fx = J⁻ᵀ tau_f(dq), eq. (5), shape (m,)."""
        return self._call("fx", self._q_regular(q), self._v("dq", dq))

    def Mx_dot(self, q, dq) -> np.ndarray:
        """Ṁx along dq, shape (m, m)."""
        return self._call("Mx_dot", self._q_regular(q), self._v("dq", dq))

    def Jbar(self, q) -> np.ndarray:
        """Dynamically consistent inverse J̄ = M⁻¹ Jᵀ Mx, shape (nv, m) (J⁻¹ for nv = m)."""
        return self._call("Jbar", self._q_regular(q))

    def N_T(self, q) -> np.ndarray:
        """Null-space projector Nᵀ = I − Jᵀ J̄ᵀ, shape (nv, nv) (zero for nv = m)."""
        return self._call("N_T", self._q_regular(q))

    def pose_error(self, q, p_des, R_des) -> np.ndarray:
        """e = [p_d − p; log(R_d Rᵀ)] (m, rad), shape (6,)."""
        R_des = np.asarray(R_des, dtype=float)
        if R_des.shape != (3, 3) or not np.all(np.isfinite(R_des)):
            raise ModelInputError(f"R_des must be a finite 3x3 rotation matrix, got {R_des!r}")
        return self._call("pose_error", self._q(q), self._vector("p_des", p_des, 3), R_des)

    # -- helpers -------------------------------------------------------------------------
    @property
    def nv(self) -> int:
        """Number of joints (the velocity vector's size)."""
        return self.description.nv

    @property
    def task(self) -> str:
        """``model.task``: ``pose`` (6-D) or ``position`` (3-D)."""
        return self.description.task

    @property
    def task_dim(self) -> int:
        """Rows of the operational space: 6 (pose task) or 3 (position task)."""
        return self.description.task_dim

    def task_jacobian(self, q) -> np.ndarray:
        """The task's rows of J, shape (task_dim, nv): all six for ``pose``, the linear rows
        (frame origin velocity, m/s) for ``position``."""
        return self.J(q)[: self.task_dim]

    def require_operational_space(self, needs: str = "the operational-space controllers need") -> None:
        """Raise :class:`OperationalSpaceError` unless the controllers can run the robot: at least
        as many joints as task rows (nv >= task_dim; for nv > task_dim with the null-space
        posture term, :mod:`ospnn.codegen.controllers`).

        ``needs`` says what needs the terms, for the message ("the scenario needs").
        """
        require_operational_space(self.description, needs)

    def instruction_counts(self) -> dict[str, int]:
        """SX instruction count of each Function (a measure of expression size)."""
        return {name: int(f.n_instructions()) for name, f in self.functions.items()}

    def _call(self, name: str, *args) -> np.ndarray:
        out = self.functions[name](*args)
        out = np.array(out, dtype=float)
        return out[:, 0] if out.ndim == 2 and out.shape[1] == 1 else out

    @staticmethod
    def _vector(name: str, value, n: int) -> np.ndarray:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ModelInputError(f"{name} must be a vector of {n} numbers, got {value!r}") from None
        if arr.shape != (n,):
            raise ModelInputError(f"{name} must have shape ({n},), got shape {arr.shape}: {value!r}")
        if not np.all(np.isfinite(arr)):
            raise ModelInputError(f"{name} must be finite, got {arr!r}")
        return arr

    def _q(self, q) -> np.ndarray:
        return self._vector("q", q, self.description.nq)

    def _v(self, name: str, v) -> np.ndarray:
        return self._vector(name, v, self.description.nv)

    def _q_regular(self, q) -> np.ndarray:
        q = self._q(q)
        cond = self.jacobian_condition(q)
        if not cond <= self.max_jacobian_condition:
            raise SingularPoseError(q, cond, self.max_jacobian_condition)
        return q


def load_model(
    robot: str | Path | None = None,
    *,
    frame: str | None = None,
    config: Config | None = None,
) -> SymbolicModel:
    """Load a robot (shipped name such as ``"puma560"`` or a URDF path) as a :class:`SymbolicModel`.

    ``robot`` and ``frame`` override ``config.model``; friction comes from ``config.friction``.
    The first call for a given URDF, frame and armature builds the native component (once per
    installation) and runs it; later calls load the cached Functions.
    """
    config = config or Config()
    model_cfg: ModelConfig = config.model
    description = load_description(
        robot if robot is not None else model_cfg.robot,
        frame if frame is not None else model_cfg.frame,
        config.friction,
        locked_joints=model_cfg.locked_joints,
        task=model_cfg.task,
        drives=model_cfg.drives,
    )
    t0 = time.perf_counter()
    base, cache_status, entry = _joint_space_functions(description)
    t_load = time.perf_counter() - t0
    t1 = time.perf_counter()
    functions = dict(base)
    functions.update(_derived_functions(description, base))
    t_build = time.perf_counter() - t1
    info = {
        "cache": cache_status,
        "cache_entry": str(entry),
        "joint_space_seconds": t_load,
        "operational_build_seconds": t_build,
    }
    return SymbolicModel(
        description=description,
        functions=_Functions(functions, description),
        max_jacobian_condition=model_cfg.max_jacobian_condition,
        info=info,
    )


def require_operational_space(description: RobotDescription,
                              needs: str = "the operational-space controllers need") -> None:
    """Raise :class:`OperationalSpaceError` unless ``description`` has at least as many joints as
    task rows (nv >= task_dim: 6 for the pose task, 3 for the position task); redundant arms
    (nv > task_dim) are controlled with a null-space posture term.

    Needs only the description (a URDF parse, milliseconds), so a command can refuse a robot
    before deriving or simulating anything.
    """
    m = description.task_dim
    if description.nv < m:
        raise OperationalSpaceError(
            description, needs,
            f"at least {m} for the {description.task} task (model.task = {description.task!r}: "
            f"{m} task rows, nv = {description.nv} < {m})"
            + ("; model.task = 'position' needs 3" if description.task == "pose" and description.nv >= 3 else ""),
        )


class _Functions(Mapping):
    """Read-only ``name -> casadi.Function`` mapping; looking up an operational-space term of a
    robot that has none raises :class:`OperationalSpaceError` naming the robot and its nv."""

    def __init__(self, functions: dict[str, ca.Function], description: RobotDescription):
        self._functions = dict(functions)
        self._description = description

    def __getitem__(self, name: str) -> ca.Function:
        try:
            return self._functions[name]
        except KeyError:
            if name in OPERATIONAL_FUNCTIONS or name in PARAMETRIC_OPERATIONAL_FUNCTIONS + PARAMETRIC_NULL_SPACE_FUNCTIONS:
                raise OperationalSpaceError(
                    self._description, f"the operational-space term {name} needs"
                ) from None
            raise

    def __contains__(self, name: object) -> bool:
        return name in self._functions

    def __iter__(self) -> Iterator[str]:
        return iter(self._functions)

    def __len__(self) -> int:
        return len(self._functions)

    def __repr__(self) -> str:
        return f"<functions of {self._description.name}: {', '.join(self._functions)}>"


def _joint_space_functions(description: RobotDescription):
    """Pinocchio's algorithms on SX, from the cache or from a fresh native run."""
    tc = native.toolchain()
    key = content_key(
        "derived", DERIVATION_VERSION, description.urdf_text, description.frame,
        description.armature.tolist(), native.build_key(tc),
        *((("locked", list(description.locked_joints)),) if description.locked_joints else ()),
    )
    entry = cache_root() / "derived" / key
    status = "hit"
    if verify_manifest(entry) is None:
        if entry.exists():
            progress.report(f"cache entry {entry} is corrupt or incomplete: rebuilding it")
        with single_builder(entry, f"the derivation of {description.name}") as needed:
            if needed:
                status = "miss"
                with progress.step(f"deriving {description.name} with Pinocchio on CasADi SX"):
                    with building_entry(entry) as tmp:
                        urdf_copy = tmp / "robot.urdf"
                        urdf_copy.write_text(description.urdf_text)
                        locks = {"locked_joints": description.locked_joints} if description.locked_joints else {}
                        native.run_derive(urdf_copy, description.frame, description.armature.tolist(), tmp,
                                          **locks)
                        missing = [n for n in DERIVED_BY_NATIVE if not (tmp / f"{n}.casadi").is_file()]
                        if missing:
                            raise native.NativeBuildError(f"ospnn-derive wrote no {', '.join(missing)}")
                        write_manifest(tmp, {"robot": description.name, "frame": description.frame})
    try:
        return {n: ca.Function.load(str(entry / f"{n}.casadi")) for n in DERIVED_BY_NATIVE}, status, entry
    except RuntimeError as exc:
        raise native.NativeBuildError(f"cannot load the cached Functions in {entry}: {exc}") from exc


def _derived_functions(description: RobotDescription, base: dict) -> dict[str, ca.Function]:
    """Friction, friction-inclusive forward dynamics and the operational-space terms, nominal
    and (``Mx_p``, ``Bx_p``, ``gx_p``) of the dynamic parameters pi."""
    nv = description.nv
    q = ca.SX.sym("q", description.nq)
    dq = ca.SX.sym("dq", nv)
    tau = ca.SX.sym("tau", nv)
    tau_f = friction_expression(dq, description.friction)
    M, C, g = base["M"](q), base["C"](q, dq), base["g"](q)
    J, Jdot = base["J"](q), base["Jdot"](q, dq)
    m = description.task_dim  # the task's rows of J: all six (pose) or the linear three (position)
    J_task, Jdot_task = J[:m, :], Jdot[:m, :]
    out = {
        "tau_f": ca.Function("tau_f", [dq], [tau_f], ["dq"], ["tau_f"]),
        "forward_dynamics": ca.Function(
            "forward_dynamics", [q, dq, tau], [base["aba"](q, dq, tau - tau_f)],
            ["q", "dq", "tau"], ["ddq"],
        ),
    }
    p_des = ca.SX.sym("p_des", 3)
    R_des = ca.SX.sym("R_des", 3, 3)
    out["pose_error"] = ca.Function(
        "pose_error", [q, p_des, R_des], [pose_error(base["fk"](q), p_des, R_des)],
        ["q", "p_des", "R_des"], ["e"],
    )
    if nv >= m:
        terms = operational_terms(q, dq, M, C, g, J_task, Jdot_task, tau_f)
        out["Mx"] = ca.Function("Mx", [q], [terms["Mx"]], ["q"], ["Mx"])
        out["Bx"] = ca.Function("Bx", [q, dq], [terms["Bx"]], ["q", "dq"], ["Bx"])
        out["gx"] = ca.Function("gx", [q], [terms["gx"]], ["q"], ["gx"])
        out["fx"] = ca.Function("fx", [q, dq], [terms["fx"]], ["q", "dq"], ["fx"])
        out["Mx_dot"] = ca.Function("Mx_dot", [q, dq], [terms["Mx_dot"]], ["q", "dq"], ["Mx_dot"])
        out["Jbar"] = ca.Function("Jbar", [q], [terms["Jbar"]], ["q"], ["Jbar"])
        out["N_T"] = ca.Function("N_T", [q], [terms["N_T"]], ["q"], ["N_T"])
        # The same terms (same operational_terms) of the parametric M_p, C_p, g_p.
        pi = ca.SX.sym("pi", base["g_p"].size1_in(1))
        terms_p = operational_terms(
            q, dq, base["M_p"](q, pi), base["C_p"](q, dq, pi), base["g_p"](q, pi), J_task, Jdot_task, tau_f
        )
        out["Mx_p"] = ca.Function("Mx_p", [q, pi], [terms_p["Mx"]], ["q", "pi"], ["Mx"])
        out["Bx_p"] = ca.Function("Bx_p", [q, dq, pi], [terms_p["Bx"]], ["q", "dq", "pi"], ["Bx"])
        out["gx_p"] = ca.Function("gx_p", [q, pi], [terms_p["gx"]], ["q", "pi"], ["gx"])
        out["N_T_p"] = ca.Function("N_T_p", [q, pi], [terms_p["N_T"]], ["q", "pi"], ["N_T"])
    return out
