"""The key structure of ospnn's JSON outputs, captured from the code before the results became typed.

Other tools read summary.json, realtime.json, ``ospnn bench --json``, ``ospnn verify --json``
and the report's .data.json; their keys must not change. Each set holds every dotted key path
(list items as ``[]``); the configuration's own keys (``config``'s subtree, checked against
``Config.to_dict()`` instead) are left out, and realtime.json's labels are written ``<label>``.
Captured on commit 1eca53a with ``ospnn simulate``, ``ospnn simulate --config realtime
--estimator all``, ``ospnn bench --json``, ``ospnn verify --json`` and a report build.
"""

from __future__ import annotations


def key_paths(obj, prefix: str = "") -> set[str]:
    """Every dotted key path of a JSON structure (list items as ``[]``; ``config`` not entered)."""
    out = set()
    if isinstance(obj, dict):
        for k, v in obj.items():
            path = f"{prefix}.{k}" if prefix else k
            out.add(path)
            if k != "config":
                out |= key_paths(v, path)
    elif isinstance(obj, list):
        for v in obj:
            out |= key_paths(v, prefix + "[]")
    return out


def realtime_paths(data: dict) -> set[str]:
    """:func:`key_paths` of a realtime.json with its labels written ``<label>``; every label must
    have the same structure (else AssertionError naming the labels)."""
    per_label = {label: frozenset(key_paths(v)) for label, v in data["estimators"].items()}
    assert len(set(per_label.values())) <= 1, f"labels differ in structure: {sorted(per_label)}"
    out = key_paths({k: v for k, v in data.items() if k != "estimators"}) | {"estimators"}
    for paths in set(per_label.values()):
        out |= {"estimators.<label>"} | {f"estimators.<label>.{p}" for p in paths}
    return out


def only_controllers(paths: frozenset[str], controllers, prefix: str = "") -> set[str]:
    """``paths`` without the ``controllers.<id>`` entries of controllers that did not run."""
    absent = [f"{prefix}controllers.{c}" for c in ("id", "pdg", "nn") if c not in controllers]
    return {p for p in paths if not any(p == a or p.startswith(a + ".") for a in absent)}


NETWORKS = ("M", "B", "g", "f")


def learning_keys(prefix: str) -> set[str]:
    """The key paths of a run's learning diagnostics under ``prefix`` (issue 20: weight norms and
    persistence of excitation, ospnn.sim.learning.LearningDiagnostics)."""
    out = {prefix, *(f"{prefix}.{k}" for k in ("final_weight_norm", "max_weight_norm", "networks", "pe_window_s",
                                               "transient_s", "weight_growth_last_tenth", "windows"))}
    out |= {f"{prefix}.networks.{n}" for n in NETWORKS}
    out |= {f"{prefix}.networks.{n}.{k}" for n in NETWORKS for k in (
        "final_V_norm", "final_W_norm", "max_V_norm", "max_W_norm", "pe_final", "pe_median", "pe_min")}
    return out


def fit_keys(prefix: str) -> set[str]:
    """The key paths of one ideal-weight fit's summary (ospnn.analysis.lyapunov.FitSummary) under ``prefix``."""
    return {prefix, *(f"{prefix}.{k}" for k in ("first_layer", "ridge", "ZM", "wM", "br", "bZ", "max_relative_rms",
                                               "residuals")),
            *(f"{prefix}.residuals.{n}" for n in NETWORKS)}


THEOREM_KEYS = frozenset({  # ospnn verify --json "theorem" (issue 20: the theorem where it can fail)
    "theorem", "theorem.region", "theorem.search", "theorem.tightness",
    *(f"theorem.region.{k}" for k in ("wM_run", "wM_region", "ratio", "br", "bZ", "starts", "converged", "source",
                                      "weight_radius", "xdot_r_envelope", "xddot_r_envelope", "maximiser", "what")),
    *(f"theorem.region.maximiser.{k}" for k in ("q", "dq", "xdot_r", "xddot_r", "s", "w_norm")),
    *(f"theorem.search.{k}" for k in ("wM", "ZM", "br", "bZ", "starts", "starts_r", "starts_Z", "feasible",
                                      "counterexamples", "largest_Vdot", "largest_Vdot_over_r", "largest_Vdot_r_starts",
                                      "largest_Vdot_over_r_Z_starts", "counterexample", "worst",
                                      "largest_Vdot_without_orientation", "tolerance", "ideal_weights", "what",
                                      "verdict")),
    *(f"theorem.search.worst.{k}" for k in ("start", "source", "q", "dq", "t", "s", "r_norm", "Z_tilde_norm",
                                            "w_norm", "V", "Vdot", "Vdot_r", "Vdot_Z", "Vdot_orientation", "rhs_55")),
    *(f"theorem.tightness.{k}" for k in ("wM_over_largest_w", "br_over_largest_r", "bZ_over_largest_Z_tilde",
                                         "largest_r", "largest_Z_tilde", "holds")),
    *learning_keys("theorem.learning"),
})


