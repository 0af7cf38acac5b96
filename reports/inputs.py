"""What the report needs besides the study: versions, the configuration file, the Pinocchio
cross-checks and the optional inputs (property verification, real-time emulation), guarded."""

from __future__ import annotations

import importlib
import importlib.metadata
import json
import math
import platform
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ospnn.core.config import Config

REPO_ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------- versions


def _run(cmd: list[str], cwd: Path | None = None) -> str | None:
    try:
        out = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def _dist_version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def versions() -> dict[str, str]:
    """The exact versions of everything that determines the numbers."""
    commit = _run(["git", "rev-parse", "HEAD"], REPO_ROOT) or "unknown"
    if commit != "unknown":
        # read-only query: --no-optional-locks keeps git from refreshing the index
        status = _run(["git", "--no-optional-locks", "status", "--porcelain", "--untracked-files=no"], REPO_ROOT)
        if status:
            commit += " (with uncommitted changes)"
    gcc = _run(["gcc", "-dumpfullversion", "-dumpversion"]) or "not found"
    return {
        "ospnn commit": commit,
        "python": platform.python_version(),
        "casadi": _dist_version("casadi"),
        "pin (Pinocchio)": _dist_version("pin"),
        "numpy": _dist_version("numpy"),
        "control": _dist_version("control"),
        "matplotlib": _dist_version("matplotlib"),
        "reportlab": _dist_version("reportlab"),
        "pypdf": _dist_version("pypdf"),
        "gcc": gcc,
        "platform": f"{platform.system()} {platform.machine()}",
    }


# ----------------------------------------------------------------------------- configuration


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"cannot write non-finite {v!r} to TOML")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a valid TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def to_toml(data: dict, prefix: str = "") -> str:
    """A nested dictionary of scalars and lists as TOML (tables after their scalars)."""
    lines = []
    tables = []
    for key, value in data.items():
        if isinstance(value, dict):
            tables.append((key, value))
        else:
            lines.append(f"{key} = {_toml_value(value)}")
    out = []
    if lines:
        if prefix:
            out.append(f"[{prefix}]")
        out += lines
        out.append("")
    for key, value in tables:
        out.append(to_toml(value, f"{prefix}.{key}" if prefix else key))
    return "\n".join(out)


def config_toml(config: Config) -> str:
    header = (
        f"# ospnn resolved configuration, digest {config.digest()}\n"
        "# Every value, defaults included; `ospnn report --config` this file to reproduce the report.\n\n"
    )
    return header + to_toml(config.to_dict())


# ----------------------------------------------------------------------------- cross-checks


CROSSCHECK_QUANTITIES = {
    "M": "joint-space inertia (crba, symmetrised), kg m²",
    "C": "Coriolis matrix (computeCoriolisMatrix), kg m²/s",
    "g": "gravity torque (computeGeneralizedGravity), N m",
    "rnea": "inverse dynamics (rnea), N m",
    "aba": "forward dynamics (aba), rad/s²",
    "fk": "end-effector pose (framesForwardKinematics), m",
    "J": "frame Jacobian, LOCAL_WORLD_ALIGNED, m, –",
    "Jdot": "its time variation, 1/s",
    "Mx": "operational inertia J⁻ᵀ M J⁻¹, kg (m²)",
    "gx": "operational gravity J⁻ᵀ g, N (m)",
}


