"""
Run your own URDF
=================

Any fixed-base URDF runs as it is: give its path as ``model.robot``, the end-effector frame and a
nominal pose inside the joint limits (the circle is centred on the frame's position there).
ospnn then checks the plant's RK4 step against the arm's fastest mode (raising the substeps or
refusing the run), designs every controller's gains from the model at the nominal pose
(``controllers.design``), and, for an arm with more joints than task rows, adds the null-space
posture term. ``examples/robots/`` has configurations of this kind for the UR10, Unitree Z1 and
xArm7 of the optional example-robot-data package; this example uses the test suite's own arm,
``tests/robots/light_wrist.urdf`` (four joints, a light damped wrist, no meshes), so it needs
nothing beyond ospnn. The same configuration as a TOML file runs with
``ospnn simulate --config my-arm.toml``.
"""

# %%
import os
from pathlib import Path

import matplotlib.pyplot as plt

from ospnn.core.config import config_from_dict
from ospnn.sim.figures import error_figure
from ospnn.sim.tracking import run_tracking
from ospnn.symbolic import load_model
from ospnn.symbolic.summary import format_summary, model_summary

TINY = os.environ.get("OSPNN_EXAMPLE_SIZE") == "tiny"
here = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
urdf = here.parent.parent / "tests" / "robots" / "light_wrist.urdf"

config = config_from_dict({
    "model": {"robot": str(urdf), "frame": "tool",
              "task": "position"},  # 3-D position task: 4 joints for 3 rows, a redundant arm
    "trajectory": {"centre_configuration": [0.0, 0.5, 1.0, 0.5],
                   "duration": 1.5 if TINY else 15.0, "nn_duration": 1.5 if TINY else 30.0},
}, "plot_6_own_urdf.py")

# %%
# What ``ospnn model`` says about it
# ----------------------------------
# The joints and their limits, the drive data (none in this URDF: its ``<dynamics>`` friction),
# the plant's fastest mode and the RK4 substeps it needs, the derived Functions' sizes.
print(format_summary(model_summary(config=config)))

# %%
# Simulate the three controllers with the designed gains
# ------------------------------------------------------
summary, runs = run_tracking(config)
design = summary.gain_design
print(f"gains designed from the model: position bandwidth {design.position_bandwidth:.1f} rad/s, "
      f"posture bandwidth {design.posture_bandwidth:.1f} rad/s")
for controller, metrics in summary.controllers.items():
    print(f"{controller:>3}: {metrics.status}, last period's max |error| "
          f"{metrics.steady_max_abs_error_mm.largest():.3f} mm")

# %%
model = load_model(config=config)
print("joints:", model.description.joint_names, "task rows:", model.task_dim)
fig = error_figure(runs)
plt.show()
