"""``ospnn verify``: properties P1-P4 over a region, the Lyapunov bounds, the linear analyses.

:func:`run_verify` returns a :class:`VerifyResult`: typed parts for what the table, the report
and the command line read (each property's verdict and figures, the Lyapunov figures, the
linear analyses, the verdict and failures), each keeping its check's whole record. Its
``to_dict()`` is the JSON structure of ``ospnn verify --json``::

    {"region": {...}, "properties": {"P1": {...}, "P2": {...}, "P3": {...}, "P4": {...}},
     "lyapunov": {"ZM", "wM", "Kv_m", "kappa", "br", "bZ", "br_over_max_r", "fraction_r_within_br",
                  "fraction_Z_within_bZ", "fraction_Vdot_negative_outside", "fit", "plain_fit",
                  "tightest_bZ_fit", "family": [...], "constructed_states": {...}, ...},
     "linear": {"filtered_error", "id_loop", "kv_limits", ...}, "holds": bool, "failures": [...]}

:func:`format_verify` renders it as a table, :func:`write_plots` draws ‖r(t)‖ against br,
‖Z̃(t)‖ against bZ̃ and the Kv limit against the filter cutoff; ``ospnn verify`` (:mod:`ospnn.cli`)
runs them (exit 0: every property holds; 1: one fails; 2: bad input).
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from matplotlib.figure import Figure

from ospnn.analysis import linear, lyapunov, properties
from ospnn.analysis.region import RegionError, make_region
from ospnn.core.cache import write_atomic

DEFAULT_SAMPLES = 2000
DEFAULT_STARTS = 3
LINEAR_DELAY_STEPS = 1


# ----------------------------------------------------------------------------- typed result


def _frozen(v):
    """A record value with its lists as tuples (the typed parts are immutable)."""
    if isinstance(v, (list, tuple)):
        return tuple(_frozen(x) for x in v)
    return v


def _listed(v):
    """The inverse of :func:`_frozen` for the JSON structure."""
    if isinstance(v, tuple):
        return [_listed(x) for x in v]
    return v


def _record(value):
    """A typed part as its JSON record (parts with ``to_dict``, mappings of them, plain values)."""
    if isinstance(value, (JointState, SingularityGrowth)):
        return value.to_dict()
    if isinstance(value, Mapping):
        return {k: _record(v) for k, v in value.items()}
    return value


def _require(record: Mapping, keys: tuple[str, ...], part: str) -> None:
    missing = [k for k in keys if k not in record]
    if missing:
        raise ValueError(f"{part}: the record has no {', '.join(map(repr, missing))} (it has {', '.join(record)})")


def _merged(detail: Mapping, typed: Mapping) -> dict:
    """The record with the typed fields' values written over it, in the record's key order."""
    out = dict(detail)
    for key, value in typed.items():
        if value is None and key not in detail:
            continue  # an optional figure the check did not produce
        out[key] = _listed(value)
    return out


@dataclass(frozen=True)
class JointState:
    """A joint state where a figure is attained."""

    q: tuple[float, ...]
    """Joint positions (rad), shape (n,)."""
    dq: tuple[float, ...] | None = None
    """Joint velocities (rad/s), shape (n,), for velocity-dependent figures."""

    @classmethod
    def from_record(cls, record: Mapping) -> JointState:
        return cls(q=_frozen(record["q"]), dq=_frozen(record["dq"]) if "dq" in record else None)

    def to_dict(self) -> dict:
        return {"q": list(self.q), **({"dq": list(self.dq)} if self.dq is not None else {})}


@dataclass(frozen=True, kw_only=True)
class PropertyCheck:
    """One of the properties P1-P4 checked over the region (eqs. 7-13)."""

    NAME: ClassVar[str] = ""
    holds: bool
    """Whether the property holds over the whole region."""
    failure: str | None = None
    """The check's own statement of why it fails (e.g. a singular pose), if it made one."""
    detail: Mapping[str, Any]
    """The check's whole record (states, sources, sampled values): :meth:`to_dict` is this,
    with the typed fields written over it."""

    def _typed(self) -> dict:
        """Every field but ``detail``, JSON-ready."""
        return {f.name: _record(getattr(self, f.name)) for f in dataclasses.fields(self) if f.name != "detail"}

    def to_dict(self) -> dict:
        return _merged(self.detail, self._typed())

    def figures_text(self) -> str:
        """The property's figures on one line (units included)."""
        raise NotImplementedError

    def where(self) -> str:
        """Where the property fails (the check's own statement when it made one)."""
        return self.failure or self._where()

    def _where(self) -> str:
        raise NotImplementedError


@dataclass(frozen=True, kw_only=True)
class InertiaCheck(PropertyCheck):
    """P1: Mx symmetric positive definite, Mm ≤ λ(Mx) ≤ MM (7)."""

    NAME: ClassVar[str] = "P1"
    Mm: float
    """Smallest eigenvalue of Mx over the region (kg; kg m² along the rotations)."""
    MM: float
    """Largest eigenvalue of Mx over the region (same units)."""
    max_asymmetry: float
    """Largest max |Mx - Mxᵀ| / ‖Mx‖ (dimensionless)."""
    Mm_at: JointState
    """Where Mm is attained."""

    @classmethod
    def from_record(cls, r: Mapping) -> InertiaCheck:
        _require(r, ("holds", "Mm", "MM", "max_asymmetry", "Mm_at"), "P1")
        return cls(holds=bool(r["holds"]), failure=r.get("failure"), detail=r, Mm=r["Mm"], MM=r["MM"],
                   max_asymmetry=r["max_asymmetry"], Mm_at=JointState.from_record(r["Mm_at"]))


    def figures_text(self) -> str:
        return f"Mm = {self.Mm:.5g}, MM = {self.MM:.5g} (max asymmetry {self.max_asymmetry:.2g})"

    def _where(self) -> str:
        return f"Mm = {self.Mm:.4g} (asymmetry {self.max_asymmetry:.2g}) at q = {list(self.Mm_at.q)}"


