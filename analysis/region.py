"""Regions of joint states (q, q̇) over which the properties P1-P4 are claimed.

Two kinds:

``tube`` (the default)
    The joint-space tube swept by the default trajectory: every configuration within
    ``margin`` (rad, per joint, max-norm) of one of the circle's inverse-kinematics points
    ``scenario.path_q``; velocities in the box |q̇ᵢ| ≤ dq_max,ᵢ with
    dq_max = ``velocity_factor`` × (largest |q̇ᵢ| along the circle at full speed) +
    ``velocity_floor``. The path velocity is q̇ = (dq/dφ)(2π/period), dq/dφ by central
    differences of ``path_q``. Defaults: margin 0.1 rad, factor 2, floor 0.1 rad/s.
``box``
    A box in joint space around the circle's centre configuration qn (default half-width
    0.3 rad on every joint, |q̇ᵢ| ≤ 1 rad/s), so 0.485 ≤ q5 ≤ 1.085 rad: away from the wrist
    singularity q5 = 0. Its smallest |q5| and the smallest singular value of J found by
    sampling are reported in :meth:`Region.describe`.

``box`` regions with other bounds (e.g. one touching q5 = 0) are built with :func:`box_region`.
Sampling is seeded; the same seed gives the same states.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ospnn.analysis.evaluate import jacobian_singular_values
from ospnn.core.errors import OspnnError
from ospnn.core.results import Result, json_field

TUBE_MARGIN = 0.1
VELOCITY_FACTOR = 2.0
VELOCITY_FLOOR = 0.1
BOX_HALF_WIDTH = 0.3
BOX_VELOCITY = 1.0


class RegionError(OspnnError, ValueError):
    """A region is empty or malformed (unknown name, inverted bounds, ...)."""


@dataclass(frozen=True)
class RegionBounds(Result):
    """A region's bounds as sampled for its summary (the appendix prints them)."""

    boxes: int
    """Position boxes of the region (the tube's path points, or 1)."""
    q_lower: tuple[float, ...]
    """Lowest position over the boxes, per joint (rad)."""
    q_upper: tuple[float, ...]
    """Highest position over the boxes, per joint (rad)."""
    half_width: tuple[float, ...]
    """Half-width of every box, per joint (rad)."""
    dq_max: tuple[float, ...]
    """Velocity bound per joint (rad/s)."""
    min_singular_value_J_at: tuple[float, ...]
    """The sampled pose with the smallest singular value of J (rad)."""
    samples_for_J: int
    """Poses sampled for the figures of J."""


@dataclass(frozen=True)
class RegionSummary(Result):
    """The region the properties are claimed on (:meth:`Region.describe`)."""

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
    bounds: RegionBounds = json_field(flatten=True)


