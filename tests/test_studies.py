"""The studies and the claims: every shipped study runs end to end at a tiny size; the pieces the
studies rest on behave as they claim (a payload changes only the plant, frozen layers keep their
weights, the friction network's input sizes the network, the model observer predicts with
π_model, PID + gravity integrates); every claim's verdict follows from its figures alone."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ospnn.analysis.claims import CLAIMS, TUNED_CASES, claim_figures, evaluate_claims, format_claims
from ospnn.cli import main
from ospnn.codegen.controllers import controller_function, controller_initial_state, controller_values
from ospnn.codegen.estimators import estimator_function
from ospnn.codegen.layout import LoopStructure
from ospnn.core.config import Config, ConfigError, config_from_dict
from ospnn.sim.compiled import dynamic_parameters, simulate
from ospnn.sim.scenario import make_scenario
from ospnn.sim.comparison import STUDIES, StudyError, run_studies, study_spec
from ospnn.sim.sweep import SPECS_DIR, SweepSpecError, dask_client, plan_sweep, spec_from_dict
from ospnn.symbolic import load_model
from ospnn.symbolic.problem import diag_index, nn_initial_state, nn_layout

TINY = {"trajectory": {"duration": 1.0, "nn_duration": 1.0}}  # s: short runs, every study's structure


@pytest.fixture(scope="module")
def setup():
    cfg = Config()
    model = load_model(config=cfg)
    return model, make_scenario(model, cfg), cfg


class NoCluster:
    """A Dask client that fails the test when anything is run on it."""

    def __getattr__(self, name):
        raise AssertionError(f"the rerun used the cluster ({name}): it simulated again")


@pytest.fixture(scope="module")
def tiny_studies(tmp_path_factory):
    out = tmp_path_factory.mktemp("studies")
    with dask_client(2) as client:
        results = run_studies(Config().updated(TINY), out, STUDIES, size=2, client=client, show_progress=False)
    again = run_studies(Config().updated(TINY), out, STUDIES, size=2, client=NoCluster(), show_progress=False)
    return out, results, again


TINY_STOPS = {("observer", "payload-2kg", "nn")}
"""The (study, variant, controller) runs that stop early at the tiny size: the observer's NN with the
unknown 2 kg payload diverges at 0.37 s (as at the full size). Every other run completes."""


# ----------------------------------------------------------------------------- the studies, end to end


def test_every_study_runs_end_to_end(tiny_studies):
    out, results, _ = tiny_studies
    assert list(results) == list(STUDIES)
    for name, result in results.items():
        plan = plan_sweep(study_spec(name, Config().updated(TINY), 2 if study_spec(name).size else None))
        assert result.runs == len(plan.runs) == len(result.frame), name
        assert set(result.frame["run_key"]) == {r.run_key for r in plan.runs}, name
        assert result.db == out / f"{name}.sqlite" and result.db.is_file()
        assert list(result.axes) == list(plan.spec.axis_order)
        json.dumps(result.to_dict())  # JSON-ready, summary included
    # the shapes the claims rely on
    payload = results["payload"].frame
    assert sorted(set(payload["plant.payload.mass"])) == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    assert results["model-error"].runs == 4 * 2 * 2  # levels x draws (resized to 2) x (id, pdg)
    assert set(results["matched-gains"].frame["variant"]) == {"shipped", "matched", "matched-pid"}
    assert set(results["realtime"].frame["sensing.estimator"]) == {"diff-lpf", "kalman", "model-observer"}
    assert set(results["friction-input"].frame["controllers.nn.friction_input"]) == {"position-velocity", "velocity"}
    # the outcomes, not only the counts: every run completed but the known divergences
    for name, result in results.items():
        frame = result.frame
        for _, row in frame.iterrows():
            key = (name, row.get("variant"), row["controller"])
            expected = "torque blow-up" if key in TINY_STOPS else "completed"
            assert row["status"] == expected, (key, row["status"], row["detail"])
        assert result.completed == int((frame["status"] == "completed").sum())


def test_a_rerun_simulates_nothing_and_keeps_every_row(tiny_studies):
    """The second call ran on a client that fails on any use (the fixture): nothing was simulated,
    and every row it read back is the first call's."""
    _, first, again = tiny_studies
    for name in STUDIES:
        a, b = first[name].frame, again[name].frame
        assert sorted(a["run_key"]) == sorted(b["run_key"]), name
        cols = ["run_key", "status", "steady_max_abs_error_mm_x"]
        pd_a = a[cols].sort_values("run_key").reset_index(drop=True)
        pd_b = b[cols].sort_values("run_key").reset_index(drop=True)
        assert pd_a.equals(pd_b), name


