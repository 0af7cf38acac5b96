"""Property: any valid configuration run through the compiled loop ends with a status of STATUS
(completed, or a divergence naming the time and the joint), never a crash, and the logged
arrays are finite up to the stop, sampled as configured and saturated as configured."""

from __future__ import annotations

import re

import numpy as np
from hypothesis import event, given, settings
from hypothesis import strategies as st

from ospnn.core.config import config_from_dict
from ospnn.sim.compiled import STATUS, build_loop, run_loop
from ospnn.sim.interface import LOOP
from ospnn.sim.scenario import make_scenario
from ospnn.symbolic import load_model

# What is compiled into the C loop: controller, gains (scale of the defaults), estimator and
# the sensing settings its design uses, control rate, RK4 substeps, friction. Every distinct
# structure costs one compile (~7 s cold), so they come from this short list; everything the
# loop takes at run time (duration, logging, quantisation and noise for the estimators whose
# design ignores them, delay, limits, blow-up threshold) is drawn freely.
STRUCTURES = (
    # controller, estimator, gain scale, control rate (Hz), substeps, friction, pinned sensing
    ("pdg", "ideal", 1.0, 1000.0, 2, True, {}),
    ("pdg", "diff-lpf", 3.0, 500.0, 1, False, {}),
    ("pdg", "kalman", 0.3, 2000.0, 1, True, {"quantise": True, "noise_std": 1e-4}),
    ("pdg", "model-observer", 100.0, 1000.0, 2, True, {}),  # far too stiff: diverges
    ("nn", "ideal", 1.0, 1000.0, 2, False, {}),
    ("nn", "model-observer", 0.5, 1000.0, 3, True, {}),
)
PDG_KP = np.array([5000.0, 5000.0, 5000.0, 100.0, 100.0, 100.0])
PDG_KV = np.array([300.0, 300.0, 300.0, 4.0, 4.0, 10.0])
NN_KV = np.array([300.0, 300.0, 300.0, 5.0, 5.0, 5.0])
DIVERGED = {s.text for s in LOOP.statuses if s.names_joint}

_plants: dict[bool, tuple] = {}
_libraries: set = set()


def _plant(cfg, friction: bool):
    """Model and scenario per friction setting (the only compiled-in part that changes them)."""
    if friction not in _plants:
        model = load_model(config=cfg)
        _plants[friction] = model, make_scenario(model, cfg)
    return _plants[friction]


@st.composite
def configurations(draw):
    index = draw(st.integers(0, len(STRUCTURES) - 1))
    controller, estimator, scale, rate, substeps, friction, pinned = STRUCTURES[index]
    sensing = {"estimator": estimator, "delay_samples": draw(st.integers(0, 3)),
               "noise_seed": draw(st.integers(0, 2**32)),
               "quantise": draw(st.booleans()), "noise_std": draw(st.sampled_from([0.0, 1e-5, 1e-3]))}
    sensing.update(pinned)
    limit = draw(st.none() | st.lists(st.floats(1.0, 500.0), min_size=6, max_size=6))
    simulation = {
        "control_rate": rate, "substeps": substeps,
        "log_decimation": draw(st.integers(1, 25)),
        "blowup_torque": draw(st.sampled_from([1e4, 300.0])),
        "stop_at_joint_limits": draw(st.booleans()),
        "joint_limit_margin": draw(st.sampled_from([0.0, 0.2])),
        **({"torque_limit": limit} if limit else {}),
    }
    gains = ({"pdg": {"kp": list(scale * PDG_KP), "kv": list(scale * PDG_KV)}} if controller == "pdg"
             else {"nn": {"kv": list(scale * NN_KV)}})
    data = {"friction": {"enabled": friction}, "controllers": gains, "simulation": simulation, "sensing": sensing}
    return controller, config_from_dict(data), draw(st.floats(0.002, 0.3))


@settings(max_examples=40, deadline=None)
@given(case=configurations())
def test_any_valid_configuration_ends_with_a_status(case):
    controller, cfg, duration = case
    model, scenario = _plant(cfg, cfg.friction.enabled)
    loop = build_loop(model, scenario, cfg, controller)
    _libraries.add(loop.built.folder)
    assert len(_libraries) <= len(STRUCTURES)  # run-time settings never change the compiled code
    run = run_loop(loop, model, cfg, scenario.q0, scenario.dq0, duration)
    event(f"{controller} / {cfg.sensing.estimator}: {run.status}")  # coverage, in --hypothesis-show-statistics

    sim = cfg.simulation
    dt = 1.0 / sim.control_rate
    n_steps = int(round(duration * sim.control_rate))
    assert run.status in STATUS.values() and run.status != "out of memory"
    if run.status == "completed":
        assert run.detail == ""
        assert run.t_stop == n_steps * dt
        assert run.t.size == n_steps // sim.log_decimation + 1
        assert np.all(np.isfinite(run.s_final))
    else:
        assert run.status in DIVERGED
        names = "|".join(map(re.escape, model.description.joint_names))
        assert re.fullmatch(rf"{re.escape(run.status)} at t = \d+\.\d{{4}} s: ({names}) value \S+", run.detail)
        assert 0 <= run.t_stop <= n_steps * dt
    # sampled every log_decimation periods from t = 0, never past the stop
    np.testing.assert_allclose(run.t, np.arange(run.t.size) * sim.log_decimation * dt, rtol=0, atol=1e-12)
    assert run.t.size >= 1 and run.t[-1] <= run.t_stop + 1e-12
    before = run.t < run.t_stop - 1e-12
    for name, values in run.arrays().items():
        if name != "s_final":
            assert np.all(np.isfinite(values[before])), name
    finite = np.all(np.isfinite(run.tau), axis=1)
    if sim.torque_limit:
        assert np.all(np.abs(run.tau[finite]) <= np.array(sim.torque_limit))
    if cfg.sensing.estimator == "ideal":
        np.testing.assert_array_equal(run.dq_hat, run.dq)  # the true velocity, noise or not
