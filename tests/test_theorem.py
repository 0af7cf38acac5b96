"""analysis/theorem.py: the theorem tested where it can fail.

The exact V̇ of (47) against the proof's identity V̇ = −rᵀKv r + rᵀw + κ‖r‖ tr(Z̃ᵀẐ) + rᵀMxΛ(de/dt − ė)
(the last term zero for the position rows), the symbolic w against the numpy one, w_M over the
region against the run's and its maximiser re-evaluated, the search's reported state re-evaluated,
and the search on the position task: no counterexample with the paper's weight laws, a planted one
(a wrong sign in the g network's law) found. The claims (a), (b), (c) and the bounded weights from
their figures.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ospnn.analysis import claims, lyapunov, theorem
from ospnn.analysis.region import make_region
from ospnn.core.config import Config, load_config
from ospnn.sim.compiled import dynamic_parameters
from ospnn.symbolic import load_model
from ospnn.symbolic.problem import NETWORKS, nn_initial_state, nn_layout

POSITION = {"model": {"task": "position"}}


@pytest.fixture(scope="module")
def pose(puma):
    """The default scenario's closed loop and a fit of ideal weights (seeded V0, ridge 0.1, 200 states)."""
    from ospnn.sim.scenario import make_scenario

    config = Config()
    scenario = make_scenario(puma, config)
    region = make_region("default", puma, scenario, config)
    q, dq, _ = region.sample(200, 4)
    ideal = lyapunov.fit_ideal_weights(puma, config, q, dq, ridge=0.1)
    return config, scenario, region, ideal, lyapunov.closed_loop(puma, scenario, config)


def _random_state(config, region, ideal, seed):
    rng = np.random.default_rng(seed)
    layout = nn_layout(6, config.controllers.nn, 6 if config.model.task == "pose" else 3)
    sl = layout.slices()
    q, dq, _ = region.sample(1, seed)
    Z = lyapunov.pack_weights(ideal.W, ideal.V, layout)
    s = Z + rng.normal(scale=rng.uniform(0.05, 1.0), size=Z.shape)
    s[sl["eint"]] = rng.normal(scale=0.01, size=sl["eint"].stop)
    return q[0], dq[0], float(rng.uniform(1.0, 10.0)), s, Z, layout


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 10_000))
def test_vdot_is_the_proofs_identity_plus_the_orientation_rate_term(puma, pose, seed):
    """The exact V̇ of the closed loop equals −rᵀKv r + rᵀw + κ‖r‖ tr(Z̃ᵀẐ) + rᵀg to rounding, g the
    orientation-rate force; w from the SX expression equals the numpy analysis' w at the same state."""
    config, scenario, region, ideal, loop = pose
    q, dq, t, s, Z, layout = _random_state(config, region, ideal, seed)
    out = lyapunov.lyapunov_at(loop, q[None], dq[None], [t], s[None], Z)
    r, xdot_r, xddot_r = out["r"][0], out["xdot_r"][0], out["xddot_r"][0]
    w = np.array(theorem.whole_error_function(puma, config, layout)(q, dq, xdot_r, xddot_r, s, Z)).ravel()
    W_hat, V_hat = lyapunov.unpack_weights(s[None], layout)
    truth = lyapunov.network_targets(puma, q[None], dq[None], dynamic_parameters(puma, config)[0])
    terms = lyapunov.state_terms(config, q[None], dq[None], truth, xdot_r[None], xddot_r[None], W_hat, V_hat)
    np.testing.assert_allclose(w, lyapunov.whole_error(terms, ideal)["w"][0], rtol=1e-10, atol=1e-9)
    qs, dqs, ts = ca.SX.sym("q", 6), ca.SX.sym("dq", 6), ca.SX.sym("t")
    g = np.array(ca.Function("g", [qs, dqs, ts], [theorem.orientation_rate_force(puma, scenario, config, qs, dqs, ts, 6)])(
        q, dq, t)).ravel()
    Mx = np.array(puma.functions["Mx_p"](q, dynamic_parameters(puma, config)[0]))
    rate_gap = np.linalg.solve(Mx, g) / np.asarray(config.controllers.nn.lam)  # de/dt − ė
    assert np.max(np.abs(rate_gap[:3])) <= 1e-12 and np.linalg.norm(rate_gap[3:]) > 1e-6  # exact position rows
    kv, kappa = np.asarray(config.controllers.nn.kv), config.controllers.nn.kappa
    weights = slice(layout.slices()["eint"].stop, None)
    identity = (-r @ (kv * r) + r @ w + kappa * np.linalg.norm(r) * np.dot(Z[weights] - s[weights], s[weights])
                + r @ g)
    scale = abs(out["Vdot_r"][0]) + abs(out["Vdot_Z"][0])
    assert abs(out["Vdot"][0] - identity) <= 1e-10 * scale


