"""
Equal-budget tuning at a tiny budget
====================================

Every verdict at shipped gains rests on gains somebody chose. ``ospnn tune`` gives every
controller the same search: the same number of finished trials, the same sampler (Optuna's
multivariate TPE) and seed, the same training runs and torque limits, over gains relative to the
ones designed from the model. Here the shipped ``paper`` spec with a budget of a few trials, short
runs and one training and one held-out case, so that it runs in seconds; ``ospnn tune`` runs the
spec as shipped (40 trials per controller, three training cases of 20 s, five held-out cases).
Trials run as Dask tasks and are recorded in SQLite (resumable), hence the ``__main__`` guard.
"""

# %%
import os
import tempfile
from pathlib import Path

from ospnn.core.config import load_config
from ospnn.sim.tune import load_tune_spec, run_tune, tune_spec_from_dict, tune_text
from ospnn.sim.tune.outputs import convergence_figure

TINY = os.environ.get("OSPNN_EXAMPLE_SIZE") == "tiny"

shipped = load_tune_spec("paper")
data = dict(shipped.data)
data.update(name="paper-small", budget=2 if TINY else 8, batch=2 if TINY else 4, startup_trials=2 if TINY else 4,
            duration=1.0 if TINY else 4.0, training=list(data["training"][:1]),
            held_out=list(data["held_out"][2:3]))  # the paper circle; the unknown 2 kg payload
spec = tune_spec_from_dict(data, "plot_7_tune.py", name="paper-small")
print(f"{spec.name}: {', '.join(spec.controllers)}, {spec.budget} trials each in batches of {spec.batch}, "
      f"{spec.duration:g} s runs")
for controller in spec.controllers:
    print(f"  {controller}: " + ", ".join(d.name for d in spec.space[controller]))

# %%
# Tune, on the PUMA 560 in the §4.1 setting
# -----------------------------------------
if __name__ == "__main__":
    db = Path(tempfile.mkdtemp(prefix="ospnn-tune-")) / "puma560-ideal.sqlite"
    result = run_tune(spec, load_config(), "ideal", db=db, workers=1 if TINY else 2, show_progress=False)
    print(tune_text(result))

# %%
# The equal-budget picture: the best objective so far against the trial
# ----------------------------------------------------------------------
if __name__ == "__main__":
    fig = convergence_figure(result)
