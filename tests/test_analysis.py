"""analysis/: properties that must fail do fail, the weight fit, python-control vs hand results."""

from __future__ import annotations

import json
import math

import casadi as ca
import numpy as np
import pytest

from ospnn.analysis import linear, lyapunov, properties
from ospnn.analysis.region import box_region, make_region
from ospnn.analysis.figures import verify_figures
from ospnn.analysis.verify import format_verify, run_verify, to_json, verdict
from ospnn.symbolic import problem
from ospnn.core.config import Config
from result_keys import VERIFY_JSON, key_paths


@pytest.fixture(scope="module")
def setup(puma):
    from ospnn.sim.scenario import make_scenario

    config = Config()
    return config, puma, make_scenario(puma, config)


def test_p2_holds_for_the_model_and_fails_for_a_wrong_b(setup):
    config, model, scenario = setup
    region = make_region("default", model, scenario, config)
    q, dq, idx = region.sample(60, seed=3)
    good = properties.check_p2(model, region, q, dq, idx, starts=1)
    assert good.holds and good.max_skew_residual < 1e-10
    qs, dqs = ca.SX.sym("q", 6), ca.SX.sym("dq", 6)
    dropped = ca.Function("B", [qs, dqs], [ca.SX.zeros(6, 6)])      # Christoffel term dropped
    half = ca.Function("B", [qs, dqs], [0.5 * model.functions["C"](qs, dqs)])
    for B in (dropped, half):
        bad = properties.check_p2(model, region, q, dq, idx, starts=0, Bx=properties.operational_coriolis(model, B))
        assert not bad.holds and bad.max_skew_residual > 1e-2
    # eq. (3) rebuilt from the model's own C agrees with the model's Bx
    rebuilt = properties.check_p2(model, region, q, dq, idx, starts=0, Bx=properties.operational_coriolis(model))
    assert rebuilt.holds


def test_p1_p3_p4_hold_on_the_tube_and_the_optimiser_only_improves(setup):
    config, model, scenario = setup
    region = make_region("default", model, scenario, config)
    q, dq, idx = region.sample(80, seed=1)
    p1 = properties.check_p1(model, region, q, idx, starts=1)
    assert p1.holds and 0 < p1.Mm <= p1.evidence.Mm_sampled and p1.MM >= p1.evidence.MM_sampled
    assert region.contains(np.array([p1.Mm_at.q, p1.evidence.MM_at.q])).all()
    eig = np.linalg.eigvalsh(model.Mx(p1.Mm_at.q))
    assert eig[0] == pytest.approx(p1.Mm, rel=1e-6)
    p3 = properties.check_p3(model, region, dq)
    assert p3.holds and p3.evidence.max_model_mismatch < 1e-9
    fr = model.description.friction
    assert p3.bounds.tau_vis_M == pytest.approx(fr.viscous.max())
    assert p3.bounds.tau_cou_M == pytest.approx(np.linalg.norm(np.maximum(fr.coulomb_pos, fr.coulomb_neg)))
    assert p3.max_ratio_coulomb > 0.99  # the Coulomb bound is attained (|sgn| -> 1)
    p4 = properties.check_p4(model, region, q, idx, starts=1, growth_pose=scenario.q0)
    assert p4.holds and p4.gM == pytest.approx(np.linalg.norm(model.gx(p4.gM_at.q)), rel=1e-9)
    assert p4.gM >= np.linalg.norm(model.gx(q[0]))


def test_region_touching_q5_zero_fails_p4_and_is_reported(setup):
    config, model, scenario = setup
    qn = np.asarray(config.trajectory.centre_configuration)
    lo, hi = qn - 0.2, qn + 0.2
    lo[4], hi[4] = -0.05, 0.05
    region = box_region(model, lo, hi, 1.0, name="wrist")
    q, _, idx = region.sample(200, seed=0)
    q[0, 4] = 0.0  # the region touches q5 = 0: include the singular face
    p4 = properties.check_p4(model, region, q, idx, starts=1, growth_pose=scenario.q0)
    assert not p4.holds
    assert "cond(J)" in p4.failure and p4.max_condition_J > model.max_jacobian_condition
    assert region.describe(model, 100).min_abs_q5 == 0.0
    # the check states the failure where it found it
    holds, failures = verdict({"P4": p4})
    assert not holds and failures == (f"P4: {p4.failure}",) and "cond(J) = " in failures[0]
    # approaching q5 = 0, Mx blows up (MM ~ 1/q5^2); for this PUMA model ||gx|| stays bounded
    # because g has no component along J's null direction at the wrist singularity ...
    growth = p4.singularity_growth
    wrist = growth["wrist_q5_to_0"]
    assert wrist.MM_grows and wrist.sweep[-1].condition_J > 1e4
    # ... while approaching the elbow singularity ||gx|| grows without bound (~ 1/distance)
    elbow = growth["elbow_q3_to_singular"]
    assert elbow.gx_grows
    s = elbow.sweep
    assert s[-1].gx_norm / s[-2].gx_norm == pytest.approx(s[-2].distance / s[-1].distance, rel=0.1)


