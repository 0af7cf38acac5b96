"""Issue 19: ``ospnn tune``, an equal tuning budget (tiny budgets here; the report runs the shipped
one). The driver finds a planted objective's known minimum; every controller gets exactly the
budget with the same sampler seeds; a trial compiles nothing; a SIGKILLed client resumes with
every trial once, and a killed worker is survived; a tuned file reproduces its trial's objective
exactly; the torque stays within its limit; bad specs exit 2 naming the key."""

from __future__ import annotations

import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ospnn.cli import main
from ospnn.core.config import Config, load_config
from ospnn.sim.sweep import dask_client
from ospnn.sim.sweep.worker import RunOutcome, run_task
from ospnn.sim.metrics import AxisErrors
from ospnn.sim.tune import (
    PENALTY_MM, TuneSpecError, read_trials, run_tune, trial_config, tune_spec_from_dict, tuning_base,
)
from ospnn.symbolic import load_model

TINY = {
    "name": "tiny", "controllers": ["id", "pdg"], "budget": 4, "batch": 2, "seed": 3, "startup_trials": 2,
    "duration": 0.5, "torque_limits": {"puma560": [100.0, 180.0, 90.0, 25.0, 20.0, 20.0]},
    "training": [{"label": "paper circle"}, {"label": "small", "trajectory": {"radius": 0.05}}],
    "held_out": [{"label": "payload", "plant": {"payload": {"mass": 1.0}}}],
    "space": {c: [{"key": f"controllers.{c}.kp", "entries": "all", "low": 0.5, "high": 2.0},
                  {"key": f"controllers.{c}.kv", "entries": "all", "low": 0.5, "high": 2.0}] for c in ("id", "pdg")},
}
"""Two controllers, two gains each, four trials in batches of two, 0.5 s runs."""


def tiny(**changes):
    data = {**TINY, **changes}
    if "space" not in changes:
        data["space"] = {c: TINY["space"][c] for c in data["controllers"]}
    return tune_spec_from_dict(data, "tiny spec")


@pytest.fixture(scope="module")
def client():
    import dask

    with dask.config.set({"distributed.scheduler.allowed-failures": 1}), dask_client(2) as c:
        yield c


@pytest.fixture(scope="module")
def puma():
    return load_model(config=Config())


def _rows(db: Path):
    with sqlite3.connect(db) as conn:
        return conn.execute("SELECT study, number, state, params, value_mm, sampler_seed FROM trials "
                            "ORDER BY study, number").fetchall()


# ----------------------------------------------------------------------------- the driver


def test_the_driver_finds_a_planted_minimum(client, puma, tmp_path):
    """A runner that simulates nothing: the error is a bowl in log(Kp factor), log(Kv factor)
    with its minimum at (2, 0.5); 40 trials of TPE get within a factor 1.3 of it on both."""
    spec = tiny(controllers=["id"], budget=40, batch=4, startup_trials=8, training=[{"label": "paper circle"}],
                held_out=[], space={"id": [{"key": "controllers.id.kp", "entries": "all", "low": 0.1, "high": 10.0},
                                           {"key": "controllers.id.kv", "entries": "all", "low": 0.1, "high": 10.0}]})
    base = tuning_base(spec, Config(), "ideal", puma)
    kp0, kv0 = base.controllers.id.kp[0], base.controllers.id.kv[0]

    def planted(task):  # pickled by value for the workers (a local function)
        c = task.config["controllers"]["id"]
        x, y = math.log(c["kp"][0] / kp0 / 2.0), math.log(c["kv"][0] / kv0 / 0.5)
        e = 0.01 + x * x + y * y
        return RunOutcome(task.run_key, task.controller, "completed", False, "", AxisErrors(e, e / 2, e / 3), wall_s=0.0)

    result = run_tune(spec, Config(), db=tmp_path / "planted.sqlite", client=client, runner=planted, show_progress=False)
    best = result.controllers["id"]
    assert best.trials == 40 and best.failed == 0
    assert abs(math.log(best.params["controllers.id.kp[all]"] / 2.0)) < math.log(1.3)
    assert abs(math.log(best.params["controllers.id.kv[all]"] / 0.5)) < math.log(1.3)
    assert best.best_mm == pytest.approx(min(v for v in best.values_mm))
    assert best.best_so_far_mm[-1] == best.best_mm and list(best.best_so_far_mm) == sorted(best.best_so_far_mm,
                                                                                             reverse=True)


