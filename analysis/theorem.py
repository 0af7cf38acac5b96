"""The theorem tested where it can fail: w_M over the region, and a search for a counterexample to
(55) under the theorem's own assumptions.

Theorem 1 assumes the whole error w of (36) bounded, ‖w‖ ≤ w_M (37), and concludes that V of (47)
decreases outside the set {‖r‖ ≤ b_r, ‖Z̃‖ ≤ b_Z̃} (55)-(57). :mod:`ospnn.analysis.lyapunov`
takes w_M as the largest ‖w‖ along one run; here both halves are put to the test for the chosen
ideal weights Z (the fit of the smallest b_r):

* **w_M over the region** (:func:`region_whole_error`). IPOPT maximises ‖w‖² from many starts over
  the states the bound must cover: q in the verification region (a start's box of it), q̇ in its
  velocity box, the regressors ẋr and ẍr in the run's envelope (each component within the largest
  |ẋr,i|, |ẍr,i| seen along the run), and weight estimates Ẑ with ‖Z − Ẑ‖ at most the largest
  ‖Z̃‖ of the run. The run's own states lie in that set, and its worst one is the first start, so
  the region's w_M is never below the run's. b_r and b_Z̃ are recomputed from it.
* **A counterexample search** (:func:`counterexample_search`). IPOPT maximises the exact V̇ of (47)
  (:func:`ospnn.analysis.lyapunov.closed_loop`: the continuous-time loop, V̇ by forward-mode
  differentiation) over states with q, q̇ in the region, t after the trajectory's ramp, any r (set
  through ∫e) and weights Ẑ, subject to ‖w‖ ≤ w_M and either ‖r‖ ≥ b_r (the "r" starts, objective
  V̇) or ‖Z̃‖ ≥ b_Z̃ (the "Z" starts, objective V̇/‖r‖: V̇ = 0 at r = 0 for any weights, since
  every term of V̇ carries r, so V̇ itself would only be pushed to 0 there; the sign is the
  same). ‖Z‖ ≤ Z_M holds by the definition Z_M = ‖Z‖. A state with V̇ above rounding
  (:data:`COUNTEREXAMPLE_TOLERANCE` of its terms) is a counterexample to (55) for this scenario; none
  found is "no counterexample in N starts", never "proved".

The weights are searched in an affine slice through each start, not in all of their ~1200
dimensions (an IPOPT step in all of them costs ~3 ms, and the L-BFGS steps converge slowly there):
per network, V̂ = V̂₀ + β_V (V − V̂₀) + z₀ cᵀ + γ_V ΔV and Ŵ = Ŵ₀ + β_W (W − Ŵ₀) + a dᵀ + γ_W ΔW,
with Ŵ₀, V̂₀ the start's weights, z₀ the network's input there (c moves every hidden unit's
pre-activation), a = σ̂' ∘ (Ṽᵀz₀) (d moves the network's part of w along every output), ΔW, ΔV
seeded unit directions and β, γ free: the directions through which the weights enter w and V̇
(proof of (55): V̇ = −rᵀKv r + rᵀw + κ‖r‖ tr(Z̃ᵀẐ) for the position rows). Every point of a slice
is a state of the controller, and V̇ and w are evaluated there exactly.

Why a counterexample can exist here: the proof takes ė = ẋd − ẋ with ẋ = J q̇ as the derivative
of e, which holds for the position rows but not for the orientation error e_o = log(R_d Rᵀ), whose
rate is −ω only at e_o = 0. The loop's exact V̇ therefore has a term rᵀ Mx Λ (de/dt − ė) that
(55) leaves out; :class:`SearchState` reports it (``Vdot_orientation``) beside V̇ and the right side
of (55).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ospnn.analysis import lyapunov
from ospnn.core.errors import OspnnError
from ospnn.core.limits import MAX_C_INT
from ospnn.core.results import Result, json_field, json_property
from ospnn.sim.compiled import dynamic_parameters
from ospnn.sim.learning import LearningDiagnostics, learning_diagnostics, transient_time
from ospnn.symbolic.problem import NETWORKS, network_inputs, nn_initial_state
from ospnn.symbolic.trajectory import circle

REGION_STARTS = 12
"""IPOPT starts of the w_M maximisation in ``ospnn verify`` (the first at the run's worst state)."""
SEARCH_STARTS = 100
"""IPOPT starts of the counterexample search in ``ospnn verify`` (half "r", half "Z")."""
REGION_ITERATIONS = 100
"""IPOPT iterations per start of the w_M maximisation, at most."""
SEARCH_ITERATIONS = 12
"""IPOPT iterations per start of the counterexample search, at most."""
POLISHED = 10
"""The ends of the search's first pass that IPOPT continues from (:func:`counterexample_search`)."""
POLISH_ITERATIONS = 60
"""IPOPT iterations of each polish, at most."""
POLISH_VIOLATION = 2.0
"""An end is polished only when its scaled constraints (‖w‖²/w_M² − 1, ‖r‖²/b_r² − 1 or
‖Z̃‖²/b_Z̃² − 1) are violated by at most this much."""
COUNTEREXAMPLE_TOLERANCE = 1e-9
"""V̇ counts as positive above this fraction of |V̇_r| + |V̇_Z| (its two parts' rounding)."""
FEASIBILITY_TOLERANCE = 1e-6
"""A constraint of the search holds within this relative margin at a reported state."""
SCREENED = 2000
"""States screened for the orientation term's size (:func:`counterexample_search`)."""
R_FLOOR = 1e-3
"""The "Z" starts keep ‖r‖ ≥ this fraction of b_r (V̇/‖r‖ is then defined)."""
R_CEILING = 3.0
"""Every component of r stays within this multiple of b_r."""
IPOPT = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": 0, "ipopt.tol": 1e-6,
         "ipopt.acceptable_tol": 1e-4, "ipopt.hessian_approximation": "limited-memory"}


class TheoremError(OspnnError, ValueError):
    """A search asked with a number of starts it cannot have (below 1 or above a C int)."""


def check_starts(starts: int | None, name: str) -> None:
    """Refuse a number of IPOPT starts below 1 or above 2³¹ − 1 (None: the default), naming ``name``."""
    if starts is not None and not 1 <= starts <= MAX_C_INT:
        raise TheoremError(f"{name} must be between 1 and {MAX_C_INT}, got {starts}")


