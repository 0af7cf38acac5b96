"""``ospnn bench``: the compiled loop against the Python reference and a peer, measured side by side.

In one process and one run:

* the plant alone (the zero-torque loop, per RK4 step) and the compiled closed loop of each
  controller (µs per control period, real-time factor), each with run-time parameters (the
  default build) and "baked" (``build_loop(..., baked=True)``: the same loop with this
  configuration's values as constants), measured interleaved (ABAB..., best of 15 rounds)
  so that drift on the machine affects both alike; the ratio is the cost of parameters, with
  the SX instruction counts of the nominal and parametric Functions to say which terms grow;
* the loops compiled when only one value changes (a gain, the trajectory, the NN seed, a
  payload), counted from the codegen build folders;
* the pure-Python reference loop of each controller on the same scenario over a shorter
  horizon, and the ratios;
* MuJoCo as a peer (:mod:`ospnn.sim.peers`, optional): the same URDF and the same
  inverse-dynamics controller in Python on MuJoCo's quantities, against ospnn's ``id`` loop;
* the exported step (``ospnn export``, :mod:`ospnn.sim.export`) of each controller with the
  configuration's estimator: p50, p99 and max (µs) over 10⁶ steps of its replay, timed one by one
  by the package's own ``example/bench``, its library's .text bytes and its context's bytes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from ospnn.codegen.export import ExportSpec
from ospnn.core import progress
from ospnn.core.config import Config
from ospnn.core.results import Result, to_data
from ospnn.sim import peers
from ospnn.sim.compiled import CompiledLoop, build_loop, run_loop
from ospnn.sim.export import cached_package, time_steps
from ospnn.sim.reference import reference_run
from ospnn.sim.gains import resolve_gains
from ospnn.sim.scenario import ScenarioError, make_scenario
from ospnn.sim.sweep import SweepBenchmark, benchmark_sweep
from ospnn.sim.tune.benchmark import TuneBenchmark, benchmark_tune, format_tune_benchmark
from ospnn.symbolic.model import SymbolicModel, load_model
from ospnn.symbolic.problem import CONTROLLERS

COMPILED_SECONDS = 10.0  # simulated seconds per compiled measurement
REFERENCE_SECONDS = 0.5  # simulated seconds per Python reference measurement
SWEEP_RUNS = 40  # runs of the sweep benchmark
SWEEP_NN_SECONDS = 20.0  # simulated seconds per sweep run
TUNE_TRIALS = 6  # trials per controller of the tuning benchmark
TUNE_SECONDS = 20.0  # simulated seconds per tuning run (the shipped spec's)
PEER_SECONDS = 4.0  # simulated seconds per MuJoCo peer measurement (the ramp and most of a revolution)
RATIO_TARGET = 1.2
"""Target of parameterised / baked wall time per control period, every controller."""
PLANT_RATIO_TARGET = 1.5
"""Target of parameterised / baked wall time per RK4 step of the plant alone."""
ROUNDS_PER_REPEAT = 5
"""Interleaved rounds (A B, A B, ...) of the parameterised and baked loops per repeat: on a
shared machine the best of 3 rounds still moves a ratio by 0.2-0.4; the best of 15 by a few %."""
EXPORT_STEPS = 1_000_000
"""Steps of each exported controller's replay (the samples of its package, in a loop)."""
EXPORT_P99_TARGET_US = 15.0
"""Target of the NN's exported step, p99 (µs): a hundredth of the 1 ms period."""
CHANGES = ("gain", "trajectory", "seed", "payload")
"""The values :attr:`BenchFigures.compiles_after_change` changes, one at a time."""


class BenchDiverged(RuntimeError):
    """A benchmarked run diverged: its timing would measure a shorter run than asked."""


@dataclass(frozen=True)
class ControllerBench(Result):
    """One controller's measured cost per control step."""

    compiled_us_per_step: float
    """Wall time of the compiled closed loop per control period (µs), best of the interleaved rounds."""
    compiled_real_time_factor: float
    """Simulated seconds per wall-clock second of the compiled loop (dimensionless)."""
    python_us_per_step: float
    """Wall time of the pure-Python reference loop per control period (µs)."""
    python_real_time_factor: float
    """Simulated seconds per wall-clock second of the Python reference (dimensionless)."""
    speedup: float
    """python_us_per_step / compiled_us_per_step (dimensionless)."""