SUMMARY_JSON = frozenset({  # summary.json (config's own keys excluded)
    "config", "config_digest", "controllers", "controllers.id", "controllers.id.detail", "controllers.id.diverged",
    "controllers.id.max_abs_error_mm", "controllers.id.max_abs_error_mm.x", "controllers.id.max_abs_error_mm.y",
    "controllers.id.max_abs_error_mm.z", "controllers.id.max_abs_torque_Nm",
    "controllers.id.max_orientation_error_deg", "controllers.id.rms_error_mm", "controllers.id.rms_error_mm.x",
    "controllers.id.rms_error_mm.y", "controllers.id.rms_error_mm.z", "controllers.id.status",
    "controllers.id.steady_max_abs_error_mm", "controllers.id.steady_max_abs_error_mm.x",
    "controllers.id.steady_max_abs_error_mm.y", "controllers.id.steady_max_abs_error_mm.z",
    "controllers.id.t_end_s", "controllers.id.velocity_rms_error", "controllers.id.wall_s", "controllers.nn",
    "controllers.nn.detail", "controllers.nn.diverged", "controllers.nn.final_weight_norms",
    "controllers.nn.final_weight_norms.V_B", "controllers.nn.final_weight_norms.V_M",
    "controllers.nn.final_weight_norms.V_f", "controllers.nn.final_weight_norms.V_g",
    "controllers.nn.final_weight_norms.W_B", "controllers.nn.final_weight_norms.W_M",
    "controllers.nn.final_weight_norms.W_f", "controllers.nn.final_weight_norms.W_g",
    "controllers.nn.max_abs_error_mm", "controllers.nn.max_abs_error_mm.x", "controllers.nn.max_abs_error_mm.y",
    "controllers.nn.max_abs_error_mm.z", "controllers.nn.max_abs_torque_Nm",
    "controllers.nn.max_orientation_error_deg", "controllers.nn.rms_error_mm", "controllers.nn.rms_error_mm.x",
    "controllers.nn.rms_error_mm.y", "controllers.nn.rms_error_mm.z", "controllers.nn.status",
    "controllers.nn.steady_max_abs_error_mm", "controllers.nn.steady_max_abs_error_mm.x",
    "controllers.nn.steady_max_abs_error_mm.y", "controllers.nn.steady_max_abs_error_mm.z",
    "controllers.nn.t_end_s", "controllers.nn.velocity_rms_error", "controllers.nn.wall_s", "controllers.pdg",
    "controllers.pdg.detail", "controllers.pdg.diverged", "controllers.pdg.max_abs_error_mm",
    "controllers.pdg.max_abs_error_mm.x", "controllers.pdg.max_abs_error_mm.y",
    "controllers.pdg.max_abs_error_mm.z", "controllers.pdg.max_abs_torque_Nm",
    "controllers.pdg.max_orientation_error_deg", "controllers.pdg.rms_error_mm", "controllers.pdg.rms_error_mm.x",
    "controllers.pdg.rms_error_mm.y", "controllers.pdg.rms_error_mm.z", "controllers.pdg.status",
    "controllers.pdg.steady_max_abs_error_mm", "controllers.pdg.steady_max_abs_error_mm.x",
    "controllers.pdg.steady_max_abs_error_mm.y", "controllers.pdg.steady_max_abs_error_mm.z",
    "controllers.pdg.t_end_s", "controllers.pdg.velocity_rms_error", "controllers.pdg.wall_s", "estimator",
    "paper_table1_mm", "paper_table1_mm.id", "paper_table1_mm.id.x", "paper_table1_mm.id.y", "paper_table1_mm.id.z",
    "paper_table1_mm.nn", "paper_table1_mm.nn.x", "paper_table1_mm.nn.y", "paper_table1_mm.nn.z",
    "paper_table1_mm.pdg", "paper_table1_mm.pdg.x", "paper_table1_mm.pdg.y", "paper_table1_mm.pdg.z",
    "paper_table2_mm", "paper_table2_mm.id", "paper_table2_mm.id.x", "paper_table2_mm.id.y", "paper_table2_mm.id.z",
    "paper_table2_mm.nn", "paper_table2_mm.nn.x", "paper_table2_mm.nn.y", "paper_table2_mm.nn.z",
    "paper_table2_mm.pdg", "paper_table2_mm.pdg.x", "paper_table2_mm.pdg.y", "paper_table2_mm.pdg.z", "scenario",
    "scenario.centre_m", "scenario.max_jacobian_condition_on_circle", "scenario.period_s", "scenario.plane",
    "scenario.q0_rad", "scenario.radius_m", "wall_s_total",
    # issue 24: the RK4 steps the plant needs and its fastest mode
    "scenario.substeps", "scenario.fastest_mode",
    *(f"scenario.fastest_mode.{k}" for k in ("rate_per_s", "joint", "where", "damping_Nms_per_rad", "inertia_kgm2")),
    # issue 20: the NN run's weight norms and excitation
    *learning_keys("controllers.nn.learning"),
})

