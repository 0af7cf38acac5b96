"""Table 1 figures from a run: maximum, steady-state and RMS position errors, in millimetres."""

from __future__ import annotations

import numpy as np

from ospnn.sim.compiled import RunResult
from ospnn.symbolic.problem import CONTROLLER_NAMES, CONTROLLERS, DIAGNOSTICS, diag_index

AXES = ("x", "y", "z")
# The paper's Table 1 (simulation) and Table 2 (real time): maximum position error (mm).
PAPER_TABLE1 = {
    "id": {"x": 1.3, "y": 1.7, "z": 1.5},
    "pdg": {"x": 12.5, "y": 25.0, "z": 6.0},
    "nn": {"x": 0.7, "y": 2.2, "z": 1.3},
}
PAPER_TABLE2 = {
    "id": {"x": 2.5, "y": 2.5, "z": 2.5},
    "pdg": {"x": 12.5, "y": 20.0, "z": 7.0},
    "nn": {"x": 10.0, "y": 17.0, "z": 7.5},
}


def _per_axis(values: np.ndarray) -> dict[str, float]:
    return {a: float(v) for a, v in zip(AXES, values)}


def run_metrics(run: RunResult, period: float) -> dict:
    """Error figures of one run (mm, deg), the steady state being the last full period."""
    e_mm = run.e[:, :3] * 1e3
    steady = run.t >= run.t[-1] - period - 1e-9
    if run.t[-1] < period:
        steady = np.ones_like(run.t, dtype=bool)
    out = {
        "max_abs_error_mm": _per_axis(np.max(np.abs(e_mm), axis=0)),
        "steady_max_abs_error_mm": _per_axis(np.max(np.abs(e_mm[steady]), axis=0)),
        "rms_error_mm": _per_axis(np.sqrt(np.mean(e_mm**2, axis=0))),
        "max_orientation_error_deg": float(np.degrees(np.max(np.linalg.norm(run.e[:, 3:], axis=1)))),
        "max_abs_torque_Nm": np.max(np.abs(run.tau), axis=0).tolist(),
        "velocity_rms_error": float(np.sqrt(np.mean((run.dq_hat - run.dq) ** 2))),
        "diverged": run.diverged,
        "status": run.status,
        "detail": run.detail,
        "t_end_s": float(run.t_stop),
        "wall_s": run.wall_s,
    }
    if run.controller == "nn":
        out["final_weight_norms"] = {name: float(run.diag[-1, diag_index(name)]) for name in DIAGNOSTICS[:-1]}
    return out


def table1_text(controllers: dict, paper: dict = PAPER_TABLE1, title: str = "Table 1 analogue") -> str:
    """Our maximum position errors beside the paper's, per axis (whole run and steady state)."""
    ids = [c for c in CONTROLLERS if c in controllers]
    lines = [f"{title}: maximum position error (mm), ours (whole run / last period) vs paper"]
    header = f"{'axis':<6}" + "".join(f"{CONTROLLER_NAMES[c]:>30}" for c in ids)
    lines.append(header)
    for a in AXES:
        cells = []
        for c in ids:
            m = controllers[c]
            cells.append(f"{m['max_abs_error_mm'][a]:8.2f} / {m['steady_max_abs_error_mm'][a]:6.2f} vs {paper[c][a]:5.1f}")
        lines.append(f"{a.upper():<6}" + "".join(f"{cell:>30}" for cell in cells))
    for c in ids:
        if controllers[c]["diverged"]:
            lines.append(f"{CONTROLLER_NAMES[c]} diverged: {controllers[c]['detail']}")
    return "\n".join(lines)