def test_w_over_the_region_covers_the_run_and_its_maximiser_reproduces_it(puma, default_verification):
    """(a): the region's w_M is at least the run's (the run's worst state is a start), and ‖w‖ recomputed
    by the numpy analysis at the reported maximiser is the reported w_M."""
    v = default_verification
    a, search = v.theorem.region, v.theorem.search
    assert a.wM_region >= a.wM_run == pytest.approx(v.lyapunov.bounds.wM, rel=1e-12)
    assert a.starts == theorem.REGION_STARTS and a.ratio == pytest.approx(a.wM_region / a.wM_run)
    assert (a.br, a.bZ) == lyapunov.ultimate_bounds(a.wM_region, v.lyapunov.bounds.ZM, v.lyapunov.bounds.Kv_m,
                                                    v.lyapunov.bounds.kappa)
    config = Config()
    layout = nn_layout(6, config.controllers.nn)
    Z = np.array(search.ideal_weights)
    W, V = lyapunov.unpack_weights(Z, layout)
    ideal = lyapunov.IdealWeights(W=W, V=V, residuals={})
    x = a.maximiser
    q, dq, s = (np.array(v)[None] for v in (x.q, x.dq, x.s))
    W_hat, V_hat = lyapunov.unpack_weights(s, layout)
    truth = lyapunov.network_targets(puma, q, dq, dynamic_parameters(puma, config)[0])
    terms = lyapunov.state_terms(config, q, dq, truth, np.array(x.xdot_r)[None], np.array(x.xddot_r)[None], W_hat,
                                 V_hat)
    again = lyapunov.whole_error(terms, ideal)
    assert np.linalg.norm(again["w"][0]) == pytest.approx(a.wM_region, rel=1e-9)
    assert again["Z_tilde_norm"][0] <= a.weight_radius * (1 + 1e-9)  # inside the weights' ball
    assert np.all(np.abs(x.xdot_r) <= np.array(a.xdot_r_envelope) + 1e-12)
    assert np.all(np.abs(x.xddot_r) <= np.array(a.xddot_r_envelope) + 1e-12)


def test_the_searched_state_is_what_it_says(puma, default_verification):
    """(b): the reported state meets the assumptions and V̇ re-evaluated there from the saved state and
    ideal weights is the reported V̇; the verdict is the count's."""
    from ospnn.sim.scenario import make_scenario

    v = default_verification
    b = v.theorem.search
    assert b.starts == theorem.SEARCH_STARTS and b.starts_r + b.starts_Z == b.starts and 0 < b.feasible <= b.starts
    assert b.wM == v.theorem.region.wM_region and (b.br, b.bZ) == (v.theorem.region.br, v.theorem.region.bZ)
    x = b.worst
    config = Config()
    scenario = make_scenario(puma, config)
    loop = lyapunov.closed_loop(puma, scenario, config)
    got = lyapunov.lyapunov_at(loop, np.array(x.q)[None], np.array(x.dq)[None], [x.t], np.array(x.s)[None],
                               np.array(b.ideal_weights))
    assert got["Vdot"][0] == pytest.approx(x.Vdot, rel=1e-9, abs=1e-9)
    assert np.linalg.norm(got["r"][0]) == pytest.approx(x.r_norm, rel=1e-9)
    region = make_region("default", puma, scenario, config)
    assert region.contains(np.array(x.q), np.array(x.dq)).all()
    assert x.w_norm <= b.wM * (1 + theorem.FEASIBILITY_TOLERANCE)
    assert x.r_norm >= b.br * (1 - 1e-6) if x.start == "r" else x.Z_tilde_norm >= b.bZ * (1 - 1e-6)
    assert b.counterexample is (b.counterexamples > 0) and b.verdict.startswith(
        "counterexample" if b.counterexample else "no counterexample")
    if b.counterexample:  # what (55) bounds, V̇ without the orientation-rate term, stays within it
        assert x.Vdot > 0 and x.Vdot - x.Vdot_orientation <= x.rhs_55 + 1e-9 * (abs(x.Vdot_r) + abs(x.Vdot_Z))


