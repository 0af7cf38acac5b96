"""Bad input gets a clear exception naming the value; the URDF ships as its generator writes it."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import QN
from ospnn.symbolic import ModelError, ModelInputError, SingularPoseError, load_model
from ospnn.symbolic.robots import make_puma560_urdf


def test_shipped_urdf_is_the_generators_output():
    assert make_puma560_urdf.URDF_PATH.read_text() == make_puma560_urdf.urdf_text()


def test_missing_urdf(tmp_path):
    with pytest.raises(ModelError, match="no URDF file at .*nothere.urdf"):
        load_model(tmp_path / "nothere.urdf")


def test_malformed_urdf(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(ModelError, match="bad.urdf: malformed URDF XML"):
        load_model(bad)


def test_urdf_pinocchio_rejects(tmp_path):
    bad = tmp_path / "orphan.urdf"
    bad.write_text(
        "<robot name='x'><link name='a'/><joint name='j' type='revolute'>"
        "<parent link='a'/><child link='missing'/><axis xyz='0 0 1'/>"
        "<limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>"
    )
    with pytest.raises(ModelError, match="orphan.urdf: Pinocchio cannot build a model"):
        load_model(bad)


def test_bad_drive_data(tmp_path):
    text = make_puma560_urdf.urdf_text().replace('gear_ratio="107.815"', 'gear_ratio="fast"')
    bad = tmp_path / "drive.urdf"
    bad.write_text(text)
    with pytest.raises(ModelError, match="joint2.*gear_ratio='fast'"):
        load_model(bad)


def test_unknown_frame():
    with pytest.raises(ModelError, match="no frame named 'tool'.*ee"):
        load_model("puma560", frame="tool")


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda m: m.M(np.zeros(5)), r"q must have shape \(6,\), got shape \(5,\)"),
        (lambda m: m.C(QN, [0, 0, np.nan, 0, 0, 0]), "dq must be finite"),
        (lambda m: m.aba(QN, np.zeros(6), [0, 0, 0, np.inf, 0, 0]), "tau must be finite"),
        (lambda m: m.g("abc"), "q must be a vector of 6 numbers"),
        (lambda m: m.pose_error(QN, np.zeros(3), np.eye(2)), "R_des must be a finite 3x3"),
    ],
)
def test_bad_numeric_inputs(puma, call, match):
    with pytest.raises(ModelInputError, match=match):
        call(puma)


@pytest.mark.parametrize("name", ["Mx", "gx"])
def test_singular_pose_is_refused_with_configuration_and_condition(puma, name):
    q = QN.copy()
    q[4] = 0.0  # wrist singularity
    with pytest.raises(SingularPoseError, match=r"q = \[.*\] rad: cond\(J\) = .* exceeds") as info:
        getattr(puma, name)(q)
    assert info.value.condition > puma.max_jacobian_condition
    np.testing.assert_array_equal(info.value.q, q)


def test_near_singular_pose_is_refused_but_regular_pose_is_not(puma):
    q = QN.copy()
    q[4] = 1e-6
    with pytest.raises(SingularPoseError):
        puma.Bx(q, np.ones(6))
    assert np.all(np.isfinite(puma.Bx(QN, np.ones(6))))