def test_named_axes_get_bar_figures(tiny_studies, tmp_path):
    from ospnn.sim.figures import sweep_figures

    _, results, _ = tiny_studies
    names = {p.name for p in sweep_figures(results["realtime"].frame, tmp_path)}
    assert {f"{k}-{c}.png" for k in ("variant", "sensing.estimator") for c in ("id", "pdg", "nn")} <= names
    assert all((tmp_path / n).stat().st_size > 1000 for n in names)


def test_study_cli(tmp_path, capsys):
    assert main(["study", "list"]) == 0
    listed = capsys.readouterr().out
    assert all(name in listed for name in (*STUDIES, "claims"))
    assert main(["study", "nope"]) == 2
    assert "unknown study 'nope'" in capsys.readouterr().err
    assert main(["study", "payload", "--size", "3", "--out", str(tmp_path)]) == 2
    assert "study payload has no size" in capsys.readouterr().err
    assert main(["study", "seeds", "--size", "0", "--out", str(tmp_path)]) == 2
    assert "--size 0" in capsys.readouterr().err
    assert main(["report", "--study-size", "0", "--out", str(tmp_path / "r.pdf")]) == 2
    assert "--study-size 0: must be at least 1" in capsys.readouterr().err
    config = tmp_path / "tiny.toml"
    config.write_text("[trajectory]\nduration = 1.0\nnn_duration = 1.0\n")
    assert main(["study", "seeds", "--size", "2", "--workers", "1", "--config", str(config),
                 "--out", str(tmp_path / "o")]) == 0
    summary = json.loads((tmp_path / "o" / "seeds.json").read_text())
    assert summary["runs"] == 2 and summary["size"] == 2 and (tmp_path / "o" / "seeds.sqlite").is_file()


def test_study_errors_name_the_value():
    with pytest.raises(StudyError, match="unknown study 'x'"):
        study_spec("x")
    with pytest.raises(StudyError, match="payload has no size"):
        study_spec("payload", size=3)


# ----------------------------------------------------------------------------- spec features the studies use


def test_variants_and_count_axes():
    spec = spec_from_dict({
        "controllers": ["pdg", "nn"],
        "variants": {"a": {}, "b": {"only": ["pdg"], "controllers": {"pdg": {"ki": [1.0] * 6}}}},
        "axis": [{"key": "controllers.nn.seed", "count": 3, "start": 5}],
    }, "t")
    assert spec.axis_order == ("variant", "controllers.nn.seed") and spec.size == 3
    plan = plan_sweep(spec)
    assert [r.values for r in plan.runs if r.controller == "nn"] == [
        {"variant": "a", "controllers.nn.seed": s} for s in (5, 6, 7)]
    assert len(plan.runs) == 3 * 2 + 3  # variant a: both controllers; b: PD + gravity only
    assert all(r.config.controllers.pdg.ki == (1.0,) * 6 for r in plan.runs if r.values["variant"] == "b")
    assert len(plan_sweep(spec.resized(5)).runs) == 5 * 3


@pytest.mark.parametrize("data, message", [
    ({"variants": {"v": {"only": ["id"]}}}, r"only = \['id'\] must name some of the spec's controllers"),
    ({"variants": {"v": {"controllers": {"pdg": {"ki": [-1.0] * 6}}}}}, r"'controllers.pdg.ki' must be non-negative"),
    ({"axis": [{"key": "controllers.nn.kappa", "count": 3}]}, r"count = N needs an integer key"),
    ({"axis": [{"key": "controllers.nn.seed", "count": 0}]}, r"'count' must be at least 1"),
    ({"axis": [{"key": "controllers.nn.seed", "count": 2, "values": [1, 2]}]}, r"only one"),
])
def test_bad_spec_features_are_refused(data, message):
    with pytest.raises(SweepSpecError, match=message):
        spec_from_dict({"controllers": ["pdg", "nn"], **data}, "t")


