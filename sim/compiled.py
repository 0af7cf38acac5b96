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
from ospnn.codegen.pipeline import BuiltLibrary, CodegenError, build_library, load_library
from ospnn.core import progress
from ospnn.core.config import Config
from ospnn.sim.interface import HEADER_NAME, LOOP
from ospnn.sim.scenario import Scenario
from ospnn.symbolic.problem import N_DIAG
from ospnn.symbolic.model import SymbolicModel

LOOP_SOURCE = Path(__file__).with_name("loop.c")
STATUS = LOOP.status_text
"""Status code of the C loop -> its text (``"completed"``, ``"torque blow-up"``, ...)."""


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
    """Columns of the C loop's log rows (N, width) by name, as :data:`ospnn.sim.interface.LOOP` lays them out."""
    return LOOP.split(rows, n, N_DIAG)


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
    observe = ctl.observe(model, scenario.circle)
    functions = [ef.function, cf.function, ctl.plant_step(model, h), observe]
    _check_log_widths(observe, cf.function, model.nv)
    built = build_library(f"loop-{controller}-{ef.name}", functions, [LOOP_SOURCE, (HEADER_NAME, LOOP.header())])
    lib = load_loop_library(built, model.nv)
    return CompiledLoop(controller, built, lib, cf.s0, ef.s0, quantisation_resolution(model, config.sensing))


def load_loop_library(built: BuiltLibrary, n: int) -> ctypes.CDLL:
    """Open a built loop, refuse it unless its C interface is :data:`LOOP` (for ``n`` joints),
    and declare ``ospnn_simulate``'s signature to ctypes.

    Raises
    ------
    CodegenError
        The library cannot be loaded or was compiled with another interface.
    """
    lib = load_library(built)
    LOOP.check(lib, str(built.library), n, N_DIAG)
    dp = ctypes.POINTER(ctypes.c_double)
    lib.ospnn_simulate.argtypes = [ctypes.POINTER(LOOP.params_type), dp, dp, dp, dp, dp, ctypes.c_long, dp, dp,
                                   ctypes.POINTER(LOOP.result_type)]
    lib.ospnn_simulate.restype = ctypes.c_int
    return lib


def _check_log_widths(observe, ctrl, n: int) -> None:
    """The C loop writes observe's outputs and ctrl's ``diag`` straight into log columns of the
    same names: their sizes must be the columns' widths."""
    widths = {c.name: c.size(n, N_DIAG) for c in LOOP.log}
    outputs = [(observe, observe.name_out(i), observe.numel_out(i)) for i in range(observe.n_out())]
    outputs.append((ctrl, "diag", ctrl.numel_out(ctrl.index_out("diag"))))
    for f, name, size in outputs:
        if widths.get(name) != size:
            raise CodegenError(f"{f.name()} output {name!r} has {size} numbers; the log column "
                               f"{name!r} of sim/interface.py is {widths.get(name)} wide")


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
    log = np.zeros((max_rows, LOOP.log_width(n, N_DIAG)))
    s_final = np.zeros_like(s0)
    s_log = np.zeros((max_rows, s0.size)) if log_state else None
    lo, hi = np.ascontiguousarray(d.lower), np.ascontiguousarray(d.upper)
    tau_limit = np.ascontiguousarray(sim.torque_limit, dtype=float) if sim.torque_limit else None
    sensing = config.sensing
    resolution = np.ascontiguousarray(loop.resolution, dtype=float)
    se0 = np.ascontiguousarray(loop.se0, dtype=float)
    params = LOOP.params_type(
        n_steps=n_steps, substeps=sim.substeps, decimation=sim.log_decimation, n=n, ns=s0.size, nse=se0.size,
        nd=N_DIAG, dt=1.0 / sim.control_rate, q_lo=_ptr(lo), q_hi=_ptr(hi), limit_margin=sim.joint_limit_margin,
        check_limits=int(sim.stop_at_joint_limits), tau_limit=_ptr(tau_limit) if tau_limit is not None else None,
        blowup_torque=sim.blowup_torque, resolution=_ptr(resolution) if np.any(resolution > 0) else None,
        noise_std=sensing.noise_std, noise_seed=sensing.noise_seed, delay=sensing.delay_samples,
    )
    result = LOOP.result_type()
    q0 = np.ascontiguousarray(q0, dtype=float)
    dq0 = np.ascontiguousarray(dq0, dtype=float)
    t0 = time.perf_counter()
    loop.lib.ospnn_simulate(
        ctypes.byref(params), _ptr(q0), _ptr(dq0), _ptr(s0), _ptr(se0), _ptr(log), max_rows,
        _ptr(s_final), _ptr(s_log) if log_state else None, ctypes.byref(result),
    )
    wall = time.perf_counter() - t0
    status = STATUS[result.status]
    detail = ""
    if LOOP.statuses[result.status].names_joint:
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
