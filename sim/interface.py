"""The compiled loop's C interface, defined once.

``sim/loop.c`` and Python exchange two structures (the run's parameters and its result), a
status code and a log of rows. All of it is defined here, and only here:

* :meth:`LoopInterface.header` generates ``ospnn_loop.h`` (the two ``typedef struct``, the
  status ``enum``, the log column offsets and widths as macros of ``n`` and ``nd``, the
  definition's hash); the build puts it in the build folder beside ``loop.c``, which includes it;
* :attr:`LoopInterface.params_type` / :attr:`LoopInterface.result_type` are the ctypes
  Structures built from the same fields;
* :meth:`LoopInterface.split` and :meth:`LoopInterface.row` read and assemble log rows for
  the compiled loop and the Python reference loop;
* :meth:`LoopInterface.check` asks a loaded library what it was compiled with (struct sizes,
  field and column offsets, the definition's hash) and refuses a library that disagrees,
  so a field-order slip fails loudly at load time instead of corrupting results.
"""

from __future__ import annotations

import ctypes
import functools
import re
from dataclasses import dataclass

import numpy as np

from ospnn.codegen.pipeline import CodegenError
from ospnn.core.cache import content_key

HEADER_NAME = "ospnn_loop.h"

C_TYPES = {
    "int": ctypes.c_int,
    "long": ctypes.c_long,
    "double": ctypes.c_double,
    "uint64_t": ctypes.c_uint64,
    "const double *": ctypes.POINTER(ctypes.c_double),
}
"""The C types a field may have, with their ctypes twins."""

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_INT64 = ctypes.POINTER(ctypes.c_int64)


@dataclass(frozen=True)
class Field:
    """One member of a C structure: name, C type (a key of :data:`C_TYPES`), meaning."""

    name: str
    ctype: str
    doc: str = ""


@dataclass(frozen=True)
class Column:
    """One block of a log row: name and width, an int or ``"n"`` (joints) or ``"nd"`` (diagnostics)."""

    name: str
    width: int | str
    doc: str = ""

    def size(self, n: int, nd: int) -> int:
        """Width in numbers for ``n`` joints and ``nd`` diagnostics."""
        return {"n": n, "nd": nd}[self.width] if isinstance(self.width, str) else self.width

    def terms(self) -> tuple[int, int, int]:
        """Width as (constant, multiple of n, multiple of nd)."""
        if self.width == "n":
            return 0, 1, 0
        if self.width == "nd":
            return 0, 0, 1
        return self.width, 0, 0


@dataclass(frozen=True)
class Status:
    """A return status of the loop: C enum name (after ``OSPNN_``), text, whether it names a joint."""

    name: str
    text: str
    names_joint: bool = False


def _c_expr(terms: tuple[int, int, int]) -> str:
    const, a, b = terms
    parts = [str(const)] if const or not (a or b) else []
    parts += [f"{a} * (n)" if a != 1 else "(n)"] if a else []
    parts += [f"{b} * (nd)" if b != 1 else "(nd)"] if b else []
    return parts[0] if len(parts) == 1 and parts[0].startswith("(") else "(" + " + ".join(parts) + ")"


