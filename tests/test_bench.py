"""The benchmark's parts that need no full bench run: the MuJoCo peer (same kinematics as ospnn,
it tracks the circle, its absence is a reported figure), the compile counter, the text form."""

from __future__ import annotations

import sys

import numpy as np
import pinocchio as pin
import pytest
from conftest import synthetic_bench
from result_keys import key_paths

import ospnn.sim.bench as bench
from ospnn.core.config import load_config
from ospnn.sim import peers
from ospnn.sim.compiled import build_loop
from ospnn.sim.scenario import make_scenario



@pytest.fixture(scope="module")
def mujoco():
    """MuJoCo: optional for users (``ospnn[peers]``), part of the ``test`` extra, so the suite
    always measures the peer (its absence has a test of its own)."""
    import mujoco

    return mujoco


@pytest.fixture(scope="module")
def scenario(puma):
    return make_scenario(puma, load_config())


def test_mujoco_loads_the_same_kinematics(puma, pin_numeric, mujoco):
    """MuJoCo's PUMA from the same URDF: the end-effector pose and Jacobian equal Pinocchio's, the
    armature is set, and only the balanced inertias differ (by under 2 % of M's largest entry)."""
    d = puma.description
    m = peers.mujoco_model(d, 5e-4)
    data = mujoco.MjData(m)
    ee = m.body(d.frame).id
    model, pdata = pin_numeric
    np.testing.assert_allclose(m.dof_armature, d.armature, rtol=0, atol=0)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and m.opt.timestep == 5e-4
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(d.lower, d.upper)
        data.qpos[:] = q
        mujoco.mj_forward(m, data)
        pin.framesForwardKinematics(model, pdata, q)
        pose = pdata.oMf[d.frame_id]
        np.testing.assert_allclose(data.xpos[m.body(d.frame).id], pose.translation, atol=1e-12)
        np.testing.assert_allclose(data.xmat[ee].reshape(3, 3), pose.rotation, atol=1e-12)
        jac = np.zeros((6, m.nv))
        mujoco.mj_jacBody(m, data, jac[:3], jac[3:], ee)
        J = pin.computeFrameJacobian(model, pdata, q, d.frame_id, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(jac, J, atol=1e-12)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, data, M)
        M_pin = pin.crba(model, pdata, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        assert 0 < np.abs(M - M_pin).max() < 0.02 * np.abs(M_pin).max()


def test_mujoco_urdf_strips_ospnn_elements_and_regularises_massless_links(puma):
    text = peers.mujoco_urdf(puma.description)
    assert "drive" not in text and 'balanceinertia="true"' in text and 'fusestatic="false"' in text
    # link 1 of the published set has zero mass and two zero principal moments: MuJoCo refuses both
    assert 'mass value="0.0"' in puma.description.urdf_text and 'mass value="0.0"' not in text


def test_mujoco_peer_tracks_the_circle(puma, scenario, mujoco):
    """The peer runs the id controller on MuJoCo's quantities: over the ramp and into the circle
    its position error is that of ospnn's own id loop over the same 1.5 s (2.4 mm) to within 25 %
    (MuJoCo's PUMA has balanced inertias, under 1 % of M), so its timing measures a loop doing the
    same work."""
    from ospnn.sim.compiled import simulate

    config = load_config()
    run = peers.run_mujoco(puma.description, scenario, config, 1.5, repeats=1)
    ours = simulate(puma, scenario, config, "id", duration=1.5)
    ours_mm = 1e3 * np.abs(ours.e[:, :3]).max()
    assert run.max_position_error_mm == pytest.approx(ours_mm, rel=0.25)
    assert run.us_per_period > 0 and run.seconds_simulated == 1.5 and run.version == mujoco.__version__
    # without the controller's feedback the same start drifts far off (the check can fail)
    slack = config.updated({"controllers": {"id": {"kp": [1e-3] * 6, "kv": [1e-3] * 6}}})
    loose = peers.run_mujoco(puma.description, scenario, slack, 1.5, repeats=1)
    assert loose.max_position_error_mm > 5 * run.max_position_error_mm


def test_absent_mujoco_is_a_figure_not_a_crash(puma, scenario, monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # `import mujoco` now raises ImportError
    peer = bench._peer(puma, scenario, load_config(), 0.1, 1, ospnn_us=10.0)
    assert peer.status == "not installed" and not peer.measured and "ospnn[peers]" in peer.detail
    assert peer.us_per_period is None and peer.to_dict()["speedup"] is None
    measured = bench.MujocoPeerBench("measured", us_per_period=50.0, ospnn_us_per_period=10.0, speedup=5.0,
                                     max_position_error_mm=2.0, seconds_simulated=1.0,
                                     mass_matrix_rel_difference=0.007, version="x")
    assert key_paths(peer.to_dict()) == key_paths(measured.to_dict())  # one JSON structure either way
    figures = _synthetic_figures(peer)
    text = bench.format_bench(figures)
    assert "peer mujoco: not installed" in text and "ospnn[peers]" in text
    assert "peer mujoco x" in bench.format_bench(_synthetic_figures(measured))
    assert "exported step (ospnn export, ideal estimator, double)" in text


def test_compile_counter_sees_a_different_build_folder(puma, scenario):
    """The counter behind compiles_after_change counts loops whose build folder differs: given a
    base of another controller's loop it counts one per change (a positive control for the 0s)."""
    config = load_config()
    base = {"id": build_loop(puma, scenario, config, "pdg")}
    counts, changes = bench._compiles_after_change(puma, config, base)
    assert counts.to_dict() == {"gain": 1, "trajectory": 1, "seed": 1, "payload": 1}
    assert changes["gain"] == "controllers.nn.kappa 0.03 -> 0.031"
    assert changes["trajectory"] == "trajectory.radius 0.1 -> 0.11 m"
    same = bench._compiles_after_change(puma, config, {"id": build_loop(puma, scenario, config, "id")})[0]
    assert same.to_dict() == {"gain": 0, "trajectory": 0, "seed": 0, "payload": 0}


def test_missed_targets_name_the_ratio():
    peer = bench.MujocoPeerBench("not installed", "x")
    ok = _synthetic_figures(peer)
    assert ok.missed_targets() == []
    slow = _synthetic_figures(peer, ratio=1.3, plant_ratio=1.6, nn_p99=16.0)
    assert slow.missed_targets() == ["id 1.30 > 1.2", "plant RK4 step 1.60 > 1.5", "exported nn step p99 16.00 µs > 15 µs"]
    assert "targets missed: id 1.30 > 1.2" in bench.format_bench(slow)


def _synthetic_figures(peer, ratio=1.1, plant_ratio=1.2, nn_p99=8.0) -> bench.BenchFigures:
    """conftest's synthetic figures with one controller at ``ratio`` to its baked loop, the plant at
    ``plant_ratio``, the exported NN step's p99 at ``nn_p99`` µs."""
    import dataclasses

    c = bench.ControllerBench(10.0 * ratio, 100.0, 1000.0, 1.0, 100.0 / ratio)
    return dataclasses.replace(
        synthetic_bench(), controllers={"id": c}, plant_rk4_step_us=2.0 * plant_ratio, plant_rk4_step_us_baked=2.0,
        plant_rk4_ratio_to_baked=plant_ratio, parameterised={"id": bench.ParameterisedBench(10.0 * ratio, 10.0, ratio)},
        peers={"mujoco": peer},
        export=bench.ExportBench("ideal", 1000, bench.EXPORT_P99_TARGET_US,
                                 {"nn": bench.ExportStepBench(5.0, nn_p99, 40.0, 300000, 40000)}))


def test_export_bench_times_each_controllers_step(monkeypatch):
    """The export part of the benchmark on a tiny replay (the packages come from the cache once
    built): each controller's figures are ordered and positive, and its context size is the one
    the package's header states for LP64."""
    from ospnn.sim.export import read_manifest

    built = {}
    original = bench.cached_package

    def remember(config, spec, *args, **kwargs):
        built[spec.controller] = original(config, spec, *args, **kwargs)
        return built[spec.controller]

    monkeypatch.setattr(bench, "cached_package", remember)
    figures = bench.export_bench(load_config(), steps=3000)
    assert figures.steps == 3000 and figures.estimator == "ideal" and list(figures.controllers) == ["id", "pdg", "nn"]
    for c, m in figures.controllers.items():
        assert 0 < m.p50_us <= m.p99_us <= m.max_us, c
        assert m.text_bytes > 1000
        assert m.context_bytes == read_manifest(built[c].folder)["sizes"]["context_bytes_lp64"], c
    # the NN holds its weights twice (current and next): its context is the largest
    assert figures.controllers["nn"].context_bytes > 10 * figures.controllers["pdg"].context_bytes