@dataclass(frozen=True)
class ParameterisedBench(Result):
    """One loop with run-time parameters against its baked twin, measured interleaved."""

    us_per_period: float
    """Wall time per control period of the loop with run-time parameters (µs), best of the interleaved rounds."""
    baked_us_per_period: float
    """The same for the baked loop, this configuration's values as constants in the C (µs)."""
    ratio_to_baked: float
    """us_per_period / baked_us_per_period (dimensionless); target ≤ :data:`RATIO_TARGET`."""


@dataclass(frozen=True)
class InstructionGrowth(Result):
    """SX instruction counts of one term in its nominal (or baked) and its parametric form."""

    nominal: int
    """Instructions with the values as constants: today's Function (``M``), or the loop's baked one."""
    parametric: int
    """Instructions with the parameters as inputs (``M_p``, or the loop's Function with ``p``)."""
    ratio: float
    """parametric / nominal (dimensionless)."""

    @classmethod
    def of(cls, nominal: int, parametric: int) -> InstructionGrowth:
        return cls(int(nominal), int(parametric), parametric / nominal if nominal else float("inf"))


@dataclass(frozen=True)
class CompilesAfterChange(Result):
    """Loops compiled when only one value changes (target 0 each).

    Each count is over the benchmarked loops (the zero-torque plant and every controller of
    :data:`CONTROLLERS`, each with run-time parameters): the loops whose
    codegen build folder under the changed configuration differs from the unchanged one's.
    A differing folder is a gcc run on a cold cache (a warm cache may already hold it), so the
    count does not depend on what earlier runs left in the cache.
    """

    gain: int
    """After ``controllers.nn.kappa`` changes (0.03 -> 0.031 by default)."""
    trajectory: int
    """After ``trajectory.radius`` changes (0.1 -> 0.11 m by default)."""
    seed: int
    """After ``controllers.nn.seed`` changes (the NN's initial weights)."""
    payload: int
    """After ``plant.payload.mass`` changes (0 -> 1 kg by default)."""


@dataclass(frozen=True)
class MujocoPeerBench(Result):
    """MuJoCo running the same inverse-dynamics loop (:func:`ospnn.sim.peers.run_mujoco`) against ospnn's
    ``id`` loop, or why it did not run. The JSON has the same keys either way (null figures when not measured)."""

    status: str
    """``"measured"``, ``"not installed"`` (``pip install 'ospnn[peers]'``) or ``"failed"``."""
    detail: str = ""
    """Why it was not measured (empty when measured)."""
    us_per_period: float | None = None
    """MuJoCo's wall time per control period (µs): the Python controller on MuJoCo's quantities and
    ``substeps`` RK4 steps, best of the repeats."""
    ospnn_us_per_period: float | None = None
    """ospnn's compiled ``id`` loop with run-time parameters, same circle, same run (µs)."""
    speedup: float | None = None
    """us_per_period / ospnn_us_per_period: how many times faster ospnn's loop is (dimensionless)."""
    max_position_error_mm: float | None = None
    """The peer's largest end-effector position error over its run (mm): it tracks the circle."""
    seconds_simulated: float | None = None
    """Simulated time of each peer run (s)."""
    mass_matrix_rel_difference: float | None = None
    """max |M_mujoco − M| / max |M| at q0 (dimensionless): MuJoCo's balanced inertias against the published ones."""
    version: str | None = None
    """MuJoCo's version."""
    note: str = peers.MUJOCO_NOTE

    @property
    def measured(self) -> bool:
        return self.status == "measured"


@dataclass(frozen=True)
class ExportStepBench(Result):
    """One controller's exported step (``ospnn export``), timed by its package's ``example/bench``."""

    p50_us: float
    """Median wall time of one step (µs), each step timed alone (clock_gettime)."""
    p99_us: float
    """99th percentile (µs)."""
    max_us: float
    """Longest step (µs): includes the machine's interruptions."""
    text_bytes: int
    """Bytes of the .text sections of the package's static library."""
    context_bytes: int
    """sizeof the context struct (bytes): the controller's state and work arrays (the step's own stack
    frame aside: fixed, about 1.3 kB for nn at -O2 on x86-64 by gcc -fstack-usage)."""


