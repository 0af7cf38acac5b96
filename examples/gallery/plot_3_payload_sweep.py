"""
A payload sweep on Dask, read back with pandas
==============================================

A sweep is a spec: a base configuration, the controllers, the axes. Here one grid axis, the mass
of an unknown payload at the end effector (plant only: no controller's model knows it), for the
three controllers. :func:`ospnn.sim.sweep.run_sweep` runs every (point, controller) on a Dask
``LocalCluster`` and records each run as one row of an SQLite file; :func:`ospnn.sim.sweep.read_sweep`
returns the rows as a pandas DataFrame. ``ospnn sweep SPEC.toml`` is the same from the command
line, and ``ospnn study payload`` is this study at the report's size.

The cluster's workers are processes that import this script again, so the work stays under
``if __name__ == "__main__":``.
"""

# %%
import os
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

from ospnn.sim.sweep import load_spec, plan_sweep, read_sweep, run_sweep, spec_from_dict

TINY = os.environ.get("OSPNN_EXAMPLE_SIZE") == "tiny"
masses = [0.0, 2.0] if TINY else [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
seconds = 1.5 if TINY else 8.0

spec = spec_from_dict({
    "name": "payload-example",
    "controllers": ["id", "pdg", "nn"],
    "base": {"trajectory": {"duration": seconds, "nn_duration": seconds}},
    "axis": [{"key": "plant.payload.mass", "values": masses}],
}, "plot_3_payload_sweep.py")
plan = plan_sweep(spec)
print(plan.describe())

# %%
# A spec is a TOML file as often: the shipped ones load by name (``sim/specs/kappa.toml``, the NN's
# κ against an unknown payload), and planning one runs nothing.
print(plan_sweep(load_spec("kappa")).describe())

# %%
# Run it
# ------
# ``workers=2``: two single-threaded worker processes; ``scheduler="tcp://host:8786"`` would use an
# existing cluster instead (see the guide's "Sweeps and studies").
if __name__ == "__main__":
    db = Path(tempfile.mkdtemp(prefix="ospnn-payload-")) / "payload-example.sqlite"
    result = run_sweep(plan, db, workers=1 if TINY else 2, show_progress=False)
    print(result)

# %%
# Read the rows back with pandas
# ------------------------------
# One row per run; a column per swept key, named by the key; the error figures in mm.
if __name__ == "__main__":
    runs = read_sweep(db)
    print(runs[["controller", "plant.payload.mass", "status", "steady_max_abs_error_mm_x",
                "steady_max_abs_error_mm_z"]].to_string(index=False))
    print(runs.groupby(["controller", "plant.payload.mass"])["rms_error_mm_x"].mean())
    worst = runs.assign(worst_mm=runs[["steady_max_abs_error_mm_x", "steady_max_abs_error_mm_y",
                                       "steady_max_abs_error_mm_z"]].max(axis=1))
    table = worst.pivot(index="plant.payload.mass", columns="controller", values="worst_mm")
    print(table)

# %%
# The figure: the last period's worst-axis error against the payload
if __name__ == "__main__":
    names = {"id": "inverse dynamics", "pdg": "PD + gravity", "nn": "NN"}
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for controller in ("id", "pdg", "nn"):
        ax.semilogy(table.index, table[controller], "o-", label=names[controller])
    ax.set_xlabel("payload mass (kg), unknown to the controllers")
    ax.set_ylabel("last period's max |error| (mm)")
    ax.set_title(f"PUMA 560, {seconds:g} s runs")
    ax.legend()
    fig.tight_layout()
    plt.show()
