"""The compiled loop's C interface comes from one definition (ospnn.sim.interface): the generated
header, the ctypes structures, the library's own report and the log layout agree, and a library
built with anything else is refused at load time."""

from __future__ import annotations

import ctypes
import dataclasses
import re
import subprocess

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ospnn.codegen.pipeline import CodegenError, build_library
from ospnn.core.config import Config, config_from_dict
from ospnn.sim.compiled import (
    LOOP_SOURCE,
    CompiledLoop,
    LoopMismatchError,
    LoopParameters,
    build_loop,
    load_loop_library,
    run_loop,
    split_log,
)
from ospnn.sim.interface import C_TYPES, HEADER_NAME, LOOP, Column, Field, LoopInterface
from ospnn.sim.scenario import make_scenario
from ospnn.symbolic.problem import N_DIAG

N = 6


@pytest.fixture(scope="module")
def pdg_loop(puma):
    cfg = Config()
    return build_loop(puma, make_scenario(puma, cfg), cfg, "pdg")


def _structs(header: str) -> dict[str, list[tuple[str, str]]]:
    """``{struct: [(name, C type), ...]}`` parsed back from a header's typedefs."""
    out = {}
    for body, name in re.findall(r"typedef struct \{\n(.*?)\n\} (\w+);", header, re.S):
        fields = []
        for line in body.splitlines():
            decl = re.match(r"\s*(.*?)\s*(\*?)(\w+);", line.split("/*")[0])
            fields.append((decl.group(3), decl.group(1) + (" *" if decl.group(2) else "")))
        out[name] = fields
    return out


def _report(lib) -> tuple[int, int, int]:
    f = lib.ospnn_interface
    f.argtypes = [ctypes.POINTER(ctypes.c_int64)] * 3
    out = [ctypes.c_int64() for _ in range(3)]
    f(*(ctypes.byref(v) for v in out))
    return tuple(v.value for v in out)


def test_header_ctypes_and_library_report_agree(pdg_loop):
    header = (pdg_loop.built.folder / HEADER_NAME).read_text()
    assert header == LOOP.header()
    assert (pdg_loop.built.folder / HEADER_NAME).name in pdg_loop.built.manifest["files"]  # in the content digest
    structs = _structs(header)
    assert structs["ospnn_params"] == [(f.name, f.ctype) for f in LOOP.params]
    assert structs["ospnn_result"] == [(f.name, f.ctype) for f in LOOP.result]
    sizes = _report(pdg_loop.lib)
    assert sizes == (ctypes.sizeof(LOOP.params_type), ctypes.sizeof(LOOP.result_type), LOOP.layout_hash)
    assert f"#define OSPNN_LAYOUT_HASH INT64_C({LOOP.layout_hash:#x})" in header
    # the x86-64 / aarch64 LP64 layout of the structs, by hand: long, 6 int, double, pointers ...,
    # then the four parameter-vector pointers
    assert sizes[:2] == (152, 40)
    LOOP.check(pdg_loop.lib, "pdg loop", N, N_DIAG)  # offsets of every field and log column too


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 12), nd=st.integers(1, 20))
def test_log_layout_is_the_documented_row(n, nd):
    """t, q, dq, dq_hat, x, xd, e, tau, diag: 1 + 3n + 12 + n + nd numbers; row() and split() invert."""
    assert LOOP.log_width(n, nd) == 1 + 3 * n + 12 + n + nd
    rng = np.random.default_rng(n * 100 + nd)
    values = {c.name: rng.normal(size=c.size(n, nd)) for c in LOOP.log}
    values["t"] = float(rng.normal())
    row = LOOP.row(n, nd, **values)
    np.testing.assert_array_equal(row[1 + n:1 + 2 * n], values["dq"])
    np.testing.assert_array_equal(row[13 + 4 * n:], values["diag"])
    back = LOOP.split(np.vstack([row, row]), n, nd)
    for name, v in values.items():
        np.testing.assert_array_equal(back[name][1], v)


def test_row_refuses_a_missing_or_misshapen_column():
    values = {c.name: np.zeros(c.size(N, N_DIAG)) for c in LOOP.log}
    with pytest.raises(ValueError, match="log column 'tau' needs 6 values"):
        LOOP.row(N, N_DIAG, **{**values, "tau": np.zeros(5)})
    del values["dq_hat"]
    with pytest.raises(ValueError, match="needs columns"):
        LOOP.row(N, N_DIAG, **values)
    with pytest.raises(ValueError, match=r"expected \(N, 46\)"):
        split_log(np.zeros((3, 45)), N)


def test_definition_refuses_bad_fields():
    with pytest.raises(ValueError, match="C type 'float'"):
        dataclasses.replace(LOOP, params=(*LOOP.params, Field("gain", "float")))
    with pytest.raises(ValueError, match="repeat a name"):
        dataclasses.replace(LOOP, result=(*LOOP.result, Field("rows", "int")))
    with pytest.raises(ValueError, match="width 0"):
        dataclasses.replace(LOOP, log=(*LOOP.log, Column("extra", 0)))


