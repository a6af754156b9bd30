"""The evaluation layer: every policy side by side -- classical baselines (:mod:`baselines`) and saved agents
(:mod:`agents`) -- on the same scenarios, seeds and bit-rock law. It sits above both
(``drill_env <- baselines <- agents <- evaluation <- scripts``); nothing below imports it.

- :mod:`evaluation.plan`: policy resolution (baseline names, agent folders, ``module:Name`` objects) and the
  plan of cases and seeds, checked before any episode runs
- :mod:`evaluation.run`: the episodes of a plan (batched on the native vector env through
  :mod:`drill_env.rollout`), one row of metrics per policy, case and episode, the means per case
- :mod:`evaluation.suites`: ``evaluate.py --suite NAME``, every policy on a benchmark suite of
  :mod:`drill_env.protocol` (its cases, env kwargs and seeds), its tables and verdict
- :mod:`evaluation.wins`: the one rule for "wins" (lower J, ROP ratio >= the rival's - 0.005)
- :mod:`evaluation.report`: results.csv, table.md, report.md and the plots
- :mod:`evaluation.animation`: an episode as a GIF / MP4 (``evaluate.py --render``)
- :mod:`evaluation.cli`: ``evaluate.py``'s parser and run
- :mod:`evaluation.baseline_table`: the classical baselines on one law (``python -m evaluation.baseline_table``;
  ``python -m baselines.table`` is its alias for one release)
- :mod:`evaluation.time_to_beat`: the best baseline's J per WOB and a training run's first generation /
  step that beats it
- :mod:`evaluation.scoreboard`: every shipped agent against every baseline (``python -m evaluation.scoreboard``;
  ``python -m agents.scoreboard`` is its alias for one release)
"""
