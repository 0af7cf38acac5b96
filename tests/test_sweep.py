"""``ospnn sweep``: specs, points, run keys, Dask execution, SQLite rows, resume after kills.

One local Dask cluster (2 single-threaded worker processes, a worker death allowed once per
task) serves most tests, through the Python API or the CLI's ``--scheduler``; the client-kill
test runs the CLI in a subprocess with its own cluster. Runs are short (0.2 s simulated).
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import psutil
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ospnn.cli import main
from ospnn.codegen.layout import LoopStructure
from ospnn.core.config import Config, load_config
from ospnn.sim.compiled import simulate
from ospnn.sim.learning import LEARNING_COLUMNS
from ospnn.sim.metrics import METRIC_COLUMNS, run_metrics
from ospnn.sim.scenario import make_scenario
from ospnn.sim.sweep import (
    CONFIG_KEYS,
    STRUCTURAL_KEYS,
    ZERO_STRUCTURAL_KEYS,
    SweepSpecError,
    dask_client,
    load_spec,
    plan_sweep,
    read_sweep,
    run_sweep,
    spec_from_dict,
)
from ospnn.symbolic.model import load_model
from ospnn.symbolic.problem import CONTROLLERS

SHORT = {"trajectory": {"duration": 0.2, "nn_duration": 0.2}}
FIXED = ["run_key", "controller"]
AFTER = ["status", "diverged", "detail", *METRIC_COLUMNS, "wall_s", "config_digest", *LEARNING_COLUMNS]
SHORT_TOML = "[base.trajectory]\nduration = 0.2\nnn_duration = 0.2\n"
"""The short durations as the spec's last table (a TOML table header claims the keys below it)."""


def spec(controllers, *axes, base=SHORT, **top):
    return spec_from_dict({"base": base, "controllers": list(controllers), "axis": list(axes), **top}, "test spec")


def write_spec(path: Path, body: str) -> Path:
    path.write_text(body)
    return path


@pytest.fixture(scope="module")
def client():
    import dask

    # one worker death per task is survived (the task reruns elsewhere), a second one is a
    # KilledWorker: keeps the run-that-kills-every-worker test short
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}), dask_client(2) as c:
        yield c


@pytest.fixture(scope="module")
def address(client):
    return client.scheduler.address


# ----------------------------------------------------------------------------- spec and points (no runs)


STRUCTURE_CHANGES = {  # key: (another value, what must hold first for the key to matter)
    "sensing.estimator": ("diff-lpf", {}),
    "sensing.lpf_order": (3, {"sensing": {"estimator": "diff-lpf"}}),
    "controllers.nn.hidden": ([5, 5, 5, 5], {}),
    "controllers.nn.friction_input": ("velocity", {}),
    "friction.enabled": (False, {}),
    "friction.sign_smoothing_velocity": (0.0, {}),
    "trajectory.ramp_time": (0.0, {}),
}


def test_structural_keys_are_the_loop_structure():
    """Each listed key changes a compiled loop (P's LoopStructure; robot and frame key the loop
    beside it), and no other real, integer or text key does: the list is the split."""
    assert set(STRUCTURE_CHANGES) == (set(STRUCTURAL_KEYS) - {"model.robot", "model.frame"}) | set(ZERO_STRUCTURAL_KEYS)
    for key, (value, first) in STRUCTURE_CHANGES.items():
        ref = Config().updated(first)
        changed = _with(ref, key, value)
        assert any(LoopStructure.of(changed, c) != LoopStructure.of(ref, c) for c in CONTROLLERS), key
    base, checked = Config(), 0
    for key, kind in CONFIG_KEYS.items():
        if key in STRUCTURAL_KEYS or key in ZERO_STRUCTURAL_KEYS or kind not in ("real", "integer", "text"):
            continue
        value = _get(base, key)
        other = {"real": lambda v: v * 1.1 if v else 0.5, "integer": lambda v: v + 1,
                 "text": lambda v: {"trajectory.plane": "yz"}.get(key, v)}[kind](value)
        changed = _with(base, key, other)
        assert all(LoopStructure.of(changed, c) == LoopStructure.of(base, c) for c in CONTROLLERS), key
        checked += 1
    assert checked >= 25  # the gains, trajectory, rates, sensing, payload, model error, seeds ...


