"""Packaging: the wheel holds only ``ospnn`` with its data files, and a NON-editable install of it
runs from outside the checkout (simulation, --help, versions without a commit)."""

from __future__ import annotations

import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from ospnn.reports import provenance

ROOT = Path(__file__).resolve().parents[1]
LAYERS = {"symbolic": "symbolic", "codegen": "codegen", "sim": "sim", "analysis": "analysis",
          "reports": "reports", "core": "ospnn/core"}
NOT_SOURCE = shutil.ignore_patterns(".venv", ".cache", ".git", "out", "build", "dist", "*.egg-info",
                                    "__pycache__", ".pytest_cache", ".hypothesis", "tests")


def _setuptools_builds_spdx() -> bool:
    """Whether the running environment's setuptools reads ``project.license`` as SPDX (>= 77)."""
    try:
        return int(importlib.metadata.version("setuptools").split(".")[0]) >= 77
    except importlib.metadata.PackageNotFoundError:
        return False


def _run(cmd, **kwargs) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kwargs)
    assert proc.returncode == 0, f"{cmd} exited {proc.returncode}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    # build from a copy so the build's own build/ and *.egg-info stay out of the checkout
    src = tmp_path_factory.mktemp("src") / "ospnn"
    shutil.copytree(ROOT, src, ignore=NOT_SOURCE)
    out = tmp_path_factory.mktemp("wheel")
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", out, src]
    if _setuptools_builds_spdx():
        cmd.insert(4, "--no-build-isolation")  # else pip fetches setuptools>=77 (build-system.requires)
    _run(cmd, timeout=300)
    (path,) = out.glob("ospnn-*.whl")
    return path


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory) -> tuple[Path, dict]:
    """The wheel installed into a plain folder, and an environment that imports ospnn from it."""
    target = tmp_path_factory.mktemp("site")
    _run([sys.executable, "-m", "pip", "install", "--no-deps", "--quiet", "--target", target, wheel], timeout=300)
    env = dict(os.environ, PYTHONPATH=str(target), OSPNN_QUIET="1")
    return target, env


def test_wheel_holds_only_ospnn_and_its_data(wheel):
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        entry_points = z.read(next(n for n in names if n.endswith(".dist-info/entry_points.txt"))).decode()
    tops = {n.split("/")[0] for n in names}
    assert tops == {"ospnn", f"ospnn-{wheel.name.split('-')[1]}.dist-info"}
    assert "ospnn = ospnn.cli:main" in entry_points
    # every source and data file of each layer folder, at its place under ospnn/ (reference: the tree)
    expected = {"ospnn/__init__.py", "ospnn/__main__.py", "ospnn/cli.py"}
    for layer, folder in LAYERS.items():
        prefix = "ospnn/core" if layer == "core" else f"ospnn/{layer}"
        for pattern in ("*.py", "*.toml", "*.urdf", "*.cpp", "*.hpp", "*.c", "*.h"):
            for f in (ROOT / folder).rglob(pattern):
                if "__pycache__" not in f.parts:
                    expected.add(f"{prefix}/{f.relative_to(ROOT / folder).as_posix()}")
    assert expected <= names, sorted(expected - names)
    for data in ("ospnn/core/scenarios/realtime.toml", "ospnn/core/scenarios/realtime-observer-retuned.toml",
                 "ospnn/symbolic/robots/puma560.urdf", "ospnn/symbolic/native/derive.hpp",
                 "ospnn/symbolic/native/derive_main.cpp", "ospnn/sim/loop.c"):
        assert data in names


def test_installed_copy_simulates_from_outside_the_checkout(installed, tmp_path):
    target, env = installed
    where = _run([sys.executable, "-c",
                  "import json, ospnn.cli, ospnn.symbolic.model, ospnn.sim.compiled, ospnn.reports.build as b, sys;"
                  "print(json.dumps({m: sys.modules[m].__file__ for m in sys.modules if m.split('.')[0] == 'ospnn'}));"
                  "print(b.DEFAULT_OUT.resolve())"],
                 cwd=tmp_path, env=env, timeout=120).stdout.splitlines()
    files = json.loads(where[0])
    assert len(files) > 10
    assert all(Path(f).is_relative_to(target) for f in files.values()), files
    assert Path(where[1]) == tmp_path.resolve() / "out" / "report" / "ospnn-report.pdf"

    out = tmp_path / "sim"
    proc = _run([sys.executable, "-m", "ospnn", "simulate", "--controller", "pdg", "--out", out],
                cwd=tmp_path, env=env, timeout=600)
    assert "Table 1 analogue" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["controllers"]) == {"pdg"} and summary["controllers"]["pdg"]["diverged"] is False