def test_every_controller_gets_the_same_budget_seeds_and_runs(client, tmp_path):
    """Exactly the budget of finished trials each, asked in the same batches with the same
    sampler seeds; every trial ran every training case; held-out runs of each best trial."""
    db = tmp_path / "t.sqlite"
    result = run_tune(tiny(), Config(), db=db, client=client, show_progress=False)
    rows = _rows(db)
    by = {c: [r for r in rows if r[0].endswith(f"/{c}")] for c in ("id", "pdg")}
    assert {c: len(r) for c, r in by.items()} == {"id": 4, "pdg": 4}
    assert all(r[2] in ("complete", "fail") for r in rows)
    assert [r[5] for r in by["id"]] == [r[5] for r in by["pdg"]]  # the same seeds, batch by batch
    assert len(set(r[5] for r in by["id"])) == 2  # two batches of two
    for c, t in result.controllers.items():
        assert t.trials == 4 and set(t.training_mm) == {"paper circle", "small"}
        assert set(t.held_out) == {"payload"} and t.held_out["payload"].status == "completed"
        assert t.best_mm == min(v for v in t.values_mm if v is not None)
    frame = read_trials(db)  # pandas reads it
    assert len(frame) == 8 and set(frame["state"]) <= {"complete", "fail"}


def _worker_builds(client) -> dict:
    """Loops each worker process described and compiled (its own counters: a test process beside
    this one may compile into the shared cache meanwhile)."""
    from ospnn.sim.compiled import build_counts

    return {w: (c.described, c.compiled) for w, c in client.run(build_counts).items()}


def test_a_trial_compiles_nothing(client, tmp_path):
    """After a first tuning has the loops, more trials at other gains describe and compile no loop."""
    db = tmp_path / "c.sqlite"
    run_tune(tiny(budget=2), Config(), db=db, client=client, show_progress=False)
    before = _worker_builds(client)
    result = run_tune(tiny(budget=4), Config(), db=db, client=client, resume=True, show_progress=False)
    assert result.trials_run == 4
    assert _worker_builds(client) == before


def test_a_finished_tuning_resumes_without_checking_its_cases_again(client, tmp_path, monkeypatch):
    """The reachability of the cases is checked while trials remain; a finished tuning resumed
    (the report's second run) runs nothing and checks nothing, with the same result."""
    import ospnn.sim.tune.driver as driver

    db = tmp_path / "f.sqlite"
    first = run_tune(tiny(budget=2), Config(), db=db, client=client, show_progress=False)
    checked = []
    monkeypatch.setattr(driver, "check_cases", lambda *a: checked.append(a))
    again = run_tune(tiny(budget=2), Config(), db=db, client=client, resume=True, show_progress=False)
    assert checked == [] and again.trials_run == 0
    assert {c: t.best_mm for c, t in again.controllers.items()} == {c: t.best_mm for c, t in first.controllers.items()}
    run_tune(tiny(budget=3), Config(), db=db, client=client, resume=True, show_progress=False)
    assert len(checked) == 1  # a larger budget: trials to run, the cases checked first


def test_a_killed_worker_is_survived(client, tmp_path):
    marker = tmp_path / "killed"

    def kill_once(task):
        if not marker.exists():
            marker.write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        return run_task(task)

    result = run_tune(tiny(budget=2, controllers=["id"]), Config(), db=tmp_path / "k.sqlite", client=client,
                      runner=kill_once, show_progress=False)
    assert marker.exists()
    assert result.controllers["id"].trials == 2 and result.controllers["id"].failed == 0


