"""``ospnn export``'s C package: a controller and its velocity estimator as standalone C99 sources.

Pure code generation: given the loop's Functions, one configuration's parameter values and
replay data (produced by :mod:`ospnn.sim.export` from a compiled-loop run), :func:`package_files`
returns the text of every file of the package and :func:`write_package` installs them
atomically. The package holds

* ``ospnn_<name>_generated.c/.h``: CasADi's code generator output for the SAME ``est`` and
  ``ctrl`` Functions as the simulation loop (same parameter layout), renamed
  ``ospnn_<name>_est``/``_ctrl``, plus ``ospnn_<name>_monitor`` (pose error and J Jᵀ on ctrl's
  parameter vector); generated with ``avoid_stack`` so that every temporary lives in the work
  array ``w`` the caller passes (without it the temporaries are C locals on the stack and
  CasADi reports a work size of zero), and with ``casadi_real`` = the package's real type.
  The one edit ospnn makes to CasADi's text: ``(void)`` casts of the parameters its functions
  leave unused (``iw``, ``mem``), so ``-Wall -Wextra -Werror`` compiles it;
* ``ospnn_<name>.h/.c``: the API (init, reset, reset_at, step, set_param, get_param,
  param_index, status_text), all state in the context struct whose arrays are sized by macros
  (the work sizes are the largest of CasADi's three reports: the Function's ``sz_*``, the
  generated ``_work`` function and the header's ``_SZ_*`` macros, which can disagree, casadi
  issue 3697; ``init`` re-checks them against the linked code);
* ``ospnn_<name>_params.c``: the default parameter vector and its table of names, offsets,
  sizes, units;
* ``ospnn_<name>.hpp``: a header-only C++17 RAII wrapper shaped like a ros2_control controller;
* ``Makefile``, ``CMakeLists.txt``, ``example/replay.c`` (replays ``example/sample.csv``, writes
  the torques, compares with ``example/expected.csv``), ``example/bench.c`` (step timing), a
  generated ``README.md``, ``ospnn-export.json`` and the resolved configuration.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from string import Template

import casadi as ca
import numpy as np

from ospnn.codegen.controllers import REFERENCES, ExternalReference, controller_function, controller_monitor
from ospnn.codegen.layout import Entry, LoopStructure, ParameterLayout, ParametricFunction
from ospnn.core.config import ESTIMATORS
from ospnn.core.errors import OspnnError, WriteError
from ospnn.core.files import make_folder, os_reason, write_atomic
from ospnn.symbolic.model import SymbolicModel
from ospnn.symbolic.problem import CONTROLLERS, DIAGNOSTICS

REALS = ("double", "float")
"""The package's real type (``--real``)."""
MANIFEST = "ospnn-export.json"
"""The file that marks a folder as an ospnn export (a later export may replace such a folder)."""
FLOAT_RTOL = 1e-3
"""``make check``'s bound for a float package: |τ_float − τ_double| ≤ FLOAT_RTOL x the joint's
peak |τ| over the replay, at every sample (the float replay of the double loop's sensor log;
measured: 5e-5 for pdg, 7e-5 for nn with diff-lpf under the realtime scenario)."""
EXTERNAL_RTOL = 1e-10
"""``make check``'s bound for a double package with ``--reference external``: the desired
motion comes from numpy's circle in sample.csv instead of the loop's C, so the last bits differ
(measured: 1.6e-13 of the peak torque for nn over the 2 s replay)."""
WEIGHT_NORM_LIMIT = 1e4
"""Default ``limits.max_weight_norm``: a network's ‖Ŵ‖ or ‖V̂‖ above this is a weight blow-up
(the simulation has no such limit; its weights stay below 10 in the shipped scenarios)."""
PERIOD_TOLERANCE = 0.1
"""The C++ wrapper refuses an update period more than this fraction away from the sample period."""
WEIGHT_DIAGNOSTICS = 2 * 4
"""The first entries of ``diag`` that are weight norms (‖Ŵ‖, ‖V̂‖ of the four networks)."""
_MAGIC = 0x6F73706E  # "ospn": marks an initialised context


class ExportError(OspnnError, ValueError):
    """An export request that cannot be met: an unknown controller, estimator, real type or
    reference, a bad package name, an output folder that is not an export, a structure the
    package cannot hold."""


STATUSES = (
    ("OK", "ok"),
    ("BAD_INPUT", "an input (t, q, dq, tau_applied or the reference) is NaN or infinite"),
    ("SINGULAR", "cond(J) at the estimated pose exceeds limits.max_condition"),
    ("TORQUE", "the commanded torque is not finite or exceeds limits.blowup_torque"),
    ("WEIGHTS", "an NN weight norm exceeds limits.max_weight_norm, or the next controller state is not finite"),
    ("ESTIMATOR", "the velocity estimate or the estimator's next state is not finite"),
    ("BAD_PARAM", "a parameter index out of range or a value not finite"),
    ("UNINITIALISED", "the context was not initialised by init"),
    ("SIZE", "the linked generated code needs larger work arrays than the context holds"),
    ("BAD_PERIOD", "the C++ wrapper's update period differs from the sample period by more than 10 %"),
)
"""Status codes of the API, in order (code = position): name after ``OSPNN_<NAME>_``, meaning."""


# ----------------------------------------------------------------------------- what to export


@dataclass(frozen=True)
class ExportSpec:
    """What ``ospnn export`` was asked for (validated on construction).

    ``name`` defaults to ``<controller>_<estimator>`` (dashes as underscores); the package's
    C symbols all start with ``ospnn_<name>_``.
    """

    controller: str
    estimator: str
    real: str = "double"
    reference: str = "builtin"
    name: str = ""

    def __post_init__(self):
        for what, value, known in (("controller", self.controller, CONTROLLERS),
                                   ("estimator", self.estimator, ESTIMATORS),
                                   ("real", self.real, REALS), ("reference", self.reference, REFERENCES)):
            if value not in known:
                raise ExportError(f"--{what} {value!r}: unknown (known: {', '.join(known)})")
        if not self.name:
            object.__setattr__(self, "name", f"{self.controller}_{self.estimator.replace('-', '_')}")
        if not re.fullmatch(r"[a-z][a-z0-9_]{0,39}", self.name):
            raise ExportError(f"--name {self.name!r}: must be a lower-case C identifier of at most 40 "
                              "characters (letters, digits, underscores, starting with a letter)")

    @property
    def prefix(self) -> str:
        """``ospnn_<name>``: the file and symbol prefix."""
        return f"ospnn_{self.name}"

    def to_dict(self) -> dict:
        """The request as JSON-ready data (``ospnn-export.json``)."""
        return {"controller": self.controller, "estimator": self.estimator, "real": self.real,
                "reference": self.reference, "name": self.name}


@dataclass(frozen=True)
class ExportFunctions:
    """The package's three Functions, each with its parameter layout (monitor shares ctrl's)."""

    est: ParametricFunction
    ctrl: ParametricFunction
    monitor: ParametricFunction


def check_structure(structure: LoopStructure) -> None:
    """Refuse a loop structure the package cannot hold, naming it.

    The package holds the operational-space controllers of the paper (``id``, ``pdg``, ``nn``)
    with any of the estimators; ``zero`` (the free plant of the conservation checks) commands
    nothing a robot could use.
    """
    if structure.controller not in CONTROLLERS:
        raise ExportError(f"the loop structure {structure.to_dict()} cannot be exported: controller "
                          f"{structure.controller!r} is not one of {', '.join(CONTROLLERS)}")
    if structure.estimator not in ESTIMATORS:
        raise ExportError(f"the loop structure {structure.to_dict()} cannot be exported: estimator "
                          f"{structure.estimator!r} is not one of {', '.join(ESTIMATORS)}")


def export_functions(model: SymbolicModel, structure: LoopStructure, spec: ExportSpec,
                     est: ParametricFunction, ctrl: ParametricFunction) -> ExportFunctions:
    """The Functions to generate: ``est`` and ``ctrl`` as the simulation loop has them
    (``LoopFunctions.est``/``.ctrl``; with an external reference ``ctrl`` is rebuilt with the
    reference as an input) and the monitor. The SAME Function objects go to CasADi's code
    generator, so the generated arithmetic is the loop's; :func:`generated_sources` renames
    their C symbols (``ctrl`` -> ``ospnn_<name>_ctrl``). Calling a Function on fresh symbols to
    rename it would not do: CasADi simplifies while it evaluates (inverse dynamics loses 1644
    of its 9815 instructions), which can change the last bits.
    """
    check_structure(structure)
    if spec.reference == "external":
        ctrl = controller_function(model, structure, "external")
    monitor = controller_monitor(model, structure, spec.reference)
    for role, f in (("est", est), ("ctrl", ctrl), ("monitor", monitor)):
        if f.function.name() != role:
            raise ExportError(f"the {role} Function is named {f.function.name()!r}, expected {role!r}")
    return ExportFunctions(est, ctrl, monitor)


_ROLES = ("est", "ctrl", "monitor")
_SUFFIXES = ("checkout", "release", "incref", "decref", "n_in", "n_out", "default_in", "name_in", "name_out",
             "sparsity_in", "sparsity_out", "work", "work_bytes", "SZ_ARG", "SZ_RES", "SZ_IW", "SZ_W")
_SYMBOL = re.compile(r"\b(" + "|".join(_ROLES) + r")(?=\(|:\(|_(?:" + "|".join(_SUFFIXES) + r")\b)")


def _rename_symbols(text: str, prefix: str) -> str:
    """``ctrl(``, ``ctrl_work``, ... -> ``<prefix>_ctrl(``, ...: CasADi's public symbols of the
    three Functions (the function, its helpers, its size macros, its signature comment)."""
    return _SYMBOL.sub(lambda m: f"{prefix}_{m.group(1)}", text)


@dataclass(frozen=True)
class ExportValues:
    """One configuration's numbers for the package (SI units)."""

    p_ctrl: np.ndarray
    """ctrl's parameter vector, ``functions.ctrl.layout`` (the loop's own vector for a builtin reference)."""
    p_est: np.ndarray
    """est's parameter vector, ``functions.est.layout``."""
    s0: np.ndarray
    """The controller's initial state: ∫e and the NN's seeded weights."""
    se0: np.ndarray
    """The estimator's initial state: at rest at ``q0``."""
    q0: np.ndarray
    """The configuration's start pose (rad), where the estimator starts at rest."""
    period: float
    """Sample period T (s)."""
    blowup_torque: float
    """limits.blowup_torque (N m): simulation.blowup_torque."""
    max_condition: float
    """limits.max_condition: model.max_jacobian_condition."""
    max_weight_norm: float = WEIGHT_NORM_LIMIT
    """limits.max_weight_norm (dimensionless)."""


