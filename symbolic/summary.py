"""The model summary printed by ``ospnn model``: joints, limits, expression sizes, timings,
and the physical consistency of the dynamic parameters (nominal, and the plant's and the
model's sets when the configuration changes them)."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ospnn.core.config import Config
from ospnn.core.results import Result, json_field
from ospnn.symbolic.stiffness import FastestMode, fastest_mode, light_joints
from ospnn.symbolic import native
from ospnn.symbolic.model import load_model
from ospnn.symbolic.dynamic_parameters import (
    PhysicalConsistency,
    check_poses,
    draw_model_parameters,
    has_payload,
    is_model_error,
    min_mass_eigenvalue,
    model_with_parameters,
    nominal_dynamic_parameters,
    parameter_count,
    physical_consistency,
    plant_dynamic_parameters,
)


@dataclass(frozen=True)
class JointSummary(Result):
    """One joint as loaded: limits and drive data, joint side."""

    name: str
    lower_deg: float
    """Lower limit (deg)."""
    upper_deg: float
    """Upper limit (deg)."""
    armature_kgm2: float
    """Drive armature G² Jm on M's diagonal (kg m²)."""
    gear_ratio: float
    """G (motor turns per joint turn, signed; 1 without drive data)."""
    viscous_Nms_per_rad: float
    """Viscous friction G² B (N m s/rad)."""
    coulomb_pos_Nm: float
    """Coulomb friction for q̇ > 0, |G| Tc+ (N m)."""
    coulomb_neg_Nm: float
    """Coulomb friction for q̇ < 0, magnitude (N m)."""


@dataclass(frozen=True)
class FrictionSummary(Result):
    """The friction terms that are configuration, not drive data."""

    stiction_pos_Nm: tuple[float, ...]
    """Extra breakaway torque for q̇ > 0, per joint (N m)."""
    stiction_neg_Nm: tuple[float, ...]
    """The same for q̇ < 0, magnitude (N m)."""
    decay_s2_per_rad2: float
    """Stribeck decay τ_dec (s²/rad²)."""
    sign_smoothing_velocity: float
    """sgn(v) = tanh(v / this) (rad/s); 0: exact sign."""
    enabled: bool
    """Friction in the plant."""


@dataclass(frozen=True)
class ModelTimings(Result):
    """Where the time of loading the model went (s)."""

    load_model: float
    joint_space_functions: float
    operational_build: float
    native_build: float
    """The native component's build (s), whenever it was built (cached since)."""


@dataclass(frozen=True)
class NativeBuild(Result):
    """The native component's build."""

    peak_compiler_rss_mib: float
    """Peak memory of the compilers (MiB)."""
    jobs: int
    """Compilers run in parallel."""
    versions: Mapping[str, str]
    """``{"casadi": ..., "pinocchio": ...}`` the binary reports."""


@dataclass(frozen=True)
class CacheState(Result):
    """How the derived Functions were found."""

    status: str
    """``"hit"`` or ``"miss"``."""
    entry: str
    """The cache entry's folder."""


@dataclass(frozen=True)
class ParameterCount(Result):
    """The size of π."""

    size: int
    """10 per body, then the nv armatures."""


@dataclass(frozen=True)
class ParameterSetConsistency(Result):
    """Physical consistency of one set of dynamic parameters, and whether M(q) is positive definite."""

    consistency: PhysicalConsistency = json_field(flatten=True)
    min_mass_eigenvalue: float
    """Smallest eigenvalue of M(q) over the check poses (kg m², or kg for prismatic joints)."""
    check_poses: int
    """Poses M(q) was checked at."""
    draws: int
    """Perturbations drawn for the model error (0: none)."""


@dataclass(frozen=True)
class ConsistencyReport(Result):
    """Physical consistency of the nominal set, and of the plant's and the model's sets where the
    configuration makes them differ (a payload; a model error), else None."""

    nominal: ParameterSetConsistency
    plant: ParameterSetConsistency | None
    model: ParameterSetConsistency | None


