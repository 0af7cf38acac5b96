"""Run the closed loop in compiled C: describe -> generate -> build -> load -> run.

Python calls the C loop once per run and receives numpy arrays; nothing in the per-step path
is Python. The generated C depends on the loop's structure alone
(:class:`~ospnn.codegen.layout.LoopStructure`); a configuration's values reach it as four
parameter vectors (:class:`LoopParameters`, filled by :func:`loop_parameters`), so one loaded
library serves every gain, trajectory, seed, sensing design and set of dynamic parameters of
its structure. :func:`build_loop` keeps loaded libraries in a process memo keyed by the
structure and counts what it described, compiled and reused (:func:`build_counts`).
"""

from __future__ import annotations

import ctypes
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ospnn.codegen import controllers as ctl
from ospnn.codegen.estimators import estimator_design, estimator_parametric, quantisation_resolution
from ospnn.codegen.layout import LoopStructure, ParameterLayout, ParametricFunction
from ospnn.codegen.pipeline import BuiltLibrary, CodegenError, build_library, load_library
from ospnn.core import progress
from ospnn.core.cache import cache_root, content_key
from ospnn.core.config import Config
from ospnn.core.errors import OspnnError, SizeError
from ospnn.core.limits import LOG_COPIES, MAX_CIRCLE_SAMPLES, MAX_HIDDEN, MAX_STEPS, byte_size, memory_budget
from ospnn.core.results import Result
from ospnn.sim.interface import HEADER_NAME, LOOP
from ospnn.sim.scenario import Scenario, plant_substeps
from ospnn.symbolic.friction import friction_values
from ospnn.symbolic.model import SymbolicModel
from ospnn.symbolic.dynamic_parameters import model_dynamic_parameters, plant_dynamic_parameters
from ospnn.symbolic.problem import N_DIAG, diag_width

LOOP_SOURCE = Path(__file__).with_name("loop.c")
STATUS = LOOP.status_text
"""Status code of the C loop -> its text (``"completed"``, ``"torque blow-up"``, ...)."""
FUNCTION_ORDER = ("est", "ctrl", "plant_step", "observe")
"""The loop's generated Functions, in the order of their parameter vectors."""


class LoopMismatchError(OspnnError, ValueError):
    """A run's configuration disagrees with the values its loop was built with."""


class ShortRunError(OspnnError, ValueError):
    """A run too short to mean anything: less than one control period (no step at all), or
    too few steps to log a sample after the initial one (the error figures need two)."""


def run_duration(config: Config, controller: str) -> tuple[float, str]:
    """The configured duration of ``controller``'s run and its key: ``(s, "trajectory.nn_duration")``
    for the NN controller, ``trajectory.duration`` for the others."""
    if controller == "nn":
        return config.trajectory.nn_duration, "trajectory.nn_duration"
    return config.trajectory.duration, "trajectory.duration"


def check_structure(config: Config, controller: str) -> None:
    """Refuse what would take for ever to build or to set up, whatever the run's length: NN
    networks of more than :data:`~ospnn.core.limits.MAX_HIDDEN` hidden nodes (the generated C
    grows with them), more than :data:`~ospnn.core.limits.MAX_CIRCLE_SAMPLES` circle points to
    check (one inverse kinematics each).

    Raises
    ------
    SizeError
        Naming the key, the value and the limit.
    """
    if controller == "nn" and max(config.controllers.nn.hidden) > MAX_HIDDEN:
        raise SizeError(f"controllers.nn.hidden = {list(config.controllers.nn.hidden)} exceeds the limit of "
                        f"{MAX_HIDDEN} hidden nodes a network (ospnn.core.limits.MAX_HIDDEN; the paper's use 10)")
    if config.trajectory.samples_checked > MAX_CIRCLE_SAMPLES:
        raise SizeError(f"trajectory.samples_checked = {config.trajectory.samples_checked} exceeds the limit of "
                        f"{MAX_CIRCLE_SAMPLES} (ospnn.core.limits.MAX_CIRCLE_SAMPLES; one inverse kinematics each)")