REALTIME_JSON = frozenset({  # realtime.json, one label as <label>
    "config_digest", "estimators", "estimators.<label>", "estimators.<label>.config",
    "estimators.<label>.config_digest", "estimators.<label>.controllers", "estimators.<label>.controllers.id",
    "estimators.<label>.controllers.id.detail", "estimators.<label>.controllers.id.diverged",
    "estimators.<label>.controllers.id.max_abs_error_mm", "estimators.<label>.controllers.id.max_abs_error_mm.x",
    "estimators.<label>.controllers.id.max_abs_error_mm.y", "estimators.<label>.controllers.id.max_abs_error_mm.z",
    "estimators.<label>.controllers.id.max_abs_torque_Nm",
    "estimators.<label>.controllers.id.max_orientation_error_deg", "estimators.<label>.controllers.id.rms_error_mm",
    "estimators.<label>.controllers.id.rms_error_mm.x", "estimators.<label>.controllers.id.rms_error_mm.y",
    "estimators.<label>.controllers.id.rms_error_mm.z", "estimators.<label>.controllers.id.status",
    "estimators.<label>.controllers.id.steady_max_abs_error_mm",
    "estimators.<label>.controllers.id.steady_max_abs_error_mm.x",
    "estimators.<label>.controllers.id.steady_max_abs_error_mm.y",
    "estimators.<label>.controllers.id.steady_max_abs_error_mm.z", "estimators.<label>.controllers.id.t_end_s",
    "estimators.<label>.controllers.id.velocity_rms_error", "estimators.<label>.controllers.id.wall_s",
    "estimators.<label>.controllers.nn", "estimators.<label>.controllers.nn.detail",
    "estimators.<label>.controllers.nn.diverged", "estimators.<label>.controllers.nn.final_weight_norms",
    "estimators.<label>.controllers.nn.final_weight_norms.V_B",
    "estimators.<label>.controllers.nn.final_weight_norms.V_M",
    "estimators.<label>.controllers.nn.final_weight_norms.V_f",
    "estimators.<label>.controllers.nn.final_weight_norms.V_g",
    "estimators.<label>.controllers.nn.final_weight_norms.W_B",
    "estimators.<label>.controllers.nn.final_weight_norms.W_M",
    "estimators.<label>.controllers.nn.final_weight_norms.W_f",
    "estimators.<label>.controllers.nn.final_weight_norms.W_g",
    "estimators.<label>.controllers.nn.max_abs_error_mm", "estimators.<label>.controllers.nn.max_abs_error_mm.x",
    "estimators.<label>.controllers.nn.max_abs_error_mm.y", "estimators.<label>.controllers.nn.max_abs_error_mm.z",
    "estimators.<label>.controllers.nn.max_abs_torque_Nm",
    "estimators.<label>.controllers.nn.max_orientation_error_deg", "estimators.<label>.controllers.nn.rms_error_mm",
    "estimators.<label>.controllers.nn.rms_error_mm.x", "estimators.<label>.controllers.nn.rms_error_mm.y",
    "estimators.<label>.controllers.nn.rms_error_mm.z", "estimators.<label>.controllers.nn.status",
    "estimators.<label>.controllers.nn.steady_max_abs_error_mm",
    "estimators.<label>.controllers.nn.steady_max_abs_error_mm.x",
    "estimators.<label>.controllers.nn.steady_max_abs_error_mm.y",
    "estimators.<label>.controllers.nn.steady_max_abs_error_mm.z", "estimators.<label>.controllers.nn.t_end_s",
    "estimators.<label>.controllers.nn.velocity_rms_error", "estimators.<label>.controllers.nn.wall_s",
    "estimators.<label>.controllers.pdg", "estimators.<label>.controllers.pdg.detail",
    "estimators.<label>.controllers.pdg.diverged", "estimators.<label>.controllers.pdg.max_abs_error_mm",
    "estimators.<label>.controllers.pdg.max_abs_error_mm.x",
    "estimators.<label>.controllers.pdg.max_abs_error_mm.y",
    "estimators.<label>.controllers.pdg.max_abs_error_mm.z", "estimators.<label>.controllers.pdg.max_abs_torque_Nm",
    "estimators.<label>.controllers.pdg.max_orientation_error_deg",
    "estimators.<label>.controllers.pdg.rms_error_mm", "estimators.<label>.controllers.pdg.rms_error_mm.x",
    "estimators.<label>.controllers.pdg.rms_error_mm.y", "estimators.<label>.controllers.pdg.rms_error_mm.z",
    "estimators.<label>.controllers.pdg.status", "estimators.<label>.controllers.pdg.steady_max_abs_error_mm",
    "estimators.<label>.controllers.pdg.steady_max_abs_error_mm.x",
    "estimators.<label>.controllers.pdg.steady_max_abs_error_mm.y",
    "estimators.<label>.controllers.pdg.steady_max_abs_error_mm.z", "estimators.<label>.controllers.pdg.t_end_s",
    "estimators.<label>.controllers.pdg.velocity_rms_error", "estimators.<label>.controllers.pdg.wall_s",
    "estimators.<label>.estimator", "estimators.<label>.paper_table1_mm", "estimators.<label>.paper_table1_mm.id",
    "estimators.<label>.paper_table1_mm.id.x", "estimators.<label>.paper_table1_mm.id.y",
    "estimators.<label>.paper_table1_mm.id.z", "estimators.<label>.paper_table1_mm.nn",
    "estimators.<label>.paper_table1_mm.nn.x", "estimators.<label>.paper_table1_mm.nn.y",
    "estimators.<label>.paper_table1_mm.nn.z", "estimators.<label>.paper_table1_mm.pdg",
    "estimators.<label>.paper_table1_mm.pdg.x", "estimators.<label>.paper_table1_mm.pdg.y",
    "estimators.<label>.paper_table1_mm.pdg.z", "estimators.<label>.paper_table2_mm",
    "estimators.<label>.paper_table2_mm.id", "estimators.<label>.paper_table2_mm.id.x",
    "estimators.<label>.paper_table2_mm.id.y", "estimators.<label>.paper_table2_mm.id.z",
    "estimators.<label>.paper_table2_mm.nn", "estimators.<label>.paper_table2_mm.nn.x",
    "estimators.<label>.paper_table2_mm.nn.y", "estimators.<label>.paper_table2_mm.nn.z",
    "estimators.<label>.paper_table2_mm.pdg", "estimators.<label>.paper_table2_mm.pdg.x",
    "estimators.<label>.paper_table2_mm.pdg.y", "estimators.<label>.paper_table2_mm.pdg.z",
    "estimators.<label>.scenario", "estimators.<label>.scenario.centre_m",
    "estimators.<label>.scenario.max_jacobian_condition_on_circle", "estimators.<label>.scenario.period_s",
    "estimators.<label>.scenario.plane", "estimators.<label>.scenario.q0_rad",
    "estimators.<label>.scenario.radius_m", "estimators.<label>.wall_s_total", "paper_table2_mm",
    # issue 24: the RK4 steps the plant needs and its fastest mode
    "estimators.<label>.scenario.substeps", "estimators.<label>.scenario.fastest_mode",
    *(f"estimators.<label>.scenario.fastest_mode.{k}"
      for k in ("rate_per_s", "joint", "where", "damping_Nms_per_rad", "inertia_kgm2")),
    # issue 20: the NN run's weight norms and excitation
    *learning_keys("estimators.<label>.controllers.nn.learning"),
    "paper_table2_mm.id", "paper_table2_mm.id.x", "paper_table2_mm.id.y", "paper_table2_mm.id.z",
    "paper_table2_mm.nn", "paper_table2_mm.nn.x", "paper_table2_mm.nn.y", "paper_table2_mm.nn.z",
    "paper_table2_mm.pdg", "paper_table2_mm.pdg.x", "paper_table2_mm.pdg.y", "paper_table2_mm.pdg.z",
})