def test_fit_recovers_a_networks_own_weights(setup):
    config, model, scenario = setup
    region = make_region("box", model, scenario, config)
    q, dq, _ = region.sample(400, seed=5)
    V0 = lyapunov.initial_first_layers(config)
    rng = np.random.default_rng(7)
    W_true = {n: rng.normal(size=(config.controllers.nn.hidden[i], m))
              for i, (n, m) in enumerate(zip(problem.NETWORKS, (36, 36, 6, 6)))}
    targets = {n: lyapunov.sigmoid(lyapunov.network_input(n, q, dq) @ V0[n]) @ W_true[n] for n in problem.NETWORKS}
    ideal = lyapunov.fit_ideal_weights(model, config, q, dq, V=V0, targets=targets)
    for n in problem.NETWORKS:
        np.testing.assert_allclose(ideal.W[n], W_true[n], rtol=1e-5, atol=1e-6)
        assert ideal.residuals[n].relative_rms < 1e-8
    zm = math.sqrt(sum(np.sum(W_true[n] ** 2) + np.sum(V0[n] ** 2) for n in problem.NETWORKS))
    assert ideal.ZM == pytest.approx(zm, rel=1e-6)
    # the weights sit in the controller's state layout: pack/unpack round trip with s0
    layout = problem.nn_layout(6, config.controllers.nn)
    s0 = problem.nn_initial_state(6, config.controllers.nn)
    W, V = lyapunov.unpack_weights(s0, layout)
    packed = lyapunov.pack_weights(W, V, layout)
    np.testing.assert_array_equal(packed[6:], s0[6:])


def test_ultimate_bounds_formulae():
    br, bz = lyapunov.ultimate_bounds(wM=2.0, ZM=4.0, Kv_m=5.0, kappa=0.5)
    assert br == pytest.approx((2 + 0.5 * 16 / 4) / 5)
    assert bz == pytest.approx(math.sqrt(2 / 0.5 + 4) + 2)


def test_filtered_error_loop_matches_hand_derivation():
    lam, lam_i = 50.0, 1000.0
    d = linear.filtered_error_loop(lam, lam_i)
    sigma, wd = lam / 2, math.sqrt(lam_i - lam**2 / 4)
    assert sorted(p[1] for p in d.poles) == pytest.approx([-wd, wd])
    assert all(p[0] == pytest.approx(-sigma) for p in d.poles)
    assert d.centre_rad_s == pytest.approx(math.sqrt(lam_i), rel=1e-3)
    assert d.peak_gain == pytest.approx(1 / lam, rel=1e-6)
    assert d.bandwidth_rad_s == pytest.approx(lam, rel=2e-3)          # -3 dB width of s/(s^2+Λs+Λi) is Λ
    # step of r -> e(t) = exp(-σt) sin(ωd t) / ωd, peak at atan(ωd/σ)/ωd
    tp = math.atan2(wd, sigma) / wd
    assert d.step_peak_time_s == pytest.approx(tp, abs=3e-4)
    assert d.step_peak == pytest.approx(math.exp(-sigma * tp) * math.sin(wd * tp) / wd, rel=1e-3)
    assert abs(d.step_final) < 1e-4


