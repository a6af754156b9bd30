"""SB3 agents for DrillString-v0: what ``train.py`` and ``evaluate.py`` are built from, one job a module.

- :mod:`agents.config`: ``key=value`` (and rl-zoo ``key:value``) flags, the hyperparameter YAML (ours or
  zoo's flat sections, ``lin_`` schedules), a run's ``config.yml``, SB3 kwargs and their checked ranges
- :mod:`agents.envs`: env kwargs checks, single envs, the training VecEnv (native / dummy / subproc) and
  the evaluation env
- :mod:`agents.vec_adapter`: an SB3 ``VecEnv`` on a Gymnasium vector env (SB3 on the native vector env)
- :mod:`agents.rundir`: run-folder file names, checkpoints, the settings a saved model carries, the
  recorded command line
- :mod:`agents.loading`: a saved agent (run folder, pretrained folder, zip or rl-zoo run) ready to act
- :mod:`agents.episodes`: recorded episodes (single env or vector env) and their metrics
- :mod:`agents.callbacks`: SB3 callbacks (paper-scenario evaluation, periodic checkpoints, clean stop on
  SIGINT / SIGTERM)
- :mod:`agents.warmup`: SAC with PI warm-up exploration
- :mod:`evaluation.plan`, :mod:`evaluation.report`: policies side by side on the same scenarios, and what is written
- :mod:`evaluation.animation`: an episode as a GIF / MP4 (``evaluate.py --render``)
- :mod:`agents.zoo`: our hyperparameters for ``python -m rl_zoo3.train -conf agents.zoo.<algo>``
- :mod:`agents.ship`: copy a run into ``agents/pretrained/``
- :mod:`agents.cmaes`, :mod:`agents.direct_policy`: direct policy search (``train.py --algo cmaes``)
"""
