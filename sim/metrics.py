"""Table 1 figures from a run: maximum, steady-state and RMS position errors, in millimetres.

:func:`run_metrics` turns one :class:`~ospnn.sim.compiled.RunResult` into a :class:`RunMetrics`;
``RunMetrics.to_dict()`` is what ``summary.json`` holds per controller. :func:`table1_text`
prints ours beside the paper's.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ospnn.core.results import Result, json_field
from ospnn.sim.compiled import RunResult
from ospnn.sim.learning import LearningDiagnostics, learning_diagnostics
from ospnn.symbolic.problem import CONTROLLER_NAMES, CONTROLLERS, DIAGNOSTICS, diag_index

AXES = ("x", "y", "z")
"""The Cartesian axes of the end-effector position, in order."""

AXIS_FAMILIES = ("steady_max_abs_error_mm", "max_abs_error_mm", "rms_error_mm")
"""The per-axis error figures of :class:`RunMetrics` (mm): last period's maximum, whole run's, RMS."""


def axis_columns(family: str) -> tuple[str, str, str]:
    """The columns of one of :data:`AXIS_FAMILIES` in a sweep's ``runs`` table: ``<family>_x``, ``_y``, ``_z``."""
    return tuple(f"{family}_{a}" for a in AXES)


METRIC_COLUMNS = (*(c for family in AXIS_FAMILIES for c in axis_columns(family)), "max_orientation_error_deg")
"""The error columns of a sweep's ``runs`` table (mm, deg): :func:`axis_columns` of each of
:data:`AXIS_FAMILIES`, then the maximum orientation error. Defined here only."""
STEADY_COLUMNS = axis_columns("steady_max_abs_error_mm")
"""The compared figure: the last period's maximum |position error| per axis (mm)."""
WHOLE_COLUMNS = axis_columns("max_abs_error_mm")
"""The maximum |position error| per axis over the whole run (mm)."""


def metric_columns(metrics) -> dict[str, float | None]:
    """:data:`METRIC_COLUMNS` of ``metrics`` (a :class:`RunMetrics` or anything with its error
    figures), all None for None (nothing simulated)."""
    if metrics is None:
        return dict.fromkeys(METRIC_COLUMNS)
    out: dict[str, float | None] = {}
    for family in AXIS_FAMILIES:
        errors = getattr(metrics, family)
        out.update({c: None if errors is None else errors[a] for c, a in zip(axis_columns(family), AXES)})
    out["max_orientation_error_deg"] = metrics.max_orientation_error_deg
    return out


@dataclass(frozen=True)
class AxisErrors(Result):
    """One figure per Cartesian axis of the end-effector position (mm unless stated)."""

    x: float
    """Along the base x axis."""
    y: float
    """Along the base y axis."""
    z: float
    """Along the base z axis."""

    @classmethod
    def of(cls, values) -> AxisErrors:
        """From a sequence of three numbers in :data:`AXES` order."""
        x, y, z = (float(v) for v in values)
        return cls(x, y, z)

    def __getitem__(self, axis: str) -> float:
        """The figure of ``axis`` ("x", "y" or "z")."""
        if axis not in AXES:
            raise KeyError(f"unknown axis {axis!r} (axes: {', '.join(AXES)})")
        return getattr(self, axis)

    def largest(self) -> float:
        """The largest of the three."""
        return max(self.x, self.y, self.z)


# The paper's Table 1 (simulation) and Table 2 (real time): maximum position error (mm).
PAPER_TABLE1: Mapping[str, AxisErrors] = {
    "id": AxisErrors(1.3, 1.7, 1.5),
    "pdg": AxisErrors(12.5, 25.0, 6.0),
    "nn": AxisErrors(0.7, 2.2, 1.3),
}
PAPER_TABLE2: Mapping[str, AxisErrors] = {
    "id": AxisErrors(2.5, 2.5, 2.5),
    "pdg": AxisErrors(12.5, 20.0, 7.0),
    "nn": AxisErrors(10.0, 17.0, 7.5),
}


