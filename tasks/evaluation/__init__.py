"""Evaluation harness of the landing task: seeded trials of a batched controller, their metrics and reports.

- :mod:`.trials`: the :class:`~.trials.Controller` protocol and :func:`~.trials.run_trials` (the first episode of
  each of N parallel envs is one trial), with :class:`~.trials.TrialObserver` hooks;
- :mod:`.metrics`: per-trial outcomes, failure modes, Wilson intervals and the per-scenario aggregate;
- :mod:`.report`: Markdown tables and the ``play.json`` / ``play.md`` / ``play.csv`` / ``trials.csv`` files;
- :mod:`.observers`: recorders of the first trials (animated USD stage, landing-path plots);
- :mod:`.plots`: the matplotlib figures.

It knows the task (``env.obs_layouts``, ``env.last_episode``, ``env.world``) and nothing of how a controller
is made; :mod:`rl.evaluate` adds trained policies and the Lee-EKF baseline.
"""

from .metrics import FAILURE_MODES, per_trial_rows, trial_metrics, trial_outcomes, wilson_interval
from .report import failure_table, markdown_table, write_outputs
from .trials import RECORD_KEYS, Controller, TrialObserver, run_trials

__all__ = ["FAILURE_MODES", "RECORD_KEYS", "Controller", "TrialObserver", "failure_table", "markdown_table",
           "per_trial_rows", "run_trials", "trial_metrics", "trial_outcomes", "wilson_interval", "write_outputs"]