def test_matched_gains_are_the_nn_feedback():
    """The matched-gains study's numbers are Kp = Kv Λ, Kd = Kv, Ki = Kv Λi of the default NN."""
    nn = Config().controllers.nn
    spec = tomllib.loads((SPECS_DIR / "matched-gains.toml").read_text())["variants"]
    kv, lam, lam_i = (np.array(v) for v in (nn.kv, nn.lam, nn.lam_i))
    for name in ("matched", "matched-pid"):
        pdg = spec[name]["controllers"]["pdg"]
        np.testing.assert_allclose(pdg["kp"], kv * lam)
        np.testing.assert_allclose(pdg["kv"], kv)
    np.testing.assert_allclose(spec["matched-pid"]["controllers"]["pdg"]["ki"], kv * lam_i)


# ----------------------------------------------------------------------------- what the studies rest on


def _ctrl(model, config, controller):
    structure = LoopStructure.of(config, controller)
    f = controller_function(model, structure)
    scenario = make_scenario(model, config)
    _, pi_model = dynamic_parameters(model, config)
    return f.bind(f.layout.pack(controller_values(controller, config, scenario.circle, pi_model))), scenario


def _circle_at(scenario, t: float):
    """The desired position and orientation at t (s): what the pose error is measured from."""
    from ospnn.symbolic.trajectory import circle

    return circle(t, scenario.circle)[0], scenario.circle.R_des


def test_payload_changes_only_the_plant(setup):
    model, scenario, cfg = setup
    loaded = cfg.updated({"plant": {"payload": {"mass": 3.0, "com": [0.0, 0.0, 0.05]}}})
    pi_plant0, pi_model0 = dynamic_parameters(model, cfg)
    pi_plant, pi_model = dynamic_parameters(model, loaded)
    np.testing.assert_array_equal(pi_model, pi_model0)
    q, dq = np.asarray(scenario.q0), np.full(model.nv, 0.2)
    tau = {c: [np.asarray(_ctrl(model, k, c)[0](q, dq, 0.5, controller_initial_state(c, model.nv, k))[0]).ravel()
               for k in (cfg, loaded)] for c in ("id", "pdg")}
    for c in ("id", "pdg"):  # the controllers' torque at a fixed state does not see the payload
        np.testing.assert_array_equal(tau[c][0], tau[c][1])
    aba = model.functions["aba_p"]
    acc0, acc = (np.asarray(aba(q, dq, tau["id"][0], p)).ravel() for p in (pi_plant0, pi_plant))
    assert np.max(np.abs(acc - acc0)) > 1e-3 * np.max(np.abs(acc0))  # the plant's acceleration does


@pytest.mark.parametrize("F, G", [((0.0,) * 4, (0.0,) * 4), ((100.0, 100.0, 2000.0, 1000.0), (0.0,) * 4)])
def test_zero_adaptation_gains_freeze_the_weights(setup, F, G):
    model, scenario, cfg = setup
    config = cfg.updated({"controllers": {"nn": {"F": list(F), "G": list(G)}}})
    run = simulate(model, scenario, config, "nn", duration=0.5)
    layout = nn_layout(model.nv, config.controllers.nn)
    s0 = nn_initial_state(model.nv, config.controllers.nn)
    sl = layout.slices()
    for net in ("M", "B", "g", "f"):
        np.testing.assert_array_equal(run.s_final[sl[f"V_{net}"]], s0[sl[f"V_{net}"]])  # G = 0
        if not any(F):
            np.testing.assert_array_equal(run.s_final[sl[f"W_{net}"]], 0.0)
            assert np.all(run.diag[:, diag_index(f"W_{net}")] == 0.0)
    if any(F):  # the second layers do learn: ĝx carries the arm's weight within 0.5 s (tens of N)
        assert np.linalg.norm(run.s_final[sl["W_g"]]) > 1.0


def test_negative_adaptation_gains_are_refused():
    with pytest.raises(ConfigError, match=r"'controllers.nn.G' must be non-negative, got -1.0 at 'controllers.nn.G\[2\]'"):
        config_from_dict({"controllers": {"nn": {"G": [1.0, 1.0, -1.0, 1.0]}}})