def test_a_killed_client_resumes_with_every_trial_once(tmp_path):
    """SIGKILL of ``ospnn tune`` once trials are recorded, then ``--resume``: the budget of
    trials each, none twice, none pending; a trial pending at the kill ran with its own params."""
    spec = tmp_path / "tiny.toml"
    import tomli_w

    spec.write_text(tomli_w.dumps({**TINY, "budget": 8, "batch": 2}))
    db, out = tmp_path / "r.sqlite", tmp_path / "out"
    command = [sys.executable, "-m", "ospnn", "tune", str(spec), "--db", str(db), "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, "OSPNN_QUIET": "1"}, start_new_session=True)
    deadline = time.time() + 240
    try:
        while time.time() < deadline:
            if db.exists():
                with sqlite3.connect(db) as conn:
                    with_rows = conn.execute("SELECT name FROM sqlite_master WHERE name = 'trials'").fetchone()
                    if with_rows and conn.execute("SELECT COUNT(*) FROM trials WHERE state != 'pending'").fetchone()[0] >= 3:
                        break
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    before = {(s, n): (state, p) for s, n, state, p, *_ in _rows(db)}
    assert 3 <= sum(v[0] != "pending" for v in before.values()) < 16
    done = subprocess.run([*command, "--resume"], capture_output=True, text=True, env={**os.environ, "OSPNN_QUIET": "1"},
                          timeout=600)
    assert done.returncode == 0, done.stderr
    after = _rows(db)
    keys = [(s, n) for s, n, *_ in after]
    assert len(keys) == len(set(keys)) == 16 and all(r[2] != "pending" for r in after)
    for s, n, state, p, *_ in after:
        if (s, n) in before:
            assert before[s, n][1] == p  # a trial asked before the kill kept its parameters
            if before[s, n][0] != "pending":
                assert before[s, n][0] == state


# ----------------------------------------------------------------------------- what a trial runs


def test_a_tuned_file_reproduces_its_trials_objective(client, tmp_path, capsys):
    out = tmp_path / "out"
    spec = tmp_path / "tiny.toml"
    import tomli_w

    spec.write_text(tomli_w.dumps({**TINY, "controllers": ["pdg"], "space": {"pdg": TINY["space"]["pdg"]}}))
    db = tmp_path / "f.sqlite"
    assert main(["tune", str(spec), "--db", str(db), "--out", str(out), "--scheduler", client.scheduler.address]) == 0
    printed = capsys.readouterr().out
    assert "tuned scenarios: " in printed and "pdg" in printed
    path = out / "puma560-ideal-pdg.toml"
    text = path.read_text()
    assert f"# from: ospnn tune {spec} --db {db}" in text and "budget 4 finished trials per controller" in text
    config = load_config(path)
    frame = read_trials(db)
    best = frame[frame["state"] == "complete"].sort_values(["value_mm", "number"]).iloc[0]
    from ospnn.sim.tune.spec import Case
    from ospnn.sim.tune.trials import case_task, trial_outcome

    cases = [Case(**c) for c in TINY["training"]]
    outcome = trial_outcome(cases, [run_task(case_task(config, "pdg", c)) for c in cases])
    assert outcome.value_mm == best["value_mm"]  # exactly: the same runs


def test_the_torque_never_exceeds_the_limit(puma):
    """A trial at 10x the reference gains saturates: the logged torque stays at the limits."""
    from ospnn.sim.compiled import simulate
    from ospnn.sim.scenario import make_scenario

    spec = tiny()
    base = tuning_base(spec, Config(), "ideal", puma)
    config = trial_config(base, spec.space["pdg"], {"controllers.pdg.kp[all]": 2.0, "controllers.pdg.kv[all]": 2.0})
    config = config.updated({"simulation": {"log_decimation": 1, "torque_limit": [20.0, 30.0, 10.0, 2.0, 2.0, 2.0]}})
    run = simulate(puma, make_scenario(puma, config), config, "pdg")
    limit = np.array(config.simulation.torque_limit)
    assert np.all(np.abs(run.tau) <= limit)
    assert np.any(np.isclose(np.abs(run.tau), limit))  # it did saturate


def test_relative_dimensions_scale_the_reference_entries(puma):
    spec = tune_spec_from_dict({**TINY, "controllers": ["id"], "space": {"id": [
        {"key": "controllers.id.kp", "entries": "position", "low": 0.5, "high": 2.0},
        {"key": "controllers.id.kp", "entries": "orientation", "low": 0.5, "high": 2.0},
        {"key": "controllers.id.kv", "entries": [5], "low": 1.0, "high": 50.0, "relative": False}]}}, "s")
    base = tuning_base(spec, Config(), "ideal", puma)
    c = trial_config(base, spec.space["id"], {"controllers.id.kp[position]": 2.0, "controllers.id.kp[orientation]": 0.5,
                                              "controllers.id.kv[5]": 7.0}).controllers.id
    ref = base.controllers.id
    np.testing.assert_allclose(c.kp, [*(2.0 * np.array(ref.kp[:3])), *(0.5 * np.array(ref.kp[3:]))], rtol=1e-15)
    assert list(c.kv) == [*ref.kv[:5], 7.0]
    assert base.controllers.design.gains == "configured" and base.simulation.torque_limit == tuple(
        TINY["torque_limits"]["puma560"])
    assert base.trajectory.duration == base.trajectory.nn_duration == 0.5  # every controller the same length


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("change, match", [
    ({"space": {**TINY["space"], "id": [{"key": "controllers.nn.hidden", "low": 1.0, "high": 2.0}]}},
     r"space\.id\[0\] \('controllers\.nn\.hidden'\): not a run-time gain of the id controller"),
    ({"space": {**TINY["space"], "id": [{"key": "controllers.id.kp", "low": 2.0, "high": 2.0}]}},
     r"'space\.id\.0': .*low = 2 must be below high = 2"),
    ({"space": {**TINY["space"], "id": [{"key": "controllers.id.kp", "low": 0.0, "high": 2.0}]}},
     r"log = true needs low > 0, got low = 0"),
    ({"budget": 0}, r"'budget': Input should be greater than or equal to 1"),
    ({"controllers": ["id", "mpc"]}, r"unknown controller 'mpc'"),
    ({"training": []}, r"'training': .*at least 1 item"),
    ({"training": [{"label": "x", "controllers": {"id": {"kp": 1.0}}}]}, r"'controllers' cannot change in a training run"),
    ({"sampler": "cmaes"}, r"unknown key 'sampler'"),
])
def test_bad_specs_exit_2_naming_the_key(tmp_path, capsys, change, match):
    import re

    import tomli_w

    spec = tmp_path / "bad.toml"
    spec.write_text(tomli_w.dumps({**TINY, **change}))
    assert main(["tune", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(match, err), err
    assert not (tmp_path / "o").exists()  # refused before any output


def test_an_unreachable_training_case_and_a_bad_budget_are_refused(tmp_path, capsys):
    import tomli_w

    spec = tmp_path / "far.toml"
    spec.write_text(tomli_w.dumps({**TINY, "training": [{"label": "huge", "trajectory": {"radius": 3.0}}]}))
    assert main(["tune", str(spec), "--out", str(tmp_path / "o"), "--workers", "1"]) == 2
    assert "training 'huge' cannot run on puma560" in capsys.readouterr().err
    assert main(["tune", "--budget", "0", "--out", str(tmp_path / "o")]) == 2
    assert "--budget must be a whole number of trials of at least 1, got 0" in capsys.readouterr().err


def test_the_shipped_spec_is_the_papers_comparison():
    from ospnn.sim.tune import load_tune_spec

    spec = load_tune_spec()
    assert spec.controllers == ("id", "pdg", "nn") and len(spec.training) >= 3 and spec.held_out
    assert {c: len(d) for c, d in spec.space.items()} == {"id": 4, "pdg": 4, "nn": 8}  # at most 8 dimensions
    assert PENALTY_MM > 100
    with pytest.raises(TuneSpecError, match="tuning spec not found: nope"):
        load_tune_spec("nope")


def test_the_equal_budget_claims_are_decided_from_a_real_tuning(client, tmp_path):
    """A tiny tuning of all three controllers: its claim pair is decided from the result's figures
    alone, and recomputed from the claim's recorded figures; other pairs stay undecided."""
    from ospnn.analysis.claims import claim_figures, evaluate_claims

    spec = tiny(controllers=["id", "pdg", "nn"], budget=2, space={
        **TINY["space"], "nn": [{"key": "controllers.nn.kv", "entries": "all", "low": 0.5, "high": 2.0}]})
    result = run_tune(spec, Config(), db=tmp_path / "c.sqlite", client=client, show_progress=False)
    claims = {c.id: c for c in evaluate_claims(claim_figures(tunes={"puma560/ideal": result}))}
    near, worse = claims["nn-near-id-tuned-puma560-ideal"], claims["pdg-worse-tuned-puma560-ideal"]
    t = result.controllers
    if all(t[c].best_mm is not None for c in t):
        assert near.holds is (t["nn"].best_mm / t["id"].best_mm <= 2.0)
        assert worse.holds is (t["pdg"].best_mm / t["nn"].best_mm >= 3.0)
    assert "best of 2 trials" in near.criterion and "setting ideal" in near.criterion
    for claim in (near, worse):
        again = {c.id: c for c in evaluate_claims(claim.figures)}[claim.id]
        assert again.holds == claim.holds and again.value == claim.value
    assert claims["nn-near-id-tuned-ur5-ideal"].holds is None
    from ospnn.sim.tune.driver import load_tune_result

    loaded = load_tune_result(tmp_path / "c.sqlite")  # read back without running: the same result
    assert {c: (x.best_trial, x.best_mm, x.params) for c, x in loaded.controllers.items()} == \
        {c: (x.best_trial, x.best_mm, x.params) for c, x in t.items()}


def test_a_controller_whose_every_trial_failed_has_no_best_and_no_file(client, tmp_path):
    """Every run diverges: each trial failed with its reason, no best trial, no tuned file, the
    figures say so, and the claims count it as worse (never as a value)."""
    from ospnn.sim.tune import write_figures, write_tuned

    def diverging(task):
        return RunOutcome(task.run_key, task.controller, "torque blow-up", True, "torque blow-up at t = 0.0100 s")

    spec = tiny(controllers=["id"], budget=2)
    result = run_tune(spec, Config(), db=tmp_path / "d.sqlite", client=client, runner=diverging, show_progress=False)
    t = result.controllers["id"]
    assert (t.trials, t.failed, t.best_trial, t.best_mm) == (2, 2, None, None)
    assert all(r == "paper circle: torque blow-up: torque blow-up at t = 0.0100 s" for r in t.reasons)
    assert write_tuned(result, tmp_path / "out", "ospnn tune") == []
    figures = write_figures(result, read_trials(tmp_path / "d.sqlite"), tmp_path / "out")
    assert [p.name for p in figures] == ["puma560-ideal-convergence.png", "puma560-ideal-id-trials.png"]
