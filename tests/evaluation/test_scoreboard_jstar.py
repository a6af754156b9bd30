"""The scoreboard's J / J* columns (issue 18): read from evaluation.optimal's cache (nothing searched), the lowest
J* over the cached searches of a problem, current code preferred, and one line naming what the cache lacks."""

from __future__ import annotations

import json
from dataclasses import asdict

import pytest

from drill_env import ENV_ID, RIG_ENV_ID
from evaluation import optimal as O
from evaluation.scoreboard import board as B
from evaluation.scoreboard import render as R


def _entry(out, problem: O.Problem, J: float, seed: int = 0, code: str | None = None) -> None:
    """A cache entry as :func:`evaluation.optimal.run` writes it (only the fields the lookup reads)."""
    path, settings = O.cache_path(out, problem, 2.0, None, None, seed)
    if code is not None:
        settings = {**settings, "code": code}
        path = path.with_name(path.stem + "_stale.json")
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"problem": asdict(problem), "J_star": J, "rop_ratio": 0.98,
                                "best_classical": "observer-lqr-tuned",
                                "starts": {"observer-lqr-tuned": {"J": 0.0188, "rop_ratio": 0.98}},
                                "settings": settings}))


def _section(env_jstar=None):
    rows = []
    for w in (100.0, 120.0):
        rows += [{"policy": "observer-lqr-tuned", "wob_kn": w, "J": 0.020, "kind": "baseline",
                  "best_baseline": "observer-lqr-tuned", "J_ratio": 1.0, "rop_ratio": 0.98},
                 {"policy": "sac", "wob_kn": w, "J": 0.030, "kind": "agent", "best_baseline": "observer-lqr-tuned",
                  "J_ratio": 1.5, "rop_ratio": 0.95}]
    return {"rows": rows, "best_baseline": [{"wob_kn": w, "policy": "observer-lqr-tuned", "J": 0.02,
                                             "rop_ratio": 0.98} for w in (100.0, 120.0)]}


def test_ratio_to_jstar_from_the_cache_and_missing_is_one_line(tmp_path):
    _entry(tmp_path, O.Problem(ENV_ID, 100.0), 0.016)
    sec = _section()
    B.add_jstar(sec, ENV_ID, (100.0, 120.0), 100.0, 100.0, tmp_path)
    at100 = {r["policy"]: r for r in sec["rows"] if r["wob_kn"] == 100.0}
    assert at100["sac"]["J_star_ratio"] == pytest.approx(0.030 / 0.016)
    assert at100["observer-lqr-tuned"]["J_star_ratio"] == pytest.approx(0.020 / 0.016)  # best classical / J*
    assert all(r["J_star_ratio"] is None for r in sec["rows"] if r["wob_kn"] == 120.0)
    msg = sec["jstar_missing"]
    assert "\n" not in msg and "lacks v0_120kN_100rpm" in msg and "v0_100kN" not in msg
    assert "python -m evaluation.optimal --env DrillString-v0 --wob-kn 120" in msg
    assert [e["wob_kn"] for e in sec["jstar"]] == [100.0] and sec["jstar"][0]["stale"] is False
    table = R.agent_table({"v0": sec, "policies": []})
    assert "| J / J* |" in table and "1.88" in table and "1.25" in table
    grid = R.j_grid(sec["rows"], {}, (100.0, 120.0), sec["jstar"])
    assert "| J* (upper bound) | 1.60 | – |" in grid and "[x1.88 J*]" in grid
    assert "lacks" in R.jstar_note(sec) and "upper bound" in R.jstar_note(sec)


def test_lookup_takes_the_lowest_jstar_of_current_code_and_flags_stale(tmp_path):
    p = O.Problem(RIG_ENV_ID, 140.0)
    _entry(tmp_path, p, 0.040, seed=0)
    _entry(tmp_path, p, 0.038, seed=1)
    _entry(tmp_path, p, 0.010, seed=2, code="0" * 16)  # other code: ignored while current entries exist
    c = O.lookup(tmp_path, p)
    assert c.J_star == 0.038 and c.search_seeds == (0, 1) and not c.stale
    q = O.Problem(RIG_ENV_ID, 160.0)
    _entry(tmp_path, q, 0.05, seed=0, code="0" * 16)
    s = O.lookup(tmp_path, q)
    assert s.J_star == 0.05 and s.stale
    # another start, horizon or rpm is another problem
    assert O.lookup(tmp_path, O.Problem(RIG_ENV_ID, 140.0, startup="off_bottom")) is None
    assert O.lookup(tmp_path, O.Problem(RIG_ENV_ID, 140.0, t_end=10.0)) is None


def test_rig_section_table_and_bad_section():
    sec = _section()
    board = {"v0": {"rows": []}, "rig": {"nominal": sec}, "policies": []}
    assert "observer-lqr-tuned" in R.agent_table(board, section="rig")
    with pytest.raises(ValueError, match="allowed: v0, rig"):
        R.agent_table(board, section="x")