BENCH_JSON = frozenset({  # ospnn bench --json
    "compiled_seconds_simulated", "control_rate_hz", "controllers", "controllers.id",
    "controllers.id.compiled_real_time_factor", "controllers.id.compiled_us_per_step",
    "controllers.id.python_real_time_factor", "controllers.id.python_us_per_step", "controllers.id.speedup",
    "controllers.nn", "controllers.nn.compiled_real_time_factor", "controllers.nn.compiled_us_per_step",
    "controllers.nn.python_real_time_factor", "controllers.nn.python_us_per_step", "controllers.nn.speedup",
    "controllers.pdg", "controllers.pdg.compiled_real_time_factor", "controllers.pdg.compiled_us_per_step",
    "controllers.pdg.python_real_time_factor", "controllers.pdg.python_us_per_step", "controllers.pdg.speedup",
    "plant_rk4_step_us", "reference_seconds_simulated", "substeps",
    # issue 10: run-time parameters against baked, compiles after a change, the MuJoCo peer
    "compiled_rounds", "plant_rk4_step_us_baked", "plant_rk4_ratio_to_baked", "parameterised",
    *(f"parameterised.{c}{k}" for c in ("id", "pdg", "nn")
      for k in ("", ".us_per_period", ".baked_us_per_period", ".ratio_to_baked")),
    "instructions",
    *(f"instructions.{f}{k}" for f in ("M", "C", "g", "rnea", "aba", "Mx", "Bx", "gx",
                                       "ctrl_id", "ctrl_pdg", "ctrl_nn", "plant_step")
      for k in ("", ".nominal", ".parametric", ".ratio")),
    # issue 13: the null-space projector Nᵀ and its parametric form (the posture term of redundant arms)
    *(f"instructions.N_T{k}" for k in ("", ".nominal", ".parametric", ".ratio")),
    "compiles_after_change", "changes",
    *(f"{group}.{k}" for group in ("compiles_after_change", "changes") for k in ("gain", "trajectory", "seed", "payload")),
    "peers", "peers.mujoco",
    *(f"peers.mujoco.{k}" for k in ("status", "detail", "us_per_period", "ospnn_us_per_period", "speedup",
                                    "max_position_error_mm", "seconds_simulated", "mass_matrix_rel_difference",
                                    "version", "note")),
    # issue 11: the sweep benchmark
    "sweep", *(f"sweep.{k}" for k in ("runs", "workers", "serial_s", "parallel_s", "speedup", "overhead_ms_per_run")),
    # issue 19: the tuner's benchmark
    "tune", *(f"tune.{k}" for k in ("trials", "workers", "duration_s", "serial_s", "parallel_s", "trials_per_s",
                                    "overhead_ms_per_trial", "speedup")),
    # issue 21: the exported step of each controller
    "export", *(f"export.{k}" for k in ("estimator", "steps", "p99_target_us", "controllers")),
    *(f"export.controllers.{c}{k}" for c in ("id", "pdg", "nn")
      for k in ("", ".p50_us", ".p99_us", ".max_us", ".text_bytes", ".context_bytes")),
})

