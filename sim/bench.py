"""``ospnn bench``: the compiled loop against the Python reference, measured side by side.

In one process and one run: the plant alone (the zero-torque loop, per RK4 step), the compiled
closed loop of each controller (µs per control step, real-time factor), and the pure-Python
reference loop of each controller on the same scenario over a shorter horizon; then the ratios.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from ospnn.core import progress
from ospnn.core.config import Config
from ospnn.sim.compiled import build_loop, run_loop
from ospnn.sim.reference import reference_run
from ospnn.sim.scenario import make_scenario
from ospnn.symbolic.model import load_model
from ospnn.symbolic.problem import CONTROLLERS

COMPILED_SECONDS = 10.0  # simulated seconds per compiled measurement
REFERENCE_SECONDS = 0.5  # simulated seconds per Python reference measurement


class BenchDiverged(RuntimeError):
    """A benchmarked run diverged: its timing would measure a shorter run than asked."""


@dataclass(frozen=True)
class ControllerBench:
    """One controller's measured cost per control step."""

    compiled_us_per_step: float
    """Wall time of the compiled closed loop per control period (µs), best of the repeats."""
    compiled_real_time_factor: float
    """Simulated seconds per wall-clock second of the compiled loop (dimensionless)."""
    python_us_per_step: float
    """Wall time of the pure-Python reference loop per control period (µs)."""
    python_real_time_factor: float
    """Simulated seconds per wall-clock second of the Python reference (dimensionless)."""
    speedup: float
    """python_us_per_step / compiled_us_per_step (dimensionless)."""

    def to_dict(self) -> dict[str, float]:
        return {
            "compiled_us_per_step": self.compiled_us_per_step,
            "compiled_real_time_factor": self.compiled_real_time_factor,
            "python_us_per_step": self.python_us_per_step,
            "python_real_time_factor": self.python_real_time_factor,
            "speedup": self.speedup,
        }


@dataclass(frozen=True)
class BenchFigures:
    """The figures of ``ospnn bench`` (``ospnn bench --json`` prints :meth:`to_dict`)."""

    control_rate_hz: float
    """Control rate of the measured loops (Hz)."""
    substeps: int
    """RK4 steps of the plant per control period."""
    compiled_seconds_simulated: float
    """Simulated time of each compiled measurement (s)."""
    reference_seconds_simulated: float
    """Simulated time of each Python reference measurement (s)."""
    controllers: Mapping[str, ControllerBench]
    """Per controller id, in :data:`ospnn.symbolic.problem.CONTROLLERS` order."""
    plant_rk4_step_us: float
    """Wall time of one RK4 step of the plant alone, the zero-torque loop (µs)."""

    def to_dict(self) -> dict:
        return {
            "control_rate_hz": self.control_rate_hz,
            "substeps": self.substeps,
            "compiled_seconds_simulated": self.compiled_seconds_simulated,
            "reference_seconds_simulated": self.reference_seconds_simulated,
            "controllers": {c: m.to_dict() for c, m in self.controllers.items()},
            "plant_rk4_step_us": self.plant_rk4_step_us,
        }


def run_bench(config: Config, compiled_seconds: float = COMPILED_SECONDS,
              reference_seconds: float = REFERENCE_SECONDS, repeats: int = 3) -> BenchFigures:
    """Measure and return the figures (best of ``repeats`` for the compiled loops)."""
    # logging every step would measure logging, so log sparsely
    config = config.updated({"simulation": {"log_decimation": 1000}})
    # the free arm swings through its joint limits; the plant measurement must not stop there
    free = config.updated({"simulation": {"stop_at_joint_limits": False}})
    model = load_model(config=config)
    scenario = make_scenario(model, config)
    rate = config.simulation.control_rate
    steps_c = compiled_seconds * rate
    per_controller: dict[str, ControllerBench] = {}

    def best(loop, seconds, cfg=config):
        walls = []
        for _ in range(repeats):
            run = run_loop(loop, model, cfg, scenario.q0, scenario.dq0, seconds)
            if run.diverged:
                raise BenchDiverged(f"benchmark run of {loop.controller} diverged: {run.detail}")
            walls.append(run.wall_s)
        return min(walls)

    zero = build_loop(model, scenario, config, "zero")
    with progress.step("benchmarking the plant (zero-torque loop)"):
        wall = best(zero, compiled_seconds, free)
    plant_us = wall / (steps_c * config.simulation.substeps) * 1e6
    for c in CONTROLLERS:
        loop = build_loop(model, scenario, config, c)
        with progress.step(f"benchmarking {c}: compiled {compiled_seconds:g} s, Python {reference_seconds:g} s"):
            wall_c = best(loop, compiled_seconds)
            wall_p = reference_run(model.description, scenario, config, c, reference_seconds).wall_s
        us_c = wall_c / steps_c * 1e6
        us_p = wall_p / (reference_seconds * rate) * 1e6
        per_controller[c] = ControllerBench(
            compiled_us_per_step=us_c,
            compiled_real_time_factor=compiled_seconds / wall_c,
            python_us_per_step=us_p,
            python_real_time_factor=reference_seconds / wall_p,
            speedup=us_p / us_c,
        )
    return BenchFigures(control_rate_hz=rate, substeps=config.simulation.substeps,
                        compiled_seconds_simulated=compiled_seconds, reference_seconds_simulated=reference_seconds,
                        controllers=per_controller, plant_rk4_step_us=plant_us)


def format_bench(b: BenchFigures) -> str:
    """The benchmark as a text table."""
    lines = [
        f"control rate {b.control_rate_hz:g} Hz, {b.substeps} RK4 steps per period; "
        f"compiled runs {b.compiled_seconds_simulated:g} s simulated, Python {b.reference_seconds_simulated:g} s",
        f"plant alone: {b.plant_rk4_step_us:.2f} µs per RK4 step",
        f"{'controller':<12}{'C µs/step':>12}{'C x real time':>15}{'Py µs/step':>12}{'Py x real time':>16}{'C speedup':>11}",
    ]
    for c, m in b.controllers.items():
        lines.append(
            f"{c:<12}{m.compiled_us_per_step:>12.2f}{m.compiled_real_time_factor:>15.1f}"
            f"{m.python_us_per_step:>12.1f}{m.python_real_time_factor:>16.2f}{m.speedup:>10.0f}x"
        )
    return "\n".join(lines)