@dataclass(frozen=True)
class LoopInterface:
    """The parameter and result structures, the statuses and the log columns of the loop.

    Status codes are the positions in ``statuses``; log columns follow each other in order.
    """

    params: tuple[Field, ...]
    result: tuple[Field, ...]
    statuses: tuple[Status, ...]
    log: tuple[Column, ...]

    def __post_init__(self):
        for where, fields in (("params", self.params), ("result", self.result)):
            names = [f.name for f in fields]
            for f in fields:
                if not _IDENTIFIER.match(f.name):
                    raise ValueError(f"{where} field name {f.name!r} is not a C identifier")
                if f.ctype not in C_TYPES:
                    raise ValueError(f"{where} field {f.name!r}: C type {f.ctype!r} is not one of {sorted(C_TYPES)}")
            if len(set(names)) != len(names):
                raise ValueError(f"{where} fields repeat a name: {names}")
        for c in self.log:
            if not _IDENTIFIER.match(c.name):
                raise ValueError(f"log column name {c.name!r} is not a C identifier")
            if not (c.width in ("n", "nd") or (isinstance(c.width, int) and c.width > 0)):
                raise ValueError(f"log column {c.name!r}: width {c.width!r} must be a positive int, 'n' or 'nd'")
        if len({c.name for c in self.log}) != len(self.log):
            raise ValueError(f"log columns repeat a name: {[c.name for c in self.log]}")

    # ------------------------------------------------------------------ identity

    @functools.cached_property
    def layout_hash(self) -> int:
        """60-bit hash of everything that fixes the binary layout (names, types, order, widths)."""
        key = content_key(
            "ospnn-loop-interface",
            [(f.name, f.ctype) for f in self.params],
            [(f.name, f.ctype) for f in self.result],
            [s.name for s in self.statuses],
            [(c.name, c.width) for c in self.log],
        )
        return int(key[:15], 16)  # 60 bits: positive in a C int64_t

    # ------------------------------------------------------------------ ctypes side

    @functools.cached_property
    def params_type(self) -> type[ctypes.Structure]:
        """ctypes twin of ``ospnn_params``."""
        return type("ospnn_params", (ctypes.Structure,), {"_fields_": [(f.name, C_TYPES[f.ctype]) for f in self.params]})

    @functools.cached_property
    def result_type(self) -> type[ctypes.Structure]:
        """ctypes twin of ``ospnn_result``."""
        return type("ospnn_result", (ctypes.Structure,), {"_fields_": [(f.name, C_TYPES[f.ctype]) for f in self.result]})

    def code(self, name: str) -> int:
        """The numeric code of the status named ``name`` (``"OK"``, ``"NONFINITE"``, ...)."""
        return [s.name for s in self.statuses].index(name)

    @property
    def status_text(self) -> dict[int, str]:
        """``{code: text}`` of every status."""
        return {code: s.text for code, s in enumerate(self.statuses)}

    # ------------------------------------------------------------------ log rows

    def log_slices(self, n: int, nd: int) -> dict[str, slice]:
        """Column name -> slice of a row, for ``n`` joints and ``nd`` diagnostics."""
        return dict(self._slices(n, nd))

    def _slices(self, n: int, nd: int) -> tuple[tuple[str, slice], ...]:
        # memoised per (n, nd): the reference loop assembles a row every few steps
        cached = self._slice_cache.get((n, nd))
        if cached is None:
            out, c = [], 0
            for col in self.log:
                w = col.size(n, nd)
                out.append((col.name, slice(c, c + w)))
                c += w
            cached = self._slice_cache[(n, nd)] = tuple(out)
        return cached

    @functools.cached_property
    def _slice_cache(self) -> dict:
        return {}

    def log_width(self, n: int, nd: int) -> int:
        """Numbers per log row."""
        return sum(col.size(n, nd) for col in self.log)

    def split(self, rows: np.ndarray, n: int, nd: int) -> dict[str, np.ndarray]:
        """Columns of log rows (shape (N, width)) by name, as views: (N,) for a column of
        fixed width 1 (``t``), (N, width) for the others."""
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != self.log_width(n, nd):
            raise ValueError(f"log rows of shape {rows.shape}: expected (N, {self.log_width(n, nd)}) "
                             f"for n = {n}, nd = {nd}")
        return {name: rows[:, s.start] if col.width == 1 else rows[:, s]
                for col, (name, s) in zip(self.log, self._slices(n, nd))}

    def row(self, n: int, nd: int, **values) -> np.ndarray:
        """One log row from its columns by name (each scalar or 1-D of the column's width)."""
        slices = self._slices(n, nd)
        if len(values) != len(slices) or any(name not in values for name, _ in slices):
            raise ValueError(f"log row needs columns {[name for name, _ in slices]}, got {sorted(values)}")
        parts = [np.atleast_1d(values[name]) for name, _ in slices]
        for (name, s), part in zip(slices, parts):
            if part.shape != (s.stop - s.start,):
                raise ValueError(f"log column {name!r} needs {s.stop - s.start} values, got shape {part.shape}")
        return np.concatenate(parts).astype(float, copy=False)

    # ------------------------------------------------------------------ C side

    def header(self) -> str:
        """The text of ``ospnn_loop.h``."""
        lines = [
            f"/* {HEADER_NAME}: the compiled loop's C interface. Generated by ospnn.sim.interface from",
            " * its one definition; do not edit (edit sim/interface.py). Python builds its ctypes",
            " * structures and reads the log rows from the same definition and checks at load time,",
            " * through ospnn_interface(), that the library was compiled with this header. */",
            "#ifndef OSPNN_LOOP_H",
            "#define OSPNN_LOOP_H",
            "",
            "#include <stddef.h>",
            "#include <stdint.h>",
            "",
            f"#define OSPNN_LAYOUT_HASH INT64_C({self.layout_hash:#x})",
            "",
            "enum {",
        ]
        lines += [f"  OSPNN_{s.name} = {code}, /* {s.text} */" for code, s in enumerate(self.statuses)]
        lines += ["};", ""]
        for struct, fields in (("ospnn_params", self.params), ("ospnn_result", self.result)):
            lines.append("typedef struct {")
            for f in fields:
                decl = f"{f.ctype}{f.name}" if f.ctype.endswith("*") else f"{f.ctype} {f.name}"
                lines.append(f"  {decl};" + (f" /* {f.doc} */" if f.doc else ""))
            lines += [f"}} {struct};", ""]
            upper = struct.upper()
            lines.append(f"#define {upper}_FIELDS {len(fields)}")
            lines.append(f"#define {upper}_OFFSETS {{" + ", ".join(f"offsetof({struct}, {f.name})" for f in fields) + "}")
            lines.append("")
        lines.append("/* Log row, in numbers: " + ", ".join(f"{c.name} ({c.width})" for c in self.log) + ". */")
        acc = (0, 0, 0)
        for c in self.log:
            macro = f"OSPNN_LOG_{c.name.upper()}"
            lines.append(f"#define {macro}_OFFSET(n, nd) {_c_expr(acc)}" + (f" /* {c.doc} */" if c.doc else ""))
            lines.append(f"#define {macro}_WIDTH(n, nd) {_c_expr(c.terms())}")
            acc = tuple(a + b for a, b in zip(acc, c.terms()))
        lines.append(f"#define OSPNN_LOG_COLUMNS {len(self.log)}")
        lines.append(f"#define OSPNN_LOG_WIDTH(n, nd) {_c_expr(acc)}")
        offsets = ", ".join(f"OSPNN_LOG_{c.name.upper()}_OFFSET(n, nd)" for c in self.log)
        lines.append(f"#define OSPNN_LOG_OFFSETS(n, nd) {{{offsets}, OSPNN_LOG_WIDTH(n, nd)}}")
        lines += ["", "#endif", ""]
        return "\n".join(lines)

    def check(self, lib: ctypes.CDLL, where: str, n: int, nd: int) -> None:
        """Refuse a library whose compiled interface differs from this definition.

        Compares, in this order, what the library reports through ``ospnn_interface`` (struct
        sizes, layout hash), ``ospnn_interface_fields`` (each field's offset) and
        ``ospnn_log_offsets`` (each log column's offset for ``n`` joints and ``nd`` diagnostics)
        with ctypes and this definition. ``where`` (the library's path) goes into the message.

        Raises
        ------
        CodegenError
            Naming what the library reports and what the definition expects.
        """
        try:
            report, fields, log = lib.ospnn_interface, lib.ospnn_interface_fields, lib.ospnn_log_offsets
        except AttributeError as exc:
            raise CodegenError(f"{where} exports no loop interface report ({exc}); rebuild it") from exc
        report.argtypes, report.restype = [_INT64] * 3, ctypes.c_int
        sizes = [ctypes.c_int64() for _ in range(3)]
        report(*(ctypes.byref(s) for s in sizes))
        got = tuple(s.value for s in sizes)
        want = (ctypes.sizeof(self.params_type), ctypes.sizeof(self.result_type), self.layout_hash)
        if got != want:
            raise CodegenError(
                f"{where} was compiled with another loop interface: the library reports "
                f"sizeof(ospnn_params) = {got[0]}, sizeof(ospnn_result) = {got[1]}, layout hash {got[2]:#x}; "
                f"sim/interface.py defines {want[0]}, {want[1]}, {want[2]:#x}"
            )
        fields.argtypes, fields.restype = [_INT64] * 4, None
        # capacities in, field counts out: the library writes at most the capacity
        bufs = {"ospnn_params": (ctypes.c_int64 * len(self.params))(), "ospnn_result": (ctypes.c_int64 * len(self.result))()}
        counts = {"ospnn_params": ctypes.c_int64(len(self.params)), "ospnn_result": ctypes.c_int64(len(self.result))}
        fields(bufs["ospnn_params"], ctypes.byref(counts["ospnn_params"]),
               bufs["ospnn_result"], ctypes.byref(counts["ospnn_result"]))
        for struct, defined, ctype in (("ospnn_params", self.params, self.params_type),
                                       ("ospnn_result", self.result, self.result_type)):
            if counts[struct].value != len(defined):
                raise CodegenError(f"{where}: {struct} has {counts[struct].value} fields in the library, "
                                   f"{len(defined)} in sim/interface.py")
            for i, f in enumerate(defined):
                offset = getattr(ctype, f.name).offset
                if bufs[struct][i] != offset:
                    raise CodegenError(f"{where}: {struct} field {i} ({f.name}) is at byte {bufs[struct][i]} "
                                       f"in the library, at byte {offset} in sim/interface.py")
        log.argtypes = [ctypes.c_int, ctypes.c_int, _INT64, ctypes.c_int]
        log.restype = ctypes.c_int
        cap = len(self.log) + 1
        buf = (ctypes.c_int64 * cap)()
        columns = log(n, nd, buf, cap)
        want_offsets = [s.start for s in self.log_slices(n, nd).values()] + [self.log_width(n, nd)]
        if columns != len(self.log) or list(buf) != want_offsets:
            raise CodegenError(f"{where}: log columns (offsets, then width) for n = {n}, nd = {nd} are "
                               f"{list(buf)[:columns + 1]} in the library, {want_offsets} in sim/interface.py")


