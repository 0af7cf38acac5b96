"""Typed results: the figures of a run against a direct computation, and realtime.json's keys."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from result_keys import REALTIME_JSON, SUMMARY_JSON, key_paths, only_controllers, realtime_paths

from ospnn.core.config import load_config
from ospnn.sim.compiled import RunResult
from ospnn.sim.metrics import AXES, PAPER_TABLE1, AxisErrors, run_metrics, table1_text
from ospnn.sim.tracking import run_realtime
from ospnn.symbolic.problem import DIAGNOSTICS, N_DIAG

FAST = {"trajectory": {"duration": 3.0, "nn_duration": 6.0}}


def _run(controller: str, t: np.ndarray, e: np.ndarray, rng: np.random.Generator, status: str) -> RunResult:
    n = len(t)
    dq = rng.normal(size=(n, 6))
    return RunResult(controller=controller, t=t, q=np.zeros((n, 6)), dq=dq, dq_hat=dq + rng.normal(size=(n, 6)),
                     x=np.zeros((n, 3)), xd=np.zeros((n, 3)), e=e, tau=rng.normal(scale=30, size=(n, 6)),
                     diag=rng.uniform(size=(n, N_DIAG)), status=status, t_stop=float(t[-1]),
                     detail="" if status == "completed" else "joint 3 at t = 1 s", s_final=np.zeros(3), wall_s=0.5)


@settings(max_examples=40, deadline=None)
@given(samples=st.integers(2, 60), step=st.floats(0.001, 0.5), period=st.floats(0.01, 5.0),
       controller=st.sampled_from(("id", "pdg", "nn")), status=st.sampled_from(("completed", "torque blow-up")),
       seed=st.integers(0, 2**16))
def test_run_metrics_match_a_direct_computation(samples, step, period, controller, status, seed):
    rng = np.random.default_rng(seed)
    t = np.arange(samples) * step
    e = rng.normal(scale=0.01, size=(samples, 6))
    run = _run(controller, t, e, rng, status)
    m = run_metrics(run, period)
    # whole run and RMS, per axis, sample by sample in mm
    for k, a in enumerate(AXES):
        column = [1e3 * row[k] for row in e.tolist()]
        assert m.max_abs_error_mm[a] == pytest.approx(max(abs(v) for v in column))
        assert m.rms_error_mm[a] == pytest.approx((sum(v * v for v in column) / samples) ** 0.5)
        # the last full period (the whole run when it is shorter than one)
        last = [abs(v) for ti, v in zip(t, column) if t[-1] < period or ti >= t[-1] - period - 1e-9]
        assert m.steady_max_abs_error_mm[a] == pytest.approx(max(last))
    rotation = max(float(np.sqrt(sum(x * x for x in row[3:]))) for row in e.tolist())
    assert m.max_orientation_error_deg == pytest.approx(np.degrees(rotation))
    assert m.max_abs_torque_Nm == pytest.approx(tuple(np.abs(run.tau).max(axis=0)))
    assert m.velocity_rms_error == pytest.approx(float(np.sqrt(np.mean((run.dq_hat - run.dq) ** 2))))
    assert m.diverged is (status != "completed") and m.t_end_s == t[-1]
    data = json.loads(json.dumps(m.to_dict()))
    assert ("final_weight_norms" in data) is (controller == "nn")
    if controller == "nn":  # the last logged ‖Ŵ‖, ‖V̂‖ by name, ‖r‖ left out
        assert data["final_weight_norms"] == {name: run.diag[-1, k] for k, name in enumerate(DIAGNOSTICS)
                                              if name != "r"}
    prefix = f"controllers.{controller}."
    # a synthetic run logs no hidden layers, so it has no learning diagnostics (tests/test_learning.py)
    assert key_paths(data) == {p.removeprefix(prefix) for p in SUMMARY_JSON
                               if p.startswith(prefix) and not p.startswith(prefix + "learning")}
    text = table1_text({controller: m})
    ours = "diverged" if m.diverged else f"{m.max_abs_error_mm['x']:8.2f} / {m.steady_max_abs_error_mm['x']:6.2f}"
    assert f"{ours} vs {PAPER_TABLE1[controller]['x']:5.1f}" in text  # a stopped run's figures are never shown
    assert ("diverged: joint 3" in text) is m.diverged


def test_axis_errors_name_the_axis():
    errors = AxisErrors(1.0, 3.0, 2.0)
    assert [errors[a] for a in AXES] == [1.0, 3.0, 2.0] and errors.largest() == 3.0
    with pytest.raises(KeyError, match="unknown axis 'w'"):
        errors["w"]


def test_realtime_json_keys_and_runs(tmp_path):
    config = load_config(overrides=FAST)
    result = run_realtime(config, estimators=("kalman",), controllers=("pdg",), out_dir=tmp_path)
    data = json.loads((tmp_path / "realtime.json").read_text())
    assert realtime_paths(data) == only_controllers(REALTIME_JSON, ("pdg",), "estimators.<label>.")
    assert data == json.loads(json.dumps(result.to_dict()))
    summary = result.estimators["kalman"]
    assert summary.estimator == "kalman" and data["estimators"]["kalman"]["config"]["sensing"]["estimator"] == "kalman"
    # each label's own summary.json and logs, and the runs kept for the report's figures
    assert json.loads((tmp_path / "kalman" / "summary.json").read_text()) == data["estimators"]["kalman"]
    run = result.runs["kalman"]["pdg"]
    with np.load(tmp_path / "kalman" / "pdg.npz") as log:
        np.testing.assert_array_equal(log["e"], run.e)
    assert summary.controllers["pdg"].max_abs_error_mm["x"] == pytest.approx(1e3 * np.abs(run.e[:, 0]).max())
    # a real estimator, not the true velocity: the figure is the RMS of the logged estimate's error
    rms = float(np.sqrt(np.mean((run.dq_hat - run.dq) ** 2)))
    assert summary.controllers["pdg"].velocity_rms_error == pytest.approx(rms, rel=1e-12)
    assert rms > 1e-6  # the filter's lag on unquantised positions: ~1e-5 rad/s, far above rounding
