"""What one trial runs: the tuning's base configuration (torque limits on, equal durations, the
reference gains), a trial's gains from its parameters, the training and held-out runs, and the
objective of their outcomes.

The objective of a trial is the worst over its training runs of the worst-axis maximum
|position error| over the last period (mm). A run that diverges, leaves the joint limits or
cannot run fails the trial, with its reason; a failed trial is never a best trial.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ospnn.core.cache import content_key
from ospnn.core.config import SHIPPED_ROBOT_NAMES, Config, flatten, merge, nested, with_scenario
from ospnn.sim.gains import resolve_gains
from ospnn.sim.scenario import ScenarioError
from ospnn.sim.sweep.plan import RunTask
from ospnn.sim.sweep.worker import RunOutcome, model_and_scenario
from ospnn.sim.tune.spec import Case, Dimension, TuneSpec, TuneSpecError
from ospnn.symbolic.model import SymbolicModel

SETTINGS = ("ideal", "realtime")
"""``ideal``: the §4.1 simulation (true joint states); ``realtime``: §4.2's emulation (the shipped
``realtime`` scenario's quantised encoders, delay and velocity estimator)."""
PENALTY_MM = 1.0e3
"""What the sampler is told for a failed trial (mm): worse than any run that completes, so the
search learns to avoid the region; the trial itself is recorded as failed, never as a value."""
EFFORT_PLACEHOLDER_NM = 1.0e3
"""URDF effort limits at or above this (N m) are taken as "not given" (the PUMA's URDF carries
1000 as a placeholder): the spec must give the robot's limits."""


def robot_key(config: Config, description) -> str:
    """The robot's name in tuned files and the spec's ``torque_limits``: the shipped name, else the
    URDF's (``description``: the robot's :class:`~ospnn.symbolic.description.RobotDescription`)."""
    return config.model.robot if config.model.robot in SHIPPED_ROBOT_NAMES else description.name


def torque_limits(spec: TuneSpec, robot: str, model: SymbolicModel) -> tuple[float, ...]:
    """Per joint (N m): the spec's ``torque_limits`` for ``robot``, else the URDF's effort limits.

    Raises
    ------
    TuneSpecError
        Neither gives a limit for every joint.
    """
    n = model.nv
    if robot in spec.torque_limits:
        limits = spec.torque_limits[robot]
        if len(limits) != n or not all(v > 0 and math.isfinite(v) for v in limits):
            raise TuneSpecError(f"{spec.source}: torque_limits.{robot} needs {n} positive values, got {list(limits)}")
        return tuple(float(v) for v in limits)
    effort = np.asarray(model.description.pin_model.effortLimit, dtype=float)
    if effort.shape != (n,) or not np.all((effort > 0) & (effort < EFFORT_PLACEHOLDER_NM)):
        raise TuneSpecError(f"{spec.source}: no torque_limits.{robot} and the URDF's effort limits "
                            f"({np.array2string(effort, precision=4)} N m) are not usable: give "
                            f"torque_limits.{robot} = [{n} values in N m]")
    return tuple(float(v) for v in effort)


def setting_config(config: Config, setting: str) -> Config:
    """``config`` in a setting: ``ideal`` senses the true joint state, ``realtime`` lays the
    shipped ``realtime`` scenario (sensing, delay) over it."""
    if setting == "ideal":
        return config.updated({"sensing": {"estimator": "ideal"}}, "tune --setting ideal")
    if setting == "realtime":
        return with_scenario(config, "realtime")
    raise TuneSpecError(f"--setting {setting!r} is not one of {', '.join(SETTINGS)}")


def tuning_base(spec: TuneSpec, config: Config, setting: str, model: SymbolicModel) -> Config:
    """The configuration every trial starts from: the setting, the spec's run length for every
    controller, torque limits on, and the reference (model-derived) gains as configured gains."""
    config = setting_config(config, setting)
    robot = robot_key(config, model.description)
    config = config.updated({
        "trajectory": {"duration": spec.duration, "nn_duration": spec.duration},
        "simulation": {"torque_limit": list(torque_limits(spec, robot, model))},
        "controllers": {"design": {"gains": "model"}},
    }, f"{spec.source}: the tuning's base")
    return resolve_gains(model, config)  # design.gains = "configured": a trial's gains are what runs