@dataclass(frozen=True)
class ExportBench(Result):
    """The exported step of every controller with the configuration's estimator, double, builtin reference."""

    estimator: str
    steps: int
    """Steps timed per controller (the replay's samples in a loop, the context reset at each wrap)."""
    p99_target_us: float
    """Target of the NN's p99 (µs): :data:`EXPORT_P99_TARGET_US`."""
    controllers: Mapping[str, ExportStepBench]


def export_bench(config: Config, steps: int = EXPORT_STEPS) -> ExportBench:
    """Build (or find in the cache) each controller's package and time its step over ``steps`` replay steps."""
    figures = {}
    for c in CONTROLLERS:
        spec = ExportSpec(c, config.sensing.estimator)
        built = cached_package(config, spec)
        with progress.step(f"benchmarking the exported step of {c}: {steps} steps of its replay"):
            t = time_steps(built, steps)
        if t.errors:
            raise BenchDiverged(f"benchmark replay of the exported {c} returned an error status in {t.errors} steps")
        figures[c] = ExportStepBench(t.p50_us, t.p99_us, t.max_us, t.text_bytes, t.context_bytes)
    return ExportBench(config.sensing.estimator, steps, EXPORT_P99_TARGET_US, figures)


@dataclass(frozen=True)
class BenchFigures(Result):
    """The figures of ``ospnn bench`` (``ospnn bench --json`` prints :meth:`to_dict`)."""

    control_rate_hz: float
    """Control rate of the measured loops (Hz)."""
    substeps: int
    """RK4 steps of the plant per control period."""
    compiled_seconds_simulated: float
    """Simulated time of each compiled measurement (s)."""
    compiled_rounds: int
    """Rounds of each compiled measurement, interleaved with the baked twin; the figures are the best."""
    reference_seconds_simulated: float
    """Simulated time of each Python reference measurement (s)."""
    controllers: Mapping[str, ControllerBench]
    """Per controller id, in :data:`ospnn.symbolic.problem.CONTROLLERS` order (the compiled figures are
    the loops with run-time parameters, the default build)."""
    plant_rk4_step_us: float
    """Wall time of one RK4 step of the plant alone, the zero-torque loop with run-time parameters (µs)."""
    plant_rk4_step_us_baked: float
    """The same for the baked zero-torque loop (µs), measured interleaved with it."""
    plant_rk4_ratio_to_baked: float
    """plant_rk4_step_us / plant_rk4_step_us_baked (dimensionless); target ≤ :data:`PLANT_RATIO_TARGET`."""
    parameterised: Mapping[str, ParameterisedBench]
    """Per controller id: the loop with run-time parameters against the baked one."""
    instructions: Mapping[str, InstructionGrowth]
    """SX instruction counts, nominal against parametric: the model's terms (``M`` vs ``M_p``, ..., ``aba``,
    ``Mx``, ``Bx``, ``gx``) and the loops' Functions (``ctrl_<id>`` and ``plant_step``, baked vs with ``p``)."""
    compiles_after_change: CompilesAfterChange
    changes: Mapping[str, str]
    """What each entry of ``compiles_after_change`` changed: ``"<dotted key> <before> -> <after>"``."""
    peers: Mapping[str, MujocoPeerBench]
    """``{"mujoco": ...}``: measured, or why not."""
    sweep: SweepBenchmark
    """One 40-run sweep (:func:`ospnn.sim.sweep.benchmark_sweep`) on 1 worker and on one per core."""
    tune: TuneBenchmark
    """One small equal-budget tuning (:func:`ospnn.sim.tune.benchmark.benchmark_tune`) on 1 worker and on one per core."""
    export: ExportBench
    """The exported step of each controller (``ospnn export``)."""

    def missed_targets(self) -> list[str]:
        """The ratios above their targets, each as ``"<what> <ratio> > <target>"`` (empty: all met)."""
        out = [f"{c} {m.ratio_to_baked:.2f} > {RATIO_TARGET:g}"
               for c, m in self.parameterised.items() if m.ratio_to_baked > RATIO_TARGET]
        if self.plant_rk4_ratio_to_baked > PLANT_RATIO_TARGET:
            out.append(f"plant RK4 step {self.plant_rk4_ratio_to_baked:.2f} > {PLANT_RATIO_TARGET:g}")
        nn = self.export.controllers.get("nn")
        if nn is not None and nn.p99_us > self.export.p99_target_us:
            out.append(f"exported nn step p99 {nn.p99_us:.2f} µs > {self.export.p99_target_us:g} µs")
        return out


