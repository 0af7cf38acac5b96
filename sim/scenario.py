"""The simulation scenario: the circle from the configuration, checked, and the initial state.

Before anything is generated or simulated the whole circle is solved by inverse kinematics
(damped least squares, by continuation from the centre configuration); a point that cannot be
reached within the joint limits, or where J is near-singular, is refused with the point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ospnn.core.config import Config
from ospnn.core.errors import OspnnError
from ospnn.symbolic.model import SymbolicModel
from ospnn.symbolic.stiffness import MAX_AUTO_SUBSTEPS, FastestMode, fastest_mode
from ospnn.symbolic.trajectory import PLANE_AXES, Circle, circle


class ScenarioError(OspnnError, ValueError):
    """The configured trajectory cannot be tracked: unreachable or near-singular points."""


class PlantStepError(OspnnError, ValueError):
    """The plant is too stiff for the RK4 step: its fastest mode needs more substeps than allowed."""


@dataclass(frozen=True)
class Scenario:
    """A configured trajectory made ready to run: the circle, the initial state solved by inverse
    kinematics, the joint path along one revolution and what was checked along it.
    """
    circle: Circle
    q0: np.ndarray
    """Initial joint configuration (rad): inverse kinematics of the circle's start point."""
    dq0: np.ndarray
    path_q: np.ndarray
    """Joint configurations along one revolution, shape (samples, n) (rad)."""
    max_condition: float
    """Largest cond(J) along the circle."""
    fastest_mode: FastestMode
    """The plant's fastest mode at the nominal pose and along the circle
    (:mod:`ospnn.symbolic.stiffness`): what the RK4 step must resolve."""


def plant_substeps(scenario: Scenario, config: Config) -> int:
    """RK4 steps per control period: ``simulation.substeps``, raised (``simulation.auto_substeps``,
    up to :data:`~ospnn.symbolic.stiffness.MAX_AUTO_SUBSTEPS`) to what the plant's fastest mode needs.

    Raises
    ------
    PlantStepError
        The mode needs more steps than allowed, naming the mode, the step and the substeps.
    """
    sim = config.simulation
    mode = scenario.fastest_mode
    needed = mode.substeps_needed(sim.control_rate)
    if needed <= sim.substeps:
        return sim.substeps
    if sim.auto_substeps and needed <= MAX_AUTO_SUBSTEPS:
        return needed
    why = (f"simulation.substeps = {sim.substeps} gives RK4 steps of {1e6 / sim.control_rate / sim.substeps:.4g} µs, "
           f"but the plant's fastest mode, {mode.describe()}: {needed} substeps")
    if not sim.auto_substeps:
        raise PlantStepError(f"{why}; set simulation.substeps = {needed} (or simulation.auto_substeps = true)")
    raise PlantStepError(f"{why}, more than the {MAX_AUTO_SUBSTEPS} ospnn chooses by itself: give the joint its drive's "
                        "armature (rotor inertia x gear², [model.drives]) or less damping, or set simulation.substeps")


NULL_SPACE_GAIN = 0.5
"""Fraction of the remaining null-space distance to ``q_rest`` taken per IK iteration (n > m)."""


def inverse_kinematics(model: SymbolicModel, p_des, R_des, q_seed, *, q_rest=None, tol=1e-12, max_iter=100):
    """Joint configuration (rad) putting the end-effector at (p_des, R_des), or ``None``.

    Damped least squares on the task's rows (``model.task``: the 6-D pose error, or its
    position rows alone, so a position task ignores the orientation). For a redundant arm
    (nv > task rows) each step also moves a fraction :data:`NULL_SPACE_GAIN` of the way towards
    ``q_rest`` (default: ``q_seed``) inside the null space of J, (I − J⁺ J)(q_rest − q), and the
    iteration runs until that motion has vanished too: the solution is the configuration on the
    self-motion manifold that the pull settles at, a continuous function of the target, so the
    circle's IK is continuous. For nv = task rows the step is the square one, unchanged.
    """
    q = np.array(q_seed, dtype=float)
    m = model.task_dim
    redundant = model.nv > m
    q_rest = q.copy() if q_rest is None else np.asarray(q_rest, dtype=float)
    damping = 1e-6
    for _ in range(max_iter):
        e = model.pose_error(q, p_des, R_des)[:m]
        J = model.J(q)[:m]
        null = 0.0
        if redundant:
            J_pinv = np.linalg.pinv(J)
            null = (np.eye(model.nv) - J_pinv @ J) @ (NULL_SPACE_GAIN * (q_rest - q))
        if np.linalg.norm(e) < tol and np.linalg.norm(null) < tol:
            return q
        # e_o = log(R_d Rᵀ) decreases at −ω, so the Newton step is J⁻¹ e
        q = q + J.T @ np.linalg.solve(J @ J.T + damping * np.eye(m), e) + null
    return q if np.linalg.norm(model.pose_error(q, p_des, R_des)[:m]) < 1e-9 else None


