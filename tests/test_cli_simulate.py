"""``ospnn simulate`` and ``ospnn bench`` from the command line."""

from __future__ import annotations

import json

import pytest
from result_keys import BENCH_JSON, SUMMARY_JSON, key_paths

from ospnn.cli import main

SHORT = """
[trajectory]
duration = 4.0
nn_duration = 8.0
"""


def test_simulate_writes_summary_logs_and_figures(tmp_path, capsys):
    cfg = tmp_path / "short.toml"
    cfg.write_text(SHORT)
    out = tmp_path / "out"
    assert main(["simulate", "--config", str(cfg), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "Table 1 analogue" in printed
    summary = json.loads((out / "summary.json").read_text())
    for c in ("id", "pdg", "nn"):
        m = summary["controllers"][c]
        assert set(m["max_abs_error_mm"]) == {"x", "y", "z"}
        for key in ("steady_max_abs_error_mm", "rms_error_mm", "max_orientation_error_deg", "diverged", "wall_s"):
            assert key in m
        assert m["diverged"] is False
        assert (out / f"{c}.npz").is_file()
        # the printed table carries the same numbers as summary.json
        assert f"{m['max_abs_error_mm']['x']:8.2f}" in printed
    assert summary["config"]["trajectory"]["duration"] == 4.0
    assert key_paths(summary) == SUMMARY_JSON  # the keys of before the results were typed
    assert (out / "fig1_errors.png").stat().st_size > 0 and (out / "fig2_nn_weights.png").is_file()


def test_simulate_bad_config_exits_2(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[controllers.nn]\nkappa = -1.0\n")
    assert main(["simulate", "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    assert "controllers.nn.kappa" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_bench_json(capsys, monkeypatch):
    """The real benchmark, shortened, once: its JSON and its figures' relations; then its text form
    with MuJoCo absent, from the same figures (the measurement is not repeated)."""
    import dataclasses

    import ospnn.sim.bench as bench

    # the command's measurement, shortened: 1 s compiled, 0.05 s Python reference, one repeat, 1 s peer,
    # 2000 steps of each exported controller
    monkeypatch.setattr(bench.run_bench, "__defaults__", (1.0, 0.05, 1))
    monkeypatch.setattr(bench.run_bench, "__kwdefaults__",
                        {"peer_seconds": 1.0, "sweep_runs": 4, "sweep_nn_seconds": 0.2, "tune_trials": 2,
                         "tune_seconds": 0.2, "export_steps": 2000})
    measured = []
    real = bench.run_bench
    monkeypatch.setattr(bench, "run_bench", lambda *a, **k: measured.append(real(*a, **k)) or measured[-1])
    assert main(["bench", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert key_paths(result) == BENCH_JSON  # the keys of before the figures were typed, and issue 10's
    assert result["plant_rk4_step_us"] > 0 and result["compiled_seconds_simulated"] == 1.0
    for c in ("id", "pdg", "nn"):
        m = result["controllers"][c]
        assert m["compiled_us_per_step"] > 0 and m["python_us_per_step"] > 0
        assert m["speedup"] == m["python_us_per_step"] / m["compiled_us_per_step"]
        assert m["compiled_real_time_factor"] == pytest.approx(1e6 / (m["compiled_us_per_step"] * 1000.0))
        # the compiled figure is the loop with run-time parameters, measured beside its baked twin
        p = result["parameterised"][c]
        assert p["us_per_period"] == m["compiled_us_per_step"] and p["baked_us_per_period"] > 0
        assert p["ratio_to_baked"] == p["us_per_period"] / p["baked_us_per_period"]
    assert result["plant_rk4_ratio_to_baked"] == result["plant_rk4_step_us"] / result["plant_rk4_step_us_baked"]
    for name, n in result["instructions"].items():
        assert n["nominal"] > 0 and n["ratio"] == n["parametric"] / n["nominal"], name
    # one compiled loop per structure: changing a gain, the trajectory, the seed or a payload compiles nothing
    assert result["compiles_after_change"] == {"gain": 0, "trajectory": 0, "seed": 0, "payload": 0}
    peer = result["peers"]["mujoco"]
    if peer["status"] != "not installed":
        assert peer["status"] == "measured", peer["detail"]
        assert peer["ospnn_us_per_period"] == result["controllers"]["id"]["compiled_us_per_step"]
        assert peer["speedup"] == peer["us_per_period"] / peer["ospnn_us_per_period"]
        assert 0 < peer["max_position_error_mm"] < 5 and peer["seconds_simulated"] == 1.0
    # the text form, with MuJoCo absent: said so, not a crash
    absent = bench.MujocoPeerBench("not installed", detail="pip install 'ospnn[peers]'")
    monkeypatch.setattr(bench, "run_bench", lambda *a, **k: dataclasses.replace(measured[0], peers={"mujoco": absent}))
    assert main(["bench"]) == 0
    table = capsys.readouterr().out
    assert "plant alone:" in table and {"id", "pdg", "nn"} <= {line.split()[0] for line in table.splitlines() if line}
    assert "peer mujoco: not installed" in table and "loops compiled when only one value changes" in table


def test_bench_of_a_diverging_configuration_exits_1(tmp_path, capsys, monkeypatch):
    """A benchmark run that diverges is a result (exit 1, one line naming the run), not a traceback."""
    import ospnn.sim.bench as bench

    monkeypatch.setattr(bench.run_bench, "__defaults__", (0.5, 0.05, 1))
    monkeypatch.setattr(bench.run_bench, "__kwdefaults__",
                        {"peer_seconds": 0.1, "sweep_runs": 4, "sweep_nn_seconds": 0.2, "tune_trials": 2,
                         "tune_seconds": 0.2, "export_steps": 2000})
    config = tmp_path / "wild.toml"
    # a blow-up limit far below the torques the arm needs to hold itself: every run stops at once
    config.write_text("[simulation]\nblowup_torque = 1e-3\n")
    assert main(["bench", "--config", str(config)]) == 1
    last = capsys.readouterr().err.strip().splitlines()[-1]  # after any progress lines
    assert last.startswith("ospnn bench: benchmark run of") and "diverged: torque blow-up" in last
