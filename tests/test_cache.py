"""The derivation cache: reused when warm, rebuilt when corrupt, never left half-written."""

from __future__ import annotations

import os

import numpy as np
import pytest

from conftest import QN
from ospnn.core.cache import cache_root
from ospnn.symbolic import load_model, native


@pytest.fixture
def private_cache(tmp_path, monkeypatch):
    """An empty cache that shares only the (expensive) native build with the real one."""
    real_native = cache_root() / "native"
    native.ensure_built()
    private = tmp_path / "cache"
    private.mkdir()
    os.symlink(real_native, private / "native")
    monkeypatch.setenv("OSPNN_CACHE_DIR", str(private))
    return private


def test_second_load_is_a_cache_hit(private_cache):
    first = load_model("puma560")
    second = load_model("puma560")
    assert first.info["cache"] == "miss"
    assert second.info["cache"] == "hit"
    assert first.info["cache_entry"] == second.info["cache_entry"]
    np.testing.assert_array_equal(first.M(QN), second.M(QN))


def test_corrupt_entry_is_detected_and_rebuilt(private_cache):
    entry = load_model("puma560").info["cache_entry"]
    target = os.path.join(entry, "M.casadi")
    with open(target, "r+b") as handle:
        handle.seek(100)
        handle.write(b"garbage")
    rebuilt = load_model("puma560")
    assert rebuilt.info["cache"] == "miss"
    assert rebuilt.M(QN)[0, 0] == pytest.approx(3.659375, abs=1e-6)
    assert load_model("puma560").info["cache"] == "hit"


def test_failed_derivation_leaves_no_entry(private_cache, monkeypatch):
    def crash(urdf, frame, armature, out_dir):
        (out_dir / "M.casadi").write_text("partial")
        raise native.NativeBuildError("ospnn-derive crashed (simulated)")

    monkeypatch.setattr(native, "run_derive", crash)
    with pytest.raises(native.NativeBuildError, match="simulated"):
        load_model("puma560")
    derived = private_cache / "derived"
    assert not derived.exists() or list(derived.iterdir()) == []


def test_native_component_reports_the_installed_versions():
    info = native.build_info()
    tc = native.toolchain()
    assert info["versions"] == {"pinocchio": tc.pin_version, "casadi": tc.casadi_version}


def test_native_component_rejects_an_unknown_frame(tmp_path):
    from ospnn.symbolic.description import SHIPPED_ROBOTS

    with pytest.raises(native.NativeBuildError, match="no frame named 'nope'"):
        native.run_derive(SHIPPED_ROBOTS["puma560"], "nope", [0.0] * 6, tmp_path)