LOOP = LoopInterface(
    params=(
        Field("n_steps", "long", "control periods to simulate"),
        Field("substeps", "int", "RK4 steps of the plant per control period"),
        Field("decimation", "int", "log every this many control periods"),
        Field("n", "int", "joints"),
        Field("ns", "int", "controller state size"),
        Field("nse", "int", "estimator state size"),
        Field("nd", "int", "diagnostics size"),
        Field("dt", "double", "control period (s)"),
        Field("q_lo", "const double *", "lower joint limits (rad), n"),
        Field("q_hi", "const double *", "upper joint limits (rad), n"),
        Field("limit_margin", "double", "tolerated excursion beyond the limits (rad)"),
        Field("check_limits", "int", "nonzero: a joint-limit excursion stops the run"),
        Field("tau_limit", "const double *", "torque saturation (N m), n; NULL: no saturation"),
        Field("blowup_torque", "double", "a commanded torque above this (N m) stops the run"),
        Field("resolution", "const double *", "encoder resolution (rad), n; NULL: no quantisation"),
        Field("noise_std", "double", "position noise standard deviation (rad)"),
        Field("noise_seed", "uint64_t", "seed of the position noise"),
        Field("delay", "int", "computation delay in samples"),
        Field("p_est", "const double *", "est's parameter vector (ospnn.codegen.estimators.estimator_layout)"),
        Field("p_ctrl", "const double *", "ctrl's parameter vector (ospnn.codegen.controllers.controller_layout)"),
        Field("p_plant", "const double *", "plant_step's parameter vector (ospnn.codegen.controllers.plant_layout)"),
        Field("p_observe", "const double *", "observe's parameter vector (ospnn.codegen.controllers.observe_layout)"),
    ),
    result=(
        Field("steps_done", "long", "control periods integrated"),
        Field("rows", "long", "log rows written"),
        Field("status", "int", "an OSPNN_* status"),
        Field("joint", "int", "offending joint for the statuses that name one, -1 otherwise"),
        Field("value", "double", "offending value"),
        Field("t_stop", "double", "time of the last sample, or of the divergence (s)"),
    ),
    statuses=(
        Status("OK", "completed"),
        Status("NONFINITE", "non-finite value", names_joint=True),
        Status("JOINT_LIMIT", "joint-limit excursion", names_joint=True),
        Status("TORQUE", "torque blow-up", names_joint=True),
        Status("NOMEM", "out of memory"),
    ),
    log=(
        Column("t", 1, "time (s)"),
        Column("q", "n", "joint positions (rad)"),
        Column("dq", "n", "joint velocities (rad/s)"),
        Column("dq_hat", "n", "velocity the controller saw (rad/s)"),
        Column("x", 3, "end-effector position (m)"),
        Column("xd", 3, "desired position (m)"),
        Column("e", 6, "pose error xd - x (m, rad)"),
        Column("tau", "n", "applied torque (N m)"),
        Column("diag", "nd", "controller diagnostics"),
    ),
)
"""The interface of ``sim/loop.c``."""
