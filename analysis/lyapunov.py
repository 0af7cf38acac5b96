"""The ultimate bounds br, bZ̃ (56)-(57) over a family of ideal-weight fits, checked on a run and
tested, with V̇ of (47) evaluated exactly, at constructed states outside the bound.

What is computed exactly and what is an estimate:

* **Ideal weights Z (a choice, not a fact).** Each network keeps the controller's architecture
  and inputs (z_M = [1, q] -> vec Mx, z_B = [1, q, q̇] -> vec Bx, z_g = [1, q] -> gx and z_f ->
  fx with z_f as ``controllers.nn.friction_input`` sets it, :func:`ospnn.symbolic.problem.network_inputs`;
  sigmoid hidden layer of the configured size). A *fit* is a first layer V, held fixed, and
  the second layer W fitted by ridge-regularised linear least squares to the true Mx, Bx, gx,
  fx (the plant's π) over seeded samples of the region. Z stacks every W and V (the
  controller's state layout without ∫e); ZM = ‖Z‖ (Frobenius norm of all weights). ZM and wM,
  hence br and bZ̃, depend on the fit, so :func:`fit_family` tries every first layer of
  :func:`first_layer_choices` (the controller's seeded V0, V0 scaled, fresh seeded draws, a draw
  normalised to the region's inputs, the controller's own V̂ at the end of the run) and of
  :func:`trained_first_layers` (the seeded V0 and the run's V̂ trained further to lower the
  residual, :func:`train_first_layer`) with every ridge of :data:`DEFAULT_RIDGES`;
  :func:`analyse` reports the fit with the smallest br (and, apart, the one with the smallest
  bZ̃), the plain fit (seeded V0, no ridge), the smallest br among the fits that approximate
  every term (residuals at most :data:`GOOD_FIT_RESIDUAL`) and the best approximation, each with
  its residuals beside its bounds. Choosing the tightest of a family is legitimate: the theorem
  holds for any ideal weights with ‖w‖ ≤ wM.
* **wM (an estimate).** w of (36) is evaluated along the simulated NN run exactly as
  w = η − ξ (34): η = (Mx − M̂x) ẍr + (Bx − B̂x) ẋr + (gx − ĝx) + (fx − f̂x) from the true model
  and the logged estimates (17), ξ (35) from the ideal weights. wM is the largest ‖w(t)‖ over
  the whole run (transient included): a bound observed on one run, not proven for all states
  (:mod:`ospnn.analysis.theorem` maximises ‖w‖ over the region, and searches for a state where
  V̇ > 0 under the theorem's own assumptions).
* **Kv,m** = min(kv), **κ** = kappa, from the configuration. Kv mixes units (N s/m for
  position, N m s/rad for orientation); so do r and Z̃, as in the paper.
* **Run checks (estimates).** After the transient (default: ramp_time + one period), the
  fraction of logged time with ‖r(t)‖ ≤ br and ‖Z̃(t)‖ ≤ bZ̃; V of (47) along the run, dV/dt by
  central differences of the logged V and the fraction of the samples outside the bound set
  with dV/dt < 0 (``None`` when no sample lies outside: a statistic over an empty set is not
  reported). ``br_over_max_r`` = br / (largest post-transient ‖r‖) says how conservative br is.
* **Constructed states (exact at each state).** Joint states (q, q̇) sampled from the region
  and times t after the transient; half with ‖r‖ = 1.1-3 × br (a random direction, the weights
  a logged state of the run), half with Z̃ along a seeded random direction, ‖Z̃‖ = 1.1-3 × bZ̃
  (Ẑ = Z − Z̃, ‖r‖ log-uniform up to br); r is set through ∫e (r = ė + Λe + Λi∫e). At each,
  V̇ is the exact (to rounding) time derivative of V (47), V = ½ rᵀMx r + ½ Σ ‖W̃‖²/F +
  ½ Σ ‖Ṽ‖²/G, by CasADi forward-mode differentiation along the continuous-time closed loop:
  the plant q̈ = aba(q, q̇, τ − τf(q̇); π_plant) with the friction (6), τ the NN controller's own
  generated expression (14) (ideal sensing: it sees the true q̇), Ẑ' the weight laws (38)-(45)
  with e-modification and d∫e/dt = e, both taken from the same generated controller. Ṁx's term
  ½ rᵀṀx r is in it (Mx depends on q), so are the orientation error's true rate and every
  higher-order term (55) bounds. Not modelled: the sampled-data loop (ZOH torque, Euler
  weights at the control rate), the torque limit and non-ideal sensing. Reported: the fraction
  with V̇ < 0, the worst (largest) V̇ and its state, whether ‖w‖ ≤ wM held there (the theorem's
  assumption) and whether V̇ ≤ the right-hand side of (55). tests/test_lyapunov.py checks V̇
  against a central difference of V along the numpy reference loop (:mod:`ospnn.sim.reference`).
* **Frozen layers.** A zero adaptation gain F or G (config) freezes that layer at its initial
  weights; its term ½ ‖W̃‖²/F of (47) is then infinite but constant. It is left out of V, only
  for the frozen layer: V̇ is unchanged by dropping a constant, and the frozen layer's weight
  error still counts in ‖Z̃‖. Constructed states keep frozen layers at their initial weights
  (the only reachable value). With a frozen layer the theorem's hypothesis F, G > 0 fails, so
  br, bZ̃ are reported but not guaranteed even given wM.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.special import expit

from ospnn.analysis.evaluate import batch
from ospnn.core.config import NNConfig
from ospnn.core.results import Result, json_field
from ospnn.sim.compiled import dynamic_parameters
from ospnn.sim.learning import transient_time
from ospnn.symbolic.problem import NETWORKS, network_inputs, nn_initial_state, nn_layout
from ospnn.symbolic.trajectory import circle

DEFAULT_RIDGES = (0.0, 1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 3e-2, 0.1, 0.3, 1.0)
"""Relative ridge weights of the family (times the largest squared singular value of σ(zV))."""
PLAIN_FIRST_LAYER = "seeded V0"
"""The label of the controller's own seeded first layer (the plain fit's)."""
DEFAULT_CONSTRUCTED = 240
"""Constructed states outside the bound (half with ‖r‖ > br, half with ‖Z̃‖ > bZ̃)."""
OUTSIDE_SCALE = (1.1, 3.0)
"""Constructed ‖r‖ (or ‖Z̃‖) is this range times br (or bZ̃), uniform."""
_DEFAULT_FRICTION_INPUT = NNConfig().friction_input


@dataclass(frozen=True)
class FitResidual(Result):
    """How well one network's ideal weights fit the true term over the region."""

    relative_rms: float
    """RMS residual / RMS target (dimensionless)."""
    max_abs: float
    """Largest absolute residual (units of the target)."""
    rank: int
    """Rank of the regression matrix."""


@dataclass(frozen=True)
class FitSummary(Result):
    """One ideal-weight fit of the family and its bounds (estimates: wM from one run)."""

    first_layer: str
    """The fixed first layer: ``"seeded V0"``, ``"V0 x 0.5"``, ``"draw 1"``, ``"normalised draw"``,
    ``"learned V(T)"``, ... (:func:`first_layer_choices`)."""
    ridge: float
    """Relative ridge of the second layer's least squares (dimensionless; 0: plain, minimum-norm)."""
    ZM: float
    """‖Z‖ of the fit (dimensionless)."""
    wM: float
    """Largest ‖w‖ along the run with this fit (N, N m mixed)."""
    br: float
    """b_r (56) (m/s, rad/s mixed)."""
    bZ: float
    """b_Z̃ (57) (dimensionless)."""
    max_relative_rms: float
    """The worst network's RMS residual / RMS target over the fit samples (dimensionless)."""
    residuals: Mapping[str, float] = field(default_factory=dict)
    """Each network's (M, B, g, f) RMS residual / RMS target over the fit samples (dimensionless):
    printed beside the bounds, so that a tight bound on a poor fit shows as such."""

    def describe(self) -> str:
        """The fit's first layer and ridge weight, in words."""
        return f"first layer {self.first_layer}, relative ridge {self.ridge:g}"

    def residuals_text(self) -> str:
        """``"M 0.23, B 0.94, g 0.18, f 0.98"``: the relative residuals, for tables and lines."""
        return ", ".join(f"{net} {value:.2g}" for net, value in self.residuals.items())


GOOD_FIT_RESIDUAL = 0.5
"""A fit whose every network's relative RMS residual is at most this is "good" (the ideal weights
approximate the terms); the figures give the tightest b_r among the good fits beside the tightest
of all."""


