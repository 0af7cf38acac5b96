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

NETWORKS = ("M", "B", "g", "f")
"""The NN controller's four networks: estimates of Mx, Bx, gx and fx."""

DIAGNOSTICS = (*(f"W_{net}" for net in NETWORKS), *(f"V_{net}" for net in NETWORKS), "r")
"""Each controller's ``diag`` output, in order: the Frobenius norms ‖Ŵ‖ and ‖V̂‖ of every
network (dimensionless), then ‖r‖ (mixed units: m/s and rad/s). Zeros for the model-based
controllers."""
N_DIAG = len(DIAGNOSTICS)


def diag_index(name: str) -> int:
    """Column of a diagnostic (``"W_M"``, ``"V_f"``, ``"r"``, ...) in ``diag``."""
    return DIAGNOSTICS.index(name)


@dataclass(frozen=True)
class NNLayout:
    """Where each network's weights sit in the NN controller's state vector s.

    s = [∫e (6), then for each network M, B, g, f: W (k x outputs, column-major), V (l x k)].
    Network outputs: M̂x and B̂x are 6x6 (36 outputs, index i + 6 j for entry (i, j)),
    ĝx and f̂x are 6-vectors.
    """

    hidden: tuple[int, ...]
    inputs: tuple[int, ...]
    outputs: tuple[int, ...]

    def slices(self) -> dict:
        """``{"eint": slice, "W_M": slice, "V_M": slice, ..., "size": int}``."""
        out, offset = {"eint": slice(0, 6)}, 6
        for net, k, l, m in zip(NETWORKS, self.hidden, self.inputs, self.outputs):
            out[f"W_{net}"] = slice(offset, offset + k * m)
            offset += k * m
            out[f"V_{net}"] = slice(offset, offset + l * k)
            offset += l * k
        out["size"] = offset
        return out


def nn_layout(n: int, cfg: NNConfig) -> NNLayout:
    """The layout for ``n`` joints; inputs z_M = [1, q], z_B = [1, q, q̇], z_g = [1, q], z_f = [1, q̇]."""
    return NNLayout(
        hidden=tuple(cfg.hidden),
        inputs=(1 + n, 1 + 2 * n, 1 + n, 1 + n),
        outputs=(n * n, n * n, n, n),
    )


def nn_initial_state(n: int, cfg: NNConfig) -> np.ndarray:
    """s0: zero integral, W = 0, V uniform in [-v_init, v_init] from the seed."""
    layout = nn_layout(n, cfg)
    sl = layout.slices()
    s0 = np.zeros(sl["size"])
    rng = np.random.default_rng(cfg.seed)
    for net in NETWORKS:
        part = sl[f"V_{net}"]
        s0[part] = rng.uniform(-cfg.v_init, cfg.v_init, part.stop - part.start)
    return s0
