"""
A model-error study: how much does inverse dynamics lose to a wrong model?
==========================================================================

The ``model-error`` study draws every dynamic parameter of the controllers' model (masses, first
moments, inertias, armatures) as the robot's times (1 + σ N(0, 1)), σ = 5, 10, 20 and 30 %, and
runs inverse dynamics and PD + gravity with it (the NN uses no model). The report runs it with
50 draws per σ; here fewer (``size``). :func:`ospnn.sim.comparison.run_studies` runs it on Dask
like any sweep, resumes from its SQLite file, and returns a
:class:`~ospnn.sim.comparison.StudyResult` per study: its rows as a DataFrame and a summary
per group. ``ospnn study model-error --size N`` is the command.
"""

# %%
import os
import tempfile

import matplotlib.pyplot as plt

from ospnn.core.config import load_config
from ospnn.sim.comparison import run_studies

TINY = os.environ.get("OSPNN_EXAMPLE_SIZE") == "tiny"
draws = 2 if TINY else 10
config = load_config()  # the study lays its own axes over this configuration
if TINY:
    config = config.updated({"trajectory": {"duration": 1.5}})

if __name__ == "__main__":
    out = tempfile.mkdtemp(prefix="ospnn-studies-")
    study = run_studies(config, out, names=("model-error",), size=draws, workers=1 if TINY else 2,
                        show_progress=False)["model-error"]
    print(study.title, "-", study.question)
    print(f"{study.runs} runs, {study.completed} completed, in {study.db}")

# %%
# The summary per σ and controller
# --------------------------------
# Each :class:`~ospnn.sim.comparison.GroupSummary` holds the median and the maximum of the last
# period's maximum absolute error over the draws (mm).
if __name__ == "__main__":
    for group in study.summary:
        print(f"σ = {group.group['model_error.relative_std']:>4}  {group.controller:>3}: "
              f"median {group.median_steady_mm:.3f} mm, worst draw {group.max_steady_mm:.3f} mm "
              f"({group.completed}/{group.runs} completed)")

# %%
# Every draw
# ----------
if __name__ == "__main__":
    frame = study.frame.assign(worst_mm=study.frame[["steady_max_abs_error_mm_x", "steady_max_abs_error_mm_y",
                                                     "steady_max_abs_error_mm_z"]].max(axis=1))
    sigmas = sorted(frame["model_error.relative_std"].unique())
    fig, ax = plt.subplots(figsize=(6.5, 3.5))
    for offset, (controller, label) in zip((-0.012, 0.012), (("id", "inverse dynamics"), ("pdg", "PD + gravity"))):
        rows = frame[frame["controller"] == controller]
        ax.boxplot([rows[rows["model_error.relative_std"] == s]["worst_mm"].dropna() for s in sigmas],
                   positions=[s + offset for s in sigmas], widths=0.018, manage_ticks=False,
                   patch_artist=True, boxprops={"facecolor": "C0" if controller == "id" else "C1"})
        ax.plot([], [], "s", color="C0" if controller == "id" else "C1", label=label)
    ax.set_xticks(sigmas, [f"{100 * s:g} %" for s in sigmas])
    ax.set_yscale("log")
    ax.set_xlabel("model error σ per parameter")
    ax.set_ylabel("last period's max |error| (mm)")
    ax.set_title(f"{draws} draws per σ")
    ax.legend()
    fig.tight_layout()
    plt.show()