def _compiles_after_change(model: SymbolicModel, config: Config, base: Mapping[str, CompiledLoop]
                           ) -> tuple[CompilesAfterChange, dict[str, str]]:
    """Build every controller's loop under each one-value change; count the build folders that differ from ``base``'s."""
    nn = config.controllers.nn
    radius = config.trajectory.radius
    kappa = nn.kappa * 31 / 30  # 0.03 -> 0.031, the example
    mass = config.plant.payload.mass + 1.0
    variants = {
        "gain": (f"controllers.nn.kappa {nn.kappa:g} -> {kappa:g}",
                 {"controllers": {"nn": {"kappa": kappa}}}),
        "trajectory": (f"trajectory.radius {radius:g} -> {radius * 1.1:g} m",
                       {"trajectory": {"radius": radius * 1.1}}),
        "seed": (f"controllers.nn.seed {nn.seed} -> {nn.seed + 1}", {"controllers": {"nn": {"seed": nn.seed + 1}}}),
        "payload": (f"plant.payload.mass {config.plant.payload.mass:g} -> {mass:g} kg",
                    {"plant": {"payload": {"mass": mass}}}),
    }
    counts, changes = {}, {}
    for name in CHANGES:
        text, change = variants[name]
        cfg = config.updated(change)
        try:
            scenario = make_scenario(model, cfg)
        except ScenarioError:
            if name != "trajectory":
                raise
            # a larger circle may leave the workspace of a user's configuration: shrink it instead
            text = f"trajectory.radius {radius:g} -> {radius * 0.9:g} m"
            cfg = config.updated({"trajectory": {"radius": radius * 0.9}})
            scenario = make_scenario(model, cfg)
        counts[name] = sum(build_loop(model, scenario, cfg, c).built.folder != loop.built.folder
                           for c, loop in base.items())
        changes[name] = text
    return CompilesAfterChange(**counts), changes


def _instructions(model: SymbolicModel, loops: Mapping[str, CompiledLoop]) -> dict[str, InstructionGrowth]:
    """Nominal against parametric SX instruction counts: the model's ``X`` / ``X_p`` pairs and each loop's Functions."""
    counts = model.instruction_counts()
    out = {name: InstructionGrowth.of(counts[name], counts[name + "_p"])
           for name in counts if name + "_p" in counts}
    for c, loop in loops.items():
        for fname, f, p in (("ctrl", loop.functions.ctrl, loop.parameters.ctrl),
                            ("plant_step", loop.functions.plant_step, loop.parameters.plant_step)):
            key = f"ctrl_{c}" if fname == "ctrl" else "plant_step"
            if key not in out and not (fname == "ctrl" and c == "zero"):
                out[key] = InstructionGrowth.of(f.baked(p).n_instructions(), f.function.n_instructions())
    return out


def _peer(model: SymbolicModel, scenario, config: Config, seconds: float, repeats: int,
          ospnn_us: float) -> MujocoPeerBench:
    """Run the MuJoCo peer; its absence or failure is a figure (status and detail), not an error."""
    try:
        with progress.step(f"benchmarking the MuJoCo peer: id controller, {seconds:g} s"):
            run = peers.run_mujoco(model.description, scenario, config, seconds, repeats)
    except peers.PeerUnavailable as exc:
        return MujocoPeerBench("not installed", str(exc))
    except peers.PeerError as exc:
        return MujocoPeerBench("failed", str(exc))
    return MujocoPeerBench(
        "measured", us_per_period=run.us_per_period, ospnn_us_per_period=ospnn_us, speedup=run.us_per_period / ospnn_us,
        max_position_error_mm=run.max_position_error_mm, seconds_simulated=run.seconds_simulated,
        mass_matrix_rel_difference=run.mass_matrix_rel_difference, version=run.version,
    )


