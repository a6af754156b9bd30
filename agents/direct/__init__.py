"""Direct policy search: policies that map the observation (and a short history) to the action through a
feature map, and CMA-ES over their parameters on the native vector env (``train.py --algo cmaes``).

- :mod:`agents.direct.features`: the policy config, the feature map and history, the batched forward
  (:func:`~agents.direct.features.act`) and the warm-start parameters
- :mod:`agents.direct.policy`: :class:`~agents.direct.policy.DirectPolicy` (SB3's ``predict`` on raw
  observations) and its JSON policy file
- :mod:`agents.direct.config`: the CMA-ES trainer's settings and their checks
- :mod:`agents.direct.evaluator`: a population's batched evaluation (and on Ray), and its single-env reference
- :mod:`agents.direct.checkpoints`: the state a generation boundary needs (pickled) and its files
- :mod:`agents.direct.trainer`: the generation loop
- :mod:`agents.direct.algorithm`: :class:`~agents.direct.algorithm.CMAES` with ``learn`` / ``predict`` /
  ``save`` / ``load``
- :mod:`agents.direct.cli`: ``train.py --algo cmaes``
"""
