"""The learners for DrillString-v0 (SB3 and direct policy search): what ``train.py`` is built from, one job a
module. Episodes are :mod:`drill_env.rollout`'s; comparing policies is :mod:`evaluation`'s.

- :mod:`agents.config`: ``key=value`` (and rl-zoo ``key:value``) flags, the hyperparameter YAML (ours or
  zoo's flat sections, ``lin_`` schedules), a run's ``config.yml``, SB3 kwargs and their checked ranges
- :mod:`agents.envs`: env kwargs checks, single envs, the training VecEnv (native / dummy / subproc) and
  the evaluation env
- :mod:`agents.sb3.vec_adapter`: an SB3 ``VecEnv`` on a Gymnasium vector env (SB3 on the native vector env)
- :mod:`agents.rundir`: run-folder file names, checkpoints, the settings a saved model carries, the
  recorded command line
- :mod:`agents.loading`: the one loader of saved agents (SB3 run folder, pretrained folder, zip or rl-zoo run,
  or a direct policy file), ready to act on raw observations
- :mod:`agents.predictor`: the one protocol of a policy acting on raw observations, and an SB3 model behind
  its observation history and VecNormalize statistics
- :mod:`agents.sb3.callbacks`: SB3 callbacks (paper-scenario evaluation, periodic checkpoints, clean stop on
  SIGINT / SIGTERM)
- :mod:`agents.sb3.warmup`: SAC with PI warm-up exploration
- :mod:`agents.zoo`: our hyperparameters for ``python -m rl_zoo3.train -conf agents.zoo.<algo>``
- :mod:`agents.ship`: copy a run into ``agents/pretrained/``
- :mod:`agents.direct`: direct policy search (CMA-ES, ``train.py --algo cmaes``)
"""
