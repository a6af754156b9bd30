"""Point estimates with 95 % stratified-bootstrap intervals, through ``rliable`` (Agarwal et al. 2021, the
field's convention for reporting RL results over few runs).

A score matrix has shape (runs, tasks): training seeds x paper WOBs for the seed spread, randomized
episodes x WOBs on the rig. The bootstrap resamples runs within each task (``StratifiedBootstrap``).
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass

import numpy as np

#: Aggregates by name: rliable's mean and interquartile mean (25 % trimmed mean over all runs and tasks).
AGGREGATES = ("mean", "iqm")
#: Bootstrap defaults: replications (rliable's examples use 2,000 to 50,000), interval, percentile method.
DEFAULT_REPS = 2000
CONFIDENCE = 0.95
METHOD = "percentile"


@dataclass(frozen=True)
class Estimate:
    """A point estimate and its 95 % interval [lo, hi]."""

    value: float
    lo: float
    hi: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def _aggregate(name: str):
    from rliable import metrics

    funcs = {"mean": metrics.aggregate_mean, "iqm": metrics.aggregate_iqm}
    if name not in funcs:
        raise ValueError(f"aggregate = {name!r} is not allowed; allowed: {', '.join(AGGREGATES)}")
    return funcs[name]


def interval(scores, aggregate: str = "iqm", reps: int = DEFAULT_REPS, seed: int = 0) -> Estimate:
    """``aggregate`` of a (runs, tasks) score matrix (a 1-d array is one task) and its 95 % stratified
    bootstrap interval: ``rliable.library.get_interval_estimates``, reproducible for a given ``seed`` (NumPy's
    global generator, which rliable's resampling uses, is seeded for the call and restored afterwards)."""
    from rliable import library as rly

    x = np.asarray(scores, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.size == 0:
        raise ValueError(f"a score matrix (runs, tasks) is needed, got shape {np.shape(scores)}")
    func = _aggregate(aggregate)
    # rliable 1.2.0's StratifiedBootstrap.update_indices draws with NumPy's *global* generator
    # (np.random.choice), whatever random_state says: seed it for a reproducible interval, then restore it
    saved = np.random.get_state()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002
    try:
        with warnings.catch_warnings():  # arch's notice that rliable still passes a RandomState
            warnings.filterwarnings("ignore", message=r"random_state is deprecated", category=FutureWarning)
            point, ci = rly.get_interval_estimates(
                {"x": x}, lambda s: np.array([func(s)]), method=METHOD, reps=int(reps),
                confidence_interval_size=CONFIDENCE, random_state=np.random.RandomState(seed),
            )
    finally:
        np.random.set_state(saved)  # noqa: NPY002
    return Estimate(float(point["x"][0]), float(ci["x"][0][0]), float(ci["x"][1][0]))


def mean_std(values) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof 1; 0 for a single value)."""
    v = np.asarray(values, dtype=float).ravel()
    return float(np.mean(v)), float(np.std(v, ddof=1)) if v.size > 1 else 0.0