@dataclass(frozen=True)
class Region:
    """A set of joint states: positions in a union of boxes, velocities in one box.

    Attributes
    ----------
    name : str
        ``"default"`` (the trajectory tube), ``"box"`` or a caller's label.
    centres : ndarray, shape (P, n)
        Box centres (rad): the path points of a tube, the single centre of a box.
    half_width : ndarray, shape (n,)
        Half-width of every position box (rad).
    dq_max : ndarray, shape (n,)
        Velocity bound |q̇ᵢ| ≤ dq_max,ᵢ (rad/s).
    lower, upper : ndarray, shape (n,)
        Joint limits (rad); every box is clipped to them.
    note : str
        How the region was built, in words.
    """

    name: str
    centres: np.ndarray
    half_width: np.ndarray
    dq_max: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    note: str

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.centres.shape[1]

    def box(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """Position bounds (lo, hi) (rad) of box ``index``, clipped to the joint limits."""
        c = self.centres[index]
        return np.maximum(c - self.half_width, self.lower), np.minimum(c + self.half_width, self.upper)

    def sample(self, count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Seeded uniform samples of the region.

        Returns
        -------
        q : ndarray, shape (count, n) (rad)
        dq : ndarray, shape (count, n) (rad/s)
        box_index : ndarray of int, shape (count,)
            Which box each configuration was drawn from (its local box for the optimiser).
        """
        rng = np.random.default_rng(seed)
        idx = rng.integers(0, len(self.centres), count)
        lo = np.maximum(self.centres[idx] - self.half_width, self.lower)
        hi = np.minimum(self.centres[idx] + self.half_width, self.upper)
        q = lo + (hi - lo) * rng.random((count, self.n))
        dq = self.dq_max * (2 * rng.random((count, self.n)) - 1)
        return q, dq, idx

    def contains(self, q: np.ndarray, dq: np.ndarray | None = None) -> np.ndarray:
        """Boolean mask, shape (N,): which states (q (N, n), dq (N, n)) lie in the region."""
        q = np.atleast_2d(q)
        inside = np.zeros(len(q), dtype=bool)
        for start in range(0, len(self.centres), 64):
            c = self.centres[start:start + 64]
            d = np.abs(q[:, None, :] - c[None, :, :]) <= self.half_width + 1e-12
            inside |= d.all(axis=2).any(axis=1)
        inside &= np.all((q >= self.lower - 1e-12) & (q <= self.upper + 1e-12), axis=1)
        if dq is not None:
            inside &= np.all(np.abs(np.atleast_2d(dq)) <= self.dq_max + 1e-12, axis=1)
        return inside

    def describe(self, model, samples: int = 2000, seed: int = 0) -> RegionSummary:
        """The region's summary: bounds, smallest |q5| and smallest singular value of J (sampled)."""
        q, _, _ = self.sample(samples, seed)
        sv = jacobian_singular_values(model, q)
        lo = np.min([self.box(i)[0] for i in range(len(self.centres))], axis=0)
        hi = np.max([self.box(i)[1] for i in range(len(self.centres))], axis=0)
        q5_lo, q5_hi = lo[4], hi[4]
        min_abs_q5 = 0.0 if q5_lo <= 0 <= q5_hi else float(min(abs(q5_lo), abs(q5_hi)))
        k = int(np.argmin(sv[:, -1]))
        return RegionSummary(
            name=self.name, note=self.note, min_abs_q5=min_abs_q5, min_singular_value_J=float(sv[k, -1]),
            max_condition_J=float(np.max(sv[:, 0] / np.maximum(sv[:, -1], 1e-300))),
            bounds=RegionBounds(boxes=int(len(self.centres)), q_lower=tuple(lo.tolist()), q_upper=tuple(hi.tolist()),
                                half_width=tuple(self.half_width.tolist()), dq_max=tuple(self.dq_max.tolist()),
                                min_singular_value_J_at=tuple(q[k].tolist()), samples_for_J=int(samples)),
        )


def path_velocity(path_q: np.ndarray, period: float) -> np.ndarray:
    """Joint velocity along the circle at full speed (rad/s), shape (P, n).

    ``path_q`` holds P points over one revolution, the last equal to the first.
    """
    step = 2 * np.pi / (len(path_q) - 1)
    closed = np.vstack([path_q[-2], path_q, path_q[1]])
    return (closed[2:] - closed[:-2]) / (2 * step) * (2 * np.pi / period)


def tube_region(model, scenario, config, margin: float = TUBE_MARGIN,
                velocity_factor: float = VELOCITY_FACTOR, velocity_floor: float = VELOCITY_FLOOR,
                name: str = "default") -> Region:
    """The tube swept by the trajectory (see the module docstring for the exact definition)."""
    d = model.description
    dq_path = path_velocity(scenario.path_q, config.trajectory.period)
    dq_max = velocity_factor * np.abs(dq_path).max(axis=0) + velocity_floor
    return Region(
        name=name, centres=np.asarray(scenario.path_q, dtype=float),
        half_width=np.full(model.nv, float(margin)), dq_max=dq_max,
        lower=d.lower.copy(), upper=d.upper.copy(),
        note=(f"tube of +-{margin:g} rad (per joint) around the {len(scenario.path_q)} IK points of the "
              f"default circle; |dq_i| <= {velocity_factor:g} x max path velocity + {velocity_floor:g} rad/s"),
    )


def box_region(model, lower, upper, dq_max, name: str = "box", note: str = "") -> Region:
    """A single joint-space box [lower, upper] (rad) with |q̇ᵢ| ≤ dq_max,ᵢ (rad/s)."""
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    if lower.shape != (model.nv,) or upper.shape != (model.nv,) or np.any(upper < lower):
        raise RegionError(f"box region needs lower <= upper with {model.nv} values each")
    d = model.description
    return Region(
        name=name, centres=((lower + upper) / 2)[None, :], half_width=(upper - lower) / 2,
        dq_max=np.broadcast_to(np.asarray(dq_max, dtype=float), (model.nv,)).copy(),
        lower=d.lower.copy(), upper=d.upper.copy(),
        note=note or f"joint box [{np.round(lower, 3).tolist()}, {np.round(upper, 3).tolist()}] rad",
    )


def default_box(model, config, half_width: float = BOX_HALF_WIDTH, dq_max: float = BOX_VELOCITY) -> Region:
    """qn ± ``half_width`` on every joint, |q̇ᵢ| ≤ ``dq_max``: away from the wrist singularity."""
    qn = np.asarray(config.trajectory.centre_configuration, dtype=float)
    return box_region(
        model, qn - half_width, qn + half_width, dq_max, name="box",
        note=(f"joint box qn +- {half_width:g} rad, |dq_i| <= {dq_max:g} rad/s "
              f"(q5 in [{qn[4] - half_width:.3f}, {qn[4] + half_width:.3f}] rad, away from q5 = 0)"),
    )


def make_region(name: str, model, scenario, config) -> Region:
    """The named region: ``"default"`` (the trajectory tube) or ``"box"``."""
    if name == "default":
        return tube_region(model, scenario, config)
    if name == "box":
        return default_box(model, config)
    raise RegionError(f"unknown region {name!r} (known: default, box)")
