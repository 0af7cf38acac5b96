"""The paths a result or a failure takes out of the commands: exit status 1 of simulate, verify and
report, ``verify --json``, a write that fails half-way, a study database of another version set
aside, a worker of another ospnn version refused."""

from __future__ import annotations

import errno
import json
import sqlite3

import pytest
from conftest import synthetic_bench
from result_keys import VERIFY_JSON, key_paths

from ospnn.cli import main
from ospnn.core.config import Config
from ospnn.core.errors import OspnnError

DIVERGING = "[simulation]\nblowup_torque = 1e-3\n[trajectory]\nduration = 0.5\nnn_duration = 0.5\n"
"""A blow-up limit far below what the arm needs to hold itself: every run stops at its first sample."""


def test_simulate_exits_1_when_a_run_diverges(tmp_path, capsys):
    config = tmp_path / "wild.toml"
    config.write_text(DIVERGING)
    assert main(["simulate", "--config", str(config), "--controller", "pdg", "--out", str(tmp_path / "o")]) == 1
    out = capsys.readouterr().out
    assert "PD + gravity diverged: torque blow-up at t = 0.0000 s" in out
    rows = [line.split() for line in out.splitlines() if line[:1] in "XYZ" and line[1:2] == " "]
    assert [r[:4] for r in rows] == [[a, "diverged", "vs", paper] for a, paper in (("X", "12.5"), ("Y", "25.0"),
                                                                                  ("Z", "6.0"))]  # never a number
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())  # the result is still written
    assert summary["controllers"]["pdg"]["status"] == "torque blow-up" and summary["controllers"]["pdg"]["diverged"]


def test_verify_exits_1_when_a_property_fails_and_writes_its_json(tmp_path, capsys):
    """A condition limit of 10 below what the tube around the circle reaches (11): P4 fails, said
    on standard error and in the JSON, whose keys are verify.json's."""
    config = tmp_path / "strict.toml"
    config.write_text("[model]\nmax_jacobian_condition = 10.0\n[trajectory]\nnn_duration = 6.0\n")
    path = tmp_path / "v.json"
    assert main(["verify", "--config", str(config), "--samples", "100", "--json", str(path),
                 "--out", str(tmp_path / "plots"), "--region-starts", "2", "--search-starts", "4"]) == 1
    captured = capsys.readouterr()
    assert "verdict: FAILED: P4: the region reaches a (near-)singular pose: cond(J) = 11 > 10" in captured.out
    assert captured.err.strip().splitlines()[-1].startswith("ospnn verify: property fails: P4: ")
    data = json.loads(path.read_text())
    assert key_paths(data) == VERIFY_JSON | {"properties.P4.failure"}  # the failure is stated where it occurs
    assert data["holds"] is False and data["failures"][0].startswith("P4: ") and data["properties"]["P1"]["holds"]
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == ["Ztilde_vs_bZ.png", "kv_limit_vs_cutoff.png",
                                                                      "r_vs_br.png"]


def test_report_exits_1_when_a_run_diverges(tmp_path, capsys, monkeypatch):
    """The report is written (the divergence is its result), and the command says which runs stopped."""
    import ospnn.analysis.findings as findings

    def unavailable(*args, **kwargs):
        raise RuntimeError("not part of this test")

    for name in ("run_verify", "run_realtime", "run_studies", "tune_many"):
        monkeypatch.setattr(findings, name, unavailable)
    monkeypatch.setattr(findings, "run_bench", lambda *a, **k: synthetic_bench())
    config = tmp_path / "wild.toml"
    config.write_text(DIVERGING)
    out = tmp_path / "r.pdf"
    assert main(["report", "--config", str(config), "--out", str(out)]) == 1
    captured = capsys.readouterr()
    assert f"report: {out}" in captured.out and out.is_file()
    assert captured.err.strip().splitlines()[-1] == "note: diverged runs: id, pdg, nn (reported in the PDF)"
    data = json.loads((tmp_path / "r.data.json").read_text())
    assert {c: m["status"] for c, m in data["study"]["controllers"].items()} == dict.fromkeys(
        ("id", "pdg", "nn"), "torque blow-up")
    assert data["analysis"] == {"not_available": "ospnn.analysis.verify.run_verify raised RuntimeError: not part of "
                                                 "this test"}


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    import ospnn.core.cache as cache

    target = tmp_path / "summary.json"
    target.write_text("old")

    def full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(cache.os, "replace", full)
    with pytest.raises((OSError, OspnnError)):
        cache.write_atomic(target, "new" * 1000)
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_a_study_database_of_another_version_is_set_aside(tmp_path):
    """A payload.sqlite over other axes (the study's spec changed since) is renamed aside with its
    rows, never overwritten; the study runs into a new one."""
    from ospnn.sim.comparison import run_studies
    from ospnn.sim.sweep import SweepDatabase, spec_from_dict

    old = spec_from_dict({"controllers": ["pdg"], "axis": [{"key": "controllers.nn.kappa", "values": [0.1]}]},
                         "an older payload study", name="payload")
    db = SweepDatabase(tmp_path / "payload.sqlite", old, resume=False)
    db.conn.execute("INSERT INTO runs (run_key, controller, status) VALUES ('k', 'pdg', 'completed')")
    db.close()
    tiny = Config().updated({"trajectory": {"duration": 0.3, "nn_duration": 0.3}})
    result = run_studies(tiny, tmp_path, ("payload",), workers=1, show_progress=False)["payload"]
    assert result.runs == len(result.frame) == 18 and result.db == tmp_path / "payload.sqlite"
    aside = tmp_path / "payload.sqlite.1.old"
    with sqlite3.connect(aside) as conn:
        assert conn.execute("SELECT run_key, status FROM runs").fetchall() == [("k", "completed")]


class _Client:
    """What a Dask client's ``run(worker_info)`` answers: one worker's facts, or its error."""

    def __init__(self, answer):
        self.answer = answer

    def run(self, function):
        if isinstance(self.answer, Exception):
            raise self.answer
        return self.answer


def test_a_worker_of_another_version_is_refused():
    import ospnn
    from ospnn.sim.sweep import SweepError
    from ospnn.sim.sweep.runner import _check_workers

    ok = {"tcp://w:1": {"ospnn": ospnn.__version__, "python": "3.11", "pid": 1}}
    _check_workers(_Client(ok), "tcp://s:8786")  # the same version: accepted
    old = {"tcp://w:1": {"ospnn": "0.0.1", "python": "3.11", "pid": 1}}
    with pytest.raises(SweepError, match=rf"worker tcp://w:1 runs ospnn 0.0.1, this client {ospnn.__version__}"):
        _check_workers(_Client(old), "tcp://s:8786")
    with pytest.raises(SweepError, match=r"a worker cannot run ospnn \(ModuleNotFoundError: no ospnn\); install ospnn"):
        _check_workers(_Client(ModuleNotFoundError("no ospnn")), "tcp://s:8786")
