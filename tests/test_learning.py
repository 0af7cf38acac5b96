"""sim/learning.py: the persistence-of-excitation measure against analytic Gram matrices, and the
learning diagnostics of an NN run against the weights the loop logged."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ospnn.core.config import Config
from ospnn.sim.learning import LEARNING_COLUMNS, excitation_levels, learning_columns, learning_diagnostics, weight_norm
from ospnn.symbolic.problem import NETWORKS, diag_index, hidden_layer_columns, network_inputs, nn_layout

PERIOD = 0.5
"""Period of the synthetic regressors (s): the 1 s windows hold two whole periods."""


def _harmonics(t: np.ndarray, omega: float) -> np.ndarray:
    """u(t) = [1, sin ωt, cos ωt, sin 2ωt, cos 2ωt] (N, 5): over whole periods its mean outer
    product is diag(1, 1/2, 1/2, 1/2, 1/2)."""
    return np.column_stack([np.ones_like(t), np.sin(omega * t), np.cos(omega * t), np.sin(2 * omega * t),
                            np.cos(2 * omega * t)])


MEAN_OUTER = np.diag([1.0, 0.5, 0.5, 0.5, 0.5])


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), k=st.integers(2, 10), rank=st.integers(1, 5))
def test_pe_level_is_the_analytic_gram_eigenvalue(seed, k, rank):
    """φ = A u(t) with A (k x r) random and u of r harmonics: over windows of whole periods the mean
    of φφᵀ is A diag(...) Aᵀ exactly, so the level is its smallest eigenvalue; it is 0 (to rounding)
    when r < k (a regressor built to be rank-deficient) and positive when A has full row rank."""
    rng = np.random.default_rng(seed)
    rank = min(rank, 5)
    U, _, Vt = np.linalg.svd(rng.normal(size=(k, rank)), full_matrices=False)
    A = U @ np.diag(rng.uniform(0.5, 2.0, size=min(k, rank))) @ Vt  # singular values in [0.5, 2]
    t = np.arange(0, 6.0, 1e-2)
    phi = _harmonics(t, 2 * np.pi / PERIOD)[:, :rank] @ A.T
    starts, level = excitation_levels(t, phi, window_s=1.0)
    assert len(starts) == len(level) > 40 and starts[0] == 0.0
    expected = np.linalg.eigvalsh(A @ MEAN_OUTER[:rank, :rank] @ A.T)[0]
    scale = np.linalg.norm(A) ** 2
    np.testing.assert_allclose(level, expected, rtol=0, atol=1e-12 * scale)
    if rank < k:
        assert np.max(np.abs(level)) <= 1e-12 * scale
    else:  # full row rank: at least σ_min² x the smallest mean square of the harmonics, 0.25 x 0.5
        assert level.min() >= 0.125 - 1e-12 * scale


def test_pe_level_drops_where_the_excitation_stops():
    """Two exciting seconds, then a constant regressor: the windows inside the constant part have
    level 0, those inside the exciting part the analytic 1/2."""
    t = np.arange(0, 4.0, 1e-2)
    u = _harmonics(t, 2 * np.pi / PERIOD)[:, 1:3]
    u[t >= 2.0] = [0.6, 0.8]
    starts, level = excitation_levels(t, u, window_s=1.0)
    np.testing.assert_allclose(level[starts + 1.0 <= 2.0 - 1e-9], 0.5, atol=1e-12)
    assert np.max(np.abs(level[starts >= 2.0])) <= 1e-15


@settings(max_examples=20, deadline=None)
@given(phase=st.floats(0.0, 4.0), swing=st.floats(0.0, 0.9), rate=st.floats(0.05, 0.5), sign=st.sampled_from([-1, 1]))
def test_envelope_growth_sees_the_trend_not_the_phase(phase, swing, rate, sign):
    """A norm swinging with the trajectory's period: with a constant envelope its growth is 0
    whatever the phase at the window edges (each tenth holds whole periods); on a rising or falling
    trend it has the trend's sign."""
    from ospnn.sim.learning import envelope_growth

    t = np.linspace(0.0, 60.0, 6001)
    swinging = 1 + swing * np.maximum(np.sin(2 * np.pi * (t - phase) / 4.0), 0.0) ** 8
    assert abs(envelope_growth(t, 10.0 * swinging)) <= 1e-12
    trended = 10.0 * (1 + sign * rate * t / 60.0) * swinging
    assert np.sign(envelope_growth(t, trended)) == sign