def test_id_loop_matches_hand_derivation():
    kp, kv = 2500.0, 100.0
    c = linear.id_loop(kp, kv, None)
    assert all(p == pytest.approx([-50.0, 0.0], abs=1e-5) for p in c.poles)      # s^2 + Kv s + Kp
    w = math.sqrt((kv**2 + math.sqrt(kv**4 + 4 * kp**2)) / 2)                         # |Kv jw + Kp| = w^2
    assert c.margins.phase_margin_deg == pytest.approx(math.degrees(math.atan2(kv * w, kp)), rel=1e-6)
    assert c.margins.gain_margin is None
    # ZOH, no delay: z^2 + (T Kv + T^2 Kp / 2 - 2) z + (1 - T Kv + T^2 Kp / 2)
    T = 1e-3
    d = linear.id_loop(kp, kv, 1 / T, delay_steps=0)
    hand = np.sort_complex(np.roots([1, T * kv + T**2 * kp / 2 - 2, 1 - T * kv + T**2 * kp / 2]))
    got = np.sort_complex(np.array([complex(*p) for p in d.poles]))
    np.testing.assert_allclose(got, hand, atol=1e-9)
    # Jury: scaling both gains by k is stable while 4 - 2 T k Kv > 0, so GM = 2 / (T Kv)
    assert d.margins.gain_margin == pytest.approx(2 / (T * kv), rel=1e-6)
    # critically damped family Kp = (Kv/2)^2 without delay: stable iff Kv < 2 / T
    assert linear.kv_limit(1 / T, delay_steps=0) == pytest.approx(2 / T, rel=1e-6)
    # a one-step delay and a velocity filter lower the limit
    with_delay = linear.kv_limit(1 / T, delay_steps=1)
    assert with_delay < 2 / T
    assert linear.kv_limit(1 / T, delay_steps=1, filter_hz=20.0) < with_delay
    # python-control's gain margin agrees with the bisection on the loop gain
    import control

    gm, *_ = control.stability_margins(linear.open_loop(kp, kv, 1 / T, 1))
    assert linear.id_loop(kp, kv, 1 / T, 1).margins.gain_margin == pytest.approx(gm, rel=1e-4)


def test_run_verify_layout_and_cli(setup, tmp_path):
    config, model, scenario = setup
    result = run_verify(config, samples=60, starts=1, model=model, scenario=scenario, keep_signals=True,
                        linear_grid={"rates": [500.0, 1000.0], "cutoffs_hz": [20.0, 100.0]},
                        region_starts=2, search_starts=4)
    data = json.loads(to_json(result))
    for p in ("P1", "P2", "P3", "P4"):
        assert isinstance(data["properties"][p]["holds"], bool)
    for key in ("Mm", "MM"):
        assert key in data["properties"]["P1"]
    assert "max_skew_residual" in data["properties"]["P2"] and "gM" in data["properties"]["P4"]
    for key in ("ZM", "wM", "Kv_m", "kappa", "br", "bZ", "fraction_r_within_br", "fraction_Z_within_bZ",
                "fraction_Vdot_negative_outside"):
        assert key in data["lyapunov"]
    ly = data["lyapunov"]
    assert ly["r_consistency"] < 1e-9          # r rebuilt from the log equals the controller's ‖r‖
    assert 0 <= ly["fraction_r_within_br"] <= 1 and ly["Kv_m"] == min(config.controllers.nn.kv)
    assert data["linear"]["id_loop"]["gain_margin_db"] > 0 and data["linear"]["kv_limits"]["vs_rate"]
    assert data["holds"] is True and data["failures"] == []
    # the JSON keys are those of before the result was typed, and the typed parts are the JSON's numbers
    assert key_paths(data) == VERIFY_JSON
    assert result.holds is data["holds"] and list(result.failures) == data["failures"]
    assert result.properties["P1"].Mm == data["properties"]["P1"]["Mm"]
    assert result.properties["P4"].gM_at.q == tuple(data["properties"]["P4"]["gM_at"]["q"])
    assert result.lyapunov.bounds.br == ly["br"]
    assert result.lyapunov.fit_residuals["M"].rank == ly["fit_residuals"]["M"]["rank"]
    assert tuple((p.rate_hz, p.kv_max) for p in result.linear.kv_limits.vs_rate) == tuple(
        (r["rate_hz"], r["kv_max"]) for r in data["linear"]["kv_limits"]["vs_rate"])
    assert len(result.signals.t) == len(result.signals.r_norm) > 100
    text = format_verify(result)
    assert f"gM = {result.properties['P4'].gM:.5g}" in text and "verdict: every property holds" in text
    paths = verify_figures(result, tmp_path)
    assert all(p.stat().st_size > 1000 for p in paths) and len(paths) == 3
    # the command line's refusals (bad configuration, region, output paths): tests/test_errors.py
