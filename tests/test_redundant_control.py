"""Issue 13: the controllers on redundant arms (more joints than task rows, n > m).

τ = Jᵀ F + Nᵀ τ₀, τ₀ = −K₀ (q − q_rest) − D₀ q̇: inverse dynamics and PD + gravity project the
posture torque with the model's dynamically consistent Nᵀ = I − Jᵀ J̄ᵀ (Khatib 1987), the NN
controller (no model) with the kinematic I − J⁺ J. References are Pinocchio's numerics
(tests/test_redundant.py's helpers) and the Python reference loop (sim/reference.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from ospnn.codegen import controllers as ctl
from ospnn.codegen.layout import LoopStructure
from ospnn.core.config import Config, ConfigError, load_config
from ospnn.sim.compiled import build_loop, dynamic_parameters, run_loop
from ospnn.sim.reference import reference_run
from ospnn.sim.scenario import make_scenario
from ospnn.symbolic import load_model
from ospnn.symbolic.problem import nn_initial_state, nn_layout
from test_redundant import _pinocchio_terms, _regular_states

NO_POSTURE = {"controllers": {"posture": {"k0": 0.0, "d0": 0.0}}}


@pytest.fixture(scope="module")
def panda_setup():
    cfg = load_config("panda")
    model = load_model(config=cfg)
    assert model.nv == 7 and model.task_dim == 6
    return model, make_scenario(model, cfg), cfg


# ----------------------------------------------------------------------------- structure


@pytest.mark.parametrize("robot", ["puma560", "ur5"])
def test_square_robots_keep_their_layouts(robot):
    """n = m: no posture entries, the NN state as before (∫e 6, M̂x 36 outputs)."""
    cfg = load_config(None if robot == "puma560" else robot)
    model = load_model(config=cfg)
    sizes = {}
    for kind in ("id", "pdg", "nn"):
        layout = ctl.controller_layout(model, LoopStructure.of(cfg, kind))
        assert not any(name.startswith("posture.") for name in layout.names), kind
        sizes[kind] = layout.size
    # id: kp 6 + kv 6 + π 66 + the ramped circle 21; pdg: the same + ki 6 + dt 1;
    # nn: kv, Λ, Λi 18 + F 4 + G 4 + κ, dt 2 + 21
    assert sizes == {"id": 99, "pdg": 106, "nn": 49}
    nn = cfg.controllers.nn
    assert nn_layout(6, nn) == nn_layout(6, nn, 6)
    sl = nn_layout(6, nn, 6).slices()
    assert sl["eint"] == slice(0, 6) and sl["W_M"] == slice(6, 6 + 10 * 36)
    np.testing.assert_array_equal(nn_initial_state(6, nn), nn_initial_state(6, nn, 6))


def test_redundant_layouts_carry_the_posture(panda_setup):
    model, _, cfg = panda_setup
    for kind in ("id", "pdg", "nn"):
        layout = ctl.controller_layout(model, LoopStructure.of(cfg, kind))
        sl = layout.slices()
        assert [sl[f"posture.{k}"].stop - sl[f"posture.{k}"].start for k in ("k0", "d0", "q_rest")] == [7, 7, 7]
    values = ctl.posture_values(cfg, 7)
    np.testing.assert_array_equal(values["posture.k0"], np.full(7, cfg.controllers.posture.k0))
    np.testing.assert_array_equal(values["posture.q_rest"], cfg.trajectory.centre_configuration)
    # task-space NN: inputs by the 7 joints, outputs by the 6 task rows
    layout = nn_layout(7, cfg.controllers.nn, 6)
    assert layout.inputs == (8, 15, 8, 15) and layout.outputs == (36, 36, 6, 6)  # z_f = [1, q, q̇]


# ----------------------------------------------------------------------------- the posture term


def _ctrl_and_params(model, cfg, kind, scenario_circle, pi):
    f = ctl.controller_function(model, LoopStructure.of(cfg, kind))
    with_p = f.layout.pack(ctl.controller_values(kind, cfg, scenario_circle, pi))
    without = f.layout.pack(ctl.controller_values(kind, cfg.updated(NO_POSTURE), scenario_circle, pi))
    return f.function, with_p, without


@pytest.mark.parametrize("task", ["pose", "position"])
def test_posture_term_gives_no_task_acceleration(task):
    """Through the generated ctrl Functions: the posture part Δτ of inverse dynamics and PD +
    gravity is Nᵀ τ₀ with Khatib's Nᵀ from Pinocchio's M and J, and J M⁻¹ Δτ = 0 (1e-10); the
    NN's Δτ = (I − J⁺ J) τ₀ leaves the task velocity alone (J Δτ = 0) but not the acceleration."""
    cfg = load_config("panda").updated({"model": {"task": task}})
    model = load_model(config=cfg)
    m = model.task_dim
    scenario = make_scenario(model, cfg)
    pi = dynamic_parameters(model, cfg)[1]
    po = ctl.posture_values(cfg, 7)
    funcs = {k: _ctrl_and_params(model, cfg, k, scenario.circle, pi) for k in ("id", "pdg", "nn")}
    s_nn = ctl.controller_initial_state("nn", 7, cfg)
    for q, dq in _regular_states(model, 6, seed=3):
        M, *_, J6, _ = _pinocchio_terms(model, q, dq)
        J = J6[:m]
        Minv_JT = np.linalg.solve(M, J.T)
        Jbar = Minv_JT @ np.linalg.inv(J @ Minv_JT)
        N_T = np.eye(7) - J.T @ Jbar.T
        tau0 = -po["posture.k0"] * (q - po["posture.q_rest"]) - po["posture.d0"] * dq
        for kind, (f, p_with, p_without) in funcs.items():
            s = s_nn if kind == "nn" else np.zeros(1)
            d_tau = (np.array(f(q, dq, 0.7, s, p_with)[0]) - np.array(f(q, dq, 0.7, s, p_without)[0])).ravel()
            assert np.linalg.norm(d_tau) > 1e-3 * np.linalg.norm(tau0), kind  # the term is there
            acc = np.linalg.solve(M, d_tau)
            if kind == "nn":
                P = np.eye(7) - np.linalg.pinv(J) @ J
                np.testing.assert_allclose(d_tau, P @ tau0, atol=1e-10 * max(1.0, np.abs(tau0).max()))
                assert np.abs(J @ d_tau).max() < 1e-10 * max(1.0, np.abs(d_tau).max())
                assert np.abs(J @ acc).max() > 1e-6 * np.abs(acc).max()  # kinematic: not dynamically consistent
            else:
                np.testing.assert_allclose(d_tau, N_T @ tau0, atol=1e-10 * max(1.0, np.abs(tau0).max()))
                assert np.abs(J @ acc).max() < 1e-10 * max(1.0, np.abs(acc).max()), kind


