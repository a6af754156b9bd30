"""The one function both backends run on a chunk of grid points: a batched kernel call, failures isolated.

Point status: :mod:`baselines.sweep.status`. Failed points have NaN metrics and a ``reason``.
"""

from __future__ import annotations

import warnings

import numpy as np

from drill_env.metrics import METRIC_NAMES, undefined_metrics
from drill_env.params import Controller, Scenario

from .grid import SAMPLE_DT
from .policy_points import evaluate_policy_points
from .status import STATUS_BAD_J, STATUS_ERROR, STATUS_NONFINITE, STATUS_OK

__all__ = ["evaluate_points", "STATUS_OK", "STATUS_NONFINITE", "STATUS_BAD_J", "STATUS_ERROR"]


def _simulate(wob, kp, ki, kw, *, rpm, t_end, initial_rpm, dt, string, law) -> dict[str, np.ndarray]:
    from drill_env.simulate import simulate_metrics

    scenarios = [Scenario(wob_kn=float(w), rpm=rpm, initial_rpm=initial_rpm, t_end=t_end) for w in wob]
    controllers = [Controller(kp=float(a), ki=float(b), kw_kns=float(c))
                   for a, b, c in zip(kp, ki, kw, strict=True)]
    # systems per kernel call: simulate_metrics' chunk, within its memory budget for the recorded samples
    kwargs = {"string": string, "law": law, "t_end": t_end, "sample_dt": SAMPLE_DT}
    if dt is not None:
        kwargs["dt"] = dt
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        return simulate_metrics(scenarios, controllers, **kwargs)


def evaluate_points(wob_kn, kp, ki, kw, *, baseline: str = "pi", **sim) -> dict:
    """Metrics of a batch of grid points: every ``METRIC_NAMES`` array, ``status`` (int8) and ``reason``.

    ``baseline`` "pi": ``kp``, ``ki``, ``kw`` are the gains of eq. (3)/(4) on the kernel (below). Another
    baseline: ``kp`` and ``ki`` are its two swept parameters, run through the native vector env by
    :func:`baselines.sweep.policy_points.evaluate_policy_points` (``kw`` must be 0).

    One batched kernel call. Points that fail are isolated: their metrics are NaN and ``reason`` says why.
    When any point of the batch went non-finite, the others are simulated again without it, so that no
    failure can leak into the metrics of its batch-mates (the batch shares one recorded time axis).
    """
    if baseline != "pi":
        from drill_env.params import BitRockLaw

        law = sim.get("law") or BitRockLaw()
        src = ["eq6" if law.uses_fit(float(w), False) else "table2" for w in np.atleast_1d(wob_kn)]
        return evaluate_policy_points(baseline, wob_kn, kp, ki, rpm=sim["rpm"], t_end=sim["t_end"],
                                      initial_rpm=sim["initial_rpm"], friction_source=src)
    wob_kn, kp, ki, kw = (np.asarray(a, dtype=float) for a in (wob_kn, kp, ki, kw))
    n = wob_kn.size
    out = {name: np.full(n, np.nan) for name in METRIC_NAMES}
    status = np.zeros(n, dtype=np.int8)
    reason = [""] * n

    undefined = undefined_metrics(sim["t_end"])  # the J split of a short horizon: NaN by definition

    def run(idx: np.ndarray) -> None:
        if idx.size == 0:
            return
        try:
            m = _simulate(wob_kn[idx], kp[idx], ki[idx], kw[idx], **sim)
        except Exception as exc:  # noqa: BLE001 -- a failing point must not stop the sweep
            if idx.size == 1:
                status[idx[0]] = STATUS_ERROR
                reason[idx[0]] = f"{type(exc).__name__}: {exc}".replace("\n", " ")
                return
            half = idx.size // 2
            run(idx[:half])
            run(idx[half:])
            return
        st = np.asarray(m["status"])
        bad = st != 0
        if bad.any():
            for i, s in zip(idx[bad], st[bad], strict=True):
                status[i] = STATUS_NONFINITE
                reason[i] = f"non-finite state (kernel status {int(s)})"
            run(idx[~bad])  # again without the failed points
            return
        for name in METRIC_NAMES:
            out[name][idx] = m[name]
        for j, i in enumerate(idx):
            off = [name for name in METRIC_NAMES if not np.isfinite(m[name][j]) and name not in undefined]
            if off:  # the metrics are finite for every finished run; a defect if not, never hidden
                status[i] = STATUS_BAD_J
                reason[i] = ", ".join(f"{name} is {m[name][j]}" for name in off) + \
                    " although the kernel state stayed finite"
                for name in METRIC_NAMES:
                    out[name][i] = np.nan

    run(np.arange(n))
    out["status"] = status
    out["reason"] = reason
    return out
