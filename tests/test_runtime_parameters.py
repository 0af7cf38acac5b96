"""Run-time parameters of the generated loop: one compiled loop per structure.

The references are independent of the parameter machinery: the baked build (the same
configuration's values folded into the C as constants), the count of codegen build folders,
Pinocchio's own numerics with a payload appended to the last body (``appendBodyToJoint``),
and the Python reference loop, which builds its plant and model from the dynamic parameters
with Pinocchio.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from ospnn.codegen.controllers import controller_layout, observe_layout, plant_layout
from ospnn.codegen.estimators import estimator_layout
from ospnn.codegen.layout import Entry, LoopStructure, ParameterLayout
from ospnn.core.config import Config, config_from_dict, load_config
from ospnn.sim.compiled import build_counts, build_loop, clear_loop_memo, loop_functions, loop_parameters, run_loop
from ospnn.sim.reference import reference_run
from ospnn.sim.scenario import make_scenario
from ospnn.symbolic import load_model

PAYLOAD = {"plant": {"payload": {"mass": 2.5, "com": [0.01, -0.02, 0.06],
                                 "inertia": [0.004, 0.0002, -0.0001, 0.005, 0.0003, 0.003]}}}
MODEL_ERROR = {"model_error": {"mass_scale": 1.1, "inertia_scale": 0.9, "relative_std": 0.05, "seed": 4}}
OBSERVER = {"sensing": {"estimator": "model-observer", "observer_bandwidth_hz": 18.0}}


@pytest.fixture(scope="module")
def setup():
    cfg = Config()
    model = load_model(config=cfg)
    return model, make_scenario(model, cfg), cfg


def _close(a, b, rel: float) -> bool:
    return np.max(np.abs(a - b)) <= rel * max(1.0, np.max(np.abs(b)))


# ----------------------------------------------------------------------------- parameterised = baked


@pytest.mark.parametrize("controller, scenario_name, changes", [
    ("id", None, {}),
    ("pdg", None, OBSERVER),
    ("nn", "realtime", {}),  # diff-lpf, quantised, one sample of delay, the gains it allows
])
def test_parameterised_loop_equals_baked_loop(setup, controller, scenario_name, changes):
    """At equal values the loop with parameter inputs and the loop with them folded in as
    constants give the same run to 1e-12 (a real-time estimator in two of them)."""
    model, scenario, _ = setup
    cfg = load_config(scenario_name, changes)
    loop = build_loop(model, scenario, cfg, controller)
    baked = build_loop(model, scenario, cfg, controller, baked=True)
    assert baked.baked and not loop.baked and baked.built.folder != loop.built.folder
    # the baked Functions have the same signature; their parameter input is not used
    for f in ("ctrl", "plant_step", "observe", "est"):
        generated = ca.external(f, str(baked.built.library))
        assert generated.name_in(generated.n_in() - 1) == "p"
    a = run_loop(loop, model, cfg, scenario.q0, scenario.dq0, 0.4)
    b = run_loop(baked, model, cfg, scenario.q0, scenario.dq0, 0.4)
    assert a.status == b.status == "completed"
    for name in ("q", "dq", "dq_hat", "x", "xd", "e", "tau", "diag", "s_final"):
        assert _close(getattr(a, name), getattr(b, name), 1e-12), name


# ----------------------------------------------------------------------------- one compile per structure


def _changed_runs(model, base_cfg, controller, changes):
    """Build base and each change, assert nothing is described again or compiled, and return the
    base run and the changed runs (0.05 s each)."""
    scenario = make_scenario(model, base_cfg)
    base = build_loop(model, scenario, base_cfg, controller)
    counts = build_counts()  # this process's: another test process may compile into the shared cache meanwhile
    runs = {"base": run_loop(base, model, base_cfg, scenario.q0, scenario.dq0, 0.05)}
    for label, change in changes.items():
        cfg = base_cfg.updated(change)
        sc = make_scenario(model, cfg)
        loop = build_loop(model, sc, cfg, controller)
        assert loop.built.folder == base.built.folder, label
        runs[label] = run_loop(loop, model, cfg, sc.q0, sc.dq0, 0.05)
    after = build_counts()
    assert (after.described, after.compiled) == (counts.described, counts.compiled)
    assert after.reused == counts.reused + len(changes)
    # a new process: nothing in memory, the structure's folder serves every value
    clear_loop_memo()
    again = build_loop(model, make_scenario(model, base_cfg.updated(changes[next(iter(changes))])),
                       base_cfg.updated(changes[next(iter(changes))]), controller)
    assert again.built.compiled is False and again.built.folder == base.built.folder
    assert build_counts().compiled == counts.compiled
    return runs


def test_changing_a_gain_trajectory_seed_payload_or_rate_compiles_nothing(setup):
    model, _, cfg = setup
    changes = {
        "kv": {"controllers": {"nn": {"kv": [250.0, 250.0, 250.0, 4.0, 4.0, 4.0]}}},
        "kappa": {"controllers": {"nn": {"kappa": 0.031}}},
        "seed": {"controllers": {"nn": {"seed": 7}}},
        "radius": {"trajectory": {"radius": 0.08}},
        "centre": {"trajectory": {"centre_configuration": [0.1, 0.75, -3.1, 0.05, 0.8, 0.0]}},
        "period": {"trajectory": {"period": 3.0}},
        "plane": {"trajectory": {"plane": "xz"}},
        "payload": PAYLOAD,
        "rate": {"simulation": {"control_rate": 800.0, "substeps": 3}},
        "friction": {"friction": {"stiction_ratio": 0.2, "sign_smoothing_velocity": 0.02}},
    }
    runs = _changed_runs(model, cfg, "nn", changes)
    base = runs["base"]
    for label in changes:  # each value reached the loop
        run = runs[label]
        assert run.status == "completed", label
        same = [np.allclose(a, b, rtol=1e-12, atol=0) for a, b in
                ((run.q[-1], base.q[-1]), (run.xd[-1], base.xd[-1]), (run.s_final, base.s_final))]
        assert not all(same), label


def test_changing_the_sensing_design_or_the_model_compiles_nothing(setup):
    model, _, _ = setup
    runs = _changed_runs(model, load_config("realtime"), "pdg", {
        "cutoff": {"sensing": {"lpf_cutoff_hz": 35.0}},
        "rate": {"simulation": {"control_rate": 2000.0}},
        "gain": {"controllers": {"pdg": {"kp": [4000.0, 4000.0, 4000.0, 80.0, 80.0, 80.0]}}},
    })
    assert not np.allclose(runs["cutoff"].dq_hat, runs["base"].dq_hat)
    base = config_from_dict({**OBSERVER, **{"simulation": {"log_decimation": 1}}})
    runs = _changed_runs(model, base, "pdg", {
        "bandwidth": {"sensing": {"observer_bandwidth_hz": 30.0}},
        "poles": {"sensing": {"observer_poles": [0.9, 0.92, 0.94]}},
        "model_error": MODEL_ERROR,
        "payload": PAYLOAD,
    })
    for label in ("bandwidth", "poles", "model_error", "payload"):
        assert not np.allclose(runs[label].dq_hat, runs["base"].dq_hat), label


def test_structure_ignores_the_values_and_tells_kinds_apart():
    base = LoopStructure.of(Config(), "pdg")
    cfg = config_from_dict({"controllers": {"nn": {"hidden": [3, 4, 5, 6]}}, "sensing": {"lpf_order": 4},
                            "trajectory": {"radius": 0.05}})
    assert LoopStructure.of(cfg, "pdg") == base  # hidden sizes and the filter order do not apply
    assert LoopStructure.of(cfg, "nn").hidden == (3, 4, 5, 6)
    assert LoopStructure.of(config_from_dict({"sensing": {"estimator": "diff-lpf", "lpf_order": 4}}),
                            "pdg").lpf_order == 4
    assert LoopStructure.of(config_from_dict({"trajectory": {"ramp_time": 0.0}}), "pdg").ramped is False
    assert LoopStructure.of(config_from_dict({"friction": {"sign_smoothing_velocity": 0.0}}), "pdg").exact_sign
    assert not LoopStructure.of(config_from_dict({"friction": {"enabled": False, "sign_smoothing_velocity": 0.0}}),
                                "pdg").exact_sign


# ----------------------------------------------------------------------------- plant apart from the model


def _payload_plant(description, payload) -> pin.Model:
    """Pinocchio's model with the payload appended to the end-effector frame's body."""
    m = pin.Model(description.pin_model)
    frame = m.frames[description.frame_id]
    ixx, ixy, ixz, iyy, iyz, izz = payload["inertia"]
    inertia = pin.Inertia(payload["mass"], np.array(payload["com"]),
                          np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
    m.appendBodyToJoint(frame.parentJoint, inertia, frame.placement)
    return m


def test_a_payload_changes_the_plant_and_not_the_inverse_dynamics_torque(setup):
    """At a fixed state: ctrl's torque is the same with and without the payload (π_model is
    unchanged), the plant's RK4 step is Pinocchio's with the payload appended to the last body."""
    model, scenario, cfg = setup
    loaded = cfg.updated(PAYLOAD)
    functions = loop_functions(model, LoopStructure.of(cfg, "id"))
    nominal, _, _ = loop_parameters(model, scenario, cfg, "id", functions)
    payload, _, _ = loop_parameters(model, scenario, loaded, "id", functions)
    rng = np.random.default_rng(3)
    q = scenario.q0 + 0.05 * rng.uniform(-1, 1, 6)
    dq, tau, t = rng.uniform(-1, 1, 6), rng.uniform(-20, 20, 6), 1.3
    ctrl = functions.ctrl.function
    a, b = (np.array(ctrl(q, dq, t, [0.0], p.ctrl)[0]).ravel() for p in (nominal, payload))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(nominal.ctrl, payload.ctrl)

    step = functions.plant_step.function
    h = 1.0 / cfg.simulation.control_rate / cfg.simulation.substeps
    for p, pm in ((nominal.plant_step, model.description.pin_model),
                  (payload.plant_step, _payload_plant(model.description, PAYLOAD["plant"]["payload"]))):
        data = pm.createData()

        def rate(x, v):
            return v, pin.aba(pm, data, x, v, tau - model.tau_f(v))

        k1 = rate(q, dq)
        k2 = rate(q + h / 2 * k1[0], dq + h / 2 * k1[1])
        k3 = rate(q + h / 2 * k2[0], dq + h / 2 * k2[1])
        k4 = rate(q + h * k3[0], dq + h * k3[1])
        want = dq + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        got = np.array(step(q, dq, tau, p)[1]).ravel()
        assert _close(got, want, 1e-10)
    accel = [np.array(step(q, dq, tau, p)[1]).ravel() for p in (nominal.plant_step, payload.plant_step)]
    assert np.max(np.abs(accel[0] - accel[1])) > 1e-6  # 2.5 kg on the wrist shows within one step


@pytest.mark.parametrize("controller", ["id", "pdg", "nn"])
@pytest.mark.parametrize("changes", [PAYLOAD, {**PAYLOAD, **MODEL_ERROR}], ids=["payload", "payload+model_error"])
def test_compiled_loop_equals_python_reference_with_payload_and_model_error(setup, controller, changes):
    model, scenario, _ = setup
    cfg = config_from_dict(changes)
    loop = build_loop(model, scenario, cfg, controller)
    a = run_loop(loop, model, cfg, scenario.q0, scenario.dq0, 0.3)
    b = reference_run(cfg, controller, 0.3)
    assert a.status == b.status == "completed"
    for name in ("q", "dq", "x", "e", "tau", "diag", "s_final"):
        assert _close(getattr(a, name), getattr(b, name), 1e-8), name
    nominal = run_loop(build_loop(model, scenario, Config(), controller), model, Config(), scenario.q0,
                       scenario.dq0, 0.3)
    assert np.max(np.abs(a.tau - nominal.tau)) > 1e-3  # the payload (and the model) made a difference


# ----------------------------------------------------------------------------- the layouts


def _structures():
    out = []
    for controller in ("id", "pdg", "nn", "zero"):
        for estimator, order in (("ideal", 0), ("diff-lpf", 3), ("kalman", 0), ("model-observer", 0)):
            for friction, exact in ((True, False), (True, True), (False, False)):
                nn = controller == "nn"
                out.append(LoopStructure(controller, estimator, order, (3, 2, 4, 5) if nn else (),
                                         "velocity" if nn and exact else "position-velocity" if nn else "",
                                         friction, exact, ramped=friction))
    return out


def test_layouts_cover_their_vectors_once_and_size_the_functions(setup):
    model, scenario, _ = setup
    for structure in _structures()[::5] + [_structures()[-1]]:
        functions = loop_functions(model, structure)
        layouts = functions.layouts()
        assert layouts["ctrl"] == controller_layout(model, structure)
        assert layouts["plant_step"] == plant_layout(model, structure)
        assert layouts["observe"] == observe_layout(structure)
        assert layouts["est"] == estimator_layout(model, structure.estimator, structure.lpf_order)
        for name, f in zip(("est", "ctrl", "plant_step", "observe"), functions.all()):
            layout = f.layout
            covered = np.zeros(layout.size, dtype=int)
            for s in layout.slices().values():
                covered[s] += 1
            assert np.all(covered == 1), (structure, name)
            assert f.function.name() == name and f.function.name_in(f.function.n_in() - 1) == "p"
            assert f.function.numel_in(f.function.n_in() - 1) == layout.size
        assert ("traj.ramp_time" in layouts["observe"].names) == structure.ramped
        assert ("friction.viscous" in layouts["plant_step"].names) == structure.friction
        assert ("friction.sign_smoothing_velocity" in layouts["plant_step"].names) == (
            structure.friction and not structure.exact_sign)


def test_filled_vectors_unpack_to_the_configuration(setup):
    model, scenario, _ = setup
    cfg = load_config("realtime")
    params, s0, se0 = loop_parameters(model, scenario, cfg, "nn")
    functions = loop_functions(model, LoopStructure.of(cfg, "nn"))
    ctrl = functions.ctrl.layout.unpack(params.ctrl)
    np.testing.assert_array_equal(ctrl["kv"].ravel(), cfg.controllers.nn.kv)
    assert ctrl["kappa"][0, 0] == cfg.controllers.nn.kappa and ctrl["dt"][0, 0] == 1e-3
    np.testing.assert_array_equal(ctrl["traj.R_des"], scenario.circle.R_des)
    assert ctrl["traj.radius"][0, 0] == cfg.trajectory.radius
    est = functions.est.layout.unpack(params.est)
    assert est["A"].shape == (cfg.sensing.lpf_order, cfg.sensing.lpf_order)
    plant = functions.plant_step.layout.unpack(params.plant_step)
    assert plant["h"][0, 0] == 1e-3 / cfg.simulation.substeps
    np.testing.assert_array_equal(plant["friction.viscous"].ravel(), model.description.friction.viscous)
    assert se0.size == functions.est.function.numel_in(3) and s0.size == functions.ctrl.function.numel_in(3)


def test_pack_refuses_missing_unknown_misshapen_and_non_finite_values():
    layout = ParameterLayout("ctrl", (Entry("kp", (6, 1)), Entry("R", (3, 3)), Entry("k", (1, 1))))
    good = {"kp": np.arange(6.0), "R": np.arange(9.0).reshape(3, 3), "k": 2.0}
    p = layout.pack(good)
    assert p.size == 16 and p[6:15].tolist() == np.arange(9.0).reshape(3, 3).ravel(order="F").tolist()
    np.testing.assert_array_equal(layout.unpack(p)["R"], good["R"])
    with pytest.raises(ValueError, match=r"missing \['k'\], unknown \['kv'\]"):
        layout.pack({"kp": good["kp"], "R": good["R"], "kv": 1.0})
    with pytest.raises(ValueError, match=r"'kp' needs shape \(6, 1\), got \(5,\)"):
        layout.pack({**good, "kp": np.zeros(5)})
    with pytest.raises(ValueError, match=r"'R' needs shape \(3, 3\), got \(1, 9\)"):
        layout.pack({**good, "R": np.zeros((1, 9))})
    with pytest.raises(ValueError, match=r"'k' is not finite"):
        layout.pack({**good, "k": np.nan})
    with pytest.raises(ValueError, match="repeats a name"):
        ParameterLayout("ctrl", (Entry("kp", (6, 1)), Entry("kp", (1, 1))))