def crosscheck(model, count: int = 50, seed: int = 0) -> dict:
    """Max abs and relative errors of the symbolic Functions against Pinocchio's numerics.

    States are seeded uniform: q within the joint limits, q̇ in ±2 rad/s, q̈ in ±5 rad/s², τ in
    ±30 N m. The operational terms use only the states where cond(J) is within the model's limit.
    """
    import pinocchio as pin

    pm = model.description.pin_model
    data = pm.createData()
    fid = model.description.frame_id
    rng = np.random.default_rng(seed)
    lo, hi = model.description.lower, model.description.upper
    err = {k: 0.0 for k in CROSSCHECK_QUANTITIES}
    ref = {k: 0.0 for k in CROSSCHECK_QUANTITIES}
    used = {k: 0 for k in CROSSCHECK_QUANTITIES}

    def record(name, ours, theirs):
        ours, theirs = np.asarray(ours, float), np.asarray(theirs, float)
        err[name] = max(err[name], float(np.max(np.abs(ours - theirs))))
        ref[name] = max(ref[name], float(np.max(np.abs(theirs))))
        used[name] += 1

    for _ in range(count):
        q = rng.uniform(lo, hi)
        dq = rng.uniform(-2, 2, model.nv)
        ddq = rng.uniform(-5, 5, model.nv)
        tau = rng.uniform(-30, 30, model.nv)
        M = pin.crba(pm, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        record("M", model.M(q), M)
        record("C", model.C(q, dq), pin.computeCoriolisMatrix(pm, data, q, dq))
        g = pin.computeGeneralizedGravity(pm, data, q)
        record("g", model.g(q), g)
        record("rnea", model.rnea(q, dq, ddq), pin.rnea(pm, data, q, dq, ddq))
        record("aba", model.aba(q, dq, tau), pin.aba(pm, data, q, dq, tau))
        pin.framesForwardKinematics(pm, data, q)
        record("fk", model.fk(q), data.oMf[fid].homogeneous)
        pin.computeJointJacobiansTimeVariation(pm, data, q, dq)
        pin.computeJointJacobians(pm, data, q)
        pin.updateFramePlacements(pm, data)
        J = pin.getFrameJacobian(pm, data, fid, pin.LOCAL_WORLD_ALIGNED)
        record("J", model.J(q), J)
        record("Jdot", model.Jdot(q, dq), pin.getFrameJacobianTimeVariation(pm, data, fid, pin.LOCAL_WORLD_ALIGNED))
        if np.linalg.cond(J) <= model.max_jacobian_condition:
            Jinv = np.linalg.inv(J)
            record("Mx", model.Mx(q), Jinv.T @ M @ Jinv)
            record("gx", model.gx(q), Jinv.T @ g)
    return {
        "states": count,
        "seed": seed,
        "quantities": {
            k: {
                "meaning": CROSSCHECK_QUANTITIES[k],
                "states_used": used[k],
                "max_abs_error": err[k],
                "max_abs_reference": ref[k],
                "max_rel_error": err[k] / ref[k] if ref[k] > 0 else 0.0,
            }
            for k in CROSSCHECK_QUANTITIES
        },
    }


# ----------------------------------------------------------------------------- optional inputs


class _Auto:
    def __repr__(self) -> str:
        return "AUTO"


AUTO = _Auto()
"""Section input marker: import the producing function if it exists and run it."""


@dataclass
class Optional_:
    """An optional section input: its value, or the reason it is not available."""

    value: Any = None
    reason: str | None = None
    seconds: float | None = None

    @property
    def available(self) -> bool:
        return self.reason is None


def locate(module: str, attribute: str) -> tuple[Callable | None, str | None]:
    """``module.attribute`` if importable, else (None, why not)."""
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        return None, f"{module} cannot be imported ({exc}); that part of the project has not landed"
    fn = getattr(mod, attribute, None)
    if fn is None:
        return None, f"{module} has no {attribute}() yet; that part of the project has not landed"
    return fn, None


def resolve(spec, module: str, attribute: str, call: Callable[[Callable], Any], label: str) -> Optional_:
    """Turn a section-input spec into a value or a reason.

    ``spec`` is :data:`AUTO` (locate ``module.attribute`` and call it), a callable (call it),
    ``None`` (not requested), or the input itself (a dict).
    """
    import time

    from ospnn.core import progress

    if spec is None:
        return Optional_(reason=f"{label} was not requested for this report")
    if spec is AUTO:
        fn, why = locate(module, attribute)
        if fn is None:
            progress.report(f"{label}: not available: {why}")
            return Optional_(reason=why)
    elif callable(spec):
        fn = spec
    else:
        return Optional_(value=spec)
    start = time.perf_counter()
    try:
        with progress.step(label):
            value = call(fn)
    except Exception as exc:  # the input's own failure is reported in its section, not fatal
        why = f"{module}.{attribute} raised {type(exc).__name__}: {exc}"
        progress.report(f"{label}: not available: {why}")
        return Optional_(reason=why, seconds=time.perf_counter() - start)
    if not isinstance(value, dict):
        return Optional_(reason=f"{module}.{attribute} returned {type(value).__name__}, not a dict")
    return Optional_(value=value, seconds=time.perf_counter() - start)