VERIFY_JSON = frozenset({  # ospnn verify --json (default region)
    "failures", "holds", "linear", "linear.assumptions", "linear.configured", "linear.configured.filter_hz",
    "linear.configured.kp", "linear.configured.kv", "linear.configured.rate_hz",
    "linear.configured.realtime_filter_hz", "linear.filtered_error", "linear.filtered_error[].band_rad_s",
    "linear.filtered_error[].bandwidth_rad_s", "linear.filtered_error[].centre_rad_s",
    "linear.filtered_error[].lam", "linear.filtered_error[].lam_i", "linear.filtered_error[].peak_gain",
    "linear.filtered_error[].poles", "linear.filtered_error[].step_final", "linear.filtered_error[].step_peak",
    "linear.filtered_error[].step_peak_time_s", "linear.filtered_error[].step_settling_time_s", "linear.id_loop",
    "linear.id_loop.delay_steps", "linear.id_loop.filter_hz", "linear.id_loop.gain_crossover_rad_s",
    "linear.id_loop.gain_margin", "linear.id_loop.gain_margin_db", "linear.id_loop.kp", "linear.id_loop.kv",
    "linear.id_loop.phase_margin_deg", "linear.id_loop.poles", "linear.id_loop.rate_hz",
    "linear.id_loop.spectral_radius", "linear.id_loop.stable", "linear.id_loop_continuous",
    "linear.id_loop_continuous.delay_steps", "linear.id_loop_continuous.filter_hz",
    "linear.id_loop_continuous.gain_crossover_rad_s", "linear.id_loop_continuous.gain_margin",
    "linear.id_loop_continuous.gain_margin_db", "linear.id_loop_continuous.kp", "linear.id_loop_continuous.kv",
    "linear.id_loop_continuous.phase_margin_deg", "linear.id_loop_continuous.poles",
    "linear.id_loop_continuous.rate_hz", "linear.id_loop_continuous.stable", "linear.id_loop_no_delay",
    "linear.id_loop_no_delay.delay_steps", "linear.id_loop_no_delay.filter_hz",
    "linear.id_loop_no_delay.gain_crossover_rad_s", "linear.id_loop_no_delay.gain_margin",
    "linear.id_loop_no_delay.gain_margin_db", "linear.id_loop_no_delay.kp", "linear.id_loop_no_delay.kv",
    "linear.id_loop_no_delay.phase_margin_deg", "linear.id_loop_no_delay.poles", "linear.id_loop_no_delay.rate_hz",
    "linear.id_loop_no_delay.spectral_radius", "linear.id_loop_no_delay.stable", "linear.id_loop_realtime_filter",
    "linear.id_loop_realtime_filter.delay_steps", "linear.id_loop_realtime_filter.filter_hz",
    "linear.id_loop_realtime_filter.gain_crossover_rad_s", "linear.id_loop_realtime_filter.gain_margin",
    "linear.id_loop_realtime_filter.gain_margin_db", "linear.id_loop_realtime_filter.kp",
    "linear.id_loop_realtime_filter.kv", "linear.id_loop_realtime_filter.phase_margin_deg",
    "linear.id_loop_realtime_filter.poles", "linear.id_loop_realtime_filter.rate_hz",
    "linear.id_loop_realtime_filter.spectral_radius", "linear.id_loop_realtime_filter.stable",
    "linear.kv_limit_realtime_filter", "linear.kv_limits", "linear.kv_limits.delay_steps",
    "linear.kv_limits.family", "linear.kv_limits.no_filter_at_rate", "linear.kv_limits.rate_hz",
    "linear.kv_limits.vs_cutoff", "linear.kv_limits.vs_cutoff[].cutoff_hz", "linear.kv_limits.vs_cutoff[].kv_max",
    "linear.kv_limits.vs_rate", "linear.kv_limits.vs_rate[].kv_max", "linear.kv_limits.vs_rate[].rate_hz",
    "lyapunov", "lyapunov.Kv_m", "lyapunov.ZM", "lyapunov.assumption", "lyapunov.bZ", "lyapunov.br",
    "lyapunov.first_layer", "lyapunov.fit_residuals", "lyapunov.fit_residuals.B",
    "lyapunov.fit_residuals.B.max_abs", "lyapunov.fit_residuals.B.rank", "lyapunov.fit_residuals.B.relative_rms",
    "lyapunov.fit_residuals.M", "lyapunov.fit_residuals.M.max_abs", "lyapunov.fit_residuals.M.rank",
    "lyapunov.fit_residuals.M.relative_rms", "lyapunov.fit_residuals.f", "lyapunov.fit_residuals.f.max_abs",
    "lyapunov.fit_residuals.f.rank", "lyapunov.fit_residuals.f.relative_rms", "lyapunov.fit_residuals.g",
    "lyapunov.fit_residuals.g.max_abs", "lyapunov.fit_residuals.g.rank", "lyapunov.fit_residuals.g.relative_rms",
    "lyapunov.fit_samples", "lyapunov.fraction_Vdot_negative_all", "lyapunov.fraction_Vdot_negative_outside",
    "lyapunov.fraction_Z_within_bZ", "lyapunov.fraction_r_within_br", "lyapunov.fraction_run_in_region",
    "lyapunov.kappa", "lyapunov.max_Z_tilde_norm", "lyapunov.max_eta_norm", "lyapunov.max_r_norm_post_transient",
    "lyapunov.r_consistency", "lyapunov.ridge", "lyapunov.run_duration_s", "lyapunov.run_status",
    "lyapunov.samples_outside", "lyapunov.second_layer", "lyapunov.transient_s", "lyapunov.wM",
    "lyapunov.wM_post_transient", "optimiser_starts", "properties", "properties.P1", "properties.P1.MM",
    "properties.P1.MM_at", "properties.P1.MM_at.q", "properties.P1.MM_sampled", "properties.P1.MM_source",
    "properties.P1.Mm", "properties.P1.Mm_at", "properties.P1.Mm_at.q", "properties.P1.Mm_sampled",
    "properties.P1.Mm_source", "properties.P1.holds", "properties.P1.max_asymmetry", "properties.P2",
    "properties.P2.holds", "properties.P2.max_skew_residual", "properties.P2.max_skew_residual_at",
    "properties.P2.max_skew_residual_at.dq", "properties.P2.max_skew_residual_at.q",
    "properties.P2.max_skew_residual_source", "properties.P2.max_symmetric_norm",
    "properties.P2.max_symmetric_norm_at", "properties.P2.max_symmetric_norm_at.dq",
    "properties.P2.max_symmetric_norm_at.q", "properties.P2.tolerance", "properties.P3", "properties.P3.holds",
    "properties.P3.max_model_mismatch", "properties.P3.max_ratio_coulomb", "properties.P3.max_ratio_stiction",
    "properties.P3.max_ratio_viscous", "properties.P3.samples", "properties.P3.tau_cou_M",
    "properties.P3.tau_sti_M", "properties.P3.tau_vis_M", "properties.P4", "properties.P4.condition_limit",
    "properties.P4.gM", "properties.P4.gM_at", "properties.P4.gM_at.q", "properties.P4.gM_source",
    "properties.P4.holds", "properties.P4.max_condition_J", "properties.P4.max_condition_J_at",
    "properties.P4.max_condition_J_at.q", "properties.P4.singularity_growth",
    "properties.P4.singularity_growth.elbow_q3_to_singular",
    "properties.P4.singularity_growth.elbow_q3_to_singular.MM_grows",
    "properties.P4.singularity_growth.elbow_q3_to_singular.gx_grows",
    "properties.P4.singularity_growth.elbow_q3_to_singular.joint",
    "properties.P4.singularity_growth.elbow_q3_to_singular.singular_value",
    "properties.P4.singularity_growth.elbow_q3_to_singular.sweep",
    "properties.P4.singularity_growth.elbow_q3_to_singular.sweep[].MM",
    "properties.P4.singularity_growth.elbow_q3_to_singular.sweep[].condition_J",
    "properties.P4.singularity_growth.elbow_q3_to_singular.sweep[].distance",
    "properties.P4.singularity_growth.elbow_q3_to_singular.sweep[].gx_norm",
    "properties.P4.singularity_growth.wrist_q5_to_0", "properties.P4.singularity_growth.wrist_q5_to_0.MM_grows",
    "properties.P4.singularity_growth.wrist_q5_to_0.gx_grows",
    "properties.P4.singularity_growth.wrist_q5_to_0.joint",
    "properties.P4.singularity_growth.wrist_q5_to_0.singular_value",
    "properties.P4.singularity_growth.wrist_q5_to_0.sweep",
    "properties.P4.singularity_growth.wrist_q5_to_0.sweep[].MM",
    "properties.P4.singularity_growth.wrist_q5_to_0.sweep[].condition_J",
    "properties.P4.singularity_growth.wrist_q5_to_0.sweep[].distance",
    "properties.P4.singularity_growth.wrist_q5_to_0.sweep[].gx_norm", "region", "region.boxes", "region.dq_max",
    "region.half_width", "region.max_condition_J", "region.min_abs_q5", "region.min_singular_value_J",
    "region.min_singular_value_J_at", "region.name", "region.note", "region.q_lower", "region.q_upper",
    "region.samples_for_J", "samples", "seed",
    # issue 12: the Lyapunov bounds over a family of fits, and V_dot at constructed states outside them
    "lyapunov.br_over_max_r", "lyapunov.family_size", "lyapunov.friction_input", "lyapunov.frozen_layers",
    "lyapunov.theorem_hypotheses", "lyapunov.family",
    *(f"lyapunov.{fit}" for fit in ("fit", "plain_fit", "tightest_bZ_fit")),
    *(f"lyapunov.{fit}.{k}" for fit in ("fit", "plain_fit", "tightest_bZ_fit", "family[]")
      for k in ("first_layer", "ridge", "ZM", "wM", "br", "bZ", "max_relative_rms")),
    "lyapunov.constructed_states", *(f"lyapunov.constructed_states.{k}" for k in (
        "count", "count_outside", "count_r_outside", "count_Z_outside", "fraction_Vdot_negative",
        "fraction_Vdot_negative_r_outside", "fraction_Vdot_negative_Z_outside", "fraction_w_within_wM",
        "fraction_Vdot_negative_where_w_within_wM", "fraction_within_55", "max_w_norm", "scale_range", "seed",
        "what", "worst_Vdot", "worst")),
    *(f"lyapunov.constructed_states.worst.{k}" for k in (
        "kind", "scale", "t", "q", "dq", "r_norm", "Z_tilde_norm", "w_norm", "V", "Vdot", "Vdot_r", "Vdot_Z",
        "rhs_55")),
    # issue 20: each fit's residuals beside its bounds, the tightest good fit, the best approximation, the theorem
    *(k for fit in ("fit", "plain_fit", "tightest_bZ_fit", "family[]", "good_fit", "best_residual_fit")
      for k in fit_keys(f"lyapunov.{fit}") if k != "lyapunov.family[]"),
    *THEOREM_KEYS,
})