@pytest.mark.parametrize("friction_input, extra", [("position-velocity", 6), ("velocity", 0)])
def test_friction_input_sizes_the_network(setup, friction_input, extra):
    model, scenario, cfg = setup
    config = cfg.updated({"controllers": {"nn": {"friction_input": friction_input}}})
    layout = nn_layout(model.nv, config.controllers.nn)
    assert layout.inputs == (7, 13, 7, 7 + extra)
    k = config.controllers.nn.hidden[3]
    assert layout.slices()["V_f"].stop - layout.slices()["V_f"].start == (7 + extra) * k
    f = controller_function(model, LoopStructure.of(config, "nn")).function
    assert f.numel_in(3) == layout.slices()["size"] == nn_initial_state(model.nv, config.controllers.nn).size
    # the friction network's output depends on q only when it sees q: with W_f = 1, V_f from s0
    ctrl, _ = _ctrl(model, config, "nn")
    s = nn_initial_state(model.nv, config.controllers.nn)
    s[layout.slices()["W_f"]] = 1.0
    q, dq = np.asarray(scenario.q0), np.full(model.nv, 0.3)
    s_only_f = s.copy()
    for net in ("M", "B", "g"):
        s_only_f[layout.slices()[f"W_{net}"]] = 0.0
    # Jᵀ (Kv r + f̂x): change q slightly, subtract the same with W_f = 0
    def f_hat(qq):
        with_f = np.asarray(ctrl(qq, dq, 0.0, s_only_f)[0]).ravel()
        base = s_only_f.copy()
        base[layout.slices()["W_f"]] = 0.0
        return with_f - np.asarray(ctrl(qq, dq, 0.0, base)[0]).ravel()

    J = model.J(q)
    J2 = model.J(q + 1e-3)
    fx1 = np.linalg.solve(J.T, f_hat(q))
    fx2 = np.linalg.solve(J2.T, f_hat(q + 1e-3))
    moved = np.max(np.abs(fx2 - fx1))
    assert (moved > 1e-6) == (friction_input == "position-velocity")


def test_model_observer_predicts_with_the_model_parameters(setup):
    model, scenario, cfg = setup
    config = cfg.updated({"sensing": {"estimator": "model-observer"},
                          "model_error": {"relative_std": 0.2, "seed": 3}})
    pi_plant, pi_model = dynamic_parameters(model, config)
    moved = np.abs(pi_model - pi_plant) / np.maximum(np.abs(pi_plant), 1e-300)
    assert np.median(moved[pi_plant != 0]) > 0.05  # a 20 % perturbation moves the typical entry by ~13 %
    period = 1.0 / config.simulation.control_rate
    est = {name: estimator_function(model, config.sensing, period, scenario.q0, pi) for name, pi in
           (("model", pi_model), ("plant", pi_plant))}
    q = np.asarray(scenario.q0) + 1e-3
    tau = np.full(model.nv, 5.0)
    out = {k: e.function(q, np.zeros(model.nv), tau, e.s0) for k, e in est.items()}
    diff = max(np.max(np.abs(np.asarray(a) - np.asarray(b))) for a, b in zip(out["model"], out["plant"]))
    assert diff > 1e-9
    # and the loop's estimator parameters are π_model, not π_plant
    from ospnn.sim.compiled import loop_functions, loop_parameters

    functions = loop_functions(model, LoopStructure.of(config, "nn"))
    params, _, _ = loop_parameters(model, scenario, config, "nn", functions)
    packed = functions.est.layout.unpack(params.est)["pi_model"].ravel()
    np.testing.assert_array_equal(packed, pi_model)


