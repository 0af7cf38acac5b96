"""What the report needs besides the study: versions, the configuration file, the Pinocchio
cross-checks, and :class:`Unavailable` for an optional input (property verification,
real-time emulation) the report does not have."""

from __future__ import annotations

import importlib.metadata
import platform
import subprocess
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ospnn.core.config import Config

SOURCE_DIR = Path(__file__).resolve().parent
"""This module's own folder: ``reports/`` of a checkout, or ``ospnn/reports/`` when installed."""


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


def source_commit(folder: Path = SOURCE_DIR) -> str | None:
    """The git commit ospnn runs from, or ``None`` when it does not run from a checkout.

    Only when ``folder`` (this module's own) is a tracked part of a git work tree whose
    ``pyproject.toml`` names the project ``ospnn``: an installed copy (site-packages, even
    one inside some checkout's ``.venv``) has no commit, and the commit of whatever repository
    the current directory belongs to is not ours. Suffixed " (with uncommitted changes)" when
    tracked files differ from it.
    """
    top = _run(["git", "-C", str(folder), "rev-parse", "--show-toplevel"])
    if not top or _project_name(Path(top) / "pyproject.toml") != "ospnn":
        return None
    if _run(["git", "-C", str(folder), "ls-files", "--error-unmatch", "--", Path(__file__).name]) is None:
        return None  # an untracked (installed, ignored) copy inside the work tree
    commit = _run(["git", "-C", str(folder), "rev-parse", "HEAD"])
    if commit is None:
        return None
    # read-only query: --no-optional-locks keeps git from refreshing the index
    status = _run(["git", "-C", str(folder), "--no-optional-locks", "status", "--porcelain",
                   "--untracked-files=no"])
    return commit + " (with uncommitted changes)" if status else commit


def _project_name(pyproject: Path) -> str | None:
    try:
        return tomllib.loads(pyproject.read_text()).get("project", {}).get("name")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None


def versions() -> dict[str, str]:
    """The exact versions of everything that determines the numbers.

    ``"ospnn commit"`` is present only when ospnn runs from a git checkout of itself
    (:func:`source_commit`); an installed copy is identified by ``"ospnn"`` (its version).
    """
    import ospnn

    commit = source_commit()
    gcc = _run(["gcc", "-dumpfullversion", "-dumpversion"]) or "not found"
    return {
        "ospnn": ospnn.__version__,
        **({"ospnn commit": commit} if commit else {}),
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


def config_toml(config: Config) -> str:
    """The resolved configuration as TOML, with its digest in a header (:meth:`Config.to_toml`)."""
    return config.to_toml()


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
        Jt = J[: model.description.task_dim]  # the task's rows
        if np.linalg.cond(Jt) <= model.max_jacobian_condition:
            # Khatib's forms, which are J⁻ᵀ M J⁻¹ and J⁻ᵀ g for a square J
            Mx = np.linalg.inv(Jt @ np.linalg.solve(M, Jt.T))
            record("Mx", model.Mx(q), Mx)
            record("gx", model.gx(q), Mx @ Jt @ np.linalg.solve(M, g))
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


@dataclass(frozen=True)
class Unavailable:
    """An optional report input (the verification, the real-time emulation) that the report
    does not have, and why: its section says "Not available: <reason>"."""

    reason: str
    """Why, in words (printed in the section and the discussion)."""

    @classmethod
    def not_requested(cls, label: str) -> Unavailable:
        """``label`` was not asked for (e.g. ``build_report(realtime=Unavailable.not_requested(...))``)."""
        return cls(f"{label} was not requested for this report")

    @classmethod
    def failed(cls, function: str, exc: BaseException) -> Unavailable:
        """``function`` raised ``exc``."""
        return cls(f"{function} raised {type(exc).__name__}: {exc}")
