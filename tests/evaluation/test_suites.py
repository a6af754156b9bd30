"""evaluate.py --suite (evaluation.suites), the one rule for "wins" (evaluation.wins) on made-up numbers,
--policy module:Name, and the tuning's pass-through of a context's friction factors and string length."""

from __future__ import annotations

import csv
import json
import math
import sys
import types

import pytest

from drill_env.protocol import PROTOCOL_NAME, PROTOCOL_VERSION, suite
from evaluation.cli import main as evaluate_main
from evaluation.suites import groups, suite_plan, verdict
from evaluation.wins import ROP_TOLERANCE, best_rival, passes_every_case, wins, wins_per_case
from tests.conftest import one_line

# --------------------------------------------------------------------------------------------------
# the rule, on made-up numbers


@pytest.mark.parametrize(
    ("j", "rop", "rival_j", "rival_rop", "expected"),
    [
        (0.10, 0.95, 0.20, 0.95, True),  # lower J, same ROP
        (0.10, 0.945, 0.20, 0.95, True),  # ROP down by exactly the tolerance
        (0.10, 0.9449, 0.20, 0.95, False),  # ... by a little more: bought with WOB
        (0.20, 0.99, 0.20, 0.95, False),  # equal J is not lower
        (0.25, 0.99, 0.20, 0.95, False),  # higher J
        (0.10, 1.20, 0.20, 0.95, True),  # more ROP is fine
        (math.nan, 0.95, 0.20, 0.95, False),  # a failed measurement never wins
        (0.10, 0.95, math.nan, 0.95, False),
        (0.10, math.nan, 0.20, 0.95, False),
    ],
)
def test_wins_rule(j, rop, rival_j, rival_rop, expected):
    assert ROP_TOLERANCE == 0.005
    assert wins(j, rop, rival_j, rival_rop) is expected


def test_per_case_and_best_rival():
    rivals = {"a": {"J": 0.2, "rop_ratio": 0.95}, "b": {"J": 0.3, "rop_ratio": 0.90}}
    agent = {"a": {"J": 0.1, "rop_ratio": 0.95}, "b": {"J": 0.1, "rop_ratio": 0.80}}
    assert wins_per_case(agent, rivals) == {"a": True, "b": False}
    assert not passes_every_case(agent, rivals)
    agent["b"]["rop_ratio"] = 0.896
    assert passes_every_case(agent, rivals)
    assert not passes_every_case({"a": agent["a"]}, rivals)  # a missing case is not a win
    assert not passes_every_case({}, {})
    rows = [{"policy": "x", "J": 0.3}, {"policy": "y", "J": math.nan}, {"policy": "z", "J": 0.2}]
    assert best_rival(rows)["policy"] == "z" and best_rival([]) is None


class _Spec:
    def __init__(self, name, baseline):
        self.name, self.is_baseline = name, baseline


def _row(policy, case, blk, j, rop, seed=0):
    return {"policy": policy, "case": case, "block": blk, "J": j, "rop_ratio": rop, "seed": seed, "cost": 0.0,
            "cost_reverse": 0.0, "cost_overspeed": 0.0, "J_start": j, "J_steady": j, "J_start_share": 0.1,
            "min_table_rpm": 10.0}


