"""
Load a robot and print its operational-space inertia
====================================================

:func:`ospnn.symbolic.load_model` derives a robot's dynamics with Pinocchio's own algorithms on
CasADi symbols (cached by content: a second call loads them). The model answers in numpy at a
configuration, SI units: here the operational-space inertia Mx = (J M⁻¹ Jᵀ)⁻¹ of the PUMA 560
at the paper's nominal pose qn, and of the shipped UR5 at its scenario's pose.
"""

# %%
# The PUMA 560 at qn
# ------------------
import os

import matplotlib.pyplot as plt
import numpy as np

from ospnn.core.config import load_config
from ospnn.symbolic import load_model

TINY = os.environ.get("OSPNN_EXAMPLE_SIZE") == "tiny"  # the test suite's size: the PUMA only

np.set_printoptions(precision=4, suppress=True)
puma = load_model("puma560")
qn = np.array([0.0, np.pi / 4, -np.pi, 0.0, np.pi / 4, 0.0])
print(puma.description.name, "joints:", puma.nv, "frame:", puma.description.frame)
print("Mx(qn): kg for the linear rows, kg m² for the rotational ones")
print(puma.Mx(qn))

# %%
# The same quantities are CasADi Functions, for code generation:
print(puma.functions["Mx"])

# %%
# The UR5 of the ``ur5`` scenario
# -------------------------------
# A shipped scenario sets the robot, its end-effector frame and the nominal pose.
models = {"PUMA 560 at qn": (puma, qn)}
if not TINY:
    config = load_config("ur5")
    ur5 = load_model(config=config)
    q_ur5 = np.array(config.trajectory.centre_configuration)
    print(config.model.robot, "frame:", config.model.frame, "cond(J) =", round(ur5.jacobian_condition(q_ur5), 2))
    print(ur5.Mx(q_ur5))
    models["UR5 at its nominal pose"] = (ur5, q_ur5)

# %%
# Both matrices, entry by entry
# -----------------------------
fig, axes = plt.subplots(1, len(models), figsize=(4.6 * len(models), 4.0), squeeze=False)
labels = ["x", "y", "z", "ωx", "ωy", "ωz"]
for ax, (title, (model, q)) in zip(axes[0], models.items()):
    Mx = model.Mx(q)
    limit = np.abs(Mx).max()
    image = ax.imshow(Mx, cmap="RdBu_r", vmin=-limit, vmax=limit)
    for (i, j), value in np.ndenumerate(Mx):
        ax.text(j, i, f"{value:.2g}", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(6), labels)
    ax.set_yticks(range(6), labels)
    ax.set_title(f"Mx, {title}")
    fig.colorbar(image, ax=ax, shrink=0.8)
fig.tight_layout()
plt.show()
