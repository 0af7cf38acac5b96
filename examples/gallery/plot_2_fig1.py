"""
Simulate the three controllers: the paper's Fig. 1
==================================================

:func:`ospnn.sim.tracking.run_tracking` runs the compiled closed loop of each controller on the
configured circle (the PUMA 560 at the defaults: the paper's §4.1) and returns the typed
summary and every run's log. :func:`ospnn.sim.figures.error_figure` draws the x, y, z position
error against time, one panel per controller, as in the paper's Fig. 1. ``ospnn simulate``
does the same from the command line.
"""

# %%
import os

import matplotlib.pyplot as plt

from ospnn.core.config import load_config
from ospnn.sim.figures import error_figure
from ospnn.sim.metrics import table1_text
from ospnn.sim.tracking import run_tracking

TINY = os.environ.get("OSPNN_EXAMPLE_SIZE") == "tiny"

config = load_config()  # the defaults: inverse dynamics and PD + gravity for 15 s, the NN for 60 s
if TINY:
    config = config.updated({"trajectory": {"duration": 2.0, "nn_duration": 2.0}})
summary, runs = run_tracking(config)

# %%
# Table 1 beside the paper's
# --------------------------
# The figures are :class:`~ospnn.sim.metrics.RunMetrics` (mm); ``summary.to_dict()`` is what
# ``ospnn simulate`` writes as ``summary.json``.
print(table1_text(summary.controllers))
nn = summary.controllers["nn"].steady_max_abs_error_mm  # an AxisErrors: x, y, z (mm)
print(f"NN, the last period's maximum absolute error: x {nn.x:.3f}, y {nn.y:.3f}, z {nn.z:.3f} mm")

# %%
# Fig. 1
# ------
# ``runs`` holds each :class:`~ospnn.sim.compiled.RunResult`: ``t`` (s), ``q``, ``e`` (pose error,
# m and rad), ``tau`` (N m), ...
fig = error_figure(runs)
plt.show()