def outside_limits(description, q: np.ndarray) -> int | None:
    """The first joint of ``q`` (rad) outside its limits, or None."""
    outside = (q < description.lower) | (q > description.upper)
    return int(np.argmax(outside)) if np.any(outside) else None


def make_circle(model: SymbolicModel, config: Config) -> Circle:
    """The configured circle for ``model``, checked at its centre.

    Raises
    ------
    ScenarioError
        The centre configuration has the wrong size, lies outside the joint limits or is
        near-singular.
    """
    cfg = config.trajectory
    q_c = np.asarray(cfg.centre_configuration, dtype=float)
    if q_c.shape != (model.nv,):
        raise ScenarioError(
            f"trajectory.centre_configuration needs {model.nv} values, got {cfg.centre_configuration!r}"
        )
    d = model.description
    j = outside_limits(d, q_c)
    if j is not None:
        raise ScenarioError(
            f"trajectory.centre_configuration[{j}] = {q_c[j]:.4f} ({d.joint_names[j]}) is outside "
            f"the joint's limits [{d.lower[j]:.4f}, {d.upper[j]:.4f}]"
        )
    cond = model.jacobian_condition(q_c)
    if not cond <= model.max_jacobian_condition:
        raise ScenarioError(
            f"trajectory.centre_configuration = {np.array2string(q_c, precision=4)} rad is near-singular: "
            f"cond(J) = {cond:.3g} > model.max_jacobian_condition = {model.max_jacobian_condition:.3g}"
        )
    pose = model.fk(q_c)
    a, b = PLANE_AXES[cfg.plane]
    return Circle(pose[:3, 3], cfg.radius, cfg.period, cfg.ramp_time, a, b, pose[:3, :3])


def make_scenario(model: SymbolicModel, config: Config) -> Scenario:
    """Build and check the scenario; raise :class:`ScenarioError` naming any bad point.

    A robot with fewer free joints than the task's dimension is refused first
    (:class:`~ospnn.symbolic.model.OperationalSpaceError`): every controller works in the
    operational space.
    """
    model.require_operational_space()
    c = make_circle(model, config)
    d = model.description
    q_seed = q_centre = np.asarray(config.trajectory.centre_configuration, dtype=float)
    samples = config.trajectory.samples_checked
    path, worst = [], 0.0
    for k in range(samples + 1):
        angle = 2 * np.pi * k / samples
        p = c.centre + c.radius * (np.cos(angle) * c.a + np.sin(angle) * c.b)
        q = inverse_kinematics(model, p, c.R_des, q_seed, q_rest=q_centre)
        where = f"circle point {k} of {samples} at ({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) m"
        if q is None:
            raise ScenarioError(f"{where} is unreachable with the desired orientation")
        cond = model.jacobian_condition(q)
        if cond > model.max_jacobian_condition:
            raise ScenarioError(
                f"{where} passes near a singularity: q = {np.array2string(q, precision=4)} rad, "
                f"cond(J) = {cond:.3g} > model.max_jacobian_condition = {model.max_jacobian_condition:.3g}"
            )
        j = outside_limits(d, q)
        if j is not None:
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
    path = np.array(path)
    mode = fastest_mode(d, np.vstack([q_centre, path]),
                        ["the nominal pose", *(f"circle point {k} of {samples}" for k in range(samples + 1))])
    return Scenario(circle=c, q0=path[0], dq0=np.zeros(model.nv), path_q=path, max_condition=worst, fastest_mode=mode)