@pytest.fixture(scope="module")
def position(puma):
    """The PUMA on the 3-D position task (no orientation rows, so (55) is exact): a fit, w_M from the
    fit's error over the region, and the loop's states."""
    from ospnn.sim.scenario import make_scenario

    config = load_config(overrides=POSITION)
    model = load_model(config=config)
    scenario = make_scenario(model, config)
    region = make_region("default", model, scenario, config)
    q, dq, _ = region.sample(200, 5)
    ideal = lyapunov.fit_ideal_weights(model, config, q, dq, ridge=0.1)
    layout = nn_layout(6, config.controllers.nn, 3)
    s0 = nn_initial_state(6, config.controllers.nn, 3)
    return config, model, scenario, region, ideal, layout, s0[None]


def _flip_g_law(config, layout):
    """A test-only weight law: (42) with the wrong sign of its learning term, F_g(−σ̂ rᵀ − κ‖r‖Ŵ_g)."""
    part = layout.slices()["W_g"]
    gain, kappa = config.controllers.nn.F[NETWORKS.index("g")], config.controllers.nn.kappa

    def law(sdot, s, r):
        out = ca.SX(sdot)
        out[part] = -sdot[part] - 2 * gain * kappa * ca.sqrt(ca.sumsqr(r) + 1e-30) * s[part]
        return out

    return law


def test_the_search_finds_a_planted_counterexample_and_none_without_it(position):
    """On the position task (55) holds exactly: with the paper's laws the search finds no V̇ > 0; with
    a wrong sign in the g network's law, V̇ = identity + 2 rᵀW̃_gᵀσ̂ and the same search finds V̇ > 0."""
    config, model, scenario, region, ideal, layout, states = position
    wM = 1000.0  # N: at least the fit's error over the region, so that most starts meet ‖w‖ <= w_M
    kwargs = dict(starts=16, seed=3, iterations=20, polish=4)
    honest = theorem.counterexample_search(model, scenario, config, region, ideal, wM, states, **kwargs)
    assert honest.feasible >= 8 and not honest.counterexample and honest.largest_Vdot <= 0
    assert honest.br == pytest.approx((wM + config.controllers.nn.kappa * ideal.ZM**2 / 4) / 300.0)  # Kv of x, y, z
    x = honest.worst
    scale = abs(x.Vdot_r) + abs(x.Vdot_Z)
    assert abs(x.Vdot_orientation) <= 1e-12 * scale and x.Vdot <= x.rhs_55 + 1e-9 * scale  # (55) exact here
    loop = lyapunov.closed_loop(model, scenario, config, weight_law=_flip_g_law(config, layout))
    planted = theorem.counterexample_search(model, scenario, config, region, ideal, wM, states, loop=loop, **kwargs)
    assert planted.counterexample and planted.largest_Vdot > 1.0
    assert planted.verdict == "counterexample found"