@dataclass(frozen=True)
class RunBounds(Result):
    """The ultimate bounds (56)-(57) for one fit and how often the run respects them
    (:func:`check_bounds`); r, Z̃ and the bounds in the paper's mixed units."""

    ZM: float
    """Bound on the ideal weights ‖Z‖ ≤ Z_M (dimensionless)."""
    wM: float
    """Bound on the whole error ‖w‖ ≤ w_M (37), the largest along the run (N, N m mixed)."""
    Kv_m: float
    """Smallest eigenvalue of the NN controller's Kv over the task's rows (N s/m or N m s/rad: mixed)."""
    kappa: float
    """e-modification gain κ (dimensionless)."""
    br: float
    """b_r = (w_M + κ Z_M²/4) / Kv,m (56) (m/s, rad/s mixed)."""
    bZ: float
    """b_Z̃ = sqrt(w_M/κ + Z_M²/4) + Z_M/2 (57) (dimensionless)."""
    transient_s: float
    """Seconds excluded from the r and Z̃ fractions (s)."""
    fraction_r_within_br: float | None
    """Fraction of the post-transient samples with ‖r‖ ≤ b_r (None: no such samples)."""
    fraction_Z_within_bZ: float | None
    """The same for ‖Z̃‖ ≤ b_Z̃."""
    fraction_Vdot_negative_outside: float | None
    """Fraction of the run's samples outside the bound set with dV/dt < 0 (central differences
    of the logged V; None when no sample is outside)."""
    samples_outside: int
    """Run samples outside the bound set."""
    fraction_Vdot_negative_all: float | None
    """Fraction of all run samples with dV/dt < 0."""
    max_r_norm_post_transient: float | None
    """Largest ‖r‖ after the transient (m/s, rad/s mixed)."""
    br_over_max_r: float | None
    """b_r / the largest post-transient ‖r‖ (dimensionless): how conservative b_r is (None
    without post-transient samples)."""
    max_Z_tilde_norm: float
    """Largest ‖Z̃‖ along the run (dimensionless)."""
    wM_post_transient: float | None
    """Largest ‖w‖ after the transient (N, N m mixed)."""
    max_eta_norm: float
    """Largest ‖η‖ (17) along the run (N, N m mixed)."""
    r_consistency: float
    """Largest |‖r‖ recomputed − ‖r‖ the controller logged| (a check of the reconstruction)."""


@dataclass(frozen=True)
class ConstructedState(Result):
    """The constructed state with the largest V̇."""

    kind: str
    """``"r"`` (‖r‖ put outside b_r) or ``"Z"`` (‖Z̃‖ put outside b_Z̃)."""
    scale: float
    """‖r‖ / b_r or ‖Z̃‖ / b_Z̃ it was constructed at (dimensionless)."""
    t: float
    """Time (s)."""
    q: tuple[float, ...]
    """Joint positions (rad)."""
    dq: tuple[float, ...]
    """Joint velocities (rad/s)."""
    r_norm: float
    """‖r‖ (m/s, rad/s mixed)."""
    Z_tilde_norm: float
    """‖Z̃‖ (dimensionless)."""
    w_norm: float
    """‖w‖ there (N, N m mixed), against the run's w_M."""
    V: float
    """V (47) there."""
    Vdot: float
    """Exact V̇ (1/s times V's units)."""
    Vdot_r: float
    """Its part d/dt ½ rᵀMx r."""
    Vdot_Z: float
    """Its part d/dt of the weight terms."""
    rhs_55: float
    """The right-hand side of (55) there, with w_M."""


@dataclass(frozen=True)
class ConstructionEvidence(Result):
    """How the states were constructed (the appendix prints it)."""

    max_w_norm: float | None
    """The largest ‖w‖ over the outside states (N, N m mixed)."""
    scale_range: tuple[float, float]
    """‖r‖ / b_r (or ‖Z̃‖ / b_Z̃) is uniform in this range."""
    seed: int
    """Seed of the construction."""
    what: str
    """What is computed, in words."""


@dataclass(frozen=True)
class ConstructedStateCheck(Result):
    """V̇ of (47) evaluated exactly at constructed states outside the bound set (see
    :func:`check_constructed`). Fractions are None over an empty set."""

    count: int
    """States constructed."""
    count_outside: int
    """Of them, outside the set {‖r‖ ≤ b_r and ‖Z̃‖ ≤ b_Z̃}: all by construction, except ‖Z̃‖ states
    whose layers are all frozen (they keep their initial weights; the statistics skip them)."""
    count_r_outside: int
    """Constructed with ‖r‖ > b_r."""
    count_Z_outside: int
    """Constructed with ‖Z̃‖ > b_Z̃."""
    fraction_Vdot_negative: float | None
    """Fraction of the outside states with V̇ < 0 (the theorem claims 1)."""
    fraction_Vdot_negative_r_outside: float | None
    """The same, over the ‖r‖ > b_r states."""
    fraction_Vdot_negative_Z_outside: float | None
    """The same, over the ‖Z̃‖ > b_Z̃ states."""
    fraction_w_within_wM: float | None
    """Fraction of the outside states where ‖w‖ ≤ w_M, the theorem's assumption, held."""
    fraction_Vdot_negative_where_w_within_wM: float | None
    """Fraction with V̇ < 0 among those."""
    fraction_within_55: float | None
    """Fraction with V̇ ≤ the right-hand side of (55) (with w_M)."""
    worst_Vdot: float | None
    """The largest V̇ over the outside states."""
    worst: ConstructedState | None
    """Where it is attained."""
    evidence: ConstructionEvidence = json_field(flatten=True)


@dataclass(frozen=True)
class LyapunovEvidence(Result):
    """What the Lyapunov figures rest on, in words and numbers (the appendix prints it)."""

    family_size: int
    """Fits tried."""
    first_layer: str
    """The chosen fit's first layer and the family, in words."""
    second_layer: str
    """How the second layer was fitted."""
    ridge: float
    """The chosen fit's relative ridge."""
    friction_input: str
    """``controllers.nn.friction_input`` of the fitted friction network."""
    frozen_layers: tuple[str, ...]
    """Layers whose adaptation gain is 0 (``"W_M"``, ``"V_f"``, ...)."""
    theorem_hypotheses: str
    """Whether the theorem's hypotheses F, G > 0 hold."""
    fit_samples: int
    """States of the region the fits used."""
    run_status: str
    """The analysed NN run's status."""
    run_duration_s: float
    """Its simulated time (s)."""
    assumption: str
    """What is estimated rather than certified, in words."""


@dataclass(frozen=True)
class LyapunovSignals:
    """Time series along a logged NN run (:func:`run_signals`), each of length N, for plots."""

    t: np.ndarray
    """Time (s)."""
    r: np.ndarray
    """r (N, m) (m/s, rad/s mixed), recomputed from the run."""
    r_norm: np.ndarray
    """‖r‖."""
    r_norm_logged: np.ndarray
    """The controller's own ‖r‖."""
    Z_tilde_norm: np.ndarray
    """‖Z̃‖ = ‖Z − Ẑ‖ with the fit's ideal weights (dimensionless)."""
    eta_norm: np.ndarray
    """‖η‖ (17)."""
    xi_norm: np.ndarray
    """‖ξ‖ (35)."""
    w_norm: np.ndarray
    """‖w‖ = ‖η − ξ‖ (37)."""
    V: np.ndarray
    """The Lyapunov function (47), frozen layers' terms left out."""


@dataclass(frozen=True)
class LyapunovFigures(Result):
    """The ultimate bounds (55)-(57) for the tightest of a family of ideal-weight fits, how often
    the run respects them, and V̇ at constructed states outside them (estimates, not certified;
    see the module docstring). r, Z̃ and the bounds are in the paper's mixed units."""

    bounds: RunBounds = json_field(flatten=True)
    """b_r, b_Z̃ of the chosen (tightest b_r) fit and the run's fractions."""
    fraction_run_in_region: float
    """Fraction of the run's samples inside the verification region."""
    fit_residuals: Mapping[str, FitResidual]
    """Per network (M, B, g, f), of the chosen fit."""
    fit: FitSummary
    """The chosen fit: the family's smallest b_r."""
    plain_fit: FitSummary
    """The plain fit: the controller's seeded V0, second layer at the requested ridge (0 by default)."""
    tightest_bZ_fit: FitSummary
    """The family's smallest b_Z̃ (often the same fit)."""
    good_fit: FitSummary | None
    """The smallest b_r among the fits whose every residual is at most :data:`GOOD_FIT_RESIDUAL`
    (None when no fit is that good)."""
    best_residual_fit: FitSummary
    """The fit of the smallest worst residual: how well the architecture can approximate the terms,
    and what its bounds are."""
    family: tuple[FitSummary, ...]
    """Every fit tried: each first layer with each ridge."""
    constructed_states: ConstructedStateCheck
    """V̇ at constructed states outside the bound."""
    evidence: LyapunovEvidence = json_field(flatten=True)