@dataclass(frozen=True)
class ReplayTables:
    """The sensor samples and the loop's torques that ``make check`` replays and compares."""

    sample_columns: tuple[str, ...]
    sample: np.ndarray
    """(K, len(sample_columns)): t (s), q measured (rad), then dq (rad/s, ``ideal``), the torque
    applied over the period that just ended (N m, ``model-observer``), the desired motion
    (external reference)."""
    expected: np.ndarray
    """(K, 1 + n): t (s), then the torque the loop's controller commanded at that sample (N m)."""
    check_rtol: float
    """make check's bound relative to each joint's peak |τ|; 0: bit-identical."""
    seconds: float
    """Simulated time of the compiled-loop run (s)."""
    notes: tuple[str, ...] = ()
    """What the reference run differs in from the configuration (said in the README)."""


@dataclass(frozen=True)
class PackageInfo:
    """Provenance written into the README and the manifest."""

    ospnn_version: str
    casadi_version: str
    config_digest: str
    config_toml: str
    robot: str
    joint_names: tuple[str, ...]
    task: str
    gains: str = "the configuration's own gains"
    """Where the gains come from: the configuration, or the design from the model
    (:meth:`ospnn.sim.gains.GainDesign.describe`); the values are in ``ospnn-config.toml``."""
    extra: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------- the parameter vector


def parameter_layout(functions: ExportFunctions, n_state: int, n_est_state: int) -> ParameterLayout:
    """The package's one parameter vector: ctrl's entries (``ctrl.*``), est's (``est.*``), the
    step's limits, then the initial states that reset restores (``init.*``).

    ctrl's and est's blocks keep their loop layouts, so the step hands the Functions pointers
    into this vector.
    """
    entries = [Entry(f"ctrl.{e.name}", e.shape, e.unit, e.doc) for e in functions.ctrl.layout.entries]
    entries += [Entry(f"est.{e.name}", e.shape, e.unit, e.doc) for e in functions.est.layout.entries]
    entries += [
        Entry("limits.blowup_torque", (1, 1), "N m", "a commanded |tau| above this is status TORQUE"),
        Entry("limits.max_condition", (1, 1), "", "cond(J) at the estimated pose above this is status SINGULAR"),
        Entry("limits.max_weight_norm", (1, 1), "", "an NN weight norm above this is status WEIGHTS"),
        Entry("init.ctrl_state", (n_state, 1), "", "controller state reset restores (integral, NN weights)"),
        Entry("init.est_state", (n_est_state, 1), "", "estimator state reset restores (at rest at q0)"),
    ]
    return ParameterLayout("export", tuple(entries))


def parameter_vector(layout: ParameterLayout, functions: ExportFunctions, values: ExportValues) -> np.ndarray:
    """The default vector of :func:`parameter_layout` for ``values``."""
    named = {f"ctrl.{k}": v for k, v in functions.ctrl.layout.unpack(values.p_ctrl).items()}
    named.update({f"est.{k}": v for k, v in functions.est.layout.unpack(values.p_est).items()})
    named.update({"limits.blowup_torque": values.blowup_torque, "limits.max_condition": values.max_condition,
                  "limits.max_weight_norm": values.max_weight_norm, "init.ctrl_state": values.s0,
                  "init.est_state": values.se0})
    return layout.pack(named)


def estimator_position_index(estimator: str, n: int) -> tuple[int, ...]:
    """Where the joint positions sit in the estimator's state, for ``reset_at`` (at rest at q:
    these entries q, every other entry 0, as the estimator designs start at q0)."""
    return {"ideal": (), "diff-lpf": tuple(range(n)), "kalman": tuple(range(0, 3 * n, 3)),
            "model-observer": tuple(range(n))}[estimator]


# ----------------------------------------------------------------------------- generated sources


@dataclass(frozen=True)
class WorkSizes:
    """Work array sizes of the generated Functions (the largest report of each), and the largest over them."""

    per_function: dict
    """``{function name: {"arg", "res", "iw", "w"}}``."""
    arg: int
    res: int
    iw: int
    w: int


def generated_sources(functions: ExportFunctions, spec: ExportSpec) -> tuple[str, str, WorkSizes]:
    """(C text, header text, work sizes) of CasADi's code for the three Functions, their symbols
    renamed ``ospnn_<name>_est``, ``_ctrl``, ``_monitor``."""
    base = f"{spec.prefix}_generated"
    with tempfile.TemporaryDirectory(prefix="ospnn-export-") as tmp:
        gen = ca.CodeGenerator(f"{base}.c", {"with_header": True, "avoid_stack": True, "casadi_real": spec.real,
                                             "casadi_int": "long long int"})
        for f in (functions.est, functions.ctrl, functions.monitor):
            gen.add(f.function)
        gen.generate(tmp + os.sep)
        c_text = (Path(tmp) / f"{base}.c").read_text(encoding="utf-8")
        h_text = (Path(tmp) / f"{base}.h").read_text(encoding="utf-8")
    c_text = _rename_symbols(_silence_unused_parameters(c_text), spec.prefix)
    h_text = _rename_symbols(h_text, spec.prefix)
    per = {}
    for f in (functions.est, functions.ctrl, functions.monitor):
        fn = f.function
        name = f"{spec.prefix}_{fn.name()}"
        reported = {"arg": fn.sz_arg(), "res": fn.sz_res(), "iw": fn.sz_iw(), "w": fn.sz_w()}
        for key in reported:
            macro = re.search(rf"#define {name}_SZ_{key.upper()} (\d+)", h_text)
            work = re.search(rf"int {name}_work\(.*?if \(sz_{key}\) \*sz_{key} = (\d+);", c_text, re.S)
            if macro is None or work is None:
                raise ExportError(f"CasADi's generated code for {name} has no {key} work size to read "
                                  "(its format changed): cannot size the context")
            reported[key] = max(reported[key], int(macro.group(1)), int(work.group(1)))
        per[name] = reported
    sizes = WorkSizes(per, *(max(max(r[k] for r in per.values()), 1) for k in ("arg", "res", "iw", "w")))
    return c_text, h_text, sizes


_DEFINITION = re.compile(r"^((?:static |CASADI_SYMBOL_EXPORT )?[A-Za-z_][\w \*]*?\b\w+)\(([^()]*)\) ?\{$", re.M)


def _silence_unused_parameters(text: str) -> str:
    """Add ``(void)x;`` for the parameters CasADi's functions may leave unused (``iw``, ``w``,
    ``mem``, ``arg``, ``res``), so that ``-Wextra -Werror`` compiles the file; nothing else changes."""
    names = {"iw", "w", "mem", "arg", "res"}

    def add(match: re.Match) -> str:
        params = [p.strip().split()[-1].lstrip("*") for p in match.group(2).split(",") if p.strip() not in ("", "void")]
        casts = " ".join(f"(void){p};" for p in params if p in names)
        return match.group(0) + (f"\n  {casts}" if casts else "")

    out, count = _DEFINITION.subn(add, text)
    if count == 0:
        raise ExportError("CasADi's generated code has no function definition in the expected form")
    return out


# ----------------------------------------------------------------------------- helpers


def _ascii(text: str) -> str:
    """C sources stay ASCII: the layout docs' Greek letters and symbols spelled out."""
    table = {"Λ": "Lambda", "κ": "kappa", "∫": "int ", "π": "pi", "τ": "tau", "Ŵ": "W", "V̂": "V", "ė": "de",
             "‖": "|", "−": "-", "≤": "<=", "≥": ">=", "²": "^2", "ẋ": "xdot", "ẍ": "xddot", "θ": "theta",
             "q̇": "dq", "₀": "0", "ᵀ": "^T", "⁻¹": "^-1", "·": "*", "×": "x", "—": "-", "–": "-"}
    for k, v in table.items():
        text = text.replace(k, v)
    return "".join(c if c.isascii() else "_" for c in text)


def _c_string(text: str) -> str:
    return '"' + _ascii(text).replace("\\", "\\\\").replace('"', '\\"') + '"'


def _number(x: float) -> str:
    """A C literal that parses back to ``x`` exactly (17 significant digits)."""
    if not np.isfinite(x):
        raise ExportError(f"a parameter value is not finite: {x!r}")
    text = format(float(x), ".17g")
    if "e" not in text and "." not in text:
        text += ".0"
    return text