def check_run(config: Config, controller: str, duration: float | None = None, *, nv: int | None = None,
              log_state: bool = False) -> int:
    """Refuse a run that is too short to mean anything or too large to hold, before anything is
    built or allocated; return its control steps.

    Parameters
    ----------
    config, controller
        The run's configuration and controller (the NN's duration is ``trajectory.nn_duration``).
    duration
        The run's length (s); default the configured one (messages then name its key).
    nv
        The robot's joints: with it, the log (``nv`` columns per joint quantity, and the
        controller state with ``log_state``) is checked against the memory at hand.
    log_state
        Whether the controller state is logged too (:func:`run_loop`).

    Raises
    ------
    ShortRunError
        Fewer control steps than one (``duration`` below one control period) or than
        ``simulation.log_decimation`` (only the initial sample would be logged).
    SizeError
        What :func:`check_structure` refuses; more than :data:`~ospnn.core.limits.MAX_STEPS`
        plant steps; or a log (times
        :data:`~ospnn.core.limits.LOG_COPIES` for its working copies) larger than
        :func:`~ospnn.core.limits.memory_budget`.
    """
    sim = config.simulation
    if duration is None:
        duration, key = run_duration(config, controller)
    else:
        key = f"the {controller} run's duration"
    check_structure(config, controller)
    steps_f = duration * sim.control_rate
    at = f"at simulation.control_rate = {sim.control_rate:g} Hz"
    if steps_f * sim.substeps > MAX_STEPS:
        raise SizeError(f"{key} = {duration:g} s {at} is {steps_f:.3g} control steps of simulation.substeps = "
                        f"{sim.substeps} plant steps each, more than the limit of {MAX_STEPS:.0e} plant steps "
                        "(ospnn.core.limits.MAX_STEPS)")
    steps = int(round(steps_f))
    if steps < 1:
        raise ShortRunError(f"{key} = {duration:g} s is shorter than one control period ({1 / sim.control_rate:g} s "
                            f"{at}): the run would simulate nothing")
    if steps < sim.log_decimation:
        raise ShortRunError(f"{key} = {duration:g} s is {steps} control steps, fewer than simulation.log_decimation "
                            f"= {sim.log_decimation}: only the initial sample would be logged, and the error figures "
                            "need two (run longer or log more often)")
    if nv is not None:
        rows = steps // sim.log_decimation + 1
        width = LOOP.log_width(nv, diag_width(LoopStructure.of(config, controller).hidden))
        if log_state:
            width += ctl.controller_initial_state(controller, nv, config).size
        need = rows * width * 8 * LOG_COPIES
        budget = memory_budget()
        if need > budget:
            raise SizeError(f"{key} = {duration:g} s logs {rows} rows of {width} numbers (about {byte_size(need)} with its "
                            f"working copies), more than the limit of half the available memory ({byte_size(budget)} of "
                            f"{byte_size(2 * budget)}): run shorter or raise simulation.log_decimation (now "
                            f"{sim.log_decimation})")
    return steps


