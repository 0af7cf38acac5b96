"""``ospnn export`` (issue 21): the package builds alone, replays the compiled loop's torques bit
for bit, allocates nothing, keeps contexts apart, holds the torque on bad input, and the command
refuses a bad request in one line.

The reference torques are the test's own run of the compiled loop (``build_loop``/``run_loop``,
logged every period, with the gains every run resolves), not the package's expected.csv; the
PUMA 560 (configured gains) and the suite's light-wrist arm (designed gains, redundant). Packages are built by
``ospnn.sim.export.cached_package`` (make with -std=c99 -Wall -Wextra -Werror -pedantic -O2 into the
content-keyed cache, so a warm run compiles nothing); ``test_package_builds_alone`` builds one
from scratch in a temporary folder through its Makefile and through CMake. The replays run through
``tests/export_harness.c`` under the allocation interposer ``tests/alloc_counter.c``.
"""

from __future__ import annotations

import functools
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import light_wrist_config

from ospnn.cli import main
from ospnn.codegen.export import EXTERNAL_RTOL, FLOAT_RTOL, ExportError, ExportSpec, check_structure, write_package
from ospnn.codegen.layout import LoopStructure
from ospnn.core.config import load_config
from ospnn.sim.compiled import build_loop, run_loop
from ospnn.sim.export import REPLAY_SECONDS, STRICT_CFLAGS, cached_package, read_manifest
from ospnn.sim.gains import resolve_gains
from ospnn.sim.scenario import make_scenario
from ospnn.symbolic.model import load_model

TESTS = Path(__file__).parent
CLEAN_ENV = {"PATH": "/usr/bin:/bin", "LC_ALL": "C", "HOME": os.environ.get("HOME", "/tmp")}
"""make, cmake and gcc see no CPATH, C_INCLUDE_PATH or LIBRARY_PATH: nothing of CasADi, Python or ospnn."""
DELAY0 = (("sensing", "delay_samples", 0),)


LIGHT_WRIST = "light-wrist"
"""``scenario`` naming the suite's test arm (:func:`conftest.light_wrist_config`: a URDF by path, so
designed gains; 4 joints on the position task, so redundant)."""


def _config(scenario: str | None, overrides=()):
    changes: dict = {}
    for section, key, value in overrides:
        changes.setdefault(section, {})[key] = value
    if scenario == LIGHT_WRIST:
        return light_wrist_config(**changes)
    return load_config(scenario, changes or None)


@functools.cache
def package(controller: str, estimator: str, scenario: str | None = None, real: str = "double",
            reference: str = "builtin", overrides=()):
    """The built package (cached in the process and in the content-keyed cache)."""
    config = _config(scenario, overrides)
    return cached_package(config, ExportSpec(controller, estimator, real, reference))


def _round_half_away(x):
    """C's round(): halves away from zero, exactly."""
    a = np.abs(x)
    r = np.floor(a)
    return np.copysign(r + (a - r >= 0.5), x)


@functools.cache
def loop_reference(controller: str, estimator: str, scenario: str | None = None, overrides=()):
    """The compiled loop's own run: what its estimator saw and what its controller commanded, per
    sample, with the gains every run uses (designed from the model for a URDF robot)."""
    config = _config(scenario, overrides)
    config = config.updated({"sensing": {"estimator": estimator}, "simulation": {"log_decimation": 1}})
    model = load_model(config=config)
    config = resolve_gains(model, config)
    scenario_ = make_scenario(model, config)
    loop = build_loop(model, scenario_, config, controller)
    run = run_loop(loop, model, config, scenario_.q0, scenario_.dq0, REPLAY_SECONDS)
    assert not run.diverged, run.detail
    res = loop.resolution
    q_meas = np.where(res > 0, res * _round_half_away(run.q / np.where(res > 0, res, 1)), run.q)
    d = config.sensing.delay_samples
    k = np.arange(len(run.t) - d)
    applied = np.vstack([np.zeros((1, model.nv)), run.tau[:-1]])
    return {"t": run.t[k], "q": q_meas[k], "dq": run.dq[k], "applied": applied[k], "tau": run.tau[k + d],
            "model": model, "q0": scenario_.q0, "config": config}


