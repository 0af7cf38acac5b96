"""Learning diagnostics of an NN run, from the compiled loop's log: weight norms and excitation.

The paper asserts that Ŵ and V̂ stay bounded (UUB) and draws their norms (its Fig. 2); whether the
weights converge to anything depends on whether the regressors are persistently exciting. Both are
read from what the generated loop logs at every logged instant (its ``diag``, :mod:`ospnn.codegen.controllers`):
the Frobenius norms ‖Ŵ‖, ‖V̂‖ of every network and the hidden layer σ̂ = σ(V̂ᵀz) of every network,
which multiplies the output error in the weight laws (38)-(45). Nothing here runs per control step
in Python: each figure is a few vectorised operations over the logged arrays.

Persistence of excitation (PE). A regressor φ(t) is persistently exciting with level α over
windows of length T when (1/T) ∫ₜ^{t+T} φ φᵀ dτ ≥ α I for every t. :func:`excitation_levels`
computes, per window of ``window_s`` (default 1 s) sliding by a tenth of it, the smallest
eigenvalue of the window's mean outer product (1/N_w) Σ σ̂ σ̂ᵀ over its N_w logged samples:
dimensionless, between 0 (some direction of the hidden layer's space is never excited in that
window, so the weights along it learn nothing there) and at most the largest mean σ̂ⱼ² ≤ 1. The
run's figure is its smallest value after the transient (``pe_min``), with the median and the last
window's.

Boundedness. ‖Ẑ‖ = sqrt(Σ ‖Ŵ‖² + ‖V̂‖²) over the four networks (the norm of the controller's whole
weight state, the same as ‖Z‖'s), its largest value, and whether it still grows at the end: the
largest ‖Ẑ‖ over the last 10 % of the run over the largest over the 10 % before, minus one
(positive while the envelope still rises; the norm swings with the trajectory's period, so its
envelope is compared, not two instants).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ospnn.core.results import Result
from ospnn.symbolic.problem import NETWORKS, diag_index, hidden_layer_columns

PE_WINDOW_S = 1.0
"""Length of the excitation windows (s)."""
PE_HOP_FRACTION = 0.1
"""Windows start every this fraction of their length."""
LAST_FRACTION = 0.1
"""The part of the run over which the growth of ‖Ẑ‖ is measured (the last tenth)."""

LEARNING_COLUMNS = ("max_weight_norm", "weight_growth_last_tenth", *(f"pe_min_{net}" for net in NETWORKS))
"""The learning columns of a sweep's ``runs`` table (:func:`learning_columns`; None for the
model-based controllers). Defined here only."""


@dataclass(frozen=True)
class NetworkLearning(Result):
    """One network's weights and excitation along a run."""

    max_W_norm: float
    """Largest ‖Ŵ‖_F along the run (dimensionless)."""
    max_V_norm: float
    """Largest ‖V̂‖_F along the run (dimensionless)."""
    final_W_norm: float
    """‖Ŵ‖_F at the end (dimensionless)."""
    final_V_norm: float
    """‖V̂‖_F at the end (dimensionless)."""
    pe_min: float | None
    """Smallest PE level (:func:`excitation_levels`) over the windows after the transient
    (dimensionless; None when no window lies after it)."""
    pe_median: float | None
    """Median PE level over those windows."""
    pe_final: float | None
    """The last window's PE level."""


@dataclass(frozen=True)
class LearningDiagnostics(Result):
    """The NN's weights and the excitation of its regressors along one run (:func:`learning_diagnostics`)."""

    networks: Mapping[str, NetworkLearning]
    """Per network (M, B, g, f)."""
    max_weight_norm: float
    """Largest ‖Ẑ‖ = sqrt(Σ ‖Ŵ‖² + ‖V̂‖²) along the run (dimensionless)."""
    final_weight_norm: float
    """‖Ẑ‖ at the end (dimensionless)."""
    weight_growth_last_tenth: float
    """max ‖Ẑ‖ over the last 10 % of the run / max over the 10 % before − 1 (dimensionless): positive
    while the envelope of the weights still rises."""
    pe_window_s: float
    """Length of the excitation windows (s)."""
    transient_s: float
    """The PE figures are over windows that start after this time (s)."""
    windows: int
    """Excitation windows after the transient."""


def transient_time(config) -> float:
    """The transient every steady figure leaves out: the trajectory's ramp and one period (s)."""
    return float(config.trajectory.ramp_time + config.trajectory.period)


