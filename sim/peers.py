"""Timing peers of ``ospnn bench``: another simulator running the same closed loop.

MuJoCo (PyPI ``mujoco``, the optional extra ``ospnn[peers]``) loads the same URDF and runs the
same operational-space inverse-dynamics controller, written in Python on MuJoCo's own
quantities (end-effector Jacobian and its time derivative, mass matrix, bias forces), with
MuJoCo's RK4 at the same step and the torque held over the control period. ``mujoco`` is
imported only when the peer runs, so ospnn works without it.

MuJoCo refuses the published PUMA 560 inertias as they stand, so its model differs slightly
(see :func:`mujoco_urdf`): it is a timing peer, not a dynamics oracle. Its tracking error is
measured so that the timing compares a loop that does the same work.
"""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ospnn.core.config import Config
from ospnn.core.errors import OspnnError
from ospnn.sim.scenario import Scenario
from ospnn.symbolic.description import RobotDescription
from ospnn.symbolic.trajectory import circle

PEER_MIN_MASS = 1e-3
"""Mass (kg) given to a moving link whose URDF mass is zero: MuJoCo refuses massless moving bodies."""

MUJOCO_NOTE = (
    "MuJoCo's PUMA is balanced (compiler balanceinertia: link 3's diagonal inertia, which violates the "
    "triangle inequality, is averaged; link 1's zero mass and zero principal moments are raised), so it "
    "is not the exact published inertias: a timing peer, not a dynamics oracle"
)


class PeerUnavailable(OspnnError, RuntimeError):
    """The peer's package is not installed (``pip install 'ospnn[peers]'``)."""


class PeerError(OspnnError, RuntimeError):
    """The peer cannot load the robot or its run stopped (non-finite state)."""


@dataclass(frozen=True)
class MujocoRun:
    """One measured run of the MuJoCo peer."""

    us_per_period: float
    """Wall time per control period (µs): the Python controller plus ``substeps`` RK4 steps, best of the repeats."""
    seconds_simulated: float
    """Simulated time of each run (s)."""
    max_position_error_mm: float
    """Largest end-effector position error ‖xd − x‖ over the run (mm)."""
    mass_matrix_rel_difference: float
    """max |M_mujoco − M_pinocchio| / max |M_pinocchio| at the initial configuration (dimensionless):
    how far the balanced model is from the published one."""
    version: str
    """``mujoco.__version__``."""


def _import_mujoco():
    try:
        import mujoco
    except ImportError as exc:
        raise PeerUnavailable("mujoco is not installed (pip install 'ospnn[peers]')") from exc
    return mujoco


def mujoco_urdf(d: RobotDescription) -> str:
    """The robot's URDF as MuJoCo loads it.

    ospnn's own elements (``<ospnn:drive>``, any namespaced element) are stripped; a
    ``<mujoco><compiler discardvisual="true" fusestatic="false" balanceinertia="true"/></mujoco>``
    element keeps every link a body (the end-effector frame too) and averages the diagonal of
    an inertia that violates the triangle inequality. MuJoCo also refuses a moving body with
    zero mass or a zero principal moment (balanceinertia does not cure these), so a zero mass
    becomes :data:`PEER_MIN_MASS` and a zero diagonal moment half the body's largest one (which
    meets the triangle inequality, so balancing leaves that body alone). On the PUMA this is
    link 1, the first body, whose only effective inertia is its moment about joint 1; its mass
    lies on that axis.
    """
    root = ET.fromstring(d.urdf_text)
    for el in list(root):
        if el.tag.startswith("{"):
            root.remove(el)
    for inertial in root.iter("inertial"):
        mass, inertia = inertial.find("mass"), inertial.find("inertia")
        if mass is not None and float(mass.get("value", "0")) <= 0:
            mass.set("value", repr(PEER_MIN_MASS))
        if inertia is not None:
            diag = {k: float(inertia.get(k, "0")) for k in ("ixx", "iyy", "izz")}
            largest = max(diag.values())
            for k, v in diag.items():
                if v <= 0 < largest:
                    inertia.set(k, repr(largest / 2))
    mj = ET.Element("mujoco")
    ET.SubElement(mj, "compiler", discardvisual="true", fusestatic="false", balanceinertia="true")
    root.insert(0, mj)  # MuJoCo reads the compiler options before the links
    return ET.tostring(root, encoding="unicode")


