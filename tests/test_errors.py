"""Expected errors: one base class, exit status 2 with one line naming the value, no traceback,
and every refusal made before any long computation starts."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ospnn.analysis.verify
import ospnn.reports.build
import ospnn.sim.bench
import ospnn.sim.export  # noqa: F401 - LONG_WORK patches it
import ospnn.sim.tracking
import ospnn.symbolic.model
import ospnn.analysis.findings  # noqa: F401 - LONG_WORK patches it
from ospnn import cli
from ospnn.analysis.region import RegionError
from ospnn.cli import main, output_file, output_folder
from ospnn.codegen.export import ExportError
from ospnn.codegen.pipeline import CodegenError
from ospnn.core.config import Config, ConfigError
from ospnn.core.errors import OspnnError, OutputPathError
from ospnn.sim.scenario import ScenarioError, make_scenario
from ospnn.symbolic import ModelError, ModelInputError, SingularPoseError, load_model
from ospnn.symbolic.model import OPERATIONAL_FUNCTIONS, OperationalSpaceError
from ospnn.symbolic.native import NativeBuildError

PUMA_URDF = Path(ospnn.symbolic.model.__file__).parent / "robots" / "puma560.urdf"
LONG_WORK = ("ospnn.sim.tracking.run_tracking", "ospnn.sim.tracking.run_realtime", "ospnn.sim.bench.run_bench",
             "ospnn.analysis.verify.run_verify", "ospnn.analysis.findings.collect_findings",
             "ospnn.symbolic.model.load_model", "ospnn.sim.export.export_package")


# ----------------------------------------------------------------------------- the hierarchy


@pytest.mark.parametrize("kind, old_base", [
    (ConfigError, ValueError), (ModelError, ValueError), (ModelInputError, ValueError),
    (SingularPoseError, ValueError), (OperationalSpaceError, ValueError), (OperationalSpaceError, KeyError),
    (NativeBuildError, RuntimeError), (CodegenError, RuntimeError), (ScenarioError, ValueError),
    (RegionError, ValueError), (OutputPathError, ValueError), (ExportError, ValueError),
])
def test_every_kind_is_an_ospnn_error_and_keeps_its_base(kind, old_base):
    assert issubclass(kind, OspnnError) and issubclass(kind, old_base)


# ----------------------------------------------------------------------------- helpers


@pytest.fixture
def no_long_work(monkeypatch):
    """Make every long computation fail the test: a refusal must come before any of them."""
    for dotted in LONG_WORK:
        module, name = dotted.rsplit(".", 1)

        def boom(*args, _name=dotted, **kwargs):
            raise AssertionError(f"{_name} ran before the refusal")

        monkeypatch.setattr(sys.modules[module], name, boom)


def one_error_line(capsys, command: str) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"ospnn {command}: error: "), captured.err
    return lines[0]


def seven_joint_urdf(folder: Path) -> Path:
    """The shipped PUMA 560 with a seventh revolute link between link6 and the ``ee`` frame."""
    text = PUMA_URDF.read_text()
    old = '  <joint name="ee_joint" type="fixed">\n    <parent link="link6"/>'
    assert text.count(old) == 1
    extra = """  <joint name="joint7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0.0 0.0 0.05" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.5" upper="1.5" effort="100.0" velocity="10.0"/>
  </joint>
  <link name="link7">
    <inertial>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1e-05" ixy="0" ixz="0" iyy="1e-05" iyz="0" izz="1e-05"/>
    </inertial>
  </link>
  <joint name="ee_joint" type="fixed">
    <parent link="link7"/>"""
    path = folder / "puma7.urdf"
    path.write_text(text.replace(old, extra))
    return path


# ----------------------------------------------------------------------------- bad configuration


@pytest.mark.parametrize("command", [
    ["simulate", "--out", "{tmp}/o"], ["bench"], ["verify", "--out", "{tmp}/o", "--json", "{tmp}/v.json"],
    ["report", "--out", "{tmp}/o/r.pdf"], ["export", "--controller", "nn", "--out", "{tmp}/o"],
])
def test_bad_configuration_is_refused_naming_the_key(command, tmp_path, capsys, no_long_work):
    bad = tmp_path / "bad.toml"
    bad.write_text("[controllers.nn]\nkappa = -1.0\n")
    argv = [a.format(tmp=tmp_path) for a in command] + ["--config", str(bad)]
    assert main(argv) == 2
    line = one_error_line(capsys, command[0])
    assert "controllers.nn.kappa" in line and "bad.toml" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]  # nothing written


def test_unknown_region_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["verify", "--region", "nowhere"])
    assert exc.value.code == 2 and "nowhere" in capsys.readouterr().err


def test_too_few_samples_is_a_region_error(tmp_path, capsys):
    assert main(["verify", "--samples", "3", "--out", str(tmp_path / "o")]) == 2
    assert "samples must be at least 10, got 3" in one_error_line(capsys, "verify")


# ----------------------------------------------------------------------------- output paths


def test_simulate_out_is_an_existing_file(tmp_path, capsys, no_long_work):
    target = tmp_path / "taken"
    target.write_text("keep me")
    assert main(["simulate", "--controller", "pdg", "--out", str(target)]) == 2
    line = one_error_line(capsys, "simulate")
    assert f"--out {target}" in line and "is a file, not a folder" in line
    assert target.read_text() == "keep me"


@pytest.mark.parametrize("option, value, message", [
    ("--out", "{tmp}/taken", "{tmp}/taken exists and is a file, not a folder"),
    ("--out", "{tmp}/taken/plots", "{tmp}/taken is a file, not a folder"),
    ("--json", "{tmp}/missing/v.json", "the folder {tmp}/missing does not exist"),
    ("--json", "{tmp}/taken/v.json", "{tmp}/taken is a file, not a folder"),
    ("--json", "{tmp}", "{tmp} is a folder, not a file"),
])
def test_verify_output_paths(option, value, message, tmp_path, capsys, no_long_work):
    (tmp_path / "taken").write_text("x")
    argv = ["verify", option, value.format(tmp=tmp_path)]
    if option == "--json":
        argv += ["--out", str(tmp_path / "plots")]
    assert main(argv) == 2
    line = one_error_line(capsys, "verify")
    assert message.format(tmp=tmp_path) in line and value.format(tmp=tmp_path) in line
    assert not (tmp_path / "plots").exists()


@pytest.mark.parametrize("value, message", [
    ("{tmp}/taken/r.pdf", "{tmp}/taken is a file, not a folder"),
    ("{tmp}/taken/deeper/r.pdf", "{tmp}/taken is a file, not a folder"),
    ("{tmp}", "{tmp} is a folder, not a file"),
    ("{tmp}/r.pdf", "{tmp}/r-simulate exists and is a file, not a folder"),  # what the report writes beside it
])
def test_report_output_paths(value, message, tmp_path, capsys, no_long_work):
    (tmp_path / "taken").write_text("x")
    (tmp_path / "r-simulate").write_text("x")
    assert main(["report", "--out", value.format(tmp=tmp_path)]) == 2
    assert message.format(tmp=tmp_path) in one_error_line(capsys, "report")


def test_unwritable_folder_is_refused(tmp_path, monkeypatch):
    # root may write anywhere, so the permission itself is simulated
    monkeypatch.setattr(cli.os, "access", lambda path, mode: Path(path) != tmp_path)
    with pytest.raises(OutputPathError, match=f"--out {tmp_path}/new: cannot write in the folder {tmp_path}"):
        output_folder(str(tmp_path / "new"), "--out")
    with pytest.raises(OutputPathError, match="cannot write in the folder"):
        output_file(str(tmp_path / "v.json"), "--json", create_parents=False)


names = st.text(alphabet="abcxyz_", min_size=1, max_size=4)


@settings(max_examples=40, deadline=None)
@given(parts=st.lists(names, min_size=1, max_size=4, unique=True), file_at=st.integers(-1, 3),
       as_file=st.booleans())
def test_output_path_refused_exactly_when_a_file_is_in_the_way(tmp_path_factory, parts, file_at, as_file):
    """Independent reference: refused iff some component at or above the path is a regular
    file (or, for a file output, the path itself is a folder); nothing is ever created."""
    root = tmp_path_factory.mktemp("paths")
    chain = [root.joinpath(*parts[: i + 1]) for i in range(len(parts))]
    blocker = chain[file_at] if 0 <= file_at < len(chain) else None
    if blocker is not None:
        blocker.parent.mkdir(parents=True, exist_ok=True)
        blocker.write_text("x")
    before = sorted(root.rglob("*"))
    target = chain[-1]
    if as_file:
        call = lambda: output_file(str(target), "--out", create_parents=True)  # noqa: E731
    else:
        call = lambda: output_folder(str(target), "--out")  # noqa: E731
    # a file as the target itself is fine for a file output (overwritten), not for a folder
    refused = blocker is not None and not (as_file and blocker == target)
    if refused:
        with pytest.raises(OutputPathError) as exc:
            call()
        assert str(blocker) in str(exc.value)
    else:
        assert call() == target
    assert sorted(root.rglob("*")) == before


# ----------------------------------------------------------------------------- a redundant robot


@pytest.fixture(scope="module")
def puma7(tmp_path_factory):
    folder = tmp_path_factory.mktemp("puma7")
    urdf = seven_joint_urdf(folder)
    config = folder / "puma7.toml"
    config.write_text(f'[model]\nrobot = "{urdf}"\n')
    return urdf, config


@pytest.mark.parametrize("command", [
    ["simulate", "--controller", "pdg", "--out", "{tmp}/o"], ["bench"],
    ["verify", "--out", "{tmp}/o"], ["report", "--out", "{tmp}/r.pdf"],
])
def test_fewer_joints_than_task_rows_refused_before_any_work(command, tmp_path, capsys, no_long_work):
    # issue 13: redundant arms (nv > 6) are controlled now; a pose task on 5 joints is refused
    config = tmp_path / "puma5.toml"
    config.write_text('[model]\nlocked_joints = {joint6 = 0.0}\n')
    out = tmp_path / "run"
    assert main([a.format(tmp=out) for a in command] + ["--config", str(config)]) == 2
    line = one_error_line(capsys, command[0])
    assert "model.task = 'pose' has 6 rows, but the robot has only 5 free joints (nv = 5" in line
    assert not out.exists()


def test_seven_joint_model_has_joint_space_terms_only(puma7):
    urdf, _ = puma7
    m = load_model(urdf)
    assert m.nv == 7
    # the joint-space terms are Pinocchio's (independent numeric reference)
    pm = m.description.pin_model
    data = pm.createData()
    q = np.linspace(-0.5, 0.6, 7)
    M = pin.crba(pm, data, q)
    np.testing.assert_allclose(m.M(q), np.triu(M) + np.triu(M, 1).T, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(m.g(q), pin.computeGeneralizedGravity(pm, data, q), rtol=1e-12, atol=1e-12)
    assert m.J(q).shape == (6, 7)
    # issue 13: a redundant arm has the (Khatib) operational terms; tests/test_redundant.py checks them
    assert all(name in m.functions for name in OPERATIONAL_FUNCTIONS)
    assert m.Mx(q).shape == (6, 6) and m.N_T(q).shape == (7, 7)
    with pytest.raises(KeyError) as plain:
        m.functions["no_such_function"]
    assert not isinstance(plain.value, OspnnError)
    # issue 13: the controllers take a redundant arm; the 6-joint default pose does not fit it
    with pytest.raises(ScenarioError, match=r"trajectory.centre_configuration needs 7 values"):
        make_scenario(m, Config())


def test_six_joint_model_keeps_its_operational_terms(puma):
    assert all(name in puma.functions for name in OPERATIONAL_FUNCTIONS)
    puma.require_operational_space()  # no error


def test_model_command_still_summarises_seven_joints(puma7, capsys):
    urdf, _ = puma7
    assert main(["model", "--urdf", str(urdf)]) == 0
    out = capsys.readouterr().out
    assert "nq = nv = 7" in out and "joint7" in out


def test_real_entry_point_prints_one_line_and_no_traceback(puma7, tmp_path):
    _, config = puma7
    env = dict(os.environ, OSPNN_QUIET="1")
    proc = subprocess.run([sys.executable, "-m", "ospnn", "simulate", "--config", str(config),
                           "--out", str(tmp_path / "o")], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    # issue 13: a 7-joint arm is controlled now; the PUMA's 6-joint default pose does not fit it
    assert "trajectory.centre_configuration needs 7 values" in proc.stderr



@pytest.mark.parametrize("content, message", [
    (b"\xff\xfe<robot/>", "cannot read the URDF file"),
    (b"<robot", "malformed URDF XML"),
    (b"<link/>", "a URDF needs <robot>"),
])
def test_unusable_urdf_is_one_line(content, message, tmp_path, capsys):
    urdf = tmp_path / "r.urdf"
    urdf.write_bytes(content)
    assert main(["model", "--urdf", str(urdf)]) == 2
    line = one_error_line(capsys, "model")
    assert str(urdf) in line and message in line