@dataclass(frozen=True)
class RunMetrics(Result):
    """The error figures of one closed-loop run (one controller)."""

    max_abs_error_mm: AxisErrors
    """Maximum absolute position error per axis over the whole run (mm)."""
    steady_max_abs_error_mm: AxisErrors
    """Maximum absolute position error per axis over the last full period (mm); the whole
    run when it is shorter than one period (:attr:`steady_is_whole_run`): then it includes the
    transient, so it is never below the true last-period figure."""
    rms_error_mm: AxisErrors
    """RMS position error per axis over the whole run (mm)."""
    max_orientation_error_deg: float
    """Maximum norm of the rotation-vector orientation error (deg)."""
    max_abs_torque_Nm: tuple[float, ...]
    """Maximum absolute joint torque per joint (N m), shape (n,)."""
    velocity_rms_error: float
    """RMS over all joints and samples of the estimated minus the true joint velocity (rad/s);
    0 with ideal sensing."""
    diverged: bool
    """The run stopped before its end (status other than "completed")."""
    status: str
    """The loop's status text ("completed", "torque blow-up", ...)."""
    detail: str
    """Why and where the run stopped (time, joint, value); empty when completed."""
    t_end_s: float
    """Simulated time reached (s)."""
    wall_s: float
    """Wall-clock time of the run (s)."""
    final_weight_norms: Mapping[str, float] | None = json_field(default=None, omit_none=True)
    """NN controller only: Frobenius norms of the final weights by diagnostic name
    (``"W_M"``, ..., ``"V_f"``; dimensionless); ``None`` for the model-based controllers."""
    learning: LearningDiagnostics | None = json_field(default=None, omit_none=True)
    """NN controller only: the weights' norms and the excitation of the networks' hidden layers
    (:mod:`ospnn.sim.learning`); ``None`` for the model-based controllers."""
    steady_is_whole_run: bool = json_field(skip=True, default=False)
    """The run ended before one full period: :attr:`steady_max_abs_error_mm` is over the whole
    run (said beside the table by :func:`table1_text`; not in the JSON, whose keys are fixed)."""

    @property
    def stop_text(self) -> str:
        """``"diverged: <why, when, where>"`` for a run that stopped, for tables and captions (its
        error figures cover only the run until the stop and are never shown as results)."""
        return f"diverged: {self.detail}" if self.detail else f"diverged at t = {self.t_end_s:.3f} s ({self.status})"


def run_metrics(run: RunResult, period: float, transient: float | None = None) -> RunMetrics:
    """Error figures of one run (mm, deg), the steady state being the last full period (``period``, s),
    and for an NN run its learning diagnostics, excitation measured after ``transient`` (s;
    default one period).

    A run that ends before one full period (a short run, or one that diverged early) has no
    last period: its steady-state figure is then the whole run's maximum, which includes the
    transient and so never flatters the controller; ``steady_is_whole_run`` says so. (Refusing
    such runs would refuse the short runs of quick checks and sweeps, and every diverged run.)
    """
    e_mm = run.e[:, :3] * 1e3
    steady = run.t >= run.t[-1] - period - 1e-9
    whole = bool(run.t[-1] < period)
    if whole:  # no full period: the whole run (an upper bound of any last-period figure)
        steady = np.ones_like(run.t, dtype=bool)
    weights = learning = None
    if run.controller == "nn":
        weights = {name: float(run.diag[-1, diag_index(name)]) for name in DIAGNOSTICS if name != "r"}
        if run.hidden_layers:
            learning = learning_diagnostics(run, period if transient is None else transient)
    return RunMetrics(
        max_abs_error_mm=AxisErrors.of(np.max(np.abs(e_mm), axis=0)),
        steady_max_abs_error_mm=AxisErrors.of(np.max(np.abs(e_mm[steady]), axis=0)),
        rms_error_mm=AxisErrors.of(np.sqrt(np.mean(e_mm**2, axis=0))),
        max_orientation_error_deg=float(np.degrees(np.max(np.linalg.norm(run.e[:, 3:], axis=1)))),
        max_abs_torque_Nm=tuple(float(v) for v in np.max(np.abs(run.tau), axis=0)),
        velocity_rms_error=float(np.sqrt(np.mean((run.dq_hat - run.dq) ** 2))),
        diverged=run.diverged,
        status=run.status,
        detail=run.detail,
        t_end_s=float(run.t_stop),
        wall_s=run.wall_s,
        final_weight_norms=weights,
        learning=learning,
        steady_is_whole_run=whole,
    )


def table1_text(controllers: Mapping[str, RunMetrics], paper: Mapping[str, AxisErrors] = PAPER_TABLE1,
                title: str = "Table 1 analogue") -> str:
    """Our maximum position errors beside the paper's, per axis (whole run and steady state)."""
    ids = [c for c in CONTROLLERS if c in controllers]
    lines = [f"{title}: maximum position error (mm), ours (whole run / last period) vs paper"]
    header = f"{'axis':<6}" + "".join(f"{CONTROLLER_NAMES[c]:>30}" for c in ids)
    lines.append(header)
    for a in AXES:
        cells = []
        for c in ids:
            m = controllers[c]
            ours = (f"{'diverged':>17}" if m.diverged
                    else f"{m.max_abs_error_mm[a]:8.2f} / {m.steady_max_abs_error_mm[a]:6.2f}")
            cells.append(f"{ours} vs {paper[c][a]:5.1f}" if c in paper else ours)
        lines.append(f"{a.upper():<6}" + "".join(f"{cell:>30}" for cell in cells))
    for c in ids:
        if controllers[c].diverged:
            lines.append(f"{CONTROLLER_NAMES[c]} {controllers[c].stop_text}")
    short = [c for c in ids if controllers[c].steady_is_whole_run and not controllers[c].diverged]
    if short:
        lines.append(f"note: {', '.join(CONTROLLER_NAMES[c] for c in short)}: the run ended before one full "
                     "trajectory period, so its 'last period' figure is over the whole run, transient included")
    return "\n".join(lines)