@dataclass(frozen=True)
class IdealWeights:
    """Fitted ideal weights per network: W (k x m), V (l x k), the fit residuals, and the fit's
    description (``first_layer`` label, relative ``ridge``)."""

    W: dict
    V: dict
    residuals: Mapping[str, FitResidual]
    first_layer: str = PLAIN_FIRST_LAYER
    ridge: float = 0.0

    @property
    def ZM(self) -> float:
        """‖Z‖: Frobenius norm of all ideal weights W and V together."""
        return float(np.sqrt(sum(np.sum(self.W[n] ** 2) + np.sum(self.V[n] ** 2) for n in NETWORKS)))

    def describe(self) -> str:
        """The fit's first layer and ridge weight, in words."""
        return f"first layer {self.first_layer}, relative ridge {self.ridge:g}"


def sigmoid(x: np.ndarray) -> np.ndarray:
    """The logistic sigmoid 1 / (1 + exp(−x)) of the networks' hidden layer, elementwise, without overflow
    for large |x|."""
    return expit(x)


def network_input(net: str, q: np.ndarray, dq: np.ndarray, friction_input: str = _DEFAULT_FRICTION_INPUT) -> np.ndarray:
    """z for network ``net`` at N states, shape (N, l): the leading 1, then q and/or q̇ as
    :func:`~ospnn.symbolic.problem.network_inputs` says for ``friction_input`` (the
    configuration's ``controllers.nn.friction_input``; default: the configuration default)."""
    signals = {"q": np.atleast_2d(q), "dq": np.atleast_2d(dq)}
    names = network_inputs(friction_input)[net]
    return np.hstack([np.ones((len(signals["q"]), 1)), *(signals[x] for x in names)])


def vec(A: np.ndarray) -> np.ndarray:
    """Column-major vec of (N, n, n) matrices, shape (N, n²): entry (i, j) at index i + n j."""
    return A.transpose(0, 2, 1).reshape(len(A), -1)