def _get(config, key):
    value = config.to_dict()
    for part in key.split("."):
        value = value[part]
    return value


def _with(config, key, value):
    changes = value
    for part in reversed(key.split(".")):
        changes = {part: changes}
    return config.updated(changes)


@settings(max_examples=25, deadline=None)
@given(sizes=st.lists(st.integers(1, 4), min_size=0, max_size=3), samples=st.integers(1, 5),
       seed=st.integers(0, 2**31), with_random=st.booleans())
def test_points_are_the_grid_product_times_the_draws(sizes, samples, seed, with_random):
    keys = ["controllers.nn.kappa", "trajectory.radius", "plant.payload.mass"]
    axes = [{"key": k, "values": [0.01 * (j + 1) for j in range(n)]} for k, n in zip(keys, sizes)]
    top = {}
    if with_random:
        axes.append({"key": "controllers.nn.v_init", "distribution": "uniform", "low": 0.5, "high": 1.5})
        top = {"samples": samples, "seed": seed}
    s = spec(["pdg"], *axes, **top)
    points = list(s.points())
    assert s.point_count == len(points)
    n_draws = samples if with_random else 1
    assert len(points) == math.prod(sizes) * n_draws
    combos = [tuple(p[k] for k in keys[: len(sizes)]) for p in points]
    expected = list(itertools.product(*(a["values"] for a in axes[: len(sizes)])))
    assert sorted(set(combos)) == sorted(expected) and all(combos.count(c) == n_draws for c in expected)
    if with_random:
        draws = [p["controllers.nn.v_init"] for p in points]
        # the same joint draws at every grid point, in [low, high)
        assert all(draws[i] == draws[i % n_draws] for i in range(len(draws)))
        assert all(0.5 <= d < 1.5 for d in draws)
    plan = plan_sweep(s)
    assert len({r.run_key for r in plan.runs}) == len(plan.runs) == len(points)


def test_random_axes_are_reproducible_from_the_seed():
    axes = [{"key": "plant.payload.mass", "distribution": "uniform", "low": 0.0, "high": 2.0},
            {"key": "controllers.nn.kappa", "distribution": "loguniform", "low": 0.01, "high": 0.1},
            {"key": "model_error.mass_scale", "distribution": "normal", "mean": 1.0, "std": 0.05}]
    a = list(spec(["nn"], *axes, samples=200, seed=7).points())
    b = list(spec(["nn"], *axes, samples=200, seed=7).points())
    c = list(spec(["nn"], *axes, samples=200, seed=8).points())
    assert a == b and a != c
    mass, kappa, scale = (np.array([p[k] for p in a]) for k in ("plant.payload.mass", "controllers.nn.kappa",
                                                                  "model_error.mass_scale"))
    assert 0 <= mass.min() and mass.max() < 2 and 0.01 <= kappa.min() and kappa.max() < 0.1
    # loguniform: log kappa uniform, so its median is the geometric mean of the bounds (loose)
    assert abs(np.log(np.median(kappa)) - np.log(np.sqrt(0.01 * 0.1))) < 0.25
    assert abs(scale.mean() - 1.0) < 0.02 and abs(scale.std() - 0.05) < 0.015
    # a draw is joint: adding a grid axis repeats the same draws at each of its values
    d = spec(["nn"], {"key": "trajectory.radius", "values": [0.08, 0.1]}, *axes, samples=200, seed=7).points()
    assert [{k: p[k] for k in a[0]} for p in d] == a + a


def test_structural_grid_axis_is_said_and_counted():
    s = spec(["pdg", "nn"], {"key": "sensing.estimator", "values": ["ideal", "kalman"]},
             {"key": "controllers.nn.kappa", "values": [0.02, 0.03, 0.04]})
    plan = plan_sweep(s)
    text = plan.describe()
    assert "structural axis 'sensing.estimator'" in text and "one compiled loop per value (2 values)" in text
    assert plan.structures == 4  # 2 estimators x 2 controllers; kappa compiles nothing
    assert "4 compiled loops" in text


