"""Hostile input and failing disks (issue 22): no crash, no traceback, no silent nonsense, and
nobody else's file touched.

Every case runs the ``ospnn`` command line in this process (``main``) and asserts its exit
status (2 for an input refused, 1 for a result), that standard error holds ONE line
``ospnn <command>: error: ...`` naming the offending value (file descriptor 2 is captured, so
what native code prints there counts too), and that no file but the command's own outputs
changed (hashes of the whole test folder before and after). Refusals come before any long work
(:func:`no_long_work` makes that work fail the test). Where inputs form a space (configuration
values, sweep specs), hypothesis draws them.

Disks: a small tmpfs is mounted for the full and read-only cases when this process may mount
(as root here); otherwise :class:`SimulatedDisk` stands in, making ``os.replace``, the output
folder's trial write and ``os.mkdir`` fail with ENOSPC / EROFS inside the folder and capping
SQLite with ``PRAGMA max_page_count`` (which fails as a full disk does). ``disk.real`` says
which one ran. The whole module runs in well under a minute warm: the runs that simulate are
0.2 s long, and the sweeps record rows that need no cluster (every run invalid).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import ospnn.analysis.findings  # noqa: F401 - LONG_WORK patches them
import ospnn.analysis.verify  # noqa: F401
import ospnn.sim.bench  # noqa: F401
import ospnn.sim.comparison  # noqa: F401
import ospnn.sim.export  # noqa: F401
import ospnn.sim.sweep
import ospnn.sim.sweep.database as database
import ospnn.sim.tracking  # noqa: F401
import ospnn.symbolic.description as description
import ospnn.symbolic.model  # noqa: F401
from ospnn.cli import main
from ospnn.core import files, limits
from ospnn.core.errors import WriteError
from ospnn.sim.sweep import CONFIG_KEYS
from ospnn.symbolic.description import SHIPPED_ROBOTS

PUMA = SHIPPED_ROBOTS["puma560"].read_text()
LONG_WORK = ("ospnn.sim.tracking.run_tracking", "ospnn.sim.tracking.run_realtime", "ospnn.sim.bench.run_bench",
             "ospnn.analysis.verify.run_verify", "ospnn.analysis.findings.collect_findings",
             "ospnn.symbolic.model.load_model", "ospnn.sim.sweep.run_sweep", "ospnn.sim.comparison.run_studies",
             "ospnn.sim.export.export_package")
TINY = "[trajectory]\nduration = 0.2\nnn_duration = 0.2\n"
"""Runs of 0.2 s (the few cases that simulate)."""


class ReachedWork(Exception):
    """The command got past every check to its long work (a valid input, in the drawn cases)."""


def _stub_long_work(monkeypatch, make):
    for dotted in LONG_WORK:
        module, name = dotted.rsplit(".", 1)
        monkeypatch.setattr(sys.modules[module], name, make(dotted))


@pytest.fixture
def no_long_work(monkeypatch):
    """Any long computation fails the test: a refusal must come before all of them."""
    def make(name):
        def boom(*args, **kwargs):
            raise AssertionError(f"{name} ran before the refusal")
        return boom

    _stub_long_work(monkeypatch, make)


@pytest.fixture
def reach_work(monkeypatch):
    """The long computations raise :class:`ReachedWork` (for drawn inputs that may be valid)."""
    def make(name):
        def reached(*args, **kwargs):
            raise ReachedWork(name)
        return reached

    _stub_long_work(monkeypatch, make)


@pytest.fixture(autouse=True)
def quiet(monkeypatch):
    monkeypatch.setenv("OSPNN_QUIET", "1")  # progress lines off: standard error holds only the error


def tree(*roots: Path) -> dict[str, str]:
    """Every entry under ``roots`` (not following links): a file by its SHA-256, a link by its
    target, a folder as such."""
    out = {}
    for root in roots:
        for folder, dirs, names in os.walk(root):
            out[folder] = "folder"
            for name in dirs + names:
                path = os.path.join(folder, name)
                if os.path.islink(path):
                    out[path] = "link -> " + os.readlink(path)
                elif os.path.isfile(path):
                    out[path] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return out


def refused(capfd, argv: list[str], *, code: int = 2) -> str:
    """Run ``ospnn argv``: exit ``code`` with ONE error line on standard error, no traceback."""
    got = main([str(a) for a in argv])
    out, err = capfd.readouterr()
    lines = err.strip().splitlines()
    assert got == code, err
    assert len(lines) == 1 and lines[0].startswith(f"ospnn {argv[0]}: error: "), err
    assert "Traceback" not in out + err
    return lines[0]


# ----------------------------------------------------------------------------- robot descriptions

INERTIAL = '<inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>'
LIMIT = '<limit lower="-1" upper="1" effort="1" velocity="1"/>'


def link(name: str) -> str:
    return f'<link name="{name}">{INERTIAL}</link>'


def joint(name: str, parent: str, child: str, kind: str = "revolute", extra: str = LIMIT) -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<axis xyz="0 0 1"/>{extra}</joint>')


def robot(*parts: str, head: str = "") -> str:
    return f'{head}<robot name="r">{"".join(parts)}</robot>'


def puma_with(extra: str) -> str:
    return PUMA.replace("</robot>", extra + "\n</robot>")


LAUGHS = ('<?xml version="1.0"?>\n<!DOCTYPE robot [\n  <!ENTITY a "hahahahahahahahahaha">\n'
          + "".join(f'  <!ENTITY {chr(98 + k)} "{("&" + chr(97 + k) + ";") * 10}">\n' for k in range(8)) + "]>\n")

BAD_URDFS = {
    "a joint closing a loop on the PUMA": (puma_with(joint("loop", "link6", "link2")),
                                           "link 'link2' is the child of two joints, 'joint2' and 'loop'"),
    "a loop beside the tree": (robot(link("base"), link("a"), link("b"), link("c"), joint("j1", "base", "a"),
                                     joint("j2", "b", "c"), joint("j3", "c", "b")),
                               "link 'b' is not reached from the root link 'base': the joints 'j2', 'j3' close a loop"),
    "every link some joint's child": (robot(link("a"), link("b"), joint("j1", "a", "b"), joint("j2", "b", "a")),
                                      "is not reached from any root (every link has a parent joint)"),
    "a joint naming a missing link": (robot(link("a"), joint("j1", "a", "nowhere")),
                                      "joint 'j1' names the link 'nowhere' as its child, and the URDF has no such link"),
    "two root links": (robot(link("a"), link("b"), link("c"), joint("j1", "a", "b")),
                       "2 links have no parent joint ('a', 'c')"),
    "a joint on one link": (robot(link("a"), link("b"), joint("j0", "a", "b"), joint("j1", "b", "b")),
                            "joint 'j1' joins the link 'b' to itself"),
    "a link twice": (robot(link("a"), link("a"), link("b"), joint("j1", "a", "b")), "link 'a' is defined twice"),
    "a joint twice": (robot(link("a"), link("b"), link("c"), joint("j1", "a", "b"), joint("j1", "b", "c")),
                      "joint 'j1' is defined twice"),
    "an unknown joint type": (robot(link("a"), link("b"), joint("j1", "a", "b", kind="hinge")),
                              "joint 'j1' has the type 'hinge', not one of revolute"),
    "a revolute joint without limits": (robot(link("a"), link("b"), joint("j1", "a", "b", extra="")),
                                        "joint 'j1' (revolute) has no <limit lower upper effort velocity>"),
    "limits without a range": (robot(link("a"), link("b"),
                                     joint("j1", "a", "b", kind="prismatic", extra='<limit effort="1" velocity="1"/>')),
                               "joint 'j1' (prismatic): <limit> needs lower and upper"),
    "limits upside down": (robot(link("a"), link("b"), joint("j1", "a", "b", extra=LIMIT.replace('"-1"', '"2"'))),
                           "joint 'j1': <limit lower=2 upper=1> has lower above upper"),
    "a limit that is no number": (robot(link("a"), link("b"),
                                        joint("j1", "a", "b", extra=LIMIT.replace('"-1"', '"a lot"'))),
                                  "joint 'j1': <limit lower='a lot'> is not a number"),
    "a limit that is not finite": (robot(link("a"), link("b"), joint("j1", "a", "b", extra=LIMIT.replace('"1" e', '"inf" e'))),
                                   "joint 'j1': <limit upper='inf'> is not finite"),
    "XML entities (a billion laughs)": (LAUGHS + robot(link("&i;"), link("b"), joint("j1", "&i;", "b")),
                                        "declares XML entities (<!ENTITY ...>)"),
    "elements nested 5000 deep": (robot(link("a"), link("b"), joint("j1", "a", "b"), "<x>" * 5000 + "</x>" * 5000),
                                  "XML elements nested more than 32 deep"),
}


@pytest.mark.parametrize("case", list(BAD_URDFS))
def test_a_bad_robot_description_is_refused_before_pinocchio_sees_it(case, tmp_path, capfd, monkeypatch):
    text, message = BAD_URDFS[case]
    urdf = tmp_path / "bad.urdf"
    urdf.write_text(text)

    def pinocchio(*args, **kwargs):
        raise AssertionError("Pinocchio parsed a URDF that was refused")

    monkeypatch.setattr(description.pin, "buildModelFromXML", pinocchio)
    before = tree(tmp_path)
    line = refused(capfd, ["model", "--urdf", urdf])
    assert str(urdf) in line and message in line, line
    assert tree(tmp_path) == before


def test_a_loop_that_crashed_pinocchio_is_one_line_in_a_fresh_process(tmp_path):
    """The PUMA with a joint closing a loop, through the real parser: no SIGSEGV (exit 139)."""
    urdf = tmp_path / "loop.urdf"
    urdf.write_text(BAD_URDFS["a joint closing a loop on the PUMA"][0])
    done = subprocess.run([sys.executable, "-m", "ospnn", "model", "--urdf", str(urdf)], capture_output=True,
                          text=True, env={**os.environ, "OSPNN_QUIET": "1"}, timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "is the child of two joints" in done.stderr and not done.stdout


def test_urdfdom_own_messages_are_folded_into_the_one_line(tmp_path, capfd):
    urdf = tmp_path / "origin.urdf"
    urdf.write_text(robot(link("a"), link("b"), joint("j1", "a", "b", extra='<origin xyz="1 x 2"/>' + LIMIT)))
    line = refused(capfd, ["model", "--urdf", urdf])
    assert "Pinocchio cannot build a model" in line
    assert "(urdfdom: Error: Unable to parse component [x] to a double" in line
    assert "Malformed parent origin element for joint [j1]" in line and "at line" not in line


def _huge(path: Path) -> None:
    path.write_bytes(b"")
    os.truncate(path, 65 * 2**20)  # sparse: 65 MiB of zeros that take no room


@pytest.mark.parametrize("make, message", [
    (lambda p: p.write_bytes(b"<robot name='PUMA \xe9'/>"), "cannot read the URDF file: 'utf-8'"),
    (_huge, "is larger than 64 MiB, the limit of an input file"),
    (lambda p: p.write_bytes(b"<robot name='r'>\x00</robot>"), "malformed URDF XML"),
])
def test_unreadable_robot_files(make, message, tmp_path, capfd):
    urdf = tmp_path / "r.urdf"
    make(urdf)
    before = tree(tmp_path)
    line = refused(capfd, ["model", "--urdf", urdf])
    assert str(urdf) in line and message in line, line
    assert tree(tmp_path) == before


def test_a_urdf_that_is_a_link_to_a_device_is_no_urdf_file(tmp_path, capfd):
    (tmp_path / "zero.urdf").symlink_to("/dev/zero")
    assert "no URDF file at" in refused(capfd, ["model", "--urdf", tmp_path / "zero.urdf"])


def test_simulate_with_a_looped_robot_is_refused_before_any_work(tmp_path, capfd, no_long_work):
    urdf = tmp_path / "loop.urdf"
    urdf.write_text(BAD_URDFS["a joint closing a loop on the PUMA"][0])
    config = tmp_path / "c.toml"
    config.write_text(f'[model]\nrobot = "{urdf}"\n')
    line = refused(capfd, ["simulate", "--config", config, "--out", tmp_path / "o"])
    assert "link 'link2' is the child of two joints" in line
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- configuration files


@pytest.mark.parametrize("content, message", [
    (lambda p: p.write_text("a = " + "[" * 100_000 + "]" * 100_000), "nested more deeply than the limit of 32"),
    (lambda p: p.write_text("[" + ".".join(["t"] * 200) + "]\nx = 1\n"), "nested more than 32 levels deep"),
    (lambda p: p.write_bytes(b"[trajectory]\nradius = 0.1 # \xe9\n"), "cannot read the configuration file: 'utf-8'"),
    (lambda p: p.mkdir(), "is a folder, not a file"),
    (lambda p: p.symlink_to("/dev/zero"), "is larger than 64 MiB"),
    (lambda p: p.symlink_to(p), "cannot read the configuration file"),  # a link to itself
])
def test_unreadable_configuration_files(content, message, tmp_path, capfd, no_long_work):
    config = tmp_path / "c.toml"
    content(config)
    before = tree(tmp_path)
    line = refused(capfd, ["simulate", "--config", config, "--out", tmp_path / "o"])
    assert str(config) in line and message in line, line
    assert tree(tmp_path) == before


def _leaf(key: str) -> str:
    return key.rsplit(".", 1)[-1]


hostile_values = st.one_of(
    st.integers(-2**70, 2**70), st.sampled_from([0, -1, 2**31, 2**63 - 1, 10**18]),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([5e-324, 1e-300, 1e300, -0.0]),
    st.booleans(), st.text(max_size=6), st.sampled_from(["", "\x00", "a\nb", "../../etc/passwd", "é" * 3]),
    st.lists(st.floats(-1e6, 1e6) | st.integers(-5, 5), max_size=7), st.dictionaries(st.text("ab", max_size=2),
                                                                                          st.integers(), max_size=2),
)
config_keys = st.sampled_from(sorted(CONFIG_KEYS)) | st.sampled_from(
    ["trajectory", "simulation.rate", "controllers.nn.kapa", "nowhere", "model.locked_joints.joint2"])


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(changes=st.lists(st.tuples(config_keys, hostile_values), min_size=1, max_size=3))
def test_any_configuration_value_is_refused_in_one_line_or_runs(changes, tmp_path_factory, capfd, reach_work):
    """A drawn configuration either reaches the long work or is refused, before it, in one line
    that names one of the drawn keys or values; nothing is written either way (the output
    folder is created only on the way to the work)."""
    folder = tmp_path_factory.mktemp("config")
    data: dict = {}
    for key, value in changes:
        node = data
        *tables, name = key.split(".")
        for t in tables:
            node = node.setdefault(t, {}) if isinstance(node.get(t, {}), dict) else node
        node[name] = value
    config = folder / "c.toml"
    config.write_text(tomli_w.dumps(data))
    before = tree(folder)
    try:
        code = main(["simulate", "--config", str(config), "--out", str(folder / "o")])
    except ReachedWork:
        event("valid: reached the work")
        assert (folder / "o").is_dir()
        capfd.readouterr()
        return
    event("refused")
    out, err = capfd.readouterr()
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("ospnn simulate: error: "), err
    line = lines[0]
    named = [k for k, v in changes if k in line or f"'{_leaf(k)}'" in line or repr(v) in line or
             (isinstance(v, str) and v and v in line) or
             (k.startswith("model.locked_joints.") and "after locking" in line)]  # a lock leaves too few joints
    assert named, (changes, line)
    assert tree(folder) == before


# ----------------------------------------------------------------------------- output locations


BAD_OUTPUTS = {
    "simulate into /proc": (["simulate", "--out", "/proc/ospnn-hostile"],
                            "--out /proc/ospnn-hostile: cannot create the folder /proc/ospnn-hostile: "
                            "no such file or folder, and none can be made there (ENOENT)"),
    "simulate into /sys": (["simulate", "--out", "/sys/ospnn-hostile/o"],
                           "cannot create the folder /sys/ospnn-hostile: operation not permitted"),
    "report into /proc": (["report", "--out", "/proc/ospnn-hostile/r.pdf"],
                          "--out /proc/ospnn-hostile/r.pdf: cannot create the folder /proc/ospnn-hostile"),
    "verify --json into /proc": (["verify", "--json", "/proc/v.json", "--out", "{tmp}/plots"],
                                 "--json /proc/v.json: cannot write in the folder /proc"),
    "study into /proc": (["study", "payload", "--out", "/proc/ospnn-hostile"],
                         "--out /proc/ospnn-hostile: cannot create the folder"),
    "sweep --plot into /proc": (["sweep", "{tmp}/s.toml", "--db", "{tmp}/s.sqlite", "--plot", "/proc/p"],
                                "--plot /proc/p: cannot create the folder /proc/p"),
    "export into /proc": (["export", "--controller", "pdg", "--out", "/proc/ospnn-hostile"],
                          "--out /proc/ospnn-hostile: cannot create the folder /proc/ospnn-hostile"),
    "export through a dangling link": (["export", "--controller", "pdg", "--out", "{tmp}/dangling"],
                                       "{tmp}/dangling is a symbolic link to nothing (or a loop)"),
    "a dangling link": (["simulate", "--out", "{tmp}/dangling"],
                        "{tmp}/dangling is a symbolic link to nothing (or a loop)"),
    "a link loop": (["simulate", "--out", "{tmp}/loop/o"], "--out {tmp}/loop/o:"),
    "a name too long": (["simulate", "--out", "{tmp}/" + "n" * 300], "the name is too long (ENAMETOOLONG)"),
}


@pytest.mark.parametrize("case", list(BAD_OUTPUTS))
def test_an_output_that_cannot_be_created_is_refused_before_any_work(case, tmp_path, capfd, no_long_work):
    argv, message = BAD_OUTPUTS[case]
    (tmp_path / "s.toml").write_text('controllers = ["pdg"]\n[[axis]]\nkey = "controllers.nn.kappa"\n'
                                     'values = [0.02, 0.03]\n')
    (tmp_path / "dangling").symlink_to(tmp_path / "nothing")
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    before = tree(tmp_path)
    line = refused(capfd, [a.format(tmp=tmp_path) for a in argv])
    assert message.format(tmp=tmp_path) in line, line
    assert tree(tmp_path) == before  # no database, no plot folder, nothing


def test_an_output_link_is_replaced_never_written_through(tmp_path):
    precious = tmp_path / "precious.json"
    precious.write_text("someone else's")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "summary.json").symlink_to(precious)
    files.write_atomic(tmp_path / "out" / "summary.json", "{}\n")
    assert precious.read_text() == "someone else's"
    assert not (tmp_path / "out" / "summary.json").is_symlink()
    assert (tmp_path / "out" / "summary.json").read_text() == "{}\n"


# ----------------------------------------------------------------------------- full and read-only disks


class SimulatedDisk:
    """A folder that behaves as a small disk: ``os.replace`` into it beyond ``size`` bytes, and
    the output folder's trial write while :attr:`full`, fail with ENOSPC; ``os.mkdir`` in it
    with EROFS while :attr:`read_only`; a new SQLite connection to a file in it is capped by
    ``PRAGMA max_page_count`` (SQLite then fails as on a full disk) until :meth:`grow`."""

    real = False

    def __init__(self, path: Path, size: int, monkeypatch, read_only: bool = False):
        self.path, self.size, self.full, self.read_only, self.capped = path, size, False, read_only, True
        path.mkdir()
        replace, fsync, mkdir, connect = os.replace, os.fsync, os.mkdir, sqlite3.connect

        def inside(p) -> bool:
            return Path(os.path.abspath(p)).is_relative_to(self.path)

        def used() -> int:
            return sum(f.stat().st_size for f in self.path.rglob("*") if f.is_file())

        def fake_replace(src, dst, **kw):
            if inside(dst) and used() > self.size:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(dst))
            return replace(src, dst, **kw)

        def fake_fsync(fd):
            if self.full and inside(os.readlink(f"/proc/self/fd/{fd}")):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return fsync(fd)

        def fake_mkdir(p, *args, **kw):
            if self.read_only and inside(p):
                raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(p))
            return mkdir(p, *args, **kw)

        def fake_connect(target, *args, **kw):
            conn = connect(target, *args, **kw)
            if self.capped and isinstance(target, (str, Path)) and inside(target):
                conn.execute(f"PRAGMA max_page_count = {max(2, self.size // 4096)}")
            return conn

        monkeypatch.setattr(os, "replace", fake_replace)
        monkeypatch.setattr(os, "fsync", fake_fsync)
        monkeypatch.setattr(os, "mkdir", fake_mkdir)
        monkeypatch.setattr(sqlite3, "connect", fake_connect)

    def fill(self) -> None:
        self.full = True

    def grow(self, size: int) -> None:
        self.size, self.full, self.capped = size, False, False


class MountedDisk:
    """A tmpfs of ``size`` bytes mounted on ``path`` (read-only on request)."""

    real = True

    def __init__(self, path: Path, size: int, read_only: bool = False):
        self.path = path
        path.mkdir()
        options = f"size={size}" + (",ro" if read_only else "")
        subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], check=True, capture_output=True)

    def fill(self) -> None:
        fd = os.open(self.path / "filler", os.O_WRONLY | os.O_CREAT)
        try:
            while True:
                os.write(fd, b"\0" * 4096)
        except OSError as exc:
            assert exc.errno == errno.ENOSPC
        finally:
            os.close(fd)

    def grow(self, size: int) -> None:
        subprocess.run(["mount", "-o", f"remount,size={size}", str(self.path)], check=True, capture_output=True)

    def close(self) -> None:
        if subprocess.run(["umount", str(self.path)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(self.path)], capture_output=True)  # still open somewhere: detach


def _can_mount(folder: Path) -> bool:
    if os.environ.get("OSPNN_TEST_SIMULATED_DISK") == "1" or os.geteuid() != 0:
        return False
    probe = folder / "probe"
    probe.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(probe)], capture_output=True)
    if done.returncode == 0:
        subprocess.run(["umount", str(probe)], capture_output=True)
    probe.rmdir()
    return done.returncode == 0


@pytest.fixture
def small_disk(tmp_path, monkeypatch):
    """``make(size, read_only=False)``: a small disk at ``tmp_path/disk<n>`` (see the module docstring)."""
    mounted = []
    real = _can_mount(tmp_path)

    def make(size: int, read_only: bool = False):
        path = tmp_path / f"disk{len(mounted)}"
        disk = MountedDisk(path, size, read_only) if real else SimulatedDisk(path, size, monkeypatch, read_only)
        mounted.append(disk)
        return disk

    yield make
    for disk in mounted:
        if disk.real:
            disk.close()


def test_a_full_disk_is_refused_before_any_work(tmp_path, small_disk, capfd, no_long_work):
    disk = small_disk(64 * 1024)
    disk.fill()
    before = tree(disk.path)
    line = refused(capfd, ["simulate", "--out", disk.path / "o"])
    assert f"--out {disk.path / 'o'}: cannot write in the folder {disk.path / 'o'}: no space left on the device " \
           "(ENOSPC)" in line, line
    assert tree(disk.path) == before  # the folder made for the trial is gone again


def test_an_export_onto_a_full_disk_is_refused_before_any_work(tmp_path, small_disk, capfd, no_long_work):
    disk = small_disk(64 * 1024)
    disk.fill()
    before = tree(disk.path)
    line = refused(capfd, ["export", "--controller", "nn", "--out", disk.path / "pkg"])
    assert f"--out {disk.path / 'pkg'}: cannot write in the folder {disk.path / 'pkg'}: no space left on the " \
           "device (ENOSPC)" in line, line
    assert tree(disk.path) == before


def test_export_refuses_a_network_too_large_to_build(tmp_path, capfd, no_long_work):
    config = tmp_path / "c.toml"
    config.write_text("[controllers.nn]\nhidden = [10, 10, 10, 20000]\n")
    assert "controllers.nn.hidden = [10, 10, 10, 20000] exceeds the limit of 10000" in \
        refused(capfd, ["export", "--controller", "nn", "--config", config, "--out", tmp_path / "pkg"])
    assert not (tmp_path / "pkg").exists()


def test_a_read_only_disk_is_refused_before_any_work(tmp_path, small_disk, capfd, no_long_work):
    disk = small_disk(64 * 1024, read_only=True)
    line = refused(capfd, ["simulate", "--out", disk.path / "o"])
    # a mounted read-only disk is seen by the access check, a simulated one when the folder is made
    where = f"cannot write in the folder {disk.path}" if disk.real else f"cannot create the folder {disk.path / 'o'}"
    assert f"--out {disk.path / 'o'}: {where}: read-only file system (EROFS)" in line, line


def test_a_disk_filling_up_while_writing_leaves_whole_files_only(tmp_path, small_disk, capfd):
    """The 0.2 s runs simulate (warm: a few seconds); the figures no longer fit on 64 KiB."""
    disk = small_disk(64 * 1024)
    config = tmp_path / "tiny.toml"
    config.write_text(TINY)
    before = tree(tmp_path)
    out = disk.path / "o"
    line = refused(capfd, ["simulate", "--config", config, "--out", out])
    assert f"cannot write {out}/" in line and "no space left on the device (ENOSPC)" in line, line
    written = sorted(p.name for p in out.iterdir())
    assert not [n for n in written if ".tmp-" in n]  # nothing half-written
    for name in written:  # every file there is whole
        if name.endswith(".npz"):
            assert np.load(out / name)["t"][-1] == pytest.approx(0.2)
    after = tree(tmp_path)
    assert {k: v for k, v in after.items() if not k.startswith(str(disk.path))} == \
           {k: v for k, v in before.items() if not k.startswith(str(disk.path))}


def _invalid_sweep(path: Path, samples: int) -> Path:
    """A spec every run of which is invalid (a filter cut-off above the Nyquist frequency): its
    rows are recorded at once by the client, no cluster needed."""
    path.write_text(f'controllers = ["pdg"]\nsamples = {samples}\n[[axis]]\nkey = "sensing.lpf_cutoff_hz"\n'
                    'distribution = "uniform"\nlow = 600.0\nhigh = 900.0\n')
    return path


def test_a_sweep_whose_disk_fills_keeps_its_rows_and_says_how_to_resume(tmp_path, small_disk, capfd):
    disk = small_disk(256 * 1024)
    spec = _invalid_sweep(tmp_path / "full.toml", 3000)
    db = disk.path / "full.sqlite"
    line = refused(capfd, ["sweep", spec, "--db", db])
    assert f"--db {db}: cannot record a run: the disk is full (SQLite: database or disk is full)" in line, line
    assert "rows already recorded are kept: free some space, then rerun the same command with --resume" in line
    with contextlib.closing(sqlite3.connect(f"file:{db}?mode=ro", uri=True)) as conn:  # closed: the disk unmounts
        kept = conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert 0 < kept < 3000 and f"the {kept} rows" in line
    disk.grow(32 * 2**20)
    assert main(["sweep", str(spec), "--db", str(db), "--resume"]) == 1  # every row invalid: a result
    assert f"{3000 - kept} runs recorded, {kept} already in the database" in capfd.readouterr().out
    frame = ospnn.sim.sweep.read_sweep(db)
    assert len(frame) == 3000 and frame["run_key"].is_unique and set(frame["status"]) == {"invalid"}


# ----------------------------------------------------------------------------- sizes


@pytest.mark.parametrize("toml, message", [
    ("[trajectory]\nduration = 1e12\n", "trajectory.duration = 1e+12 s at simulation.control_rate = 1000 Hz is "
                                        "1e+15 control steps of simulation.substeps = 2 plant steps each, more than "
                                        "the limit of 1e+10 plant steps"),
    ("[trajectory]\nnn_duration = 4e6\n[simulation]\nlog_decimation = 1\n",
     "trajectory.nn_duration = 4e+06 s logs 4000000001 rows of 86 numbers"),  # 46, and σ̂ of 4 x 10 nodes
    ("[trajectory]\nduration = 0.0004\n", "trajectory.duration = 0.0004 s is shorter than one control period "
                                          "(0.001 s at simulation.control_rate = 1000 Hz): the run would simulate nothing"),
    ("[trajectory]\nduration = 0.005\n", "trajectory.duration = 0.005 s is 5 control steps, fewer than "
                                         "simulation.log_decimation = 10: only the initial sample would be logged"),
    ("[simulation]\nlog_decimation = 4294967296\n", "'simulation.log_decimation' must be at most 2147483647"),
    ("[simulation]\nsubsteps = 100000000\n", "simulation.substeps = 100000000 plant steps each"),
    ("[controllers.nn]\nhidden = [100000, 10, 10, 10]\n", "controllers.nn.hidden = [100000, 10, 10, 10] exceeds the "
                                                          "limit of 10000"),
    ("[trajectory]\nsamples_checked = 1000000000\n", "trajectory.samples_checked = 1000000000 exceeds the limit"),
])
def test_a_run_too_short_or_too_large_is_refused_with_the_numbers(toml, message, tmp_path, capfd, no_long_work):
    config = tmp_path / "c.toml"
    config.write_text(toml)
    line = refused(capfd, ["simulate", "--config", config, "--out", tmp_path / "o"])
    assert message in line, line
    assert not (tmp_path / "o").exists()


def test_bench_refuses_a_network_too_large_to_build(tmp_path, capfd, no_long_work):
    config = tmp_path / "c.toml"
    config.write_text("[controllers.nn]\nhidden = [10, 10, 10, 20000]\n")
    assert "controllers.nn.hidden = [10, 10, 10, 20000] exceeds the limit of 10000" in \
        refused(capfd, ["bench", "--config", config])


def test_the_log_limit_follows_the_memory_at_hand(tmp_path, capfd, no_long_work, monkeypatch):
    monkeypatch.setattr(limits, "available_memory", lambda: 2 * 2**20)  # 2 MiB: a 15 s run's log no longer fits
    line = refused(capfd, ["simulate", "--controller", "pdg", "--out", tmp_path / "o"])
    assert "trajectory.duration = 15 s logs 1501 rows of 46 numbers" in line
    assert "more than the limit of half the available memory (1.0 MiB of 2.0 MiB)" in line


@pytest.mark.parametrize("argv, message", [
    (["sweep", "{tmp}/big.toml", "--db", "{tmp}/big.sqlite"],
     "{tmp}/big.toml: samples = 1000000000 exceeds the limit of 1000000 runs of a sweep"),
    (["sweep", "{tmp}/count.toml", "--db", "{tmp}/big.sqlite"],
     "{tmp}/count.toml: axis 1 ('controllers.nn.seed'): count = 1000000000 exceeds the limit of 1000000"),
    (["study", "seeds", "--size", "1000000000", "--out", "{tmp}/s"],
     "--size 1000000000: {specs}/seeds.toml: size 1000000000 exceeds the limit of 1000000 runs"),
    (["report", "--study-size", "1000000000", "--out", "{tmp}/r/r.pdf"],
     "--study-size 1000000000: {specs}/model-error.toml: size 1000000000 exceeds the limit"),
])
def test_a_sweep_or_study_too_large_is_refused_without_building_it(argv, message, tmp_path, capfd, no_long_work):
    import tracemalloc

    (tmp_path / "big.toml").write_text('controllers = ["pdg"]\nsamples = 1000000000\n[[axis]]\n'
                                       'key = "controllers.nn.kappa"\ndistribution = "uniform"\nlow = 0.01\nhigh = 0.1\n')
    (tmp_path / "count.toml").write_text('controllers = ["nn"]\n[[axis]]\nkey = "controllers.nn.seed"\ncount = 1000000000\n')
    before = tree(tmp_path)
    tracemalloc.start()
    start = time.perf_counter()
    try:
        line = refused(capfd, [a.format(tmp=tmp_path) for a in argv])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    specs = Path(ospnn.sim.sweep.SPECS_DIR)
    assert message.format(tmp=tmp_path, specs=specs) in line, line
    assert time.perf_counter() - start < 20 and peak < 200 * 2**20  # nothing of its size was built
    assert tree(tmp_path) == before


def test_a_sweep_larger_than_the_memory_holds_is_refused(tmp_path, capfd, no_long_work, monkeypatch):
    monkeypatch.setattr(limits, "available_memory", lambda: 64 * 2**20)  # 32 MiB for the plan: 2048 runs
    spec = tmp_path / "s.toml"
    spec.write_text('controllers = ["pdg", "nn"]\n[[axis]]\nkey = "controllers.nn.seed"\ncount = 1500\n')
    line = refused(capfd, ["sweep", spec, "--db", tmp_path / "s.sqlite"])
    assert "3000 runs (1500 points x their controllers) exceed the limit of 2048 runs of a sweep (what half the " \
           "available memory, 32.0 MiB, holds planned at 16 KiB a run)" in line, line
    assert not (tmp_path / "s.sqlite").exists()


def test_a_large_random_sweep_is_drawn_a_chunk_at_a_time_with_the_same_numbers():
    from ospnn.sim.sweep import spec_from_dict
    from ospnn.sim.sweep.spec import DRAW_CHUNK

    n = 2 * DRAW_CHUNK + 17
    spec = spec_from_dict({"controllers": ["nn"], "samples": n, "seed": 5, "axis": [
        {"key": "controllers.nn.kappa", "distribution": "loguniform", "low": 0.01, "high": 0.1},
        {"key": "plant.payload.mass", "distribution": "normal", "mean": 1.0, "std": 0.2}]})
    rng = np.random.default_rng(5)  # the documented draws, all at once
    kappa = np.exp(rng.uniform(np.log(0.01), np.log(0.1), n))
    mass = rng.normal(1.0, 0.2, n)
    points = spec.points()
    for k, point in enumerate(points):
        assert point == {"controllers.nn.kappa": kappa[k], "plant.payload.mass": mass[k]}
    assert k == n - 1


@st.composite
def sweep_specs(draw):
    """Spec tables, mostly wrong somewhere: keys, values, counts, distributions, sizes."""
    keys = st.sampled_from(["controllers.nn.kappa", "trajectory.radius", "controllers.nn.seed", "sensing.estimator",
                            "trajectory.duration", "controllers.pdg.kp", "simulation.log_decimation", "nowhere"])
    axes = []
    for _ in range(draw(st.integers(0, 2))):
        axis = {"key": draw(st.one_of(keys, keys, keys, hostile_values))}  # mostly real keys: their values matter
        kind = draw(st.sampled_from(["values", "count", "random", "junk"]))
        if kind == "values":
            axis["values"] = draw(st.lists(st.floats(0.01, 1.0) | hostile_values, max_size=4) | hostile_values)
        elif kind == "count":
            axis["count"] = draw(st.integers(-3, 4) | st.sampled_from([10**7, 10**9, 2**63 - 1]) | hostile_values)
        elif kind == "random":
            axis["distribution"] = draw(st.sampled_from(["uniform", "loguniform", "normal", "cauchy"]))
            for name in draw(st.lists(st.sampled_from(["low", "high", "mean", "std"]), max_size=3, unique=True)):
                axis[name] = draw(hostile_values)
        else:
            axis[draw(st.sampled_from(["vals", "start", "samples"]))] = draw(hostile_values)
        axes.append(axis)
    controllers = st.lists(st.sampled_from(["id", "pdg", "nn"]), min_size=1, max_size=3, unique=True)
    spec = {"controllers": draw(st.one_of(controllers, controllers, st.lists(st.sampled_from(["pdg", "ppd"]),
                                                                             max_size=3), hostile_values))}
    if axes:
        spec["axis"] = axes
    if draw(st.booleans()):
        spec["samples"] = draw(st.integers(1, 4) | st.sampled_from([0, -1, 10**9]) | hostile_values)
    if draw(st.booleans()):
        spec["seed"] = draw(hostile_values)
    return spec


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(table=sweep_specs())
def test_any_sweep_spec_is_refused_in_one_line_or_runs(table, tmp_path_factory, capfd, reach_work):
    """A drawn spec either reaches the run (``run_sweep``, stubbed) or is refused in one line
    naming the spec file; no database is created, nothing else written."""
    folder = tmp_path_factory.mktemp("spec")
    path = folder / "s.toml"
    try:
        path.write_text(tomli_w.dumps(table))
    except (TypeError, ValueError):  # not expressible in TOML (a nested list of tables...): no input
        return
    before = tree(folder)
    try:
        code = main(["sweep", str(path), "--db", str(folder / "s.sqlite")])
    except ReachedWork:
        event("valid: reached the run")
        capfd.readouterr()
        assert not (folder / "s.sqlite").exists()
        return
    event("refused")
    out, err = capfd.readouterr()
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith(f"ospnn sweep: error: {path}"), (table, err)
    assert tree(folder) == before


# ----------------------------------------------------------------------------- databases


def _foreign(path: Path, wal: bool = False) -> Path:
    conn = sqlite3.connect(path)
    if wal:
        conn.execute("PRAGMA journal_mode=WAL")
    conn.execute("CREATE TABLE notes (text TEXT)")
    conn.execute("INSERT INTO notes VALUES ('someone else''s')")
    conn.commit()
    conn.close()
    return path


def _spec(folder: Path, values=(0.0001, 0.0002), radius: float | None = None) -> Path:
    """A two-run sweep whose runs are too short to simulate (rows at once, no cluster)."""
    body = f'controllers = ["pdg"]\n[[axis]]\nkey = "trajectory.duration"\nvalues = {list(values)}\n'
    if radius is not None:
        body += f"[base.trajectory]\nradius = {radius}\n"
    path = folder / f"spec-{len(list(folder.glob('spec-*')))}.toml"
    path.write_text(body)
    return path


@pytest.mark.parametrize("make, message", [
    (lambda p: _foreign(p), "an SQLite database of something else (tables ['notes'])"),
    (lambda p: _foreign(p, wal=True), "an SQLite database of something else (tables ['notes'])"),
    (lambda p: p.write_bytes(os.urandom(5000)), "not a usable SQLite database: file is not a database"),
    (lambda p: p.write_bytes(b"SQLite format 3\x00" + b"\xff" * 5000), "not a usable SQLite database"),
])
def test_another_programs_database_is_refused_as_it_was_found(make, message, tmp_path, capfd, no_long_work):
    db = tmp_path / "theirs.db"
    make(db)
    (tmp_path / "link.db").symlink_to(db)
    spec = _spec(tmp_path)
    before = tree(tmp_path)
    for target in (db, tmp_path / "link.db"):
        line = refused(capfd, ["sweep", spec, "--db", target])
        assert f"--db {target}" in line and message in line, line
    assert tree(tmp_path) == before  # not a byte changed, no -wal or -shm beside it


def test_resume_with_another_spec_is_refused_naming_what_differs(tmp_path, capfd):
    db = tmp_path / "mine.sqlite"
    assert main(["sweep", str(_spec(tmp_path)), "--db", str(db)]) == 1  # two invalid rows: a result
    capfd.readouterr()
    before = tree(tmp_path)
    other = _spec(tmp_path, values=(0.0001, 0.0003), radius=0.09)
    line = refused(capfd, ["sweep", other, "--db", db, "--resume"])
    assert f"--db {db} holds 2 runs of another spec (sweep 'spec-0'): base trajectory.radius = 0.1 there, 0.09 " \
           "here; axis 'trajectory.duration' [0.0001, 0.0002] there, [0.0001, 0.0003] here" in line, line
    assert tree(tmp_path) == {**before, str(other): tree(tmp_path)[str(other)]}
    assert main(["sweep", str(tmp_path / "spec-0.toml"), "--db", str(db), "--resume"]) == 1  # its own spec resumes
    assert "0 runs recorded, 2 already in the database" in capfd.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["sweep", "{spec}", "--workers", "0", "--db", "{tmp}/new.sqlite"], "--workers 0: needs at least one worker"),
    (["sweep", "{spec}", "--workers", "-3", "--db", "{tmp}/new.sqlite"], "--workers -3: needs at least one worker"),
    (["study", "payload", "--workers", "0", "--out", "{tmp}/studies"], "--workers 0: needs at least one worker"),
])
def test_bad_workers_are_refused_before_a_database_exists(argv, message, tmp_path, capfd, no_long_work):
    spec = tmp_path / "s.toml"
    spec.write_text('controllers = ["pdg"]\n[[axis]]\nkey = "controllers.nn.kappa"\nvalues = [0.02, 0.03]\n')
    line = refused(capfd, [a.format(tmp=tmp_path, spec=spec) for a in argv])
    assert message in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_an_unreachable_scheduler_leaves_no_database(tmp_path, capfd, monkeypatch):
    monkeypatch.setattr(ospnn.sim.sweep.runner, "CONNECT_TIMEOUT_S", 0.5)
    spec = tmp_path / "s.toml"
    spec.write_text('controllers = ["pdg"]\n[[axis]]\nkey = "controllers.nn.kappa"\nvalues = [0.02, 0.03]\n'
                    + TINY.replace("[trajectory]", "[base.trajectory]"))
    line = refused(capfd, ["sweep", spec, "--scheduler", "tcp://127.0.0.1:1", "--db", tmp_path / "s.sqlite"])
    assert "--scheduler tcp://127.0.0.1:1: cannot reach the Dask scheduler" in line
    assert not (tmp_path / "s.sqlite").exists()


def test_a_database_locked_by_another_process_is_refused_unchanged(tmp_path, capfd, monkeypatch, no_long_work):
    db = _foreign(tmp_path / "locked.db")
    spec = _spec(tmp_path)
    before = tree(tmp_path)
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sqlite3, sys, time
        conn = sqlite3.connect({str(db)!r}, isolation_level=None)
        conn.execute("BEGIN EXCLUSIVE")
        print("locked", flush=True)
        time.sleep(60)
    """)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        monkeypatch.setattr(database, "LOCK_TIMEOUT_S", 0.5)
        line = refused(capfd, ["sweep", spec, "--db", db])
    finally:
        holder.kill()
        holder.wait()
    assert f"--db {db}: the database is locked by another process (waited 0.5 s; SQLite: database is locked)" \
           in line, line
    assert tree(tmp_path) == before