@dataclass(frozen=True, kw_only=True)
class SkewCheck(PropertyCheck):
    """P2: Ṁx − 2Bx skew-symmetric (9)."""

    NAME: ClassVar[str] = "P2"
    max_skew_residual: float
    """Largest ‖sym N‖₂ / ‖N‖₂, N = Ṁx − 2Bx (dimensionless; rounding gives ~1e-12)."""
    max_symmetric_norm: float
    """Largest ‖sym N‖₂ (kg/s, mixed)."""
    tolerance: float
    """P2 holds when max_skew_residual is below this."""
    max_skew_residual_at: JointState
    """Where the largest residual is attained."""

    @classmethod
    def from_record(cls, r: Mapping) -> SkewCheck:
        _require(r, ("holds", "max_skew_residual", "max_symmetric_norm", "tolerance", "max_skew_residual_at"), "P2")
        return cls(holds=bool(r["holds"]), failure=r.get("failure"), detail=r,
                   max_skew_residual=r["max_skew_residual"], max_symmetric_norm=r["max_symmetric_norm"],
                   tolerance=r["tolerance"], max_skew_residual_at=JointState.from_record(r["max_skew_residual_at"]))


    def figures_text(self) -> str:
        return (f"max skew residual = {self.max_skew_residual:.3g}, "
                f"max ||sym(Mx_dot - 2Bx)|| = {self.max_symmetric_norm:.3g}")

    def _where(self) -> str:
        at = self.max_skew_residual_at
        return (f"skew residual {self.max_skew_residual:.3g} > {self.tolerance:.0e} at "
                f"q = {list(at.q)}, dq = {list(at.dq or ())}")


@dataclass(frozen=True, kw_only=True)
class FrictionCheck(PropertyCheck):
    """P3: the friction bounds (10-12)."""

    NAME: ClassVar[str] = "P3"
    tau_vis_M: float
    """Viscous bound τvis,M (N m s/rad)."""
    tau_cou_M: float
    """Coulomb bound τcou,M (N m)."""
    tau_sti_M: float
    """Stiction bound τsti,M (N m)."""
    max_ratio_viscous: float
    """Largest friction term / its bound, viscous (≤ 1 when the bound holds)."""
    max_ratio_coulomb: float
    """The same, Coulomb."""
    max_ratio_stiction: float
    """The same, stiction."""

    @classmethod
    def from_record(cls, r: Mapping) -> FrictionCheck:
        keys = ("tau_vis_M", "tau_cou_M", "tau_sti_M", "max_ratio_viscous", "max_ratio_coulomb", "max_ratio_stiction")
        _require(r, ("holds", *keys), "P3")
        return cls(holds=bool(r["holds"]), failure=r.get("failure"), detail=r, **{k: r[k] for k in keys})


    def figures_text(self) -> str:
        return (f"tau_vis,M = {self.tau_vis_M:.4g} N m s/rad, tau_cou,M = {self.tau_cou_M:.4g} N m, "
                f"tau_sti,M = {self.tau_sti_M:.4g} N m")

    def _where(self) -> str:
        return (f"friction exceeds its bound: ratios viscous {self.max_ratio_viscous:.4g}, coulomb "
                f"{self.max_ratio_coulomb:.4g}, stiction {self.max_ratio_stiction:.4g}")


@dataclass(frozen=True)
class SweepPoint:
    """One pose of a sweep towards a singularity."""

    distance: float
    """Distance of the swept joint from its singular value (rad)."""
    condition_J: float
    """cond(J) there (dimensionless)."""
    gx_norm: float
    """‖gx‖ there (N, N m mixed)."""
    MM: float
    """λmax(Mx) there (kg, kg m² mixed)."""


@dataclass(frozen=True)
class SingularityGrowth:
    """How ‖gx‖ and MM behave as one joint approaches a singular value (P4's demonstration)."""

    joint: int
    """The swept joint, 1-based."""
    singular_value: float
    """Its singular value (rad)."""
    sweep: tuple[SweepPoint, ...]
    """From the farthest to the closest distance."""
    gx_grows: bool
    """‖gx‖ at the closest distance exceeds ten times its value at the farthest."""
    MM_grows: bool
    """The same for MM."""
    detail: Mapping[str, Any]
    """The whole record."""

    @classmethod
    def from_record(cls, r: Mapping) -> SingularityGrowth:
        _require(r, ("joint", "singular_value", "sweep", "gx_grows", "MM_grows"), "P4 singularity sweep")
        sweep = tuple(SweepPoint(p["distance"], p["condition_J"], p["gx_norm"], p["MM"]) for p in r["sweep"])
        return cls(joint=r["joint"], singular_value=r["singular_value"], sweep=sweep, gx_grows=r["gx_grows"],
                   MM_grows=r["MM_grows"], detail=r)

    def to_dict(self) -> dict:
        return _merged(self.detail, {"joint": self.joint, "singular_value": self.singular_value,
                                     "gx_grows": self.gx_grows, "MM_grows": self.MM_grows})


@dataclass(frozen=True, kw_only=True)
class GravityCheck(PropertyCheck):
    """P4: gM = max ‖gx‖ over the region (13), claimed only where J is regular."""

    NAME: ClassVar[str] = "P4"
    gM: float
    """max ‖gx(q)‖ over the region (N, N m mixed)."""
    gM_at: JointState
    """Where gM is attained."""
    max_condition_J: float
    """Largest cond(J) over the examined poses (dimensionless)."""
    singularity_growth: Mapping[str, SingularityGrowth]
    """``"wrist_q5_to_0"`` and ``"elbow_q3_to_singular"`` sweeps from the initial pose."""

    @classmethod
    def from_record(cls, r: Mapping) -> GravityCheck:
        _require(r, ("holds", "gM", "gM_at", "max_condition_J", "singularity_growth"), "P4")
        return cls(holds=bool(r["holds"]), failure=r.get("failure"), detail=r, gM=r["gM"],
                   gM_at=JointState.from_record(r["gM_at"]), max_condition_J=r["max_condition_J"],
                   singularity_growth={k: SingularityGrowth.from_record(v) for k, v in r["singularity_growth"].items()})


    def figures_text(self) -> str:
        return f"gM = {self.gM:.5g} (max cond(J) {self.max_condition_J:.4g})"

    def _where(self) -> str:
        return f"gM = {self.gM} at q = {list(self.gM_at.q)}"


PROPERTY_CHECKS: Mapping[str, type[PropertyCheck]] = {c.NAME: c for c in (InertiaCheck, SkewCheck, FrictionCheck,
                                                                          GravityCheck)}