def run_bench(config: Config, compiled_seconds: float = COMPILED_SECONDS,
              reference_seconds: float = REFERENCE_SECONDS, repeats: int = 3, *,
              peer_seconds: float = PEER_SECONDS, sweep_runs: int = SWEEP_RUNS,
              sweep_nn_seconds: float = SWEEP_NN_SECONDS, tune_trials: int = TUNE_TRIALS,
              tune_seconds: float = TUNE_SECONDS, export_steps: int = EXPORT_STEPS) -> BenchFigures:
    """Measure and return the figures.

    Each compiled loop runs ``compiled_seconds`` (simulated) per round, best of
    ``ROUNDS_PER_REPEAT * repeats`` rounds interleaved with its baked twin; each Python
    reference runs once over ``reference_seconds``; the MuJoCo peer ``peer_seconds``, best of
    ``repeats``; the sweep ``sweep_runs`` NN runs of ``sweep_nn_seconds`` each, on 1 worker and
    on one per core (two local Dask clusters, started by the benchmark); each exported controller's
    step ``export_steps`` times.
    """
    # the packages are the user's configuration's (its log decimation, its digest); the export
    # resolves their gains as every run does
    exported_config = config
    # logging every step would measure logging, so log sparsely
    config = config.updated({"simulation": {"log_decimation": 1000}})
    # the free arm swings through its joint limits; the plant measurement must not stop there
    free = config.updated({"simulation": {"stop_at_joint_limits": False}})
    model = load_model(config=config)
    config, free = resolve_gains(model, config), resolve_gains(model, free)
    scenario = make_scenario(model, config)
    rate = config.simulation.control_rate
    steps_c = compiled_seconds * rate

    def interleaved(loops: tuple[CompiledLoop, ...], cfg: Config) -> list[float]:
        """Best wall time (s) of each loop over ``ROUNDS_PER_REPEAT * repeats`` rounds, run in turn
        A B A B ... so drift and other processes affect each alike."""
        walls: list[list[float]] = [[] for _ in loops]
        for _ in range(ROUNDS_PER_REPEAT * repeats):
            for w, loop in zip(walls, loops):
                run = run_loop(loop, model, cfg, scenario.q0, scenario.dq0, compiled_seconds)
                if run.diverged:
                    kind = "baked " if loop.baked else ""
                    raise BenchDiverged(f"benchmark run of {kind}{loop.controller} diverged: {run.detail}")
                w.append(run.wall_s)
        return [min(w) for w in walls]

    loops = {c: build_loop(model, scenario, config, c) for c in ("zero", *CONTROLLERS)}
    with progress.step("benchmarking the plant (zero-torque loop), parameterised and baked"):
        baked = build_loop(model, scenario, config, "zero", baked=True)
        wall, wall_b = interleaved((loops["zero"], baked), free)
    substeps = loops["zero"].parameters.substeps  # the configured, or more for a stiff plant
    plant_us = wall / (steps_c * substeps) * 1e6
    plant_us_b = wall_b / (steps_c * substeps) * 1e6
    per_controller: dict[str, ControllerBench] = {}
    parameterised: dict[str, ParameterisedBench] = {}
    for c in CONTROLLERS:
        with progress.step(f"benchmarking {c}: compiled {compiled_seconds:g} s parameterised and baked, "
                           f"Python {reference_seconds:g} s"):
            baked = build_loop(model, scenario, config, c, baked=True)
            wall_c, wall_b = interleaved((loops[c], baked), config)
            wall_p = reference_run(config, c, reference_seconds).wall_s
        us_c = wall_c / steps_c * 1e6
        us_b = wall_b / steps_c * 1e6
        us_p = wall_p / (reference_seconds * rate) * 1e6
        per_controller[c] = ControllerBench(
            compiled_us_per_step=us_c,
            compiled_real_time_factor=compiled_seconds / wall_c,
            python_us_per_step=us_p,
            python_real_time_factor=reference_seconds / wall_p,
            speedup=us_p / us_c,
        )
        parameterised[c] = ParameterisedBench(us_c, us_b, us_c / us_b)
    with progress.step("counting the loops compiled after changing one value"):
        compiles, changes = _compiles_after_change(model, config, loops)
    peer = _peer(model, scenario, config, peer_seconds, repeats, per_controller["id"].compiled_us_per_step)
    with progress.step(f"benchmarking a {sweep_runs}-run sweep on 1 worker and on one per core"):
        sweep = benchmark_sweep(config, runs=sweep_runs, nn_duration=sweep_nn_seconds)
    with progress.step(f"benchmarking a tuning of {tune_trials} trials per controller on 1 worker and on one per core"):
        tune = benchmark_tune(config, trials_per_controller=tune_trials, duration=tune_seconds)
    exported = export_bench(exported_config, export_steps)
    return BenchFigures(control_rate_hz=rate, substeps=substeps,
                        compiled_seconds_simulated=compiled_seconds, compiled_rounds=ROUNDS_PER_REPEAT * repeats,
                        reference_seconds_simulated=reference_seconds, controllers=per_controller, plant_rk4_step_us=plant_us, plant_rk4_step_us_baked=plant_us_b,
                        plant_rk4_ratio_to_baked=plant_us / plant_us_b, parameterised=parameterised,
                        instructions=_instructions(model, loops), compiles_after_change=compiles, changes=changes,
                        peers={"mujoco": peer}, sweep=sweep, tune=tune, export=exported)