def excitation_levels(t: np.ndarray, regressor: np.ndarray, window_s: float = PE_WINDOW_S,
                      hop_fraction: float = PE_HOP_FRACTION) -> tuple[np.ndarray, np.ndarray]:
    """The PE level of a sampled regressor over sliding windows.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times (s), evenly spaced.
    regressor : ndarray, shape (N, k)
        φ at each sample.
    window_s : float
        Window length (s): ``round(window_s / Δt)`` samples (at least one).
    hop_fraction : float
        Windows start every ``hop_fraction`` of their length (at least one sample).

    Returns
    -------
    start : ndarray, shape (W,)
        Start time of each window (s); empty when the run is shorter than one window.
    level : ndarray, shape (W,)
        λ_min((1/N_w) Σ φ φᵀ) over each window (units of φ squared), from sums over the window's
        own samples (no running sums, so a rank-deficient φ gives 0 to rounding).
    """
    t = np.asarray(t, dtype=float)
    phi = np.asarray(regressor, dtype=float)
    if phi.ndim != 2 or len(phi) != len(t):
        raise ValueError(f"regressor of shape {phi.shape} for {len(t)} sample times")
    if len(t) < 2:
        return np.zeros(0), np.zeros(0)
    step = float(np.median(np.diff(t)))
    width = max(1, int(round(window_s / step)))
    if width > len(t):
        return np.zeros(0), np.zeros(0)
    hop = max(1, int(round(hop_fraction * width)))
    starts = np.arange(0, len(t) - width + 1, hop)
    windows = np.lib.stride_tricks.sliding_window_view(phi, width, axis=0)[starts]  # (W, k, width)
    gram = np.einsum("wkn,wjn->wkj", windows, windows) / width
    return t[starts], np.linalg.eigvalsh(gram)[:, 0]


def weight_norm(diag: np.ndarray) -> np.ndarray:
    """‖Ẑ‖ = sqrt(Σ ‖Ŵ‖² + ‖V̂‖²) at each logged sample, shape (N,), from the ``diag`` columns."""
    columns = [diag_index(f"{layer}_{net}") for net in NETWORKS for layer in ("W", "V")]
    return np.sqrt(np.sum(diag[:, columns] ** 2, axis=1))


def learning_diagnostics(run, transient_s: float, window_s: float = PE_WINDOW_S) -> LearningDiagnostics:
    """:class:`LearningDiagnostics` of an NN run (a :class:`~ospnn.sim.compiled.RunResult` whose
    ``hidden_layers`` says where its ``diag`` holds the networks' σ̂).

    Raises
    ------
    ValueError
        The run's log holds no hidden layers (a model-based controller's run).
    """
    if not run.hidden_layers:
        raise ValueError(f"the {run.controller} run logs no hidden layers: learning diagnostics are the NN's")
    t, diag = run.t, run.diag
    columns = hidden_layer_columns(run.hidden_layers)
    networks, count = {}, 0
    for net in NETWORKS:
        starts, level = excitation_levels(t, diag[:, columns[net]], window_s)
        after = level[starts >= transient_s]
        count = len(after)
        w, v = diag[:, diag_index(f"W_{net}")], diag[:, diag_index(f"V_{net}")]
        networks[net] = NetworkLearning(
            max_W_norm=float(w.max()), max_V_norm=float(v.max()), final_W_norm=float(w[-1]),
            final_V_norm=float(v[-1]), pe_min=float(after.min()) if count else None,
            pe_median=float(np.median(after)) if count else None, pe_final=float(level[-1]) if len(level) else None)
    z = weight_norm(diag)
    return LearningDiagnostics(
        networks=networks, max_weight_norm=float(z.max()), final_weight_norm=float(z[-1]),
        weight_growth_last_tenth=envelope_growth(t, z),
        pe_window_s=float(window_s), transient_s=float(transient_s), windows=int(count))


def envelope_growth(t: np.ndarray, values: np.ndarray, fraction: float = LAST_FRACTION) -> float:
    """max of ``values`` over the last ``fraction`` of the run's time over its max over the
    ``fraction`` before, minus one (dimensionless; 0 when the earlier maximum is 0)."""
    span = fraction * (t[-1] - t[0])
    last = values[t >= t[-1] - span - 1e-12]
    before = values[(t >= t[-1] - 2 * span - 1e-12) & (t < t[-1] - span - 1e-12)]
    if not before.size or before.max() <= 0:
        return 0.0
    return float(last.max() / before.max() - 1.0)


def learning_columns(learning: LearningDiagnostics | None) -> dict[str, float | None]:
    """:data:`LEARNING_COLUMNS` of ``learning`` (all None without it: a model-based controller)."""
    if learning is None:
        return dict.fromkeys(LEARNING_COLUMNS)
    out = {"max_weight_norm": learning.max_weight_norm, "weight_growth_last_tenth": learning.weight_growth_last_tenth}
    out.update({f"pe_min_{net}": learning.networks[net].pe_min for net in NETWORKS})
    return out
