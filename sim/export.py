"""``ospnn export``: a configuration's controller as a standalone C package, with replay data
from the compiled simulation loop.

:func:`export_package` resolves the configuration's gains as every run does
(:func:`ospnn.sim.gains.resolve_gains`: designed from the model for a URDF robot), builds the
controller's compiled loop (:func:`ospnn.sim.compiled.build_loop`, served from the cache when it
exists), takes the package's Functions and parameter vectors from it, so that the package
computes exactly what the loop computes, runs the loop for
:data:`REPLAY_SECONDS` logging every period (:func:`replay_tables`), and writes the package
(:mod:`ospnn.codegen.export`). :func:`cached_package` does the same into the content-keyed
cache and builds it there, for ``ospnn bench``.

How the replay data reproduces the loop's controller side (``sim/loop.c``): at sample k the
loop's estimator gets the measured q (the true q, plus noise, quantised), the true q̇ (read by
``ideal`` only) and the torque applied over the period that just ended; the controller's
command τ_k is applied ``sensing.delay_samples`` = d periods later, saturated. The log row k
holds the true q_k, q̇_k and the applied torque sat(τ_{k−d}) (τ_0 for k < d). So:

* sample.csv's q is the logged q quantised by the loop library's own ``ospnn_quantise`` (the
  same rounding); measurement noise cannot be reproduced outside the loop's generator, so the
  run sets ``sensing.noise_std = 0`` (the estimator keeps its design for the configured noise);
* its dq (``ideal``) is the logged q̇; its applied torque (``model-observer``) the logged τ of
  row k − 1 (0 at k = 0, as in the loop);
* expected.csv's τ_k is the logged torque of row k + d; the last d samples have no command in
  the log and are left out, and so is everything from the first row where a torque sits at
  ``simulation.torque_limit`` (its command is lost to the saturation).
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ospnn import __version__
from ospnn.codegen.export import (
    EXTERNAL_RTOL,
    FLOAT_RTOL,
    MANIFEST,
    ExportError,
    ExportSpec,
    ExportValues,
    PackageInfo,
    ReplayTables,
    check_output,
    export_functions,
    package_files,
    write_package,
)
from ospnn.codegen.layout import LoopStructure
from ospnn.core import progress
from ospnn.core.cache import building_entry, cache_root, content_key, single_builder, verify_manifest, write_manifest
from ospnn.core.config import Config
from ospnn.sim.compiled import CompiledLoop, build_loop, check_run, run_loop
from ospnn.sim.gains import GainDesign, apply_design, gain_design
from ospnn.sim.scenario import Scenario, make_scenario
from ospnn.symbolic.model import SymbolicModel, load_model
from ospnn.symbolic.trajectory import circle

REPLAY_SECONDS = 2.0
"""Simulated time of the reference run (s): the 1 s ramp of the default circle and 1 s of it."""
STRICT_CFLAGS = "-std=c99 -O2 -Wall -Wextra -Werror -pedantic"
"""The flags :func:`cached_package` builds with: the package's own defaults, warnings as errors."""


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_package` wrote."""

    folder: Path
    spec: ExportSpec
    samples: int
    """Rows of sample.csv and expected.csv."""
    check_rtol: float
    files: tuple[str, ...]
    notes: tuple[str, ...]
    gain_design: GainDesign | None = None
    """The gains designed from the model (``controllers.design``), or None: the configured gains."""


@dataclass(frozen=True)
class Package:
    """Every file of one package (``{relative path: text}``) and what they were made from."""

    files: dict[str, str]
    replay: ReplayTables
    gain_design: GainDesign | None
    """As in :class:`ExportResult`."""


def _config_for(config: Config, spec: ExportSpec) -> Config:
    """``config`` with the export's estimator."""
    if config.sensing.estimator == spec.estimator:
        return config
    return config.updated({"sensing": {"estimator": spec.estimator}}, "--estimator")


def _run_config(config: Config) -> tuple[Config, list[str]]:
    """The reference run's configuration (every period logged, no measurement noise) and the notes
    saying how it differs from ``config``."""
    notes = []
    changes: dict = {"simulation": {"log_decimation": 1}}
    if config.sensing.noise_std > 0:
        changes["sensing"] = {"noise_std": 0.0}
        notes.append(f"the reference run has no measurement noise (the configuration's sensing.noise_std = "
                     f"{config.sensing.noise_std:g} rad is in the estimator's design, but the loop's noise "
                     "generator is not part of the package)")
    return config.updated(changes, "the export's reference run"), notes


def check_export(config: Config, spec: ExportSpec, nv: int | None = None, seconds: float = REPLAY_SECONDS) -> None:
    """Refuse, before anything is built, an export whose reference run is too large to build or to
    hold (:func:`ospnn.sim.compiled.check_run` on the run :func:`replay_tables` makes; ``nv`` the
    robot's joints, for its log's size).

    Raises
    ------
    ospnn.core.errors.SizeError, ospnn.sim.compiled.ShortRunError
        As :func:`~ospnn.sim.compiled.check_run` raises them.
    """
    check_run(_run_config(_config_for(config, spec))[0], spec.controller, seconds, nv=nv)


def replay_tables(model: SymbolicModel, scenario: Scenario, config: Config, spec: ExportSpec, loop: CompiledLoop,
                  seconds: float = REPLAY_SECONDS) -> ReplayTables:
    """Run ``loop`` for ``seconds`` logging every period; the sensor samples and the commanded
    torques of the run as the package replays them (see the module docstring).

    Raises
    ------
    ExportError
        The run diverged, or its torques saturate before a single command is known.
    """
    run_config, notes = _run_config(config)
    check_run(run_config, spec.controller, seconds, nv=model.nv)
    run = run_loop(loop, model, run_config, scenario.q0, scenario.dq0, seconds)
    if run.diverged:
        raise ExportError(f"the reference run of {spec.controller} with {spec.estimator} diverged ({run.detail}); "
                          "make check needs a run that completes: export a configuration the loop can run")
    n, d = model.nv, config.sensing.delay_samples
    rows = len(run.t)
    q_meas = run.q.copy()
    if np.any(loop.resolution > 0):  # the loop's own rounding, row by row in one call
        res = np.ascontiguousarray(np.tile(loop.resolution, rows))
        flat = np.ascontiguousarray(run.q, dtype=float).ravel()
        dp = ctypes.POINTER(ctypes.c_double)
        loop.lib.ospnn_quantise.argtypes = [dp, dp, ctypes.c_int, dp]
        loop.lib.ospnn_quantise.restype = None
        out = np.empty_like(flat)
        loop.lib.ospnn_quantise(flat.ctypes.data_as(dp), res.ctypes.data_as(dp), flat.size, out.ctypes.data_as(dp))
        q_meas = out.reshape(rows, n)
    usable = rows - d
    limit = config.simulation.torque_limit
    if limit:
        saturated = np.nonzero(np.any(np.abs(run.tau) >= np.asarray(limit), axis=1))[0]
        if saturated.size:
            usable = min(usable, int(saturated[0]) - d)
            notes.append(f"the replay stops at t = {run.t[saturated[0]]:.4f} s, where the loop first saturates a "
                         "torque at simulation.torque_limit (the command behind a saturated torque is not logged)")
    if usable < 1:
        raise ExportError(f"the reference run of {spec.controller} saturates its torques from the start "
                          "(simulation.torque_limit): no commanded torque to check against")
    if d:
        notes.append(f"sensing.delay_samples = {d}: the loop applies τ_k at sample k + {d}; expected.csv holds τ_k "
                     f"(read from log row k + {d}), so the last {d} samples of the run are left out")
    k = np.arange(usable)
    columns = ["t", *(f"q_{j + 1}" for j in range(n))]
    blocks = [run.t[k, None], q_meas[k]]
    if spec.estimator == "ideal":
        columns += [f"dq_{j + 1}" for j in range(n)]
        blocks.append(run.dq[k])
    if spec.estimator == "model-observer":
        applied = np.vstack([np.zeros((1, n)), run.tau[:-1]])  # over the period that just ended
        columns += [f"tau_applied_{j + 1}" for j in range(n)]
        blocks.append(applied[k])
    if spec.reference == "external":
        m = model.task_dim
        ref = np.array([_reference_row(t, scenario, m) for t in run.t[k]])
        columns += [*(f"x_des_{i + 1}" for i in range(3)), *(f"R_des_{i + 1}" for i in range(9)),
                    *(f"xd_des_{i + 1}" for i in range(m)), *(f"xdd_des_{i + 1}" for i in range(m))]
        blocks.append(ref)
    expected = np.column_stack([run.t[k], run.tau[k + d]])
    rtol = FLOAT_RTOL if spec.real == "float" else (EXTERNAL_RTOL if spec.reference == "external" else 0.0)
    return ReplayTables(tuple(columns), np.column_stack(blocks), expected, rtol, seconds, tuple(notes))


def _reference_row(t: float, scenario: Scenario, m: int) -> np.ndarray:
    """The builtin circle at t as the external reference: p_d, vec(R_d), ẋ_d, ẍ_d (numpy)."""
    p, v, a = circle(float(t), scenario.circle)
    return np.concatenate([p, scenario.circle.R_des.ravel(order="F"), np.r_[v, 0, 0, 0][:m], np.r_[a, 0, 0, 0][:m]])


def package_for(config: Config, spec: ExportSpec, seconds: float = REPLAY_SECONDS) -> Package:
    """Every file of ``spec``'s package for ``config``, with the gains that run: designed from the
    model when ``controllers.design`` says so (:func:`ospnn.sim.gains.resolve_gains`, as in every
    run), so the package's parameters, its ``ospnn-config.toml`` and its digest are the resolved
    configuration's."""
    config = _config_for(config, spec)
    model = load_model(config=config)
    design = gain_design(model, config)
    config = apply_design(config, design)  # the gains every run uses (designed for a URDF robot)
    scenario = make_scenario(model, config)
    structure = LoopStructure.of(config, spec.controller)
    loop = build_loop(model, scenario, config, spec.controller)
    functions = export_functions(model, structure, spec, loop.functions.est, loop.functions.ctrl)
    p_ctrl = loop.parameters.ctrl
    if spec.reference == "external":  # the loop's numbers without the circle's
        full = loop.functions.ctrl.layout.unpack(loop.parameters.ctrl)
        p_ctrl = functions.ctrl.layout.pack({k: full[k] for k in functions.ctrl.layout.names})
    values = ExportValues(p_ctrl=p_ctrl, p_est=loop.parameters.est, s0=loop.s0, se0=loop.se0, q0=scenario.q0,
                          period=loop.parameters.period, blowup_torque=config.simulation.blowup_torque,
                          max_condition=config.model.max_jacobian_condition)
    with progress.step(f"the reference run of {spec.controller} with {spec.estimator}: {seconds:g} s logged every period"):
        replay = replay_tables(model, scenario, config, spec, loop, seconds)
    d = model.description
    info = PackageInfo(ospnn_version=__version__, casadi_version=ca.__version__, config_digest=config.digest(),
                       config_toml=config.to_toml(), robot=str(config.model.robot), joint_names=tuple(d.joint_names),
                       task=config.model.task, gains=_gains_text(design))
    with progress.step(f"generating the C of {spec.prefix}"):
        files = package_files(model, structure, spec, functions, values, replay, info)
    return Package(files, replay, design)


def _gains_text(design: GainDesign | None) -> str:
    """The package README's words for where its gains come from."""
    return design.describe() if design is not None else "the configuration's own gains"


def export_package(config: Config, spec: ExportSpec, out: Path, seconds: float = REPLAY_SECONDS) -> ExportResult:
    """Write ``spec``'s package for ``config`` into the folder ``out`` (atomically; an earlier
    export there is replaced).

    Raises
    ------
    ExportError
        ``out`` is unusable, the structure cannot be exported, or the reference run failed.
    """
    check_output(Path(out))
    package = package_for(config, spec, seconds)
    replay = package.replay
    folder = write_package(package.files, Path(out))
    return ExportResult(folder, spec, len(replay.sample), replay.check_rtol, tuple(sorted(package.files)), replay.notes,
                        package.gain_design)


# ----------------------------------------------------------------------------- built in the cache, for the bench


@dataclass(frozen=True)
class BuiltPackage:
    """A package compiled (library, replay, bench) in its cache entry."""

    folder: Path
    spec: ExportSpec
    library: Path
    compiled: bool
    """True when this call compiled it."""


def cached_package(config: Config, spec: ExportSpec, make_flags: tuple[str, ...] = (f"CFLAGS={STRICT_CFLAGS}",)
                   ) -> BuiltPackage:
    """``spec``'s package for ``config`` written and built (``make all example/bench``) in the
    content-keyed cache (``<cache>/export/<prefix>-<key>``, the key a hash of every file and the
    make flags); a warm call compiles nothing.

    Raises
    ------
    ExportError
        The package does not build (make's output in the message).
    """
    files = package_for(config, spec).files
    key = content_key("ospnn-export", files, list(make_flags), _compiler_version())
    final = cache_root() / "export" / f"{spec.prefix}-{key}"
    library = final / f"lib{spec.prefix}.a"
    if verify_manifest(final) is not None:
        return BuiltPackage(final, spec, library, False)
    with single_builder(final, f"the package {spec.prefix}") as needed:
        if not needed:
            return BuiltPackage(final, spec, library, False)
        with building_entry(final) as tmp:
            for rel, text in files.items():
                (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
                (tmp / rel).write_text(text, encoding="utf-8")
            t0 = time.perf_counter()
            with progress.step(f"compiling {spec.prefix} (make)"):
                done = subprocess.run(["make", "-s", "all", "example/bench", *make_flags], cwd=tmp,
                                      capture_output=True, text=True, env=_build_env())
            if done.returncode != 0:
                raise ExportError(f"building {spec.prefix} failed: {done.stderr.strip()[-2000:]}")
            write_manifest(tmp, {"spec": spec.to_dict(), "make_flags": list(make_flags),
                                 "compile_seconds": time.perf_counter() - t0})
    return BuiltPackage(final, spec, library, True)


def _build_env() -> dict[str, str]:
    """The environment without the variables that add include or library paths: the package
    builds from its own folder alone, as on a target."""
    hidden = ("CPATH", "C_INCLUDE_PATH", "CPLUS_INCLUDE_PATH", "LIBRARY_PATH")
    return {k: v for k, v in os.environ.items() if k not in hidden}


def _compiler_version() -> str:
    cc = os.environ.get("CC", "cc")
    try:
        return subprocess.run([cc, "--version"], capture_output=True, text=True, check=True).stdout.splitlines()[0]
    except (OSError, subprocess.CalledProcessError, IndexError) as exc:
        raise ExportError(f"no working C compiler '{cc}' (set CC, or apt-get install gcc)") from exc


@dataclass(frozen=True)
class StepTiming:
    """The exported step's cost over a replay, from the package's ``example/bench``."""

    steps: int
    p50_us: float
    p99_us: float
    max_us: float
    context_bytes: int
    """sizeof the context struct (bytes)."""
    text_bytes: int
    """.text bytes of the library's objects (the step, the parameters' code, CasADi's functions)."""
    errors: int
    """Steps that returned a status other than OK (0 for a package that replays its own run)."""


def time_steps(built: BuiltPackage, steps: int) -> StepTiming:
    """Run the built package's bench over ``steps`` replayed samples; read the library's .text size."""
    done = subprocess.run([str(built.folder / "example" / "bench"), str(built.folder / "example" / "sample.csv"),
                           str(steps)], capture_output=True, text=True)
    if done.returncode != 0:
        raise ExportError(f"the bench of {built.spec.prefix} failed: {done.stderr.strip()[-1000:]}")
    words = done.stdout.split()
    figures = dict(zip(words[::2], words[1::2]))
    return StepTiming(steps=int(figures["steps"]), p50_us=float(figures["p50_us"]), p99_us=float(figures["p99_us"]),
                      max_us=float(figures["max_us"]), context_bytes=int(figures["context_bytes"]),
                      text_bytes=text_bytes(built.library), errors=int(figures["errors"]))


def text_bytes(library: Path) -> int:
    """Bytes of the ``.text`` sections of a static library's objects (binutils ``size -A``)."""
    size = shutil.which("size")
    if size is None:
        raise ExportError("binutils' size is not installed (apt-get install binutils)")
    done = subprocess.run([size, "-A", str(library)], capture_output=True, text=True)
    if done.returncode != 0:
        raise ExportError(f"size -A {library} failed: {done.stderr.strip()}")
    return sum(int(line.split()[1]) for line in done.stdout.splitlines()
               if line.split() and line.split()[0] == ".text")


def read_manifest(folder: Path) -> dict:
    """An exported package's ``ospnn-export.json``."""
    return json.loads((Path(folder) / MANIFEST).read_text(encoding="utf-8"))