def _value(config: Config, key: str):
    return flatten(config.to_dict())[key]


def trial_config(base: Config, dims: Sequence[Dimension], params: Mapping[str, float]) -> Config:
    """``base`` with the gains of ``params`` (one value per dimension's name): a relative
    dimension scales the reference gain's entries, an absolute one sets them."""
    changes: dict = {}
    for d in dims:
        ref = changes.get(d.key, _value(base, d.key))
        value = float(params[d.name])
        if isinstance(ref, (list, tuple)):
            out = [float(v) for v in ref]
            reference = _value(base, d.key)
            for i in d.indices(len(out)):
                out[i] = reference[i] * value if d.relative else value
            changes[d.key] = out
        else:
            changes[d.key] = float(_value(base, d.key)) * value if d.relative else value
    tree: dict = {}
    for key, value in changes.items():
        tree = merge(tree, nested(key, value))
    return base.updated(tree, "tune trial")


def case_config(config: Config, case: Case) -> Config:
    """A trial's configuration on one training or held-out case."""
    return config.updated(case.overlay(), f"case '{case.label}'")


def case_task(config: Config, controller: str, case: Case) -> RunTask:
    """The run of ``controller`` at ``config`` on ``case`` (keyed by content: the same run has one key)."""
    cfg = case_config(config, case).to_dict()
    return RunTask(content_key("ospnn-tune-run", cfg, controller), controller, cfg)


def check_cases(spec: TuneSpec, base: Config, model: SymbolicModel) -> None:
    """Every training and held-out case's circle is reachable on this robot.

    Raises
    ------
    TuneSpecError
        A case is unreachable or passes near a singularity, naming it.
    """
    for kind, cases in (("training", spec.training), ("held_out", spec.held_out)):
        for case in cases:
            try:
                model_and_scenario(case_config(base, case))  # memoised: a second tuning of the robot checks at once
            except ScenarioError as exc:
                raise TuneSpecError(f"{spec.source}: {kind} '{case.label}' cannot run on {model.description.name}: "
                                    f"{exc}") from None


@dataclass(frozen=True)
class TrialOutcome:
    """A trial's result: its objective over the training runs, or why it failed."""

    value_mm: float | None
    """Worst over the training runs of the worst-axis last-period max |error| (mm); None: failed."""
    reason: str
    """Why it failed (the first failing run: case, status, detail); empty when it completed."""
    cases_mm: Mapping[str, float | None]
    """Per training label, that run's worst-axis figure (mm; None when it did not complete)."""
    wall_s: float
    """Sum of the runs' simulation times (s)."""

    @property
    def failed(self) -> bool:
        """Whether the trial failed (no objective value)."""
        return self.value_mm is None


def worst_axis(outcome: RunOutcome) -> float | None:
    """The run's worst-axis last-period maximum |position error| (mm); None when it did not complete."""
    if outcome.status != "completed" or outcome.steady_max_abs_error_mm is None:
        return None
    return float(outcome.steady_max_abs_error_mm.largest())


def trial_outcome(cases: Sequence[Case], outcomes: Sequence[RunOutcome]) -> TrialOutcome:
    """The objective of one trial from its runs (in the order of ``cases``)."""
    per = {c.label: worst_axis(o) for c, o in zip(cases, outcomes)}
    wall = float(sum(o.wall_s or 0.0 for o in outcomes))
    for c, o in zip(cases, outcomes):
        if per[c.label] is None:
            why = f"{c.label}: {o.status}" + (f": {o.detail}" if o.detail else "")
            return TrialOutcome(None, why, per, wall)
    return TrialOutcome(max(per.values()), "", per, wall)