@dataclass(frozen=True)
class RegionSummary:
    """The region the properties are claimed on (see :mod:`ospnn.analysis.region`)."""

    name: str
    """``"default"`` (the trajectory tube), ``"box"`` or a custom name."""
    note: str
    """What the region is, in words."""
    min_abs_q5: float
    """Smallest |q5| in the region (rad): 0 means it reaches the wrist singularity."""
    min_singular_value_J: float
    """Smallest singular value of J over the sampled poses."""
    max_condition_J: float
    """Largest cond(J) over the sampled poses (dimensionless)."""
    detail: Mapping[str, Any]
    """The whole description (bounds, boxes, velocity limits, ...)."""

    @classmethod
    def from_record(cls, r: Mapping) -> RegionSummary:
        _require(r, ("name", "note", "min_abs_q5", "min_singular_value_J", "max_condition_J"), "region")
        return cls(r["name"], r["note"], r["min_abs_q5"], r["min_singular_value_J"], r["max_condition_J"], r)

    def to_dict(self) -> dict:
        return _merged(self.detail, {"name": self.name, "note": self.note, "min_abs_q5": self.min_abs_q5,
                                     "min_singular_value_J": self.min_singular_value_J,
                                     "max_condition_J": self.max_condition_J})


@dataclass(frozen=True)
class FitResidual:
    """How well one network's ideal weights fit the true term over the region."""

    relative_rms: float
    """RMS residual / RMS target (dimensionless)."""
    max_abs: float
    """Largest absolute residual (units of the target)."""
    rank: int
    """Rank of the regression matrix."""


@dataclass(frozen=True)
class FitSummary:
    """One ideal-weight fit of the family and its bounds (estimates: wM from one run)."""

    first_layer: str
    """The fixed first layer: ``"seeded V0"``, ``"V0 x 0.5"``, ``"draw 1"``, ``"normalised draw"``,
    ``"learned V(T)"``, ... (:func:`ospnn.analysis.lyapunov.first_layer_choices`)."""
    ridge: float
    """Relative ridge of the second layer's least squares (dimensionless; 0: plain, minimum-norm)."""
    ZM: float
    """‖Z‖ of the fit (dimensionless)."""
    wM: float
    """Largest ‖w‖ along the run with this fit (N, N m mixed)."""
    br: float
    """b_r (56) (m/s, rad/s mixed)."""
    bZ: float
    """b_Z̃ (57) (dimensionless)."""
    max_relative_rms: float
    """The worst network's RMS residual / RMS target over the fit samples (dimensionless)."""

    _KEYS: ClassVar[tuple[str, ...]] = ("first_layer", "ridge", "ZM", "wM", "br", "bZ", "max_relative_rms")

    @classmethod
    def from_record(cls, r: Mapping) -> FitSummary:
        _require(r, cls._KEYS, "lyapunov fit")
        return cls(**{k: r[k] for k in cls._KEYS})

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self._KEYS}

    def describe(self) -> str:
        return f"first layer {self.first_layer}, relative ridge {self.ridge:g}"


@dataclass(frozen=True)
class ConstructedState:
    """The constructed state with the largest V̇."""

    kind: str
    """``"r"`` (‖r‖ put outside b_r) or ``"Z"`` (‖Z̃‖ put outside b_Z̃)."""
    scale: float
    """‖r‖ / b_r or ‖Z̃‖ / b_Z̃ it was constructed at (dimensionless)."""
    t: float
    """Time (s)."""
    q: tuple[float, ...]
    """Joint positions (rad)."""
    dq: tuple[float, ...]
    """Joint velocities (rad/s)."""
    r_norm: float
    """‖r‖ (m/s, rad/s mixed)."""
    Z_tilde_norm: float
    """‖Z̃‖ (dimensionless)."""
    w_norm: float
    """‖w‖ there (N, N m mixed), against the run's w_M."""
    V: float
    """V (47) there."""
    Vdot: float
    """Exact V̇ (1/s times V's units)."""
    Vdot_r: float
    """Its part d/dt ½ rᵀMx r."""
    Vdot_Z: float
    """Its part d/dt of the weight terms."""
    rhs_55: float
    """The right-hand side of (55) there, with w_M."""

    @classmethod
    def from_record(cls, r: Mapping) -> ConstructedState:
        keys = [f.name for f in dataclasses.fields(cls)]
        _require(r, tuple(keys), "lyapunov constructed state")
        return cls(**{k: _frozen(r[k]) for k in keys})

    def to_dict(self) -> dict:
        return {f.name: _listed(getattr(self, f.name)) for f in dataclasses.fields(self)}


@dataclass(frozen=True)
class ConstructedStateCheck:
    """V̇ of (47) evaluated exactly at constructed states outside the bound set (see
    :func:`ospnn.analysis.lyapunov.check_constructed` for what is computed). Fractions are
    None over an empty set."""

    count: int
    """States constructed."""
    count_outside: int
    """Of them, outside the set {‖r‖ ≤ b_r and ‖Z̃‖ ≤ b_Z̃}: all by construction, except ‖Z̃‖ states
    whose layers are all frozen (they keep their initial weights; the statistics skip them)."""
    count_r_outside: int
    """Constructed with ‖r‖ > b_r."""
    count_Z_outside: int
    """Constructed with ‖Z̃‖ > b_Z̃."""
    fraction_Vdot_negative: float | None
    """Fraction of the outside states with V̇ < 0 (the theorem claims 1)."""
    fraction_Vdot_negative_r_outside: float | None
    """The same, over the ‖r‖ > b_r states."""
    fraction_Vdot_negative_Z_outside: float | None
    """The same, over the ‖Z̃‖ > b_Z̃ states."""
    fraction_w_within_wM: float | None
    """Fraction of the outside states where ‖w‖ ≤ w_M, the theorem's assumption, held."""
    fraction_Vdot_negative_where_w_within_wM: float | None
    """Fraction with V̇ < 0 among those."""
    fraction_within_55: float | None
    """Fraction with V̇ ≤ the right-hand side of (55) (with w_M)."""
    worst_Vdot: float | None
    """The largest V̇ over the outside states."""
    worst: ConstructedState | None
    """Where it is attained."""

    _SCALARS: ClassVar[tuple[str, ...]] = (
        "count", "count_outside", "count_r_outside", "count_Z_outside", "fraction_Vdot_negative",
        "fraction_Vdot_negative_r_outside", "fraction_Vdot_negative_Z_outside", "fraction_w_within_wM",
        "fraction_Vdot_negative_where_w_within_wM", "fraction_within_55", "worst_Vdot")

    @classmethod
    def from_record(cls, r: Mapping) -> ConstructedStateCheck:
        _require(r, (*cls._SCALARS, "worst"), "lyapunov constructed states")
        return cls(**{k: r[k] for k in cls._SCALARS},
                   worst=ConstructedState.from_record(r["worst"]) if r["worst"] is not None else None)

    def to_dict(self) -> dict:
        return {**{k: getattr(self, k) for k in self._SCALARS},
                "worst": self.worst.to_dict() if self.worst is not None else None}