@dataclass
class RunResult:
    """One closed-loop run. Arrays are per logged sample (SI units)."""

    controller: str
    """The controller's id (``id``, ``pdg``, ``nn``, or ``zero`` for the zero-torque loop)."""
    t: np.ndarray
    """(N,) time (s)."""
    q: np.ndarray
    """(N, n) joint positions (rad)."""
    dq: np.ndarray
    """(N, n) joint velocities (rad/s)."""
    dq_hat: np.ndarray
    """(N, n) the velocity the controller saw (rad/s): the estimator's output."""
    x: np.ndarray
    """(N, 3) end-effector position (m)."""
    xd: np.ndarray
    """(N, 3) desired position (m)."""
    e: np.ndarray
    """(N, 6) pose error xd − x (m, then rad: the rotation vector)."""
    tau: np.ndarray
    """(N, n) applied joint torques (N m)."""
    diag: np.ndarray
    """(N, nd) diagnostics: ‖Ŵ‖ of the M, B, g, f networks, ‖V̂‖ of the same, ‖r‖ (zero for the
    controllers without them), then the NN's hidden layers σ̂ (nd = 9 + Σk; :attr:`hidden_layers`)."""
    status: str
    """Why the loop stopped: ``"completed"``, ``"torque blow-up"``, ``"non-finite value"``,
    ``"joint-limit excursion"``."""
    t_stop: float
    """Time at which the loop stopped (s)."""
    detail: str
    """The stop's detail (the joint and the value), empty for a completed run."""
    s_final: np.ndarray
    """The controller's state at the end (integral, NN weights)."""
    wall_s: float
    """Wall-clock time of the run (s)."""
    meta: dict = field(default_factory=dict)
    """The library's build folder, whether it was compiled for this run, whether it is baked."""
    s_log: np.ndarray | None = None
    """(N, ns) controller state at the logged instants, when requested (``log_state=True``)."""
    hidden_layers: tuple[int, ...] = ()
    """The NN's hidden-layer sizes, whose σ̂ ``diag`` holds after its named columns
    (:func:`~ospnn.symbolic.problem.hidden_layer_columns`); empty for the other controllers."""

    @property
    def diverged(self) -> bool:
        """Whether the loop stopped before the end (any status but ``"completed"``)."""
        return self.status != "completed"

    def arrays(self) -> dict[str, np.ndarray]:
        """The logged arrays and the final controller state by name (what ``npz`` files hold)."""
        return {k: getattr(self, k) for k in ("t", "q", "dq", "dq_hat", "x", "xd", "e", "tau", "diag", "s_final")}


def split_log(rows: np.ndarray, n: int, nd: int = N_DIAG) -> dict[str, np.ndarray]:
    """Columns of the C loop's log rows (N, width) by name, as :data:`ospnn.sim.interface.LOOP` lays them
    out for ``n`` joints and a ``diag`` of ``nd`` numbers (:func:`~ospnn.symbolic.problem.diag_width`)."""
    return LOOP.split(rows, n, nd)


@dataclass(frozen=True)
class LoopFunctions:
    """The four Functions of one loop structure, each with its parameter layout."""

    est: ParametricFunction
    ctrl: ParametricFunction
    plant_step: ParametricFunction
    observe: ParametricFunction

    def all(self) -> tuple[ParametricFunction, ...]:
        """In :data:`FUNCTION_ORDER`."""
        return self.est, self.ctrl, self.plant_step, self.observe

    def layouts(self) -> dict[str, ParameterLayout]:
        """``{Function name: its parameter layout}``."""
        return {name: f.layout for name, f in zip(FUNCTION_ORDER, self.all())}


@dataclass(frozen=True)
class LoopParameters(Result):
    """One configuration's run-time values for a loop: a parameter vector per Function.

    ``period`` and ``substeps`` are recorded so that a run with another control rate or
    substep count is refused (h = period / substeps and the NN's and estimators' period
    are inside the vectors).
    """

    est: np.ndarray
    """est's vector, shape (est layout size,)."""
    ctrl: np.ndarray
    """ctrl's vector: gains, trajectory, π_model (id, pdg) or the Euler step (nn)."""
    plant_step: np.ndarray
    """plant_step's vector: RK4 step h (s), friction values, π_plant."""
    observe: np.ndarray
    """observe's vector: the trajectory."""
    period: float
    """Control period the vectors were filled for (s)."""
    substeps: int
    """RK4 steps per control period the vectors were filled for."""

    def vectors(self) -> tuple[np.ndarray, ...]:
        """In :data:`FUNCTION_ORDER`."""
        return self.est, self.ctrl, self.plant_step, self.observe

    def digest(self) -> str:
        """Content hash of the numbers (keys the baked build)."""
        return content_key("loop-parameters", [v.tolist() for v in self.vectors()], self.period, self.substeps)


