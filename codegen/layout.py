"""Structure and parameters of the generated loop: what is compiled in, what is an input.

The generated C is fixed by the loop's STRUCTURE alone (:class:`LoopStructure`); every number
a study varies is a PARAMETER, an input of the generated Functions, so one compiled loop
serves every gain, trajectory, seed and set of inertial parameters of a structure.

STRUCTURE (compile time; a change generates and compiles another loop):

* the robot's kinematic structure and end-effector frame (the URDF's joints and placements;
  ``fk``, ``J``, ``J̇`` and the pose error are built from them);
* the controller kind (``id``, ``pdg``, ``nn``, ``zero``) and, for ``nn``, the hidden sizes
  of the four networks and the friction network's input (``friction_input``);
* the estimator kind (``ideal``, ``diff-lpf``, ``kalman``, ``model-observer``) and, for
  ``diff-lpf``, the Butterworth order;
* the form of the friction model: enabled or not, and the sign as ``tanh`` (smoothing
  velocity > 0) or exact (= 0);
* whether the trajectory's ramp time is zero (the ramp's quintic is then left out).

PARAMETERS (run time; one vector per Function, laid out by a :class:`ParameterLayout`):

* every gain: Kp, Kv of inverse dynamics and of PD + gravity; Kv, Λ, Λi, F, G, κ of the NN;
* the trajectory: centre, radius, period, ramp time, the plane as two orthonormal base
  vectors a, b, the desired orientation R_d (in ``ctrl`` and ``observe``);
* the control period T (the NN's Euler step, the estimators' period) and the plant's RK4 step
  h = T / substeps;
* the sensing design: Butterworth coefficients (A, B, C, D of the Tustin-discretised filter,
  computed in Python for the configured order and cut-off), the Kalman transition matrix and
  per-joint gains, the observer gain;
* the friction values (viscous, Coulomb ±, stiction ±, Stribeck decay, smoothing velocity);
* the robot's dynamic parameters π (10 per body in Pinocchio's order, then the armature):
  π_plant for the plant, π_model for inverse dynamics, PD + gravity's g(q) and the
  model-based observer.

Run-time values that never were compiled in travel in the loop's params struct
(:mod:`ospnn.sim.interface`): encoder resolution, noise, delay, substeps, limits; the NN's
initial weights are its initial state s0.

A Function with parameters takes one more last input ``p`` (``ctrl(q, dq, t, s, p)``,
``est(q_meas, dq_true, tau, s, p)``, ``plant_step(q, dq, tau, p)``, ``observe(q, t, p)``).
:class:`ParametricFunction` pairs it with its layout and gives the two bound forms: the
numeric Function of one design (:meth:`ParametricFunction.bind`, the parameter input
removed) and the "baked" one (:meth:`ParametricFunction.baked`, the same signature with the
values folded in as constants by CasADi, the input unused), the fastest form for a fixed
design and the reference for the cost of parameters.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ospnn.core.config import Config, ConfigError
from ospnn.core.results import Result, to_data
from ospnn.symbolic.model import SymbolicModel

FUNCTION_OPTIONS = {"cse": True}
"""Options of every generated loop Function. Common-subexpression elimination merges the
repeated evaluations of one expression (the four RK4 stages each rebuilding the bodies'
inertias from π, Mx, Bx and gx sharing J⁻¹): identical operations on identical operands, so
the values are the same, in fewer instructions (the plant step 11481 -> 10050, inverse
dynamics 13493 -> 9815 for the PUMA 560)."""


@dataclass(frozen=True)
class Entry:
    """One named block of a parameter vector: a matrix stored column-major.

    ``shape`` is (rows, columns); a vector is (size, 1), a scalar (1, 1).
    """

    name: str
    shape: tuple[int, int]
    unit: str = ""
    doc: str = ""

    @property
    def size(self) -> int:
        """Numbers in the entry (rows × columns)."""
        return self.shape[0] * self.shape[1]


@dataclass(frozen=True)
class ParameterLayout:
    """Where each named parameter sits in one Function's parameter vector ``p``.

    Entries follow each other in order, each ``shape[0] * shape[1]`` numbers, column-major
    (CasADi's order): :meth:`slices` is ``name -> slice`` and covers ``[0, size)`` exactly once.
    """

    function: str
    """Name of the Function the vector belongs to (``ctrl``, ``est``, ``plant_step``, ``observe``)."""
    entries: tuple[Entry, ...]

    def __post_init__(self):
        names = [e.name for e in self.entries]
        if len(set(names)) != len(names):
            raise ValueError(f"{self.function} parameter layout repeats a name: {names}")
        for e in self.entries:
            if len(e.shape) != 2 or min(e.shape) < 1:
                raise ValueError(f"{self.function} parameter {e.name!r}: shape {e.shape} must be two positive ints")

    @property
    def names(self) -> tuple[str, ...]:
        """The entries' names, in layout order."""
        return tuple(e.name for e in self.entries)

    @property
    def size(self) -> int:
        """Numbers in the vector."""
        return sum(e.size for e in self.entries)

    def slices(self) -> dict[str, slice]:
        """``{name: slice}`` of every entry, in order."""
        out, offset = {}, 0
        for e in self.entries:
            out[e.name] = slice(offset, offset + e.size)
            offset += e.size
        return out

    def symbols(self) -> tuple[ca.SX, dict[str, ca.SX]]:
        """The symbolic vector ``p`` (size x 1) and each entry as an SX of its shape."""
        p = ca.SX.sym("p", self.size)
        views = {e.name: ca.reshape(p[s], *e.shape) for e, s in zip(self.entries, self.slices().values())}
        return p, views

    def pack(self, values: Mapping[str, object]) -> np.ndarray:
        """The vector from ``{name: value}``: every entry exactly once, each of its shape, finite.

        A scalar entry takes a number; a vector entry (n, 1) a sequence of n numbers; a matrix
        entry an array of its shape (stored column-major).

        Raises
        ------
        ValueError
            Naming the Function and the entry that is missing, unknown, misshapen or not finite.
        """
        missing = [n for n in self.names if n not in values]
        unknown = [n for n in values if n not in self.names]
        if missing or unknown:
            raise ValueError(f"{self.function} parameters: missing {missing}, unknown {unknown} "
                             f"(layout: {', '.join(self.names) or 'none'})")
        out = np.zeros(self.size)
        for e, s in zip(self.entries, self.slices().values()):
            v = np.asarray(values[e.name], dtype=float)
            if v.size != e.size or (v.ndim == 2 and v.shape != e.shape) or v.ndim > 2:
                raise ValueError(f"{self.function} parameter {e.name!r} needs shape {e.shape}, got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"{self.function} parameter {e.name!r} is not finite: {v!r}")
            out[s] = v.reshape(e.shape).ravel(order="F")
        return out

    def unpack(self, p) -> dict[str, np.ndarray]:
        """``{name: array of the entry's shape}`` from a vector (the inverse of :meth:`pack`)."""
        p = np.asarray(p, dtype=float).ravel()
        if p.size != self.size:
            raise ValueError(f"{self.function} parameter vector has {p.size} numbers, the layout {self.size}")
        return {e.name: p[s].reshape(e.shape, order="F") for e, s in zip(self.entries, self.slices().values())}

    def to_dict(self) -> dict:
        """The layout as documentation: ``{"function", "size", "entries": [{name, offset, size, shape,
        unit, doc}]}``, JSON-ready (each entry with where it starts)."""
        return to_data({"function": self.function, "size": self.size,
                        "entries": [{"name": e.name, "offset": s.start, "size": e.size, "shape": e.shape,
                                     "unit": e.unit, "doc": e.doc}
                                    for e, s in zip(self.entries, self.slices().values())]})


@dataclass(frozen=True)
class ParametricFunction:
    """A CasADi Function whose last input is its parameter vector, and that vector's layout."""

    function: ca.Function
    layout: ParameterLayout

    def __post_init__(self):
        f = self.function
        if f.n_in() < 1 or f.name_in(f.n_in() - 1) != "p" or f.numel_in(f.n_in() - 1) != self.layout.size:
            raise ValueError(f"{f.name()}: the last input must be 'p' with {self.layout.size} numbers "
                             f"(layout {self.layout.function}), got {f.name_in()} of sizes "
                             f"{[f.numel_in(i) for i in range(f.n_in())]}")

    def _inputs(self):
        f = self.function
        return [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in() - 1)]

    def bind(self, p) -> ca.Function:
        """The numeric Function of one design: the same inputs without ``p``, ``p``'s values inside."""
        f = self.function
        args = self._inputs()
        return ca.Function(f.name(), args, f.call([*args, ca.DM(np.asarray(p, dtype=float))]),
                           f.name_in()[:-1], f.name_out(), FUNCTION_OPTIONS)

    def baked(self, p) -> ca.Function:
        """The same signature with ``p``'s values folded in as constants; the ``p`` input is unused."""
        f = self.function
        args = self._inputs()
        unused = ca.SX.sym("p", self.layout.size)
        return ca.Function(f.name(), [*args, unused], f.call([*args, ca.DM(np.asarray(p, dtype=float))]),
                           f.name_in(), f.name_out(), FUNCTION_OPTIONS)


def dynamic_parameter_count(model: SymbolicModel) -> int:
    """Size of π (10 per body, then the armature, nv numbers): the last input of ``aba_p``."""
    f = model.functions["aba_p"]
    return int(f.numel_in(f.n_in() - 1))


def scalar(name: str, unit: str = "", doc: str = "") -> Entry:
    """An entry of one number (``unit`` and ``doc`` as in :class:`Entry`)."""
    return Entry(name, (1, 1), unit, doc)


def vector(name: str, n: int, unit: str = "", doc: str = "") -> Entry:
    """An entry of ``n`` numbers, a column (``unit`` and ``doc`` as in :class:`Entry`)."""
    return Entry(name, (n, 1), unit, doc)


@dataclass(frozen=True)
class LoopStructure(Result):
    """What fixes a loop's generated C, for a given robot (see the module docstring).

    Fields that do not apply to the chosen kinds take their neutral value (``lpf_order`` 0
    unless the estimator is ``diff-lpf``, ``hidden`` and ``friction_input`` empty unless the
    controller is ``nn``),
    so two configurations that generate the same C have equal structures.
    """

    controller: str
    estimator: str
    lpf_order: int
    hidden: tuple[int, ...]
    friction_input: str
    """The NN's friction-network input (``position-velocity`` or ``velocity``); empty unless ``nn``."""
    friction: bool
    """Friction in the plant."""
    exact_sign: bool
    """sgn is the exact sign (smoothing velocity 0), not tanh; False without friction."""
    ramped: bool
    """The trajectory's angular speed ramps up (ramp time > 0)."""

    @classmethod
    def of(cls, config: Config, controller: str) -> LoopStructure:
        """The structure of ``controller``'s loop under ``config``."""
        if controller not in ("id", "pdg", "nn", "zero"):
            raise ConfigError(f"unknown controller {controller!r} (known: id, pdg, nn, zero)")
        sensing, friction = config.sensing, config.friction
        return cls(
            controller=controller,
            estimator=sensing.estimator,
            lpf_order=sensing.lpf_order if sensing.estimator == "diff-lpf" else 0,
            hidden=tuple(config.controllers.nn.hidden) if controller == "nn" else (),
            friction_input=config.controllers.nn.friction_input if controller == "nn" else "",
            friction=friction.enabled,
            exact_sign=friction.enabled and friction.sign_smoothing_velocity == 0,
            ramped=config.trajectory.ramp_time != 0,
        )

