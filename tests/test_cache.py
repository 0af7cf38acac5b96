"""The cache: reused when warm, rebuilt when corrupt, never left half-written, and safe when
several processes build or replace the same entry at once."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from conftest import QN
from ospnn.core.cache import building_entry, cache_root, verify_manifest, write_manifest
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
    # nothing but the builders' lock file (.<key>.lock, kept so waiting processes stay exclusive)
    assert not derived.exists() or [p.name for p in derived.iterdir() if not p.name.startswith(".")] == []


def test_native_component_reports_the_installed_versions():
    info = native.build_info()
    tc = native.toolchain()
    assert info["versions"] == {"pinocchio": tc.pin_version, "casadi": tc.casadi_version}


def test_native_component_rejects_an_unknown_frame(tmp_path):
    from ospnn.symbolic.description import SHIPPED_ROBOTS

    with pytest.raises(native.NativeBuildError, match="no frame named 'nope'"):
        native.run_derive(SHIPPED_ROBOTS["puma560"], "nope", [0.0] * 6, tmp_path)


# ----------------------------------------------------------------------------- building_entry
PAYLOAD = b"one content, whoever builds it\n" * 4096

BUILDER = textwrap.dedent(
    """
    import json, sys, time
    from pathlib import Path
    from ospnn.core.cache import building_entry, verify_manifest, write_manifest

    final, sync, who, count = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3], int(sys.argv[4])
    payload = (sync / "payload.bin").read_bytes()
    (sync / f"ready-{who}").touch()
    deadline = time.monotonic() + 60
    while len(list(sync.glob("ready-*"))) < count:  # a barrier: every builder starts together
        if time.monotonic() > deadline:
            sys.exit("barrier timed out")
        time.sleep(0.001)
    with building_entry(final) as tmp:
        inside = [time.time()]
        (tmp / "data.bin").write_bytes(payload)
        time.sleep(0.4)  # long enough that the other builders are mid-build too
        write_manifest(tmp, {"builder": who})
        inside.append(time.time())
    manifest = verify_manifest(final)
    data = (final / "data.bin").read_bytes() if manifest else b""
    print(json.dumps({"inside": inside, "valid": manifest is not None, "same": data == payload,
                      "builder": manifest and manifest["builder"]}))
    """
)


def _corrupt_entry(final):
    final.mkdir(parents=True)
    (final / "data.bin").write_bytes(PAYLOAD)
    write_manifest(final, {"builder": "old"})
    (final / "data.bin").write_bytes(b"bit rot")
    assert verify_manifest(final) is None


@pytest.mark.parametrize("builders, corrupt_before", [(2, False), (3, True)])
def test_concurrent_builders_end_with_one_valid_entry(tmp_path, builders, corrupt_before):
    """Real processes building the same entry at the same moment (onto nothing, or onto a
    corrupt entry they all want to replace): every one ends seeing a valid entry with the one
    content, one builder's copy is installed, and no temporary or stale folder is left."""
    root, sync = tmp_path / "cache" / "codegen", tmp_path / "sync"
    sync.mkdir()
    (sync / "payload.bin").write_bytes(PAYLOAD)
    final = root / "entry-0123456789abcdef"
    if corrupt_before:
        _corrupt_entry(final)
    script = tmp_path / "builder.py"
    script.write_text(BUILDER)
    procs = [subprocess.Popen([sys.executable, str(script), str(final), str(sync), f"b{i}", str(builders)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in range(builders)]
    reports = []
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
        reports.append(json.loads(out))
    # the builds really overlapped in time: the latest start precedes the earliest finish
    assert max(r["inside"][0] for r in reports) < min(r["inside"][1] for r in reports)
    assert all(r["valid"] and r["same"] for r in reports), reports
    installed = verify_manifest(final)
    assert installed is not None and installed["builder"] in {f"b{i}" for i in range(builders)}
    assert {r["builder"] for r in reports} == {installed["builder"]}  # every one saw the same copy
    assert (final / "data.bin").read_bytes() == PAYLOAD
    assert sorted(p.name for p in root.iterdir()) == [final.name]


def test_corrupt_entry_is_replaced_and_a_valid_one_is_not(tmp_path):
    final = tmp_path / "entry"
    _corrupt_entry(final)
    with building_entry(final) as tmp:
        (tmp / "data.bin").write_bytes(PAYLOAD)
        write_manifest(tmp, {"builder": "second"})
    assert verify_manifest(final)["builder"] == "second"
    assert (final / "data.bin").read_bytes() == PAYLOAD
    inode = final.stat().st_ino
    with building_entry(final) as tmp:
        (tmp / "data.bin").write_bytes(PAYLOAD)
        write_manifest(tmp, {"builder": "third"})
    # the valid entry stayed, the very same folder; the third copy was discarded
    assert verify_manifest(final)["builder"] == "second"
    assert final.stat().st_ino == inode
    assert sorted(p.name for p in tmp_path.iterdir()) == ["entry"]


def test_custom_validity_check_decides_replacement(tmp_path):
    """A caller's own check: an entry it rejects is replaced even with an intact manifest."""
    final = tmp_path / "entry"
    final.mkdir()
    (final / "version").write_text("1")
    write_manifest(final, {})

    def current(folder):
        manifest = verify_manifest(folder)
        return manifest if manifest and (folder / "version").read_text() == "2" else None

    with building_entry(final, valid=current) as tmp:
        (tmp / "version").write_text("2")
        write_manifest(tmp, {})
    assert (final / "version").read_text() == "2"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["entry"]


def test_unfinished_build_is_refused_and_leaves_nothing(tmp_path):
    """A builder that forgot its manifest does not install an entry that readers would reject."""
    final = tmp_path / "entry"
    with pytest.raises(RuntimeError, match="fails its own validity check"):
        with building_entry(final) as tmp:
            (tmp / "data.bin").write_bytes(PAYLOAD)
    assert list(tmp_path.iterdir()) == []


def _build_once(entry: str, log: str, barrier_dir: str, parties: int) -> None:
    """A process that builds ``entry`` under single_builder, appending to ``log`` when it builds."""
    import time
    from pathlib import Path

    from ospnn.core.cache import building_entry, single_builder, verify_manifest, write_manifest

    barrier = Path(barrier_dir)
    (barrier / f"ready-{os.getpid()}").touch()
    while len(list(barrier.iterdir())) < parties:  # start together
        time.sleep(0.005)
    if verify_manifest(Path(entry)) is not None:
        return
    with single_builder(Path(entry), "the test entry") as needed:
        if needed:
            with building_entry(Path(entry)) as tmp:
                with open(log, "a") as fh:
                    fh.write(f"{os.getpid()}\n")
                time.sleep(0.3)  # long enough for the others to queue on the lock
                (tmp / "data.txt").write_text("content")
                write_manifest(tmp, {})


def test_single_builder_builds_once_among_concurrent_processes(tmp_path):
    """Three processes wanting the same entry at once: one builds, the others wait and reuse it."""
    import multiprocessing

    from ospnn.core.cache import verify_manifest

    entry, log, barrier = tmp_path / "cache" / "entry", tmp_path / "builds.log", tmp_path / "barrier"
    barrier.mkdir()
    ctx = multiprocessing.get_context("spawn")
    procs = [ctx.Process(target=_build_once, args=(str(entry), str(log), str(barrier), 3)) for _ in range(3)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    assert len(log.read_text().split()) == 1  # built exactly once
    assert verify_manifest(entry) is not None and (entry / "data.txt").read_text() == "content"
    leftovers = [p.name for p in entry.parent.iterdir() if p.name != "entry" and not p.name.startswith(".")]
    assert leftovers == []
