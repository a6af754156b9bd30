"""evaluation.optimal on the benchmark suites (issue 16 / 18): a suite case is a J* problem built from the
protocol case's env id, env kwargs and reset seed (as evaluate.py --suite runs it), cached like the others;
the paper-WOB problems keep their settings (so their cache keys) exactly."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import drill_env  # noqa: F401
from drill_env import ENV_ID, RIG_ENV_ID, RIG_V1_ENV_ID
from drill_env.metrics import deviation_index
from drill_env.protocol import suite
from drill_env.rollout import run_episode
from evaluation import optimal as O
from evaluation.suites import case_env_kwargs, suite_plan
from tests.conftest import one_line, run_main


def test_paper_wob_problems_keep_their_settings():
    """The settings (everything of the cache key but the code fingerprint) of the paper-WOB problems are the
    ones they had before suite cases existed: no suite field, the same env kwargs and file tag."""
    v0 = O.Problem(ENV_ID, 120.0)
    rig = O.Problem(RIG_ENV_ID, 160.0, startup="off_bottom")
    assert v0.as_dict() == {"env_id": ENV_ID, "wob_kn": 120.0, "rpm": 100.0, "t_end": 100.0, "seed": 0,
                            "startup": "on_bottom"}
    assert v0.env_kwargs() == {"wob_kn": 120.0, "rpm": 100.0, "t_end": 100.0}
    assert rig.env_kwargs() == {"wob_kn": 160.0, "rpm": 100.0, "t_end": 100.0, "startup": "off_bottom",
                                "randomize": None, "sensor_delay_ticks": 2}
    assert (v0.tag, rig.tag) == ("v0_120kN_100rpm", "rig_160kN_100rpm_off")
    assert v0.scenario() == (120.0, 100.0)
    path, st = O.cache_path(__import__("pathlib").Path("/nonexistent"), v0, 2.0, None, None, 0)
    assert path.name.startswith("jstar_v0_120kN_100rpm_")
    assert set(st) == {"problem", "env_kwargs", "minutes", "popsize", "starts", "start_files", "code", "knots_s",
                       "rop_weight", "refine_horizon_s", "verify", "search_seed"}
    assert st["problem"] == v0.as_dict() and st["starts"] == list(O.STARTS[ENV_ID])


@pytest.mark.parametrize("name,limit", [("v0-test", None), ("rig-test", 3)])
def test_suite_problems_are_the_cases_evaluate_runs(name, limit):
    plan = suite_plan(name, None, limit)
    probs = O.suite_problems(name, None, limit)
    assert len(probs) == len(plan.cases) and len({p.tag for p in probs}) == len(probs)
    for p, c in zip(probs, plan.cases, strict=True):
        assert (p.env_id, p.seed, p.suite) == (plan.env_id, c.seed, name)
        assert suite(name).cases[p.case].seed == c.seed
        # the env kwargs evaluate.py gives a policy without interface kwargs (the rig's 20 ms delay included)
        spec = type("Spec", (), {"env_kwargs": {}})()
        assert p.env_kwargs() == case_env_kwargs(spec, c, plan.env_id)
        assert p.scenario() == {}
        assert O.Problem(**p.as_dict()) == p
    if name == "rig-test":
        assert plan.env_id == RIG_V1_ENV_ID and RIG_V1_ENV_ID in O.STARTS
        assert [p.wob_kn for p in probs] == [0.0, 0.0, 0.0, 100.0, 120.0, 140.0, 160.0]


def _single_env_j(p: O.Problem, name: str) -> float:
    from baselines.registry import make_baseline

    env = gym.make(p.env_id, **p.env_kwargs())
    try:
        traj = run_episode(env, make_baseline(name, env), seed=p.seed)
    finally:
        env.close()
    return float(deviation_index(traj["t"], traj["omega_bit"], float(traj["omega_ref"])))


@pytest.mark.parametrize("name,case,agent", [("v0-test", 5, "agents/pretrained/cmaes_v0_rop"),
                                             ("rig-test", 0, "agents/pretrained/cmaes_rig")])
def test_suite_case_search_is_its_episode_and_cached(tmp_path, name, case, agent):
    """A short search of one case: its start's J is the single env's episode of that case (env kwargs, reset
    seed: a randomized rig episode draws its scenario from the seed), J* is no worse than it, and a second run
    reads the cache, which the lookup finds."""
    full = O.suite_problems(name, None, 1 if name == "rig-test" else None)
    p = O.Problem(**{**next(q for q in full if q.case == case).as_dict(), "t_end": 2.0})
    starts = ("softspeed", agent)
    first = O.run(p, 1e-4, tmp_path, popsize=4, starts=starts, search_seed=0)
    second = O.run(p, 1e-4, tmp_path, popsize=4, starts=starts, search_seed=0)
    assert first["from_cache"] is False and second["from_cache"] is True
    assert second["J_star"] == first["J_star"] and first["problem"] == p.as_dict()
    j = _single_env_j(p, "softspeed")
    assert first["starts"]["softspeed"]["J"] == pytest.approx(j, rel=1e-9)
    assert first["J_star"] <= min(s["J"] for s in first["starts"].values() if s["rop_ratio"] >= first["rop_floor"])
    assert first["split"]["J_replay"] == pytest.approx(first["J_star"], rel=1e-6)
    c = O.lookup(tmp_path, p)
    assert c is not None and c.J_star == first["J_star"] and np.isfinite(c.J_star)
    assert O.lookup(tmp_path, O.Problem(**{**p.as_dict(), "case": p.case + 1})) is None


def test_suite_cli_refuses_what_the_suite_fixes():
    r = run_main(O.main, "--suite", "v0-test", "--wob-kn", "100")
    assert r.returncode == 2 and "--wob-kn with --suite" in one_line(r.stderr)
    r = run_main(O.main, "--suite", "v0-test", "--env", "DrillStringRig-v0")
    assert r.returncode == 2 and "--env" in one_line(r.stderr)
    r = run_main(O.main, "--limit", "3")
    assert r.returncode == 2 and "--limit needs --suite" in one_line(r.stderr)


def test_starts_leave_out_the_paper_gains_off_table3():
    v0 = O.suite_problems("v0-test")
    assert all(p.wob_kn not in (100.0, 120.0, 140.0, 160.0) for p in v0)
    assert all(p.starts() == tuple(n for n in O.STARTS[ENV_ID] if n not in ("pi", "dynwob")) for p in v0)
    assert O.Problem(ENV_ID, 110.0).starts() == O.STARTS[ENV_ID]  # a paper-WOB problem: unchanged
    rig = O.suite_problems("rig-test", None, 1)
    assert all(p.starts() == O.STARTS[RIG_V1_ENV_ID] for p in rig)  # randomized (nominal 120 kN design), nominal
    paper = O.suite_problems("paper")
    assert all(p.starts() == O.STARTS[ENV_ID] for p in paper)


def _fake(p: O.Problem, j_star: float, j_lqr: float, j_dyn: float) -> dict:
    return {"problem": p.as_dict(), "J_star": j_star, "best_classical": "observer-lqr-tuned" if j_lqr < j_dyn
            else "dynwob-tuned", "starts": {"observer-lqr-tuned": {"J": j_lqr, "classical": True},
                                            "dynwob-tuned": {"J": j_dyn, "classical": True},
                                            "agents/pretrained/cmaes_rig": {"J": 0.001, "classical": False}}}


def test_target_table_lines_and_verdicts():
    """The target line is the factor of evaluation.wins.TARGETS times the best classical start's J (per case) or
    statistic (on the set); 'yes' when it lies below J*. An agent start never is the rival."""
    from evaluation.optimal.cli import target_table
    from evaluation.suites import iqm

    v0 = O.suite_problems("v0-test")
    res = [_fake(p, 0.020, 0.021, 0.05) for p in v0[:17]] + [_fake(v0[17], 0.010, 0.030, 0.05)]
    t = target_table(res).splitlines()
    assert len(t) == 2 + 18 + 1
    assert t[2].endswith("| 0.8 x its J | 1.680 | yes |") and "`observer-lqr-tuned` 2.100" in t[2]
    assert t[19].endswith("| 0.8 x its J | 2.400 | no |")
    lqr_iqm = iqm([0.021] * 17 + [0.030])
    assert "IQM over the 18 cases" in t[20] and f"| {100 * 0.6 * lqr_iqm:.3f} | yes |" in t[20]
    rig = O.suite_problems("rig-test", None, 2)
    res = [_fake(rig[0], 0.05, 0.10, 0.30), _fake(rig[1], 0.05, 0.02, 0.01)] + [_fake(p, 0.03, 0.031, 0.05)
                                                                               for p in rig[2:]]
    t = target_table(res).splitlines()
    assert t[2].endswith("| -- | -- | -- |")
    assert t[4].endswith("| 0.8 x its J | 2.480 | yes |")  # nominal 100 kN
    assert "mean over the 2 episodes" in t[-1] and "`observer-lqr-tuned` 6.000" in t[-1]
    assert t[-1].endswith("| 0.5 x its mean | 3.000 | yes |")
    assert target_table([_fake(O.Problem(ENV_ID, 120.0), 0.02, 0.021, 0.05)]) == ""