def _swap(fields, a, b):
    names = [f.name for f in fields]
    i, j = names.index(a), names.index(b)
    out = list(fields)
    out[i], out[j] = out[j], out[i]
    return tuple(out)


def test_a_mismatched_python_definition_is_refused(pdg_loop):
    """Two int fields swapped: same sizes, another layout; the message names both sides."""
    swapped = dataclasses.replace(LOOP, params=_swap(LOOP.params, "ns", "nse"))
    assert ctypes.sizeof(swapped.params_type) == ctypes.sizeof(LOOP.params_type)
    with pytest.raises(CodegenError, match=rf"layout hash {LOOP.layout_hash:#x}; .* {swapped.layout_hash:#x}"):
        swapped.check(pdg_loop.lib, str(pdg_loop.built.library), N, N_DIAG)


# ----------------------------------------------------------------------------- small real loops

TINY_SIZES = {"est": N, "ctrl": 2, "plant_step": 1, "observe": 3}
"""Parameter-vector sizes of the tiny Functions: each uses its own vector, so a vector passed
to the wrong Function shows in the log."""


def _tiny_functions() -> list[ca.Function]:
    """est, ctrl, plant_step and observe with hand-checkable outputs (n = 6, nd = N_DIAG), each
    reading its parameter vector: est adds p_est to the velocity, ctrl scales q by p_ctrl[0] and
    offsets diag by p_ctrl[1], plant_step steps by h = p_plant, observe offsets xd by p_observe."""
    q, dq, tau, t, s = (ca.SX.sym(name, size) for name, size in (("q", N), ("dq", N), ("tau", N), ("t", 1), ("s", 1)))
    pe, pc, pp, po = (ca.SX.sym("p", TINY_SIZES[f]) for f in ("est", "ctrl", "plant_step", "observe"))
    est = ca.Function("est", [q, dq, tau, s, pe], [q, 2 * dq + pe, s], ["q_meas", "dq_true", "tau", "s", "p"],
                      ["q_hat", "dq_hat", "s_next"])
    diag = ca.DM(np.arange(1.0, N_DIAG + 1)) + t + pc[1]
    ctrl = ca.Function("ctrl", [q, dq, t, s, pc], [pc[0] * q, s, diag], ["q", "dq", "t", "s", "p"],
                       ["tau", "s_next", "diag"])
    plant = ca.Function("plant_step", [q, dq, tau, pp], [q + pp * dq, dq], ["q", "dq", "tau", "p"],
                        ["q_next", "dq_next"])
    observe = ca.Function("observe", [q, t, po], [q[:3], ca.vertcat(t, 2 * t, 3 * t) + po,
                                                 ca.vertcat(q[3:], -q[3:])], ["q", "t", "p"], ["x", "xd", "e"])
    return [est, ctrl, plant, observe]


@pytest.fixture
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("OSPNN_CACHE_DIR", str(tmp_path / "cache"))