# ----------------------------------------------------------------------------- results


@dataclass(frozen=True)
class RegionMaximiser(Result):
    """The state where the region's largest ‖w‖ was found (re-evaluate w of (36) there with
    :func:`ospnn.analysis.lyapunov.state_terms` and :func:`~ospnn.analysis.lyapunov.whole_error`)."""

    q: tuple[float, ...]
    """Joint positions (rad)."""
    dq: tuple[float, ...]
    """Joint velocities (rad/s)."""
    xdot_r: tuple[float, ...]
    """ẋr (m/s, rad/s)."""
    xddot_r: tuple[float, ...]
    """ẍr (m/s², rad/s²)."""
    s: tuple[float, ...]
    """The controller state (∫e zero, then the weight estimates in the controller's layout)."""
    w_norm: float
    """‖w‖ there (N, N m mixed)."""


@dataclass(frozen=True)
class RegionWholeError(Result):
    """w_M of (37) over the region against w_M along the run, and the bounds recomputed from it."""

    wM_run: float
    """The largest ‖w‖ along the run (N, N m mixed): what the bounds of Table 3.1 use."""
    wM_region: float
    """The largest ‖w‖ found over the region (N, N m mixed)."""
    ratio: float
    """wM_region / wM_run (dimensionless)."""
    br: float
    """b_r (56) with wM_region (m/s, rad/s mixed)."""
    bZ: float
    """b_Z̃ (57) with wM_region (dimensionless)."""
    starts: int
    """IPOPT starts."""
    converged: int
    """Starts IPOPT reported solved (to its tolerance or the acceptable one)."""
    source: str
    """``"run"`` (the run's worst state was not beaten) or ``"optimiser"``."""
    weight_radius: float
    """The weight estimates ranged over ‖Z − Ẑ‖ ≤ this: the run's largest ‖Z̃‖ (dimensionless)."""
    xdot_r_envelope: tuple[float, ...]
    """|ẋr,i| ≤ these (the run's largest, per axis; m/s, rad/s)."""
    xddot_r_envelope: tuple[float, ...]
    """|ẍr,i| ≤ these (m/s², rad/s²)."""
    maximiser: RegionMaximiser
    """Where wM_region is attained."""
    what: str
    """What was maximised over what, in words."""


@dataclass(frozen=True)
class SearchState(Result):
    """A state of the counterexample search, with everything needed to re-evaluate it: V̇ of (47)
    is ``ClosedLoop.lyapunov(q, dq, t, s, Z)`` with Z :attr:`CounterexampleSearch.ideal_weights`."""

    start: str
    """``"r"`` (‖r‖ ≥ b_r) or ``"Z"`` (‖Z̃‖ ≥ b_Z̃)."""
    source: str
    """``"IPOPT"`` (where IPOPT ended) or ``"start"`` (the start itself, when IPOPT ended outside the
    assumptions or lower)."""
    q: tuple[float, ...]
    """Joint positions (rad)."""
    dq: tuple[float, ...]
    """Joint velocities (rad/s)."""
    t: float
    """Time (s)."""
    s: tuple[float, ...]
    """The controller state: ∫e (setting r), then the weight estimates."""
    r_norm: float
    """‖r‖ (m/s, rad/s mixed)."""
    Z_tilde_norm: float
    """‖Z̃‖ = ‖Z − Ẑ‖ (dimensionless)."""
    w_norm: float
    """‖w‖ (N, N m mixed), at most w_M."""
    V: float
    """V (47)."""
    Vdot: float
    """The exact V̇ (units of V per second)."""
    Vdot_r: float
    """Its part d/dt ½ rᵀ Mx r."""
    Vdot_Z: float
    """Its part d/dt of the weight terms."""
    Vdot_orientation: float
    """rᵀ Mx Λ (de/dt − ė): the term of V̇ from the orientation error's rate that (55) leaves out
    (0 for the position rows and the position task)."""
    rhs_55: float
    """The right side of (55) there, with the search's w_M."""


@dataclass(frozen=True)
class CounterexampleSearch(Result):
    """The largest V̇ of (47) found under the theorem's assumptions (:func:`counterexample_search`)."""

    wM: float
    """‖w‖ ≤ this (N, N m mixed): the region's w_M."""
    ZM: float
    """‖Z‖ = Z_M of the ideal weights (dimensionless)."""
    br: float
    """b_r (56) from wM (m/s, rad/s mixed)."""
    bZ: float
    """b_Z̃ (57) from wM (dimensionless)."""
    starts: int
    """IPOPT starts."""
    starts_r: int
    """Of them, with ‖r‖ ≥ b_r."""
    starts_Z: int
    """Of them, with ‖Z̃‖ ≥ b_Z̃."""
    feasible: int
    """Starts whose end (or, when IPOPT ended outside the assumptions, whose start) meets every
    assumption (within :data:`FEASIBILITY_TOLERANCE`): the states the figures are over."""
    counterexamples: int
    """Of those, the ones with V̇ > 0 beyond rounding."""
    largest_Vdot: float | None
    """The largest V̇ over the feasible end states (None: none feasible)."""
    largest_Vdot_over_r: float | None
    """The largest V̇ / ‖r‖ over them (N, N m mixed): its sign is V̇'s."""
    largest_Vdot_r_starts: float | None
    """The largest V̇ over the "r" starts' states (‖r‖ ≥ b_r)."""
    largest_Vdot_over_r_Z_starts: float | None
    """The largest V̇ / ‖r‖ over the "Z" starts' states (‖Z̃‖ ≥ b_Z̃; V̇ itself tends to 0 with r there)."""
    counterexample: bool
    """Whether a counterexample to (55) was found."""
    worst: SearchState | None
    """The feasible end state of the largest V̇ (of the largest V̇/‖r‖ when no V̇ is positive)."""
    largest_Vdot_without_orientation: float | None
    """max over the feasible end states of V̇ − Vdot_orientation: what (55) bounds."""
    tolerance: float
    """:data:`COUNTEREXAMPLE_TOLERANCE`."""
    ideal_weights: tuple[float, ...] = json_field()
    """Z in the controller's state layout (∫e zero): with it, anyone can re-evaluate a state."""
    what: str = ""
    """What was maximised under which constraints, in words."""

    @json_property
    def verdict(self) -> str:
        """``"counterexample found"`` or ``"no counterexample in N starts"``."""
        if self.counterexample:
            return "counterexample found"
        return f"no counterexample in {self.starts} starts"