@dataclass(frozen=True, kw_only=True)
class LyapunovFigures:
    """The ultimate bounds (55)-(57) for the tightest of a family of ideal-weight fits, how often
    the run respects them, and V̇ at constructed states outside them (estimates, not certified;
    see :mod:`ospnn.analysis.lyapunov`). r, Z̃ and the bounds are in the paper's mixed units."""

    ZM: float
    """Bound on the ideal weights ‖Z‖ ≤ Z_M (dimensionless), of the chosen (tightest b_r) fit."""
    wM: float
    """Bound on the whole error ‖w‖ ≤ w_M (37), the largest along the run (N, N m mixed)."""
    Kv_m: float
    """Smallest eigenvalue of the NN controller's Kv (N s/m or N m s/rad: mixed)."""
    kappa: float
    """e-modification gain κ (dimensionless)."""
    br: float
    """b_r = (w_M + κ Z_M²/4) / Kv,m (56) (m/s, rad/s mixed), of the chosen fit."""
    bZ: float
    """b_Z̃ = sqrt(w_M/κ + Z_M²/4) + Z_M/2 (57) (dimensionless), of the chosen fit."""
    transient_s: float
    """Seconds excluded from the r and Z̃ fractions (s)."""
    fraction_r_within_br: float | None
    """Fraction of the post-transient samples with ‖r‖ ≤ b_r (None: no such samples)."""
    fraction_Z_within_bZ: float | None
    """The same for ‖Z̃‖ ≤ b_Z̃."""
    fraction_Vdot_negative_outside: float | None
    """Fraction of the run's samples outside the bound set with dV/dt < 0 (central differences
    of the logged V; None when no sample is outside)."""
    fraction_Vdot_negative_all: float | None
    """Fraction of all run samples with dV/dt < 0."""
    samples_outside: int
    """Run samples outside the bound set."""
    max_r_norm_post_transient: float | None
    """Largest ‖r‖ after the transient (m/s, rad/s mixed)."""
    br_over_max_r: float | None
    """b_r / the largest post-transient ‖r‖ (dimensionless): how conservative b_r is (None
    without post-transient samples)."""
    max_Z_tilde_norm: float
    """Largest ‖Z̃‖ along the run (dimensionless)."""
    fraction_run_in_region: float
    """Fraction of the run's samples inside the verification region."""
    fit_residuals: Mapping[str, FitResidual]
    """Per network (M, B, g, f), of the chosen fit."""
    fit: FitSummary
    """The chosen fit: the family's smallest b_r."""
    plain_fit: FitSummary
    """The plain fit: the controller's seeded V0, second layer at the requested ridge (0 by default)."""
    tightest_bZ_fit: FitSummary
    """The family's smallest b_Z̃ (often the same fit)."""
    family: tuple[FitSummary, ...]
    """Every fit tried: each first layer with each ridge."""
    constructed: ConstructedStateCheck
    """V̇ at constructed states outside the bound (JSON key ``constructed_states``)."""
    detail: Mapping[str, Any]
    """The whole record (the fits' descriptions, the run's status, the assumptions)."""

    _KEYS: ClassVar[tuple[str, ...]] = (
        "ZM", "wM", "Kv_m", "kappa", "br", "bZ", "transient_s", "fraction_r_within_br", "fraction_Z_within_bZ",
        "fraction_Vdot_negative_outside", "fraction_Vdot_negative_all", "samples_outside",
        "max_r_norm_post_transient", "br_over_max_r", "max_Z_tilde_norm", "fraction_run_in_region")
    _FITS: ClassVar[tuple[str, ...]] = ("fit", "plain_fit", "tightest_bZ_fit")

    @classmethod
    def from_record(cls, r: Mapping) -> LyapunovFigures:
        _require(r, (*cls._KEYS, *cls._FITS, "fit_residuals", "family", "constructed_states"), "lyapunov")
        fits = {n: FitResidual(v["relative_rms"], v["max_abs"], v["rank"]) for n, v in r["fit_residuals"].items()}
        return cls(**{k: r[k] for k in cls._KEYS}, fit_residuals=fits,
                   **{k: FitSummary.from_record(r[k]) for k in cls._FITS},
                   family=tuple(FitSummary.from_record(f) for f in r["family"]),
                   constructed=ConstructedStateCheck.from_record(r["constructed_states"]), detail=r)

    def to_dict(self) -> dict:
        fits = {n: _merged(self.detail["fit_residuals"].get(n, {}),
                           {"relative_rms": f.relative_rms, "max_abs": f.max_abs, "rank": f.rank})
                for n, f in self.fit_residuals.items()}
        out = _merged(self.detail, {**{k: getattr(self, k) for k in self._KEYS}, "fit_residuals": fits})
        out.update({k: getattr(self, k).to_dict() for k in self._FITS})
        out["family"] = [f.to_dict() for f in self.family]
        out["constructed_states"] = _merged(self.detail.get("constructed_states", {}), self.constructed.to_dict())
        return out