@pytest.fixture(scope="module")
def tools(tmp_path_factory):
    """The allocation interposer, and a compiler of the harness against one package."""
    folder = tmp_path_factory.mktemp("export-tools")
    interposer = folder / "alloc_counter.so"
    subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-o", str(interposer), str(TESTS / "alloc_counter.c")],
                   check=True, env=CLEAN_ENV)
    harnesses = {}

    def harness(built) -> Path:
        if built.folder not in harnesses:
            prefix = built.spec.prefix
            exe = folder / f"harness-{built.folder.name}"
            subprocess.run(["gcc", "-O2", "-std=gnu99", "-Wall", "-Wextra", "-Werror", f"-I{built.folder}",
                            f'-DPKG_HEADER="{prefix}.h"', f"-DPKG={prefix}", f"-DPKGU={prefix.upper()}",
                            str(TESTS / "export_harness.c"), str(built.library), "-lm", "-ldl", "-o", str(exe)],
                           check=True, env=CLEAN_ENV)
            harnesses[built.folder] = exe
        return harnesses[built.folder]

    return {"interposer": interposer, "harness": harness}


def run_harness(tools, built, mode, sample, out, *extra, preload=False):
    env = {**CLEAN_ENV, **({"LD_PRELOAD": str(tools["interposer"])} if preload else {})}
    done = subprocess.run([str(tools["harness"](built)), str(sample), mode, str(out), *map(str, extra)],
                          capture_output=True, text=True, env=env)
    lines = dict(line.split(" ", 1) for line in done.stdout.splitlines() if " " in line)
    return done.returncode, lines, done.stdout + done.stderr


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    return lines[0].split(","), np.array([[float(x) for x in line.split(",")] for line in lines[1:]])


def write_sample(path: Path, ref: dict, estimator: str) -> Path:
    """The sensor log of the loop's run in the package's column order, written by the test."""
    blocks = [ref["t"][:, None], ref["q"]]
    if estimator == "ideal":
        blocks.append(ref["dq"])
    if estimator == "model-observer":
        blocks.append(ref["applied"])
    rows = np.column_stack(blocks)
    path.write_text("header\n" + "\n".join(",".join(format(x, ".17g") for x in row) for row in rows) + "\n")
    return path


def replayed_torques(out: Path, n: int) -> tuple[np.ndarray, np.ndarray]:
    rows = np.array([[float(x) for x in line.split(",")] for line in out.read_text().splitlines()])
    return rows[:, 1:1 + n], rows[:, 1 + n]


# ----------------------------------------------------------------------------- builds alone


