"""The simulation scenario: the circle from the configuration, checked, and the initial state.

Before anything is generated or simulated the whole circle is solved by inverse kinematics
(damped least squares, by continuation from the centre configuration); a point that cannot be
reached within the joint limits, or where J is near-singular, is refused with the point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ospnn.symbolic.trajectory import PLANE_AXES, Circle, circle
from ospnn.core.config import Config
from ospnn.core.errors import OspnnError
from ospnn.symbolic.model import SymbolicModel


class ScenarioError(OspnnError, ValueError):
    """The configured trajectory cannot be tracked: unreachable or near-singular points."""


@dataclass(frozen=True)
class Scenario:
    circle: Circle
    q0: np.ndarray
    """Initial joint configuration (rad): inverse kinematics of the circle's start point."""
    dq0: np.ndarray
    path_q: np.ndarray
    """Joint configurations along one revolution, shape (samples, n) (rad)."""
    max_condition: float
    """Largest cond(J) along the circle."""


def inverse_kinematics(model: SymbolicModel, p_des, R_des, q_seed, *, tol=1e-12, max_iter=100):
    """Joint configuration (rad) putting the end-effector at (p_des, R_des), or ``None``."""
    q = np.array(q_seed, dtype=float)
    damping = 1e-6
    for _ in range(max_iter):
        e = model.pose_error(q, p_des, R_des)
        if np.linalg.norm(e) < tol:
            return q
        J = model.J(q)
        # e_o = log(R_d Rᵀ) decreases at −ω, so the Newton step is J⁻¹ e
        q = q + J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), e)
    return q if np.linalg.norm(model.pose_error(q, p_des, R_des)) < 1e-9 else None


def make_circle(model: SymbolicModel, config: Config) -> Circle:
    cfg = config.trajectory
    q_c = np.asarray(cfg.centre_configuration, dtype=float)
    if q_c.shape != (model.nv,):
        raise ScenarioError(
            f"trajectory.centre_configuration needs {model.nv} values, got {cfg.centre_configuration!r}"
        )
    pose = model.fk(q_c)
    a, b = PLANE_AXES[cfg.plane]
    return Circle(pose[:3, 3], cfg.radius, cfg.period, cfg.ramp_time, a, b, pose[:3, :3])


def make_scenario(model: SymbolicModel, config: Config) -> Scenario:
    """Build and check the scenario; raise :class:`ScenarioError` naming any bad point.

    A robot without exactly 6 joints is refused first
    (:class:`~ospnn.symbolic.model.OperationalSpaceError`): every controller works in the
    operational space.
    """
    model.require_operational_space()
    c = make_circle(model, config)
    d = model.description
    q_seed = np.asarray(config.trajectory.centre_configuration, dtype=float)
    samples = config.trajectory.samples_checked
    path, worst = [], 0.0
    for k in range(samples + 1):
        angle = 2 * np.pi * k / samples
        p = c.centre + c.radius * (np.cos(angle) * c.a + np.sin(angle) * c.b)
        q = inverse_kinematics(model, p, c.R_des, q_seed)
        where = f"circle point {k} of {samples} at ({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) m"
        if q is None:
            raise ScenarioError(f"{where} is unreachable with the desired orientation")
        cond = model.jacobian_condition(q)
        if cond > model.max_jacobian_condition:
            raise ScenarioError(
                f"{where} passes near a singularity: q = {np.array2string(q, precision=4)} rad, "
                f"cond(J) = {cond:.3g} > model.max_jacobian_condition = {model.max_jacobian_condition:.3g}"
            )
        outside = (q < d.lower) | (q > d.upper)
        if np.any(outside):
            j = int(np.argmax(outside))
            raise ScenarioError(
                f"{where} needs {d.joint_names[j]} = {q[j]:.4f} rad, outside its limits "
                f"[{d.lower[j]:.4f}, {d.upper[j]:.4f}]"
            )
        worst = max(worst, cond)
        path.append(q)
        q_seed = q
    # the trajectory starts at rest at the circle's first point
    p0, v0, _ = circle(0.0, c)
    assert np.allclose(p0, c.start_point()) and np.allclose(v0, 0)
    return Scenario(circle=c, q0=path[0], dq0=np.zeros(model.nv), path_q=np.array(path), max_condition=worst)