MODEL_SUMMARY = frozenset({  # the report's .data.json model_summary
    "cache", "cache.entry", "cache.status", "frame", "friction", "friction.decay_s2_per_rad2", "friction.enabled",
    "friction.sign_smoothing_velocity", "friction.stiction_neg_Nm", "friction.stiction_pos_Nm", "instructions",
    "instructions.Bx", "instructions.C", "instructions.J", "instructions.Jdot", "instructions.M", "instructions.Mx",
    "instructions.Mx_dot", "instructions.aba", "instructions.fk", "instructions.forward_dynamics",
    "instructions.fx", "instructions.g", "instructions.gx", "instructions.pose_error", "instructions.rnea",
    "instructions.tau_f", "joints", "joints[].armature_kgm2", "joints[].coulomb_neg_Nm", "joints[].coulomb_pos_Nm",
    "joints[].gear_ratio", "joints[].lower_deg", "joints[].name", "joints[].upper_deg",
    "joints[].viscous_Nms_per_rad", "native_build", "native_build.jobs", "native_build.peak_compiler_rss_mib",
    "native_build.versions", "native_build.versions.casadi", "native_build.versions.pinocchio", "nq", "nv", "robot",
    "timings_s", "timings_s.joint_space_functions", "timings_s.load_model", "timings_s.native_build",
    "timings_s.operational_build", "urdf",
    # issue 10: the parametric Functions (pi as the last input), their instruction counts
    *(f"instructions.{f}_p" for f in ("M", "C", "g", "rnea", "aba", "Mx", "Bx", "gx")),
    # issue 13: the dynamically consistent inverse J̄ and the null-space projector Nᵀ
    "instructions.Jbar", "instructions.N_T", "instructions.N_T_p",
    # issue 10: the dynamic parameters and their physical consistency (plant, model: None at the defaults)
    "dynamic_parameters", "dynamic_parameters.size", "physical_consistency", "physical_consistency.model",
    "physical_consistency.plant", "physical_consistency.nominal", "physical_consistency.nominal.bodies",
    *(f"physical_consistency.nominal.bodies[].{k}" for k in (
        "body", "com_m", "consistent", "failures", "joint", "mass_kg", "principal_moments_kgm2",
        "pseudo_inertia_eigenvalues")),
    *(f"physical_consistency.nominal.{k}" for k in (
        "check_poses", "consistent", "draws", "inconsistent_bodies", "min_mass_eigenvalue", "negative_armature")),
    # issue 24: the plant's fastest mode, the RK4 steps it needs, what to fix first
    "fastest_mode", *(f"fastest_mode.{k}" for k in ("rate_per_s", "joint", "where", "damping_Nms_per_rad",
                                                    "inertia_kgm2")),
    "substeps_needed", "warnings",
})

