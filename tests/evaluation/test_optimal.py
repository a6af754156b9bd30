"""evaluation.optimal (issue 18 item 1): J* per scenario -- a tiny search finishes, never returns worse than its
best feasible start, honours the ROP floor, is cached, and its open-loop knots go through the env's action map."""

from __future__ import annotations

import numpy as np
import pytest

from agents.direct.evaluator import BatchEvaluator
from drill_env import ENV_ID
from evaluation import optimal as O
from evaluation.optimal import replay, search
from tests.conftest import one_line, run_main

#: Fast starts (no tuning) on a short episode: dynwob is the classical one that sets the ROP floor.
STARTS = ("dynwob", "agents/pretrained/cmaes_v0_rop")
AGENT = "agents/pretrained/cmaes_v0_rop"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("jstar")
    p = O.Problem(ENV_ID, 120.0, t_end=2.0)
    first = O.run(p, 0.12, out, popsize=4, starts=STARTS)
    second = O.run(p, 0.12, out, popsize=4, starts=STARTS)
    return p, out, first, second


def _evaluator(p: O.Problem) -> BatchEvaluator:
    cfg = O.load_policy_file(O.REPO / AGENT).config.to_dict()
    return BatchEvaluator(search._spec(p, cfg, 0.0))


def test_tiny_run_finishes_and_never_worse_than_its_start(tiny):
    _, _, r, _ = tiny
    assert r["from_cache"] is False
    assert r["generations"]["specialist"] + r["generations"]["refine"] >= 1
    feasible = [s["J"] for s in r["starts"].values() if s["rop_ratio"] >= r["rop_floor"]]
    assert feasible and r["J_star"] <= min(feasible)
    assert np.isfinite(r["J_star"])


def test_rop_floor_is_the_best_classical_and_honoured(tiny):
    _, _, r, _ = tiny
    assert r["best_classical"] == "dynwob"
    assert r["rop_floor"] == r["starts"]["dynwob"]["rop_ratio"]
    assert r["rop_ratio"] >= r["rop_floor"]
    # the replay of the J* candidate reproduces its J and ROP
    assert r["split"]["J_batched"] == pytest.approx(r["J_star"], rel=1e-9)
    assert r["split"]["J_replay"] == pytest.approx(r["J_star"], rel=1e-6)
    assert r["split"]["rop_ratio_batched"] >= r["rop_floor"]
    assert 0.0 < r["split"]["J_first_2s_points"] <= r["J_star"] + 1e-12


def test_second_run_hits_the_cache_and_other_settings_miss(tiny):
    p, out, first, second = tiny
    assert second["from_cache"] is True
    assert second["J_star"] == first["J_star"]
    path, _ = O.cache_path(out, p, 0.12, 4, STARTS)
    assert path.is_file()
    other, _ = O.cache_path(out, p, 0.2, 4, STARTS)
    assert other != path


def test_zero_knots_are_the_policy_itself_bitwise():
    p = O.Problem(ENV_ID, 120.0, t_end=1.0)
    ev = _evaluator(p)
    try:
        a = O.PolicyActor(AGENT)
        r_ff = ev.evaluate(np.zeros((1, a.n_params)), [0], actor=a)
        pol = O.load_policy_file(O.REPO / AGENT)
        r_own = ev.evaluate(pol.params[None, :], [0])
    finally:
        ev.close()
    assert r_ff.J[0, 0] == r_own.J[0, 0] and r_ff.rop[0, 0] == r_own.rop[0, 0]


def test_knots_go_through_the_action_map_within_bounds():
    """Huge offsets are clipped to the action box; the env's torque stays in [0, T_max], the WOB in
    WOB_ref (1 +- frac); after the last knot the offsets are zero."""
    p = O.Problem(ENV_ID, 120.0, t_end=1.0)
    a = O.PolicyActor("dynwob", knots_s=(0.0, 0.2, 0.5))
    assert a.weights(int(round(0.5 / 0.01))) is None and a.weights(1000) is None
    w = a.weights(10)  # t = 0.1 s: halfway between the first two knots
    assert np.allclose(w, [0.5, 0.5])
    ev = _evaluator(p)
    rec = replay._Recorder(a)
    rows = np.array([[50.0, -50.0, -50.0, 50.0]])
    import gymnasium as gym

    try:
        ev.evaluate(rows, [0], actor=rec)
        env = ev.env(1)
        cfg = (env.unwrapped if hasattr(env, "unwrapped") else env).config
    finally:
        ev.close()
    acts = np.asarray(rec.actions)
    assert acts.min() >= -1.0 and acts.max() <= 1.0
    assert acts[0, 0] == 1.0 and acts[0, 1] == -1.0  # clipped at the bounds by the huge offsets
    # the env's own map of the recorded actions
    import drill_env  # noqa: F401
    from drill_env.rollout import run_episode

    class Replay:
        k = 0

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            self.k += 1
            return acts[self.k - 1].astype(np.float32), None

    env1 = gym.make(ENV_ID, **p.env_kwargs())
    try:
        traj = run_episode(env1, Replay(), seed=0)
    finally:
        env1.close()
    tq, wob = traj["torque_table"][1:], traj["wob"][1:]
    assert tq.min() >= 0.0 and tq.max() <= cfg.torque_max_knm * 1e3 * (1 + 1e-12)
    wref = 120e3
    assert wob.min() >= wref * (1 - cfg.wob_offset_frac) * (1 - 1e-9)
    assert wob.max() <= wref * (1 + cfg.wob_offset_frac) * (1 + 1e-9)


def test_cli_bad_budget_is_one_error_line():
    r = run_main(O.main, "--minutes", "0")
    assert r.returncode == 2
    assert "--minutes" in one_line(r.stderr)


def test_startup_floor_top_torque_does_not_reach_the_bit_before_the_wave():
    """Before t_w = L / c the table torque changes the bit's deviation by < 0.01 points (0 vs T_max), the
    least WOB gives the lower number."""
    from evaluation import startup_floor as F

    assert F.wave_time_s() == pytest.approx(0.9517, abs=1e-3)
    lo = F.window_points(ENV_ID, 120.0, (-1.0, -1.0))
    hi = F.window_points(ENV_ID, 120.0, (1.0, -1.0))
    full = F.window_points(ENV_ID, 120.0, (1.0, 1.0))
    assert abs(lo - hi) < 0.01
    assert lo < full


def test_one_generation_search_is_pinned():
    """One generation per stage (a budget of ~0) is deterministic: the J* that evaluation/optimal.py (one module)
    gave before its split into a package, bit for bit -- a change of the search's results shows here."""
    p = O.Problem("DrillStringRig-v0", 120.0, t_end=25.0)
    r = O.solve(p, 1e-4, starts=("dynwob", "agents/pretrained/cmaes_rig"), popsize=4)
    assert r["generations"] == {"specialist": 1, "refine": 1, "verified": 2}
    assert r["best"]["stage"] == "refine" and r["best"]["base"] == "specialist"
    assert r["J_star"] == 0.21588682742365514