@dataclass(frozen=True)
class CompiledLoop:
    """A loaded library for one controller, ready to run from any initial state."""

    controller: str
    built: BuiltLibrary
    lib: ctypes.CDLL
    s0: np.ndarray
    """Initial controller state (the NN's seeded weights)."""
    se0: np.ndarray
    """Initial estimator state (at rest at the scenario's q0)."""
    resolution: np.ndarray
    """Encoder resolution per joint (rad); zeros when quantisation is off."""
    parameters: LoopParameters
    """The parameter vectors ``run_loop`` passes to the Functions."""
    functions: LoopFunctions | None = None
    """The parametric Functions the library was generated from (None for a hand-built library)."""
    structure: LoopStructure | None = None
    baked: bool = False
    """True when the parameters are constants in the C (the parameter inputs are then unused)."""

    @property
    def diag_size(self) -> int:
        """Numbers in the controller's ``diag`` (its log column): :func:`~ospnn.symbolic.problem.diag_width`
        of the structure (:data:`~ospnn.symbolic.problem.N_DIAG` for a hand-built library)."""
        return N_DIAG if self.structure is None else diag_width(self.structure.hidden)


@dataclass(frozen=True)
class BuildCounts(Result):
    """What :func:`build_loop` did in this process so far."""

    described: int
    """Loops whose Functions were built and handed to the codegen pipeline (process memo misses)."""
    compiled: int
    """Of those, the ones gcc compiled (the rest were found in the codegen cache)."""
    reused: int
    """build_loop calls served by the process memo: nothing generated, nothing compiled."""



_MEMO: dict[tuple, tuple[BuiltLibrary, ctypes.CDLL, LoopFunctions]] = {}
_COUNTS = {"described": 0, "compiled": 0, "reused": 0}


def build_counts() -> BuildCounts:
    """Loops described, compiled and reused by :func:`build_loop` in this process."""
    return BuildCounts(**_COUNTS)


def clear_loop_memo() -> None:
    """Forget the loaded loops (the next :func:`build_loop` of each structure describes it again
    and finds it in the codegen cache, as a new process would)."""
    _MEMO.clear()


def loop_functions(model: SymbolicModel, structure: LoopStructure) -> LoopFunctions:
    """The four parametric Functions of ``structure``: nothing of a configuration's values inside."""
    return LoopFunctions(
        est=estimator_parametric(model, structure.estimator, structure.lpf_order),
        ctrl=ctl.controller_function(model, structure),
        plant_step=ctl.plant_step(model, structure),
        observe=ctl.observe(model, structure),
    )


def dynamic_parameters(model: SymbolicModel, config: Config) -> tuple[np.ndarray, np.ndarray]:
    """(π_plant, π_model) of ``config``: the plant's (with any payload) and the model's (with
    any model error), each 10 per body then the armature."""
    d = model.description
    return (np.asarray(plant_dynamic_parameters(d, config), dtype=float),
            np.asarray(model_dynamic_parameters(d, config), dtype=float))


def loop_parameters(model: SymbolicModel, scenario: Scenario, config: Config, controller: str,
                    functions: LoopFunctions | None = None) -> tuple[LoopParameters, np.ndarray, np.ndarray]:
    """The parameter vectors of ``controller``'s loop under ``config``, with the initial
    controller and estimator states: ``(LoopParameters, s0, se0)``.

    ``functions`` (default: built here) supplies the layouts the numbers are packed into.
    """
    structure = LoopStructure.of(config, controller)
    functions = functions or loop_functions(model, structure)
    sim = config.simulation
    period = 1.0 / sim.control_rate
    pi_plant, pi_model = dynamic_parameters(model, config)
    design = estimator_design(model, config.sensing, period, scenario.q0, pi_model)
    friction = friction_values(model.description.friction, config.friction)
    substeps = plant_substeps(scenario, config)
    values = (
        design.values,
        ctl.controller_values(controller, config, scenario.circle, pi_model),
        ctl.plant_values(structure, config, friction, pi_plant, substeps),
        ctl.observe_values(scenario.circle),
    )
    vectors = [f.layout.pack(v) for f, v in zip(functions.all(), values)]
    params = LoopParameters(*vectors, period=period, substeps=substeps)
    return params, ctl.controller_initial_state(controller, model.nv, config), design.s0