def test_every_log_column_lands_where_split_reads_it(puma, own_cache):
    """The real loop.c driving Functions with known outputs: each column of every row holds its own value."""
    cfg = config_from_dict({"simulation": {"log_decimation": 3}})
    dt = 1.0 / cfg.simulation.control_rate
    built = build_library("interface-test", _tiny_functions(), [LOOP_SOURCE, (HEADER_NAME, LOOP.header())])
    p_est, p_xd = np.linspace(-0.3, 0.2, N), np.array([0.5, -0.25, 0.125])
    params = LoopParameters(est=p_est, ctrl=np.array([1e-3, 7.0]), plant_step=np.array([dt / cfg.simulation.substeps]),
                            observe=p_xd, period=dt, substeps=cfg.simulation.substeps)
    loop = CompiledLoop("tiny", built, load_loop_library(built, N), np.zeros(1), np.zeros(1), np.zeros(N), params)
    q0, dq0 = np.linspace(-0.5, 0.5, N), np.linspace(0.1, 0.6, N)
    run = run_loop(loop, puma, cfg, q0, dq0, 0.1)
    assert run.status == "completed"
    t = np.arange(0, 101, 3) * dt
    np.testing.assert_allclose(run.t, t, rtol=0, atol=1e-15)
    q = q0 + t[:, None] * dq0
    np.testing.assert_allclose(run.q, q, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(run.dq, np.tile(dq0, (t.size, 1)))
    np.testing.assert_array_equal(run.dq_hat, np.tile(2 * dq0 + p_est, (t.size, 1)))
    np.testing.assert_allclose(run.x, q[:, :3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.xd, t[:, None] * [1, 2, 3] + p_xd, rtol=0, atol=1e-15)
    np.testing.assert_allclose(run.e, np.hstack([q[:, 3:], -q[:, 3:]]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.tau, 1e-3 * q, rtol=0, atol=1e-14)
    np.testing.assert_allclose(run.diag, np.arange(1, N_DIAG + 1) + t[:, None] + 7.0, rtol=0, atol=1e-14)


def test_a_run_with_another_control_rate_or_substep_count_is_refused(pdg_loop, puma):
    """The period and the RK4 step are inside the parameter vectors: the run's configuration must agree."""
    for change, what in (({"control_rate": 500.0}, "500 Hz"), ({"substeps": 3}, "simulation.substeps = 3")):
        cfg = config_from_dict({"simulation": change})
        with pytest.raises(LoopMismatchError, match=rf"built for simulation.control_rate = 1000 Hz and "
                                                    rf"2 RK4 steps per period; .*{what}"):
            run_loop(pdg_loop, puma, cfg, np.zeros(N), np.zeros(N), 0.01)


def test_a_library_built_with_another_header_is_refused(own_cache):
    """loop.c compiled against a header from another definition, or a hand-edited one."""
    functions = _tiny_functions()
    other = dataclasses.replace(LOOP, result=_swap(LOOP.result, "status", "joint"))
    built = build_library("interface-test", functions, [LOOP_SOURCE, (HEADER_NAME, other.header())])
    with pytest.raises(CodegenError, match=rf"reports .* layout hash {other.layout_hash:#x}; "
                                           rf"sim/interface.py defines .* {LOOP.layout_hash:#x}"):
        load_loop_library(built, N)
    other.check(ctypes.CDLL(str(built.library)), "other", N, N_DIAG)  # it is what that header says

    # hand-edited: two int members swapped, the hash line kept
    edited = LOOP.header().replace("  int ns; /* controller state size */\n  int nse; /* estimator state size */",
                                   "  int nse; /* estimator state size */\n  int ns; /* controller state size */")
    assert edited != LOOP.header()
    built = build_library("interface-test", functions, [LOOP_SOURCE, (HEADER_NAME, edited)])
    with pytest.raises(CodegenError, match=r"ospnn_params field 4 \(ns\) is at byte 24 in the library, at byte 20"):
        load_loop_library(built, N)

    # hand-edited log macro: tau written one number later
    edited = LOOP.header().replace("#define OSPNN_LOG_TAU_OFFSET(n, nd) (13 + 3 * (n))",
                                   "#define OSPNN_LOG_TAU_OFFSET(n, nd) (14 + 3 * (n))")
    assert edited != LOOP.header()
    built = build_library("interface-test", functions, [LOOP_SOURCE, (HEADER_NAME, edited)])
    with pytest.raises(CodegenError, match=re.escape("are [0, 1, 7, 13, 19, 22, 25, 32, 37, 46] in the library, "
                                                     "[0, 1, 7, 13, 19, 22, 25, 31, 37, 46] in sim/interface.py")):
        load_loop_library(built, N)


# ----------------------------------------------------------------------------- the generator itself

C_KEYWORDS = set("auto break case char const continue default do double else enum extern float for goto if "
                 "inline int long register restrict return short signed sizeof static struct switch typedef "
                 "union unsigned void volatile while".split())
_field_names = st.lists(st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True).filter(lambda s: s not in C_KEYWORDS),
                        min_size=1, max_size=8, unique=True)


@st.composite
def _definitions(draw):
    types = st.sampled_from(sorted(C_TYPES))
    params = tuple(Field(n, draw(types)) for n in draw(_field_names))
    result = tuple(Field(n, draw(types)) for n in draw(_field_names))
    widths = st.one_of(st.integers(1, 5), st.sampled_from(["n", "nd"]))
    log = tuple(Column(n, draw(widths)) for n in draw(_field_names))
    return LoopInterface(params=params, result=result, statuses=LOOP.statuses, log=log)


@settings(max_examples=12, deadline=None)
@given(defn=_definitions(), n=st.integers(1, 9), nd=st.integers(0, 9))
def test_generated_header_matches_ctypes_by_the_compiler(tmp_path_factory, defn, n, nd):
    """Any definition: gcc's sizeof/offsetof of the generated structs and its log offsets
    equal the ctypes Structures' and the Python slices."""
    folder = tmp_path_factory.mktemp("hdr")
    (folder / HEADER_NAME).write_text(defn.header())
    prints = [f'printf("%zu\\n", sizeof({s}));' for s in ("ospnn_params", "ospnn_result")]
    for s, fields in (("ospnn_params", defn.params), ("ospnn_result", defn.result)):
        prints += [f'printf("%zu\\n", offsetof({s}, {f.name}));' for f in fields]
    prints.append(f"long log[] = OSPNN_LOG_OFFSETS({n}, {nd});")
    prints.append('for (int i = 0; i <= OSPNN_LOG_COLUMNS; ++i) printf("%ld\\n", log[i]);')
    (folder / "probe.c").write_text("#include <stdio.h>\n#include \"ospnn_loop.h\"\nint main(void) {\n"
                                    + "\n".join(prints) + "\nreturn 0;\n}\n")
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", "probe.c", "-o", "probe"], cwd=folder, check=True)
    numbers = [int(v) for v in subprocess.run([str(folder / "probe")], capture_output=True, text=True,
                                              check=True).stdout.split()]
    expected = [ctypes.sizeof(defn.params_type), ctypes.sizeof(defn.result_type)]
    expected += [getattr(defn.params_type, f.name).offset for f in defn.params]
    expected += [getattr(defn.result_type, f.name).offset for f in defn.result]
    expected += [s.start for s in defn.log_slices(n, nd).values()] + [defn.log_width(n, nd)]
    assert numbers == expected
