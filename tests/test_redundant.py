"""The redundant operational space (Khatib 1987) against Pinocchio's numerics.

Panda (7 joints, fingers locked): Mx = (J M⁻¹ Jᵀ)⁻¹, J̄ = M⁻¹ Jᵀ Mx, Bx, gx, fx through J̄ᵀ and
the null-space projector Nᵀ = I − Jᵀ J̄ᵀ, each recomputed with numpy from Pinocchio's numeric
M, C, g, J, J̇; Nᵀ τ₀ gives no task acceleration; P1, P2 (skew-symmetry, measured), P4 run on
it. PUMA 560 and UR5: the redundant formulas evaluated on their square J equal the square ones
(eqs. 2-5). A 5-joint arm: the pose task is refused, the 3-D position task is redundant. Near a
singular pose (cond(J) from 1e3 to 1e4) the terms against 50-digit arithmetic (mpmath).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import casadi as ca
import mpmath
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq, minimize_scalar

from conftest import pin_frame_jacobians
import ospnn.symbolic.model
from ospnn.core.config import load_config
from ospnn.symbolic import load_model
from ospnn.symbolic.description import ModelError
from ospnn.symbolic.model import OPERATIONAL_FUNCTIONS, PARAMETRIC_OPERATIONAL_FUNCTIONS
from ospnn.symbolic.operational import operational_terms, redundant_operational_terms
from ospnn.symbolic.dynamic_parameters import nominal_dynamic_parameters as nominal_pi

TOL = 1e-10


@pytest.fixture(scope="module")
def panda():
    """The shipped Panda, fingers locked by the ``panda`` scenario (Pinocchio's reduced model)."""
    m = load_model(config=load_config("panda"))
    assert m.nv == 7 and m.task_dim == 6
    return m


def _regular_states(model, count, seed=0, max_cond=50.0):
    rng = np.random.default_rng(seed)
    d = model.description
    lo, hi = np.maximum(d.lower, -3.0), np.minimum(d.upper, 3.0)
    states = []
    while len(states) < count:
        q = rng.uniform(lo, hi)
        if model.jacobian_condition(q) < max_cond:
            states.append((q, rng.uniform(-1.5, 1.5, model.nv)))
    return states


def _pinocchio_terms(model, q, dq, config=None):
    """M, C, g, J, J̇ from Pinocchio's numeric algorithms (armature as in the model) and τf (6) from
    the reference loop's own reading of the robot (:mod:`ospnn.sim.reference`, not the model's
    CasADi τf) for ``config`` (default: the Panda scenario's)."""
    from ospnn.sim.reference import build_model, friction_torque

    pm = model.description.pin_model
    data = pm.createData()
    M = pin.crba(pm, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    C = pin.computeCoriolisMatrix(pm, data, q, dq)
    g = pin.computeGeneralizedGravity(pm, data, q)
    J, dJ = pin_frame_jacobians(pm, pm.createData(), q, dq, pm.getFrameId(model.description.frame))
    _, friction, _ = build_model(config or load_config("panda"))
    return M, C, g, friction_torque(np.asarray(dq, dtype=float), friction), J, dJ


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


def test_panda_operational_terms_match_khatib_from_pinocchio(panda):
    for q, dq in _regular_states(panda, 8):
        M, C, g, tau_f, J, dJ = _pinocchio_terms(panda, q, dq)
        Minv = np.linalg.inv(M)
        Mx = np.linalg.inv(J @ Minv @ J.T)
        Jbar = Minv @ J.T @ Mx
        assert _rel(panda.Mx(q), Mx) < TOL
        assert _rel(panda.Jbar(q), Jbar) < TOL
        assert _rel(panda.Bx(q, dq), (Jbar.T @ C - Mx @ dJ) @ Jbar) < TOL
        assert _rel(panda.gx(q), Jbar.T @ g) < TOL
        assert _rel(panda.fx(q, dq), Jbar.T @ tau_f) < TOL
        N_T = np.eye(7) - J.T @ Jbar.T
        assert _rel(panda.N_T(q), N_T) < TOL
        # a genuinely redundant arm: the projector has rank n - m = 1 and J J̄ = I
        assert np.linalg.matrix_rank(N_T, tol=1e-8) == 1
        # J J̄ = I to the rounding of a solve with cond(J M⁻¹ Jᵀ) up to ~1e4
        np.testing.assert_allclose(J @ panda.Jbar(q), np.eye(6), atol=1e-9)


def test_null_space_torque_gives_no_task_acceleration(panda):
    rng = np.random.default_rng(3)
    for q, _ in _regular_states(panda, 8, seed=1):
        M, *_, J, _ = _pinocchio_terms(panda, q, np.zeros(7))
        tau0 = rng.uniform(-20, 20, 7)
        acc = J @ np.linalg.solve(M, panda.N_T(q) @ tau0)
        assert np.max(np.abs(acc)) < TOL  # m/s², rad/s² for |τ₀| <= 20 N m
        # while the same torque without the projector does accelerate the task
        assert np.max(np.abs(J @ np.linalg.solve(M, tau0))) > 1e-3


def test_panda_parametric_forms_equal_the_nominal_ones_at_nominal_pi(panda):
    """M_p, C_p, g_p are other expressions than M, C, g: equal to rounding (cond(M) ~ 1e3)."""
    pi = nominal_pi(panda.description)
    f = panda.functions
    for q, dq in _regular_states(panda, 3, seed=2):
        assert _rel(np.array(f["Mx_p"](q, pi)), panda.Mx(q)) < 1e-11
        assert _rel(np.array(f["Bx_p"](q, dq, pi)), panda.Bx(q, dq)) < 1e-10
        assert _rel(np.array(f["gx_p"](q, pi)).ravel(), panda.gx(q)) < 1e-11
    assert all(name in f for name in OPERATIONAL_FUNCTIONS + PARAMETRIC_OPERATIONAL_FUNCTIONS)


def test_panda_mx_dot_is_the_derivative_of_mx(panda):
    for q, dq in _regular_states(panda, 3, seed=4):
        h = 1e-6
        numeric = (panda.Mx(q + h * dq) - panda.Mx(q - h * dq)) / (2 * h)
        assert _rel(panda.Mx_dot(q, dq), numeric) < 1e-6


def _both_forms(model):
    """The square (eqs. 2-5) and the redundant (Khatib) terms of one robot as Functions of (q, dq)."""
    f = model.functions
    q = ca.SX.sym("q", model.nv)
    dq = ca.SX.sym("dq", model.nv)
    args = (q, dq, f["M"](q), f["C"](q, dq), f["g"](q), f["J"](q), f["Jdot"](q, dq), f["tau_f"](dq))
    names = ("Mx", "Bx", "gx", "fx", "Mx_dot", "Jbar", "N_T")
    square, redundant = operational_terms(*args), redundant_operational_terms(*args)
    return (ca.Function("square", [q, dq], [square[n] for n in names]),
            ca.Function("redundant", [q, dq], [redundant[n] for n in names]), names)


# Relative agreement of the two forms on a square J. Mx, gx, Ṁx agree to 1e-12; J̄ (R⁻¹ Qᵀ L⁻¹
# through the Cholesky factor of M and the QR of L⁻¹ Jᵀ) and what is built on it (Bx, fx, Nᵀ = 0)
# only to the rounding floor eps · cond(J) · cond(M)^½ (cond(J) <= 50, cond(M) ~ 1e3-1e4 on the
# PUMA, UR5): 1e-10.
# The models' own Functions for nv = 6 are the square forms, bit for bit.
SQUARE_VS_REDUNDANT = {"Mx": 1e-12, "gx": 1e-12, "Mx_dot": 1e-12, "Bx": 1e-10, "fx": 1e-10,
                       "Jbar": 1e-10, "N_T": 1e-10}


@pytest.mark.parametrize("robot", ["puma560", "ur5"])
def test_redundant_formulas_on_six_joints_equal_the_square_ones(robot, puma):
    model = puma if robot == "puma560" else load_model(config=load_config("ur5"))
    square, redundant, names = _both_forms(model)
    for q, dq in _regular_states(model, 20, seed=5):
        a = [np.array(x) for x in square(q, dq)]
        b = [np.array(x) for x in redundant(q, dq)]
        for name, x, y in zip(names, a, b):
            assert _rel(y, x) < SQUARE_VS_REDUNDANT[name], name
        # and the model's Functions (built by operational_terms) are the square forms exactly
        assert np.array_equal(np.array(model.functions["Mx"](q)), a[0])
        assert np.array_equal(np.array(model.functions["Bx"](q, dq)), a[1])
        assert np.max(np.abs(a[names.index("N_T")])) == 0  # the square form's Nᵀ is exactly zero
        np.testing.assert_allclose(a[names.index("Jbar")] @ model.J(q), np.eye(6), atol=1e-12)


def test_fewer_joints_than_task_rows_is_refused():
    q = ca.SX.sym("q", 5)
    J = ca.SX.sym("J", 6, 5)
    with pytest.raises(ValueError, match="at least as many joints as task rows, got J of 6 x 5"):
        operational_terms(q, q, ca.SX.eye(5), ca.SX.eye(5), q, J, J, q)


def _five_joint_urdf(folder: Path) -> Path:
    """The shipped PUMA 560 with joint6 fixed (and its drive removed): 5 joints."""
    text = (Path(ospnn.symbolic.model.__file__).parent / "robots" / "puma560.urdf").read_text()
    root = ET.fromstring(text)
    for joint in root.iter("joint"):
        if joint.get("name") == "joint6":
            joint.set("type", "fixed")
            for tag in ("limit", "axis", "dynamics"):
                for el in joint.findall(tag):
                    joint.remove(el)
    for drive in list(root):
        if drive.tag.endswith("}drive") and drive.get("joint") == "joint6":
            root.remove(drive)
    path = folder / "puma5.urdf"
    ET.ElementTree(root).write(path)
    return path


def test_five_joint_robot_has_no_pose_task_but_a_position_one(tmp_path):
    """Fewer joints than task rows is refused with the numbers; the 3-D position task has
    redundant operational terms (3 rows, 5 joints) checked against Pinocchio's numerics."""
    urdf = _five_joint_urdf(tmp_path)
    with pytest.raises(ModelError, match=r"'pose' has 6 rows, but the robot has only 5 free joints"):
        load_model(urdf)
    cfg = load_config(None, {"model": {"robot": str(urdf), "task": "position"}})
    m = load_model(config=cfg)
    assert (m.nv, m.task_dim) == (5, 3)
    for q, dq in _regular_states(m, 4, seed=6):
        M, C, g, tau_f, J, dJ = _pinocchio_terms(m, q, dq, cfg)
        J, dJ = J[:3], dJ[:3]
        Mx = np.linalg.inv(J @ np.linalg.solve(M, J.T))
        Jbar = np.linalg.solve(M, J.T) @ Mx
        assert m.Mx(q).shape == (3, 3) and m.N_T(q).shape == (5, 5)
        assert _rel(m.Mx(q), Mx) < TOL
        assert _rel(m.Bx(q, dq), (Jbar.T @ C - Mx @ dJ) @ Jbar) < TOL
        assert _rel(m.gx(q), Jbar.T @ g) < TOL
        assert np.max(np.abs(J @ np.linalg.solve(M, m.N_T(q) @ np.linspace(-5, 5, 5)))) < TOL


def test_redundant_arm_is_accepted_by_the_controllers(panda):
    """The controllers take nv = 7 (null-space posture, tests/test_redundant_control.py): the
    scenario is built from the Panda's own pose; the PUMA's 6-joint default pose is refused with
    the count."""
    from ospnn.core.config import Config
    from ospnn.sim.scenario import ScenarioError, make_scenario

    panda.require_operational_space()  # no error
    scenario = make_scenario(panda, load_config("panda"))
    assert scenario.q0.shape == (7,)
    with pytest.raises(ScenarioError, match=r"trajectory.centre_configuration needs 7 values"):
        make_scenario(panda, Config())


def test_p2_skew_symmetry_holds_for_the_redundant_bx(panda):
    """Ṁx − 2Bx is skew-symmetric also for nv > 6 with Bx = (J̄ᵀ C − Mx J̇) J̄: with Mx = J̄ᵀ M J̄,
    Ṁ = C + Cᵀ, J̄ᵀ M = Mx J and J J̄ = I, Ṁx = Bx + Bxᵀ. Measured, not assumed; a Bx built on
    the kinematic pseudo-inverse J⁺ instead of J̄ breaks it (so the check can fail)."""
    from ospnn.analysis.evaluate import batch
    from ospnn.analysis.properties import operational_coriolis, skew_residuals

    states = _regular_states(panda, 20, seed=7)
    q = np.array([s[0] for s in states])
    dq = np.array([s[1] for s in states])
    f = panda.functions
    ratio, _ = skew_residuals(batch(f["Mx_dot"], q, dq), batch(f["Bx"], q, dq))
    assert ratio.max() < 1e-8
    # P2's own operational Coriolis matrix (eq. 3 with J̄ for a redundant arm) is the model's Bx
    for k in range(3):
        assert _rel(np.array(operational_coriolis(panda)(q[k], dq[k])), panda.Bx(q[k], dq[k])) < 1e-12
    qs, dqs = ca.SX.sym("q", 7), ca.SX.sym("dq", 7)
    J = f["J"](qs)
    Jpinv = J.T @ ca.solve(J @ J.T, ca.SX.eye(6))
    wrong = ca.Function("Bx_pinv", [qs, dqs], [(Jpinv.T @ f["C"](qs, dqs) - f["Mx"](qs) @ f["Jdot"](qs, dqs)) @ Jpinv])
    wrong_ratio, _ = skew_residuals(batch(f["Mx_dot"], q, dq), batch(wrong, q, dq))
    assert wrong_ratio.max() > 1e-3


def test_p1_and_p4_on_the_redundant_arm(panda):
    """P1 (Mx positive definite) and P4 (‖gx‖ bounded) run on nv = 7 with their optimisers."""
    from ospnn.analysis.properties import check_p1, check_p4

    states = _regular_states(panda, 12, seed=8, max_cond=20.0)
    q = np.array([s[0] for s in states])
    lo, hi = q.min(axis=0) - 0.05, q.max(axis=0) + 0.05

    class Box:  # one box around every sample
        def box(self, index):
            return lo, hi

    p1 = check_p1(panda, Box(), q, np.zeros(len(q), dtype=int), starts=1)
    lam = np.array([np.linalg.eigvalsh(panda.Mx(qk)) for qk in q])
    assert p1.holds and 0 < p1.Mm <= lam[:, 0].min() + 1e-12 and p1.MM >= lam[:, -1].max() - 1e-12
    p4 = check_p4(panda, Box(), q, np.zeros(len(q), dtype=int), starts=1)
    norms = [np.linalg.norm(panda.gx(qk)) for qk in q]
    assert np.isfinite(p4.gM) and p4.gM >= max(norms) - 1e-9


def _circle_ik(model, cfg, **kwargs):
    from ospnn.sim.scenario import inverse_kinematics, make_circle

    c = make_circle(model, cfg)
    q_c = np.asarray(cfg.trajectory.centre_configuration, dtype=float)
    n = cfg.trajectory.samples_checked
    seed, path = q_c, []
    for k in range(n + 1):
        angle = 2 * np.pi * k / n
        p = c.centre + c.radius * (np.cos(angle) * c.a + np.sin(angle) * c.b)
        q = inverse_kinematics(model, p, c.R_des, seed, **({"q_rest": q_c} | kwargs))
        assert q is not None, k
        assert np.linalg.norm(model.pose_error(q, p, c.R_des)) < 1e-9
        path.append(q)
        seed = q
    return np.array(path)


def test_redundant_ik_of_the_circle_is_continuous_and_closes(panda):
    """The null-space pull towards the centre configuration makes the IK a function of the point:
    one revolution returns to its start (a pull towards the previous point drifts instead)."""
    cfg = load_config("panda")
    path = _circle_ik(panda, cfg)
    d = panda.description
    assert np.all(path > d.lower) and np.all(path < d.upper)
    assert np.abs(np.diff(path, axis=0)).max() < 0.02  # rad per 1° of the circle
    assert np.abs(path[-1] - path[0]).max() < 1e-9
    drifting = _circle_ik(panda, cfg, q_rest=None)  # rest = each seed: no memory of the centre
    assert np.abs(drifting[-1] - drifting[0]).max() > 1e-3


def test_position_task_ik_ignores_the_orientation():
    from ospnn.sim.scenario import inverse_kinematics

    cfg = load_config("ur5", {"model": {"task": "position"}})
    model = load_model(config=cfg)
    q_c = np.asarray(cfg.trajectory.centre_configuration)
    target = model.fk(q_c)[:3, 3] + np.array([0.03, -0.02, 0.01])
    q = inverse_kinematics(model, target, np.eye(3), q_c)
    assert np.linalg.norm(model.fk(q)[:3, 3] - target) < 1e-10
    assert np.linalg.norm(model.pose_error(q, target, np.eye(3))[3:]) > 0.1  # orientation left free


# ----------------------------------------------------------------------------- near a singular pose

PANDA_NOMINAL = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
"""The Panda scenario's centre configuration; its elbow (joint 4) becomes singular near q4 = -0.467."""
BAND_TOLERANCE = 1e-10
"""Relative error of J̄, gx (and Mx, Bx, fx, Nᵀ) against 50-digit arithmetic for cond(J) up to 1e4
(the J M⁻¹ Jᵀ solve the terms used before was off by 1.6e-6 for J̄ and 3.6e-6 for gx at 4.6e3)."""


def _elbow_pose_at_condition(panda, offsets, log10_condition):
    """A Panda pose with cond(J) = 10**log10_condition: the nominal pose moved by ``offsets`` on
    joints 1, 2, 3, 6 and 7 (q5 = 0 keeps the elbow's singularity: the arm stretched), and joint 4
    put beside its singular value (the smallest singular value of J minimised over q4), at the
    distance where the condition number is the one asked."""
    q = PANDA_NOMINAL.copy()
    q[[0, 1, 2, 5, 6]] += offsets

    def with_q4(v):
        p = q.copy()
        p[3] = v
        return p

    def condition(v):
        return np.linalg.cond(panda.functions["J"](with_q4(v)).full())

    singular = minimize_scalar(lambda v: np.linalg.svd(panda.functions["J"](with_q4(v)).full(), compute_uv=False)[-1],
                               bounds=(-0.9, -0.1), method="bounded", options={"xatol": 1e-12}).x
    assert condition(singular) > 1e5  # a genuine singularity, so the band lies beside it
    d = brentq(lambda d: np.log10(condition(singular + d)) - log10_condition, 1e-7, 0.3, xtol=1e-14)
    return with_q4(singular + d)


def _mp(a):
    return mpmath.matrix(np.atleast_2d(a).tolist()) if np.ndim(a) == 2 else mpmath.matrix(np.asarray(a).tolist())


def _khatib_50_digits(M, C, g, tau_f, J, dJ):
    """Mx, J̄, Bx, gx, fx, Nᵀ of Khatib (1987) from Pinocchio's numeric inputs, at 50 digits."""
    with mpmath.workdps(50):
        Mm, Jm = _mp(M), _mp(J)
        Minv = mpmath.inverse(Mm)
        Mx = mpmath.inverse(Jm * Minv * Jm.T)
        Jbar = Minv * Jm.T * Mx
        out = {"Mx": Mx, "Jbar": Jbar, "Bx": (Jbar.T * _mp(C) - Mx * _mp(dJ)) * Jbar, "gx": Jbar.T * _mp(g),
               "fx": Jbar.T * _mp(tau_f), "N_T": mpmath.eye(M.shape[0]) - Jm.T * Jbar.T}
        return {k: np.array(v.tolist(), dtype=float).squeeze() for k, v in out.items()}


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(offsets=st.lists(st.floats(-0.25, 0.25), min_size=5, max_size=5),
       log10_condition=st.floats(3.0, 4.0), seed=st.integers(0, 1000))
def test_redundant_terms_near_a_singular_pose_match_50_digit_arithmetic(panda, offsets, log10_condition, seed):
    q = _elbow_pose_at_condition(panda, np.array(offsets), log10_condition)
    assert np.log10(np.linalg.cond(panda.functions["J"](q).full())) == pytest.approx(log10_condition, abs=1e-6)
    dq = np.random.default_rng(seed).uniform(-1.0, 1.0, 7)
    exact = _khatib_50_digits(*_pinocchio_terms(panda, q, dq))
    f = panda.functions  # the Functions themselves: the numpy accessors refuse cond(J) >= 1e4
    ours = {"Mx": f["Mx"](q), "Jbar": f["Jbar"](q), "Bx": f["Bx"](q, dq), "gx": f["gx"](q), "fx": f["fx"](q, dq),
            "N_T": f["N_T"](q)}
    ours = {k: np.array(v).squeeze() for k, v in ours.items()}
    for name, value in ours.items():
        error = np.max(np.abs(value - exact[name])) / np.max(np.abs(exact[name]))
        assert error <= BAND_TOLERANCE, f"{name}: relative error {error:.3g} at cond(J) = 10^{log10_condition:.3f}"


def test_the_normal_equation_form_loses_the_digits_the_factored_form_keeps(panda):
    """The check above can fail: J̄ solved from J M⁻¹ Jᵀ (the form the terms used before) on the same
    inputs is off by far more than the tolerance at cond(J) = 4.6e3, while the model's J̄ is not."""
    q = _elbow_pose_at_condition(panda, np.zeros(5), np.log10(4.6e3))
    f = panda.functions
    qs = ca.SX.sym("q", 7)
    M, J = f["M"](qs), f["J"](qs)
    Minv_JT = ca.solve(M, J.T)
    naive = ca.Function("Jbar_normal_equations", [qs], [ca.solve(J @ Minv_JT, Minv_JT.T).T])
    exact = _khatib_50_digits(*_pinocchio_terms(panda, q, np.zeros(7)))["Jbar"]

    def error(value):
        return np.max(np.abs(value - exact)) / np.max(np.abs(exact))

    assert error(np.array(naive(q))) > 1e3 * BAND_TOLERANCE
    assert error(panda.Jbar(q)) <= BAND_TOLERANCE