# ----------------------------------------------------------------------------- symbolic pieces


def network_inputs_sx(q, dq, friction_input: str) -> dict[str, ca.SX]:
    """z per network as SX (the leading 1, then q and/or q̇), as the controller builds them."""
    signals = {"q": q, "dq": dq}
    return {net: ca.vertcat(ca.DM.ones(1), *(signals[x] for x in names))
            for net, names in network_inputs(friction_input).items()}


def _parts(layout, s, net):
    """(W (k x m_out), V (l x k)) views of a controller state (SX or DM), column-major as stored."""
    sl = layout.slices()
    idx = NETWORKS.index(net)
    k, l, m_out = layout.hidden[idx], layout.inputs[idx], layout.outputs[idx]
    return ca.reshape(s[sl[f"W_{net}"]], k, m_out), ca.reshape(s[sl[f"V_{net}"]], l, k)


def whole_error_expression(model, config, layout, q, dq, xdot_r, xddot_r, s, Z) -> ca.SX:
    """w of (36) = η − ξ (34) as an SX expression (shape (m, 1)): the same quantity as
    :func:`ospnn.analysis.lyapunov.whole_error`, per network y_true − Wᵀσ̂ − Ŵᵀ(σ̂' ∘ Ṽᵀz) applied to
    its regressor (M: ẍr, B: ẋr), y_true the plant's Mx, Bx, gx, fx at π_plant."""
    f = model.functions
    m = layout.task_dim
    pi = ca.DM(dynamic_parameters(model, config)[0])
    truth = {"M": ca.vec(f["Mx_p"](q, pi)), "B": ca.vec(f["Bx_p"](q, dq, pi)), "g": f["gx_p"](q, pi),
             "f": f["fx"](q, dq)}
    z = network_inputs_sx(q, dq, config.controllers.nn.friction_input)
    w = ca.SX.zeros(m)
    for net in NETWORKS:
        W_hat, V_hat = _parts(layout, s, net)
        W, V = _parts(layout, Z, net)
        sigma = 0.5 + 0.5 * ca.tanh(0.5 * (V_hat.T @ z[net]))  # 1 / (1 + e⁻ˣ), with finite derivatives everywhere
        y = truth[net] - W.T @ sigma - W_hat.T @ ((sigma * (1 - sigma)) * ((V - V_hat).T @ z[net]))
        if net == "M":
            w += ca.reshape(y, m, m) @ xddot_r
        elif net == "B":
            w += ca.reshape(y, m, m) @ xdot_r
        else:
            w += y
    return w


def whole_error_function(model, config, layout) -> ca.Function:
    """``w(q, dq, xdot_r, xddot_r, s, Z) -> w`` (:func:`whole_error_expression`)."""
    n, m, ns = model.nv, layout.task_dim, layout.slices()["size"]
    q, dq = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    xr, xrr = ca.SX.sym("xdot_r", m), ca.SX.sym("xddot_r", m)
    s, Z = ca.SX.sym("s", ns), ca.SX.sym("Z", ns)
    return ca.Function("w", [q, dq, xr, xrr, s, Z], [whole_error_expression(model, config, layout, q, dq, xr, xrr, s, Z)],
                       ["q", "dq", "xdot_r", "xddot_r", "s", "Z"], ["w"])


def orientation_rate_force(model, scenario, config, q, dq, t, m: int) -> ca.SX:
    """Mx Λ (de/dt − ė) (SX, shape (m, 1)): de/dt the exact rate of the pose error along (q̇, 1),
    ė = ẋd − J q̇ the controller's; zero on the position rows (so for the position task). V̇ holds
    rᵀ of it, which (55) leaves out."""
    f = model.functions
    p_d, v_d, _ = circle(t, scenario.circle, ca)
    e = f["pose_error"](q, p_d, ca.DM(scenario.circle.R_des))[:m]
    e_dot = ca.vertcat(v_d, ca.DM.zeros(3))[:m] - f["J"](q)[:m, :] @ dq
    rate = ca.jtimes(e, ca.vertcat(q, t), ca.vertcat(dq, 1))
    lam = np.asarray(config.controllers.nn.lam, dtype=float)[:m]
    Mx = f["Mx_p"](q, ca.DM(dynamic_parameters(model, config)[0]))
    return Mx @ (lam * (rate - e_dot))