@dataclass(frozen=True)
class ModelSummary(Result):
    """What ``ospnn model`` prints (``--json``: :meth:`~ospnn.core.results.Result.to_dict`) and the report's model section reads."""

    robot: str
    """The robot's name (the URDF's)."""
    urdf: str
    """The URDF file."""
    frame: str
    """The end-effector frame."""
    nq: int
    nv: int
    """Joints (of the model, locked joints removed)."""
    joints: tuple[JointSummary, ...]
    friction: FrictionSummary
    instructions: Mapping[str, int]
    """SX instructions of every Function."""
    timings_s: ModelTimings
    native_build: NativeBuild
    cache: CacheState
    dynamic_parameters: ParameterCount
    physical_consistency: ConsistencyReport
    fastest_mode: FastestMode
    """The plant's fastest mode at the nominal pose (``trajectory.centre_configuration``; the
    simulation also checks the circle's poses): what its RK4 step must resolve."""
    substeps_needed: int
    """RK4 steps per control period that mode needs at ``simulation.control_rate``."""
    warnings: tuple[str, ...]
    """What to fix before simulating: light joints without armature."""


def model_summary(robot=None, config: Config | None = None) -> ModelSummary:
    """Load the model (timed) and describe it (:class:`ModelSummary`).

    ``physical_consistency`` holds ``nominal``, ``plant`` and ``model``: each the set's
    :class:`~ospnn.symbolic.dynamic_parameters.PhysicalConsistency` with the smallest eigenvalue
    of M(q) over the check poses and the perturbation draws (0 for none); ``plant`` and ``model``
    are None when the configuration leaves them nominal (no payload; no model error).
    """
    t0 = time.perf_counter()
    m = load_model(robot, config=config)
    load_s = time.perf_counter() - t0
    d = m.description
    build = native.build_info()
    config = config or Config()
    pose = np.asarray(config.trajectory.centre_configuration, dtype=float)
    if pose.shape != (d.nq,):  # a configuration made for another robot: the neutral pose
        pose = pin.neutral(d.pin_model)
    mode = fastest_mode(d, pose[None, :], ["the nominal pose"])
    return ModelSummary(
        robot=d.name, urdf=str(d.urdf_path), frame=d.frame, nq=d.nq, nv=d.nv,
        joints=tuple(
            JointSummary(name=name, lower_deg=math.degrees(lo), upper_deg=math.degrees(hi), armature_kgm2=float(arm),
                         gear_ratio=float(gear), viscous_Nms_per_rad=float(visc), coulomb_pos_Nm=float(cp),
                         coulomb_neg_Nm=float(cn))
            for name, lo, hi, arm, gear, visc, cp, cn in zip(
                d.joint_names, d.lower, d.upper, d.armature, d.gear_ratio,
                d.friction.viscous, d.friction.coulomb_pos, d.friction.coulomb_neg)
        ),
        friction=FrictionSummary(
            stiction_pos_Nm=tuple(d.friction.stiction_pos.tolist()),
            stiction_neg_Nm=tuple(d.friction.stiction_neg.tolist()),
            decay_s2_per_rad2=d.friction.decay, sign_smoothing_velocity=d.friction.sign_smoothing_velocity,
            enabled=d.friction.enabled),
        instructions=m.instruction_counts(),
        timings_s=ModelTimings(load_model=load_s, joint_space_functions=m.info["joint_space_seconds"],
                               operational_build=m.info["operational_build_seconds"],
                               native_build=build["build_seconds"]),
        native_build=NativeBuild(peak_compiler_rss_mib=build["peak_child_rss_mib"], jobs=build["jobs"],
                                 versions=dict(build["versions"])),
        cache=CacheState(status=m.info["cache"], entry=m.info["cache_entry"]),
        dynamic_parameters=ParameterCount(size=parameter_count(d)),
        physical_consistency=_consistency(d, config),
        fastest_mode=mode,
        substeps_needed=mode.substeps_needed(config.simulation.control_rate),
        warnings=tuple(
            f"{name} has {inertia:.3g} kg m² of inertia at the nominal pose and no armature: a real drive adds "
            "its rotor inertia x gear² (often 1e-2 to 1 kg m²), which dominates so light a link; give it in "
            f"[model.drives.{name}] (motor_inertia, gear_ratio)" for name, inertia in light_joints(d, pose)),
    )