def test_a_run_shorter_than_a_window_has_no_level():
    t = np.arange(0, 0.5, 1e-2)
    starts, level = excitation_levels(t, np.ones((len(t), 3)), window_s=1.0)
    assert starts.size == level.size == 0
    with pytest.raises(ValueError, match="regressor of shape"):
        excitation_levels(t, np.ones((3, 3)))


@pytest.fixture(scope="module")
def nn_run(puma):
    from ospnn.sim.compiled import simulate
    from ospnn.sim.scenario import make_scenario

    config = Config()
    return config, simulate(puma, make_scenario(puma, config), config, "nn", duration=8.0, log_state=True)


def test_the_loop_logs_the_norms_and_hidden_layers_of_its_own_weights(nn_run):
    """‖Ŵ‖, ‖V̂‖ and σ̂ = σ(V̂ᵀz) in the loop's diag equal the same recomputed from the logged
    weights, positions and seen velocities."""
    config, run = nn_run
    cfg = config.controllers.nn
    layout = nn_layout(6, cfg)
    sl = layout.slices()
    assert run.hidden_layers == tuple(cfg.hidden) and run.diag.shape[1] == 9 + sum(cfg.hidden)
    columns = hidden_layer_columns(run.hidden_layers)
    signals = {"q": run.q, "dq": run.dq_hat}
    for net, k, l in zip(NETWORKS, layout.hidden, layout.inputs):
        W, V = run.s_log[:, sl[f"W_{net}"]], run.s_log[:, sl[f"V_{net}"]]
        np.testing.assert_allclose(run.diag[:, diag_index(f"W_{net}")], np.linalg.norm(W, axis=1), rtol=1e-13)
        np.testing.assert_allclose(run.diag[:, diag_index(f"V_{net}")], np.linalg.norm(V, axis=1), rtol=1e-13)
        z = np.hstack([np.ones((len(run.t), 1)), *(signals[x] for x in network_inputs(cfg.friction_input)[net])])
        V = V.reshape(len(run.t), k, l)  # column-major (l x k): row j of this view is hidden node j's weights
        sigma = 1 / (1 + np.exp(-np.einsum("nkl,nl->nk", V, z)))
        np.testing.assert_allclose(run.diag[:, columns[net]], sigma, rtol=0, atol=1e-13)
    Z = run.s_log[:, sl["eint"].stop:]
    np.testing.assert_allclose(weight_norm(run.diag), np.linalg.norm(Z, axis=1), rtol=1e-12)


def test_learning_diagnostics_of_a_run_are_its_logged_figures(nn_run):
    config, run = nn_run
    transient = config.trajectory.ramp_time + config.trajectory.period
    d = learning_diagnostics(run, transient)
    z = np.linalg.norm(run.s_log[:, nn_layout(6, config.controllers.nn).slices()["eint"].stop:], axis=1)
    assert d.max_weight_norm == pytest.approx(z.max(), rel=1e-12)
    assert d.final_weight_norm == pytest.approx(z[-1], rel=1e-12)
    last, before = run.t >= 0.9 * run.t[-1] - 1e-12, (run.t >= 0.8 * run.t[-1] - 1e-12) & (run.t < 0.9 * run.t[-1] - 1e-12)
    assert d.weight_growth_last_tenth == pytest.approx(z[last].max() / z[before].max() - 1, rel=1e-9)
    columns = hidden_layer_columns(run.hidden_layers)
    for net in NETWORKS:
        starts, level = excitation_levels(run.t, run.diag[:, columns[net]])
        after = level[starts >= transient]
        n = d.networks[net]
        assert n.pe_min == after.min() and n.pe_final == level[-1] and 0 <= n.pe_min <= n.pe_median <= 1
    assert d.windows == len(after) > 0
    cols = learning_columns(d)
    assert tuple(cols) == LEARNING_COLUMNS and cols["pe_min_M"] == d.networks["M"].pe_min
    assert learning_columns(None) == dict.fromkeys(LEARNING_COLUMNS)


def test_run_metrics_carry_the_learning_diagnostics_of_the_nn_only(nn_run, puma):
    from ospnn.sim.compiled import simulate
    from ospnn.sim.metrics import run_metrics
    from ospnn.sim.scenario import make_scenario

    config, run = nn_run
    m = run_metrics(run, config.trajectory.period, 3.0)
    assert m.learning == learning_diagnostics(run, 3.0) and "learning" in m.to_dict()
    pdg = simulate(puma, make_scenario(puma, config), config, "pdg", duration=1.0)
    assert pdg.hidden_layers == () and pdg.diag.shape[1] == 9
    assert run_metrics(pdg, config.trajectory.period).learning is None
    with pytest.raises(ValueError, match="the pdg run logs no hidden layers"):
        learning_diagnostics(pdg, 0.0)
