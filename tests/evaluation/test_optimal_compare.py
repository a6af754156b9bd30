"""evaluation.optimal.compare (issue 18): every policy against J* from the cache -- the best classical baseline
and agent, J / J*, a policy below J* flagged (a search failure only at an ROP ratio >= J*'s floor), and which part
of J (start or steady state) each agent wins."""

from __future__ import annotations

import json
from dataclasses import asdict

import pytest

from drill_env import ENV_ID
from evaluation import optimal as O
from evaluation.optimal import compare as C


def _entry(out, problem, J, floor):
    path, settings = O.cache_path(out, problem, 2.0, None, None)
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"problem": asdict(problem), "J_star": J, "rop_ratio": floor, "rop_floor": floor,
                                "best_classical": "observer-lqr-tuned",
                                "starts": {"observer-lqr-tuned": {"J": 0.02, "rop_ratio": floor}},
                                "settings": settings}))


def _row(policy, J, rop, js, jss):
    return {"policy": policy, "wob_kn": 120.0, "J": J, "rop_ratio": rop, "J_start": js, "J_steady": jss,
            "J_start_share": 0.5}


def test_case_ratios_below_jstar_and_parts(tmp_path):
    _entry(tmp_path, O.Problem(ENV_ID, 120.0, startup="off_bottom"), 0.018, 0.98)
    rows = [_row("observer-lqr-tuned", 0.020, 0.98, 0.20, 0.005), _row("dynwob-tuned", 0.040, 0.99, 0.40, 0.004),
            _row("sac", 0.017, 0.90, 0.15, 0.010),  # below J* but at a lower ROP: not comparable
            _row("cmaes_v0", 0.015, 0.985, 0.25, 0.001)]  # below J* at ROP >= the floor: the search is weak
    c = C.case(rows, ENV_ID, "off_bottom", 120.0, tmp_path)
    assert c["J_star"] == 0.018 and c["best_classical"] == "observer-lqr-tuned" and c["best_agent"] == "cmaes_v0"
    assert c["best_fair_agent"] == "cmaes_v0" and c["best_fair_agent_wins"] is True
    by = {r["policy"]: r for r in c["policies"]}
    assert by["observer-lqr-tuned"]["J_over_jstar"] == pytest.approx(0.020 / 0.018)
    assert by["sac"]["below_jstar"] and not by["sac"]["below_jstar_feasible"]
    assert by["cmaes_v0"]["below_jstar_feasible"]
    assert by["sac"]["parts_won"] == "start" and by["cmaes_v0"]["parts_won"] == "steady"
    assert by["dynwob-tuned"]["parts_won"] is None  # classical: not scored against itself
    lines = C.below_lines([c])
    assert len(lines) == 2 and "too weak" in lines[1] and "not comparable" in lines[0]
    assert "start 1/1, steady 0/1" in C.parts_table([c])
    assert ("| v0 | off-bottom | 120 | 1.800 | `observer-lqr-tuned` | 2.00 | 1.11 | `cmaes_v0` | 1.50 | 0.985 (0.980) "
            "| 0.83 | `cmaes_v0` |") in C.summary_table([c])


def test_missing_jstar_is_said(tmp_path):
    c = C.case([_row("pi", 0.05, 0.97, 0.5, 0.01)], ENV_ID, "on_bottom", 120.0, tmp_path)
    assert c["J_star"] is None and c["policies"][0]["J_over_jstar"] is None
    assert "Not in the cache" in C.jstar_note([c], tmp_path) and "v0 on_bottom 120 kN" in C.jstar_note([c], tmp_path)
    assert C.below_lines([c])[0].startswith("- none")


def test_every_registry_baseline_is_a_start():
    from baselines.registry import BASELINES

    assert set(O.CLASSICAL) == set(BASELINES)
    for env, starts in O.STARTS.items():
        assert set(O.CLASSICAL) <= set(starts), env