@dataclass(frozen=True)
class WeightSlice:
    """The affine slice of weight estimates through a start (see the module docstring).

    ``variables`` (SX) are, per network, c (k), d (m_out), β_W, β_V, γ_W, γ_V; ``parameters`` (SX)
    are Ŵ₀, V̂₀, z₀, a, ΔW, ΔV per network; ``weights`` (SX) is the controller state's weight part
    (∫e excluded) they give, for the ideal weights ``Z``. ``fixed`` marks the variables of frozen
    layers (bounded to 0: those layers keep their initial weights).
    """

    variables: ca.SX
    parameters: ca.SX
    weights: ca.SX
    fixed: np.ndarray
    layout: object
    Z: np.ndarray
    kinds: np.ndarray
    """Per variable: 0 for c, 1 for d, 2 for β, 3 for γ (:meth:`bounds`)."""

    def bounds(self, weight_scale: float) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of the variables: |c| ≤ 30 (pre-activation moves), |d|, |γ| ≤ 3 ``weight_scale``,
        |β| ≤ 3, frozen layers' at 0 (the search stays where the sigmoids' derivatives are finite)."""
        limit = np.select([self.kinds == 0, self.kinds == 2], [30.0, 3.0], 3.0 * weight_scale)
        limit = np.where(self.fixed, 0.0, limit)
        return -limit, limit

    @classmethod
    def build(cls, layout, Z: np.ndarray, frozen: set[str]) -> WeightSlice:
        """The slice for the NN layout ``layout`` (:class:`~ospnn.symbolic.problem.NNLayout`) and the
        ideal weights ``Z`` (ns,); ``frozen`` names the layers (``"W_M"``, ``"V_f"``, ...) whose
        adaptation gain is 0."""
        variables, parameters, blocks, fixed, kinds = [], [], [], [], []
        for idx, net in enumerate(NETWORKS):
            k, l, m_out = layout.hidden[idx], layout.inputs[idx], layout.outputs[idx]
            c, d = ca.SX.sym(f"c_{net}", k), ca.SX.sym(f"d_{net}", m_out)
            beta_W, beta_V, gamma_W, gamma_V = (ca.SX.sym(f"{x}_{net}") for x in ("beta_W", "beta_V", "gamma_W",
                                                                                     "gamma_V"))
            W0, V0 = ca.SX.sym(f"W0_{net}", k, m_out), ca.SX.sym(f"V0_{net}", l, k)
            z0, a = ca.SX.sym(f"z0_{net}", l), ca.SX.sym(f"a_{net}", k)
            dW, dV = ca.SX.sym(f"dW_{net}", k, m_out), ca.SX.sym(f"dV_{net}", l, k)
            W_ideal, V_ideal = (np.array(x) for x in _parts(layout, ca.DM(Z), net))
            W_hat = W0 + beta_W * (W_ideal - W0) + a @ d.T + gamma_W * dW
            V_hat = V0 + beta_V * (V_ideal - V0) + z0 @ c.T + gamma_V * dV
            blocks += [ca.vec(W_hat), ca.vec(V_hat)]
            variables += [c, d, beta_W, beta_V, gamma_W, gamma_V]
            parameters += [ca.vec(W0), ca.vec(V0), z0, a, ca.vec(dW), ca.vec(dV)]
            fixed += [[f"V_{net}" in frozen] * k, [f"W_{net}" in frozen] * m_out,
                      [f"W_{net}" in frozen], [f"V_{net}" in frozen], [f"W_{net}" in frozen], [f"V_{net}" in frozen]]
            kinds += [[0] * k, [1] * m_out, [2, 2, 3, 3]]
        return cls(variables=ca.vertcat(*variables), parameters=ca.vertcat(*parameters), weights=ca.vertcat(*blocks),
                   fixed=np.concatenate([np.asarray(x, dtype=bool) for x in fixed]), layout=layout,
                   Z=np.asarray(Z, dtype=float), kinds=np.concatenate([np.asarray(x, dtype=int) for x in kinds]))

    def parameters_at(self, s0: np.ndarray, z0: Mapping[str, np.ndarray], rng: np.random.Generator) -> np.ndarray:
        """The parameter vector of the slice through the weights of state ``s0`` (ns,), with the
        networks' inputs ``z0`` there (each (l,)) and seeded unit directions."""
        out = []
        for net in NETWORKS:
            W0, V0 = (np.array(x) for x in _parts(self.layout, ca.DM(s0), net))
            W, V = (np.array(x) for x in _parts(self.layout, ca.DM(self.Z), net))
            z = np.asarray(z0[net], dtype=float)
            sigma = 1 / (1 + np.exp(-(V0.T @ z)))
            a = sigma * (1 - sigma) * ((V - V0).T @ z)
            if np.linalg.norm(a) < 1e-12:
                a = rng.normal(size=a.shape)
            dW, dV = rng.normal(size=W0.shape), rng.normal(size=V0.shape)
            out += [W0.ravel(order="F"), V0.ravel(order="F"), z / np.dot(z, z), a / np.linalg.norm(a),
                    (dW / np.linalg.norm(dW)).ravel(order="F"), (dV / np.linalg.norm(dV)).ravel(order="F")]
        return np.concatenate(out)


def adapting_weights(config, layout) -> np.ndarray:
    """Mask (ns,) of the controller state's weights that adapt (∫e and frozen layers False)."""
    sl = layout.slices()
    cfg = config.controllers.nn
    adapt = np.arange(sl["size"]) >= sl["eint"].stop
    for idx, net in enumerate(NETWORKS):
        adapt[sl[f"W_{net}"]] &= cfg.F[idx] > 0
        adapt[sl[f"V_{net}"]] &= cfg.G[idx] > 0
    return adapt


def _state_function(slice_: WeightSlice, eint):
    """The whole controller state [∫e; weights] as an SX of the slice's variables."""
    return ca.vertcat(eint, slice_.weights)


def _solved(solver) -> bool:
    return solver.stats().get("return_status") in ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def _frozen(config) -> set[str]:
    return set(lyapunov.frozen_layers(config))