def _lp64_sizeof(members: list[tuple[int, int, int]]) -> int:
    """sizeof a struct of (element size, alignment, count) members on an LP64 target."""
    offset, align = 0, 1
    for size, a, count in members:
        offset = -(-offset // a) * a + size * count
        align = max(align, a)
    return -(-offset // align) * align


@dataclass(frozen=True)
class _Shape:
    """Sizes of one package, as the templates use them."""

    n: int
    m: int
    ns: int
    nse: int
    n_ref: int
    layout: ParameterLayout
    sizes: WorkSizes
    real_bytes: int

    def context_bytes(self) -> int:
        r, p = self.real_bytes, 8
        members = [
            (r, r, self.layout.size), (r, r, 2 * self.ns), (r, r, 2 * self.nse), (r, r, 2 * self.n),
            (r, r, self.m * self.m), (r, r, max(self.n_ref, 1)),
            (p, p, self.sizes.arg), (p, p, self.sizes.res), (8, 8, self.sizes.iw),
            (8, 8, 1), (4, 4, 2),  # steps (long); magic, cur
            (r, r, self.sizes.w),
        ]
        return _lp64_sizeof(members)


# ----------------------------------------------------------------------------- the package


def package_files(model: SymbolicModel, structure: LoopStructure, spec: ExportSpec, functions: ExportFunctions,
                  values: ExportValues, replay: ReplayTables, info: PackageInfo) -> dict[str, str]:
    """Every file of the package: ``{relative path: text}``.

    Raises
    ------
    ExportError
        The structure cannot be exported, or CasADi's output is not in a form the package can size.
    """
    check_structure(structure)
    n, m = model.nv, model.task_dim
    ns, nse = values.s0.size, values.se0.size
    if functions.ctrl.function.numel_in(3) != ns or functions.est.function.numel_in(3) != nse:
        raise ExportError(f"the initial states ({ns}, {nse} numbers) do not fit ctrl's and est's state inputs "
                          f"({functions.ctrl.function.numel_in(3)}, {functions.est.function.numel_in(3)})")
    c_gen, h_gen, sizes = generated_sources(functions, spec)
    layout = parameter_layout(functions, ns, nse)
    p_default = parameter_vector(layout, functions, values)
    n_ref = ExternalReference.size(m) if spec.reference == "external" else 0
    shape = _Shape(n, m, ns, nse, n_ref, layout, sizes, 8 if spec.real == "double" else 4)
    P, U = spec.prefix, spec.prefix.upper()
    slices = layout.slices()
    subs = {
        "P": P, "U": U, "real": spec.real, "n": n, "m": m, "nd": functions.ctrl.function.numel_out(2), "ns": ns, "nse": nse, "n_ref": n_ref,
        "n_params": layout.size, "n_entries": len(layout.entries),
        "sz_arg": sizes.arg, "sz_res": sizes.res, "sz_iw": sizes.iw, "sz_w": sizes.w,
        "period": _number(values.period), "rate": f"{1 / values.period:g}",
        "reads_dq": int(spec.estimator == "ideal"), "reads_tau": int(spec.estimator == "model-observer"),
        "external": int(spec.reference == "external"),
        "weight_norms": WEIGHT_DIAGNOSTICS if spec.controller == "nn" else 0,
        "off_ctrl": 0,
        "off_est": functions.ctrl.layout.size,
        "off_blowup": slices["limits.blowup_torque"].start, "off_cond": slices["limits.max_condition"].start,
        "off_wnorm": slices["limits.max_weight_norm"].start, "off_s0": slices["init.ctrl_state"].start,
        "off_se0": slices["init.est_state"].start, "magic": f"{_MAGIC:#x}",
        "controller": spec.controller, "estimator": spec.estimator, "reference": spec.reference,
        "version": info.ospnn_version, "casadi": info.casadi_version, "digest": info.config_digest,
        "check_rtol": format(replay.check_rtol, "g"), "period_tolerance": format(PERIOD_TOLERANCE, "g"),
        "context_bytes": shape.context_bytes(), "robot": _ascii(info.robot),
        **{f"{k}_len": max(len(_ascii(getattr(e, k))) for e in layout.entries) + 1 for k in ("name", "unit", "doc")},
    }
    files = {
        f"{P}_generated.c": c_gen,
        f"{P}_generated.h": h_gen,
        f"{P}.h": _header(subs, spec),
        f"{P}.c": _source(subs, spec, n, estimator_position_index(spec.estimator, n)),
        f"{P}_params.c": _params_source(subs, layout, p_default, spec),
        f"{P}.hpp": _wrapper(subs, spec, m),
        "Makefile": Template(_MAKEFILE).substitute(subs),
        "CMakeLists.txt": Template(_CMAKE).substitute(subs),
        "example/replay.c": Template(_REPLAY).substitute(subs),
        "example/bench.c": Template(_BENCH).substitute(subs),
        "example/csv.h": Template(_CSV).substitute(subs),
        "example/sample.csv": _csv(replay.sample_columns, replay.sample),
        "example/expected.csv": _csv(("t", *(f"tau_{j + 1}" for j in range(n)), "status"),
                                     np.column_stack([replay.expected, np.zeros(len(replay.expected))])),
        "ospnn-config.toml": info.config_toml,
    }
    manifest = {
        "spec": spec.to_dict(), "structure": structure.to_dict(), "ospnn": info.ospnn_version,
        "casadi": info.casadi_version, "config_digest": info.config_digest, "robot": info.robot,
        "joints": list(info.joint_names), "task": info.task, "gains": info.gains, "period_s": values.period,
        "sizes": {"n": n, "m": m, "ns": ns, "nse": nse, "n_ref": n_ref, "n_params": layout.size,
                  "work": {"arg": sizes.arg, "res": sizes.res, "iw": sizes.iw, "w": sizes.w},
                  "work_per_function": sizes.per_function, "context_bytes_lp64": shape.context_bytes()},
        "parameters": layout.to_dict(), "replay": {"samples": int(len(replay.sample)), "seconds": replay.seconds,
                                                   "check_rtol": replay.check_rtol, "columns": list(replay.sample_columns),
                                                   "notes": list(replay.notes)},
        "statuses": {name: code for code, (name, _) in enumerate(STATUSES)}, **info.extra,
    }
    files[MANIFEST] = json.dumps(manifest, indent=2) + "\n"
    files["README.md"] = _readme(subs, spec, model, layout, p_default, values, replay, info, sizes, shape)
    return files


def _csv(columns, rows: np.ndarray) -> str:
    lines = [",".join(columns)]
    lines += [",".join(format(float(x), ".17g") for x in row) for row in np.asarray(rows, dtype=float)]
    return "\n".join(lines) + "\n"


def write_package(files: dict[str, str], out: Path) -> Path:
    """Install ``files`` as the folder ``out``, atomically: written in a temporary sibling folder
    and renamed into place, so ``out`` is never half-written.

    ``out`` may be missing, an empty folder (as ``ospnn export`` creates it once its arguments
    are checked) or an earlier export (a folder with ``ospnn-export.json``), which is replaced
    (moved aside, the new one renamed in, the old one removed). Every write goes through
    :mod:`ospnn.core.files`: the temporary folder is made and tried by
    :func:`~ospnn.core.files.make_folder`, each file written whole by
    :func:`~ospnn.core.files.write_atomic`.

    Raises
    ------
    ExportError
        ``out`` is a file, or a folder with other content.
    ospnn.core.errors.WriteError
        A file or folder cannot be written (no space, read-only, ...): one line naming the path
        and the reason; ``out`` is left as it was, and no temporary folder behind.
    """
    out = Path(out)
    check_output(out)
    tmp = out.with_name(f"{out.name[:100]}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    make_folder(tmp, f"--out {out}: the package's temporary folder")
    try:
        for rel, text in files.items():
            write_atomic(tmp / rel, text)
        stale = None
        try:
            if out.exists():
                stale = out.with_name(f"{out.name[:100]}.stale-{os.getpid()}-{uuid.uuid4().hex[:8]}")
                os.rename(out, stale)
            os.rename(tmp, out)
        except OSError as exc:
            if stale is not None and not out.exists():  # put the earlier export back
                with contextlib.suppress(OSError):
                    os.rename(stale, out)
            raise WriteError(f"cannot write {out}: {os_reason(exc)}") from None
        if stale is not None:
            shutil.rmtree(stale, ignore_errors=True)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return out


def check_output(out: Path) -> None:
    """Refuse an ``--out`` the package cannot be written to (before any work).

    Raises
    ------
    ExportError
        A file, a non-empty folder that is not an earlier export, or a folder that cannot be read.
    """
    out = Path(out)
    try:
        if out.exists() and not out.is_dir():
            raise ExportError(f"--out {out}: exists and is a file, not a folder")
        if out.is_dir() and any(out.iterdir()) and not (out / MANIFEST).is_file():
            raise ExportError(f"--out {out}: a folder with other content (no {MANIFEST}); give a new or empty "
                              "folder, or an earlier export to replace")
    except OSError as exc:
        raise ExportError(f"--out {out}: {os_reason(exc)}") from None

# ----------------------------------------------------------------------------- C API


def _header(s: dict, spec: ExportSpec) -> str:
    statuses = "\n".join(f"  {s['U']}_{name} = {code}, /* {_ascii(text)} */" for code, (name, text) in enumerate(STATUSES))
    if spec.reference == "external":
        m = s["m"]
        ref_fields = (f"  ${{P}}_real x_des[3];        /* desired end-effector position, base frame (m) */\n"
                      f"  ${{P}}_real R_des[9];        /* desired orientation, rotation matrix column-major */\n"
                      f"  ${{P}}_real xd_des[{m}];        /* desired velocity: linear (m/s){', angular (rad/s)' if m == 6 else ''} */\n"
                      f"  ${{P}}_real xdd_des[{m}];       /* desired acceleration (m/s^2{', rad/s^2' if m == 6 else ''}) */\n")
    else:
        ref_fields = ""
    return Template(Template(_HEADER).safe_substitute(statuses=statuses, ref_fields=ref_fields)).substitute(s)


def _source(s: dict, spec: ExportSpec, n: int, q_index: tuple[int, ...]) -> str:
    if q_index:
        rest = ("  static const int q_index[${U}_N] = {" + ", ".join(map(str, q_index)) + "};\n"
                "  for (int j = 0; j < ${U}_N; ++j) ctx->se[0][q_index[j]] = q[j];\n")
    else:
        rest = "  /* the ideal estimator keeps no position */\n"
    if spec.reference == "external":
        ref_copy = ("  memcpy(ctx->ref, in->x_des, sizeof in->x_des);\n"
                    "  memcpy(ctx->ref + 3, in->R_des, sizeof in->R_des);\n"
                    "  memcpy(ctx->ref + 12, in->xd_des, sizeof in->xd_des);\n"
                    "  memcpy(ctx->ref + 12 + ${U}_M, in->xdd_des, sizeof in->xdd_des);\n"
                    "  for (int i = 0; i < ${U}_N_REF; ++i)\n"
                    "    if (!isfinite(ctx->ref[i])) return finish(ctx, out, ${U}_BAD_INPUT, -1);\n")
        mon_args = "  ctx->arg[0] = out->q_hat;\n  ctx->arg[1] = &in->t;\n  ctx->arg[2] = ctx->ref;\n  ctx->arg[3] = p + ${U}_PARAM_CTRL;\n"
        ctrl_ref = "  ctx->arg[4] = ctx->ref;\n  ctx->arg[5] = p + ${U}_PARAM_CTRL;\n"
    else:
        ref_copy = ""
        mon_args = "  ctx->arg[0] = out->q_hat;\n  ctx->arg[1] = &in->t;\n  ctx->arg[2] = p + ${U}_PARAM_CTRL;\n"
        ctrl_ref = "  ctx->arg[4] = p + ${U}_PARAM_CTRL;\n"
    texts = ",\n  ".join(_c_string(text) for _, text in STATUSES)
    text = Template(_SOURCE).safe_substitute(rest_at=rest, ref_copy=ref_copy, monitor_args=mon_args,
                                             ctrl_ref=ctrl_ref, status_texts=texts,
                                             status_len=max(len(_ascii(t)) for _, t in STATUSES) + 1)
    return Template(text).substitute(s)


def _params_source(s: dict, layout: ParameterLayout, p: np.ndarray, spec: ExportSpec) -> str:
    values = [_number(x) for x in p]
    rows = [", ".join(values[i:i + 4]) for i in range(0, len(values), 4)]
    table = []
    for e, sl in zip(layout.entries, layout.slices().values()):
        table.append(f"  {{{_c_string(e.name)}, {sl.start}, {e.size}, {e.shape[0]}, {e.shape[1]}, "
                     f"{_c_string(e.unit)}, {_c_string(e.doc)}}},")
    return Template(_PARAMS).substitute(s, values=",\n  ".join(rows), table="\n".join(table))


def _wrapper(s: dict, spec: ExportSpec, m: int) -> str:
    if spec.reference == "external":
        ref_members = (f"  std::array<real, 3> desired_position{{}};      ///< m, base frame\n"
                       f"  std::array<real, 9> desired_orientation{{}};   ///< rotation matrix, column-major\n"
                       f"  std::array<real, {m}> desired_velocity{{}};     ///< m/s (then rad/s)\n"
                       f"  std::array<real, {m}> desired_acceleration{{}}; ///< m/s^2 (then rad/s^2)\n")
        ref_copy = ("    std::copy(desired_position.begin(), desired_position.end(), in_.x_des);\n"
                    "    std::copy(desired_orientation.begin(), desired_orientation.end(), in_.R_des);\n"
                    "    std::copy(desired_velocity.begin(), desired_velocity.end(), in_.xd_des);\n"
                    "    std::copy(desired_acceleration.begin(), desired_acceleration.end(), in_.xdd_des);\n")
    else:
        ref_members = ref_copy = ""
    return Template(Template(_WRAPPER).safe_substitute(ref_members=ref_members, ref_copy=ref_copy)).substitute(s)


_HEADER = r"""/* $P.h: the $controller controller with the $estimator velocity estimator ($reference reference,
 * $real), exported by ospnn $version from the configuration with digest $digest (CasADi $casadi).
 *
 * C99, no dependency beyond libm. Every byte of state is in the context struct (its arrays are
 * sized by the macros below); nothing is ever allocated; no mutable globals (the default
 * parameters and their table are const); re-entrant: one context per controller instance, any
 * number of contexts in one process. A context holds no pointer into itself between calls, so a
 * byte copy of an initialised context is a valid context. See README.md.
 */
#ifndef ${U}_H
#define ${U}_H

#ifdef __cplusplus
extern "C" {
#endif

typedef $real ${P}_real;          /* every number of the API (SI units) */
typedef long long int ${P}_int;   /* CasADi's casadi_int (integer work array) */

#define ${U}_N $n                  /* joints */
#define ${U}_M $m                  /* task rows: 6 (pose) or 3 (position) */
#define ${U}_N_DIAG $nd             /* diagnostics: |W| of the M, B, g, f networks, |V| of the same, |r|; nn: its hidden layers */
#define ${U}_NS $ns                /* controller state numbers (integral, NN weights) */
#define ${U}_NSE $nse               /* estimator state numbers */
#define ${U}_N_REF $n_ref              /* numbers of the external reference (0: builtin circle) */
#define ${U}_N_PARAMS $n_params           /* numbers in the parameter vector */
#define ${U}_N_PARAM_ENTRIES $n_entries    /* named entries of the parameter vector */
#define ${U}_PERIOD $period        /* sample period (s): the rate the controller was designed for, $rate Hz */
#define ${U}_READS_DQ $reads_dq            /* 1: the step reads in->dq (the ideal estimator passes it through) */
#define ${U}_READS_TAU_APPLIED $reads_tau  /* 1: the step reads in->tau_applied (the model observer) */
#define ${U}_EXTERNAL_REFERENCE $external  /* 1: the desired motion is an input */
#define ${U}_CONTEXT_BYTES_LP64 $context_bytes  /* sizeof(${P}_ctx) on LP64 targets (x86-64, aarch64) */

/* Work array sizes: the largest of CasADi's reports over the three generated functions. */
#define ${U}_SZ_ARG $sz_arg
#define ${U}_SZ_RES $sz_res
#define ${U}_SZ_IW $sz_iw
#define ${U}_SZ_W $sz_w

/* Offsets of the blocks of the parameter vector (see ${P}_param_table for every entry). */
#define ${U}_PARAM_CTRL $off_ctrl
#define ${U}_PARAM_EST $off_est
#define ${U}_PARAM_BLOWUP_TORQUE $off_blowup
#define ${U}_PARAM_MAX_CONDITION $off_cond
#define ${U}_PARAM_MAX_WEIGHT_NORM $off_wnorm
#define ${U}_PARAM_INIT_CTRL_STATE $off_s0
#define ${U}_PARAM_INIT_EST_STATE $off_se0

/* Status of every call. On any status but OK the step changes nothing in the context and
 * out->tau is the last safe torque: the one the last successful step returned (0 before
 * any). */
enum {
$statuses
};

/* One sample's inputs (SI units). */
typedef struct {
  ${P}_real t;                 /* sample time (s) from the start of the trajectory */
  ${P}_real q[${U}_N];          /* measured joint positions (rad), as the encoders give them */
  ${P}_real dq[${U}_N];         /* measured joint velocities (rad/s): read only when ${U}_READS_DQ */
  const ${P}_real *tau_applied; /* read only when ${U}_READS_TAU_APPLIED: the torque applied over the
                                  period that just ended (${U}_N values, N m); NULL: the torque
                                  the last step returned, held (exact when the drive applies
                                  the command at once and unsaturated) */
$ref_fields} ${P}_in;

/* One sample's outputs. */
typedef struct {
  ${P}_real tau[${U}_N];        /* joint torque command (N m); on an error status the last safe one */
  ${P}_real e[6];              /* pose error xd - x at the estimated pose: position (m), orientation (rad) */
  ${P}_real diag[${U}_N_DIAG];   /* |W| M, B, g, f; |V| M, B, g, f; |r| (zeros for id and pdg); nn: sigma of each network */
  ${P}_real q_hat[${U}_N];      /* position the controller saw (rad) */
  ${P}_real dq_hat[${U}_N];     /* velocity the controller saw (rad/s) */
  int joint;                  /* the offending joint for BAD_INPUT and TORQUE, else -1 */
} ${P}_out;

/* One named entry of the parameter vector: numbers [offset, offset + size), rows x cols column-major.
 * The texts are arrays, not pointers, so the table needs no relocation (it stays in .rodata). */
typedef struct {
  char name[$name_len];
  int offset, size, rows, cols;
  char unit[$unit_len];
  char doc[$doc_len];
} ${P}_param_info;

extern const ${P}_real ${P}_default_params[${U}_N_PARAMS];
extern const ${P}_param_info ${P}_param_table[${U}_N_PARAM_ENTRIES];

/* The context: declare it anywhere (static, on the stack, in your own struct); its members are
 * private. ${U}_CONTEXT_BYTES_LP64 bytes on LP64 targets. */
typedef struct {
  ${P}_real params[${U}_N_PARAMS];
  ${P}_real s[2][${U}_NS];      /* controller state: current and next (toggled by cur) */
  ${P}_real se[2][${U}_NSE];    /* estimator state: current and next */
  ${P}_real tau[${U}_N];        /* last safe torque */
  ${P}_real tau_next[${U}_N];
  ${P}_real gram[${U}_M * ${U}_M];
  ${P}_real ref[${U}_N_REF > 0 ? ${U}_N_REF : 1];
  const ${P}_real *arg[${U}_SZ_ARG];
  ${P}_real *res[${U}_SZ_RES];
  ${P}_int iw[${U}_SZ_IW];
  long steps;                 /* successful steps since reset */
  unsigned magic;
  int cur;
  ${P}_real w[${U}_SZ_W];       /* the generated functions' temporaries */
} ${P}_ctx;

/* Initialise ctx with params (${U}_N_PARAMS numbers, copied) or, NULL, ${P}_default_params;
 * then reset. BAD_PARAM for a value that is not finite, SIZE when the linked generated code
 * needs larger work arrays than these macros. */
int ${P}_init(${P}_ctx *ctx, const ${P}_real *params);
/* Back to the initial state: the controller's (integral, NN weights) from init.ctrl_state, the
 * estimator's from init.est_state (at rest at the configuration's q0), torque 0. */
int ${P}_reset(${P}_ctx *ctx);
/* reset, with the estimator at rest at q instead (start where the robot is). */
int ${P}_reset_at(${P}_ctx *ctx, const ${P}_real q[${U}_N]);
/* One sample: in -> out. Returns a status; see the enum. Every in and out field in SI units. */
int ${P}_step(${P}_ctx *ctx, const ${P}_in *in, ${P}_out *out);
/* Set or read number `index` of the context's parameter vector (see ${P}_param_table); a change
 * of an init.* entry takes effect at the next reset. */
int ${P}_set_param(${P}_ctx *ctx, int index, ${P}_real value);
int ${P}_get_param(const ${P}_ctx *ctx, int index, ${P}_real *value);
/* Offset of the entry called name (e.g. "ctrl.kv"), -1 when there is none. */
int ${P}_param_index(const char *name);
/* The text of a status code. */
const char *${P}_status_text(int status);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif
"""

_SOURCE = r"""/* $P.c: the step of the $controller controller with the $estimator estimator, around the
 * CasADi-generated functions of ${P}_generated.c. Exported by ospnn $version. See $P.h.
 *
 * Each sample, as the simulation loop (ospnn's sim/loop.c) does: the estimator gets the
 * measured q, dq, the torque applied over the period that just ended and its state; the
 * controller gets the estimate, t and its state. The next states go to the other half of
 * each double buffer and become current only when every check passed, so a failed step
 * changes nothing.
 */
#include <math.h>
#include <string.h>

#include "$P.h"
#include "${P}_generated.h"

/* the generated code and the API agree on the number types (a negative array size otherwise) */
typedef char ${P}_real_matches[sizeof(casadi_real) == sizeof(${P}_real) ? 1 : -1];
typedef char ${P}_int_matches[sizeof(casadi_int) == sizeof(${P}_int) ? 1 : -1];

#define ${U}_MAGIC $magic

static const char status_texts[][$status_len] = { /* arrays: no relocation, .rodata */
  $status_texts
};

const char *${P}_status_text(int status) {
  if (status < 0 || status >= (int)(sizeof status_texts / sizeof status_texts[0])) return "unknown status";
  return status_texts[status];
}

/* the sizes one generated function reports through its _work function fit the context's */
static int fits(int (*work)(casadi_int *, casadi_int *, casadi_int *, casadi_int *)) {
  casadi_int arg = 0, res = 0, iw = 0, w = 0;
  work(&arg, &res, &iw, &w);
  return arg <= ${U}_SZ_ARG && res <= ${U}_SZ_RES && iw <= ${U}_SZ_IW && w <= ${U}_SZ_W;
}

int ${P}_init(${P}_ctx *ctx, const ${P}_real *params) {
  const ${P}_real *src = params ? params : ${P}_default_params;
  if (!ctx) return ${U}_BAD_PARAM;
  ctx->magic = 0;
  for (int i = 0; i < ${U}_N_PARAMS; ++i)
    if (!isfinite(src[i])) return ${U}_BAD_PARAM;
  if (!fits(${P}_est_work) || !fits(${P}_ctrl_work) || !fits(${P}_monitor_work)) return ${U}_SIZE;
  memcpy(ctx->params, src, sizeof ctx->params);
  ctx->magic = ${U}_MAGIC;
  return ${P}_reset(ctx);
}

int ${P}_reset(${P}_ctx *ctx) {
  if (!ctx || ctx->magic != ${U}_MAGIC) return ${U}_UNINITIALISED;
  memcpy(ctx->s[0], ctx->params + ${U}_PARAM_INIT_CTRL_STATE, sizeof ctx->s[0]);
  memcpy(ctx->se[0], ctx->params + ${U}_PARAM_INIT_EST_STATE, sizeof ctx->se[0]);
  memset(ctx->tau, 0, sizeof ctx->tau);
  ctx->cur = 0;
  ctx->steps = 0;
  return ${U}_OK;
}

int ${P}_reset_at(${P}_ctx *ctx, const ${P}_real q[${U}_N]) {
  int status;
  if (!q) return ${U}_BAD_INPUT;
  for (int j = 0; j < ${U}_N; ++j)
    if (!isfinite(q[j])) return ${U}_BAD_INPUT; /* before the reset: a refused call changes nothing */
  status = ${P}_reset(ctx);
  if (status != ${U}_OK) return status;
$rest_at  return ${U}_OK;
}

int ${P}_set_param(${P}_ctx *ctx, int index, ${P}_real value) {
  if (!ctx || ctx->magic != ${U}_MAGIC) return ${U}_UNINITIALISED;
  if (index < 0 || index >= ${U}_N_PARAMS || !isfinite(value)) return ${U}_BAD_PARAM;
  ctx->params[index] = value;
  return ${U}_OK;
}

int ${P}_get_param(const ${P}_ctx *ctx, int index, ${P}_real *value) {
  if (!ctx || ctx->magic != ${U}_MAGIC) return ${U}_UNINITIALISED;
  if (index < 0 || index >= ${U}_N_PARAMS || !value) return ${U}_BAD_PARAM;
  *value = ctx->params[index];
  return ${U}_OK;
}

int ${P}_param_index(const char *name) {
  if (!name) return -1;
  for (int i = 0; i < ${U}_N_PARAM_ENTRIES; ++i)
    if (strcmp(${P}_param_table[i].name, name) == 0) return ${P}_param_table[i].offset;
  return -1;
}

/* cond(J) = sqrt(lmax / lmin) of the Gram matrix J J^T (m x m, column-major, symmetric): its
 * eigenvalues by cyclic Jacobi rotations in double on the upper triangle (Rutishauser's form, as
 * in Numerical Recipes' jacobi), at most 50 sweeps, so the time is bounded (5 to 8 for m = 6).
 * An off-diagonal entry negligible beside both diagonal entries is set to 0, so the small
 * eigenvalue keeps its relative accuracy. HUGE_VAL when J J^T is singular or not finite. */
static double condition_number(const ${P}_real *gram) {
  enum { M = ${U}_M };
  double a[M][M], lmin, lmax;
  for (int i = 0; i < M; ++i)
    for (int j = i; j < M; ++j) a[i][j] = gram[i + j * M];
  for (int sweep = 0; sweep < 50; ++sweep) {
    double off = 0;
    for (int p = 0; p < M - 1; ++p)
      for (int q = p + 1; q < M; ++q) off += fabs(a[p][q]);
    if (!(off > 0)) break; /* diagonal, or NaN */
    for (int p = 0; p < M - 1; ++p)
      for (int q = p + 1; q < M; ++q) {
        double apq = a[p][q], g = 100 * fabs(apq), theta, t, c, s, tau;
        if (sweep > 3 && fabs(a[p][p]) + g == fabs(a[p][p]) && fabs(a[q][q]) + g == fabs(a[q][q])) {
          a[p][q] = 0;
          continue;
        }
        if (apq == 0) continue;
        theta = 0.5 * (a[q][q] - a[p][p]) / apq;
        t = 1 / (fabs(theta) + sqrt(1 + theta * theta));
        if (theta < 0) t = -t;
        c = 1 / sqrt(1 + t * t);
        s = t * c;
        tau = s / (1 + c);
        a[p][p] -= t * apq;
        a[q][q] += t * apq;
        a[p][q] = 0;
        for (int j = 0; j < M; ++j) {
          double *x, *y, u, v;
          if (j == p || j == q) continue;
          x = j < p ? &a[j][p] : &a[p][j];
          y = j < q ? &a[j][q] : &a[q][j];
          u = *x;
          v = *y;
          *x = u - s * (v + u * tau);
          *y = v + s * (u - v * tau);
        }
      }
  }
  lmin = lmax = a[0][0];
  for (int i = 1; i < M; ++i) {
    lmin = a[i][i] < lmin ? a[i][i] : lmin;
    lmax = a[i][i] > lmax ? a[i][i] : lmax;
  }
  if (!(lmin > 0) || !isfinite(lmax)) return HUGE_VAL;
  return sqrt(lmax / lmin);
}

/* cond(J) <= limit, decided exactly and cheaply: |J J^T|_F >= lmax, so a Cholesky factorisation
 * of J J^T - (|J J^T|_F / limit^2) I that succeeds proves lmin > lmax / limit^2, i.e. cond(J) <
 * limit (about 0.1 us for m = 6). It fails only when cond(J) > limit / m^(1/4); then the
 * eigenvalues decide (condition_number, a few us). */
static int within_condition(const ${P}_real *gram, double limit) {
  enum { M = ${U}_M };
  double a[M][M], fro = 0, shift;
  if (!(limit >= 1)) return 0; /* cond(J) >= 1 */
  for (int i = 0; i < M; ++i)
    for (int j = 0; j < M; ++j) {
      a[i][j] = gram[i + j * M];
      fro += a[i][j] * a[i][j];
    }
  shift = sqrt(fro) / (limit * limit);
  for (int j = 0; j < M; ++j) { /* a's lower triangle becomes L */
    double d = a[j][j] - shift;
    for (int k = 0; k < j; ++k) d -= a[j][k] * a[j][k];
    if (!(d > 0)) return condition_number(gram) <= limit; /* or NaN: HUGE_VAL, refused */
    a[j][j] = sqrt(d);
    for (int i = j + 1; i < M; ++i) {
      double x = a[i][j];
      for (int k = 0; k < j; ++k) x -= a[i][k] * a[j][k];
      a[i][j] = x / a[j][j];
    }
  }
  return 1;
}

/* out->tau is the last safe torque whatever the status */
static int finish(const ${P}_ctx *ctx, ${P}_out *out, int status, int joint) {
  memcpy(out->tau, ctx->tau, sizeof out->tau);
  out->joint = joint;
  return status;
}

static int finite_all(const ${P}_real *x, int n, int *first) {
  for (int i = 0; i < n; ++i)
    if (!isfinite(x[i])) {
      *first = i;
      return 0;
    }
  return 1;
}

int ${P}_step(${P}_ctx *ctx, const ${P}_in *in, ${P}_out *out) {
  const ${P}_real *p, *tau_applied;
  int cur, nxt, bad = -1;
  if (!out) return ${U}_BAD_PARAM;
  if (!ctx || ctx->magic != ${U}_MAGIC) {
    memset(out, 0, sizeof *out); /* nothing safe to hold: zero torque */
    out->joint = -1;
    return ${U}_UNINITIALISED;
  }
  memset(out->e, 0, sizeof out->e); /* fields a failed step does not reach stay 0 */
  memset(out->diag, 0, sizeof out->diag);
  memset(out->q_hat, 0, sizeof out->q_hat);
  memset(out->dq_hat, 0, sizeof out->dq_hat);
  if (!in) return finish(ctx, out, ${U}_BAD_INPUT, -1);
  p = ctx->params;
  cur = ctx->cur;
  nxt = 1 - cur;
  tau_applied = in->tau_applied ? in->tau_applied : ctx->tau;
  /* inputs: only what this package reads */
  if (!isfinite(in->t)) return finish(ctx, out, ${U}_BAD_INPUT, -1);
  if (!finite_all(in->q, ${U}_N, &bad)) return finish(ctx, out, ${U}_BAD_INPUT, bad);
  if (${U}_READS_DQ && !finite_all(in->dq, ${U}_N, &bad)) return finish(ctx, out, ${U}_BAD_INPUT, bad);
  if (${U}_READS_TAU_APPLIED && in->tau_applied && !finite_all(in->tau_applied, ${U}_N, &bad))
    return finish(ctx, out, ${U}_BAD_INPUT, bad);
$ref_copy
  /* estimator: est(q_meas, dq, tau_applied, s_est, p_est) -> (q_hat, dq_hat, s_est_next) */
  ctx->arg[0] = in->q;
  ctx->arg[1] = in->dq;
  ctx->arg[2] = tau_applied;
  ctx->arg[3] = ctx->se[cur];
  ctx->arg[4] = p + ${U}_PARAM_EST;
  ctx->res[0] = out->q_hat;
  ctx->res[1] = out->dq_hat;
  ctx->res[2] = ctx->se[nxt];
  ${P}_est(ctx->arg, ctx->res, ctx->iw, ctx->w, 0);
  if (!finite_all(out->q_hat, ${U}_N, &bad) || !finite_all(out->dq_hat, ${U}_N, &bad) ||
      !finite_all(ctx->se[nxt], ${U}_NSE, &bad))
    return finish(ctx, out, ${U}_ESTIMATOR, -1);

  /* singularity: monitor(q_hat, t, [ref,] p_ctrl) -> (e, J J^T) */
$monitor_args  ctx->res[0] = out->e;
  ctx->res[1] = ctx->gram;
  ${P}_monitor(ctx->arg, ctx->res, ctx->iw, ctx->w, 0);
  if (!within_condition(ctx->gram, (double)p[${U}_PARAM_MAX_CONDITION])) return finish(ctx, out, ${U}_SINGULAR, -1);

  /* controller: ctrl(q_hat, dq_hat, t, s, [ref,] p_ctrl) -> (tau, s_next, diag) */
  ctx->arg[0] = out->q_hat;
  ctx->arg[1] = out->dq_hat;
  ctx->arg[2] = &in->t;
  ctx->arg[3] = ctx->s[cur];
$ctrl_ref  ctx->res[0] = ctx->tau_next;
  ctx->res[1] = ctx->s[nxt];
  ctx->res[2] = out->diag;
  ${P}_ctrl(ctx->arg, ctx->res, ctx->iw, ctx->w, 0);
  for (int i = 0; i < ${U}_N; ++i)
    if (!isfinite(ctx->tau_next[i]) || fabs(ctx->tau_next[i]) > p[${U}_PARAM_BLOWUP_TORQUE])
      return finish(ctx, out, ${U}_TORQUE, i);
  for (int i = 0; i < $weight_norms; ++i) /* the NN's weight norms */
    if (!(out->diag[i] <= p[${U}_PARAM_MAX_WEIGHT_NORM])) return finish(ctx, out, ${U}_WEIGHTS, -1);
  if (!finite_all(ctx->s[nxt], ${U}_NS, &bad)) return finish(ctx, out, ${U}_WEIGHTS, -1);

  /* every check passed: the next states become current, the torque the last safe one */
  ctx->cur = nxt;
  memcpy(ctx->tau, ctx->tau_next, sizeof ctx->tau);
  ctx->steps++;
  return finish(ctx, out, ${U}_OK, -1);
}
"""

_PARAMS = r"""/* ${P}_params.c: the exported configuration's parameter vector (digest $digest) and its table.
 * Generated by ospnn $version; SI units. */
#include "$P.h"

const ${P}_real ${P}_default_params[${U}_N_PARAMS] = {
  $values
};

/* name, offset, size, rows, cols (column-major), unit, meaning */
const ${P}_param_info ${P}_param_table[${U}_N_PARAM_ENTRIES] = {
$table
};
"""

_WRAPPER = r"""// $P.hpp: header-only C++17 wrapper of $P.h, shaped like a ros2_control controller:
// construct (configure), activate(time) when the controller starts, update(time, period) every
// cycle with the state interfaces (position, velocity) filled, then read the command interface
// (effort). RAII: the context is a member, so there is nothing to release; no allocation, no
// exceptions, every member function noexcept. Exported by ospnn $version.
#ifndef ${U}_HPP
#define ${U}_HPP

#include <algorithm>
#include <array>
#include <cmath>

#include "$P.h"

namespace $P {

class Controller {
 public:
  using real = ${P}_real;
  static constexpr int joints = ${U}_N;
  static constexpr double period_s = ${U}_PERIOD;

  /// params: ${U}_N_PARAMS numbers, or nullptr for the exported defaults; status() says how it went.
  explicit Controller(const real *params = nullptr) noexcept : status_(${P}_init(&ctx_, params)) {}
  Controller(const Controller &) = delete;
  Controller &operator=(const Controller &) = delete;
  ~Controller() = default;

  /// Start at `time` (s): the trajectory's t = 0 is then. rest_at_position: the estimator
  /// starts at rest at the measured position (else at the configuration's q0, as in ospnn's
  /// simulation).
  int activate(double time, bool rest_at_position = true) noexcept {
    t0_ = time;
    status_ = rest_at_position ? ${P}_reset_at(&ctx_, position.data()) : ${P}_reset(&ctx_);
    return status_;
  }

  /// One control cycle, the shape of controller_interface::ControllerInterface::update(time,
  /// period): reads position (and velocity, applied_effort, the reference where this package
  /// uses them), writes effort. A period more than $period_tolerance x the sample period away
  /// from it is refused (PERIOD, effort held).
  int update(double time, double period) noexcept {
    if (!(std::fabs(period - period_s) <= $period_tolerance * period_s)) {
      status_ = ${U}_BAD_PERIOD;
      return status_;
    }
    in_.t = static_cast<real>(time - t0_);
    std::copy(position.begin(), position.end(), in_.q);
    std::copy(velocity.begin(), velocity.end(), in_.dq);
    in_.tau_applied = use_applied_effort ? applied_effort.data() : nullptr;
$ref_copy    status_ = ${P}_step(&ctx_, &in_, &out_);
    std::copy(out_.tau, out_.tau + joints, effort.begin());
    return status_;
  }

  int set_param(const char *name, int element, real value) noexcept {
    const int index = ${P}_param_index(name);
    return index < 0 ? int(${U}_BAD_PARAM) : ${P}_set_param(&ctx_, index + element, value);
  }
  int status() const noexcept { return status_; }
  const char *status_text() const noexcept { return ${P}_status_text(status_); }
  const ${P}_out &output() const noexcept { return out_; }

  // state interfaces (SI): joint position (rad), velocity (rad/s, read when ${U}_READS_DQ),
  // the effort applied over the last period (N m, read when ${U}_READS_TAU_APPLIED and
  // use_applied_effort; otherwise the last command is taken as applied)
  std::array<real, joints> position{};
  std::array<real, joints> velocity{};
  std::array<real, joints> applied_effort{};
  bool use_applied_effort = false;
$ref_members  // command interface: joint effort (N m)
  std::array<real, joints> effort{};

 private:
  ${P}_ctx ctx_;
  ${P}_in in_{};
  ${P}_out out_{};
  double t0_ = 0;
  int status_;
};

}  // namespace $P

#endif
"""

_MAKEFILE = r"""# Makefile of $P, generated by ospnn $version: the static library, the example, make check.
#   make            lib$P.a and example/replay
#   make check      replay example/sample.csv and compare with example/expected.csv
#   make bench      time the step over BENCH_STEPS replayed samples
# CFLAGS may be overridden (make CFLAGS="..."); keep -std=c99 and no -ffast-math: the check
# is bit-exact for a double package unless the compiler contracts a*b+c into an FMA
# (-march=native with -ffp-contract=fast); then run make check CHECK_RTOL=1e-9.
CC ?= cc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -pedantic
AR ?= ar
LDLIBS = -lm
CHECK_RTOL = $check_rtol
BENCH_STEPS = 1000000

NAME = $P
LIB = lib$$(NAME).a
OBJECTS = $$(NAME).o $$(NAME)_params.o $$(NAME)_generated.o

all: $$(LIB) example/replay

$$(LIB): $$(OBJECTS)
	$$(AR) rcs $$@ $$(OBJECTS)

$$(NAME).o: $$(NAME).c $$(NAME).h $$(NAME)_generated.h
	$$(CC) $$(CFLAGS) -I. -c $$(NAME).c -o $$@

$$(NAME)_params.o: $$(NAME)_params.c $$(NAME).h
	$$(CC) $$(CFLAGS) -I. -c $$(NAME)_params.c -o $$@

$$(NAME)_generated.o: $$(NAME)_generated.c
	$$(CC) $$(CFLAGS) -c $$(NAME)_generated.c -o $$@

example/replay: example/replay.c example/csv.h $$(LIB)
	$$(CC) $$(CFLAGS) -I. -o $$@ example/replay.c $$(LIB) $$(LDLIBS)

example/bench: example/bench.c example/csv.h $$(LIB)
	$$(CC) $$(CFLAGS) -I. -o $$@ example/bench.c $$(LIB) $$(LDLIBS)

check: example/replay
	./example/replay example/sample.csv example/replayed.csv example/expected.csv $$(CHECK_RTOL)

bench: example/bench
	./example/bench example/sample.csv $$(BENCH_STEPS)

clean:
	rm -f $$(OBJECTS) $$(LIB) example/replay example/bench example/replayed.csv

.PHONY: all check bench clean
"""

_CMAKE = r"""# CMakeLists.txt of $P, generated by ospnn $version: the static library, the example and
# the check as a test (cmake -S . -B build && cmake --build build && ctest --test-dir build).
cmake_minimum_required(VERSION 3.10)
project($P C)

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)

add_library($P STATIC $P.c ${P}_params.c ${P}_generated.c)
target_include_directories($P PUBLIC $${CMAKE_CURRENT_SOURCE_DIR})
find_library(${U}_LIBM m)
if(${U}_LIBM)
  target_link_libraries($P PUBLIC $${${U}_LIBM})
endif()

option(${U}_EXAMPLES "build the replay example and its check" ON)
if(${U}_EXAMPLES)
  add_executable(${P}_replay example/replay.c)
  target_link_libraries(${P}_replay PRIVATE $P)
  add_executable(${P}_bench example/bench.c)
  target_link_libraries(${P}_bench PRIVATE $P)
  enable_testing()
  add_test(NAME ${P}_check
           COMMAND ${P}_replay $${CMAKE_CURRENT_SOURCE_DIR}/example/sample.csv
                   $${CMAKE_CURRENT_BINARY_DIR}/replayed.csv
                   $${CMAKE_CURRENT_SOURCE_DIR}/example/expected.csv $check_rtol)
endif()
"""

_CSV = r"""/* example/csv.h: reading the replay CSV files without allocating (fixed line buffer). */
#ifndef ${U}_CSV_H
#define ${U}_CSV_H

#include <stdio.h>
#include <stdlib.h>

#include "$P.h"

#define ${U}_LINE 16384

/* The numbers of one sample row: t, q (N), dq (N, when READS_DQ), tau_applied (N, when
 * READS_TAU_APPLIED), the reference (N_REF, when EXTERNAL_REFERENCE). */
#define ${U}_SAMPLE_COLUMNS (1 + ${U}_N + ${U}_READS_DQ * ${U}_N + ${U}_READS_TAU_APPLIED * ${U}_N + ${U}_N_REF)

/* Parse up to max comma-separated numbers of line into x; return how many were read. */
static int csv_numbers(char *line, double *x, int max) {
  int count = 0;
  char *p = line, *end;
  while (count < max) {
    double v = strtod(p, &end);
    if (end == p) break;
    x[count++] = v;
    p = end;
    while (*p == ',' || *p == ' ') ++p;
  }
  return count;
}

/* Fill in from one sample row (x: ${U}_SAMPLE_COLUMNS numbers); tau_applied points into storage. */
static void csv_sample(const double *x, ${P}_in *in, ${P}_real *tau_applied) {
  int c = 0;
  in->t = (${P}_real)x[c++];
  for (int j = 0; j < ${U}_N; ++j) in->q[j] = (${P}_real)x[c++];
  for (int j = 0; j < ${U}_N; ++j) in->dq[j] = ${U}_READS_DQ ? (${P}_real)x[c++] : 0;
  in->tau_applied = 0;
  if (${U}_READS_TAU_APPLIED) {
    for (int j = 0; j < ${U}_N; ++j) tau_applied[j] = (${P}_real)x[c++];
    in->tau_applied = tau_applied;
  }
#if ${U}_EXTERNAL_REFERENCE
  for (int j = 0; j < 3; ++j) in->x_des[j] = (${P}_real)x[c++];
  for (int j = 0; j < 9; ++j) in->R_des[j] = (${P}_real)x[c++];
  for (int j = 0; j < ${U}_M; ++j) in->xd_des[j] = (${P}_real)x[c++];
  for (int j = 0; j < ${U}_M; ++j) in->xdd_des[j] = (${P}_real)x[c++];
#endif
}

#endif
"""

_REPLAY = r"""/* example/replay.c: replay a CSV of sensor samples through ${P}_step and write the torques.
 *
 *   replay SAMPLE.csv OUT.csv [EXPECTED.csv RTOL]
 *
 * SAMPLE.csv: a header line, then one row per sample: t (s), q measured (rad) x N, then dq
 * (rad/s) x N when ${U}_READS_DQ, the applied torque of the period that just ended (N m) x N
 * when ${U}_READS_TAU_APPLIED, the desired motion when ${U}_EXTERNAL_REFERENCE.
 * OUT.csv: t, tau (N m) x N, status. With EXPECTED.csv, compare: same rows, same statuses and
 * |tau - expected| <= RTOL x the joint's peak |expected| (RTOL 0: bit-identical); exit 1 if not.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "csv.h"

static int peaks(const char *path, double *peak) {
  static char line[${U}_LINE];
  double x[${U}_N + 2];
  FILE *f = fopen(path, "r");
  if (!f) return 0;
  for (int j = 0; j < ${U}_N; ++j) peak[j] = 0;
  if (!fgets(line, sizeof line, f)) { fclose(f); return 0; }
  while (fgets(line, sizeof line, f))
    if (csv_numbers(line, x, ${U}_N + 2) == ${U}_N + 2)
      for (int j = 0; j < ${U}_N; ++j) peak[j] = fabs(x[1 + j]) > peak[j] ? fabs(x[1 + j]) : peak[j];
  fclose(f);
  return 1;
}

int main(int argc, char **argv) {
  static char line[${U}_LINE], eline[${U}_LINE];
  static ${P}_ctx ctx;
  double x[${U}_SAMPLE_COLUMNS], ex[${U}_N + 2], peak[${U}_N], worst = 0;
  ${P}_real tau_applied[${U}_N];
  ${P}_in in;
  ${P}_out out;
  FILE *samples, *outf, *expected = 0;
  long rows = 0, mismatches = 0;
  double rtol = 0;
  int status;
  if (argc != 3 && argc != 5) {
    fprintf(stderr, "usage: %s SAMPLE.csv OUT.csv [EXPECTED.csv RTOL]\n", argv[0]);
    return 2;
  }
  memset(&in, 0, sizeof in);
  status = ${P}_init(&ctx, NULL);
  if (status != ${U}_OK) {
    fprintf(stderr, "init: %s\n", ${P}_status_text(status));
    return 2;
  }
  samples = fopen(argv[1], "r");
  outf = fopen(argv[2], "w");
  if (!samples || !outf || !fgets(line, sizeof line, samples)) {
    fprintf(stderr, "cannot read %s or write %s\n", argv[1], argv[2]);
    return 2;
  }
  if (argc == 5) {
    rtol = atof(argv[4]);
    expected = fopen(argv[3], "r");
    if (!expected || !peaks(argv[3], peak) || !fgets(eline, sizeof eline, expected)) {
      fprintf(stderr, "cannot read %s\n", argv[3]);
      return 2;
    }
  }
  fprintf(outf, "t");
  for (int j = 0; j < ${U}_N; ++j) fprintf(outf, ",tau_%d", j + 1);
  fprintf(outf, ",status\n");
  while (fgets(line, sizeof line, samples)) {
    if (csv_numbers(line, x, ${U}_SAMPLE_COLUMNS) != ${U}_SAMPLE_COLUMNS) {
      fprintf(stderr, "%s row %ld: expected %d numbers\n", argv[1], rows + 1, ${U}_SAMPLE_COLUMNS);
      return 2;
    }
    csv_sample(x, &in, tau_applied);
    status = ${P}_step(&ctx, &in, &out);
    fprintf(outf, "%.17g", x[0]);
    for (int j = 0; j < ${U}_N; ++j) fprintf(outf, ",%.17g", (double)out.tau[j]);
    fprintf(outf, ",%d\n", status);
    if (expected) {
      int ok = fgets(eline, sizeof eline, expected) && csv_numbers(eline, ex, ${U}_N + 2) == ${U}_N + 2;
      ok = ok && ex[0] == x[0] && (int)ex[${U}_N + 1] == status;
      for (int j = 0; j < ${U}_N; ++j) {
        double d = fabs((double)out.tau[j] - ex[1 + j]);
        if (rtol == 0 ? (double)out.tau[j] != ex[1 + j] : d > rtol * peak[j]) ok = 0;
        if (peak[j] > 0 && d / peak[j] > worst) worst = d / peak[j];
      }
      mismatches += !ok;
    }
    rows++;
  }
  fclose(samples);
  fclose(outf);
  if (expected) {
    int extra = fgets(eline, sizeof eline, expected) != NULL;
    fclose(expected);
    if (mismatches || extra) {
      fprintf(stderr, "check FAILED: %ld of %ld rows differ from %s (largest |dtau| / peak %.3g, RTOL %g)%s\n",
              mismatches, rows, argv[3], worst, rtol, extra ? "; it has more rows" : "");
      return 1;
    }
    printf("check passed: %ld rows, largest |dtau| / peak %.3g (RTOL %g%s)\n", rows, worst, rtol,
           rtol == 0 ? ": bit-identical" : "");
  } else {
    printf("%ld rows replayed into %s\n", rows, argv[2]);
  }
  return 0;
}
"""

_BENCH = r"""/* example/bench.c: time ${P}_step over STEPS steps of the replay (the samples in a loop, the
 * context reset at each wrap), after one untimed pass; prints one line of figures.
 *
 *   bench SAMPLE.csv [STEPS]
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "csv.h"

static int by_value(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

int main(int argc, char **argv) {
  static char line[${U}_LINE];
  static ${P}_ctx ctx;
  static ${P}_in ins[100000];
  static ${P}_real taus[100000][${U}_N];
  double x[${U}_SAMPLE_COLUMNS], *us, checksum = 0;
  ${P}_out out;
  long steps = argc > 2 ? atol(argv[2]) : 1000000, count = 0, errors = 0;
  FILE *f;
  if (argc < 2 || steps < 1 || !(f = fopen(argv[1], "r")) || !fgets(line, sizeof line, f)) {
    fprintf(stderr, "usage: %s SAMPLE.csv [STEPS]\n", argv[0]);
    return 2;
  }
  while (count < 100000 && fgets(line, sizeof line, f))
    if (csv_numbers(line, x, ${U}_SAMPLE_COLUMNS) == ${U}_SAMPLE_COLUMNS) {
      memset(&ins[count], 0, sizeof ins[count]);
      csv_sample(x, &ins[count], taus[count]);
      count++;
    }
  fclose(f);
  us = malloc(sizeof(double) * (size_t)steps); /* the bench's buffer, not the controller's */
  if (!count || !us || ${P}_init(&ctx, NULL) != ${U}_OK) return 2;
  for (long k = 0; k < count; ++k) ${P}_step(&ctx, &ins[k], &out); /* warm-up */
  ${P}_reset(&ctx);
  for (long k = 0; k < steps; ++k) {
    struct timespec a, b;
    long i = k % count;
    if (i == 0 && k) ${P}_reset(&ctx);
    clock_gettime(CLOCK_MONOTONIC, &a);
    errors += ${P}_step(&ctx, &ins[i], &out) != ${U}_OK;
    clock_gettime(CLOCK_MONOTONIC, &b);
    us[k] = (double)(b.tv_sec - a.tv_sec) * 1e6 + (double)(b.tv_nsec - a.tv_nsec) * 1e-3;
    checksum += (double)out.tau[0];
  }
  qsort(us, (size_t)steps, sizeof *us, by_value);
  printf("steps %ld samples %ld p50_us %.4f p99_us %.4f max_us %.4f context_bytes %lu errors %ld checksum %.6g\n",
         steps, count, us[steps / 2], us[(long)(0.99 * (double)(steps - 1))], us[steps - 1],
         (unsigned long)sizeof ctx, errors, checksum);
  free(us);
  return 0;
}
"""


def _readme(s: dict, spec: ExportSpec, model: SymbolicModel, layout: ParameterLayout, p: np.ndarray,
            values: ExportValues, replay: ReplayTables, info: PackageInfo, sizes: WorkSizes, shape: _Shape) -> str:
    P, U = s["P"], s["U"]
    n, m = s["n"], s["m"]
    est_text = {
        "ideal": "`ideal`: passes the measured q and `in->dq` through. **The caller supplies q and dq** "
                 "(tachometers, or a velocity the drives provide); in ospnn's simulation this is the true velocity.",
        "diff-lpf": "`diff-lpf`: backward difference of the measured q through the Butterworth low-pass "
                    "of the configuration; the caller supplies q only (`in->dq` is not read).",
        "kalman": "`kalman`: a steady-state Kalman filter per joint on (q, q̇, q̈); the caller supplies q only.",
        "model-observer": "`model-observer`: predicts with the model's rigid-body dynamics and the torque "
                          "applied over the period that just ended, with a disturbance state per joint. "
                          "The step takes that torque as `in->tau_applied` (N values) when the caller "
                          "has it (the drive's applied effort, after its saturation and delay); with "
                          "`in->tau_applied = NULL` it keeps it itself: the torque the last step returned, "
                          "exact when the drive applies the command at once, unsaturated.",
    }[spec.estimator]
    ref_text = ("the builtin circle of the configuration, computed from `in->t` (the trajectory's time, s)"
                if spec.reference == "builtin" else
                f"external: the caller supplies `in->x_des` (3, m), `in->R_des` (9, rotation matrix column-major), "
                f"`in->xd_des` ({m}) and `in->xdd_des` ({m}) every sample (linear then angular, m/s and rad/s, "
                "m/s² and rad/s²); the layout has no `traj.*` entries")
    def cell(text: str) -> str:  # a | inside a table cell ends the cell
        return text.replace("|", "\\|")

    rows = "\n".join(f"| `{e.name}` | {sl.start} | {e.size} | {e.shape[0]}x{e.shape[1]} | {cell(e.unit) or '-'} | "
                     f"{cell(e.doc)} |" for e, sl in zip(layout.entries, layout.slices().values()))
    statuses = "\n".join(f"| `{U}_{name}` | {code} | {text} |" for code, (name, text) in enumerate(STATUSES))
    sample_cols = ", ".join(f"`{c}`" for c in _column_groups(replay.sample_columns))
    check = ("bit-identical to the compiled loop's torques (RTOL 0)" if replay.check_rtol == 0 else
             f"within {replay.check_rtol:g} of each joint's peak |τ| at every sample")
    if spec.real == "float":
        check += (" — the float package against the double loop: single-precision storage and arithmetic "
                  "(libm's functions run in double and round), the sensor log replayed open loop, so the "
                  "error is that of the controller's own state (filters, integral, weights) over the replay")
    elif spec.reference == "external":
        check += " — the desired motion in sample.csv is numpy's circle, the loop computes it in C: the last bits differ"
    notes = ("\n\n" + "\n".join(f"* {note}" for note in replay.notes)) if replay.notes else ""
    est_state = {"ideal": "one unused number", "diff-lpf": "q_{k-1} (N), then the filter states per joint",
                 "kalman": "(q, q̇, q̈) per joint", "model-observer": "q̂ (N), q̇̂ (N), the disturbance d̂ (N)"}[spec.estimator]
    return f"""# {P}

The **{spec.controller}** controller of ospnn ({_controller_name(spec.controller)}) with the **{spec.estimator}**
velocity estimator, as a standalone C99 package: {spec.real} precision, {spec.reference} reference.
Exported by ospnn {info.ospnn_version} (CasADi {info.casadi_version}) from the configuration with digest
`{info.config_digest}` (all of it in `ospnn-config.toml`), for the {info.robot} ({n} joints: {', '.join(info.joint_names)};
{info.task} task, {m} rows).

Gains: {info.gains}. The values are those the simulation ran with: in `ospnn-config.toml` (the
resolved configuration) and in the parameter table below.

## Build and check

    make            # lib{P}.a and example/replay (CFLAGS="..." to override the flags)
    make check      # replays example/sample.csv, compares with example/expected.csv
    make bench      # p50, p99, max of the step over 10^6 replayed samples

or with CMake: `cmake -S . -B build && cmake --build build && ctest --test-dir build`. Nothing but
a C99 compiler and libm is needed. `make check` is {check}.

## Sample period and units

The controller runs at **{1 / values.period:g} Hz (T = {values.period:g} s)**: the NN's Euler step,
the integral and the estimators are designed for it (`ctrl.dt`, `est.dt` in the parameters). Every
number is SI: positions rad, velocities rad/s, torques N m, time s, end-effector m and rad.

## What the caller supplies, each sample

* `in.t`: the sample time (s) from the start of the trajectory;
* `in.q[{n}]`: the measured joint positions (rad), as the encoders give them (quantised);
* {est_text}
* the reference: {ref_text}.

`in.dq` is read only by the `ideal` estimator, `in.tau_applied` only by the model observer
(`{U}_READS_DQ`, `{U}_READS_TAU_APPLIED`). The step returns `out.tau[{n}]` (N m), the command to send
now; applying it is the caller's: ospnn's simulation applies it after `sensing.delay_samples` periods,
saturated at `simulation.torque_limit`, and the model observer must then be given the torque really
applied (`in.tau_applied`). `out` also holds the pose error `e` (6: m, rad) at the estimated pose, the
diagnostics `diag` ({', '.join(DIAGNOSTICS)}; zeros for id and pdg; for nn then each network's hidden layer
σ̂ = σ(V̂ᵀz), {U}_N_DIAG numbers in all), `q_hat` and `dq_hat`.

## API

```c
{P}_ctx ctx;                                  /* {shape.context_bytes()} bytes on LP64 */
{P}_init(&ctx, NULL);                         /* NULL: the exported parameters */
{P}_reset_at(&ctx, q_measured);               /* optional: estimator at rest where the robot is */
for (;;) {{                                     /* every {values.period:g} s */
  {P}_in in = {{0}};
  {P}_out out;
  in.t = t; memcpy(in.q, q_measured, sizeof in.q);
  if ({P}_step(&ctx, &in, &out) != {U}_OK) {{ /* out.tau is the last safe torque */ }}
  send(out.tau);
}}
```

| function | what it does |
|---|---|
| `{P}_init(ctx, params)` | copies `params` ({layout.size} numbers) or, NULL, `{P}_default_params`; checks they are finite and that the linked generated code fits the context's work arrays; resets |
| `{P}_reset(ctx)` | controller state (integral, NN weights) from `init.ctrl_state`, estimator from `init.est_state` (at rest at the configuration's q0), held torque 0 |
| `{P}_reset_at(ctx, q)` | the same with the estimator at rest at q (start where the robot is: otherwise the first velocity estimate sees q − q0) |
| `{P}_step(ctx, in, out)` | one sample; returns a status |
| `{P}_set_param(ctx, index, value)`, `{P}_get_param` | one number of the context's parameter vector (index = an entry's offset + element); `init.*` take effect at the next reset |
| `{P}_param_index(name)` | the offset of an entry (`"ctrl.kv"`), -1 if none; `{P}_param_table` lists every entry |
| `{P}_status_text(status)` | the status as text |

All state and work memory is in `{P}_ctx`, its arrays sized by the macros of `{P}.h`; nothing is
ever allocated (no malloc, calloc, realloc or free is linked); no mutable globals (the default
vector and the tables are `const` arrays); re-entrant: any number of contexts, one per controller
instance and thread. A context holds no pointer into itself between calls, so copying one copies
the controller. Beside the context the step needs only a fixed stack frame (no variable-length
array, no alloca): its locals, the 6x6 matrices of the singularity check and the compiler's
spills, which `gcc -fstack-usage` reports (for the PUMA's nn at -O2 on x86-64: 144 B for the
step, 736 B for the check, 1152 B for the generated ctrl, called one after the other).

### Status codes and what the step does on an error

| status | code | meaning |
|---|---|---|
{statuses}

On any status but OK the step is undone: the controller and estimator states stay as they were, and
`out.tau` is **the last safe torque**, the one the last successful step returned (0 after init or
reset; the step never returns a NaN torque). The checks, in order: the inputs it reads are finite;
the estimate is finite; cond(J) at the estimated pose ≤ `limits.max_condition`
({values.max_condition:g}, the configuration's `model.max_jacobian_condition`: cond of the task rows of J in
the 2-norm, the measure ospnn's scenario check uses, decided exactly: a Cholesky factorisation of
J Jᵀ − (‖J Jᵀ‖_F / limit²) I proves it below the limit in about 0.1 µs, and only a pose with cond(J)
above limit / m^¼ needs the eigenvalues of J Jᵀ, by Jacobi rotations, a few µs); every |τ| ≤ `limits.blowup_torque`
({values.blowup_torque:g} N m, `simulation.blowup_torque`); for nn every ‖Ŵ‖, ‖V̂‖ ≤
`limits.max_weight_norm` ({values.max_weight_norm:g}); the next states finite. `out.joint` names the
joint for BAD_INPUT and TORQUE. A weight blow-up persists (the weights do not move until `reset`).
`{U}_BAD_PERIOD` is the C++ wrapper's only.

## Sizes

| macro | value | what |
|---|---|---|
| `{U}_N` | {n} | joints |
| `{U}_M` | {m} | task rows |
| `{U}_NS` | {s['ns']} | controller state (∫e{', the NN weights' if spec.controller == 'nn' else ''}) |
| `{U}_NSE` | {s['nse']} | estimator state: {est_state} |
| `{U}_N_PARAMS` | {layout.size} | parameter vector |
| `{U}_SZ_ARG`, `_SZ_RES`, `_SZ_IW`, `_SZ_W` | {sizes.arg}, {sizes.res}, {sizes.iw}, {sizes.w} | work arrays, the largest over est, ctrl and monitor of CasADi's three reports |
| `sizeof({P}_ctx)` | {shape.context_bytes()} | bytes on LP64 (`{U}_CONTEXT_BYTES_LP64`) |

The generated functions were generated with CasADi's `avoid_stack`: their temporaries live in the
context's `w`, not on the C stack (without it CasADi declares them as locals and reports a work size
of 0). Per function (arg, res, iw, w): {'; '.join(f"{k}: {v['arg']}, {v['res']}, {v['iw']}, {v['w']}" for k, v in sizes.per_function.items())}.

## Parameters

One vector of {layout.size} numbers (`{P}_params.c`, the configuration's values): ctrl's and est's
blocks exactly as ospnn's simulation loop lays them out, then the step's limits and the initial states.

| entry | offset | size | shape | unit | meaning |
|---|---|---|---|---|---|
{rows}

## The C++ wrapper

`{P}.hpp` (C++17, header-only): `{P}::Controller` owns a context (RAII, nothing to release, no
exceptions); `activate(time)` starts it (trajectory time 0 then, the estimator at rest at
`position`), `update(time, period)` has the shape of a ros2_control controller's update: it reads
the state arrays `position`, `velocity`, `applied_effort`, writes `effort`, and refuses a period more
than {PERIOD_TOLERANCE:g} x T away from T.

## The replay data

`example/sample.csv` ({len(replay.sample)} samples, {replay.seconds:g} s of the circle) holds what the
caller supplies each sample: {sample_cols}; `example/expected.csv` the torque ospnn's compiled
simulation loop commanded at each sample (t, τ, status 0). They come from a compiled-loop run of this
configuration logged every period; q is the measurement the loop's estimator saw (the true q
quantised exactly as the loop quantises it).{notes}

## Files

* `{P}.h`, `{P}.c`: the API; `{P}_params.c`: the parameters; `{P}.hpp`: the C++ wrapper;
* `{P}_generated.c/.h`: CasADi {info.casadi_version}'s code for `{P}_est`, `{P}_ctrl` (the simulation
  loop's Functions, renamed) and `{P}_monitor`; ospnn added only `(void)` casts of unused parameters;
* `Makefile`, `CMakeLists.txt`, `example/` (replay, bench, the data), `ospnn-export.json`
  (what was exported, sizes, layout), `ospnn-config.toml`.
"""


def _controller_name(c: str) -> str:
    return {"id": "operational-space inverse dynamics", "pdg": "PD + gravity in the operational space",
            "nn": "the paper's NN adaptive controller"}[c]


def _column_groups(columns) -> list[str]:
    """``q_1 .. q_6`` as ``q_1..q_6``: the README names each block once."""
    groups: list[list[str]] = []
    for c in columns:
        stem = c.rsplit("_", 1)[0] if c[-1].isdigit() else c
        if groups and groups[-1][0].rsplit("_", 1)[0] == stem and c[-1].isdigit():
            groups[-1].append(c)
        else:
            groups.append([c])
    return [g[0] if len(g) == 1 else f"{g[0]}..{g[-1]}" for g in groups]
