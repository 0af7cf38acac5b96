"""Run the closed loop in compiled C: describe -> generate -> build -> load -> run.

Python calls the C loop once per run and receives numpy arrays; nothing in the per-step path
is Python.
"""

from __future__ import annotations

import ctypes
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ospnn.codegen import controllers as ctl
from ospnn.codegen.estimators import estimator_function, quantisation_resolution
from ospnn.codegen.pipeline import BuiltLibrary, build_library, load_library
from ospnn.core import progress
from ospnn.core.config import Config
from ospnn.sim.scenario import Scenario
from ospnn.symbolic.problem import N_DIAG
from ospnn.symbolic.model import SymbolicModel

LOOP_SOURCE = Path(__file__).with_name("loop.c")
STATUS = {0: "completed", 1: "non-finite value", 2: "joint-limit excursion", 3: "torque blow-up", 4: "out of memory"}


class _Params(ctypes.Structure):
    _fields_ = [
        ("n_steps", ctypes.c_long), ("substeps", ctypes.c_int), ("decimation", ctypes.c_int),
        ("n", ctypes.c_int), ("ns", ctypes.c_int), ("nse", ctypes.c_int), ("nd", ctypes.c_int),
        ("dt", ctypes.c_double),
        ("q_lo", ctypes.POINTER(ctypes.c_double)), ("q_hi", ctypes.POINTER(ctypes.c_double)),
        ("limit_margin", ctypes.c_double), ("check_limits", ctypes.c_int),
        ("tau_limit", ctypes.POINTER(ctypes.c_double)), ("blowup_torque", ctypes.c_double),
        ("resolution", ctypes.POINTER(ctypes.c_double)), ("noise_std", ctypes.c_double),
        ("noise_seed", ctypes.c_uint64), ("delay", ctypes.c_int),
    ]


class _Result(ctypes.Structure):
    _fields_ = [
        ("steps_done", ctypes.c_long), ("rows", ctypes.c_long), ("status", ctypes.c_int),
        ("joint", ctypes.c_int), ("value", ctypes.c_double), ("t_stop", ctypes.c_double),
    ]


@dataclass
class RunResult:
    """One closed-loop run. Arrays are per logged sample (SI units)."""

    controller: str
    t: np.ndarray          # (N,) s
    q: np.ndarray          # (N, n) rad
    dq: np.ndarray         # (N, n) rad/s
    dq_hat: np.ndarray     # (N, n) rad/s, the velocity the controller saw
    x: np.ndarray          # (N, 3) m, end-effector position
    xd: np.ndarray         # (N, 3) m, desired position
    e: np.ndarray          # (N, 6) m, rad: pose error xd - x
    tau: np.ndarray        # (N, n) N m
    diag: np.ndarray       # (N, 9): ‖Ŵ‖ M, B, g, f; ‖V̂‖ M, B, g, f; ‖r‖
    status: str
    t_stop: float
    detail: str
    s_final: np.ndarray
    wall_s: float
    meta: dict = field(default_factory=dict)
    s_log: np.ndarray | None = None
    """(N, ns) controller state at the logged instants, when requested (``log_state=True``)."""

    @property
    def diverged(self) -> bool:
        return self.status != "completed"

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k) for k in ("t", "q", "dq", "dq_hat", "x", "xd", "e", "tau", "diag", "s_final")}


def split_log(rows: np.ndarray, n: int) -> dict[str, np.ndarray]:
    """Columns of the C loop's log rows by name."""
    c = 0
    out = {}
    for name, width in (("t", 1), ("q", n), ("dq", n), ("dq_hat", n), ("x", 3), ("xd", 3), ("e", 6), ("tau", n),
                        ("diag", N_DIAG)):
        out[name] = rows[:, c] if width == 1 else rows[:, c:c + width]
        c += width
    return out


@dataclass(frozen=True)
class CompiledLoop:
    """A loaded library for one controller, ready to run from any initial state."""

    controller: str
    built: BuiltLibrary
    lib: ctypes.CDLL
    s0: np.ndarray
    se0: np.ndarray
    """Initial estimator state (at rest at the scenario's q0)."""
    resolution: np.ndarray
    """Encoder resolution per joint (rad); zeros when quantisation is off."""