def _box(region, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The region's position box nearest to ``q`` (its path point's, for the tube)."""
    k = int(np.argmin(np.max(np.abs(region.centres - q), axis=1)))
    return region.box(k)


# ----------------------------------------------------------------------------- w_M over the region


REGION_WHAT = ("max ||w|| of (36) over q in the region, dq in its velocity box, xdot_r and xddot_r within the run's "
               "largest |component| per axis, and weight estimates with ||Z - Z_hat|| at most the run's largest "
               "||Z~||; IPOPT (limited-memory Hessian) from the run's worst state and seeded starts, the weights in "
               "an affine slice through each start")


def region_whole_error(model, scenario, config, region, ideal, context, starts: int = REGION_STARTS,
                       seed: int = 0, iterations: int = REGION_ITERATIONS) -> RegionWholeError:
    """w_M over the region for the ideal weights ``ideal`` (see the module docstring).

    Parameters
    ----------
    ideal : ospnn.analysis.lyapunov.IdealWeights
        The chosen fit.
    context : ospnn.analysis.lyapunov.RunContext
        The logged run's quantities (:func:`~ospnn.analysis.lyapunov.run_context`): its ẋr, ẍr
        envelope, its weights and its worst ‖w‖.
    starts : int
        IPOPT starts (at least 1: the first is the run's worst state).
    """
    layout = lyapunov._layout(config)
    sl = layout.slices()
    n, m = model.nv, layout.task_dim
    Z = lyapunov.pack_weights(ideal.W, ideal.V, layout)
    run_w = lyapunov.whole_error(context.terms, ideal)
    w_run = np.linalg.norm(run_w["w"], axis=1)
    k_run = int(np.argmax(w_run))
    radius = float(np.max(run_w["Z_tilde_norm"]))
    xr_env = np.max(np.abs(context.terms.regress["B"]), axis=0)
    xrr_env = np.max(np.abs(context.terms.regress["M"]), axis=0)
    run_states = context.run_states

    slice_ = WeightSlice.build(layout, Z, _frozen(config))
    q, dq = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    xr, xrr = ca.SX.sym("xdot_r", m), ca.SX.sym("xddot_r", m)
    s = _state_function(slice_, ca.SX.zeros(m))
    w = whole_error_expression(model, config, layout, q, dq, xr, xrr, s, ca.DM(Z))
    x = ca.vertcat(q, dq, xr, xrr, slice_.variables)
    scale = max(float(w_run[k_run]), 1e-12) ** 2
    g = (ca.sumsqr(ca.DM(Z[sl["eint"].stop:]) - slice_.weights) - radius**2) / max(radius**2, 1e-12)
    solver = ca.nlpsol("region_w", "ipopt", {"x": x, "p": slice_.parameters, "f": -ca.sumsqr(w) / scale, "g": g},
                       {**IPOPT, "ipopt.max_iter": int(iterations)})
    evaluate = ca.Function("evaluate", [x, slice_.parameters], [s])
    w_of_state = whole_error_function(model, config, layout)

    rng = np.random.default_rng([seed, 36])
    nc = slice_.variables.shape[0]
    c_lo, c_hi = slice_.bounds(max(ideal.ZM, radius))
    adapt = adapting_weights(config, layout)
    weights = np.arange(sl["size"]) >= sl["eint"].stop
    q_s, dq_s, _ = region.sample(max(starts, 1), seed + 36)
    best = (float(w_run[k_run]), None, "run")
    converged = 0
    for i in range(max(int(starts), 1)):
        if i == 0:  # the run's worst state
            q0, dq0 = context.q[k_run], context.dq[k_run]
            xr0, xrr0 = context.terms.regress["B"][k_run], context.terms.regress["M"][k_run]
            s0 = run_states[k_run]
        else:
            q0, dq0 = q_s[i], dq_s[i]
            xr0, xrr0 = rng.uniform(-xr_env, xr_env), rng.uniform(-xrr_env, xrr_env)
            s0 = run_states[rng.integers(len(run_states))].copy()
        lo, hi = _box(region, q0)
        q0 = np.clip(q0, lo, hi)
        z0 = {net: lyapunov.network_input(net, q0[None], dq0[None], config.controllers.nn.friction_input)[0]
              for net in NETWORKS}
        p = slice_.parameters_at(s0, z0, rng)
        x0 = np.concatenate([q0, dq0, xr0, xrr0, np.zeros(nc)])
        lbx = np.concatenate([lo, -region.dq_max, -xr_env, -xrr_env, c_lo])
        ubx = np.concatenate([hi, region.dq_max, xr_env, xrr_env, c_hi])
        sol = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=-np.inf, ubg=0.0)
        converged += int(_solved(solver))
        xs = np.clip(np.array(sol["x"]).ravel(), lbx, ubx)
        state = np.array(evaluate(xs, p)).ravel()
        # IPOPT may stop outside the ball: the adapting weights are then pulled back onto it (still a state of
        # the set; frozen layers keep their initial weights, whose distance to Z counts in full)
        deviation = np.where(adapt, state - Z, 0.0)
        room = math.sqrt(max(radius**2 - float(np.sum(np.where(adapt, 0.0, state - Z)[weights] ** 2)), 0.0))
        if np.linalg.norm(deviation) > room:
            state = np.where(adapt, Z + deviation * (room / np.linalg.norm(deviation)), state)
        value = float(np.linalg.norm(np.array(w_of_state(xs[:n], xs[n:2 * n], xs[2 * n:2 * n + m],
                                                          xs[2 * n + m:2 * n + 2 * m], state, Z))))
        if np.isfinite(value) and value > best[0]:
            best = (value, (xs, state), "optimiser")
    if best[1] is None:
        xs = np.concatenate([context.q[k_run], context.dq[k_run], context.terms.regress["B"][k_run],
                             context.terms.regress["M"][k_run]])
        state = run_states[k_run].copy()
        state[sl["eint"]] = 0.0
    else:
        xs, state = best[1]
    wM = best[0]
    br, bZ = lyapunov.ultimate_bounds(wM, ideal.ZM, lyapunov.smallest_kv(config), float(config.controllers.nn.kappa))
    return RegionWholeError(
        wM_run=float(w_run[k_run]), wM_region=wM, ratio=wM / max(float(w_run[k_run]), 1e-300), br=br, bZ=bZ,
        starts=max(int(starts), 1), converged=converged, source=best[2], weight_radius=radius,
        xdot_r_envelope=tuple(xr_env.tolist()), xddot_r_envelope=tuple(xrr_env.tolist()),
        maximiser=RegionMaximiser(q=tuple(xs[:n].tolist()), dq=tuple(xs[n:2 * n].tolist()),
                                  xdot_r=tuple(xs[2 * n:2 * n + m].tolist()),
                                  xddot_r=tuple(xs[2 * n + m:2 * n + 2 * m].tolist()), s=tuple(state.tolist()),
                                  w_norm=wM),
        what=REGION_WHAT,
    )


# ----------------------------------------------------------------------------- the counterexample search


SEARCH_WHAT = ("max of the exact V_dot of (47) (continuous-time closed loop, forward-mode AD) over q, dq in the "
               "region, t after the ramp, r set through the error integral and the weight estimates (an affine "
               "slice through each start), subject to ||w|| <= wM and ||r|| >= br ('r' starts, objective V_dot) or "
               "||Z~|| >= bZ ('Z' starts, objective V_dot / ||r||); IPOPT with a limited-memory Hessian")


def counterexample_search(model, scenario, config, region, ideal, wM: float, run_states: np.ndarray,
                          starts: int = SEARCH_STARTS, seed: int = 0, iterations: int = SEARCH_ITERATIONS,
                          loop=None, largest_w_state: np.ndarray | None = None,
                          polish: int = POLISHED) -> CounterexampleSearch:
    """The largest V̇ of (47) under the theorem's assumptions (see the module docstring).

    Parameters
    ----------
    ideal : ospnn.analysis.lyapunov.IdealWeights
        The ideal weights Z (Z_M = ‖Z‖).
    wM : float
        The bound ‖w‖ ≤ w_M assumed (the region's, :func:`region_whole_error`); b_r, b_Z̃ follow.
    run_states : ndarray, shape (N, ns)
        Logged controller states: some starts take their weights from them.
    largest_w_state : ndarray, shape (ns,), optional
        The weights where ‖w‖ reached w_M (:attr:`RegionMaximiser.s`): some "r" starts take them,
        so that w starts near its bound.
    starts : int
        IPOPT starts, alternately "r" and "Z".
    loop : ClosedLoop, optional
        :func:`ospnn.analysis.lyapunov.closed_loop` (default: built here; a test passes a variant).
    polish : int
        Ends of the largest objective, within :data:`POLISH_VIOLATION` of the constraints, that IPOPT
        continues from for :data:`POLISH_ITERATIONS` more iterations.
    """
    cfg = config.controllers.nn
    layout = lyapunov._layout(config)
    sl = layout.slices()
    n, m = model.nv, layout.task_dim
    Z = lyapunov.pack_weights(ideal.W, ideal.V, layout)
    ZM = ideal.ZM
    Kv_m, kappa = lyapunov.smallest_kv(config), float(cfg.kappa)
    br, bZ = lyapunov.ultimate_bounds(wM, ZM, Kv_m, kappa)
    loop = loop or lyapunov.closed_loop(model, scenario, config)

    slice_ = WeightSlice.build(layout, Z, _frozen(config))
    q, dq, t, r = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("t"), ca.SX.sym("r", m)
    e, e_dot = loop.tracking(q, dq, t)
    eint = (r - e_dot - loop.lam * e) / loop.lam_i
    s = _state_function(slice_, eint)
    V, Vdot, Vdot_r, Vdot_Z, r_check, xdot_r, xddot_r = loop.lyapunov(q, dq, t, s, ca.DM(Z))
    w = whole_error_expression(model, config, layout, q, dq, xdot_r, xddot_r, s, ca.DM(Z))
    z_tilde2 = ca.sumsqr(ca.DM(Z[sl["eint"].stop:]) - slice_.weights)
    r2 = ca.sumsqr(r)
    floor = R_FLOOR * br
    x = ca.vertcat(q, dq, t, r, slice_.variables)
    constraints = {"r": ca.vertcat(ca.sumsqr(w) / wM**2 - 1, r2 / br**2 - 1),
                   "Z": ca.vertcat(ca.sumsqr(w) / wM**2 - 1, z_tilde2 / bZ**2 - 1)}
    objectives = {"r": -Vdot, "Z": -Vdot / ca.sqrt(r2 + floor**2)}
    problems = {kind: {"x": x, "p": slice_.parameters, "f": objectives[kind], "g": constraints[kind]}
                for kind in ("r", "Z")}
    solvers = {kind: ca.nlpsol(f"search_{kind}", "ipopt", nlp, {**IPOPT, "ipopt.max_iter": int(iterations)})
               for kind, nlp in problems.items()}
    polishers = {kind: ca.nlpsol(f"polish_{kind}", "ipopt", nlp, {**IPOPT, "ipopt.max_iter": POLISH_ITERATIONS})
                 for kind, nlp in problems.items()}
    orientation = orientation_rate_force(model, scenario, config, q, dq, t, m)
    evaluate = ca.Function("evaluate", [x, slice_.parameters],
                           [s, V, Vdot, Vdot_r, Vdot_Z, ca.norm_2(w), ca.sqrt(z_tilde2), ca.dot(r, orientation),
                            ca.norm_2(r_check - r)])
    # what V̇ gains per unit of r along each direction at a start (the proof's identity: rᵀ(w + Mx Λ δ))
    push = ca.Function("push", [x, slice_.parameters], [w + orientation])
    orientation_force = ca.Function("orientation_force", [q, dq, t], [orientation])
    jac_w_r = ca.Function("jac_w_r", [x, slice_.parameters], [ca.jacobian(w, r)])
    # w is affine in the output moves d (Ŵ enters w linearly once V̂ is fixed): the starts set w on its bound
    moves = np.flatnonzero((slice_.kinds == 1) & ~slice_.fixed)
    w_and_moves = ca.Function("w_and_moves", [x, slice_.parameters],
                              [w, ca.jacobian(w, slice_.variables)[:, moves.tolist()]])

    rng = np.random.default_rng([seed, 55])
    nc = slice_.variables.shape[0]
    c_lo, c_hi = slice_.bounds(max(ZM, bZ))
    q_s, dq_s, _ = region.sample(max(starts, 1), seed + 55)
    t_lo = float(config.trajectory.ramp_time)
    t_hi = t_lo + float(config.trajectory.period)
    adapt = adapting_weights(config, layout)
    s_init = nn_initial_state(n, cfg, m)
    # Screening: where the orientation term can pay for the slack of (55). By the proof's identity
    # V̇ = −rᵀKv r + rᵀw + κ‖r‖ tr(Z̃ᵀẐ) + rᵀg with g = Mx Λ (de/dt − ė), so at ‖r‖ = b_r along the axes
    # of the smallest Kv, V̇ > 0 needs r̂ᵀg larger than what w and Z̃ fall short of their bounds by.
    # g depends on (q, q̇, t) alone: it is evaluated at SCREENED states (q from the region, q̇ at a
    # corner of its box, t after the ramp) and the largest ‖g‖ on those axes start half the search.
    kv = np.asarray(cfg.kv, dtype=float)[:m]
    soft = np.isclose(kv, kv.min()).astype(float)
    q_c, dq_c, _ = region.sample(SCREENED, seed + 56)
    dq_c = region.dq_max * np.where(rng.random((SCREENED, n)) < 0.5, -1.0, 1.0)
    t_c = rng.uniform(t_lo, t_hi, SCREENED)
    g_c = np.array(orientation_force.map(SCREENED)(q_c.T, dq_c.T, t_c[None, :])).T * soft
    ranked = np.argsort(-np.linalg.norm(g_c, axis=1))
    # Weights: "r" starts at Ẑ = Z/2 (where κ‖r‖ tr(Z̃ᵀẐ) is largest), at the weights where ‖w‖ reached
    # w_M over the region, or at Z/2 on the second layers only (Ṽ = 0: w is then the fit's error alone);
    # "Z" starts at ‖Z̃‖ = b_Z̃ along W or a seeded direction of the second layers; every fourth start
    # from a logged state of the run instead (weights anywhere). r: on the screened states along g's
    # soft part, elsewhere along where w grows least with r ("r") or V̇ gains most ("Z"); ‖r‖ = b_r
    # ("r") or 1e-2 b_r ("Z"). Then the least move of the second layers that puts w on its bound along
    # r (w is affine in them; it changes nothing where Ṽ = 0).
    second = np.zeros(sl["size"], dtype=bool)
    for net in NETWORKS:
        second[sl[f"W_{net}"]] = True
    ends = []
    for i in range(max(int(starts), 1)):
        kind = "r" if i % 2 == 0 else "Z"
        variant = (i // 2) % 4
        screened = variant < 2
        if screened:
            k = ranked[(i // 4) % SCREENED]
            q0, dq0, t0 = q_c[k], dq_c[k], float(t_c[k])
        else:
            q0, dq0, t0 = q_s[i], dq_s[i], float(rng.uniform(t_lo, t_hi))
        lo, hi = _box(region, q0)
        q0 = np.clip(q0, lo, hi)
        if variant == 3:
            s0 = run_states[rng.integers(len(run_states))].copy()
            if kind == "Z":
                d = rng.normal(size=sl["size"]) * adapt
                s0 = Z - (1 + 1e-3) * bZ * d / max(np.linalg.norm(d), 1e-300)
        elif kind == "r" and variant == 1 and largest_w_state is not None:
            s0 = np.array(largest_w_state, dtype=float)
        elif kind == "r":  # Z/2: every layer (w then moves with the second layers) or the second only
            s0 = 0.5 * Z if variant != 2 else np.where(second, 0.5 * Z, Z)
        else:
            d = (Z if variant < 2 else rng.normal(size=sl["size"])) * (adapt & second)
            s0 = Z - (1 + 1e-3) * bZ * d / max(np.linalg.norm(d), 1e-300)
        s0 = np.where(adapt, s0, s_init)
        s0[sl["eint"]] = 0.0
        z0 = {net: lyapunov.network_input(net, q0[None], dq0[None], cfg.friction_input)[0] for net in NETWORKS}
        p = slice_.parameters_at(s0, z0, rng)
        x0 = np.concatenate([q0, dq0, [t0], np.zeros(m), np.zeros(nc)])
        if screened:
            u = np.array(orientation_force(q0, dq0, t0)).ravel() * soft
        elif kind == "r":
            J = np.array(jac_w_r(x0, p))
            u = np.linalg.svd(J)[2][-1] if np.all(np.isfinite(J)) else rng.normal(size=m)
            u = u * np.sign(np.dot(u, np.array(push(x0, p)).ravel()) or 1.0)
        else:
            u = np.array(push(x0, p)).ravel()
        if not np.all(np.isfinite(u)) or np.linalg.norm(u) < 1e-12:
            u = rng.normal(size=m)
        u = u / np.linalg.norm(u)
        x0[2 * n + 1:2 * n + 1 + m] = ((1 + 1e-3) * br if kind == "r" else 1e-2 * br) * u
        if variant < 3:  # w on its bound along r (V̇ gains rᵀw): the least output move that puts it there
            w0, A = (np.array(v) for v in w_and_moves(x0, p))
            if np.all(np.isfinite(A)) and np.all(np.isfinite(w0)):
                move = np.linalg.lstsq(A, (1 - 1e-3) * wM * u - w0.ravel(), rcond=None)[0]
                x0[2 * n + 1 + m + moves] += move
        lbx = np.concatenate([lo, -region.dq_max, [t_lo], np.full(m, -R_CEILING * br), c_lo])
        ubx = np.concatenate([hi, region.dq_max, [t_hi], np.full(m, R_CEILING * br), c_hi])
        solver = solvers[kind]
        sol = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=[-np.inf, 0.0], ubg=[0.0, np.inf])
        xs = np.clip(np.array(sol["x"]).ravel(), lbx, ubx)
        ends.append([kind, np.clip(x0, lbx, ubx), xs, p, lbx, ubx, float(sol["f"]), np.array(sol["g"]).ravel()])
    # polish: the ends of the largest objective that (nearly) meet the assumptions go on from where they
    # stopped, with more iterations (a start IPOPT left just outside ‖w‖ ≤ w_M is often a counterexample
    # once pulled back in)
    near = [k for k, e in enumerate(ends) if e[7][0] <= POLISH_VIOLATION and e[7][1] >= -POLISH_VIOLATION]
    for k in sorted(near, key=lambda k: ends[k][6])[:polish]:
        kind, _, xs, p, lbx, ubx, _, _ = ends[k]
        sol = polishers[kind](x0=xs, p=p, lbx=lbx, ubx=ubx, lbg=[-np.inf, 0.0], ubg=[0.0, np.inf])
        ends[k][2] = np.clip(np.array(sol["x"]).ravel(), lbx, ubx)
    ends = [(e[0], e[1], e[2], e[3]) for e in ends]  # the start is a state of the search too
    return _search_result(ends, evaluate, Z, wM, ZM, br, bZ, Kv_m, kappa, n, m, sl)


def _search_result(ends, evaluate, Z, wM, ZM, br, bZ, Kv_m, kappa, n, m, sl) -> CounterexampleSearch:
    """The best state meeting the assumptions of each start (its end, or the start itself when IPOPT
    ended outside them), the largest V̇ and the worst state (:class:`CounterexampleSearch`)."""

    def state(kind, xs, p, source) -> SearchState | None:
        s, V, Vdot, Vdot_r, Vdot_Z, w_norm, zt, orient, r_err = (np.array(v).ravel() for v in evaluate(xs, p))
        r_norm = float(np.linalg.norm(xs[2 * n + 1:2 * n + 1 + m]))
        feasible = bool(w_norm[0] <= wM * (1 + FEASIBILITY_TOLERANCE)
                        and (r_norm >= br * (1 - FEASIBILITY_TOLERANCE) if kind == "r"
                             else zt[0] >= bZ * (1 - FEASIBILITY_TOLERANCE))
                        and np.isfinite(Vdot[0]) and r_err[0] <= 1e-9 * max(1.0, r_norm))
        if not feasible:
            return None
        rhs = -r_norm * (Kv_m * r_norm - wM + kappa * (zt[0] - ZM / 2) ** 2 - kappa * ZM**2 / 4)
        return SearchState(
            start=kind, source=source, q=tuple(xs[:n].tolist()), dq=tuple(xs[n:2 * n].tolist()), t=float(xs[2 * n]),
            s=tuple(s.tolist()), r_norm=r_norm, Z_tilde_norm=float(zt[0]), w_norm=float(w_norm[0]), V=float(V[0]),
            Vdot=float(Vdot[0]), Vdot_r=float(Vdot_r[0]), Vdot_Z=float(Vdot_Z[0]), Vdot_orientation=float(orient[0]),
            rhs_55=float(rhs))

    def objective(x: SearchState) -> float:
        return x.Vdot if x.start == "r" else x.Vdot / x.r_norm

    states = []
    for kind, start, end, p in ends:
        found = [x for x in (state(kind, end, p, "IPOPT"), state(kind, start, p, "start")) if x is not None]
        if found:
            states.append(max(found, key=objective))
    positive = [x for x in states if x.Vdot > COUNTEREXAMPLE_TOLERANCE * (abs(x.Vdot_r) + abs(x.Vdot_Z))]
    worst = None
    if states:
        worst = max(states, key=lambda x: x.Vdot) if positive else max(states, key=lambda x: x.Vdot / x.r_norm)
    return CounterexampleSearch(
        wM=float(wM), ZM=float(ZM), br=float(br), bZ=float(bZ), starts=len(ends),
        starts_r=sum(e[0] == "r" for e in ends), starts_Z=sum(e[0] == "Z" for e in ends),
        feasible=len(states), counterexamples=len(positive),
        largest_Vdot=max((x.Vdot for x in states), default=None),
        largest_Vdot_over_r=max((x.Vdot / x.r_norm for x in states), default=None),
        largest_Vdot_r_starts=max((x.Vdot for x in states if x.start == "r"), default=None),
        largest_Vdot_over_r_Z_starts=max((x.Vdot / x.r_norm for x in states if x.start == "Z"), default=None),
        counterexample=bool(positive), worst=worst,
        largest_Vdot_without_orientation=max((x.Vdot - x.Vdot_orientation for x in states), default=None),
        tolerance=COUNTEREXAMPLE_TOLERANCE, ideal_weights=tuple(Z.tolist()), what=SEARCH_WHAT,
    )


# ----------------------------------------------------------------------------- the three decidable parts


@dataclass(frozen=True)
class BoundTightness(Result):
    """Each bound against the largest value observed along the run (>= 1: the bound holds there;
    the larger, the looser)."""

    wM_over_largest_w: float
    """The region's w_M over the largest ‖w‖ along the run (dimensionless)."""
    br_over_largest_r: float | None
    """b_r with the region's w_M over the largest ‖r‖ after the transient (None without samples there)."""
    bZ_over_largest_Z_tilde: float
    """b_Z̃ with the region's w_M over the largest ‖Z̃‖ along the run."""
    largest_r: float | None
    """The largest ‖r‖ after the transient (m/s, rad/s mixed)."""
    largest_Z_tilde: float
    """The largest ‖Z̃‖ along the run (dimensionless)."""

    @json_property
    def holds(self) -> bool:
        """Every bound at least its observed value."""
        ratios = [self.wM_over_largest_w, self.bZ_over_largest_Z_tilde]
        ratios += [self.br_over_largest_r] if self.br_over_largest_r is not None else []
        return all(x >= 1.0 for x in ratios)


@dataclass(frozen=True)
class TheoremTests(Result):
    """The theorem tested where it can fail, for the chosen ideal weights (the module docstring):
    (a) w_M over the region, (b) the counterexample search under the assumptions, (c) tightness."""

    region: RegionWholeError
    """(a): w_M over the region against along the run."""
    search: CounterexampleSearch
    """(b): the largest V̇ of (47) outside the bounds wherever the assumptions hold."""
    tightness: BoundTightness
    """(c): each bound against the largest observed value."""
    learning: LearningDiagnostics | None
    """The analysed run's weight norms and excitation (:mod:`ospnn.sim.learning`; None when its log
    holds no hidden layers): whether the weights stay bounded."""


def theorem_tests(model, scenario, config, region, ideal, context, bounds, region_starts: int = REGION_STARTS,
                 search_starts: int = SEARCH_STARTS, seed: int = 0, run=None) -> TheoremTests:
    """(a), (b) and (c) for the chosen ideal weights ``ideal`` and the run of ``context``
    (:class:`~ospnn.analysis.lyapunov.RunContext`), ``bounds`` its :class:`~ospnn.analysis.lyapunov.RunBounds`;
    the learning diagnostics of ``run`` (the same run's :class:`~ospnn.sim.compiled.RunResult`)."""
    wm = region_whole_error(model, scenario, config, region, ideal, context, region_starts, seed)
    search = counterexample_search(model, scenario, config, region, ideal, wm.wM_region, context.run_states,
                                   search_starts, seed, largest_w_state=np.array(wm.maximiser.s))
    r = bounds.max_r_norm_post_transient
    tight = BoundTightness(
        wM_over_largest_w=wm.wM_region / max(wm.wM_run, 1e-300),
        br_over_largest_r=None if not r else wm.br / r,
        bZ_over_largest_Z_tilde=wm.bZ / max(bounds.max_Z_tilde_norm, 1e-300),
        largest_r=r, largest_Z_tilde=bounds.max_Z_tilde_norm)
    learning = None
    if run is not None and run.hidden_layers:
        learning = learning_diagnostics(run, transient_time(config))
    return TheoremTests(region=wm, search=search, tightness=tight, learning=learning)