CROSSCHECK = frozenset({  # the report's .data.json crosscheck
    "quantities", "quantities.C", "quantities.C.max_abs_error", "quantities.C.max_abs_reference",
    "quantities.C.max_rel_error", "quantities.C.meaning", "quantities.C.states_used", "quantities.J",
    "quantities.J.max_abs_error", "quantities.J.max_abs_reference", "quantities.J.max_rel_error",
    "quantities.J.meaning", "quantities.J.states_used", "quantities.Jdot", "quantities.Jdot.max_abs_error",
    "quantities.Jdot.max_abs_reference", "quantities.Jdot.max_rel_error", "quantities.Jdot.meaning",
    "quantities.Jdot.states_used", "quantities.M", "quantities.M.max_abs_error", "quantities.M.max_abs_reference",
    "quantities.M.max_rel_error", "quantities.M.meaning", "quantities.M.states_used", "quantities.Mx",
    "quantities.Mx.max_abs_error", "quantities.Mx.max_abs_reference", "quantities.Mx.max_rel_error",
    "quantities.Mx.meaning", "quantities.Mx.states_used", "quantities.aba", "quantities.aba.max_abs_error",
    "quantities.aba.max_abs_reference", "quantities.aba.max_rel_error", "quantities.aba.meaning",
    "quantities.aba.states_used", "quantities.fk", "quantities.fk.max_abs_error", "quantities.fk.max_abs_reference",
    "quantities.fk.max_rel_error", "quantities.fk.meaning", "quantities.fk.states_used", "quantities.g",
    "quantities.g.max_abs_error", "quantities.g.max_abs_reference", "quantities.g.max_rel_error",
    "quantities.g.meaning", "quantities.g.states_used", "quantities.gx", "quantities.gx.max_abs_error",
    "quantities.gx.max_abs_reference", "quantities.gx.max_rel_error", "quantities.gx.meaning",
    "quantities.gx.states_used", "quantities.rnea", "quantities.rnea.max_abs_error",
    "quantities.rnea.max_abs_reference", "quantities.rnea.max_rel_error", "quantities.rnea.meaning",
    "quantities.rnea.states_used", "seed", "states",
})

REPORT_DATA_TOP = frozenset(['date', 'versions', 'config_digest', 'config_file', 'model_summary', 'crosscheck', 'analysis', 'study', 'realtime', 'bench', 'timings_s'])
