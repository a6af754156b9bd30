"""Sweep points of the discrete-time baselines (SoftSpeed, Z-Torque) through the native vector env.

The industrial controllers are policies on the surface observation, not kernel PI gains: a chunk of grid
points is one ``gymnasium.make_vec("DrillString-v0", num_envs=n)`` per WOB in the chunk (every sub-env
shares the env kwargs), stepped with ONE batched ``predict`` per tick whose parameters are arrays of shape
(n,) -- row i holds grid point i's two parameters. The metrics are :func:`drill_env.rollout.run_episodes`'s
(J over the whole episode, as ``evaluate.py``), so a sweep point equals an ``evaluate``-style episode of
that policy.

:data:`baselines.sweep.grid.AXES` names the two swept parameters of every baseline (the CSV columns, the
plot axes, the keys of the summary's optimum).
"""

from __future__ import annotations

import numpy as np

from drill_env.metrics import METRIC_NAMES

from .grid import AXES
from .status import STATUS_ERROR, STATUS_NONFINITE, STATUS_OK

__all__ = ["evaluate_policy_points"]


def _factory(baseline: str):
    from baselines.softspeed import SoftSpeedPolicy
    from baselines.ztorque import ZTorquePolicy

    return {"softspeed": SoftSpeedPolicy, "ztorque": ZTorquePolicy}[baseline]


def evaluate_policy_points(baseline: str, wob_kn, x, y, *, rpm: float, t_end: float, initial_rpm: float,
                           friction_source, control_dt: float = 0.01) -> dict:
    """Metrics of grid points of ``baseline`` (``x``, ``y``: its two parameters per point), per point.

    ``friction_source``: one law name for every point, or an array of them (one per point, by WOB panel).
    Returns every ``METRIC_NAMES`` array, ``status`` (int8: 0 ok, 1 non-finite state, 3 an exception) and
    ``reason``, as :func:`baselines.sweep.points.evaluate_points` does.
    """
    from drill_env.rollout import run_episodes

    wob_kn, x, y = (np.asarray(a, dtype=float) for a in (wob_kn, x, y))
    n = wob_kn.size
    law = np.broadcast_to(np.asarray(friction_source, dtype=object), (n,))
    out = {name: np.full(n, np.nan) for name in METRIC_NAMES}
    status = np.zeros(n, dtype=np.int8)
    reason = [""] * n
    x_name, y_name = AXES[baseline][0][0], AXES[baseline][1][0]
    cls = _factory(baseline)
    keys = sorted({(float(w), str(s)) for w, s in zip(wob_kn, law, strict=True)})
    for w, src in keys:
        idx = np.flatnonzero((wob_kn == w) & (law == src))
        kw = {"wob_kn": w, "rpm": rpm, "initial_rpm": initial_rpm, "t_end": t_end, "friction_source": src,
              "control_dt": control_dt}
        try:
            m = run_episodes(None, num_envs=idx.size, env_kwargs=kw,
                             make_policy=lambda v, idx=idx: cls.for_env(v, **{x_name: x[idx], y_name: y[idx]}))
        except Exception as exc:  # noqa: BLE001 -- a failing group must not stop the sweep
            status[idx] = STATUS_ERROR
            for i in idx:
                reason[i] = f"{type(exc).__name__}: {exc}".replace("\n", " ")
            continue
        failed = np.asarray(m["failed"], dtype=bool)
        for name in METRIC_NAMES:
            out[name][idx] = np.where(failed, np.nan, m[name])
        status[idx] = np.where(failed, STATUS_NONFINITE, STATUS_OK)
        for j, i in enumerate(idx):
            if failed[j]:
                reason[i] = "non-finite state (the env terminated the episode)"
    out["status"] = status
    out["reason"] = reason
    return out