@dataclass(frozen=True)
class FilteredErrorLoop:
    """The filtered-error loop e/r = s / (s² + Λs + Λi) of one axis."""

    lam: float
    """Λ (1/s)."""
    lam_i: float
    """Λi (1/s²)."""
    poles: tuple[tuple[float, float], ...]
    """Poles as (re, im) (rad/s)."""
    centre_rad_s: float
    """Centre frequency of the band pass (rad/s)."""
    band_rad_s: tuple[float, float]
    """Lower and upper −3 dB frequencies (rad/s)."""
    step_peak: float
    """Peak of e for a unit step of r."""
    step_peak_time_s: float
    """When it peaks (s)."""
    detail: Mapping[str, Any]
    """The whole record (gain, bandwidth, settling, ...)."""

    @classmethod
    def from_record(cls, r: Mapping) -> FilteredErrorLoop:
        keys = ("lam", "lam_i", "poles", "centre_rad_s", "band_rad_s", "step_peak", "step_peak_time_s")
        _require(r, keys, "filtered-error loop")
        return cls(*(_frozen(r[k]) for k in keys), detail=r)

    def to_dict(self) -> dict:
        return _merged(self.detail, {"lam": self.lam, "lam_i": self.lam_i, "poles": self.poles,
                                     "centre_rad_s": self.centre_rad_s, "band_rad_s": self.band_rad_s,
                                     "step_peak": self.step_peak, "step_peak_time_s": self.step_peak_time_s})


@dataclass(frozen=True)
class LoopMargins:
    """The per-axis inverse-dynamics loop with gains Kp, Kv: stability and margins."""

    kp: float
    """Kp (1/s²)."""
    kv: float
    """Kv (1/s)."""
    rate_hz: float | None
    """Sampling rate (Hz); None for the continuous loop."""
    delay_steps: int
    """Computation delay (samples)."""
    filter_hz: float | None
    """Cut-off of the velocity filter (Hz); None without one."""
    stable: bool
    """Closed-loop stability."""
    gain_margin_db: float | None
    """Upper gain margin (dB); None when unbounded."""
    phase_margin_deg: float | None
    """Phase margin (deg); None when undefined."""
    detail: Mapping[str, Any]
    """The whole record (poles, crossover, spectral radius, ...)."""

    _KEYS: ClassVar[tuple[str, ...]] = ("kp", "kv", "rate_hz", "delay_steps", "filter_hz", "stable",
                                        "gain_margin_db", "phase_margin_deg")

    @classmethod
    def from_record(cls, r: Mapping) -> LoopMargins:
        _require(r, cls._KEYS, "inverse-dynamics loop")
        return cls(*(r[k] for k in cls._KEYS), detail=r)

    def to_dict(self) -> dict:
        return _merged(self.detail, {k: getattr(self, k) for k in self._KEYS})


@dataclass(frozen=True)
class KvLimits:
    """The largest stable Kv of the sampled ID loop against the control rate and the filter cut-off."""

    family: str
    """The gain family (critically damped, Kp = (Kv/2)²)."""
    delay_steps: int
    """Computation delay (samples)."""
    rate_hz: float
    """The control rate of the cut-off curve (Hz)."""
    vs_rate: tuple[tuple[float, float], ...]
    """(rate (Hz), Kv limit (1/s)) without a filter."""
    vs_cutoff: tuple[tuple[float, float], ...]
    """(cut-off (Hz), Kv limit (1/s)) at ``rate_hz``."""
    no_filter_at_rate: float
    """Kv limit at ``rate_hz`` without a filter (1/s)."""
    detail: Mapping[str, Any]
    """The whole record."""

    @classmethod
    def from_record(cls, r: Mapping) -> KvLimits:
        _require(r, ("family", "delay_steps", "rate_hz", "vs_rate", "vs_cutoff", "no_filter_at_rate"), "Kv limits")
        return cls(r["family"], r["delay_steps"], r["rate_hz"],
                   tuple((p["rate_hz"], p["kv_max"]) for p in r["vs_rate"]),
                   tuple((p["cutoff_hz"], p["kv_max"]) for p in r["vs_cutoff"]), r["no_filter_at_rate"], r)

    def to_dict(self) -> dict:
        return _merged(self.detail, {
            "family": self.family, "delay_steps": self.delay_steps,
            "vs_rate": [{"rate_hz": f, "kv_max": k} for f, k in self.vs_rate],
            "vs_cutoff": [{"cutoff_hz": c, "kv_max": k} for c, k in self.vs_cutoff],
            "no_filter_at_rate": self.no_filter_at_rate, "rate_hz": self.rate_hz})


@dataclass(frozen=True)
class ConfiguredGains:
    """The configuration the linear analyses mark on their curves."""

    rate_hz: float
    """Control rate (Hz)."""
    kv: float
    """Inverse-dynamics Kv (1/s, first axis)."""
    kp: float
    """Inverse-dynamics Kp (1/s², first axis)."""
    filter_hz: float | None
    """The simulation's velocity filter (Hz); None: none."""
    realtime_filter_hz: float | None
    """The real-time scenario's diff-lpf cut-off (Hz)."""

    def to_dict(self) -> dict:
        return {"rate_hz": self.rate_hz, "kv": self.kv, "kp": self.kp, "filter_hz": self.filter_hz,
                "realtime_filter_hz": self.realtime_filter_hz}


ID_LOOPS = ("id_loop_continuous", "id_loop", "id_loop_no_delay")
"""The ID loops every analysis has (continuous, sampled with delay, sampled without)."""


@dataclass(frozen=True)
class LinearAnalysis:
    """The linear analyses: filtered-error loops, the sampled ID loop, the Kv limits."""

    filtered_error: tuple[FilteredErrorLoop, ...]
    """One per distinct (Λ, Λi) of the NN controller."""
    loops: Mapping[str, LoopMargins]
    """:data:`ID_LOOPS`, plus ``"id_loop_realtime_filter"`` when the real-time filter is analysed."""
    kv_limits: KvLimits
    """Kv limit curves."""
    configured: ConfiguredGains
    """The configured values."""
    assumptions: str
    """What the analyses assume, in words."""
    kv_limit_realtime_filter: float | None = None
    """Kv limit with the real-time filter (1/s), when analysed."""

    def to_dict(self) -> dict:
        out: dict[str, Any] = {"filtered_error": [fe.to_dict() for fe in self.filtered_error]}
        out.update({k: self.loops[k].to_dict() for k in ID_LOOPS})
        out.update({"kv_limits": self.kv_limits.to_dict(), "configured": self.configured.to_dict(),
                    "assumptions": self.assumptions})
        if "id_loop_realtime_filter" in self.loops:
            out["id_loop_realtime_filter"] = self.loops["id_loop_realtime_filter"].to_dict()
        if self.kv_limit_realtime_filter is not None:
            out["kv_limit_realtime_filter"] = self.kv_limit_realtime_filter
        return out