BAD_SPECS = {
    "unknown key": ('controllers = ["nn"]\n[[axis]]\nkey = "controllers.nn.kapa"\nvalues = [0.1]\n',
                    "unknown configuration key 'controllers.nn.kapa'; did you mean 'controllers.nn.kappa'"),
    "section": ('controllers = ["nn"]\n[[axis]]\nkey = "controllers.nn"\nvalues = [0.1]\n', "is a section"),
    "unknown axis field": ('controllers = ["nn"]\n[[axis]]\nkey = "controllers.nn.kappa"\nvals = [0.1]\n',
                           "unknown key 'vals'; did you mean 'values'"),
    "structural random": ('controllers = ["nn"]\nsamples = 3\n[[axis]]\nkey = "sensing.lpf_order"\n'
                          'distribution = "uniform"\nlow = 1\nhigh = 4\n', "structural key"),
    "zero-structural random": ('controllers = ["nn"]\nsamples = 3\n[[axis]]\nkey = "trajectory.ramp_time"\n'
                               'distribution = "normal"\nmean = 1.0\nstd = 0.1\n', "must exclude 0"),
    "integer random": ('controllers = ["nn"]\nsamples = 3\n[[axis]]\nkey = "controllers.nn.seed"\n'
                       'distribution = "uniform"\nlow = 1\nhigh = 9\n', "needs a real-valued key"),
    "empty axis": ('controllers = ["nn"]\n[[axis]]\nkey = "controllers.nn.kappa"\nvalues = []\n', "empty axis"),
    "nan value": ('controllers = ["nn"]\n[[axis]]\nkey = "controllers.nn.kappa"\nvalues = [0.1, nan]\n',
                  "value nan is not finite"),
    "inf bound": ('controllers = ["nn"]\nsamples = 2\n[[axis]]\nkey = "controllers.nn.kappa"\n'
                  'distribution = "uniform"\nlow = 0.1\nhigh = inf\n', "high is not finite"),
    "low >= high": ('controllers = ["nn"]\nsamples = 2\n[[axis]]\nkey = "controllers.nn.kappa"\n'
                    'distribution = "uniform"\nlow = 0.2\nhigh = 0.2\n', "low = 0.2 must be below high = 0.2"),
    "std <= 0": ('controllers = ["nn"]\nsamples = 2\n[[axis]]\nkey = "controllers.nn.kappa"\n'
                 'distribution = "normal"\nmean = 0.1\nstd = 0.0\n', "std = 0 must be positive"),
    "loguniform low <= 0": ('controllers = ["nn"]\nsamples = 2\n[[axis]]\nkey = "controllers.nn.kappa"\n'
                            'distribution = "loguniform"\nlow = 0.0\nhigh = 0.1\n', "needs low > 0"),
    "no controllers": ('[[axis]]\nkey = "controllers.nn.kappa"\nvalues = [0.1]\n', "no controllers"),
    "unknown controller": ('controllers = ["ppd"]\n', "unknown controller 'ppd'; did you mean 'pdg'"),
    "invalid value": ('controllers = ["nn"]\n[[axis]]\nkey = "controllers.nn.kappa"\nvalues = [0.1, -1.0]\n',
                      "'controllers.nn.kappa' must be positive, got -1.0"),
    "repeated value": ('controllers = ["nn"]\n[[axis]]\nkey = "controllers.nn.kappa"\nvalues = [1, 1.0]\n',
                       "repeats value 1"),
    "repeated axis": ('controllers = ["nn"]\n[[axis]]\nkey = "controllers.nn.kappa"\nvalues = [0.1]\n'
                      '[[axis]]\nkey = "controllers.nn.kappa"\nvalues = [0.2]\n', "is already axis 1"),
    "random without samples": ('controllers = ["nn"]\n[[axis]]\nkey = "controllers.nn.kappa"\n'
                               'distribution = "uniform"\nlow = 0.1\nhigh = 0.2\n', "need samples = N"),
    "both values and distribution": ('controllers = ["nn"]\n[[axis]]\nkey = "controllers.nn.kappa"\n'
                                     'values = [0.1]\ndistribution = "uniform"\n', "not both"),
    "unknown top-level key": ('controllers = ["nn"]\nsample = 3\n', "unknown key 'sample'; did you mean 'samples'"),
    "bad base": ('base = "no-such-scenario"\ncontrollers = ["nn"]\n', "neither a file"),
}


