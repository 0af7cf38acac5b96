"""
Verify the paper's properties P1–P4 on the UR5
==============================================

The paper's stability proof rests on four properties of the operational-space model, eqs. (7)–(13):
P1 Mx is positive definite with bounds Mm, MM; P2 Ṁx − 2Bx is skew-symmetric; P3 the friction is
bounded; P4 gx is bounded by gM. ``ospnn verify --config ur5`` checks them over a region of joint
states (here the tube the default circle sweeps), by seeded sampling pushed further with IPOPT,
then estimates the Lyapunov bounds (the slow part, left out here). The checks are
:mod:`ospnn.analysis.properties`, on a region of :mod:`ospnn.analysis.region`.
"""

# %%
import os

import matplotlib.pyplot as plt
import numpy as np

from ospnn.analysis import properties
from ospnn.analysis.region import make_region
from ospnn.core.config import load_config
from ospnn.sim.gains import resolve_gains
from ospnn.sim.scenario import make_scenario
from ospnn.symbolic import load_model

TINY = os.environ.get("OSPNN_EXAMPLE_SIZE") == "tiny"
samples, starts = (100, 0) if TINY else (2000, 2)  # starts: IPOPT runs per extreme (0: sampling only)

config = load_config("ur5")
model = load_model(config=config)
config = resolve_gains(model, config)
scenario = make_scenario(model, config)  # the circle, solved by inverse kinematics
region = make_region("default", model, scenario, config)
q, dq, box = region.sample(samples, 0)
print(region.describe(model, samples, 0))

checks = {
    "P1": properties.check_p1(model, region, q, box, starts),
    "P2": properties.check_p2(model, region, q, dq, box, min(starts, 1)),
    "P3": properties.check_p3(model, region, dq),
    "P4": properties.check_p4(model, region, q, box, starts, growth_pose=scenario.q0),
}
for name, check in checks.items():
    print(f"{name} holds: {check.holds}  {check.figures_text()}")

# %%
# The UR5's URDF has no drive data, so its friction is the URDF's damping: none. P3's bounds are
# zero and hold trivially. P1's bounds against the eigenvalues of Mx at the samples:
eig = np.array([np.linalg.eigvalsh(model.Mx(qi)) for qi in q])
p1 = checks["P1"]
fig, ax = plt.subplots(figsize=(6.5, 3.4))
ax.semilogy(eig.min(axis=1), ".", ms=3, label="smallest eigenvalue of Mx")
ax.semilogy(eig.max(axis=1), ".", ms=3, label="largest eigenvalue of Mx")
ax.axhline(p1.Mm, color="C0", ls="--", label=f"Mm = {p1.Mm:.4g}")
ax.axhline(p1.MM, color="C1", ls="--", label=f"MM = {p1.MM:.4g}")
ax.set_xlabel("sample of the region")
ax.set_ylabel("kg, kg m² (mixed)")
ax.set_title("P1 on the UR5: Mm I ≤ Mx ≤ MM I over the tube of the circle")
ax.legend(fontsize=8, loc="center right")
fig.tight_layout()
plt.show()
