"""The control problem, defined once: controller ids, the NN's state layout, the diagnostics.

Code generation, the simulation, the analyses and the report all import these names; nothing
else spells them out. The reference trajectory is :mod:`ospnn.symbolic.trajectory`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ospnn.core.config import NNConfig

CONTROLLERS = ("id", "pdg", "nn")
"""The compared controllers, in the paper's order."""
CONTROLLER_NAMES = {"id": "inverse dynamics", "pdg": "PD + gravity", "nn": "NN controller"}
"""Each controller's name in text."""
CONTROLLER_SHORT_NAMES = {"id": "ID", "pdg": "PD+g", "nn": "NN"}
"""Each controller's name where space is short (plot labels, table cells)."""

NETWORKS = ("M", "B", "g", "f")
"""The NN controller's four networks: estimates of Mx, Bx, gx and fx."""

DIAGNOSTICS = (*(f"W_{net}" for net in NETWORKS), *(f"V_{net}" for net in NETWORKS), "r")
"""The named columns of every controller's ``diag`` output, in order: the Frobenius norms ‖Ŵ‖ and
‖V̂‖ of every network (dimensionless), then ‖r‖ (mixed units: m/s and rad/s). Zeros for the
model-based controllers. The NN controller's ``diag`` goes on with its hidden layers
(:func:`hidden_layer_columns`)."""
N_DIAG = len(DIAGNOSTICS)
"""The number of named diagnostics (9): the whole ``diag`` of the model-based controllers, the
first part of the NN controller's (:func:`diag_width`)."""


def diag_index(name: str) -> int:
    """Column of a diagnostic (``"W_M"``, ``"V_f"``, ``"r"``, ...) in ``diag``."""
    return DIAGNOSTICS.index(name)


def diag_width(hidden: tuple[int, ...] = ()) -> int:
    """Numbers in a controller's ``diag``: :data:`N_DIAG`, plus the hidden nodes of the four networks
    for the NN controller (``hidden``: its sizes; empty for the model-based controllers)."""
    return N_DIAG + int(sum(hidden))


def hidden_layer_columns(hidden: tuple[int, ...]) -> dict[str, slice]:
    """``{net: slice}``: where the NN controller's ``diag`` holds each network's hidden layer
    σ̂ = σ(V̂ᵀz) (dimensionless, k values each, in :data:`NETWORKS` order after the named
    diagnostics), the regressor of its weight law that the persistence of excitation is measured
    on (:mod:`ospnn.sim.learning`)."""
    out, start = {}, N_DIAG
    for net, k in zip(NETWORKS, hidden):
        out[net] = slice(start, start + int(k))
        start += int(k)
    return out


@dataclass(frozen=True)
class NNLayout:
    """Where each network's weights sit in the NN controller's state vector s.

    s = [∫e (m), then for each network M, B, g, f: W (k x outputs, column-major), V (l x k)],
    m the task dimension (6 for the pose task, 3 for the position task). Network outputs: M̂x
    and B̂x are m x m (m² outputs, index i + m j for entry (i, j)), ĝx and f̂x are m-vectors;
    the inputs are sized by the n joints. For the PUMA 560 (n = m = 6) ∫e has 6 numbers and
    M̂x, B̂x 36 outputs.
    """

    hidden: tuple[int, ...]
    inputs: tuple[int, ...]
    outputs: tuple[int, ...]

    @property
    def task_dim(self) -> int:
        """m: the size of ĝx's output (the task dimension)."""
        return self.outputs[NETWORKS.index("g")]

    def slices(self) -> dict:
        """``{"eint": slice, "W_M": slice, "V_M": slice, ..., "size": int}``."""
        m = self.task_dim
        out, offset = {"eint": slice(0, m)}, m
        for net, k, l, m in zip(NETWORKS, self.hidden, self.inputs, self.outputs):
            out[f"W_{net}"] = slice(offset, offset + k * m)
            offset += k * m
            out[f"V_{net}"] = slice(offset, offset + l * k)
            offset += l * k
        out["size"] = offset
        return out


NETWORK_INPUTS = {"M": ("q",), "B": ("q", "dq"), "g": ("q",)}
"""What each network sees after the leading 1 (the friction network: :func:`network_inputs`)."""


def network_inputs(friction_input: str) -> dict[str, tuple[str, ...]]:
    """``{net: ("q", ...)}``: z_M = [1, q], z_B = [1, q, q̇], z_g = [1, q], and z_f = [1, q, q̇]
    for ``friction_input = "position-velocity"`` (the paper's fx(q, q̇)) or [1, q̇] for
    ``"velocity"``."""
    if friction_input not in ("position-velocity", "velocity"):
        raise ValueError(f"unknown friction_input {friction_input!r} (known: position-velocity, velocity)")
    return {**NETWORK_INPUTS, "f": ("q", "dq") if friction_input == "position-velocity" else ("dq",)}


def nn_layout(n: int, cfg: NNConfig, m: int = 6) -> NNLayout:
    """The layout for ``n`` joints and an ``m``-D task (6: pose, 3: position; m <= n): inputs
    by :func:`network_inputs` (each 1 + n per q or q̇ it holds); outputs in the task space,
    M̂x, B̂x m x m and ĝx, f̂x m-vectors."""
    if not 1 <= m <= n:
        raise ValueError(f"NN layout: task dimension m = {m} must be between 1 and the joints n = {n}")
    inputs = network_inputs(cfg.friction_input)
    return NNLayout(
        hidden=tuple(cfg.hidden),
        inputs=tuple(1 + n * len(inputs[net]) for net in NETWORKS),
        outputs=(m * m, m * m, m, m),
    )


def nn_initial_state(n: int, cfg: NNConfig, m: int = 6) -> np.ndarray:
    """s0: zero integral, W = 0, V uniform in [-v_init, v_init] from the seed (V is sized by
    the inputs alone, so the draws do not depend on m)."""
    layout = nn_layout(n, cfg, m)
    sl = layout.slices()
    s0 = np.zeros(sl["size"])
    rng = np.random.default_rng(cfg.seed)
    for net in NETWORKS:
        part = sl[f"V_{net}"]
        s0[part] = rng.uniform(-cfg.v_init, cfg.v_init, part.stop - part.start)
    return s0