@pytest.mark.parametrize("case", list(BAD_SPECS))
def test_bad_spec_exits_2_with_one_line(case, tmp_path, capsys):
    body, expected = BAD_SPECS[case]
    path = write_spec(tmp_path / "bad.toml", body)
    assert main(["sweep", str(path), "--db", str(tmp_path / "bad.sqlite")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"ospnn sweep: error: {path}") and "\n" not in err, err
    assert expected in err, err
    assert not (tmp_path / "bad.sqlite").exists()  # refused before anything ran or was written


def test_bad_options_exit_2(tmp_path, capsys, monkeypatch):
    import ospnn.sim.sweep.runner as sweep

    monkeypatch.setattr(sweep, "CONNECT_TIMEOUT_S", 1.0)
    path = write_spec(tmp_path / "ok.toml", 'controllers = ["id"]\n')
    assert main(["sweep", str(path), "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "--workers 2 applies to the local cluster" in capsys.readouterr().err
    assert main(["sweep", str(tmp_path / "missing.toml")]) == 2
    assert "sweep spec not found" in capsys.readouterr().err
    assert main(["sweep", str(path), "--scheduler", "tcp://127.0.0.1:1", "--db", str(tmp_path / "x.sqlite")]) == 2
    assert "cannot reach the Dask scheduler" in capsys.readouterr().err


def test_shipped_specs_are_valid():
    for name in ("kappa", "model-scale"):
        plan = plan_sweep(load_spec(name))
        assert plan.runs and plan.structures == len(plan.spec.controllers)


# ----------------------------------------------------------------------------- runs on the cluster


def test_grid_gives_exactly_the_rows_and_columns(client, tmp_path):
    from ospnn.sim.compiled import build_counts

    radii, kappas = [0.08, 0.1], [0.03, 0.05]
    s = spec(["pdg", "nn"], {"key": "trajectory.radius", "values": radii},
             {"key": "controllers.nn.kappa", "values": kappas})
    db = tmp_path / "grid.sqlite"
    result = run_sweep(plan_sweep(s), db, client=client, show_progress=False)
    assert (result.runs, result.recorded, result.skipped) == (8, 8, 0) and result.statuses == {"completed": 8}
    frame = read_sweep(db)
    assert list(frame.columns) == [*FIXED, "trajectory.radius", "controllers.nn.kappa", *AFTER]
    assert len(frame) == 8 and frame["run_key"].is_unique
    got = sorted(zip(frame["controller"], frame["trajectory.radius"], frame["controllers.nn.kappa"]))
    assert got == sorted(itertools.product(["nn", "pdg"], radii, kappas))
    assert (frame["status"] == "completed").all() and (frame["diverged"] == 0).all()

    # a row holds the figures of that run, computed here independently of the sweep
    config = load_config(None, {**SHORT, "trajectory": {**SHORT["trajectory"], "radius": 0.08},
                                "controllers": {"nn": {"kappa": 0.05}}})
    model = load_model(config=config)
    metrics = run_metrics(simulate(model, make_scenario(model, config), config, "nn"), config.trajectory.period)
    (row,) = frame[(frame["controller"] == "nn") & (frame["trajectory.radius"] == 0.08)
                   & (frame["controllers.nn.kappa"] == 0.05)].to_dict("records")
    assert row["config_digest"] == config.digest()
    for name in ("max_abs_error_mm", "steady_max_abs_error_mm", "rms_error_mm"):
        for axis in "xyz":
            assert row[f"{name}_{axis}"] == pytest.approx(getattr(metrics, name)[axis], rel=1e-12, abs=1e-15)
    assert row["max_orientation_error_deg"] == pytest.approx(metrics.max_orientation_error_deg, rel=1e-12)
    # the kappa axis changes the NN's figures and not PD + gravity's (it has no kappa)
    nn = frame[frame["controller"] == "nn"].groupby("controllers.nn.kappa")["rms_error_mm_x"].mean()
    pdg = frame[frame["controller"] == "pdg"].groupby("controllers.nn.kappa")["rms_error_mm_x"].mean()
    assert nn.iloc[0] != nn.iloc[1] and pdg.iloc[0] == pdg.iloc[1]

    # plain pandas.read_sql reads the file too
    with sqlite3.connect(db) as conn:
        plain = pd.read_sql('SELECT controller, "trajectory.radius", status FROM runs', conn)
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert len(plain) == 8
    # a worker never builds the same loop twice: its memo serves every run of a structure
    counts = client.run(lambda: build_counts().to_dict())
    assert all(c["described"] <= len(CONTROLLERS) for c in counts.values()), counts
    assert sum(c["reused"] for c in counts.values()) >= 8 - 2 * len(counts)


def test_random_axis_rows_hold_the_draws(client, tmp_path):
    s = spec(["id"], {"key": "plant.payload.mass", "distribution": "uniform", "low": 0.0, "high": 2.0},
             samples=4, seed=11)
    db = tmp_path / "random.sqlite"
    run_sweep(plan_sweep(s), db, client=client, show_progress=False)
    frame = read_sweep(db)
    assert sorted(frame["plant.payload.mass"]) == sorted(p["plant.payload.mass"] for p in s.points())
    # a heavier payload, unknown to inverse dynamics, gives a larger error
    ordered = frame.sort_values("plant.payload.mass")
    assert ordered["rms_error_mm_z"].iloc[-1] > ordered["rms_error_mm_z"].iloc[0]


def test_an_expected_error_at_a_point_is_an_error_row(client, tmp_path):
    """A point whose model cannot be loaded (a frame the URDF lacks) is a row with status 'error'
    naming the error; the other point of the sweep runs."""
    s = spec(["pdg"], {"key": "model.frame", "values": ["ee", "no-such-frame"]})
    result = run_sweep(plan_sweep(s), tmp_path / "e.sqlite", client=client, show_progress=False)
    assert result.statuses == {"completed": 1, "error": 1}
    frame = read_sweep(tmp_path / "e.sqlite").set_index("model.frame")
    bad = frame.loc["no-such-frame"]
    assert bad["status"] == "error" and bad["detail"].startswith("ModelError: ") and "no frame named 'no-such-frame'" in bad["detail"]
    assert pd.isna(bad["diverged"]) and pd.isna(bad["steady_max_abs_error_mm_x"])
    assert frame.loc["ee", "status"] == "completed"


def test_cli_on_a_cluster_records_failures_as_rows_and_plots(address, tmp_path, capsys):
    path = write_spec(tmp_path / "fails.toml", 'controllers = ["pdg"]\n'
                      '[[axis]]\nkey = "trajectory.radius"\nvalues = [0.1, 2.0]\n'
                      '[[axis]]\nkey = "simulation.blowup_torque"\nvalues = [1.0, 10000.0]\n'
                      '[[axis]]\nkey = "sensing.estimator"\nvalues = ["ideal"]\n' + SHORT_TOML)
    plots = tmp_path / "figs"
    code = main(["sweep", str(path), "--scheduler", address, "--plot", str(plots)])
    out = capsys.readouterr().out
    assert code == 1  # some runs did not complete: a result, not an error
    assert "4 runs" in out and "structural axis 'sensing.estimator'" in out
    frame = read_sweep(tmp_path / "fails.sqlite")  # the default database: beside the spec
    status = {(r, b): s for r, b, s in zip(frame["trajectory.radius"], frame["simulation.blowup_torque"],
                                            frame["status"])}
    assert status == {(0.1, 1.0): "torque blow-up", (0.1, 10000.0): "completed",
                      (2.0, 1.0): "unreachable", (2.0, 10000.0): "unreachable"}
    blown = frame[frame["status"] == "torque blow-up"].iloc[0]
    assert blown["diverged"] == 1 and "torque blow-up at t = " in blown["detail"]
    unreachable = frame[frame["status"] == "unreachable"].iloc[0]
    assert "unreachable" in unreachable["detail"] and pd.isna(unreachable["diverged"])
    assert pd.isna(unreachable["rms_error_mm_x"])
    files = sorted(p.name for p in plots.iterdir())
    assert files == ["sensing.estimator-pdg.png", "simulation.blowup_torque-pdg.png", "trajectory.radius-pdg.png"]
    assert all((plots / f).stat().st_size > 10_000 for f in files)
    # the same database again without --resume is refused; with it, nothing is left to run
    assert main(["sweep", str(path), "--scheduler", address]) == 2
    assert "already holds 4 runs: pass --resume" in capsys.readouterr().err
    assert main(["sweep", str(path), "--scheduler", address, "--resume"]) == 1
    assert "0 runs recorded, 4 already in the database" in capsys.readouterr().out
    # another spec's axes into this database: refused
    other = write_spec(tmp_path / "other.toml", 'controllers = ["pdg"]\n'
                       '[[axis]]\nkey = "controllers.pdg.kp"\nvalues = [[5000.0, 5000.0, 5000.0, 100.0, 100.0, 100.0]]\n'
                       + SHORT_TOML)
    assert main(["sweep", str(other), "--scheduler", address, "--db", str(tmp_path / "fails.sqlite"),
                 "--resume"]) == 2
    assert "holds a sweep over the axes" in capsys.readouterr().err


def test_box_plots_over_random_axes(client, tmp_path):
    from ospnn.sim.figures import sweep_figures

    s = spec(["id"], {"key": "trajectory.radius", "values": [0.08, 0.1]},
             {"key": "plant.payload.mass", "distribution": "uniform", "low": 0.0, "high": 2.0}, samples=3, seed=2)
    db = tmp_path / "box.sqlite"
    run_sweep(plan_sweep(s), db, client=client, show_progress=False)
    paths = sweep_figures(read_sweep(db), tmp_path / "figs")
    assert sorted(p.name for p in paths) == ["box-id.png", "plant.payload.mass-id.png", "trajectory.radius-id.png"]


def test_killed_worker_is_survived_with_every_row_once(client, tmp_path):
    s = spec(["pdg", "nn"], {"key": "controllers.nn.kappa", "values": [0.02, 0.03, 0.04]})
    plan = plan_sweep(s)
    target, marker = plan.runs[2].run_key, tmp_path / "killed"

    def kill_once(task):  # pickled by value (a local function) for the workers
        import os
        import signal

        from ospnn.sim.sweep import run_task

        if task.run_key == target and not marker.exists():
            marker.write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        return run_task(task)

    db = tmp_path / "killed.sqlite"
    result = run_sweep(plan, db, client=client, show_progress=False, batch_size=2, runner=kill_once)
    assert marker.exists() and int(marker.read_text()) not in client.run(os.getpid).values()  # a worker died
    frame = read_sweep(db)
    assert len(frame) == 6 and frame["run_key"].is_unique and set(frame["run_key"]) == {r.run_key for r in plan.runs}
    assert result.statuses == {"completed": 6}


def test_a_run_that_kills_every_worker_is_a_row(client, tmp_path):
    s = spec(["pdg"], {"key": "controllers.pdg.kv", "values": [[300.0, 300.0, 300.0, 4.0, 4.0, 10.0],
                                                                [200.0, 200.0, 200.0, 4.0, 4.0, 10.0]]})
    plan = plan_sweep(s)
    target = plan.runs[0].run_key

    def always_kill(task):
        import os
        import signal

        from ospnn.sim.sweep import run_task

        if task.run_key == target:
            os.kill(os.getpid(), signal.SIGKILL)
        return run_task(task)

    db = tmp_path / "dies.sqlite"
    run_sweep(plan, db, client=client, show_progress=False, batch_size=2, runner=always_kill)
    frame = read_sweep(db).set_index("run_key")
    assert frame.loc[target, "status"] == "worker died" and "killed every worker" in frame.loc[target, "detail"]
    assert frame.loc[plan.runs[1].run_key, "status"] == "completed" and len(frame) == 2
    assert frame.loc[target, "controllers.pdg.kv"] == [300.0, 300.0, 300.0, 4.0, 4.0, 10.0]


def _env():
    return dict(os.environ, OSPNN_QUIET="1")


def _kill_tree(proc: subprocess.Popen, children: list[psutil.Process]) -> None:
    proc.kill()
    proc.wait(timeout=30)
    gone, alive = psutil.wait_procs(children, timeout=15)  # workers notice their nanny is gone
    for p in alive:  # stragglers of the process this test started, by pid
        with contextlib.suppress(psutil.NoSuchProcess):
            p.kill()


def test_sigkilled_client_then_resume_records_every_run_once(address, tmp_path, capsys):
    body = ('controllers = ["id"]\n[[axis]]\nkey = "controllers.id.kp"\nvalues = [' +
            ", ".join(f"[{k:.1f}, {k:.1f}, {k:.1f}, 2500.0, 2500.0, 2500.0]" for k in range(2000, 2040)) +
            "]\n[base.trajectory]\nduration = 3.0\n")
    path = write_spec(tmp_path / "long.toml", body)
    db = tmp_path / "long.sqlite"
    proc = subprocess.Popen([sys.executable, "-m", "ospnn", "sweep", str(path), "--workers", "1", "--db", str(db)],
                            env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    children: list[psutil.Process] = []
    deadline = time.monotonic() + 120
    rows = 0
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            children = psutil.Process(proc.pid).children(recursive=True) or children
            if db.exists():
                with sqlite3.connect(db, timeout=5) as conn:
                    with contextlib.suppress(sqlite3.OperationalError):  # table not there yet
                        rows = conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
            if rows >= 5:
                break
            time.sleep(0.02)
    finally:
        running = proc.poll() is None
        _kill_tree(proc, children)
    assert running, proc.stderr.read().decode()[-2000:]  # it was killed mid-sweep, not after its end
    with sqlite3.connect(db) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        before = dict(conn.execute("SELECT run_key, rms_error_mm_x FROM runs"))
    assert 5 <= len(before) < 40
    assert main(["sweep", str(path), "--db", str(db), "--resume", "--scheduler", address]) == 0
    left = 40 - len(before)
    assert f"{left} run{'s' if left != 1 else ''} recorded, {len(before)} already in the database" in \
        capsys.readouterr().out
    frame = read_sweep(db)
    assert len(frame) == 40 and frame["run_key"].is_unique
    assert sorted(frame["controllers.id.kp"].map(lambda kp: kp[0])) == [float(k) for k in range(2000, 2040)]
    assert dict(zip(frame["run_key"], frame["rms_error_mm_x"])).items() >= before.items()  # kept as they were


def test_two_sweeps_at_once_do_not_interfere(address, tmp_path):
    specs = {
        "a": 'controllers = ["pdg", "nn"]\n[[axis]]\nkey = "controllers.nn.kappa"\n'
             'values = [0.02, 0.03, 0.04, 0.05]\n' + SHORT_TOML,
        "b": 'controllers = ["id"]\n[[axis]]\nkey = "trajectory.radius"\n'
             'values = [0.06, 0.07, 0.08, 0.09, 0.1]\n' + SHORT_TOML,
    }
    procs = {name: subprocess.Popen([sys.executable, "-m", "ospnn", "sweep", str(write_spec(tmp_path / f"{name}.toml",
                                                                                             body)),
                                     "--scheduler", address], env=_env(), stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE)
             for name, body in specs.items()}
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=180)
        assert proc.returncode == 0, err.decode()[-2000:]
    a, b = read_sweep(tmp_path / "a.sqlite"), read_sweep(tmp_path / "b.sqlite")
    assert len(a) == 8 and sorted(set(a["controller"])) == ["nn", "pdg"] and "trajectory.radius" not in a
    assert sorted(a["controllers.nn.kappa"].unique()) == [0.02, 0.03, 0.04, 0.05]
    assert len(b) == 5 and set(b["controller"]) == {"id"} and "controllers.nn.kappa" not in b
    assert sorted(b["trajectory.radius"]) == [0.06, 0.07, 0.08, 0.09, 0.1]
    assert not set(a["run_key"]) & set(b["run_key"])
    assert (a["status"] == "completed").all() and (b["status"] == "completed").all()


def test_invalid_draw_is_a_row_not_the_end(client, tmp_path):
    # a normal draw of a positive gain can go negative: that point is a row, the others run
    s = spec(["nn"], {"key": "controllers.nn.kappa", "distribution": "normal", "mean": 0.01, "std": 0.02},
             samples=6, seed=0)
    kappas = [p["controllers.nn.kappa"] for p in s.points()]
    assert any(k <= 0 for k in kappas) and any(k > 0 for k in kappas)
    db = tmp_path / "invalid.sqlite"
    run_sweep(plan_sweep(s), db, client=client, show_progress=False)
    frame = read_sweep(db)
    assert len(frame) == 6
    for kappa, status, detail in zip(frame["controllers.nn.kappa"], frame["status"], frame["detail"]):
        if kappa <= 0:
            assert status == "invalid" and "'controllers.nn.kappa' must be positive" in detail
        else:
            assert status == "completed"


def test_spec_errors_name_the_spec():
    with pytest.raises(SweepSpecError, match=r"test spec: axis 1 \('controllers.nn.kappa'\): empty axis"):
        spec(["nn"], {"key": "controllers.nn.kappa", "values": []})


def test_benchmark_figures():
    from ospnn.sim.sweep import benchmark_sweep

    b = benchmark_sweep(runs=4, workers=2, nn_duration=0.2, repeats=1)
    figures = b.to_dict()
    assert list(figures) == ["runs", "workers", "serial_s", "parallel_s", "speedup", "overhead_ms_per_run"]
    assert (figures["runs"], figures["workers"]) == (4, 2)
    assert figures["speedup"] == pytest.approx(figures["serial_s"] / figures["parallel_s"])
    # the serial wall holds the runs' own simulation time and the overhead beside it
    assert 0 < b.run_s * 4 < figures["serial_s"]
    assert figures["overhead_ms_per_run"] == pytest.approx(1e3 * (figures["serial_s"] - 4 * b.run_s) / 4)


def test_a_diverged_run_is_said_in_the_sweep_figures_never_drawn_as_a_figure(client, tmp_path):
    """A blow-up limit of 1 mN m stops the first value's run at its first sample: the title counts
    it as diverged, the axis marks its value, and no error point is drawn for it."""
    from ospnn.sim.figures import sweep_figure_set

    s = spec(["pdg"], {"key": "simulation.blowup_torque", "values": [1e-3, 1e4]})
    db = tmp_path / "div.sqlite"
    run_sweep(plan_sweep(s), db, client=client, show_progress=False)
    frame = read_sweep(db)
    assert sorted(frame["status"]) == ["completed", "torque blow-up"]
    (name, fig), = list(sweep_figure_set(frame))
    assert name == "simulation.blowup_torque-pdg.png"
    assert fig._suptitle.get_text().endswith("(1 diverged; no error figures)")
    for ax in fig.axes:
        marks = [line for line in ax.get_lines() if line.get_label() == "diverged"]
        assert len(marks) == 1 and list(marks[0].get_xdata()) == [1e-3]
        points = [line for line in ax.get_lines() if line.get_label() != "diverged"]
        assert all(list(line.get_xdata()) == [1e4] for line in points)  # the completed run only


def test_a_database_from_before_the_learning_columns_gets_them_when_resumed(tmp_path):
    """A database made before the learning columns existed (simulated by dropping them) is
    completed when opened to record more: its old rows read None there, new rows fill them."""
    import sqlite3

    from ospnn.sim.learning import LearningDiagnostics, NetworkLearning
    from ospnn.sim.sweep.database import SweepDatabase
    from ospnn.sim.sweep.worker import RunOutcome

    s = spec(["nn"], {"key": "controllers.nn.kappa", "values": [0.01, 0.02]})
    db = tmp_path / "old.db"
    first = SweepDatabase(db, s, resume=False)
    first.write(RunOutcome("a", "nn", "completed", False, ""), {"controllers.nn.kappa": 0.01})
    first.close()
    with sqlite3.connect(db) as conn:
        for c in LEARNING_COLUMNS:
            conn.execute(f'ALTER TABLE runs DROP COLUMN "{c}"')
    net = NetworkLearning(1.0, 2.0, 1.0, 2.0, 0.25, 0.3, 0.35)
    learning = LearningDiagnostics({n: net for n in ("M", "B", "g", "f")}, 5.0, 4.0, 0.01, 1.0, 5.0, 3)
    again = SweepDatabase(db, s, resume=True)
    assert again.write(RunOutcome("b", "nn", "completed", False, "", learning=learning), {"controllers.nn.kappa": 0.02})
    again.close()
    with sqlite3.connect(db) as conn:
        rows = dict(conn.execute('SELECT run_key, "pe_min_M" FROM runs').fetchall())
        names = [r[1] for r in conn.execute("PRAGMA table_info(runs)")]
    assert rows == {"a": None, "b": 0.25}
    assert names[-len(LEARNING_COLUMNS):] == list(LEARNING_COLUMNS)