def _figures(**overrides):
    base = {"theorem.wM_run": 120.0, "theorem.wM_region": 670.0, "theorem.region_starts": 12.0,
            "theorem.br_region": 135.0, "theorem.bZ_region": 163.0, "theorem.search_starts": 100.0,
            "theorem.search_feasible": 76.0, "theorem.counterexamples": 13.0, "theorem.largest_Vdot": 3502.0,
            "theorem.largest_Vdot_without_orientation": -12.0, "theorem.worst_Vdot_orientation": 3740.0,
            "theorem.worst_rhs_55": -91.0, "theorem.wM_over_largest_w": 5.6, "theorem.br_over_largest_r": 1370.0,
            "theorem.bZ_over_largest_Z_tilde": 3.7, "learning.max_weight_norm": 58.9,
            "learning.weight_growth_last_tenth": -0.005, "lyapunov.ZM": 26.7, "lyapunov.bZ": 78.1}
    return {**base, **overrides}


def _claim(figures, id_):
    return next(c for c in claims.evaluate_claims(figures) if c.id == id_)


def test_the_theorem_claims_follow_their_figures():
    f = _figures()
    a = _claim(f, "lyapunov-w-bounded-region")
    assert a.holds is False and "5.58x the run's w_M" in a.value
    assert _claim(_figures(**{"theorem.wM_region": 120.0}), "lyapunov-w-bounded-region").holds is True
    b = _claim(f, "lyapunov-vdot-assumptions")
    assert b.holds is False and "counterexample: V̇ = 3502" in b.value and "orientation" in b.value
    none = _claim(_figures(**{"theorem.counterexamples": 0.0, "theorem.largest_Vdot": -1.0}), "lyapunov-vdot-assumptions")
    assert none.holds is True and none.value.startswith("no counterexample in 100 starts")
    assert "n/a" in _claim({**f, "theorem.worst_Vdot_orientation": None}, "lyapunov-vdot-assumptions").value
    assert _claim(f, "lyapunov-tightness").holds is True
    assert _claim(_figures(**{"theorem.bZ_over_largest_Z_tilde": 0.9}), "lyapunov-tightness").holds is False
    w = _claim(f, "weights-bounded")
    assert w.holds is True and "2.21x Z_M" in w.value
    assert _claim(_figures(**{"learning.weight_growth_last_tenth": 0.05}), "weights-bounded").holds is False
    assert _claim(_figures(**{"learning.max_weight_norm": 200.0}), "weights-bounded").holds is False
    for id_ in ("lyapunov-w-bounded-region", "lyapunov-vdot-assumptions", "lyapunov-tightness", "weights-bounded"):
        assert _claim({}, id_).holds is None


@pytest.mark.parametrize("option", ["--search-starts", "--region-starts"])
def test_verify_refuses_a_start_count_below_one_in_one_line(option, capsys):
    from ospnn.cli import main

    assert main(["verify", option, "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"ospnn verify: error: {option} must be between 1 and 2147483647, got 0"]


def test_frozen_layers_keep_their_initial_weights_in_the_search(puma):
    """A zero adaptation gain freezes a layer at its initial weights (the only value it can take): every
    state the search reports keeps those, and the slice's variables for them are fixed at 0."""
    from ospnn.sim.scenario import make_scenario

    config = load_config(overrides={"controllers": {"nn": {"F": [0.0, 100.0, 2000.0, 1000.0],
                                                           "G": [5.0, 5.0, 5.0, 0.0]}}})
    scenario = make_scenario(puma, config)
    region = make_region("default", puma, scenario, config)
    q, dq, _ = region.sample(100, 6)
    ideal = lyapunov.fit_ideal_weights(puma, config, q, dq, ridge=0.1)
    layout = nn_layout(6, config.controllers.nn)
    s0 = nn_initial_state(6, config.controllers.nn)
    search = theorem.counterexample_search(puma, scenario, config, region, ideal, 2000.0, s0[None], starts=4,
                                           iterations=5, polish=1)
    sl = layout.slices()
    assert search.worst is not None
    for part in ("W_M", "V_f"):
        np.testing.assert_array_equal(np.array(search.worst.s)[sl[part]], s0[sl[part]])
    mask = theorem.adapting_weights(config, layout)
    assert not mask[sl["W_M"]].any() and not mask[sl["V_f"]].any() and mask[sl["W_B"]].all()
    assert not mask[sl["eint"]].any()