# ----------------------------------------------------------------------------- the write layer itself


@pytest.mark.parametrize("code, reason", [
    (errno.ENOSPC, "no space left on the device (ENOSPC)"), (errno.EROFS, "read-only file system (EROFS)"),
    (errno.EDQUOT, "disk quota exceeded (EDQUOT)"), (errno.EIO, "input/output error (EIO)"),
])
def test_a_failed_write_names_the_path_and_the_reason_and_leaves_nothing(code, reason, tmp_path, monkeypatch):
    target = tmp_path / "out.json"
    target.write_text("the old content")

    def fails(src, dst):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(files.os, "replace", fails)
    with pytest.raises(WriteError) as exc:
        files.write_atomic(target, "new")
    assert str(exc.value) == f"cannot write {target}: {reason}" and isinstance(exc.value, OSError)
    assert target.read_text() == "the old content" and sorted(tmp_path.iterdir()) == [target]


def test_the_sweep_metadata_records_its_spec(tmp_path):
    db = tmp_path / "m.sqlite"
    assert main(["sweep", str(_spec(tmp_path)), "--db", str(db)]) == 1
    with contextlib.closing(sqlite3.connect(db)) as conn:
        meta = dict(conn.execute("SELECT key, value FROM sweep_meta"))
    record = json.loads(meta["spec"])
    assert record["axes"] == {"trajectory.duration": [0.0001, 0.0002]} and record["controllers"] == ["pdg"]
    assert record["base"]["trajectory"]["radius"] == 0.1 and len(meta["spec_digest"]) == 16