def format_bench(b: BenchFigures) -> str:
    """The benchmark as a text table."""
    lines = [
        f"control rate {b.control_rate_hz:g} Hz, {b.substeps} RK4 steps per period; "
        f"compiled runs {b.compiled_seconds_simulated:g} s simulated (best of {b.compiled_rounds}), "
        f"Python {b.reference_seconds_simulated:g} s",
        f"plant alone: {b.plant_rk4_step_us:.2f} µs per RK4 step "
        f"(baked {b.plant_rk4_step_us_baked:.2f} µs, ratio {b.plant_rk4_ratio_to_baked:.2f}, target ≤ {PLANT_RATIO_TARGET:g})",
        f"{'controller':<12}{'C µs/step':>12}{'C x real time':>15}{'Py µs/step':>12}{'Py x real time':>16}{'C speedup':>11}",
    ]
    for c, m in b.controllers.items():
        lines.append(
            f"{c:<12}{m.compiled_us_per_step:>12.2f}{m.compiled_real_time_factor:>15.1f}"
            f"{m.python_us_per_step:>12.1f}{m.python_real_time_factor:>16.2f}{m.speedup:>10.0f}x"
        )
    lines += ["", f"run-time parameters against baked (constants in the C), interleaved; target ratio ≤ {RATIO_TARGET:g}",
              f"{'controller':<12}{'param µs':>12}{'baked µs':>12}{'ratio':>8}"]
    for c, m in b.parameterised.items():
        lines.append(f"{c:<12}{m.us_per_period:>12.2f}{m.baked_us_per_period:>12.2f}{m.ratio_to_baked:>8.2f}")
    missed = b.missed_targets()
    lines.append("targets met" if not missed else "targets missed: " + "; ".join(missed))
    lines.append("SX instructions, nominal (or baked) -> parametric: " + ", ".join(
        f"{k} {v.nominal} -> {v.parametric} ({v.ratio:.2f}x)" for k, v in b.instructions.items()))
    lines += ["", "loops compiled when only one value changes (target 0): " + ", ".join(
        f"{k} {v} ({b.changes[k]})" for k, v in to_data(b.compiles_after_change).items())]
    for name, p in b.peers.items():
        if p.measured:
            lines += ["", f"peer {name} {p.version}: id controller in Python on MuJoCo's J, J̇, M, bias forces, "
                          f"RK4 at the same step, {p.seconds_simulated:g} s",
                      f"  {p.us_per_period:.1f} µs per period against ospnn's {p.ospnn_us_per_period:.2f} µs: "
                      f"ospnn {p.speedup:.0f}x faster; peer's max position error {p.max_position_error_mm:.2f} mm",
                      f"  {p.note}; its M(q0) differs from the published model's by "
                      f"{100 * p.mass_matrix_rel_difference:.2f} % of max |M|"]
        else:
            lines += ["", f"peer {name}: {p.status} ({p.detail})"]
    s = b.sweep
    lines += ["", f"sweep of {s.runs} runs on Dask: 1 worker {s.serial_s:.2f} s, {s.workers} workers "
                  f"{s.parallel_s:.2f} s, speed-up {s.speedup:.2f} (target ≥ 1.7 on 2 cores), "
                  f"overhead {s.overhead_ms_per_run:.1f} ms per run"]
    lines += [format_tune_benchmark(b.tune)]
    x = b.export
    lines += ["", f"exported step (ospnn export, {x.estimator} estimator, double), {x.steps} steps of its replay, "
                  f"each timed; target nn p99 ≤ {x.p99_target_us:g} µs",
              f"{'controller':<12}{'p50 µs':>9}{'p99 µs':>9}{'max µs':>9}{'.text B':>10}{'context B':>11}"]
    for c, m in x.controllers.items():
        lines.append(f"{c:<12}{m.p50_us:>9.2f}{m.p99_us:>9.2f}{m.max_us:>9.1f}{m.text_bytes:>10}{m.context_bytes:>11}")
    return "\n".join(lines)