def build_loop(model: SymbolicModel, scenario: Scenario, config: Config, controller: str,
               baked: bool = False) -> CompiledLoop:
    """The compiled loop of ``controller`` with ``config``'s values as its parameter vectors.

    The generated C depends on the loop's structure alone (:class:`LoopStructure`): a loop
    already loaded in this process for the same robot and structure is reused as it is, and a
    new process finds it in the codegen cache, so changing a gain, the trajectory, a seed, the
    sensing design or the dynamic parameters compiles nothing (:func:`build_counts`).

    ``baked=True`` builds the same loop with this configuration's values folded into the C as
    constants (the parameter inputs are then unused); it is keyed by the values too, so each
    design compiles once. It measures what the parameter inputs cost.
    """
    structure = LoopStructure.of(config, controller)
    d = model.description
    # the reduced model (locked joints) and the task rows are part of what the loop computes
    robot = content_key("loop-robot", d.urdf_text, d.frame, d.nv, list(d.locked_joints), d.task)
    key = (str(cache_root()), robot, structure)
    memo = _MEMO.get(key)
    functions = memo[2] if memo else loop_functions(model, structure)
    params, s0, se0 = loop_parameters(model, scenario, config, controller, functions)
    if baked:
        key = (*key, "baked", params.digest())
        memo = _MEMO.get(key)
    if memo is None:
        generated = [f.baked(v) if baked else f.function for f, v in zip(functions.all(), params.vectors())]
        nd = diag_width(structure.hidden)
        _check_log_widths(generated[FUNCTION_ORDER.index("observe")], generated[FUNCTION_ORDER.index("ctrl")],
                          model.nv, nd)
        name = f"loop-{controller}-{structure.estimator}" + ("-baked" if baked else "")
        built = build_library(name, generated, [LOOP_SOURCE, (HEADER_NAME, LOOP.header())])
        lib = load_loop_library(built, model.nv, nd)
        _MEMO[key] = (built, lib, functions)
        _COUNTS["described"] += 1
        _COUNTS["compiled"] += int(built.compiled)
    else:
        built, lib, functions = memo
        built = replace(built, compiled=False)  # ``compiled`` says what this call did
        _COUNTS["reused"] += 1
    return CompiledLoop(controller, built, lib, s0, se0, quantisation_resolution(model, config.sensing), params,
                        functions, structure, baked)


def load_loop_library(built: BuiltLibrary, n: int, nd: int = N_DIAG) -> ctypes.CDLL:
    """Open a built loop, refuse it unless its C interface is :data:`LOOP` (for ``n`` joints and a
    ``diag`` of ``nd`` numbers), and declare ``ospnn_simulate``'s signature to ctypes.

    Raises
    ------
    CodegenError
        The library cannot be loaded or was compiled with another interface.
    """
    lib = load_library(built)
    LOOP.check(lib, str(built.library), n, nd)
    dp = ctypes.POINTER(ctypes.c_double)
    lib.ospnn_simulate.argtypes = [ctypes.POINTER(LOOP.params_type), dp, dp, dp, dp, dp, ctypes.c_long, dp, dp,
                                   ctypes.POINTER(LOOP.result_type)]
    lib.ospnn_simulate.restype = ctypes.c_int
    return lib