@dataclass(frozen=True)
class LyapunovSignals:
    """Time series along the NN run, each of shape (N,), for plots (not part of the JSON)."""

    t: np.ndarray
    """Time (s)."""
    r_norm: np.ndarray
    """‖r‖ (m/s, rad/s mixed)."""
    Z_tilde_norm: np.ndarray
    """‖Z̃‖ = ‖Z − Ẑ‖ with the chosen (tightest b_r) fit's ideal weights (dimensionless)."""
    w_norm: np.ndarray
    """‖w‖ = ‖η − ξ‖ (37)."""
    V: np.ndarray
    """The Lyapunov function (47)."""


@dataclass(frozen=True)
class VerifyResult:
    """Everything ``ospnn verify`` computes; :meth:`to_dict` is its JSON structure."""

    region: RegionSummary
    """The region the properties are claimed on."""
    samples: int
    """Seeded samples of the region."""
    seed: int
    """Sampling seed."""
    optimiser_starts: int
    """IPOPT starts per extreme."""
    properties: Mapping[str, PropertyCheck]
    """``"P1"`` (:class:`InertiaCheck`), ``"P2"`` (:class:`SkewCheck`), ``"P3"``
    (:class:`FrictionCheck`), ``"P4"`` (:class:`GravityCheck`), in that order."""
    lyapunov: LyapunovFigures
    """The Lyapunov bounds and fractions."""
    linear: LinearAnalysis
    """The linear analyses."""
    holds: bool
    """Every property holds."""
    failures: tuple[str, ...]
    """``"<property>: <where it fails>"`` for each failing property."""
    signals: LyapunovSignals | None = None
    """The time series, when asked for (``keep_signals=True``)."""

    def to_dict(self) -> dict:
        return {
            "region": self.region.to_dict(), "samples": self.samples, "seed": self.seed,
            "optimiser_starts": self.optimiser_starts,
            "properties": {name: p.to_dict() for name, p in self.properties.items()},
            "lyapunov": self.lyapunov.to_dict(), "linear": self.linear.to_dict(),
            "holds": self.holds, "failures": list(self.failures),
        }


def verdict(properties: Mapping[str, PropertyCheck]) -> tuple[bool, tuple[str, ...]]:
    """(every property holds, the failures as ``"<name>: <where>"``)."""
    failures = tuple(f"{name}: {p.where()}" for name, p in properties.items() if not p.holds)
    return not failures, failures


# ----------------------------------------------------------------------------- computation


def run_verify(config=None, region: str = "default", samples: int = DEFAULT_SAMPLES, seed: int = 0,
               starts: int = DEFAULT_STARTS, fit_samples: int | None = None, ridge: float = 0.0,
               model=None, scenario=None, run=None, linear_grid: dict | None = None,
               keep_signals: bool = False, constructed: int = lyapunov.DEFAULT_CONSTRUCTED) -> VerifyResult:
    """Verify P1-P4 on ``region``, estimate and check the Lyapunov bounds, run the linear analyses.

    Parameters
    ----------
    config : ospnn.core.config.Config, optional
        Default: ``Config()``.
    region : {"default", "box"}
        The trajectory tube or the joint box (see :mod:`ospnn.analysis.region`).
    samples : int
        Seeded samples of the region for the properties (and, unless ``fit_samples``, the fit).
    starts : int
        IPOPT starts per extreme (0: sampling only).
    ridge : float
        Relative ridge weight of the plain fit (the seeded V0; 0: plain least squares). The
        reported bounds are the tightest of the fit family
        (:func:`ospnn.analysis.lyapunov.analyse`), which includes the plain fit.
    model, scenario, run : optional
        Reuse a loaded model, scenario and an NN run simulated with ``log_state=True``.
    linear_grid : dict, optional
        ``{"rates": [...], "cutoffs_hz": [...]}`` for the Kv-limit curves.
    keep_signals : bool
        Also keep the time series (:class:`LyapunovSignals`, not in the JSON), for plots.
    constructed : int
        States constructed outside the Lyapunov bound where V̇ is evaluated exactly (0: none).

    Returns
    -------
    VerifyResult
    """
    from ospnn.core.config import Config, with_scenario
    from ospnn.sim.compiled import simulate
    from ospnn.sim.scenario import make_scenario
    from ospnn.symbolic import load_model

    config = config or Config()
    if samples < 10:
        raise RegionError(f"samples must be at least 10, got {samples}")
    model = model or load_model(config=config)
    scenario = scenario or make_scenario(model, config)
    reg = make_region(region, model, scenario, config)
    q, dq, idx = reg.sample(samples, seed)

    props = {
        "P1": properties.check_p1(model, reg, q, idx, starts),
        "P2": properties.check_p2(model, reg, q, dq, idx, min(starts, 1)),
        "P3": properties.check_p3(model, reg, dq),
        "P4": properties.check_p4(model, reg, q, idx, starts),
    }
    props["P4"]["singularity_growth"] = properties.gravity_growth(model, scenario.q0)

    # --- Lyapunov bounds over a family of fits, and V̇ at constructed states (see ospnn.analysis.lyapunov)
    if fit_samples and fit_samples != samples:
        qf, dqf, _ = reg.sample(fit_samples, seed + 1)
    else:
        qf, dqf = q, dq
    if run is None:
        run = simulate(model, scenario, config, "nn", log_state=True)
    lyap, signals, _ = lyapunov.analyse(model, scenario, config, reg, run, qf, dqf, ridge=ridge,
                                        constructed=constructed, seed=seed + 2)
    lyap.update({
        "fit_samples": int(len(qf)),
        "run_status": run.status, "run_duration_s": float(run.t[-1]),
        "fraction_run_in_region": float(np.mean(reg.contains(run.q, run.dq))),
        "assumption": ("ZM and wM are estimates from one fit family and one simulated run, not certified bounds; "
                       "wM = max ||eta - xi|| along the whole run with the fitted ideal weights; the reported fit "
                       "is the family's smallest br; V_dot at the constructed states is exact for the "
                       "continuous-time closed loop"),
    })

    # --- linear analyses
    cfg_nn = config.controllers.nn
    cfg_id = config.controllers.id
    rate = float(config.simulation.control_rate)
    grid = linear_grid or {}
    realtime = with_scenario(config, "realtime").sensing  # the filter of the real-time setting
    realtime_cutoff, order = float(realtime.lpf_cutoff_hz), int(realtime.lpf_order)
    lin = {
        "filtered_error": [linear.filtered_error_loop(l, li) for l, li in sorted(set(zip(cfg_nn.lam, cfg_nn.lam_i)))],
        "id_loop_continuous": linear.id_loop(cfg_id.kp[0], cfg_id.kv[0], None),
        "id_loop": linear.id_loop(cfg_id.kp[0], cfg_id.kv[0], rate, LINEAR_DELAY_STEPS),
        "id_loop_no_delay": linear.id_loop(cfg_id.kp[0], cfg_id.kv[0], rate, 0),
        "kv_limits": linear.kv_limits(rate=rate, delay_steps=LINEAR_DELAY_STEPS, filter_order=order,
                                      **({"rates": grid["rates"]} if "rates" in grid else {}),
                                      **({"cutoffs_hz": grid["cutoffs_hz"]} if "cutoffs_hz" in grid else {})),
        "configured": {"rate_hz": rate, "kv": float(cfg_id.kv[0]), "kp": float(cfg_id.kp[0]),
                       "filter_hz": None, "realtime_filter_hz": realtime_cutoff},
        "assumptions": ("per-axis unit double integrator (exact-model ID), ZOH, one-step computation delay, "
                        f"velocity by backward difference through the order-{order} Tustin Butterworth of the diff-lpf estimator; Kv limit for the critically damped family "
                        "Kp = (Kv/2)^2; the simulation default has no filter"),
    }
    if realtime_cutoff is not None and realtime_cutoff < rate / 2:
        lin["id_loop_realtime_filter"] = linear.id_loop(cfg_id.kp[0], cfg_id.kv[0], rate, LINEAR_DELAY_STEPS,
                                                        realtime_cutoff, order)
        lin["kv_limit_realtime_filter"] = linear.kv_limit(rate, LINEAR_DELAY_STEPS, realtime_cutoff,
                                                          filter_order=order)
    props = {name: PROPERTY_CHECKS[name].from_record(record) for name, record in props.items()}
    holds, failures = verdict(props)
    linear_part = LinearAnalysis(
        filtered_error=tuple(FilteredErrorLoop.from_record(fe) for fe in lin["filtered_error"]),
        loops={k: LoopMargins.from_record(lin[k]) for k in (*ID_LOOPS, "id_loop_realtime_filter") if k in lin},
        kv_limits=KvLimits.from_record(lin["kv_limits"]),
        configured=ConfiguredGains(**lin["configured"]),
        assumptions=lin["assumptions"],
        kv_limit_realtime_filter=lin.get("kv_limit_realtime_filter"),
    )
    return VerifyResult(
        region=RegionSummary.from_record(reg.describe(model, min(samples, 2000), seed)),
        samples=int(samples), seed=int(seed), optimiser_starts=int(starts),
        properties=props, lyapunov=LyapunovFigures.from_record(lyap), linear=linear_part,
        holds=holds, failures=failures,
        signals=LyapunovSignals(**{k: signals[k] for k in ("t", "r_norm", "Z_tilde_norm", "w_norm", "V")})
        if keep_signals else None,
    )