def _consistency(description, config: Config) -> ConsistencyReport:
    """Physical consistency of the nominal set, and of the plant's (payload) and the model's
    (model error) sets where the configuration makes them differ (else None); each with the
    smallest eigenvalue of M(q) over the check poses, which the dynamics need positive."""
    poses = check_poses(description, config)

    def report(values, draws: int = 0) -> ParameterSetConsistency:
        low = min_mass_eigenvalue(model_with_parameters(description, values), poses)
        return ParameterSetConsistency(consistency=physical_consistency(values, description),
                                       min_mass_eigenvalue=low, check_poses=len(poses), draws=draws)

    plant = report(plant_dynamic_parameters(description, config)) if has_payload(config.plant.payload) else None
    model = None
    if is_model_error(config.model_error):
        drawn = draw_model_parameters(description, config)
        model = report(drawn.values, draws=drawn.draws)
    return ConsistencyReport(nominal=report(nominal_dynamic_parameters(description)), plant=plant, model=model)


def format_summary(s: ModelSummary) -> str:
    """Human-readable text of :func:`model_summary`."""
    lines = [
        f"robot {s.robot} ({s.urdf}), end-effector frame '{s.frame}', nq = nv = {s.nv}",
        "",
        f"{'joint':<10}{'min (deg)':>10}{'max (deg)':>10}{'armature':>11}{'G':>10}"
        f"{'viscous':>10}{'Coul+':>9}{'Coul-':>9}",
    ]
    for j in s.joints:
        lines.append(
            f"{j.name:<10}{j.lower_deg:>10.1f}{j.upper_deg:>10.1f}"
            f"{j.armature_kgm2:>11.5f}{j.gear_ratio:>10.3f}{j.viscous_Nms_per_rad:>10.4f}"
            f"{j.coulomb_pos_Nm:>9.3f}{j.coulomb_neg_Nm:>9.3f}"
        )
    lines += ["", "(armature kg m^2, viscous N m s/rad, Coulomb N m, joint side)", "",
              "SX instructions per Function:"]
    for name, count in s.instructions.items():
        lines.append(f"  {name:<18}{count:>10}")
    t = s.timings_s
    lines += [
        "",
        f"load_model {t.load_model:.3f} s (cache {s.cache.status}: joint-space "
        f"{t.joint_space_functions:.3f} s, operational build {t.operational_build:.3f} s)",
        f"native build {t.native_build:.0f} s, peak compiler memory "
        f"{s.native_build.peak_compiler_rss_mib:.0f} MiB, {s.native_build.jobs} jobs",
        f"cache entry {s.cache.entry}",
    ]
    f = s.fastest_mode
    lines += ["", f"plant's fastest mode: {f.describe()}; {s.substeps_needed} RK4 step(s) per control period "
                  "(simulation.control_rate) at least, the loop taking no fewer than simulation.substeps"]
    lines += [f"warning: {w}" for w in s.warnings]
    consistency = s.physical_consistency
    lines += ["", f"dynamic parameters: {s.dynamic_parameters.size} (10 per body, then the armature)"]
    for part, label in ((consistency.nominal, "nominal (the URDF)"), (consistency.plant, "plant (with the payload)"),
                        (consistency.model, "model (with the model error)")):
        if part is not None:
            lines += _format_consistency(part, label)
    return "\n".join(lines)


def _format_consistency(c: ParameterSetConsistency, label: str) -> list[str]:
    pc = c.consistency
    verdict = "physically consistent" if pc.consistent else (
        f"NOT physically consistent ({', '.join(pc.inconsistent_bodies) or 'armature'})")
    lines = [f"physical consistency of the {label} set (pseudo-inertia positive definite): {verdict}"]
    drawn = f" (accepted draw {c.draws})" if c.draws else ""
    lines.append(f"  M(q) positive definite: {'yes' if c.min_mass_eigenvalue > 0 else 'NO'}, smallest eigenvalue "
                 f"{c.min_mass_eigenvalue:.4g} over {c.check_poses} poses{drawn}")
    for b in pc.bodies:
        moments = ", ".join(f"{v:.4g}" for v in b.principal_moments)
        about = "COM" if b.com is not None else "origin"
        state = "consistent" if b.consistent else "fails: " + "; ".join(b.failures)
        lines.append(f"  {b.body:<8}m {b.mass:<9.4g}principal moments about {about} ({moments}) kg m^2: "
                     f"{state}")
    if any(b.com is None for b in pc.bodies):
        lines.append("  (a massless body has no centre of mass: its moments are about the joint frame's origin)")
    if pc.negative_armature:
        lines.append(f"  negative armature: {', '.join(pc.negative_armature)}")
    return lines