def _check_log_widths(observe, ctrl, n: int, nd: int) -> None:
    """The C loop writes observe's outputs and ctrl's ``diag`` straight into log columns of the
    same names: their sizes must be the columns' widths (``nd``: the structure's ``diag``)."""
    widths = {c.name: c.size(n, nd) for c in LOOP.log}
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
    lp = loop.parameters
    if lp.period != 1.0 / sim.control_rate or lp.substeps < sim.substeps:
        raise LoopMismatchError(
            f"the {loop.controller} loop was built for simulation.control_rate = {1.0 / lp.period:g} Hz and "
            f"{lp.substeps} RK4 steps per period; this run's configuration has {sim.control_rate:g} Hz and "
            f"simulation.substeps = {sim.substeps}: build_loop with the run's configuration")
    vectors = [np.ascontiguousarray(v, dtype=float) for v in lp.vectors()]
    if loop.functions is not None:  # the C reads as many numbers as the layout says
        for name, f, v in zip(FUNCTION_ORDER, loop.functions.all(), vectors):
            if v.shape != (f.layout.size,):
                raise LoopMismatchError(f"{name}'s parameter vector has shape {v.shape}; its layout needs "
                                        f"({f.layout.size},)")
    s0 = np.ascontiguousarray(loop.s0 if s0 is None else s0, dtype=float)
    if duration * sim.control_rate * sim.substeps > MAX_STEPS:  # before numpy allocates the log or ctypes overflows
        raise SizeError(f"duration = {duration:g} s is more than {MAX_STEPS:.0e} plant steps at "
                        f"simulation.control_rate = {sim.control_rate:g} Hz, simulation.substeps = {sim.substeps} "
                        "(ospnn.core.limits.MAX_STEPS)")
    n_steps = int(round(duration * sim.control_rate))
    max_rows = n_steps // sim.log_decimation + 1
    nd = loop.diag_size
    log = np.zeros((max_rows, LOOP.log_width(n, nd)))
    s_final = np.zeros_like(s0)
    s_log = np.zeros((max_rows, s0.size)) if log_state else None
    lo, hi = np.ascontiguousarray(d.lower), np.ascontiguousarray(d.upper)
    tau_limit = np.ascontiguousarray(sim.torque_limit, dtype=float) if sim.torque_limit else None
    if tau_limit is not None and tau_limit.shape != (n,):
        raise LoopMismatchError(f"simulation.torque_limit has {tau_limit.size} values, the robot {n} joints "
                                f"({', '.join(d.joint_names)}): give one per joint")
    sensing = config.sensing
    resolution = np.ascontiguousarray(loop.resolution, dtype=float)
    se0 = np.ascontiguousarray(loop.se0, dtype=float)
    params = LOOP.params_type(
        n_steps=n_steps, substeps=lp.substeps, decimation=sim.log_decimation, n=n, ns=s0.size, nse=se0.size,
        nd=nd, dt=1.0 / sim.control_rate, q_lo=_ptr(lo), q_hi=_ptr(hi), limit_margin=sim.joint_limit_margin,
        check_limits=int(sim.stop_at_joint_limits), tau_limit=_ptr(tau_limit) if tau_limit is not None else None,
        blowup_torque=sim.blowup_torque, resolution=_ptr(resolution) if np.any(resolution > 0) else None,
        noise_std=sensing.noise_std, noise_seed=sensing.noise_seed, delay=sensing.delay_samples,
        **{f"p_{name}": _ptr(v) for name, v in zip(("est", "ctrl", "plant", "observe"), vectors)},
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
    cols = split_log(log[: result.rows], n, nd)
    return RunResult(
        controller=loop.controller, status=status, t_stop=result.t_stop, detail=detail,
        s_final=s_final, wall_s=wall,
        meta={"library": str(loop.built.folder), "compiled": loop.built.compiled, "baked": loop.baked},
        s_log=s_log[: result.rows] if log_state else None,
        hidden_layers=tuple(loop.structure.hidden) if loop.structure is not None else (), **cols,
    )


def simulate(model: SymbolicModel, scenario: Scenario, config: Config, controller: str, duration: float | None = None,
             log_state: bool = False) -> RunResult:
    """Build (or reuse) the controller's loop and run it over ``duration`` (default the configured one).

    Raises
    ------
    ShortRunError, SizeError
        The run is too short to mean anything or too large to hold (:func:`check_run`), refused
        before the loop is built.
    """
    check_run(config, controller, duration, nv=model.nv, log_state=log_state)
    if duration is None:
        duration = run_duration(config, controller)[0]
    loop = build_loop(model, scenario, config, controller)
    with progress.step(f"simulating {controller} for {duration:g} s at {config.simulation.control_rate:g} Hz"):
        result = run_loop(loop, model, config, scenario.q0, scenario.dq0, duration, log_state=log_state)
    if result.diverged:
        progress.report(f"{controller} diverged: {result.detail}")
    return result
