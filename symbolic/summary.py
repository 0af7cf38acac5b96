"""The model summary printed by ``ospnn model``: joints, limits, expression sizes, timings."""

from __future__ import annotations

import math
import time

from ospnn.core.config import Config
from ospnn.symbolic import native
from ospnn.symbolic.model import load_model


def model_summary(robot=None, config: Config | None = None) -> dict:
    """Load the model (timed) and describe it as a JSON-ready dictionary."""
    t0 = time.perf_counter()
    m = load_model(robot, config=config)
    load_s = time.perf_counter() - t0
    d = m.description
    build = native.build_info()
    return {
        "robot": d.name,
        "urdf": str(d.urdf_path),
        "frame": d.frame,
        "nq": d.nq,
        "nv": d.nv,
        "joints": [
            {
                "name": name,
                "lower_deg": math.degrees(lo),
                "upper_deg": math.degrees(hi),
                "armature_kgm2": arm,
                "gear_ratio": gear,
                "viscous_Nms_per_rad": visc,
                "coulomb_pos_Nm": cp,
                "coulomb_neg_Nm": cn,
            }
            for name, lo, hi, arm, gear, visc, cp, cn in zip(
                d.joint_names, d.lower, d.upper, d.armature, d.gear_ratio,
                d.friction.viscous, d.friction.coulomb_pos, d.friction.coulomb_neg,
            )
        ],
        "friction": {
            "stiction_pos_Nm": d.friction.stiction_pos.tolist(),
            "stiction_neg_Nm": d.friction.stiction_neg.tolist(),
            "decay_s2_per_rad2": d.friction.decay,
            "sign_smoothing_velocity": d.friction.sign_smoothing_velocity,
            "enabled": d.friction.enabled,
        },
        "instructions": m.instruction_counts(),
        "timings_s": {
            "load_model": load_s,
            "joint_space_functions": m.info["joint_space_seconds"],
            "operational_build": m.info["operational_build_seconds"],
            "native_build": build["build_seconds"],
        },
        "native_build": {
            "peak_compiler_rss_mib": build["peak_child_rss_mib"],
            "jobs": build["jobs"],
            "versions": build["versions"],
        },
        "cache": {"status": m.info["cache"], "entry": m.info["cache_entry"]},
    }


def format_summary(s: dict) -> str:
    """Human-readable text of :func:`model_summary`."""
    lines = [
        f"robot {s['robot']} ({s['urdf']}), end-effector frame '{s['frame']}', nq = nv = {s['nv']}",
        "",
        f"{'joint':<10}{'min (deg)':>10}{'max (deg)':>10}{'armature':>11}{'G':>10}"
        f"{'viscous':>10}{'Coul+':>9}{'Coul-':>9}",
    ]
    for j in s["joints"]:
        lines.append(
            f"{j['name']:<10}{j['lower_deg']:>10.1f}{j['upper_deg']:>10.1f}"
            f"{j['armature_kgm2']:>11.5f}{j['gear_ratio']:>10.3f}{j['viscous_Nms_per_rad']:>10.4f}"
            f"{j['coulomb_pos_Nm']:>9.3f}{j['coulomb_neg_Nm']:>9.3f}"
        )
    lines += ["", "(armature kg m^2, viscous N m s/rad, Coulomb N m, joint side)", "",
              "SX instructions per Function:"]
    for name, count in s["instructions"].items():
        lines.append(f"  {name:<18}{count:>10}")
    t = s["timings_s"]
    lines += [
        "",
        f"load_model {t['load_model']:.3f} s (cache {s['cache']['status']}: joint-space "
        f"{t['joint_space_functions']:.3f} s, operational build {t['operational_build']:.3f} s)",
        f"native build {t['native_build']:.0f} s, peak compiler memory "
        f"{s['native_build']['peak_compiler_rss_mib']:.0f} MiB, {s['native_build']['jobs']} jobs",
        f"cache entry {s['cache']['entry']}",
    ]
    return "\n".join(lines)
