"""Shared fixtures: the PUMA 560 symbolic model, its Pinocchio numeric twin, seeded states."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ospnn.core.config import Config, config_from_dict, merge
from ospnn.symbolic import load_model

QZ = np.zeros(6)
QN = np.array([0.0, np.pi / 4, -np.pi, 0.0, np.pi / 4, 0.0])


@pytest.fixture(scope="session")
def puma():
    return load_model("puma560")


@pytest.fixture(scope="session")
def pin_numeric(puma):
    """Pinocchio's own numeric model and data (armature set identically)."""
    model = puma.description.pin_model
    return model, model.createData()


def random_states(puma, count: int, seed: int = 0, min_abs_q5: float = 0.0):
    """Seeded (q, dq, ddq, tau) samples with q uniform within the joint limits."""
    rng = np.random.default_rng(seed)
    lo, hi = puma.description.lower, puma.description.upper
    states = []
    while len(states) < count:
        q = rng.uniform(lo, hi)
        if abs(np.sin(q[4])) < min_abs_q5:
            continue
        states.append((q, rng.uniform(-2, 2, 6), rng.uniform(-5, 5, 6), rng.uniform(-30, 30, 6)))
    return states


def pin_frame_jacobians(model, data, q, dq, frame_id):
    """J and J̇ of a frame from Pinocchio's numeric algorithms (LOCAL_WORLD_ALIGNED)."""
    pin.computeJointJacobiansTimeVariation(model, data, q, dq)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
    dJ = pin.getFrameJacobianTimeVariation(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
    return J, dJ


@pytest.fixture(scope="session")
def default_verification():
    """``ospnn verify`` at the defaults (the report's analysis), computed once for the suite."""
    from ospnn.analysis.verify import run_verify
    from ospnn.core.config import Config

    return run_verify(Config(), keep_signals=True)


LIGHT_WRIST_URDF = Path(__file__).parent / "robots" / "light_wrist.urdf"
"""The suite's test arm (tests/robots/light_wrist.urdf): 4 joints, a light damped wrist."""


def light_wrist_config(**sections) -> Config:
    """A user's configuration of the test arm (a URDF by path: the gains are designed from the
    model), the 3-D position task (n = 4 > m = 3: redundant), ``sections`` laid over it."""
    base = {"model": {"robot": str(LIGHT_WRIST_URDF), "frame": "tool", "task": "position"},
            "trajectory": {"centre_configuration": [0.0, 0.5, 1.0, 0.5]}}
    return config_from_dict(merge(base, sections), "tests/conftest.py light_wrist_config")


@pytest.fixture(scope="session")
def light_wrist():
    """The test arm's model at its configuration (friction on)."""
    return load_model(config=light_wrist_config())


def synthetic_bench():
    """Benchmark figures of the right shape with made-up timings, for tests that only lay them
    out or print them (the real measurement is tests/test_cli_simulate.py::test_bench_json)."""
    from ospnn.sim import bench
    from ospnn.sim.sweep import SweepBenchmark
    from ospnn.sim.tune.benchmark import TuneBenchmark

    controllers = {c: bench.ControllerBench(compiled_us_per_step=us, compiled_real_time_factor=1e3 / us,
                                            python_us_per_step=100 * us, python_real_time_factor=10 / us,
                                            speedup=100.0)
                   for c, us in (("id", 30.0), ("pdg", 12.0), ("nn", 40.0))}
    return bench.BenchFigures(
        control_rate_hz=1000.0, substeps=2, compiled_seconds_simulated=1.0, compiled_rounds=5,
        reference_seconds_simulated=0.05, controllers=controllers, plant_rk4_step_us=4.0,
        plant_rk4_step_us_baked=3.5, plant_rk4_ratio_to_baked=4.0 / 3.5,
        parameterised={c: bench.ParameterisedBench(m.compiled_us_per_step, 0.9 * m.compiled_us_per_step, 1 / 0.9)
                       for c, m in controllers.items()},
        instructions={name: bench.InstructionGrowth.of(1000, 1200)
                      for name in ("M", "C", "g", "rnea", "aba", "Mx", "Bx", "gx", "N_T", "ctrl_id", "ctrl_pdg",
                                   "ctrl_nn", "plant_step")},
        compiles_after_change=bench.CompilesAfterChange(0, 0, 0, 0),
        changes={k: f"{k} changed" for k in bench.CHANGES},
        peers={"mujoco": bench.MujocoPeerBench("not installed", detail="synthetic figures")},
        sweep=SweepBenchmark(runs=4, workers=2, serial_s=2.0, parallel_s=1.1, speedup=2.0 / 1.1,
                             overhead_ms_per_run=4.0),
        tune=TuneBenchmark(trials=6, workers=2, duration_s=0.2, serial_s=3.0, parallel_s=1.8, trials_per_s=6 / 1.8,
                           overhead_ms_per_trial=20.0, speedup=3.0 / 1.8),
        export=bench.ExportBench("ideal", 2000, bench.EXPORT_P99_TARGET_US,
                                 {c: bench.ExportStepBench(p50_us=us, p99_us=2 * us, max_us=10 * us, text_bytes=100_000,
                                                           context_bytes=1000)
                                  for c, us in (("id", 3.0), ("pdg", 1.0), ("nn", 5.0))}))
