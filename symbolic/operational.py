"""Operational-space dynamics, eqs. (1)-(5), and the pose error, as CasADi expressions.

x is the end-effector position and orientation (m = 6 task rows); its rate is the frame's twist
ẋ = J q̇ with J the geometric Jacobian in LOCAL_WORLD_ALIGNED form (rows vx, vy, vz of the frame
origin, then ωx, ωy, ωz, all in base axes). With J⁻¹ formed by a symbolic QR solve (casadi.solve):

    Mx = J⁻ᵀ M J⁻¹                    (2)
    Bx = [J⁻ᵀ B − Mx J̇] J⁻¹          (3)   B = Pinocchio's Coriolis matrix C (Christoffel)
    gx = J⁻ᵀ g                        (4)
    fx = J⁻ᵀ τf(q̇)                    (5)
    Ṁx = ∂Mx/∂q · q̇                  (automatic differentiation along q̇)

Redundant arms (n joints > m task rows, J of shape m x n), Khatib (1987): with the joint-space
inertia M (n x n) and symbolic solves instead of explicit inverses,

    Mx  = (J M⁻¹ Jᵀ)⁻¹                (2')  operational inertia, m x m
    J̄   = M⁻¹ Jᵀ Mx                   dynamically consistent generalised inverse, n x m
    Bx  = (J̄ᵀ C − Mx J̇) J̄             (3')  so that μ = Bx ẋ = J̄ᵀ C q̇ − Mx J̇ q̇ for q̇ = J̄ ẋ
    gx  = J̄ᵀ g,   fx = J̄ᵀ τf           (4'), (5')
    Nᵀ  = I − Jᵀ J̄ᵀ                   null-space projector, n x n: J M⁻¹ Nᵀ τ₀ = 0 for any τ₀

For n = m, J̄ = J⁻¹ and Nᵀ = 0, so (2')-(5') are (2)-(5); :func:`operational_terms` then keeps
the square formulas' expressions unchanged (bit for bit), and
:func:`redundant_operational_terms` gives the redundant forms for any n ≥ m (the tests compare
the two on the PUMA). Bx in (3') is the matrix form of μ along the task-consistent velocities;
for n > m the joint velocity also has a null-space part, which (3') does not see (inverse dynamics
on a redundant arm therefore uses μ = J̄ᵀ C q̇ − Mx J̇ q̇ of the whole q̇). Ṁx − 2Bx stays
skew-symmetric: Mx = J̄ᵀ M J̄, Ṁ = C + Cᵀ, J̄ᵀ M = Mx J and J J̄ = I give J̄ᵀ M (d/dt J̄) = −Mx J̇ J̄,
so Ṁx = Bx + Bxᵀ (measured in tests/test_redundant.py). For the 3-D position task J and J̇ are
the first three (linear) rows, m = 3.

The redundant terms never form J M⁻¹ Jᵀ, whose condition number is cond(J)² cond(M) (about 8e6
on the Panda at cond(J) = 4.6e3; solving with it lost six digits of J̄). With the Cholesky factor
M = L Lᵀ and the Householder QR L⁻¹ Jᵀ = Q R (Q n x m orthonormal columns, R m x m upper
triangular) of the scaled Jacobian, whose condition number is only the square root of that:

    J M⁻¹ Jᵀ = Rᵀ R,   Mx = R⁻¹ R⁻ᵀ,   J̄ᵀ = R⁻¹ Qᵀ L⁻¹,   gx = R⁻¹ Qᵀ (L⁻¹ g),   fx = R⁻¹ Qᵀ (L⁻¹ τf)

(:func:`cholesky_qr_factors`), every step backward stable; J̄ and gx then agree with 50-digit
arithmetic to 1e-13 relative where the normal-equation solve was off by 1e-6
(tests/test_redundant.py). The square robots (n = m) keep their J⁻¹ expressions.

Orientation error for a desired orientation R_d: e_o = log(R_d Rᵀ)^∨, the rotation vector
taking the current orientation to the desired one, in base axes. For constant R_d its rate is
ė_o = −ω to first order in ‖e_o‖ (exactly −ω at e_o = 0), matching J's angular rows, so the
controllers use ė = ẋd − J q̇ with zero desired angular velocity.
"""

from __future__ import annotations

import casadi as ca


def jacobian_inverse(J: ca.SX) -> ca.SX:
    """J⁻¹ as an expression. Only valid away from singularities: callers check cond(J)."""
    return ca.solve(J, ca.SX.eye(J.shape[0]))