def mujoco_model(d: RobotDescription, h: float):
    """MuJoCo's model of the robot: :func:`mujoco_urdf`, the drive armature on each joint, RK4 at step ``h`` (s).

    Friction is what MuJoCo reads from the URDF's ``<dynamics>``: viscous damping and dry
    friction (``frictionloss``), the same joint-side values as ospnn's plant without its
    stiction and tanh smoothing.
    """
    mujoco = _import_mujoco()
    try:
        m = mujoco.MjModel.from_xml_string(mujoco_urdf(d))
    except ValueError as exc:
        raise PeerError(f"MuJoCo cannot load {d.urdf_path}: {exc}") from exc
    names = tuple(m.joint(j).name for j in range(m.njnt))
    if names != d.joint_names:
        raise PeerError(f"MuJoCo's joints {names} are not ospnn's {d.joint_names}")
    m.dof_armature[:] = d.armature
    m.opt.timestep = h
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    return m


def run_mujoco(d: RobotDescription, scenario: Scenario, config: Config, seconds: float,
               repeats: int = 3) -> MujocoRun:
    """Run the inverse-dynamics loop in MuJoCo for ``seconds`` from the scenario's start, ``repeats`` times.

    Per control period: MuJoCo's position and velocity stages at the sampled state; the
    controller τ = M J⁻¹ (ẍd + Kv ė + Kp e − J̇ q̇) + (C q̇ + g), which is ospnn's
    Jᵀ(Mx a + Bx ẋ + gx) rewritten in joint space, with e = (xd − x, log(R_d Rᵀ)) and
    ė = ẋd − J q̇; then ``substeps`` RK4 steps with τ held in ``qfrc_applied``.

    Raises
    ------
    PeerUnavailable
        ``mujoco`` is not installed.
    PeerError
        MuJoCo refuses the robot, the frame is not a body, or the run went non-finite.
    """
    mujoco = _import_mujoco()
    sim = config.simulation
    period = 1.0 / sim.control_rate
    m = mujoco_model(d, period / sim.substeps)
    try:
        ee = m.body(d.frame).id
    except KeyError as exc:
        raise PeerError(f"frame {d.frame!r} is not a MuJoCo body of {d.urdf_path}") from exc
    kp, kv = np.asarray(config.controllers.id.kp), np.asarray(config.controllers.id.kv)
    c = scenario.circle
    n_steps = int(round(seconds * sim.control_rate))
    nv = m.nv
    data = mujoco.MjData(m)
    M = np.zeros((nv, nv))
    jac, jac_dot = np.zeros((6, nv)), np.zeros((6, nv))
    quat = np.zeros(4)
    e, xdot_d, xddot_d = np.zeros(6), np.zeros(6), np.zeros(6)  # orientation parts: constant R_d
    walls, worst = [], 0.0
    for _ in range(repeats):
        mujoco.mj_resetData(m, data)
        data.qpos[:] = scenario.q0
        data.qvel[:] = scenario.dq0
        worst = 0.0
        start = time.perf_counter()
        for k in range(n_steps):
            mujoco.mj_fwdPosition(m, data)
            mujoco.mj_fwdVelocity(m, data)
            p_d, xdot_d[:3], xddot_d[:3] = circle(k * period, c)
            x = data.xpos[ee]
            e[:3] = p_d - x
            mujoco.mju_mat2Quat(quat, (c.R_des @ data.xmat[ee].reshape(3, 3).T).ravel())
            mujoco.mju_quat2Vel(e[3:], quat, 1.0)  # the rotation vector log(R_d Rᵀ)
            mujoco.mj_jacBody(m, data, jac[:3], jac[3:], ee)
            mujoco.mj_jacDot(m, data, jac_dot[:3], jac_dot[3:], x, ee)
            mujoco.mj_fullM(m, data, M)
            dq = data.qvel
            a = xddot_d + kv * (xdot_d - jac @ dq) + kp * e
            data.qfrc_applied[:] = M @ np.linalg.solve(jac, a - jac_dot @ dq) + data.qfrc_bias
            worst = max(worst, float(np.linalg.norm(e[:3])))
            for _ in range(sim.substeps):
                mujoco.mj_step(m, data)
        walls.append(time.perf_counter() - start)
        if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
            raise PeerError(f"the MuJoCo peer's state went non-finite within {seconds:g} s")
    data.qpos[:] = scenario.q0
    mujoco.mj_forward(m, data)
    mujoco.mj_fullM(m, data, M)
    pm = d.pin_model
    M_pin = pin.crba(pm, pm.createData(), scenario.q0)
    M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
    return MujocoRun(
        us_per_period=min(walls) / max(n_steps, 1) * 1e6, seconds_simulated=seconds,
        max_position_error_mm=worst * 1e3,
        mass_matrix_rel_difference=float(np.abs(M - M_pin).max() / np.abs(M_pin).max()),
        version=mujoco.__version__,
    )
