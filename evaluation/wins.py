"""The one rule for "wins" (issue 16, item 5): a policy wins against a rival when its J is lower *and* its ROP
ratio is at least the rival's minus :data:`ROP_TOLERANCE` (0.005) -- a lower J is not bought with WOB.

It applies per scenario on ``v0-test`` (an agent passes when it wins on every scenario) and on the set's mean
on ``rig-test`` (mean J and mean ROP ratio over the randomized episodes). "The best classical" rival is the
classical baseline of least J among those evaluated (per scenario, or on the set's mean).
Every table that says "passes" calls these functions.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

#: How much ROP ratio a winner may give up against its rival.
ROP_TOLERANCE = 0.005
#: Issue 16's targets for the best agent that passes, as ratios of J to the best classical rival's: per case and
#: on the IQM over the set on ``v0-test``; on the randomized set's mean and per nominal WOB on ``rig-test``.
TARGETS = {"v0-test": {"case": 0.8, "iqm": 0.6}, "rig-test": {"randomized mean": 0.5, "nominal": 0.8}}


def wins(j: float, rop: float, rival_j: float, rival_rop: float, tol: float = ROP_TOLERANCE) -> bool:
    """True when (J ``j``, ROP ratio ``rop``) beats the rival: ``j < rival_j`` and ``rop >= rival_rop - tol``.
    Any NaN (a failed or missing measurement) is not a win."""
    vals = (j, rop, rival_j, rival_rop)
    if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals):
        return False
    return j < rival_j and rop >= rival_rop - tol


def best_rival(rows: Iterable[Mapping]) -> Mapping | None:
    """The row of least J among ``rows`` (dicts with ``J``; NaN J never best), or None."""
    ok = [r for r in rows if isinstance(r.get("J"), (int, float)) and math.isfinite(r["J"])]
    return min(ok, key=lambda r: r["J"]) if ok else None


def wins_per_case(agent: Mapping[str, Mapping], rivals: Mapping[str, Mapping], tol: float = ROP_TOLERANCE
                  ) -> dict[str, bool]:
    """Per case key: does ``agent[case]`` (a row with J and rop_ratio) win against ``rivals[case]``? A case
    the agent or the rival lacks is not a win."""
    out = {}
    for case, rival in rivals.items():
        a = agent.get(case)
        out[case] = a is not None and rival is not None and wins(a["J"], a["rop_ratio"], rival["J"],
                                                                rival["rop_ratio"], tol)
    return out


def passes_every_case(agent: Mapping[str, Mapping], rivals: Mapping[str, Mapping], tol: float = ROP_TOLERANCE
                      ) -> bool:
    """The v0-test verdict: the agent wins on every case (and there is at least one)."""
    w = wins_per_case(agent, rivals, tol)
    return bool(w) and all(w.values())


__all__ = ["ROP_TOLERANCE", "TARGETS", "wins", "best_rival", "wins_per_case", "passes_every_case"]