def build_loop(model: SymbolicModel, scenario: Scenario, config: Config, controller: str) -> CompiledLoop:
    """Describe the plant, the controller and the observer; generate, build and load them."""
    period = 1.0 / config.simulation.control_rate
    h = period / config.simulation.substeps
    cf = ctl.controller_function(controller, model, scenario.circle, config)
    ef = estimator_function(model, config.sensing, period, scenario.q0)
    functions = [ef.function, cf.function, ctl.plant_step(model, h), ctl.observe(model, scenario.circle)]
    built = build_library(f"loop-{controller}-{ef.name}", functions, [LOOP_SOURCE])
    lib = load_library(built)
    lib.ospnn_simulate.restype = ctypes.c_int
    return CompiledLoop(controller, built, lib, cf.s0, ef.s0, quantisation_resolution(model, config.sensing))


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def run_loop(loop: CompiledLoop, model: SymbolicModel, config: Config, q0, dq0, duration: float, s0=None,
             log_state: bool = False) -> RunResult:
    """Run the compiled closed loop for ``duration`` seconds from (q0, dq0).

    ``log_state`` also records the controller state (∫e and the NN weights) at every logged
    instant in ``RunResult.s_log``.
    """
    sim = config.simulation
    d = model.description
    n = model.nv
    s0 = np.ascontiguousarray(loop.s0 if s0 is None else s0, dtype=float)
    n_steps = int(round(duration * sim.control_rate))
    max_rows = n_steps // sim.log_decimation + 1
    width = 1 + 3 * n + 12 + n + N_DIAG
    log = np.zeros((max_rows, width))
    s_final = np.zeros_like(s0)
    s_log = np.zeros((max_rows, s0.size)) if log_state else None
    lo, hi = np.ascontiguousarray(d.lower), np.ascontiguousarray(d.upper)
    tau_limit = np.ascontiguousarray(sim.torque_limit, dtype=float) if sim.torque_limit else None
    sensing = config.sensing
    resolution = np.ascontiguousarray(loop.resolution, dtype=float)
    se0 = np.ascontiguousarray(loop.se0, dtype=float)
    params = _Params(
        n_steps, sim.substeps, sim.log_decimation, n, s0.size, se0.size, N_DIAG, 1.0 / sim.control_rate,
        _ptr(lo), _ptr(hi), sim.joint_limit_margin, int(sim.stop_at_joint_limits),
        _ptr(tau_limit) if tau_limit is not None else None, sim.blowup_torque,
        _ptr(resolution) if np.any(resolution > 0) else None, sensing.noise_std, sensing.noise_seed,
        sensing.delay_samples,
    )
    result = _Result()
    q0 = np.ascontiguousarray(q0, dtype=float)
    dq0 = np.ascontiguousarray(dq0, dtype=float)
    t0 = time.perf_counter()
    loop.lib.ospnn_simulate(
        ctypes.byref(params), _ptr(q0), _ptr(dq0), _ptr(s0), _ptr(se0), _ptr(log), ctypes.c_long(max_rows),
        _ptr(s_final), _ptr(s_log) if log_state else None, ctypes.byref(result),
    )
    wall = time.perf_counter() - t0
    status = STATUS[result.status]
    detail = ""
    if result.status in (1, 2, 3):
        detail = (f"{status} at t = {result.t_stop:.4f} s: {d.joint_names[result.joint]} "
                  f"value {result.value:.6g}")
    cols = split_log(log[: result.rows], n)
    return RunResult(
        controller=loop.controller, status=status, t_stop=result.t_stop, detail=detail,
        s_final=s_final, wall_s=wall, meta={"library": str(loop.built.folder), "compiled": loop.built.compiled},
        s_log=s_log[: result.rows] if log_state else None, **cols,
    )


def simulate(model: SymbolicModel, scenario: Scenario, config: Config, controller: str, duration: float | None = None,
             log_state: bool = False) -> RunResult:
    """Build (or reuse) the controller's loop and run it over the configured duration."""
    if duration is None:
        duration = config.trajectory.nn_duration if controller == "nn" else config.trajectory.duration
    loop = build_loop(model, scenario, config, controller)
    with progress.step(f"simulating {controller} for {duration:g} s at {config.simulation.control_rate:g} Hz"):
        result = run_loop(loop, model, config, scenario.q0, scenario.dq0, duration, log_state=log_state)
    if result.diverged:
        progress.report(f"{controller} diverged: {result.detail}")
    return result
