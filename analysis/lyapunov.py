"""Ideal weights, ZM, wM and the ultimate bounds br, bZ̃ (56-57), checked against a run.

Estimates, not certified bounds; the assumptions, plainly:

* **Ideal weights Z.** Each network has the controller's architecture and inputs
  (z_M = [1, q] -> vec Mx, z_B = [1, q, q̇] -> vec Bx, z_g = [1, q] -> gx, z_f = [1, q̇] -> fx;
  sigmoid hidden layer of the configured size). The first layer is **fixed** at the
  controller's seeded initial V0 (:func:`ospnn.codegen.controllers.nn_initial_state`), not trained;
  the second layer W is the linear least-squares fit (optionally ridge-regularised) to the
  true Mx, Bx, gx, fx over the region's samples. Z stacks every W and V (the controller's
  state layout without ∫e), ZM = ‖Z‖ (Frobenius norm of all weights). The fit's residual ε is
  reported per network; a network that cannot represent its term (f̂x sees only q̇, the true fx
  depends on q too) leaves a large ε, which enters w.
* **wM.** The whole error w of (36) is evaluated along the simulated default NN run *exactly*
  as w = η − ξ (34): η = (Mx − M̂x) ẍr + (Bx − B̂x) ẋr + (gx − ĝx) + (fx − f̂x) from the true
  model and the logged estimates (17), ξ from (35) with the ideal weights above. wM is the
  largest ‖w(t)‖ over the whole run (transient included): a bound observed on one run, not
  proven for all.
* **Kv,m** = min(kv), **κ** = kappa, from the configuration. Kv mixes units (N s/m for
  position, N m s/rad for orientation); so do r and Z̃, as in the paper.
* **Run checks.** After the transient (default: ramp_time + one period), the fraction of
  logged time with ‖r(t)‖ ≤ br and ‖Z̃(t)‖ ≤ bZ̃ (Z̃ = Z − Ẑ(t) from the logged state); V of (47)
  along the run with the symbolic Mx, dV/dt by central differences of the logged V, and the
  fraction of the samples outside the set {‖r‖ ≤ br and ‖Z̃‖ ≤ bZ̃} where dV/dt < 0 (``None``
  when the run never leaves the set: the check is then vacuous and says so).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ospnn.analysis.evaluate import batch
from ospnn.symbolic.problem import NETWORKS, nn_initial_state, nn_layout
from ospnn.symbolic.trajectory import circle



@dataclass(frozen=True)
class IdealWeights:
    """Fitted ideal weights per network: W (k x m), V (l x k), and the fit residuals."""

    W: dict
    V: dict
    residuals: dict

    @property
    def ZM(self) -> float:
        """‖Z‖: Frobenius norm of all ideal weights W and V together."""
        return float(np.sqrt(sum(np.sum(self.W[n] ** 2) + np.sum(self.V[n] ** 2) for n in NETWORKS)))


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


def network_input(net: str, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """z for network ``net`` at N states, shape (N, l): [1, q], [1, q, q̇], [1, q] or [1, q̇]."""
    one = np.ones((len(q), 1))
    return {"M": lambda: np.hstack([one, q]), "B": lambda: np.hstack([one, q, dq]),
            "g": lambda: np.hstack([one, q]), "f": lambda: np.hstack([one, dq])}[net]()


def vec(A: np.ndarray) -> np.ndarray:
    """Column-major vec of (N, n, n) matrices, shape (N, n²): entry (i, j) at index i + n j."""
    return A.transpose(0, 2, 1).reshape(len(A), -1)


def network_targets(model, q: np.ndarray, dq: np.ndarray) -> dict[str, np.ndarray]:
    """True vec Mx, vec Bx (N, 36), gx, fx (N, 6) at N states (the networks' targets)."""
    f = model.functions
    return {"M": vec(batch(f["Mx"], q)), "B": vec(batch(f["Bx"], q, dq)),
            "g": batch(f["gx"], q), "f": batch(f["fx"], q, dq)}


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
    residual : dict
        ``relative_rms`` ‖Y − ŶW‖_F / ‖Y‖_F, ``max_abs`` (units of the target), ``rank``.
    """
    Phi = sigmoid(z @ V)
    if ridge > 0:
        s_max = np.linalg.norm(Phi, 2)
        A = Phi.T @ Phi + ridge * s_max**2 * np.eye(Phi.shape[1])
        W = np.linalg.solve(A, Phi.T @ Y)
        rank = Phi.shape[1]
    else:
        W, _, rank, _ = np.linalg.lstsq(Phi, Y, rcond=None)
    E = Y - Phi @ W
    return W, {
        "relative_rms": float(np.linalg.norm(E) / max(np.linalg.norm(Y), 1e-300)),
        "max_abs": float(np.abs(E).max()),
        "rank": int(rank),
    }


def _dims(config) -> tuple[int, int]:
    """(joints n, task rows m) of ``config``: the centre configuration's length, 6 or 3 by ``model.task``."""
    return len(config.trajectory.centre_configuration), (6 if config.model.task == "pose" else 3)


def initial_first_layers(config) -> dict[str, np.ndarray]:
    """The controller's seeded V0 per network, each (l x k)."""
    cfg = config.controllers.nn
    n, m = _dims(config)
    layout = nn_layout(n, cfg, m)
    s0 = nn_initial_state(n, cfg, m)
    return unpack_weights(s0, layout)[1]


def fit_ideal_weights(model, config, q: np.ndarray, dq: np.ndarray, ridge: float = 0.0,
                      V: dict | None = None, targets: dict | None = None) -> IdealWeights:
    """Fit every network's W to its true term over the states (q, dq) (N, 6), first layer fixed.

    ``V`` defaults to the controller's seeded V0; ``targets`` to :func:`network_targets`.
    """
    V = initial_first_layers(config) if V is None else V
    targets = network_targets(model, q, dq) if targets is None else targets
    W, res = {}, {}
    for net in NETWORKS:
        W[net], res[net] = fit_second_layer(V[net], network_input(net, q, dq), targets[net], ridge)
    return IdealWeights(W=W, V={n: V[n] for n in NETWORKS}, residuals=res)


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


def run_signals(model, config, scenario, run, ideal: IdealWeights) -> dict[str, np.ndarray]:
    """Time series along a logged NN run (``log_state=True``), each of length N.

    Returns ``t``, ``r`` (N, 6), ``r_norm``, ``r_norm_logged`` (the controller's own ‖r‖),
    ``Z_tilde_norm``, ``eta_norm``, ``xi_norm``, ``w_norm`` and ``V`` (47).
    """
    if run.s_log is None:
        raise ValueError("the run must be simulated with log_state=True")
    cfg = config.controllers.nn
    n, m = _dims(config)
    layout = nn_layout(n, cfg, m)
    sl = layout.slices()
    t, q = run.t, run.q
    dq = run.dq
    dq_seen = run.dq_hat  # the velocity the controller saw (the true one under ideal sensing)
    f = model.functions
    lam, lam_i = np.asarray(cfg.lam), np.asarray(cfg.lam_i)
    _, v_d, a_d = circle(t[:, None], scenario.circle)
    xdot_d = np.hstack([v_d, np.zeros_like(v_d)])
    xddot_d = np.hstack([a_d, np.zeros_like(a_d)])
    J = batch(f["J"], q)
    e = run.e
    e_dot = xdot_d - np.einsum("nij,nj->ni", J, dq_seen)
    eint = run.s_log[:, sl["eint"]]
    r = e_dot + lam * e + lam_i * eint
    xdot_r = xdot_d + lam * e + lam_i * eint
    xddot_r = xddot_d + lam * e_dot + lam_i * e
    W_hat, V_hat = unpack_weights(run.s_log, layout)
    truth = network_targets(model, q, dq)
    regress = {"M": xddot_r, "B": xdot_r}
    eta = np.zeros_like(r)
    xi = np.zeros_like(r)
    z_tilde_sq = np.zeros(len(t))
    lyap_w = np.zeros(len(t))
    for idx, net in enumerate(NETWORKS):
        z = network_input(net, q, dq_seen)
        pre_hat = np.einsum("nlk,nl->nk", V_hat[net], z)
        sig_hat = sigmoid(pre_hat)
        y_hat = np.einsum("nkm,nk->nm", W_hat[net], sig_hat)
        Wt = ideal.W[net][None] - W_hat[net]
        Vt = ideal.V[net][None] - V_hat[net]
        xi_y = (np.einsum("nkm,nk->nm", Wt, sig_hat)
                + np.einsum("nkm,nk->nm", W_hat[net], sig_hat * (1 - sig_hat) * np.einsum("nlk,nl->nk", Vt, z)))
        err_y = truth[net] - y_hat
        if net in regress:
            a = regress[net]
            eta += np.einsum("nij,nj->ni", err_y.reshape(len(t), 6, 6).transpose(0, 2, 1), a)
            xi += np.einsum("nij,nj->ni", xi_y.reshape(len(t), 6, 6).transpose(0, 2, 1), a)
        else:
            eta += err_y
            xi += xi_y
        w2, v2 = np.sum(Wt**2, axis=(1, 2)), np.sum(Vt**2, axis=(1, 2))
        z_tilde_sq += w2 + v2
        lyap_w += 0.5 * (w2 / cfg.F[idx] + v2 / cfg.G[idx])
    Mx = batch(f["Mx"], q)
    V = 0.5 * np.einsum("ni,nij,nj->n", r, Mx, r) + lyap_w
    return {
        "t": t, "r": r, "r_norm": np.linalg.norm(r, axis=1), "r_norm_logged": run.diag[:, -1],
        "Z_tilde_norm": np.sqrt(z_tilde_sq), "eta_norm": np.linalg.norm(eta, axis=1),
        "xi_norm": np.linalg.norm(xi, axis=1), "w_norm": np.linalg.norm(eta - xi, axis=1), "V": V,
    }


def _fraction(mask: np.ndarray) -> float | None:
    return float(np.mean(mask)) if mask.size else None


def check_bounds(config, signals: dict, ZM: float, transient: float | None = None) -> dict:
    """wM, br, bZ̃ from the signals and ZM, and the fractions of time each bound holds.

    Parameters
    ----------
    signals : dict
        From :func:`run_signals`.
    transient : float, optional
        Seconds excluded from the r and Z̃ fractions (default ramp_time + one period).
    """
    cfg = config.controllers.nn
    if transient is None:
        transient = config.trajectory.ramp_time + config.trajectory.period
    t = signals["t"]
    wM = float(np.max(signals["w_norm"]))
    Kv_m, kappa = float(min(cfg.kv)), float(cfg.kappa)
    br, bZ = ultimate_bounds(wM, ZM, Kv_m, kappa)
    post = t >= transient
    r_in = signals["r_norm"] <= br
    z_in = signals["Z_tilde_norm"] <= bZ
    Vdot = np.gradient(signals["V"], t)
    outside = ~(r_in & z_in)
    outside[0] = outside[-1] = False  # one-sided differences at the ends
    return {
        "ZM": float(ZM), "wM": wM, "wM_post_transient": float(np.max(signals["w_norm"][post])) if post.any() else None,
        "Kv_m": Kv_m, "kappa": kappa, "br": br, "bZ": bZ,
        "transient_s": float(transient),
        "fraction_r_within_br": _fraction(r_in[post]),
        "fraction_Z_within_bZ": _fraction(z_in[post]),
        "fraction_Vdot_negative_outside": _fraction(Vdot[outside] < 0),
        "samples_outside": int(outside.sum()),
        "fraction_Vdot_negative_all": _fraction(Vdot[1:-1] < 0),
        "max_r_norm_post_transient": float(signals["r_norm"][post].max()) if post.any() else None,
        "max_Z_tilde_norm": float(signals["Z_tilde_norm"].max()),
        "max_eta_norm": float(signals["eta_norm"].max()),
        "r_consistency": float(np.max(np.abs(signals["r_norm"] - signals["r_norm_logged"]))),
    }
