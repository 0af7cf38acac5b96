"""Equal-budget tuning (``ospnn tune``): every controller gets the same search over gains
relative to the model-derived ones, trials evaluated as Dask tasks, recorded in SQLite.

* :mod:`~ospnn.sim.tune.spec`: the spec (budget, batches, seed, spaces, training and held-out cases);
* :mod:`~ospnn.sim.tune.trials`: a trial's configuration and objective;
* :mod:`~ospnn.sim.tune.database`: the trials' SQLite file;
* :mod:`~ospnn.sim.tune.driver`: the search (Optuna TPE by ask and tell), the held-out runs;
* :mod:`~ospnn.sim.tune.outputs`: tuned scenario files, figures, the text table.
"""

from ospnn.sim.tune.database import TuneDatabase, read_trials, study_name
from ospnn.sim.tune.driver import HeldOutRun, TunedController, TuneResult, run_tune, tune_many
from ospnn.sim.tune.outputs import tune_text, tuned_file_name, write_figures, write_tuned
from ospnn.sim.tune.spec import (
    DEFAULT_SPEC, TUNABLE_KEYS, Dimension, TuneSpec, TuneSpecError, load_tune_spec, tune_spec_from_dict,
)
from ospnn.sim.tune.trials import PENALTY_MM, SETTINGS, trial_config, tuning_base

__all__ = [
    "DEFAULT_SPEC", "PENALTY_MM", "SETTINGS", "TUNABLE_KEYS", "Dimension", "HeldOutRun", "TuneDatabase", "TuneResult",
    "TuneSpec", "TuneSpecError", "TunedController", "load_tune_spec", "read_trials", "run_tune", "study_name",
    "trial_config", "tune_many", "tune_spec_from_dict", "tune_text", "tuned_file_name", "tuning_base",
    "write_figures", "write_tuned",
]