def test_pid_gravity_integrates_the_error(setup):
    model, scenario, cfg = setup
    ki = np.array([100.0, 200.0, 300.0, 1.0, 2.0, 3.0])
    config = cfg.updated({"controllers": {"pdg": {"ki": list(ki)}}})
    ctrl, sc = _ctrl(model, config, "pdg")
    q, dq = np.asarray(sc.q0) + 0.01, np.full(model.nv, 0.1)
    s = np.array([0.001, -0.002, 0.003, 0.01, -0.01, 0.02])
    tau0, s0_next, _ = (np.asarray(v).ravel() for v in ctrl(q, dq, 0.3, np.zeros(6)))
    tau, s_next, _ = (np.asarray(v).ravel() for v in ctrl(q, dq, 0.3, s))
    np.testing.assert_allclose(tau - tau0, model.J(q).T @ (ki * s), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(s_next - s, s0_next, rtol=1e-12, atol=1e-15)  # ∫e += T e
    e = model.pose_error(q, *_circle_at(sc, 0.3))
    np.testing.assert_allclose(s0_next, e / config.simulation.control_rate, rtol=1e-9, atol=1e-15)


# ----------------------------------------------------------------------------- claims


def _figures(tiny_studies):
    return claim_figures(None, tiny_studies[1], None)


def test_claims_cover_every_input_and_serialise(tiny_studies):
    claims = evaluate_claims(_figures(tiny_studies))
    assert len(claims) == len(CLAIMS) + 2 * len(TUNED_CASES) and len({c.id for c in claims}) == len(claims)
    for c in claims:
        d = c.to_dict()
        assert set(d) == {"id", "claim", "source", "criterion", "value", "holds", "figures"}
        json.dumps(d)
    by_id = {c.id: c for c in claims}
    assert by_id["lyapunov-bounds"].holds is None and "not available" in by_id["lyapunov-bounds"].value
    assert "nn-near-id" in format_claims(claims)


def test_each_verdict_is_computed_from_its_figures(tiny_studies):
    """A claim's recorded figures alone (what .data.json holds beside it) give its verdict again."""
    figures = _figures(tiny_studies)
    for claim in evaluate_claims(figures):
        again = {c.id: c for c in evaluate_claims(claim.figures)}[claim.id]
        assert again.holds == claim.holds and again.value == claim.value, claim.id


def _base_figures():
    fig = {}
    for prefix, values in {"sim.id": (1.0, 1.0, 1.0), "sim.nn": (1.2, 1.5, 0.9), "sim.pdg": (4.0, 12.0, 4.0),
                           "me10.id": (1.1, 1.0, 1.2), "payload2.id": (2.0, 2.0, 2.0), "payload2.nn": (1.0, 1.0, 1.0),
                           "matched.pdg": (4.0, 6.0, 4.0), "matched-pid.pdg": (6.0, 4.0, 4.0),
                           "ablation.learning.nn": (1.2, 1.5, 0.9), "ablation.fixed-feedback.nn": (20.0, 5.0, 5.0),
                           "ablation.pdg": (10.0, 12.0, 5.0), "rt.diff-lpf.nn": (2.0, 9.0, 2.0),
                           "obs_me10.nn": (2.0, 2.5, 1.0), "obs_payload2.nn": (1.0, 1.0, 1.0)}.items():
        fig[f"{prefix}.completed"] = 1.0
        fig.update({f"{prefix}.{a}": v for a, v in zip("xyz", values)})
    fig.update({"lyapunov.br": 0.5, "lyapunov.max_r_norm_post_transient": 0.1, "lyapunov.bZ": 50.0,
                "lyapunov.max_Z_tilde_norm": 20.0, "lyapunov.constructed_states": 100.0,
                "lyapunov.constructed_fraction_Vdot_negative": 1.0, "lyapunov.constructed_worst_Vdot": -0.1})
    fig.update({"theorem.wM_run": 100.0, "theorem.wM_region": 100.0, "theorem.region_starts": 12.0,
                "theorem.br_region": 0.5, "theorem.bZ_region": 50.0, "theorem.search_starts": 100.0,
                "theorem.search_feasible": 80.0, "theorem.counterexamples": 0.0, "theorem.largest_Vdot": -1.0,
                "theorem.largest_Vdot_without_orientation": -1.0, "theorem.wM_over_largest_w": 1.0,
                "theorem.br_over_largest_r": 5.0, "theorem.bZ_over_largest_Z_tilde": 2.5,
                "learning.max_weight_norm": 30.0, "learning.weight_growth_last_tenth": 0.0, "lyapunov.ZM": 25.0})
    for robot, setting in TUNED_CASES:  # each controller's best of 24 trials (mm)
        prefix = f"tuned.{robot}.{setting}"
        fig[f"{prefix}.budget"] = 24.0
        for c, worst in (("id", 1.0), ("pdg", 6.0), ("nn", 1.5)):
            fig.update({f"{prefix}.{c}.worst": worst, f"{prefix}.{c}.completed": 1.0})
    return fig


FLIPS = {  # claim id: (figure, a value that flips its verdict)
    "nn-near-id": ("sim.id.y", 0.5),
    "nn-near-id-model-error": ("me10.id.x", 0.5),
    "nn-near-id-payload": ("payload2.nn.z", 4.5),
    "pdg-worse-shipped": ("sim.pdg.y", 4.0),
    "pdg-worse-matched": ("matched.pdg.y", 4.0),
    "pid-worse-matched": ("matched-pid.pdg.x", 4.0),
    "learning-not-feedback": ("ablation.fixed-feedback.nn.x", 1.0),
    "nn-degrades-realtime": ("rt.diff-lpf.nn.y", 2.0),
    "observer-restores-nn": ("obs_me10.nn.y", 3.5),
    "lyapunov-bounds": ("lyapunov.max_Z_tilde_norm", 60.0),
    "observer-restores-nn-payload": ("obs_payload2.nn.completed", 0.0),
    "lyapunov-vdot-outside": ("lyapunov.constructed_fraction_Vdot_negative", 0.99),
    "lyapunov-w-bounded-region": ("theorem.wM_region", 150.0),
    "lyapunov-vdot-assumptions": ("theorem.counterexamples", 3.0),
    "lyapunov-tightness": ("theorem.br_over_largest_r", 0.5),
    "weights-bounded": ("learning.weight_growth_last_tenth", 0.2),
    **{f"nn-near-id-tuned-{r}-{s}": (f"tuned.{r}.{s}.id.worst", 0.5) for r, s in TUNED_CASES},
    **{f"pdg-worse-tuned-{r}-{s}": (f"tuned.{r}.{s}.pdg.worst", 3.0) for r, s in TUNED_CASES},
}


def test_flipping_an_input_flips_the_verdict():
    assert set(FLIPS) == {c.id for c in evaluate_claims(_base_figures())}
    base = {c.id: c.holds for c in evaluate_claims(_base_figures())}
    assert all(base.values())
    for claim_id, (key, value) in FLIPS.items():
        flipped = {c.id: c.holds for c in evaluate_claims({**_base_figures(), key: value})}
        assert flipped[claim_id] is (not base[claim_id]), claim_id
        # nothing else changes
        assert {k: v for k, v in flipped.items() if k != claim_id} == {k: v for k, v in base.items() if k != claim_id}


@settings(max_examples=40, deadline=None)
@given(nn=st.floats(0.1, 10.0), ident=st.floats(0.1, 10.0))
def test_within_two_times_is_the_ratio(nn, ident):
    fig = {**_base_figures(), "sim.nn.x": nn, "sim.id.x": ident, "sim.nn.y": 0.01, "sim.nn.z": 0.01}
    claim = {c.id: c for c in evaluate_claims(fig)}["nn-near-id"]
    assert claim.holds is (nn / ident <= 2.0)
    assert math.isclose(float(claim.value.split("x")[0]), nn / ident, rel_tol=5e-3)


def test_a_divergence_counts_as_worse_and_as_not_near():
    fig = {**_base_figures(), "matched-pid.pdg.completed": 0.0, "matched-pid.pdg.x": None}
    pid = {c.id: c for c in evaluate_claims(fig)}["pid-worse-matched"]
    assert pid.holds is True and "diverged" in pid.value
    fig = {**_base_figures(), "payload2.nn.completed": 0.0, "payload2.nn.x": None}
    near = {c.id: c for c in evaluate_claims(fig)}["nn-near-id-payload"]
    assert near.holds is False and "diverged" in near.value


def test_missing_inputs_give_no_verdict():
    claims = evaluate_claims({})
    assert all(c.holds is None and c.value.startswith("not available") for c in claims)


def test_dataclass_is_frozen():
    claim = evaluate_claims({})[0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        claim.holds = True  # type: ignore[misc]


# ----------------------------------------------------------------------------- claims, end to end


def test_every_claim_is_decided_from_real_rows(tiny_studies, default_verification):
    """The shipped studies' real rows (tiny size) and the default verification feed the claims: every
    claim is decided, and each figure it uses came from completed rows, or the claim says what diverged."""
    figures = claim_figures(None, tiny_studies[1], default_verification.lyapunov, default_verification.theorem)
    for claim in evaluate_claims(figures)[:len(CLAIMS)]:  # the equal-budget ones: tests/test_tune.py
        assert isinstance(claim.holds, bool), (claim.id, claim.value)
        for key, value in claim.figures.items():
            if key.endswith(".completed") and value != 1.0:
                assert "diverged" in claim.value and key.removesuffix(".completed") in claim.value, (claim.id, key)
        axes = [v for k, v in claim.figures.items() if k[-2:] in (".x", ".y", ".z")]
        assert all(v is None or math.isfinite(v) and v > 0 for v in axes), claim.id


def test_study_claims_through_the_command_line(tiny_studies, default_verification, tmp_path, capsys, monkeypatch):
    """``ospnn study claims`` resumes the studies (nothing simulated: the fixture recorded them), writes
    claims.json whose verdicts its figures give again, and exits 1 when a claim fails (forced by a
    criterion that no NN meets: within 1e-6 x of inverse dynamics)."""
    import ospnn.analysis.claims as claims_module
    import ospnn.analysis.verify

    out, _, _ = tiny_studies
    config = tmp_path / "tiny.toml"
    config.write_text("[trajectory]\nduration = 1.0\nnn_duration = 1.0\n")
    monkeypatch.setattr(ospnn.analysis.verify, "run_verify", lambda *a, **k: default_verification)
    monkeypatch.setattr(claims_module, "NEAR", 1e-6)
    monkeypatch.delenv("OSPNN_QUIET", raising=False)  # the progress lines say what was resumed
    assert main(["study", "claims", "--size", "2", "--config", str(config), "--out", str(out), "--workers", "1"]) == 1
    captured = capsys.readouterr()
    printed = captured.out
    assert "[FAILS] nn-near-id" in printed and "claims in" in printed
    resumed = re.findall(r"study ([\w-]+): \d+ of (\d+) runs completed \((\d+) already recorded\)", captured.err)
    assert [n for n, _, _ in resumed] == list(STUDIES) and all(a == b for _, a, b in resumed)  # nothing simulated
    data = json.loads((out / "claims.json").read_text())
    again = {c.id: c for c in evaluate_claims(data["figures"])}
    assert [c["id"] for c in data["claims"]] == [c.id for c in evaluate_claims(data["figures"])]
    for c in data["claims"]:
        assert c["holds"] == again[c["id"]].holds and c["value"] == again[c["id"]].value
    assert {c["id"]: c["holds"] for c in data["claims"]}["nn-near-id"] is False


def test_a_claim_whose_reference_diverged():
    """NN against inverse dynamics when inverse dynamics diverged: the NN is the better, said so."""
    fig = {**_base_figures(), "sim.id.completed": 0.0, "sim.id.x": None, "sim.id.y": None, "sim.id.z": None}
    near = {c.id: c for c in evaluate_claims(fig)}["nn-near-id"]
    assert near.holds is True and near.value == "sim.id diverged"
    fig = {**_base_figures(), "sim.nn.completed": 0.0, "sim.nn.x": None}
    worse = {c.id: c for c in evaluate_claims(fig)}["pdg-worse-shipped"]
    assert worse.holds is None and "not available" in worse.value  # no NN figure to compare with


THRESHOLDS = {  # claim id: (figure scaled, the ratio at which the verdict is decided, True at it)
    "nn-near-id": ("sim.nn", 2.0),                  # "within 2x" of inverse dynamics
    "pdg-worse-shipped": ("sim.pdg", 3.0),          # "several times worse": 3x
    "nn-degrades-realtime": ("rt.diff-lpf.nn", 2.0),  # "degrades": at least 2x
    "observer-restores-nn": ("obs_me10.nn", 2.0),    # "back within 2x"
}


@pytest.mark.parametrize("claim_id", list(THRESHOLDS))
def test_the_thresholds_are_the_papers_words(claim_id):
    """Each criterion's threshold, at the edge: exactly at it the claim holds, just beyond it it does not."""
    prefix, ratio = THRESHOLDS[claim_id]
    reference = {"nn-near-id": "sim.id", "pdg-worse-shipped": "sim.nn", "nn-degrades-realtime": "sim.nn",
                 "observer-restores-nn": "sim.nn"}[claim_id]
    base = {**_base_figures(), **{f"{p}.{a}": 1.0 for p in ("sim.id", "sim.nn") for a in "xyz"}}
    beyond = {"nn-near-id": 1 + 1e-9, "pdg-worse-shipped": 1 - 1e-9, "nn-degrades-realtime": 1 - 1e-9,
              "observer-restores-nn": 1 + 1e-9}[claim_id]
    for factor, expected in ((1.0, True), (beyond, False)):
        fig = {**base, **{f"{prefix}.{a}": ratio * factor * base[f"{reference}.{a}"] for a in "xyz"}}
        assert {c.id: c.holds for c in evaluate_claims(fig)}[claim_id] is expected, (claim_id, factor)