# ----------------------------------------------------------------------------- output


def _num(x, fmt=".4g") -> str:
    if x is None:
        return "n/a"
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    return format(x, fmt)


def format_verify(result: VerifyResult) -> str:
    """A readable table of :func:`run_verify`'s result."""
    p, ly, li = result.properties, result.lyapunov, result.linear
    reg = result.region
    out = io.StringIO()
    w = out.write
    w(f"region '{reg.name}': {reg.note}\n")
    w(f"  min |q5| = {reg.min_abs_q5:.4g} rad, min singular value of J = {reg.min_singular_value_J:.4g}, "
      f"max cond(J) = {reg.max_condition_J:.4g}; {result.samples} samples, seed {result.seed}, "
      f"{result.optimiser_starts} optimiser starts\n\n")
    w(f"{'property':<10}{'holds':<7}figures\n")
    for name, check in p.items():
        w(f"{name:<10}{str(check.holds):<7}{check.figures_text()}\n")
    gravity = p["P4"]  # its sweeps towards the singularities, under its line (the last)
    for key, label in (("wrist_q5_to_0", "q5 -> 0"), ("elbow_q3_to_singular", "elbow")):
        s = gravity.singularity_growth[key].sweep
        w(f"{'':<17}{label}: ||gx|| {s[0].gx_norm:.4g} -> {s[-1].gx_norm:.4g}, MM {s[0].MM:.4g} -> "
          f"{s[-1].MM:.4g} for distance {s[0].distance:g} -> {s[-1].distance:g} rad\n")
    w("\nLyapunov bounds (estimates, not certified)\n")
    w(_lyapunov_text(ly))
    w("\nLinear analyses\n")
    for fe in li.filtered_error:
        w(f"  e/r = s/(s^2 + {fe.lam:g} s + {fe.lam_i:g}): poles {_poles(fe.poles)}, centre "
          f"{fe.centre_rad_s:.4g} rad/s, -3 dB band {fe.band_rad_s[0]:.4g}-{fe.band_rad_s[1]:.4g} rad/s, "
          f"step peak {fe.step_peak:.4g} at {fe.step_peak_time_s:.4g} s\n")
    for key in ("id_loop_continuous", "id_loop_no_delay", "id_loop", "id_loop_realtime_filter"):
        if key in li.loops:
            d = li.loops[key]
            w(f"  {key}: Kp {d.kp:g}, Kv {d.kv:g}, rate {d.rate_hz}, delay {d.delay_steps}, "
              f"filter {d.filter_hz}: stable {d.stable}, GM {_num(d.gain_margin_db)} dB, "
              f"PM {_num(d.phase_margin_deg)} deg\n")
    kl, conf = li.kv_limits, li.configured
    w(f"  Kv limit ({kl.family}, delay {kl.delay_steps}):\n")
    w("    rate (Hz): " + ", ".join(f"{rate:g}: {_num(kv)}" + (" *" if rate == conf.rate_hz else "")
                                   for rate, kv in kl.vs_rate) + "\n")
    w(f"    filter cutoff (Hz) at {kl.rate_hz:g} Hz: " + ", ".join(
        f"{cut:g}: {_num(kv)}" + (" (realtime)" if cut == conf.realtime_filter_hz else "")
        for cut, kv in kl.vs_cutoff) + f", none: {_num(kl.no_filter_at_rate)} *\n")
    w(f"    (* configured: rate {conf.rate_hz:g} Hz, no filter; ID Kv = {conf.kv:g})\n")
    w("\nverdict: " + ("every property holds on the region" if result.holds else
                       "FAILED: " + "; ".join(result.failures)) + "\n")
    return out.getvalue()