def test_parametric_projector_is_khatibs_at_the_model_parameters(panda_setup):
    model, _, cfg = panda_setup
    pi = dynamic_parameters(model, cfg)[1]
    for q, dq in _regular_states(model, 4, seed=5):
        M, *_, J, _ = _pinocchio_terms(model, q, dq)
        Minv_JT = np.linalg.solve(M, J.T)
        N_T = np.eye(7) - J.T @ (Minv_JT @ np.linalg.inv(J @ Minv_JT)).T
        np.testing.assert_allclose(np.array(model.functions["N_T_p"](q, pi)), N_T, atol=1e-10)
        np.testing.assert_allclose(np.array(model.functions["N_T_p"](q, pi)), model.N_T(q), atol=1e-11)


# ----------------------------------------------------------------------------- closed loop


@pytest.mark.parametrize("robot", ["ur5", "panda"])
@pytest.mark.parametrize("controller", ["id", "pdg"])
def test_model_based_controllers_track_the_circle_with_the_posture_bounded(robot, controller):
    """6 s (1 s ramp, then 1.25 periods): after the ramp inverse dynamics keeps the position
    error below 0.01 mm, PD + gravity below 2 mm; the joints stay within 0.05 rad of the inverse
    kinematics path (pulled to q_rest), while without the posture term the Panda's self-motion
    drifts away (to a joint limit)."""
    cfg = load_config(robot)
    model = load_model(config=cfg)
    scenario = make_scenario(model, cfg)
    run = run_loop(build_loop(model, scenario, cfg, controller), model, cfg, scenario.q0, scenario.dq0, 6.0)
    assert run.status == "completed"
    late = run.t >= 2.0
    position_error = np.linalg.norm(run.e[late, :3], axis=1).max()
    assert position_error < (1e-5 if controller == "id" else 2e-3)

    def off_path(q):
        return max(np.min(np.linalg.norm(scenario.path_q - x, axis=1)) for x in q)

    assert off_path(run.q[late]) < 0.05
    if robot == "panda" and controller == "id":
        free = cfg.updated(NO_POSTURE)
        drift = run_loop(build_loop(model, scenario, free, "id"), model, free, scenario.q0, scenario.dq0, 6.0)
        assert drift.status == "joint-limit excursion" or off_path(drift.q[drift.t >= 2.0]) > 0.5


@pytest.mark.parametrize("controller", ["id", "pdg", "nn"])
def test_compiled_loop_equals_python_reference_on_panda(panda_setup, controller):
    model, scenario, cfg = panda_setup
    a = run_loop(build_loop(model, scenario, cfg, controller), model, cfg, scenario.q0, scenario.dq0, 0.3)
    b = reference_run(cfg, controller, 0.3)
    assert a.status == b.status == "completed"
    assert a.t.shape == b.t.shape
    for name in ("q", "dq", "x", "e", "tau", "diag", "s_final"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.max(np.abs(x - y)) <= 1e-8 * max(1.0, np.max(np.abs(y))), name


# ----------------------------------------------------------------------------- bad input


def test_posture_configuration_errors(panda_setup):
    model, scenario, cfg = panda_setup
    with pytest.raises(ConfigError, match=r"'controllers.posture.k0' must be non-negative, got -1.0"):
        Config().updated({"controllers": {"posture": {"k0": -1.0}}})
    with pytest.raises(ConfigError, match=r"'controllers.posture.d0' must be a number or a non-empty list"):
        Config().updated({"controllers": {"posture": {"d0": []}}})
    bad = cfg.updated({"controllers": {"posture": {"k0": [1.0, 2.0]}}})
    with pytest.raises(ConfigError, match=r"'controllers.posture.k0' needs one number or 7 \(one per joint\), got \[1.0, 2.0\]"):
        ctl.controller_values("id", bad, scenario.circle, dynamic_parameters(model, bad)[1])
    bad = cfg.updated({"controllers": {"posture": {"q_rest": [0.0] * 6}}})
    with pytest.raises(ConfigError, match=r"'controllers.posture.q_rest' needs 7 values"):
        ctl.controller_values("pdg", bad, scenario.circle, dynamic_parameters(model, bad)[1])