def test_verdict_on_made_up_rows():
    """Per case on the contexts (best classical = least J per case, across baselines), the set's mean on the
    randomized block: a lower mean J bought with ROP does not pass."""
    specs = [_Spec("b1", True), _Spec("b2", True), _Spec("agent", False), _Spec("greedy", False)]
    rows = [_row("b1", "c1", "context", 0.20, 0.95), _row("b2", "c1", "context", 0.30, 0.99),
            _row("b1", "c2", "context", 0.40, 0.95), _row("b2", "c2", "context", 0.25, 0.97),
            _row("agent", "c1", "context", 0.10, 0.946), _row("agent", "c2", "context", 0.20, 0.966),
            _row("greedy", "c1", "context", 0.05, 0.90), _row("greedy", "c2", "context", 0.05, 0.99)]
    for s in range(4):  # randomized: b1 mean J 0.2 ROP 0.95; agent 0.1 at 0.95; greedy 0.05 at 0.90
        rows += [_row("b1", f"r{s}", "randomized", 0.2, 0.95, s), _row("agent", f"r{s}", "randomized", 0.1, 0.95, s),
                 _row("greedy", f"r{s}", "randomized", 0.05, 0.90, s)]
    v = verdict(rows, specs, reps=100)
    by = {(r["policy"], r["case"]): r for r in rows}
    assert by[("agent", "c1")]["best_classical"] == "b1" and by[("agent", "c2")]["best_classical"] == "b2"
    assert by[("agent", "c1")]["wins"] and by[("agent", "c2")]["wins"]
    assert by[("greedy", "c1")]["wins"] is False and by[("greedy", "c2")]["wins"] is True
    assert by[("b1", "c1")]["wins"] is None  # a baseline is the rival, not a contestant
    ctx = {e["policy"]: e for e in v["blocks"]["context"]["policies"]}
    assert ctx["agent"]["wins"] == 2 and ctx["greedy"]["wins"] == 1
    rnd = {e["policy"]: e for e in v["blocks"]["randomized"]["policies"]}
    assert v["blocks"]["randomized"]["best_classical"] == "b1"
    assert rnd["agent"]["wins"] is True and rnd["greedy"]["wins"] is False
    assert rnd["agent"]["J_ratio"] == pytest.approx(0.5)
    # rig-test's verdict is the randomized set's mean (the last block decides)
    assert v["passes"] == {"agent": True, "greedy": False}


# --------------------------------------------------------------------------------------------------
# the plan: exactly the protocol's cases


