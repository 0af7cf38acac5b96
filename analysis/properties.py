"""The four properties the paper's proof rests on (eqs. 7-13), checked over a region.

Each check samples the region (seeded) and then pushes the extreme further with a local
optimiser: IPOPT through ``casadi.nlpsol``, the problem built symbolically from the model's
CasADi Functions, started from the best samples and constrained to the sample's box of the
region (for the tube: the box of ±margin around the path point the sample came from).

P1  Mx symmetric positive definite: Mm = min λ(Mx), MM = max λ(Mx) (7). The optimiser
    minimises / maximises zᵀ Mx(q) z subject to ‖z‖ = 1.
P2  Ṁx − 2Bx skew-symmetric (9). For N = Ṁx − 2Bx the largest |zᵀNz| / (‖z‖² ‖N‖₂) over z is
    ‖sym N‖₂ / ‖N‖₂, computed exactly per sample; the optimiser maximises
    (zᵀNz)² / ‖N‖²_F over (q, q̇, z) with ‖z‖ = 1 (limited-memory Hessian).
P3  Friction bounds (10-12): τvis,M = max τvis,ᵢ, τcou,M = ‖max(c⁺, c⁻)‖, τsti,M = ‖max(s⁺, s⁻)‖,
    valid because |sgn| ≤ 1 (also for the tanh smoothing); checked on samples.
P4  gM = max ‖gx(q)‖ (13) over the region; the optimiser maximises ‖gx‖². The bound is claimed
    only where J is regular: a region containing a pose with cond(J) above
    ``model.max_jacobian_condition`` fails P4 and says where. :func:`singularity_sweep` shows
    how ‖gx‖, cond(J) and MM behave as a pose approaches a singularity.

A different operational Coriolis matrix (e.g. a deliberately wrong one, for the tests) can be
injected into P2 with ``Bx=``; :func:`operational_coriolis` builds eq. (3) from any
joint-space B.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ospnn.analysis.evaluate import batch
from ospnn.symbolic.friction import signed_level

IPOPT_OPTIONS = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": 0, "ipopt.max_iter": 200,
                 "ipopt.tol": 1e-10}
SKEW_TOLERANCE = 1e-6
"""P2 holds when the largest relative residual is below this (rounding gives ~1e-12)."""
SYMMETRY_TOLERANCE = 1e-9
"""P1 requires max |Mx - Mxᵀ| / ‖Mx‖ below this."""


# ----------------------------------------------------------------------------- helpers


def _solver(x, f, g, hessian: str = "exact") -> ca.Function:
    opts = dict(IPOPT_OPTIONS)
    if hessian != "exact":
        opts["ipopt.hessian_approximation"] = "limited-memory"
    return ca.nlpsol("extreme", "ipopt", {"x": x, "f": f, "g": g}, opts)


def _run(solver, x0, lbx, ubx, lbg=0.0, ubg=0.0):
    sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    ok = solver.stats().get("success", False) or solver.stats().get("return_status") in (
        "Solve_Succeeded", "Solved_To_Acceptable_Level", "Maximum_Iterations_Exceeded")
    return np.array(sol["x"]).ravel(), ok


def _top(values: np.ndarray, count: int, largest: bool) -> np.ndarray:
    order = np.argsort(values)
    return order[::-1][:count] if largest else order[:count]


def _state(q, dq=None) -> dict:
    out = {"q": np.asarray(q, dtype=float).tolist()}
    if dq is not None:
        out["dq"] = np.asarray(dq, dtype=float).tolist()
    return out


def _dimensions(model) -> tuple[int, int]:
    """(n, m): joints and task rows (Mx is m x m; m = 6 for the pose task, n >= m)."""
    return model.nv, int(model.functions["Mx"].size1_out(0))


def _condition(model, q: np.ndarray) -> np.ndarray:
    sv = np.linalg.svd(batch(model.functions["J"], np.atleast_2d(q)), compute_uv=False)
    return sv[:, 0] / np.maximum(sv[:, -1], 1e-300)


# ----------------------------------------------------------------------------- P1


def check_p1(model, region, q: np.ndarray, box_index: np.ndarray, starts: int = 2) -> dict:
    """P1 over the region: Mx symmetric positive definite, Mm and MM (7).

    Parameters
    ----------
    model : SymbolicModel
    region : ospnn.analysis.region.Region
    q : ndarray, shape (N, nv)
        Sampled configurations (rad) and ``box_index`` (N,) their boxes in the region.
    starts : int
        Optimiser starts per extreme (the best samples).

    Returns
    -------
    dict
        ``holds``, ``Mm``, ``MM`` (kg, kg m, kg m²: mixed operational units), ``Mm_at``, ``MM_at``
        (configurations), ``max_asymmetry`` (relative), sampled values and optimiser gains.
    """
    Mx = batch(model.functions["Mx"], q)
    asym = float(np.max(np.abs(Mx - Mx.transpose(0, 2, 1)).max(axis=(1, 2)) / np.linalg.norm(Mx, 2, axis=(1, 2))))
    lam, vec = np.linalg.eigh((Mx + Mx.transpose(0, 2, 1)) / 2)
    lo, hi = lam[:, 0], lam[:, -1]
    best = {"min": (float(lo.min()), q[np.argmin(lo)], "sampling"), "max": (float(hi.max()), q[np.argmax(hi)], "sampling")}
    n, m = _dimensions(model)
    qs, zs = ca.SX.sym("q", n), ca.SX.sym("z", m)
    quad = ca.bilin(model.functions["Mx"](qs), zs, zs)
    x = ca.vertcat(qs, zs)
    for kind, sign, values in (("min", 1.0, lo), ("max", -1.0, hi)):
        solver = _solver(x, sign * quad, ca.sumsqr(zs) - 1)
        for k in _top(values, starts, largest=(kind == "max")):
            z0 = vec[k, :, 0] if kind == "min" else vec[k, :, -1]
            blo, bhi = region.box(int(box_index[k]))
            xs, ok = _run(solver, np.concatenate([q[k], z0]), np.concatenate([blo, -2 * np.ones(m)]),
                          np.concatenate([bhi, 2 * np.ones(m)]))
            if not ok:
                continue
            qk = np.clip(xs[:n], blo, bhi)
            eig = np.linalg.eigvalsh(model.functions["Mx"](qk).full())
            value = eig[0] if kind == "min" else eig[-1]
            if (kind == "min" and value < best["min"][0]) or (kind == "max" and value > best["max"][0]):
                best[kind] = (float(value), qk, "optimiser")
    Mm, MM = best["min"][0], best["max"][0]
    return {
        "holds": bool(Mm > 0 and asym < SYMMETRY_TOLERANCE),
        "Mm": Mm, "MM": MM,
        "Mm_at": _state(best["min"][1]), "MM_at": _state(best["max"][1]),
        "Mm_source": best["min"][2], "MM_source": best["max"][2],
        "Mm_sampled": float(lo.min()), "MM_sampled": float(hi.max()),
        "max_asymmetry": asym,
    }


# ----------------------------------------------------------------------------- P2


def operational_coriolis(model, B: ca.Function | None = None) -> ca.Function:
    """Bx(q, q̇) = [J⁻ᵀ B − Mx J̇] J⁻¹ (3) for a joint-space B(q, q̇) (default: the model's C).

    For a redundant arm (nv > 6) J⁻¹ is the dynamically consistent inverse J̄ = M⁻¹ Jᵀ Mx
    (eq. 3'). With Mx = J̄ᵀ M J̄, Ṁ = C + Cᵀ and J̄ᵀ M = Mx J, J J̄ = I (so J̄ᵀ M d/dt J̄ = −Mx J̇ J̄),
    Ṁx = Bx + Bxᵀ for Bx = (J̄ᵀ C − Mx J̇) J̄: Ṁx − 2Bx stays skew-symmetric in the redundant case
    (tests/test_redundant.py measures it).
    """
    f = model.functions
    n, m = _dimensions(model)
    q, dq = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    B = f["C"] if B is None else B
    J = f["J"](q)
    Jinv = ca.solve(J, ca.SX.eye(m)) if n == m else f["Jbar"](q)
    Bx = (Jinv.T @ B(q, dq) - f["Mx"](q) @ f["Jdot"](q, dq)) @ Jinv
    return ca.Function("Bx", [q, dq], [Bx], ["q", "dq"], ["Bx"])


def skew_residuals(Mx_dot: np.ndarray, Bx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per state: ‖sym N‖₂ / ‖N‖₂ (= max_z |zᵀNz| / (‖z‖²‖N‖₂)) and ‖sym N‖₂, N = Ṁx − 2Bx.

    Inputs have shape (N, m, m) (m = 6 task rows); outputs shape (N,).
    """
    N = Mx_dot - 2 * Bx
    S = (N + N.transpose(0, 2, 1)) / 2
    sym_norm = np.abs(np.linalg.eigvalsh(S)).max(axis=1)
    return sym_norm / np.maximum(np.linalg.norm(N, 2, axis=(1, 2)), 1e-300), sym_norm


def check_p2(model, region, q, dq, box_index, starts: int = 1, Bx: ca.Function | None = None) -> dict:
    """P2 over the region: Ṁx − 2Bx skew-symmetric (9).

    Parameters
    ----------
    q, dq : ndarray, shape (N, nv)
        Sampled states (rad, rad/s); ``box_index`` (N,) their boxes.
    Bx : casadi.Function, optional
        Operational Coriolis matrix (q, q̇) -> 6x6 to check instead of ``model.functions["Bx"]``.

    Returns
    -------
    dict
        ``holds``, ``max_skew_residual`` (relative, dimensionless), ``max_symmetric_norm``
        (‖sym(Ṁx − 2Bx)‖₂, N s/m-like mixed units), where they occur, the tolerance.
    """
    Bx = model.functions["Bx"] if Bx is None else Bx
    Md = model.functions["Mx_dot"]
    ratio, sym_norm = skew_residuals(batch(Md, q, dq), batch(Bx, q, dq))
    best_ratio, at, source = float(ratio.max()), (q[np.argmax(ratio)], dq[np.argmax(ratio)]), "sampling"
    if starts > 0:
        n, m = _dimensions(model)
        qs, dqs, zs = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("z", m)
        N = Md(qs, dqs) - 2 * Bx(qs, dqs)
        f = -ca.bilin(N, zs, zs) ** 2 / (ca.sumsqr(N) + 1e-30)
        solver = _solver(ca.vertcat(qs, dqs, zs), f, ca.sumsqr(zs) - 1, hessian="limited-memory")
        for k in _top(ratio, starts, largest=True):
            blo, bhi = region.box(int(box_index[k]))
            Nk = batch(Md, q[k:k + 1], dq[k:k + 1])[0] - 2 * batch(Bx, q[k:k + 1], dq[k:k + 1])[0]
            w, v = np.linalg.eigh((Nk + Nk.T) / 2)
            z0 = v[:, np.argmax(np.abs(w))]
            xs, ok = _run(solver, np.concatenate([q[k], dq[k], z0]),
                          np.concatenate([blo, -region.dq_max, -2 * np.ones(m)]),
                          np.concatenate([bhi, region.dq_max, 2 * np.ones(m)]))
            if not ok:
                continue
            qk = np.clip(xs[:n], blo, bhi)
            dqk = np.clip(xs[n:2 * n], -region.dq_max, region.dq_max)
            r, _ = skew_residuals(batch(Md, qk[None], dqk[None]), batch(Bx, qk[None], dqk[None]))
            if r[0] > best_ratio:
                best_ratio, at, source = float(r[0]), (qk, dqk), "optimiser"
    return {
        "holds": bool(best_ratio < SKEW_TOLERANCE),
        "max_skew_residual": best_ratio,
        "max_skew_residual_at": _state(*at),
        "max_skew_residual_source": source,
        "max_symmetric_norm": float(sym_norm.max()),
        "max_symmetric_norm_at": _state(q[np.argmax(sym_norm)], dq[np.argmax(sym_norm)]),
        "tolerance": SKEW_TOLERANCE,
    }


# ----------------------------------------------------------------------------- P3


def friction_components(friction, dq: np.ndarray) -> dict[str, np.ndarray]:
    """The three terms of eq. (6) separately, each shape (N, 6) (N m), for dq (N, 6) (rad/s)."""
    dq = np.atleast_2d(dq)
    v = friction.sign_smoothing_velocity
    s = np.tanh(dq / v) if v > 0 else np.sign(dq)
    return {
        "viscous": friction.viscous * dq,
        "coulomb": signed_level(friction.coulomb_pos, friction.coulomb_neg, s),
        "stiction": signed_level(friction.stiction_pos, friction.stiction_neg, s) * np.exp(-friction.decay * dq**2),
    }


def friction_bounds(friction) -> dict[str, float]:
    """τvis,M (N m s/rad), τcou,M and τsti,M (N m) of (10-12); zero when friction is disabled."""
    if not friction.enabled:
        return {"tau_vis_M": 0.0, "tau_cou_M": 0.0, "tau_sti_M": 0.0}
    return {
        "tau_vis_M": float(np.max(friction.viscous)),
        "tau_cou_M": float(np.linalg.norm(np.maximum(friction.coulomb_pos, friction.coulomb_neg))),
        "tau_sti_M": float(np.linalg.norm(np.maximum(friction.stiction_pos, friction.stiction_neg))),
    }


def check_p3(model, region, dq: np.ndarray) -> dict:
    """P3 over the region's velocities: the friction bounds (10-12) and how tight they are.

    The samples are the region's velocities plus, per joint, a sweep through zero (where the
    sign and the Stribeck term change fastest). The three components are recomputed from
    :class:`~ospnn.symbolic.description.FrictionParameters` and checked to add up to the model's
    ``tau_f`` (``max_model_mismatch``, N m).
    """
    fr = model.description.friction
    sweep = np.linspace(-1, 1, 401)[:, None] * region.dq_max[None, :]
    dq = np.vstack([dq, sweep, 0.05 * sweep])
    bounds = friction_bounds(fr)
    if fr.enabled:
        parts = friction_components(fr, dq)
        total = parts["viscous"] + parts["coulomb"] + parts["stiction"]
        mismatch = float(np.abs(total - batch(model.functions["tau_f"], dq)).max())
        norms = {k: np.linalg.norm(v, axis=1) for k, v in parts.items()}
    else:
        mismatch = float(np.abs(batch(model.functions["tau_f"], dq)).max())
        norms = {k: np.zeros(len(dq)) for k in ("viscous", "coulomb", "stiction")}
    dq_norm = np.maximum(np.linalg.norm(dq, axis=1), 1e-300)
    ratio_vis = float(np.max(norms["viscous"] / (bounds["tau_vis_M"] * dq_norm))) if bounds["tau_vis_M"] else 0.0
    ratio_cou = float(norms["coulomb"].max() / bounds["tau_cou_M"]) if bounds["tau_cou_M"] else 0.0
    ratio_sti = float(norms["stiction"].max() / bounds["tau_sti_M"]) if bounds["tau_sti_M"] else 0.0
    tol = 1 + 1e-12
    return {
        "holds": bool(ratio_vis <= tol and ratio_cou <= tol and ratio_sti <= tol and mismatch < 1e-9),
        **bounds,
        "max_ratio_viscous": ratio_vis,
        "max_ratio_coulomb": ratio_cou,
        "max_ratio_stiction": ratio_sti,
        "max_model_mismatch": mismatch,
        "samples": int(len(dq)),
    }


# ----------------------------------------------------------------------------- P4


def check_p4(model, region, q: np.ndarray, box_index: np.ndarray, starts: int = 2) -> dict:
    """P4 over the region: gM = max ‖gx(q)‖ (13) (N, N m mixed), claimed only where J is regular.

    Returns
    -------
    dict
        ``holds`` (gM finite and every examined pose has cond(J) ≤ model.max_jacobian_condition),
        ``gM``, ``gM_at``, ``max_condition_J`` and where; ``failure`` (text) when it fails.
    """
    gx = batch(model.functions["gx"], q)
    norms = np.linalg.norm(gx, axis=1)
    cond = _condition(model, q)
    finite = np.isfinite(norms)
    k0 = int(np.nanargmax(np.where(finite, norms, -np.inf))) if finite.any() else 0
    gM, at, source = float(norms[k0]), q[k0], "sampling"
    limit = model.max_jacobian_condition
    if starts > 0 and np.all(cond <= limit):
        qs = ca.SX.sym("q", model.nv)
        solver = _solver(qs, -ca.sumsqr(model.functions["gx"](qs)), ca.SX.zeros(0))
        for k in _top(np.where(finite, norms, -np.inf), starts, largest=True):
            blo, bhi = region.box(int(box_index[k]))
            xs, ok = _run(solver, q[k], blo, bhi, [], [])
            if not ok:
                continue
            qk = np.clip(xs, blo, bhi)
            value = float(np.linalg.norm(model.functions["gx"](qk).full()))
            if value > gM and _condition(model, qk)[0] <= limit:
                gM, at, source = value, qk, "optimiser"
    kc = int(np.argmax(cond))
    singular = bool(cond[kc] > limit or not np.isfinite(cond[kc]))
    out = {
        "holds": bool(np.isfinite(gM) and not singular and finite.all()),
        "gM": gM, "gM_at": _state(at), "gM_source": source,
        "max_condition_J": float(cond[kc]), "max_condition_J_at": _state(q[kc]),
        "condition_limit": float(limit),
    }
    if singular:
        out["failure"] = (f"the region reaches a (near-)singular pose: cond(J) = {cond[kc]:.3g} > "
                          f"{limit:.3g} at q = {np.round(q[kc], 4).tolist()} rad; gx = J^-T g is unbounded "
                          "or undefined there, so no gM is claimed")
    return out


def singularity_sweep(model, q_ref, joint: int, singular_value: float,
                      distances=(0.3, 0.1, 0.03, 0.01, 3e-3, 1e-3, 3e-4, 1e-4)) -> list[dict]:
    """‖gx‖, MM = λmax(Mx) and cond(J) as joint ``joint`` approaches ``singular_value``.

    Returns one dict per distance d (rad): q[joint] = singular_value + d, other joints at q_ref.
    """
    out = []
    for d in distances:
        q = np.array(q_ref, dtype=float)
        q[joint] = singular_value + d
        f = model.functions
        out.append({
            "distance": float(d),
            "condition_J": float(np.linalg.cond(f["J"](q).full())),
            "gx_norm": float(np.linalg.norm(f["gx"](q).full())),
            "MM": float(np.linalg.eigvalsh(f["Mx"](q).full())[-1]),
        })
    return out


def elbow_singularity(model, q_ref, bounds=(-2.2, -0.8)) -> float:
    """q3 (rad) nearest ``bounds`` where J loses rank with the other joints at q_ref (the elbow)."""
    from scipy.optimize import minimize_scalar

    def smallest(q3):
        q = np.array(q_ref, dtype=float)
        q[2] = q3
        return np.linalg.svd(model.functions["J"](q).full(), compute_uv=False)[-1]

    return float(minimize_scalar(smallest, bounds=bounds, method="bounded", options={"xatol": 1e-12}).x)


def gravity_growth(model, q_ref) -> dict:
    """Demonstration for P4: how ‖gx‖ behaves approaching the wrist (q5 → 0) and elbow singularities.

    ``grows`` is true when ‖gx‖ at the closest distance exceeds ten times its value at the
    farthest one.
    """
    q3_star = elbow_singularity(model, q_ref)
    out = {}
    for name, joint, value in (("wrist_q5_to_0", 4, 0.0), ("elbow_q3_to_singular", 2, q3_star)):
        sweep = singularity_sweep(model, q_ref, joint, value)
        out[name] = {
            "joint": joint + 1, "singular_value": value, "sweep": sweep,
            "gx_grows": bool(sweep[-1]["gx_norm"] > 10 * sweep[0]["gx_norm"]),
            "MM_grows": bool(sweep[-1]["MM"] > 10 * sweep[0]["MM"]),
        }
    return out