def _lyapunov_text(ly: LyapunovFigures) -> str:
    """The Lyapunov lines of :func:`format_verify`."""
    res = ", ".join(f"{k} {v.relative_rms:.3g}" for k, v in ly.fit_residuals.items())
    pf, zf, c = ly.plain_fit, ly.tightest_bZ_fit, ly.constructed
    lines = [
        f"  tightest br of {len(ly.family)} fits: {ly.fit.describe()} (relative residuals: {res})",
        f"  ZM = {ly.ZM:.5g}, wM = {ly.wM:.5g}, Kv,m = {ly.Kv_m:g}, kappa = {ly.kappa:g}: br = {ly.br:.5g}, "
        f"bZ = {ly.bZ:.5g}",
        f"  plain fit ({pf.describe()}): ZM = {pf.ZM:.5g}, wM = {pf.wM:.5g}, br = {pf.br:.5g}, bZ = {pf.bZ:.5g}; "
        f"smallest bZ {zf.bZ:.5g} ({zf.describe()})",
        f"  br / max ||r|| after {ly.transient_s:g} s = {_num(ly.br_over_max_r)} (max ||r|| "
        f"{_num(ly.max_r_norm_post_transient)}); max ||Z~|| = {ly.max_Z_tilde_norm:.5g}",
        f"  run: fraction of time ||r|| <= br: {_num(ly.fraction_r_within_br)}, ||Z~|| <= bZ: "
        f"{_num(ly.fraction_Z_within_bZ)}, dV/dt < 0 outside the set: {_num(ly.fraction_Vdot_negative_outside)} "
        f"({ly.samples_outside} samples outside; dV/dt < 0 overall {_num(ly.fraction_Vdot_negative_all)}); "
        f"in region {_num(ly.fraction_run_in_region)} of the time",
        f"  constructed states outside the bound, exact V_dot: {c.count_outside} ({c.count_r_outside} with "
        f"||r|| > br, {c.count_Z_outside} with ||Z~|| > bZ): V_dot < 0 in {_num(c.fraction_Vdot_negative)} "
        f"(r: {_num(c.fraction_Vdot_negative_r_outside)}, Z~: {_num(c.fraction_Vdot_negative_Z_outside)}); "
        f"(55) holds in {_num(c.fraction_within_55)}; ||w|| <= wM in {_num(c.fraction_w_within_wM)} "
        f"(V_dot < 0 in {_num(c.fraction_Vdot_negative_where_w_within_wM)} of those)",
    ]
    if c.worst is not None:
        b = c.worst
        lines.append(f"  worst V_dot = {b.Vdot:.5g} (V = {b.V:.5g}; {b.kind} outside x {b.scale:.3g}, t = {b.t:.4g} s, "
                     f"||r|| = {b.r_norm:.4g}, ||Z~|| = {b.Z_tilde_norm:.4g}, ||w|| = {b.w_norm:.4g})")
    return "".join(line + "\n" for line in lines)


def _poles(poles) -> str:
    return ", ".join(f"{re:.4g}{im:+.4g}j" for re, im in poles)


def write_plots(result: VerifyResult, out_dir) -> list[Path]:
    """PNG figures: ‖r(t)‖ vs br, ‖Z̃(t)‖ vs bZ̃ (needs ``keep_signals=True``), Kv limit vs cutoff.

    Files are written atomically; returns their paths.
    """
    out_dir = Path(out_dir)
    written = []

    def save(fig, name):
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=120)
        path = out_dir / name
        write_atomic(path, buf.getvalue())
        written.append(path)

    ly = result.lyapunov
    sig = result.signals
    if sig is not None:
        for series, bound, label, name in ((sig.r_norm, ly.br, "||r(t)||", "r_vs_br.png"),
                                           (sig.Z_tilde_norm, ly.bZ, "||Z~(t)||", "Ztilde_vs_bZ.png")):
            fig = Figure(figsize=(6, 3.2))
            ax = fig.subplots()
            ax.semilogy(sig.t, np.maximum(series, 1e-12), lw=0.8, label=label)
            ax.axhline(bound, color="r", ls="--", label=f"bound {bound:.3g}")
            ax.axvline(ly.transient_s, color="0.6", ls=":", label="end of transient")
            ax.set_xlabel("time (s)")
            ax.set_ylabel(label + " (mixed units)")
            ax.legend(fontsize=8)
            fig.tight_layout()
            save(fig, name)
    kl, conf = result.linear.kv_limits, result.linear.configured
    fig = Figure(figsize=(6, 3.2))
    ax = fig.subplots()
    ax.semilogx([c for c, _ in kl.vs_cutoff], [k for _, k in kl.vs_cutoff], "o-",
                label=f"Kv limit at {kl.rate_hz:g} Hz, delay {kl.delay_steps}")
    ax.axhline(kl.no_filter_at_rate, color="g", ls="--", label=f"no filter: {kl.no_filter_at_rate:.4g}")
    ax.axhline(conf.kv, color="r", ls=":", label=f"configured ID Kv = {conf.kv:g}")
    if conf.realtime_filter_hz:
        ax.axvline(conf.realtime_filter_hz, color="0.5", ls=":", label=f"realtime filter {conf.realtime_filter_hz:g} Hz")
    ax.set_xlabel("velocity filter cutoff (Hz)")
    ax.set_ylabel("largest stable Kv (1/s)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    save(fig, "kv_limit_vs_cutoff.png")
    return written


def _plain(obj):
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    return obj


def to_json(result: VerifyResult) -> str:
    """JSON text of a :func:`run_verify` result (infinities as "inf", signals dropped)."""
    return json.dumps(_plain(result.to_dict()), indent=2)
