"""Deprecated alias (one release) of :mod:`agents.direct` (CMA-ES: :mod:`agents.direct.config`,
:mod:`~agents.direct.evaluator`, :mod:`~agents.direct.trainer`, :mod:`~agents.direct.algorithm`,
:mod:`~agents.direct.cli`), kept so that checkpoints pickled before the move still load."""

from agents.direct.checkpoints import SeededRandn, TrainState  # noqa: F401