@pytest.mark.parametrize("command, expect", [
    (["report", "--help"], "out/report/ospnn-report.pdf"),
    (["verify", "--help"], "--region"),
    (["--help"], "exit status"),
])
def test_installed_copy_help(installed, tmp_path, command, expect):
    _, env = installed
    proc = _run([sys.executable, "-m", "ospnn", *command], cwd=tmp_path, env=env, timeout=120)
    assert proc.stdout.startswith("usage: ospnn") and expect in proc.stdout


def test_installed_copy_reports_its_version_and_no_commit(installed, tmp_path):
    _, env = installed
    proc = _run([sys.executable, "-c", "import json; from ospnn.reports.provenance import versions;"
                 "print(json.dumps(versions()))"], cwd=tmp_path, env=env, timeout=120)
    v = json.loads(proc.stdout)
    assert "ospnn commit" not in v and v["ospnn"] == importlib.metadata.version("ospnn")


# ----------------------------------------------------------------------------- the commit


def _git(folder: Path, *args: str) -> str:
    return _run(["git", "-C", folder, "-c", "user.name=t", "-c", "user.email=t@t", *args], timeout=60).stdout.strip()


def _repo(tmp_path: Path, project: str, track: bool) -> Path:
    """A git work tree with ``pyproject.toml`` naming ``project`` and a ``reports/provenance.py``."""
    (tmp_path / "reports").mkdir()
    (tmp_path / "pyproject.toml").write_text(f'[project]\nname = "{project}"\n')
    (tmp_path / "reports" / "provenance.py").write_text("# stand-in\n")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "add", "pyproject.toml", *(["reports/provenance.py"] if track else []))
    _git(tmp_path, "commit", "-q", "-m", "x")
    return tmp_path / "reports"


def test_commit_read_from_a_checkout_of_ospnn(tmp_path):
    folder = _repo(tmp_path, "ospnn", track=True)
    assert provenance.source_commit(folder) == _git(tmp_path, "rev-parse", "HEAD")
    (tmp_path / "reports" / "provenance.py").write_text("# changed\n")
    assert provenance.source_commit(folder) == _git(tmp_path, "rev-parse", "HEAD") + " (with uncommitted changes)"


@pytest.mark.parametrize("project, track", [("other", True), ("ospnn", False)])
def test_no_commit_from_another_project_or_an_untracked_copy(tmp_path, project, track):
    assert provenance.source_commit(_repo(tmp_path, project, track)) is None


def test_no_commit_outside_any_work_tree(tmp_path):
    assert provenance.source_commit(tmp_path) is None


def test_this_checkout_has_its_commit():
    assert provenance.source_commit().split()[0] == _git(ROOT, "rev-parse", "HEAD")
    assert provenance.versions()["ospnn commit"] == provenance.source_commit()


def test_default_report_output_is_relative_and_git_ignored():
    from ospnn.cli import DEFAULT_REPORT
    from ospnn.reports import DEFAULT_OUT

    assert not DEFAULT_OUT.is_absolute() and DEFAULT_OUT == Path(DEFAULT_REPORT)
    assert DEFAULT_OUT.parts[:2] == ("out", "report")  # beside out/simulate and out/verify
    proc = subprocess.run(["git", "-C", ROOT, "check-ignore", "-q", DEFAULT_OUT], timeout=60)
    assert proc.returncode == 0, f"{DEFAULT_OUT} is not git-ignored"


def test_report_without_a_commit(tmp_path, monkeypatch):
    """An installed copy's report: the versions table and the footer name the version, no commit."""
    from pypdf import PdfReader

    from conftest import synthetic_bench

    from ospnn.analysis.findings import collect_findings
    from ospnn.core.config import load_config
    from ospnn.core.results import Unavailable
    from ospnn.reports import build as report_build

    no_commit = {k: v for k, v in provenance.versions().items() if k != "ospnn commit"}
    monkeypatch.setattr(report_build, "versions", lambda: dict(no_commit))
    config = load_config(overrides={"trajectory": {"duration": 3.0, "nn_duration": 6.0}})
    missing = Unavailable.not_requested("this part")
    findings = collect_findings(config, bench=synthetic_bench(), controllers=("pdg",), analysis=missing,
                                realtime=missing, studies=missing, claims=missing, tuning=missing, crosscheck_states=5)
    path = report_build.write_report(findings, tmp_path / "r.pdf").paths["pdf"]
    reader = PdfReader(path)
    text = "\n".join(page.extract_text() for page in reader.pages)
    assert "ospnn commit" not in text and "· commit" not in text
    assert f"ospnn {no_commit['ospnn']}" in text and config.digest() in text
    data = json.loads(report_build.output_paths(path)["data"].read_text())
    assert data["versions"] == no_commit