def cholesky_lower(M: ca.SX) -> ca.SX:
    """The Cholesky factor L (lower triangular, positive diagonal) of a symmetric positive
    definite n x n M = L Lᵀ, as an expression (column by column, structurally lower triangular)."""
    n = M.shape[0]
    L = [[ca.SX(0) for _ in range(n)] for _ in range(n)]
    for j in range(n):
        diagonal = M[j, j] - sum((L[j][k] * L[j][k] for k in range(j)), ca.SX(0))
        L[j][j] = ca.sqrt(diagonal)
        for i in range(j + 1, n):
            L[i][j] = (M[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), ca.SX(0))) / L[j][j]
    out = ca.SX(ca.Sparsity.lower(n))
    for j in range(n):
        for i in range(j, n):
            out[i, j] = L[i][j]
    return out


def lower_solve(L: ca.SX, B: ca.SX) -> ca.SX:
    """L⁻¹ B by forward substitution, L n x n lower triangular, B n x k."""
    n = L.shape[0]
    rows: list = []
    for i in range(n):
        acc = B[i, :]
        for k in range(i):
            acc = acc - L[i, k] * rows[k]
        rows.append(acc / L[i, i])
    return ca.vertcat(*rows)


def upper_inverse(R: ca.SX) -> ca.SX:
    """R⁻¹ of an m x m upper triangular R, by back substitution (upper triangular itself)."""
    m = R.shape[0]
    rows: list = [None] * m
    eye = ca.SX.eye(m)
    for i in reversed(range(m)):
        acc = eye[i, :]
        for k in range(i + 1, m):
            acc = acc - R[i, k] * rows[k]
        rows[i] = acc / R[i, i]
    return ca.vertcat(*rows)


def householder_qr(A: ca.SX) -> tuple[ca.SX, ca.SX]:
    """The thin QR A = Q R of an n x m A (n ≥ m, full column rank) by Householder reflections.

    Q (n x m) has orthonormal columns, R (m x m) is upper triangular. Each reflection
    I − 2 v vᵀ / (vᵀv) takes v = x + sign(x₀) ‖x‖ e₁ (the sign chosen at evaluation time, so
    v never cancels), hence Q is orthonormal to rounding whatever A's condition number.
    """
    n, m = A.shape
    R = ca.SX(A)
    reflectors = []
    for k in range(m):
        x = R[k:, k]
        sign = ca.if_else(x[0] >= 0, 1, -1)
        head = x[0] + sign * ca.norm_2(x)
        v = ca.vertcat(head, x[1:]) if k + 1 < n else head
        beta = 2 / ca.dot(v, v)
        R[k:, :] = R[k:, :] - (beta * v) @ (v.T @ R[k:, :])
        reflectors.append((k, v, beta))
    Q = ca.SX.eye(n)[:, :m]
    for k, v, beta in reversed(reflectors):
        Q[k:, :] = Q[k:, :] - (beta * v) @ (v.T @ Q[k:, :])
    upper = ca.SX(ca.Sparsity.upper(m))
    for j in range(m):
        for i in range(j + 1):
            upper[i, j] = R[i, j]
    return Q, upper


def cholesky_qr_factors(M: ca.SX, J: ca.SX) -> dict[str, ca.SX]:
    """``L`` (M = L Lᵀ), ``Q``, ``R`` (L⁻¹ Jᵀ = Q R) and ``Linv`` = L⁻¹ for an m x n J, n ≥ m."""
    L = cholesky_lower(M)
    Linv = lower_solve(L, ca.SX.eye(M.shape[0]))
    Q, R = householder_qr(Linv @ J.T)
    return {"L": L, "Q": Q, "R": R, "Linv": Linv}


def redundant_operational_terms(q, dq, M, C, g, J, Jdot, tau_f) -> dict[str, ca.SX]:
    """Mx, Bx, gx, fx, Ṁx, J̄ and Nᵀ of Khatib (1987), eqs. (2')-(5'), for any J of m x n, n ≥ m,
    through the Cholesky factor of M and the QR of L⁻¹ Jᵀ (:func:`cholesky_qr_factors`): J M⁻¹ Jᵀ
    is never formed."""
    m, n = J.shape
    f = cholesky_qr_factors(M, J)
    Rinv, QT_Linv = upper_inverse(f["R"]), f["Q"].T @ f["Linv"]
    Mx = Rinv @ Rinv.T  # (J M⁻¹ Jᵀ)⁻¹ = (Rᵀ R)⁻¹
    Mx = (Mx + Mx.T) / 2  # symmetric by construction; remove rounding asymmetry
    JbarT = Rinv @ QT_Linv  # J̄ᵀ = Mx J M⁻¹ = R⁻¹ Qᵀ L⁻¹
    Jbar = JbarT.T
    Bx = (JbarT @ C - Mx @ Jdot) @ Jbar
    gx = JbarT @ g
    fx = JbarT @ tau_f
    N_T = ca.SX.eye(n) - J.T @ JbarT
    Mx_dot = ca.reshape(ca.jtimes(ca.vec(Mx), q, dq), Mx.shape)
    return {"Mx": Mx, "Bx": Bx, "gx": gx, "fx": fx, "Mx_dot": Mx_dot, "Jbar": Jbar, "N_T": N_T}