def test_suite_plan_is_the_protocols():
    for name in ("paper", "v0-test", "v0-ood"):
        p = suite_plan(name)
        s = suite(name)
        assert p.env_id == s.env_id == "DrillString-v0" and not p.subset
        assert [(c.env_kwargs, c.seed) for c in p.cases] == [(c.env_kwargs, c.seed) for c in s.cases]
    rig = suite_plan("rig-test")
    assert rig.env_id == "DrillStringRig-v1" and {c.env_id for c in rig.cases} == {"DrillStringRig-v1"}
    assert [c.seed for c in rig.cases] == [c.seed for c in suite("rig-test").cases]
    assert len(groups(rig)) == 1 + 4  # the randomized episodes share one vector env; one group per nominal WOB
    assert suite_plan("rig-test", "DrillStringRig-v0").env_id == "DrillStringRig-v0"
    sub = suite_plan("rig-test", limit=10)
    assert len(sub.cases) == 14 and "first 10 of the suite's 400 randomized episodes" in sub.subset
    assert "first 3 of the suite's 18 cases" in suite_plan("v0-test", limit=3).subset


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--suite", "v0-test", "--env", "DrillStringRig-v1"], "--env DrillStringRig-v1 with --suite v0-test: "
         "allowed: DrillString-v0"),
        (["--suite", "v0-test", "--limit", "0"], "--limit = 0 is out of range; allowed: integer >= 1"),
        (["--suite", "v0-test", "--wob-kn", "120"], "--wob-kn with --suite: the suite fixes its cases"),
        (["--limit", "3"], "--limit needs --suite"),
        (["--suite", "v0-test", "--policy", "no_such_mod_xyz:P"], "--policy no_such_mod_xyz:P: cannot import module"),
        (["--suite", "v0-test", "--policy", "json:NoSuch"], "--policy json:NoSuch: module 'json' has no attribute"),
        (["--suite", "v0-test", "--policy", "json:JSONDecoder"], "JSONDecoder has no predict(obs"),
        (["--suite", "v0-test", "--policy", "json:"], "expected module.path:Name"),
    ],
)
def test_bad_suite_input_is_one_line(argv, expected, tmp_path, capsys):
    if "--policy" not in argv:
        argv = [*argv, "--policy", "softspeed"]
    assert evaluate_main([*argv, "--out", str(tmp_path / "o")]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith("evaluate.py: error: ") and expected in line, line
    assert not (tmp_path / "o").exists()


def test_help_lists_the_registry_and_suites(capsys):
    from baselines.registry import BASELINES

    with pytest.raises(SystemExit):
        evaluate_main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name in BASELINES:
        assert name in text
    assert "--suite" in text and "rig-test" in text and "module.path:Name" in text


def test_report_names_every_baseline():
    from baselines.registry import BASELINES
    from evaluation.report import BASELINE_KINDS

    assert set(BASELINE_KINDS) == set(BASELINES)


# --------------------------------------------------------------------------------------------------
# end to end: a user's policy object and a baseline on the first v0-test case


class ConstantTorque:
    """A user's controller: half torque, nominal WOB (SB3's predict)."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import numpy as np

        n = 1 if np.ndim(obs) == 1 else len(obs)
        a = np.tile(np.array([0.0, 0.0], dtype=np.float32), (n, 1))
        return (a[0] if np.ndim(obs) == 1 else a), state


def test_suite_end_to_end(tmp_path, capsys, monkeypatch):
    mod = types.ModuleType("user_policies_for_test")
    mod.ConstantTorque = ConstantTorque
    mod.instance = ConstantTorque()
    monkeypatch.setitem(sys.modules, "user_policies_for_test", mod)
    out = tmp_path / "o"
    argv = ["--suite", "v0-test", "--limit", "1", "--policy", "softspeed", "user_policies_for_test:ConstantTorque",
            "user_policies_for_test:instance", "--out", str(out)]
    assert evaluate_main(argv) == 0
    printed = capsys.readouterr().out
    tag = f"protocol {PROTOCOL_NAME} version {PROTOCOL_VERSION}"
    assert tag in printed
    for name in ("table.md", "report.md"):
        assert tag in (out / name).read_text()
    data = json.loads((out / "results.json").read_text())
    assert data["protocol"] == PROTOCOL_NAME and data["protocol_version"] == PROTOCOL_VERSION
    assert data["suite"] == "v0-test" and "first 1 of the suite's 18 cases" in data["subset"]
    with open(out / "results.csv") as fh:
        rows = list(csv.DictReader(fh))
    case = suite("v0-test").cases[0]
    assert [r["policy"] for r in rows] == ["softspeed", "ConstantTorque", "instance"]
    assert {int(r["seed"]) for r in rows} == {case.seed} and {r["case"] for r in rows} == {case.label}
    for col in ("cost", "cost_reverse", "cost_overspeed", "J_start", "J_steady", "J_start_share", "wins"):
        assert col in rows[0]
    # the scenario is the case's: its drawn values are the case's context
    assert float(rows[0]["drawn_wob_kn"]) == case.context.wob_kn
    assert float(rows[0]["scale_a1"]) == pytest.approx(case.context.friction_factors[0])
    # a class and an instance of it act alike
    assert rows[1]["J"] == rows[2]["J"]
    assert rows[1]["best_classical"] == "softspeed" and rows[1]["wins"] in ("True", "False")
    md = (out / "table.md").read_text()
    assert "cost (ticks)" in md and "J_start (%)" in md and "wins vs best classical" in md


# --------------------------------------------------------------------------------------------------
# the tuners see a context's friction factors and string length (cache keys included)


def test_tuning_passes_the_context_through(monkeypatch):
    import baselines.tuning as T
    from agents.envs import make_env

    seen = {}

    class Stop(Exception):
        pass

    def fake_bb(scenario, pts, law, **kw):
        seen.update(law=law, string_length_m=kw["string_length_m"])
        raise Stop

    real_key = T.cache_key

    def key(settings):
        seen["settings"] = settings
        return real_key(settings)

    monkeypatch.setattr(T, "branch_and_bound", fake_bb)
    monkeypatch.setattr(T, "cache_key", key)
    env = make_env({"wob_kn": 120.0, "rpm": 100.0, "friction_factors": (0.9, 1.1, 0.95), "string_length_m": 2400.0},
                   "DrillString-v0")
    with pytest.raises(Stop):
        T.tuned_pi(env, cache=False)
    law = seen["law"]
    assert (law.scale_a1, law.scale_a2, law.scale_beta) == (0.9, 1.1, 0.95) and seen["string_length_m"] == 2400.0
    assert seen["settings"]["string_length_m"] == 2400.0 and seen["settings"]["law"]["scale_a2"] == 1.1
    # the paper's context keeps the key it had (no string length entry, unit scales)
    with pytest.raises(Stop):
        T.tuned_pi(make_env({"wob_kn": 120.0, "rpm": 100.0}, "DrillString-v0"), cache=False)
    assert "string_length_m" not in seen["settings"] and seen["settings"]["law"]["scale_a1"] == 1.0