def test_package_builds_alone(tmp_path, capsys):
    """``ospnn export`` writes a package that builds with its own Makefile with warnings as errors,
    with no include path but its own folder, and whose ``make check`` replays bit-identically
    with no Python; the same through CMake (installed here; skipped with the reason if not)."""
    out = tmp_path / "pdg"
    assert main(["export", "--controller", "pdg", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "ospnn_pdg_ideal" in printed and "make check" in printed and "bit-identical" in printed
    files = {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()}
    assert {"ospnn_pdg_ideal.h", "ospnn_pdg_ideal.c", "ospnn_pdg_ideal_params.c", "ospnn_pdg_ideal_generated.c",
            "ospnn_pdg_ideal.hpp", "Makefile", "CMakeLists.txt", "README.md", "example/replay.c",
            "example/sample.csv", "example/expected.csv"} <= files
    # every #include is the C library's or a file of the package (its folder is the one -I)
    standard = {"math.h", "stdio.h", "stdlib.h", "string.h", "time.h", "stddef.h", "algorithm", "array", "cmath"}
    for path in out.rglob("*"):
        if path.suffix in (".c", ".h", ".hpp"):
            for name, local in re.findall(r'#include\s+(?:<([^>]+)>|"([^"]+)")', path.read_text()):
                found = (path.parent / local).is_file() or (out / local).is_file()
                assert (name in standard) if name else found, (path, name or local)
    readme = (out / "README.md").read_text()
    config = load_config()
    assert config.digest() in readme and "1000 Hz" in readme and "ospnn 0" in readme
    assert "OSPNN_PDG_IDEAL_N_PARAMS" in readme and "`ctrl.kp`" in readme
    make = subprocess.run(["make", f"CFLAGS={STRICT_CFLAGS}"], cwd=out, capture_output=True, text=True, env=CLEAN_ENV)
    assert make.returncode == 0, make.stdout + make.stderr
    assert "warning" not in make.stderr
    check = subprocess.run(["make", "check", f"CFLAGS={STRICT_CFLAGS}"], cwd=out, capture_output=True, text=True,
                           env=CLEAN_ENV)
    assert check.returncode == 0 and "check passed: 2001 rows" in check.stdout and "bit-identical" in check.stdout, \
        check.stdout + check.stderr
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed: the Makefile build above passed, the CMake build is not tested")
    build = tmp_path / "build"
    for cmd in (["cmake", "-S", str(out), "-B", str(build), "-DCMAKE_C_FLAGS=-Wall -Wextra -Werror -pedantic -O2"],
                ["cmake", "--build", str(build)], ["ctest", "--test-dir", str(build), "--output-on-failure"]):
        done = subprocess.run(cmd, capture_output=True, text=True, env=CLEAN_ENV)
        assert done.returncode == 0, done.stdout + done.stderr
    assert "100% tests passed" in done.stdout


# ----------------------------------------------------------------------------- the loop's torques


CASES = [(c, "ideal", None) for c in ("id", "pdg", "nn")] + [(c, "diff-lpf", "realtime") for c in ("id", "pdg", "nn")]


@pytest.mark.parametrize("controller, estimator, scenario", CASES)
def test_replay_gives_the_loops_torques_bit_for_bit(controller, estimator, scenario, tools, tmp_path):
    """The sensor log of a compiled-loop run (ideal: q and the true q̇; realtime: quantised q, one
    sample of delay, diff-lpf) through the exported step gives the torques the loop's controller
    commanded, bit-identically in double (both gcc builds of the same CasADi code, without FMA
    contraction or -ffast-math, so no reordering), with no allocation during the steps and the
    work array within its bounds; and the package's own replay data is that log."""
    built = package(controller, estimator, scenario)
    ref = loop_reference(controller, estimator, scenario)
    n = ref["q"].shape[1]
    _, sample = read_csv(built.folder / "example" / "sample.csv")
    _, expected = read_csv(built.folder / "example" / "expected.csv")
    np.testing.assert_array_equal(sample[:, :1 + n], np.column_stack([ref["t"], ref["q"]]))
    np.testing.assert_array_equal(expected[:, 1:1 + n], ref["tau"])
    code, lines, text = run_harness(tools, built, "replay", write_sample(tmp_path / "s.csv", ref, estimator),
                                    tmp_path / "out.csv", preload=True)
    assert code == 0 and lines["canary"] == "ok", text
    assert lines["allocation_control"] == "2" and lines["allocations_during_steps"] == "0", text
    tau, status = replayed_torques(tmp_path / "out.csv", n)
    assert np.all(status == 0)
    np.testing.assert_array_equal(tau, ref["tau"])
    manifest = read_manifest(built.folder)
    assert int(lines["context_bytes"]) == manifest["sizes"]["context_bytes_lp64"]


@pytest.mark.parametrize("estimator", ["kalman", "model-observer"])
def test_the_other_estimators_replay_bit_for_bit(estimator, tools, tmp_path):
    """Kalman and the model observer (fed the torque the loop applied over the last period: with
    the realtime scenario's delay, the command of two samples before) give the loop's torques."""
    built = package("pdg", estimator, "realtime")
    ref = loop_reference("pdg", estimator, "realtime")
    code, _, text = run_harness(tools, built, "replay", write_sample(tmp_path / "s.csv", ref, estimator),
                                tmp_path / "out.csv")
    assert code == 0, text
    tau, _ = replayed_torques(tmp_path / "out.csv", 6)
    np.testing.assert_array_equal(tau, ref["tau"])


@pytest.mark.parametrize("controller", ["id", "pdg", "nn"])
def test_a_redundant_arm_with_designed_gains_replays_bit_for_bit(controller, tools, tmp_path):
    """The light-wrist test arm (a URDF by path: gains designed from the model; 4 joints on the
    3-D position task: redundant, so inverse dynamics is τ = Jᵀ Mx (a − J̇ q̇) + rnea(q, q̇, 0) +
    Nᵀ τ₀ and every controller adds the posture term): the package holds the designed gains, not
    the configured ones (its parameters, its ospnn-config.toml, its digest, its README), and
    replays the loop's run with those gains bit-identically, allocating nothing."""
    built = package(controller, "ideal", LIGHT_WRIST)
    ref = loop_reference(controller, "ideal", LIGHT_WRIST)
    model = ref["model"]
    resolved = resolve_gains(model, light_wrist_config())  # what every run of this configuration runs
    n = model.nv
    assert (n, model.task_dim) == (4, 3)
    configured = light_wrist_config().controllers
    assert resolved.controllers.design.gains == "configured"  # resolved: the design applied once
    gains = {"id": ("kp", "kv"), "pdg": ("kp", "kv"), "nn": ("kv", "lam", "F")}[controller]
    for name in gains:
        assert getattr(getattr(resolved.controllers, controller), name) != \
            getattr(getattr(configured, controller), name), name
    # the package's configuration is the resolved one, its parameter table the designed values
    shipped = load_config(built.folder / "ospnn-config.toml")
    assert shipped.to_dict() == resolved.to_dict() and shipped.digest() == resolved.digest()
    manifest = read_manifest(built.folder)
    assert manifest["config_digest"] == resolved.digest()
    assert manifest["gains"].startswith("gains designed from the model (controllers.design)")
    assert "gains designed from the model" in (built.folder / "README.md").read_text()
    m = model.task_dim
    table = {e["name"]: e for e in manifest["parameters"]["entries"]}
    kv = _params(built)[table["ctrl.kv"]["offset"]:table["ctrl.kv"]["offset"] + m]
    np.testing.assert_array_equal(kv, np.asarray(getattr(resolved.controllers, controller).kv)[:m])
    # the loop's torques, bit for bit
    _, sample = read_csv(built.folder / "example" / "sample.csv")
    k = len(sample)
    np.testing.assert_array_equal(sample[:, :1 + n], np.column_stack([ref["t"], ref["q"]])[:k])
    code, lines, text = run_harness(tools, built, "replay", write_sample(tmp_path / "s.csv", ref, "ideal"),
                                    tmp_path / "out.csv", preload=True)
    assert code == 0 and lines["canary"] == "ok", text
    assert lines["allocations_during_steps"] == "0", text
    tau, status = replayed_torques(tmp_path / "out.csv", n)
    assert np.all(status[:k] == 0)
    np.testing.assert_array_equal(tau[:k], ref["tau"][:k])
    assert k == len(ref["tau"]) or manifest["replay"]["notes"], "a shorter replay says why"


def _params(built) -> np.ndarray:
    """The package's default parameter vector, read from its params.c (17 significant digits each)."""
    text = (built.folder / f"{built.spec.prefix}_params.c").read_text()
    body = re.search(r"_default_params\[\w+\] = \{(.*?)\};", text, re.S).group(1)
    return np.array([float(x) for x in body.replace("\n", " ").split(",") if x.strip()])


def test_model_observer_keeps_the_applied_torque_itself(tools, tmp_path):
    """With in.tau_applied = NULL the step takes its own last torque as the applied one: exact
    when the drive applies the command at once (no delay, no saturation), as here."""
    built = package("pdg", "model-observer", "realtime", overrides=DELAY0)
    ref = loop_reference("pdg", "model-observer", "realtime", DELAY0)
    code, _, text = run_harness(tools, built, "null_tau", write_sample(tmp_path / "s.csv", ref, "model-observer"),
                                tmp_path / "out.csv")
    assert code == 0, text
    np.testing.assert_array_equal(replayed_torques(tmp_path / "out.csv", 6)[0], ref["tau"])
    # with the realtime delay the same shortcut is wrong: the observer must be told what was applied
    delayed = package("pdg", "model-observer", "realtime")
    run_harness(tools, delayed, "null_tau", write_sample(tmp_path / "d.csv", loop_reference(
        "pdg", "model-observer", "realtime"), "model-observer"), tmp_path / "d_out.csv")
    assert not np.array_equal(replayed_torques(tmp_path / "d_out.csv", 6)[0],
                              loop_reference("pdg", "model-observer", "realtime")["tau"])


@pytest.mark.parametrize("estimator, scenario", [("diff-lpf", "realtime"), ("kalman", "realtime"),
                                                 ("model-observer", "realtime")])
def test_reset_at_q0_is_the_exported_initial_state(estimator, scenario, tools, tmp_path):
    """reset_at(q0) puts q0 where the estimator keeps its positions (at rest: the rest 0), which
    is the state the loop starts from: the replay is unchanged. At another q it is not."""
    controller = "nn" if estimator == "diff-lpf" else "pdg"
    built = package(controller, estimator, scenario)
    ref = loop_reference(controller, estimator, scenario)
    sample = write_sample(tmp_path / "s.csv", ref, estimator)
    q0 = [format(x, ".17g") for x in ref["q0"]]
    code, _, text = run_harness(tools, built, "reset_at", sample, tmp_path / "out.csv", *q0)
    assert code == 0, text
    np.testing.assert_array_equal(replayed_torques(tmp_path / "out.csv", 6)[0], ref["tau"])
    elsewhere = [format(x + 0.01, ".17g") for x in ref["q0"]]
    run_harness(tools, built, "reset_at", sample, tmp_path / "other.csv", *elsewhere)
    assert not np.array_equal(replayed_torques(tmp_path / "other.csv", 6)[0], ref["tau"])


def test_float_package_within_its_bound(tmp_path):
    """The float NN with diff-lpf under the realtime scenario replays the double loop's sensor log
    within FLOAT_RTOL of each joint's peak torque (make check's own comparison), and it really is
    single precision (not bit-identical)."""
    built = package("nn", "diff-lpf", "realtime", real="float")
    assert "typedef float ospnn_nn_diff_lpf_real;" in (built.folder / "ospnn_nn_diff_lpf.h").read_text()
    ex = built.folder / "example"
    done = subprocess.run([str(ex / "replay"), str(ex / "sample.csv"), str(tmp_path / "out.csv"),
                           str(ex / "expected.csv"), str(FLOAT_RTOL)], capture_output=True, text=True, env=CLEAN_ENV)
    assert done.returncode == 0, done.stdout + done.stderr
    worst = float(re.search(r"largest \|dtau\| / peak (\S+)", done.stdout).group(1))
    assert 1e-8 < worst <= FLOAT_RTOL


def test_external_reference(tmp_path):
    """With --reference external the caller supplies the desired motion (numpy's circle in
    sample.csv): the loop's torques within EXTERNAL_RTOL of each joint's peak."""
    built = package("pdg", "ideal", None, reference="external")
    ref = loop_reference("pdg", "ideal", None)
    columns, sample = read_csv(built.folder / "example" / "sample.csv")
    assert columns[-1] == "xdd_des_6" and len(columns) == 1 + 12 + 12 + 12
    done = subprocess.run([str(built.folder / "example" / "replay"), str(built.folder / "example" / "sample.csv"),
                           str(tmp_path / "out.csv")], capture_output=True, text=True, env=CLEAN_ENV)
    assert done.returncode == 0, done.stderr
    tau, status = replayed_torques_with_header(tmp_path / "out.csv", 6)
    assert np.all(status == 0)
    peak = np.abs(ref["tau"]).max(axis=0)
    assert np.all(np.abs(tau - ref["tau"]) <= EXTERNAL_RTOL * peak)


def replayed_torques_with_header(out: Path, n: int):
    _, rows = read_csv(out)
    return rows[:, 1:1 + n], rows[:, 1 + n]


def test_singularity_limit_is_decided_exactly(tools, tmp_path):
    """SINGULAR exactly when cond(J) at the pose exceeds limits.max_condition: just above and just
    below numpy's cond at three samples, and well above (the Cholesky certificate's side)."""
    built = package("pdg", "ideal")
    ref = loop_reference("pdg", "ideal")
    sample = write_sample(tmp_path / "s.csv", ref, "ideal")
    for k in (0, 1000, len(ref["t"]) - 1):
        cond = ref["model"].jacobian_condition(ref["q"][k])
        for factor, status in ((1 + 1e-9, "0"), (1 - 1e-9, "2"), (1.2, "0"), (3.0, "0"), (0.5, "2")):
            code, lines, text = run_harness(tools, built, "singular", sample, tmp_path / "x", cond * factor, k)
            assert code == 0 and lines["status"] == status, (k, factor, text)


# ----------------------------------------------------------------------------- no allocation, no shared state


def test_library_links_no_allocator_and_has_no_mutable_globals():
    """nm: the library needs no malloc, calloc, realloc or free (nor stdio), and defines no
    writable data (no .data, .bss or common symbols): every byte of state is in the context."""
    built = package("nn", "ideal")
    undefined = set(subprocess.run(["nm", "-u", str(built.library)], capture_output=True, text=True,
                                   check=True).stdout.split())
    assert not undefined & {"malloc", "calloc", "realloc", "free", "printf", "fopen", "fprintf"}
    assert {"sin", "cos", "exp"} <= undefined  # the positive side: nm -u does list what it needs
    defined = subprocess.run(["nm", "--defined-only", str(built.library)], capture_output=True, text=True,
                             check=True).stdout
    writable = [line for line in defined.splitlines() if re.match(r"^\S+ [DdBbCGgSs] ", line)]
    assert writable == []
    read_only = [line for line in defined.splitlines() if re.match(r"^\S+ [Rr] ", line)]
    assert any("ospnn_nn_ideal_default_params" in line for line in read_only)


@pytest.mark.parametrize("controller, estimator, scenario", [("nn", "ideal", None), ("pdg", "diff-lpf", "realtime")])
def test_contexts_are_independent(controller, estimator, scenario, tools, tmp_path):
    """Two contexts (B with another Kv) stepped in turn give each the torques it gives alone."""
    built = package(controller, estimator, scenario)
    code, lines, text = run_harness(tools, built, "interleaved", built.folder / "example" / "sample.csv", tmp_path / "x")
    assert code == 0, text
    assert lines == {"interleaved_A_equals_alone": "ok", "interleaved_B_equals_alone": "ok", "A_and_B_differ": "ok"}


@pytest.mark.parametrize("controller, estimator, scenario", [("nn", "ideal", None), ("pdg", "diff-lpf", "realtime")])
def test_bad_input_holds_the_torque(controller, estimator, scenario, tools, tmp_path):
    """A NaN q (or an infinite t, a NaN dq where read) gives BAD_INPUT naming the joint, the last
    torque held (finite), the state untouched; the limits give SINGULAR, TORQUE and, for the
    NN, WEIGHTS; an uninitialised context and bad parameters are refused."""
    built = package(controller, estimator, scenario)
    sample = built.folder / "example" / "sample.csv"
    code, lines, text = run_harness(tools, built, "nan", sample, tmp_path / "x")
    assert code == 0 and "FAILED" not in text, text
    assert lines["nan_q_status"] == "ok" and lines["nan_state_untouched"] == "ok"
    assert ("nan_dq_status" in lines) == (estimator == "ideal")
    code, lines, text = run_harness(tools, built, "statuses", sample, tmp_path / "x")
    assert code == 0 and "FAILED" not in text, text
    assert lines["weights_status"] == ("4" if controller == "nn" else "0")
    assert lines["status_text_singular"].startswith("cond(J)")


# ----------------------------------------------------------------------------- the C++ wrapper


WRAPPER_TEST = r"""
#include <cstdio>
#include "ospnn_nn_ideal.hpp"
#include "csv.h"

int main(int argc, char **argv) {
  ospnn_nn_ideal::Controller controller;  // RAII: the context is a member
  if (controller.status() != OSPNN_NN_IDEAL_OK || argc != 3) return 2;
  static char line[OSPNN_NN_IDEAL_LINE];
  double x[OSPNN_NN_IDEAL_SAMPLE_COLUMNS];
  ospnn_nn_ideal_real applied[OSPNN_NN_IDEAL_N];
  ospnn_nn_ideal_in in{};
  std::FILE *f = std::fopen(argv[1], "r"), *out = std::fopen(argv[2], "w");
  if (!f || !out || !std::fgets(line, sizeof line, f)) return 2;
  controller.activate(0.0, false);  // the exported initial state, as the loop starts
  while (std::fgets(line, sizeof line, f)) {
    csv_numbers(line, x, OSPNN_NN_IDEAL_SAMPLE_COLUMNS);
    csv_sample(x, &in, applied);
    std::copy(in.q, in.q + 6, controller.position.begin());
    std::copy(in.dq, in.dq + 6, controller.velocity.begin());
    auto before = controller.effort;
    if (controller.update(x[0], 2 * ospnn_nn_ideal::Controller::period_s) != OSPNN_NN_IDEAL_BAD_PERIOD ||
        controller.effort != before)
      return 3;  // a wrong period is refused, the effort held
    int status = controller.update(x[0], ospnn_nn_ideal::Controller::period_s);
    std::fprintf(out, "%.17g", x[0]);
    for (double tau : controller.effort) std::fprintf(out, ",%.17g", tau);
    std::fprintf(out, ",%d\n", status);
  }
  std::fclose(f);
  std::fclose(out);
  return 0;
}
"""


def test_cpp_wrapper(tmp_path):
    """g++ -std=c++17 with warnings as errors compiles the header-only wrapper and the C header's
    extern "C" (it links against the C library); update(time, period) replays the loop's torques."""
    built = package("nn", "ideal")
    source = tmp_path / "wrapper_test.cpp"
    source.write_text(WRAPPER_TEST)
    exe = tmp_path / "wrapper_test"
    done = subprocess.run(["g++", "-std=c++17", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic",
                           f"-I{built.folder}", f"-I{built.folder / 'example'}", str(source), str(built.library),
                           "-lm", "-o", str(exe)], capture_output=True, text=True, env=CLEAN_ENV)
    assert done.returncode == 0, done.stderr
    run = subprocess.run([str(exe), str(built.folder / "example" / "sample.csv"), str(tmp_path / "out.csv")],
                         capture_output=True, text=True, env=CLEAN_ENV)
    assert run.returncode == 0, run.stderr
    tau, status = replayed_torques(tmp_path / "out.csv", 6)
    assert np.all(status == 0)
    np.testing.assert_array_equal(tau, loop_reference("nn", "ideal")["tau"])


# ----------------------------------------------------------------------------- refusals


@pytest.fixture
def no_export_work(monkeypatch):
    import ospnn.sim.export as sim_export

    def boom(*args, **kwargs):
        raise AssertionError("the export ran before the refusal")

    monkeypatch.setattr(sim_export, "export_package", boom)


@pytest.mark.parametrize("argv, named", [
    (["--controller", "zero"], "--controller 'zero'"),
    (["--controller", "nn", "--estimator", "oracle"], "--estimator 'oracle'"),
    (["--controller", "nn", "--real", "half"], "--real 'half'"),
    (["--controller", "nn", "--reference", "joystick"], "--reference 'joystick'"),
    (["--controller", "nn", "--name", "9lives"], "--name '9lives'"),
    (["--controller", "nn", "--out", "{tmp}/a_file"], "a_file exists and is a file"),
    (["--controller", "nn", "--out", "{tmp}/busy"], "no ospnn-export.json"),
])
def test_bad_request_exits_2_with_one_line(argv, named, tmp_path, capsys, no_export_work):
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    argv = [a.format(tmp=tmp_path) for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "pkg")]
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["export", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ospnn export: error: ") and named in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def test_a_diverging_reference_run_is_refused(tmp_path, capsys):
    """make check needs a run that completes: one that diverges is named, in one line, exit 2."""
    config = tmp_path / "wild.toml"
    config.write_text("[simulation]\nblowup_torque = 1e-3\n")
    assert main(["export", "--controller", "pdg", "--config", str(config), "--out", str(tmp_path / "pkg")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("ospnn export: error: the reference run of pdg with ideal diverged (torque blow-up")
    assert not (tmp_path / "pkg").exists()


def test_a_structure_the_package_cannot_hold_is_named():
    """The zero-torque controller of the conservation checks has a loop structure but no export."""
    with pytest.raises(ExportError, match="controller 'zero' is not one of id, pdg, nn"):
        check_structure(LoopStructure.of(load_config(), "zero"))


def test_write_package_is_atomic(tmp_path):
    """An earlier export is replaced whole; a failed write leaves it as it was and no temporary folder."""
    out = tmp_path / "pkg"
    write_package({"ospnn-export.json": "{}", "a.txt": "old"}, out)
    write_package({"ospnn-export.json": json.dumps({"v": 2}), "b.txt": "new"}, out)
    assert sorted(p.name for p in out.iterdir()) == ["b.txt", "ospnn-export.json"]
    with pytest.raises(TypeError):
        write_package({"ospnn-export.json": "{}", "c.txt": None}, out)  # fails half-way through writing
    assert sorted(p.name for p in out.iterdir()) == ["b.txt", "ospnn-export.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pkg"]


def test_a_failed_write_keeps_the_earlier_export_and_says_why(tmp_path, monkeypatch):
    """A disk that fills while the package is written (simulated: os.replace fails with ENOSPC on
    the third file) ends in one WriteError naming the file and the reason; the earlier export is
    untouched and no temporary folder is left."""
    import errno

    from ospnn.core.errors import WriteError

    out = tmp_path / "pkg"
    write_package({"ospnn-export.json": "{}", "a.txt": "old"}, out)
    replace, calls = os.replace, []

    def full(src, dst, **kwargs):
        calls.append(dst)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(dst))
        return replace(src, dst, **kwargs)

    monkeypatch.setattr(os, "replace", full)
    with pytest.raises(WriteError, match=r"cannot write .*pkg\.tmp-[^/]*/c\.txt: no space left on the device \(ENOSPC\)"):
        write_package({"ospnn-export.json": "{}", "b.txt": "new", "c.txt": "new"}, out)
    assert sorted(p.name for p in out.iterdir()) == ["a.txt", "ospnn-export.json"]
    assert (out / "a.txt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pkg"]


def test_export_creates_its_folder_after_checking_and_removes_it_after_a_failure(tmp_path, capsys, monkeypatch):
    """The CLI makes --out (and writes to it once) only when the arguments are valid, before the
    export; an export that fails after that leaves no folder of its own behind."""
    import ospnn.sim.export as sim_export

    seen = []

    def failing(config, spec, out, *args, **kwargs):
        seen.append(out.is_dir() and not any(out.iterdir()))  # made, tried, empty
        raise ExportError("the reference run failed (a test's)")

    monkeypatch.setattr(sim_export, "export_package", failing)
    out = tmp_path / "new" / "pkg"
    assert main(["export", "--controller", "pdg", "--out", str(out)]) == 2
    assert seen == [True]
    assert "ospnn export: error: the reference run failed (a test's)" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()