def network_targets(model, q: np.ndarray, dq: np.ndarray, pi: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """True vec Mx, vec Bx (N, m²), gx, fx (N, m) at N states (the networks' targets).

    ``pi``: the dynamic parameters (the plant's π_plant); None: the model's nominal Functions.
    """
    f = model.functions
    if pi is None:
        Mx, Bx, gx = batch(f["Mx"], q), batch(f["Bx"], q, dq), batch(f["gx"], q)
    else:
        P = np.broadcast_to(np.asarray(pi, dtype=float), (len(q), len(pi)))
        Mx, Bx, gx = batch(f["Mx_p"], q, P), batch(f["Bx_p"], q, dq, P), batch(f["gx_p"], q, P)
    return {"M": vec(Mx), "B": vec(Bx), "g": gx, "f": batch(f["fx"], q, dq)}


def _residual(Y: np.ndarray, E: np.ndarray, rank: int) -> FitResidual:
    return FitResidual(relative_rms=float(np.linalg.norm(E) / max(np.linalg.norm(Y), 1e-300)),
                       max_abs=float(np.abs(E).max()), rank=int(rank))


def _thin_svd(Phi: np.ndarray, Y: np.ndarray, block: int = 200) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(s, Vᵀ, UᵀY) of the thin SVD Phi = U diag(s) Vᵀ, through a blocked Householder QR (TSQR).

    As accurate as ``np.linalg.svd(Phi)``; built from small LAPACK calls because OpenBLAS runs
    the tall SVD multithreaded, which stalls (0.3 ms -> 80 ms) on a machine already loaded.
    """
    Rs, QtY = [], []
    for i in range(0, len(Phi), block):
        Q, R = np.linalg.qr(Phi[i:i + block])
        Rs.append(R)
        QtY.append(Q.T @ Y[i:i + block])
    Q, R = np.linalg.qr(np.vstack(Rs))
    Ur, s, Vt = np.linalg.svd(R, full_matrices=False)
    return s, Vt, Ur.T @ (Q.T @ np.vstack(QtY))


def ridge_fits(Phi: np.ndarray, Y: np.ndarray, ridges) -> list[tuple[np.ndarray, FitResidual]]:
    """W (k x m) for Y ≈ Phi W at every relative ridge, from one SVD of Phi (N x k).

    Ridge λ minimises ‖Y − Phi W‖² + λ s_max² ‖W‖² (s_max: Phi's largest singular value);
    λ = 0 is the minimum-norm least squares (singular values below numpy's lstsq cut-off,
    eps · max(N, k) · s_max, dropped). Returns ``[(W, residual), ...]`` in ``ridges``' order.
    """
    s, Vt, UtY = _thin_svd(Phi, Y)
    s_max = s[0] if s.size else 0.0
    out = []
    for ridge in ridges:
        if ridge > 0:
            gain = s / (s**2 + ridge * s_max**2)
            rank = int(np.sum(s > 0))
        else:
            keep = s > np.finfo(float).eps * max(Phi.shape) * s_max
            gain = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
            rank = int(keep.sum())
        W = Vt.T @ (gain[:, None] * UtY)
        out.append((W, _residual(Y, Y - Phi @ W, rank)))
    return out


def fit_second_layer(V: np.ndarray, z: np.ndarray, Y: np.ndarray, ridge: float = 0.0):
    """Least-squares W (k x m) for Y ≈ σ(z V) W with V (l x k) fixed.

    Parameters
    ----------
    V : ndarray, shape (l, k)
    z : ndarray, shape (N, l)
    Y : ndarray, shape (N, m)
    ridge : float
        Tikhonov weight relative to the largest squared singular value of σ(z V) (0: plain
        least squares, minimum-norm).

    Returns
    -------
    W : ndarray, shape (k, m)
    residual : FitResidual
        ``relative_rms`` ‖Y − ŶW‖_F / ‖Y‖_F, ``max_abs`` (units of the target), ``rank``.
    """
    return ridge_fits(sigmoid(z @ V), Y, (ridge,))[0]


def _dims(config) -> tuple[int, int]:
    """(joints n, task rows m) of ``config``: the centre configuration's length, 6 or 3 by ``model.task``."""
    return len(config.trajectory.centre_configuration), (6 if config.model.task == "pose" else 3)


def _layout(config):
    n, m = _dims(config)
    return nn_layout(n, config.controllers.nn, m)


def initial_first_layers(config) -> dict[str, np.ndarray]:
    """The controller's seeded V0 per network, each (l x k)."""
    cfg = config.controllers.nn
    n, m = _dims(config)
    return unpack_weights(nn_initial_state(n, cfg, m), nn_layout(n, cfg, m))[1]


def first_layer_choices(config, z: dict[str, np.ndarray], learned: dict | None = None,
                        seeds: tuple[int, ...] = (1, 2), scales: tuple[float, ...] = (0.5, 2.0)) -> dict[str, dict]:
    """The family's first layers, ``{label: {net: V (l x k)}}``.

    * ``"seeded V0"``: the controller's initial first layer (the plain fit's);
    * ``"V0 x s"`` for each of ``scales``;
    * ``"draw <seed>"``: fresh uniform draws in [-v_init, v_init] (seeds offset from the controller's);
    * ``"normalised draw"``: uniform [-1, 1] weights on the inputs standardised over the fit
      samples ``z`` (mean removed through the bias, scaled by the inverse standard deviation),
      so every hidden unit works in the sigmoid's active range over the region;
    * ``"learned V(T)"``: the controller's own V̂ at the end of the run, when ``learned`` is given.
    """
    cfg = config.controllers.nn
    V0 = initial_first_layers(config)
    out = {PLAIN_FIRST_LAYER: V0}
    for s in scales:
        out[f"V0 x {s:g}"] = {n: s * V0[n] for n in NETWORKS}
    for seed in seeds:
        rng = np.random.default_rng([cfg.seed, seed])
        out[f"draw {seed}"] = {n: rng.uniform(-cfg.v_init, cfg.v_init, V0[n].shape) for n in NETWORKS}
    rng = np.random.default_rng([cfg.seed, 1000])
    norm = {}
    for n in NETWORKS:
        zn = z[n][:, 1:]
        mu, sd = zn.mean(axis=0), zn.std(axis=0)
        sd = np.where(sd > 1e-12, sd, 1.0)
        R = rng.uniform(-1.0, 1.0, V0[n].shape)
        rows = R[1:] / sd[:, None]
        norm[n] = np.vstack([R[:1] - mu @ rows, rows])
    out["normalised draw"] = norm
    if learned is not None:
        out["learned V(T)"] = {n: np.array(learned[n]) for n in NETWORKS}
    return out


TRAINED_FIRST_LAYER_RIDGES = (1e-5, 1e-4)
"""Relative first-layer ridges ρ_V of the trained first layers (:func:`train_first_layer`)."""
TRAINING_SECOND_LAYER_RIDGE = 1e-6
"""Relative second-layer ridge while the first layer is trained (it keeps W finite where the
hidden units become nearly collinear; the family then refits W at every ridge)."""
TRAINING_ITERATIONS = 15
"""Levenberg-Marquardt steps of :func:`train_first_layer`."""
TRAINING_SAMPLES = 600
"""Fit samples the first layer is trained on (the first ones; the second layer uses them all)."""
TRAINED_FROM = (PLAIN_FIRST_LAYER, "learned V(T)")
"""The first layers the training starts from (those of the family that exist)."""


def _regularised_fit(V: np.ndarray, z: np.ndarray, Y: np.ndarray, rho_V: float, ridge_W: float):
    """(W, E, cost) for the first layer V: W the ridge least squares (relative ``ridge_W``),
    E = Y − σ(zV) W, cost = ‖E‖² + ridge_W s_max² ‖W‖² + rho_V ‖Y‖² ‖V‖²."""
    Phi = sigmoid(z @ V)
    s = _thin_svd(Phi, Y)[0]
    W = ridge_fits(Phi, Y, (ridge_W,))[0][0]
    E = Y - Phi @ W
    cost = np.sum(E**2) + ridge_W * (s[0] ** 2 if s.size else 0.0) * np.sum(W**2) + rho_V * np.sum(Y**2) * np.sum(V**2)
    return W, E, float(cost)


def train_first_layer(V0: np.ndarray, z: np.ndarray, Y: np.ndarray, rho_V: float,
                      ridge_W: float = TRAINING_SECOND_LAYER_RIDGE,
                      iterations: int = TRAINING_ITERATIONS) -> np.ndarray:
    """The first layer V (l x k) that lowers the fit's residual, from ``V0``.

    Variable projection: for each V the second layer is its ridge least squares W(V), so the
    cost ‖Y − σ(zV) W(V)‖² + ridge_W s_max² ‖W‖² + rho_V ‖Y‖² ‖V‖² depends on V alone, and
    Levenberg-Marquardt steps minimise it with Kaufman's Jacobian: the derivative of the
    residual along V_lj is −P⊥ (z_l σ'_j) W_j, P⊥ the projector off the span of σ(zV), so the
    Gauss-Newton matrix is H = (AᵀA) ∘ (W Wᵀ) with A the projected z_l σ'_j columns (l k of
    them); the step solves (H + μ λmax(H) I + ρ_V ‖Y‖² I) δ = −∇cost / 2. A step is kept only when
    it lowers the cost (μ then shrinks; else it grows and the step is retried); the first-layer
    ridge keeps V from growing without bound (steep units for friction's sign would make Z_M,
    hence b_r, useless).

    Parameters
    ----------
    V0 : ndarray, shape (l, k)
    z : ndarray, shape (N, l)
    Y : ndarray, shape (N, m)
    rho_V, ridge_W : float
        Relative ridges of the first and (while training) second layer.
    iterations : int
        Levenberg-Marquardt steps at most.

    Returns
    -------
    V : ndarray, shape (l, k)
        Never of a higher cost than ``V0``.
    """
    V = np.array(V0, dtype=float)
    N, l = z.shape
    k = V.shape[1]
    node = np.tile(np.arange(k), l)  # hidden node of each entry of V.ravel() (index li k + j)
    lam_V = rho_V * float(np.sum(Y**2))
    W, E, cost = _regularised_fit(V, z, Y, rho_V, ridge_W)
    damping = 1e-3
    for _ in range(iterations):
        Phi = sigmoid(z @ V)
        raw = (z[:, :, None] * (Phi * (1 - Phi))[:, None, :]).reshape(N, l * k)  # z_l σ'_j
        Q = np.linalg.qr(Phi)[0]
        A = raw - Q @ (Q.T @ raw)
        H = (A.T @ A) * (W @ W.T)[np.ix_(node, node)]
        g = np.einsum("na,na->a", raw, (E @ W.T)[:, node]) - lam_V * V.ravel()
        # one eigendecomposition per step: every damping tried is then a product, not a factorisation
        values, vectors = np.linalg.eigh(H)
        scale = max(float(values[-1]), 1e-300)
        projected = vectors.T @ g
        while damping < 1e8:
            step = vectors @ (projected / (np.maximum(values, 0.0) + (damping + 1e-12) * scale + lam_V))
            V_new = V + step.reshape(l, k)
            W_new, E_new, cost_new = _regularised_fit(V_new, z, Y, rho_V, ridge_W)
            if cost_new < cost:
                V, W, E, cost = V_new, W_new, E_new, cost_new
                damping = max(damping / 4, 1e-12)
                break
            damping *= 4
        else:
            break
    return V


def trained_first_layers(first_layers: Mapping[str, dict], z: dict[str, np.ndarray], targets: dict[str, np.ndarray],
                         rhos=TRAINED_FIRST_LAYER_RIDGES, samples: int = TRAINING_SAMPLES) -> dict[str, dict]:
    """``{"<start> trained, rho_V <ρ>": {net: V}}``: :func:`train_first_layer` from each first
    layer of ``first_layers`` named in :data:`TRAINED_FROM`, at each first-layer ridge, on the
    first ``samples`` fit samples."""
    out = {}
    for label in TRAINED_FROM:
        if label not in first_layers:
            continue
        for rho in rhos:
            out[f"{label} trained, rho_V {rho:g}"] = {
                net: train_first_layer(first_layers[label][net], z[net][:samples], targets[net][:samples], rho)
                for net in NETWORKS}
    return out


def fit_ideal_weights(model, config, q: np.ndarray, dq: np.ndarray, ridge: float = 0.0,
                      V: dict | None = None, targets: dict | None = None) -> IdealWeights:
    """Fit every network's W to its true term over the states (q, dq) (N, n), first layer fixed.

    ``V`` defaults to the controller's seeded V0; ``targets`` to :func:`network_targets` at π_plant.
    """
    V = initial_first_layers(config) if V is None else V
    targets = network_targets(model, q, dq, dynamic_parameters(model, config)[0]) if targets is None else targets
    fi = config.controllers.nn.friction_input
    W, res = {}, {}
    for net in NETWORKS:
        W[net], res[net] = fit_second_layer(V[net], network_input(net, q, dq, fi), targets[net], ridge)
    return IdealWeights(W=W, V={n: V[n] for n in NETWORKS}, residuals=res, ridge=float(ridge))


def fit_family(first_layers: dict[str, dict], z: dict[str, np.ndarray], targets: dict[str, np.ndarray],
               ridges=DEFAULT_RIDGES) -> list[IdealWeights]:
    """Every first layer of ``first_layers`` with every ridge: ``len(first_layers) * len(ridges)`` fits
    (one SVD per first layer and network)."""
    family = []
    for label, V in first_layers.items():
        per_net = {net: ridge_fits(sigmoid(z[net] @ V[net]), targets[net], ridges) for net in NETWORKS}
        for i, ridge in enumerate(ridges):
            family.append(IdealWeights(W={n: per_net[n][i][0] for n in NETWORKS}, V={n: V[n] for n in NETWORKS},
                                       residuals={n: per_net[n][i][1] for n in NETWORKS},
                                       first_layer=label, ridge=float(ridge)))
    return family


def unpack_weights(s: np.ndarray, layout) -> tuple[dict, dict]:
    """W (…, k, m) and V (…, l, k) per network from controller state(s) s (…, ns)."""
    sl = layout.slices()
    s = np.asarray(s)
    W, V = {}, {}
    for net, k, l, m in zip(NETWORKS, layout.hidden, layout.inputs, layout.outputs):
        W[net] = np.swapaxes(s[..., sl[f"W_{net}"]].reshape(s.shape[:-1] + (m, k)), -1, -2)
        V[net] = np.swapaxes(s[..., sl[f"V_{net}"]].reshape(s.shape[:-1] + (k, l)), -1, -2)
    return W, V


def pack_weights(W: dict, V: dict, layout) -> np.ndarray:
    """Inverse of :func:`unpack_weights` for one state; ∫e set to zero."""
    sl = layout.slices()
    s = np.zeros(sl["size"])
    for net in NETWORKS:
        s[sl[f"W_{net}"]] = W[net].T.ravel()
        s[sl[f"V_{net}"]] = V[net].T.ravel()
    return s


def ultimate_bounds(wM: float, ZM: float, Kv_m: float, kappa: float) -> tuple[float, float]:
    """br (56) and bZ̃ (57)."""
    br = (wM + kappa * ZM**2 / 4) / Kv_m
    bZ = np.sqrt(wM / kappa + ZM**2 / 4) + ZM / 2
    return float(br), float(bZ)


def smallest_kv(config) -> float:
    """Kv,m: the smallest of the NN's Kv over the task's rows (all six for the pose task, the three
    position rows for the position task) (N s/m or N m s/rad)."""
    return float(min(config.controllers.nn.kv[:_dims(config)[1]]))


def inverse_gains(config) -> tuple[np.ndarray, np.ndarray]:
    """1/F and 1/G per network for V (47); 0 where the gain is 0 (a frozen layer: its term is
    left out, see the module docstring)."""
    cfg = config.controllers.nn
    F, G = np.asarray(cfg.F, dtype=float), np.asarray(cfg.G, dtype=float)
    return (np.where(F > 0, 1.0 / np.where(F > 0, F, 1.0), 0.0), np.where(G > 0, 1.0 / np.where(G > 0, G, 1.0), 0.0))


def frozen_layers(config) -> list[str]:
    """``["W_M", "V_f", ...]``: the layers whose adaptation gain is 0."""
    cfg = config.controllers.nn
    return ([f"W_{n}" for n, g in zip(NETWORKS, cfg.F) if g == 0]
            + [f"V_{n}" for n, g in zip(NETWORKS, cfg.G) if g == 0])


# ----------------------------------------------------------------------------- w = η − ξ at many states


@dataclass(frozen=True)
class StateTerms:
    """What w (36) needs at N states that does not depend on the ideal weights.

    ``z`` (N, l), ``W_hat`` (N, k, m_out), ``V_hat`` (N, l, k), ``pre_hat`` = V̂ᵀz and ``sig_hat``
    (N, k), ``y_hat`` (N, m_out) per network; ``regress`` the vector each matrix network
    multiplies (ẍr for M, ẋr for B), (N, m); ``eta`` (N, m) = η of (17) from the true terms.
    """

    z: dict
    W_hat: dict
    V_hat: dict
    pre_hat: dict
    sig_hat: dict
    y_hat: dict
    regress: dict
    eta: np.ndarray
    W_hat_sig_prime: dict
    """Ŵ ∘ σ̂' (N, k, m_out): ξ's first-layer term is Σ_k of it times Ṽᵀz."""
    base: dict
    """ŷ + Ŵᵀ(σ̂' ∘ V̂ᵀz) (N, m_out): the part of ξ's output that no fit changes (subtracted)."""
    m: int = field(default=6)


def _apply(net: str, y: np.ndarray, regress: dict, m: int) -> np.ndarray:
    """A network's output y (N, m_out) as its force (N, m): Y a for the matrix networks, y else."""
    if net in regress:
        return np.einsum("nji,nj->ni", y.reshape(len(y), m, m), regress[net])
    return y


def state_terms(config, q, dq_seen, truth: dict, xdot_r, xddot_r, W_hat: dict, V_hat: dict) -> StateTerms:
    """:class:`StateTerms` at N states: the controller sees ``dq_seen``; ``truth`` from
    :func:`network_targets` at the true state."""
    fi = config.controllers.nn.friction_input
    m = xdot_r.shape[1]
    regress = {"M": xddot_r, "B": xdot_r}
    z, pre, sig, yh, A, base = {}, {}, {}, {}, {}, {}
    eta = np.zeros_like(xdot_r)
    for net in NETWORKS:
        z[net] = network_input(net, q, dq_seen, fi)
        pre[net] = np.einsum("nlk,nl->nk", V_hat[net], z[net])
        sig[net] = sigmoid(pre[net])
        yh[net] = np.einsum("nkm,nk->nm", W_hat[net], sig[net])
        A[net] = W_hat[net] * (sig[net] * (1 - sig[net]))[:, :, None]
        base[net] = yh[net] + np.einsum("nkm,nk->nm", A[net], pre[net])
        eta += _apply(net, truth[net] - yh[net], regress, m)
    return StateTerms(z=z, W_hat=W_hat, V_hat=V_hat, pre_hat=pre, sig_hat=sig, y_hat=yh, regress=regress,
                      eta=eta, W_hat_sig_prime=A, base=base, m=m)


def whole_error(terms: StateTerms, ideal: IdealWeights, inv_F=None, inv_G=None,
                norms: bool = True) -> dict[str, np.ndarray]:
    """w = η − ξ (34)-(36) at the states of ``terms`` for the ideal weights ``ideal``.

    ξ = Σ [W̃ᵀσ̂ + Ŵᵀ(σ̂' ∘ Ṽᵀz)] applied to the regressors (35). Returns ``w``, ``xi`` (N, m) and,
    with ``norms``, ``Z_tilde_norm`` (N,) and ``lyap_weights`` (N,) = ½ Σ ‖W̃‖²/F + ½ Σ ‖Ṽ‖²/G,
    the weight part of V (47) for ``inv_F``, ``inv_G`` (:func:`inverse_gains`; default: the
    weights left out, zeros).
    """
    N = len(terms.eta)
    xi = np.zeros_like(terms.eta)
    zt2 = np.zeros(N)
    lyap = np.zeros(N)
    for idx, net in enumerate(NETWORKS):
        W, V = ideal.W[net], ideal.V[net]
        Wh = terms.W_hat[net]
        # W̃ᵀσ̂ + Ŵᵀ(σ̂' ∘ Ṽᵀz) = Wᵀσ̂ + (Ŵ∘σ̂')ᵀ(Vᵀz) − base; einsum, not BLAS (whose threads stall under load)
        xi_y = (np.einsum("nk,km->nm", terms.sig_hat[net], W)
                + np.einsum("nkm,nk->nm", terms.W_hat_sig_prime[net], np.einsum("nl,lk->nk", terms.z[net], V))
                - terms.base[net])
        xi += _apply(net, xi_y, terms.regress, terms.m)
        if norms:
            w2 = np.sum((W[None] - Wh) ** 2, axis=(1, 2))
            v2 = np.sum((V[None] - terms.V_hat[net]) ** 2, axis=(1, 2))
            zt2 += w2 + v2
            if inv_F is not None:
                lyap += 0.5 * (w2 * inv_F[idx] + v2 * inv_G[idx])
    out = {"w": terms.eta - xi, "xi": xi}
    if norms:
        out.update({"Z_tilde_norm": np.sqrt(zt2), "lyap_weights": lyap})
    return out


def _run_tracking(model, config, scenario, run):
    """r, ẋr, ẍr (N, m) along a logged run (the controller's own, from the seen velocity)."""
    cfg = config.controllers.nn
    n, m = _dims(config)
    sl = _layout(config).slices()
    t, q, dq_seen = run.t, run.q, run.dq_hat
    lam, lam_i = np.asarray(cfg.lam)[:m], np.asarray(cfg.lam_i)[:m]
    _, v_d, a_d = circle(t[:, None], scenario.circle)
    xdot_d = np.hstack([v_d, np.zeros_like(v_d)])[:, :m]
    xddot_d = np.hstack([a_d, np.zeros_like(a_d)])[:, :m]
    J = batch(model.functions["J"], q)[:, :m]
    e = run.e[:, :m]
    e_dot = xdot_d - np.einsum("nij,nj->ni", J, dq_seen)
    eint = run.s_log[:, sl["eint"]]
    r = e_dot + lam * e + lam_i * eint
    return r, xdot_d + lam * e + lam_i * eint, xddot_d + lam * e_dot + lam_i * e


@dataclass(frozen=True)
class RunContext:
    """The logged NN run's quantities that every fit shares (:func:`run_context`)."""

    t: np.ndarray
    r: np.ndarray
    terms: StateTerms
    Mx: np.ndarray
    r_norm_logged: np.ndarray
    q: np.ndarray
    """Joint positions (N, n) (rad)."""
    dq: np.ndarray
    """The velocities the controller saw (N, n) (rad/s)."""
    run_states: np.ndarray
    """The logged controller states (N, ns)."""


def run_context(model, config, scenario, run) -> RunContext:
    """Everything along a run (``log_state=True``) that the fits do not change: r, the estimates,
    η from the true model at π_plant, Mx at π_plant."""
    if run.s_log is None:
        raise ValueError("the run must be simulated with log_state=True")
    pi = dynamic_parameters(model, config)[0]
    r, xdot_r, xddot_r = _run_tracking(model, config, scenario, run)
    W_hat, V_hat = unpack_weights(run.s_log, _layout(config))
    truth = network_targets(model, run.q, run.dq, pi)
    terms = state_terms(config, run.q, run.dq_hat, truth, xdot_r, xddot_r, W_hat, V_hat)
    P = np.broadcast_to(pi, (len(run.q), len(pi)))
    Mx = batch(model.functions["Mx_p"], run.q, P)
    from ospnn.symbolic.problem import diag_index

    return RunContext(t=run.t, r=r, terms=terms, Mx=Mx, r_norm_logged=run.diag[:, diag_index("r")], q=run.q,
                      dq=run.dq_hat, run_states=run.s_log)


def run_signals(model, config, scenario, run, ideal: IdealWeights,
                context: RunContext | None = None) -> LyapunovSignals:
    """Time series along a logged NN run (``log_state=True``) for the ideal weights ``ideal``:
    r, ‖r‖ (recomputed and as the controller logged it), ‖Z̃‖, ‖η‖, ‖ξ‖, ‖w‖ and V (47, frozen
    layers' terms left out)."""
    ctx = context or run_context(model, config, scenario, run)
    inv_F, inv_G = inverse_gains(config)
    we = whole_error(ctx.terms, ideal, inv_F, inv_G)
    V = 0.5 * np.einsum("ni,nij,nj->n", ctx.r, ctx.Mx, ctx.r) + we["lyap_weights"]
    return LyapunovSignals(
        t=ctx.t, r=ctx.r, r_norm=np.linalg.norm(ctx.r, axis=1), r_norm_logged=ctx.r_norm_logged,
        Z_tilde_norm=we["Z_tilde_norm"], eta_norm=np.linalg.norm(ctx.terms.eta, axis=1),
        xi_norm=np.linalg.norm(we["xi"], axis=1), w_norm=np.linalg.norm(we["w"], axis=1), V=V,
    )


def _fraction(mask: np.ndarray) -> float | None:
    """Mean of a boolean mask; None over an empty set (never NaN)."""
    return float(np.mean(mask)) if mask.size else None


def default_transient(config) -> float:
    """The transient left out of the run's fractions: the ramp and one period (s)."""
    return transient_time(config)


def check_bounds(config, signals: LyapunovSignals, ZM: float, transient: float | None = None) -> RunBounds:
    """wM, br, bZ̃ from the signals and ZM, and the fractions of time each bound holds.

    Parameters
    ----------
    signals : LyapunovSignals
        From :func:`run_signals`.
    transient : float, optional
        Seconds excluded from the r and Z̃ fractions (default ramp_time + one period).
    """
    cfg = config.controllers.nn
    if transient is None:
        transient = default_transient(config)
    t = signals.t
    wM = float(np.max(signals.w_norm))
    Kv_m, kappa = smallest_kv(config), float(cfg.kappa)
    br, bZ = ultimate_bounds(wM, ZM, Kv_m, kappa)
    post = t >= transient
    r_in = signals.r_norm <= br
    z_in = signals.Z_tilde_norm <= bZ
    Vdot = np.gradient(signals.V, t)
    outside = ~(r_in & z_in)
    outside[0] = outside[-1] = False  # one-sided differences at the ends
    max_r = float(signals.r_norm[post].max()) if post.any() else None
    return RunBounds(
        ZM=float(ZM), wM=wM, Kv_m=Kv_m, kappa=kappa, br=br, bZ=bZ, transient_s=float(transient),
        fraction_r_within_br=_fraction(r_in[post]),
        fraction_Z_within_bZ=_fraction(z_in[post]),
        fraction_Vdot_negative_outside=_fraction(Vdot[outside] < 0),
        samples_outside=int(outside.sum()),
        fraction_Vdot_negative_all=_fraction(Vdot[1:-1] < 0),
        max_r_norm_post_transient=max_r,
        br_over_max_r=br / max_r if max_r else None,
        max_Z_tilde_norm=float(signals.Z_tilde_norm.max()),
        wM_post_transient=float(np.max(signals.w_norm[post])) if post.any() else None,
        max_eta_norm=float(signals.eta_norm.max()),
        r_consistency=float(np.max(np.abs(signals.r_norm - signals.r_norm_logged))),
    )


def fit_summary(ideal: IdealWeights, wM: float, Kv_m: float, kappa: float) -> FitSummary:
    """A fit's :class:`FitSummary`: its description, ZM, the wM given, br, bZ̃ and its worst residual."""
    br, bZ = ultimate_bounds(wM, ideal.ZM, Kv_m, kappa)
    return FitSummary(first_layer=ideal.first_layer, ridge=ideal.ridge, ZM=ideal.ZM, wM=float(wM), br=br, bZ=bZ,
                      max_relative_rms=max(r.relative_rms for r in ideal.residuals.values()),
                      residuals={net: r.relative_rms for net, r in ideal.residuals.items()})


def good_fit(summaries) -> FitSummary | None:
    """The smallest b_r among ``summaries`` whose worst residual is at most :data:`GOOD_FIT_RESIDUAL`."""
    good = [f for f in summaries if f.max_relative_rms <= GOOD_FIT_RESIDUAL]
    return min(good, key=lambda f: f.br) if good else None


def evaluate_family(config, family: list[IdealWeights], context: RunContext) -> list[FitSummary]:
    """:func:`fit_summary` of every fit, wM along the run of ``context``."""
    cfg = config.controllers.nn
    Kv_m, kappa = smallest_kv(config), float(cfg.kappa)
    return [fit_summary(f, float(np.max(np.linalg.norm(whole_error(context.terms, f, norms=False)["w"], axis=1))),
                       Kv_m, kappa) for f in family]


# ----------------------------------------------------------------------------- exact V̇ of (47)


@dataclass(frozen=True)
class ClosedLoop:
    """CasADi Functions of the continuous-time NN closed loop (see the module docstring).

    ``rate(q, dq, t, s) -> (ddq, sdot)``: the plant's q̈ and the controller state's rate;
    ``lyapunov(q, dq, t, s, Z) -> (V, Vdot, Vdot_r, Vdot_Z, r, xdot_r, xddot_r)``: V (47) for
    the ideal weights Z (a controller state vector, its ∫e part unused), its exact time
    derivative along ``rate`` and the two parts of it, d/dt ½rᵀMx r and d/dt of the weight
    terms; ``tracking(q, dq, t) -> (e, e_dot)``.
    """

    rate: object
    lyapunov: object
    tracking: object
    layout: object
    lam: np.ndarray
    lam_i: np.ndarray


def closed_loop(model, scenario, config, weight_law=None) -> ClosedLoop:
    """Build :class:`ClosedLoop` for ``config`` (the NN controller's generated expression, the
    plant at π_plant with the configuration's friction).

    ``weight_law``: a test-only variant of the weight laws (38)-(45), ``(sdot, s, r) -> sdot``
    (SX: the generated controller's state rate, its state, r of (15)); None: the controller's own
    (tests/test_theorem.py plants a wrong sign with it, which the counterexample search must find).
    """
    import casadi as ca

    from ospnn.codegen import controllers as ctl
    from ospnn.codegen.layout import LoopStructure
    from ospnn.symbolic.friction import friction_expression, friction_values
    from ospnn.symbolic.dynamic_parameters import model_dynamic_parameters

    cfg = config.controllers.nn
    n, m = _dims(config)
    if model.nv != n or model.task_dim != m:
        raise ValueError(f"closed loop: the model has {model.nv} joints and {model.task_dim} task rows, the "
                         f"configuration {n} and {m}")
    layout = _layout(config)
    sl = layout.slices()
    ns = sl["size"]
    ctrl = ctl.controller_function(model, LoopStructure.of(config, "nn"))
    pi_plant = dynamic_parameters(model, config)[0]
    values = ctl.controller_values("nn", config, scenario.circle,
                                   np.asarray(model_dynamic_parameters(model.description, config), dtype=float))
    values["dt"] = 1.0  # s_next − s is then the rate itself (no division by the control period)
    p = ca.DM(ctrl.layout.pack(values))
    f = model.functions
    q, dq, t = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("t")
    s, Z = ca.SX.sym("s", ns), ca.SX.sym("Z", ns)
    tau, s_next, _ = ctrl.function(q, dq, t, s, p)
    sdot = s_next - s
    tau_f = friction_expression(dq, friction_values(model.description.friction, config.friction))
    ddq = f["aba_p"](q, dq, tau - tau_f, ca.DM(pi_plant))
    p_d, v_d, a_d = circle(t, scenario.circle, ca)
    e = f["pose_error"](q, p_d, ca.DM(scenario.circle.R_des))[:m]
    J = f["J"](q)[:m, :]
    xdot_d = ca.vertcat(v_d, ca.DM.zeros(3))[:m]
    xddot_d = ca.vertcat(a_d, ca.DM.zeros(3))[:m]
    e_dot = xdot_d - J @ dq
    lam, lam_i = np.asarray(cfg.lam, dtype=float)[:m], np.asarray(cfg.lam_i, dtype=float)[:m]
    eint = s[sl["eint"]]
    r = e_dot + lam * e + lam_i * eint
    if weight_law is not None:
        sdot = weight_law(sdot, s, r)
    xdot_r = xdot_d + lam * e + lam_i * eint
    xddot_r = xddot_d + lam * e_dot + lam_i * e
    V_r = 0.5 * ca.dot(r, f["Mx_p"](q, ca.DM(pi_plant)) @ r)
    inv_F, inv_G = inverse_gains(config)
    V_Z = 0
    for idx, net in enumerate(NETWORKS):
        for part, inv in ((f"W_{net}", inv_F[idx]), (f"V_{net}", inv_G[idx])):
            if inv > 0:
                d = Z[sl[part]] - s[sl[part]]
                V_Z += 0.5 * inv * ca.dot(d, d)
    X = ca.vertcat(q, dq, t, s)
    Xdot = ca.vertcat(dq, ddq, 1, sdot)
    Vdot_r = ca.jtimes(V_r, X, Xdot)
    Vdot_Z = ca.jtimes(V_Z, s, sdot) if not isinstance(V_Z, int) else ca.SX(0)
    lyap = ca.Function("lyapunov", [q, dq, t, s, Z], [V_r + V_Z, Vdot_r + Vdot_Z, Vdot_r, Vdot_Z, r, xdot_r, xddot_r],
                       ["q", "dq", "t", "s", "Z"], ["V", "Vdot", "Vdot_r", "Vdot_Z", "r", "xdot_r", "xddot_r"])
    rate = ca.Function("rate", [q, dq, t, s], [ddq, sdot], ["q", "dq", "t", "s"], ["ddq", "sdot"])
    tracking = ca.Function("tracking", [q, dq, t], [e, e_dot], ["q", "dq", "t"], ["e", "e_dot"])
    return ClosedLoop(rate=rate, lyapunov=lyap, tracking=tracking, layout=layout, lam=lam, lam_i=lam_i)


def _columns(function, *args, outputs: int | None = None) -> list[np.ndarray]:
    """``function`` at N points (args (N, n_i), scalars broadcast) as arrays (N, rows) per output."""
    arrays = [np.atleast_2d(np.asarray(a, dtype=float)) for a in args]
    count = max(len(a) for a in arrays)
    arrays = [np.broadcast_to(a, (count, a.shape[1])) for a in arrays]
    out = function.map(count)(*[ca_dm(a.T) for a in arrays])
    out = out if isinstance(out, (list, tuple)) else [out]
    return [np.array(o, dtype=float).T for o in out[: outputs or len(out)]]


def ca_dm(a):
    """A numpy array as a CasADi ``DM`` (contiguous, as CasADi needs)."""
    import casadi as ca

    return ca.DM(np.ascontiguousarray(a))


def lyapunov_at(loop: ClosedLoop, q, dq, t, s, Z) -> dict[str, np.ndarray]:
    """V, V̇ (exact), its parts and r, ẋr, ẍr at N states (q, dq (N, n); t (N,); s (N, ns)) for the
    ideal weights Z (ns,)."""
    names = ("V", "Vdot", "Vdot_r", "Vdot_Z", "r", "xdot_r", "xddot_r")
    out = _columns(loop.lyapunov, q, dq, np.asarray(t, dtype=float).reshape(-1, 1), s, np.asarray(Z)[None, :])
    return {k: (v[:, 0] if v.shape[1] == 1 and k.startswith("V") else v) for k, v in zip(names, out)}


def construct_states(loop: ClosedLoop, config, region, Z: np.ndarray, s0: np.ndarray, run_states: np.ndarray,
                     br: float, bZ: float, r_low: float, count: int, seed: int, t_span: tuple[float, float]) -> dict:
    """Seeded states outside the bound set: (q, q̇) from ``region``, t uniform in ``t_span``.

    Even indices: ‖r‖ = c br (c uniform in :data:`OUTSIDE_SCALE`), r's direction uniform, the
    weights a logged controller state of ``run_states`` (N, ns); odd: ‖Z̃‖ = c bZ̃ along a
    uniform direction of the adapting layers (frozen layers at their initial weights ``s0``),
    ‖r‖ log-uniform in [``r_low``, br]. r is set through ∫e. Returns ``q``, ``dq``, ``t``, ``s``,
    ``kind`` ("r" or "Z") and ``scale`` (c).
    """
    rng = np.random.default_rng([seed, 47])
    layout = loop.layout
    sl = layout.slices()
    q, dq, _ = region.sample(count, seed)
    t = rng.uniform(t_span[0], t_span[1], count)
    e, e_dot = _columns(loop.tracking, q, dq, t.reshape(-1, 1))
    m = e.shape[1]
    adapt = np.zeros(sl["size"], dtype=bool)
    cfg = config.controllers.nn
    for idx, net in enumerate(NETWORKS):
        adapt[sl[f"W_{net}"]] = cfg.F[idx] > 0
        adapt[sl[f"V_{net}"]] = cfg.G[idx] > 0
    weights = np.zeros(sl["size"], dtype=bool)
    weights[sl["eint"].stop:] = True
    fixed_err2 = float(np.sum(((Z - s0)[weights & ~adapt]) ** 2))
    s = np.zeros((count, sl["size"]))
    kind = np.where(np.arange(count) % 2 == 0, "r", "Z")
    scale = rng.uniform(*OUTSIDE_SCALE, count)
    lo_r, hi_r = math.log(max(min(r_low, br), 1e-300)), math.log(max(br, 1e-300))
    r_target = np.where(kind == "r", scale * br, np.exp(rng.uniform(lo_r, hi_r, count)))
    u = rng.normal(size=(count, m))
    r = r_target[:, None] * u / np.linalg.norm(u, axis=1, keepdims=True)
    picks = rng.integers(0, len(run_states), count)
    for i in range(count):
        if kind[i] == "r":
            s[i] = run_states[picks[i]]
        else:
            d = rng.normal(size=sl["size"]) * adapt
            a = math.sqrt(max((scale[i] * bZ) ** 2 - fixed_err2, 0.0)) / max(np.linalg.norm(d), 1e-300)
            s[i] = np.where(adapt, Z - a * d, s0)
    s[:, sl["eint"]] = (r - e_dot - loop.lam * e) / loop.lam_i
    return {"q": q, "dq": dq, "t": t, "s": s, "kind": kind, "scale": scale}


CONSTRUCTION = ("V_dot is the exact time derivative of V (47) (CasADi forward-mode AD) along the continuous-time "
                "closed loop: plant qdd = aba(q, dq, tau - tau_f(dq); pi_plant), tau and the weight laws (38)-(45) "
                "with e-modification from the generated NN controller, ideal sensing; no ZOH, Euler weights, torque "
                "limit or sensor model. States: (q, dq) sampled in the region, t along the run, r set through the "
                "error integral, Z~ scaled to 1.1-3 x bZ (or r to 1.1-3 x br, weights from the run)")
"""What :func:`check_constructed` computes, in words (its evidence)."""


def check_constructed(model, scenario, config, loop: ClosedLoop | None, region, ideal: IdealWeights,
                      bounds: RunBounds, run, count: int = DEFAULT_CONSTRUCTED, seed: int = 0) -> ConstructedStateCheck:
    """V̇ exactly at ``count`` constructed states outside the bound set of ``bounds``
    (:func:`check_bounds`'s for ``ideal``).

    The fractions with V̇ < 0 (None when no state is outside), per kind and where ‖w‖ ≤ wM held
    (the theorem's assumption), the fraction with V̇ ≤ the right-hand side of (55), and the worst
    state (kind, scale, t, q, dq, ‖r‖, ‖Z̃‖, ‖w‖, V, V̇ and its two parts). ``loop``
    (:func:`closed_loop`) may be None when ``count`` is 0.
    """
    layout = _layout(config)
    cfg = config.controllers.nn
    n, m = _dims(config)
    br, bZ, wM, ZM = bounds.br, bounds.bZ, bounds.wM, bounds.ZM
    Kv_m, kappa = bounds.Kv_m, bounds.kappa
    Z = pack_weights(ideal.W, ideal.V, layout)
    s0 = nn_initial_state(n, cfg, m)
    r_low = min(bounds.max_r_norm_post_transient or br, br) / 10
    t_end = float(run.t[-1])
    t_span = (min(bounds.transient_s, t_end), t_end) if t_end > 0 else (0.0, 0.0)
    if count <= 0 or not (math.isfinite(br) and math.isfinite(bZ)):
        return ConstructedStateCheck(
            count=0, count_outside=0, count_r_outside=0, count_Z_outside=0, fraction_Vdot_negative=None,
            fraction_Vdot_negative_r_outside=None, fraction_Vdot_negative_Z_outside=None, fraction_w_within_wM=None,
            fraction_Vdot_negative_where_w_within_wM=None, fraction_within_55=None, worst_Vdot=None, worst=None,
            evidence=ConstructionEvidence(max_w_norm=None, scale_range=OUTSIDE_SCALE, seed=int(seed),
                                          what=CONSTRUCTION))
    built = construct_states(loop, config, region, Z, s0, run.s_log, br, bZ, r_low, count, seed, t_span)
    ly = lyapunov_at(loop, built["q"], built["dq"], built["t"], built["s"], Z)
    # ‖w‖ and ‖Z̃‖ at the states (the controller sees the true q̇ here)
    W_hat, V_hat = unpack_weights(built["s"], layout)
    truth = network_targets(model, built["q"], built["dq"], dynamic_parameters(model, config)[0])
    terms = state_terms(config, built["q"], built["dq"], truth, ly["xdot_r"], ly["xddot_r"], W_hat, V_hat)
    we = whole_error(terms, ideal)
    r_norm = np.linalg.norm(ly["r"], axis=1)
    zt = we["Z_tilde_norm"]
    w_norm = np.linalg.norm(we["w"], axis=1)
    outside = (r_norm > br) | (zt > bZ)
    neg = ly["Vdot"] < 0
    rhs55 = -r_norm * (Kv_m * r_norm - wM + kappa * (zt - ZM / 2) ** 2 - kappa * ZM**2 / 4)
    w_ok = w_norm <= wM
    kinds = built["kind"]
    worst = None
    if outside.any():
        k = int(np.flatnonzero(outside)[np.argmax(ly["Vdot"][outside])])
        worst = ConstructedState(
            kind=str(kinds[k]), scale=float(built["scale"][k]), t=float(built["t"][k]),
            q=tuple(built["q"][k].tolist()), dq=tuple(built["dq"][k].tolist()), r_norm=float(r_norm[k]),
            Z_tilde_norm=float(zt[k]), w_norm=float(w_norm[k]), V=float(ly["V"][k]), Vdot=float(ly["Vdot"][k]),
            Vdot_r=float(ly["Vdot_r"][k]), Vdot_Z=float(ly["Vdot_Z"][k]), rhs_55=float(rhs55[k]))
    return ConstructedStateCheck(
        count=int(count), count_outside=int(outside.sum()),
        count_r_outside=int((outside & (kinds == "r")).sum()),
        count_Z_outside=int((outside & (kinds == "Z")).sum()),
        fraction_Vdot_negative=_fraction(neg[outside]),
        fraction_Vdot_negative_r_outside=_fraction(neg[outside & (kinds == "r")]),
        fraction_Vdot_negative_Z_outside=_fraction(neg[outside & (kinds == "Z")]),
        fraction_w_within_wM=_fraction(w_ok[outside]),
        fraction_Vdot_negative_where_w_within_wM=_fraction(neg[outside & w_ok]),
        fraction_within_55=_fraction((ly["Vdot"] <= rhs55)[outside]),
        worst_Vdot=None if worst is None else worst.Vdot, worst=worst,
        evidence=ConstructionEvidence(max_w_norm=float(w_norm[outside].max()) if outside.any() else None,
                                      scale_range=OUTSIDE_SCALE, seed=int(seed), what=CONSTRUCTION),
    )


# ----------------------------------------------------------------------------- the whole analysis


ASSUMPTION = ("ZM and wM are estimates from one fit family and one simulated run, not certified bounds; "
              "wM = max ||eta - xi|| along the whole run with the fitted ideal weights; the reported fit "
              "is the family's smallest br; V_dot at the constructed states is exact for the "
              "continuous-time closed loop")
"""What the Lyapunov figures estimate rather than certify, in words."""


def analyse(model, scenario, config, region, run, q_fit: np.ndarray, dq_fit: np.ndarray, ridge: float = 0.0,
            ridges=DEFAULT_RIDGES, constructed: int = DEFAULT_CONSTRUCTED, seed: int = 0,
            transient: float | None = None, context: RunContext | None = None,
            ) -> tuple[LyapunovFigures, LyapunovSignals, IdealWeights]:
    """The Lyapunov analysis of one logged NN run (``log_state=True``): ``(figures, signals, chosen fit)``.

    Every fit of the family (:func:`first_layer_choices` x ``ridges``, plus ``ridge``) is fitted on
    the states (``q_fit``, ``dq_fit``) of ``region``; the figures are :func:`check_bounds`'s for
    the fit with the smallest br, with the plain fit (seeded V0 at ``ridge``), the fit with the
    smallest bZ̃, every fit's summary, :func:`check_constructed` at ``constructed`` states and the
    evidence (descriptions, the run's status and duration, what is estimated).
    """
    fi = config.controllers.nn.friction_input
    pi = dynamic_parameters(model, config)[0]
    z_fit = {net: network_input(net, q_fit, dq_fit, fi) for net in NETWORKS}
    targets = network_targets(model, q_fit, dq_fit, pi)
    learned = unpack_weights(run.s_log[-1], _layout(config))[1] if run.s_log is not None else None
    choices = first_layer_choices(config, z_fit, learned)
    choices.update(trained_first_layers(choices, z_fit, targets))
    ridges = tuple(ridges) if ridge in ridges else (*ridges, float(ridge))
    family = fit_family(choices, z_fit, targets, ridges)
    ctx = context or run_context(model, config, scenario, run)
    summaries = evaluate_family(config, family, ctx)
    best = int(np.argmin([f.br for f in summaries]))
    best_bZ = int(np.argmin([f.bZ for f in summaries]))
    plain = next(i for i, f in enumerate(family) if f.first_layer == PLAIN_FIRST_LAYER and f.ridge == ridge)
    chosen = family[best]
    signals = run_signals(model, config, scenario, run, chosen, ctx)
    bounds = check_bounds(config, signals, chosen.ZM, transient)
    loop = closed_loop(model, scenario, config) if constructed > 0 else None
    frozen = frozen_layers(config)
    figures = LyapunovFigures(
        bounds=bounds,
        fraction_run_in_region=float(np.mean(region.contains(run.q, run.dq))),
        fit_residuals=chosen.residuals, fit=summaries[best], plain_fit=summaries[plain],
        tightest_bZ_fit=summaries[best_bZ], good_fit=good_fit(summaries),
        best_residual_fit=min(summaries, key=lambda f: f.max_relative_rms), family=tuple(summaries),
        constructed_states=check_constructed(model, scenario, config, loop, region, chosen, bounds, run,
                                             constructed, seed),
        evidence=LyapunovEvidence(
            family_size=len(summaries),
            first_layer=(f"{chosen.first_layer}: fixed, not trained (the tightest br of {len(summaries)} fits: first "
                         f"layers {', '.join(choices)} x relative ridges {', '.join(f'{x:g}' for x in ridges)})"),
            second_layer="linear least squares" + (f" with relative ridge {chosen.ridge:g}" if chosen.ridge else ""),
            ridge=chosen.ridge, friction_input=fi, frozen_layers=tuple(frozen),
            theorem_hypotheses=("F, G > 0 hold" if not frozen else
                                f"a zero adaptation gain ({', '.join(frozen)}): frozen terms left out of V; (55)-(57) "
                                "are not guaranteed"),
            fit_samples=int(len(q_fit)), run_status=run.status, run_duration_s=float(run.t[-1]),
            assumption=ASSUMPTION,
        ),
    )
    return figures, signals, chosen