def operational_terms(q, dq, M, C, g, J, Jdot, tau_f) -> dict[str, ca.SX]:
    """Mx, Bx, gx, fx, Ṁx, J̄ and Nᵀ from joint-space expressions in q and dq.

    Square J (n = m): eqs. (2)-(5) with J⁻¹, J̄ = J⁻¹ and Nᵀ = 0 (the expressions of Mx, Bx,
    gx, fx, Ṁx are exactly the square ones). n > m: :func:`redundant_operational_terms`.
    Fewer joints than task rows (n < m) has no operational space: ``ValueError``.
    """
    m, n = J.shape
    if n < m:
        raise ValueError(f"operational-space terms need at least as many joints as task rows, got J of {m} x {n}")
    if n > m:
        return redundant_operational_terms(q, dq, M, C, g, J, Jdot, tau_f)
    Jinv = jacobian_inverse(J)
    JinvT = Jinv.T
    Mx = JinvT @ M @ Jinv
    Mx = (Mx + Mx.T) / 2  # symmetric by construction; remove rounding asymmetry
    Bx = (JinvT @ C - Mx @ Jdot) @ Jinv
    gx = JinvT @ g
    fx = JinvT @ tau_f
    Mx_dot = ca.reshape(ca.jtimes(ca.vec(Mx), q, dq), Mx.shape)
    return {"Mx": Mx, "Bx": Bx, "gx": gx, "fx": fx, "Mx_dot": Mx_dot, "Jbar": Jinv, "N_T": ca.SX.zeros(n, n)}


def rotation_log(R: ca.SX) -> ca.SX:
    """Rotation vector (axis times angle θ ∈ [0, π], rad), shape (3, 1), of a 3x3 rotation matrix.

    With w = vee(R − Rᵀ)/2 = sinθ · axis and cosθ = (tr R − 1)/2, θ = atan2(‖w‖, cosθ) is
    accurate at every angle. The axis is taken two ways, chosen with ``if_else`` so that the
    result stays one expression:

    * cosθ ≥ 0 (θ ≤ π/2): (θ / sinθ) w, with the series 1 + θ²/6 of θ / sinθ near θ = 0;
    * cosθ < 0: w loses the axis as θ → π (sinθ → 0), so the axis comes from the symmetric
      part S = (R + Rᵀ)/2 = cosθ I + (1 − cosθ) axis axisᵀ: the column of S − cosθ I with the
      largest diagonal entry (at least (1 − cosθ)/3, so never small) is a multiple of the axis,
      normalised and signed so that axis · w ≥ 0.

    At θ = π exactly w = 0 and the vector is defined only up to sign (both give R).
    """
    w = ca.vertcat(R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]) / 2  # sinθ · axis
    s = ca.norm_2(w)
    c = (ca.trace(R) - 1) / 2
    theta = ca.atan2(s, c)
    # θ / sinθ, with its series near θ = 0 where both vanish
    ratio = ca.if_else(s < 1e-9, 1 + theta**2 / 6, theta / ca.fmax(s, 1e-300))
    # near π: axis axisᵀ ∝ S − cosθ I; take its column k with the largest diagonal entry
    d = [R[i, i] - c for i in range(3)]
    col = [ca.vertcat(*[d[k] if i == k else (R[i, k] + R[k, i]) / 2 for i in range(3)]) for k in range(3)]
    column = ca.if_else(ca.logic_and(d[0] >= d[1], d[0] >= d[2]), col[0], ca.if_else(d[1] >= d[2], col[1], col[2]))
    axis = column / ca.norm_2(column)
    sign = ca.if_else(ca.dot(axis, w) < 0, -1, 1)
    return ca.if_else(c >= 0, ratio * w, (sign * theta) * axis)


def pose_error(pose: ca.SX, p_des: ca.SX, R_des: ca.SX) -> ca.SX:
    """e = [p_d − p; log(R_d Rᵀ)] (m, rad) from a 4x4 pose and the desired position/rotation."""
    p = pose[0:3, 3]
    R = pose[0:3, 0:3]
    return ca.vertcat(p_des - p, rotation_log(R_des @ R.T))
