"""pi-tuned / dynwob-tuned: the branch-and-bound search is the grid's exact optimum (against full sweeps),
never worse than the paper's gains, cached on disk under a key that changes with everything it depends on."""

import json

import gymnasium as gym
import numpy as np
import pytest

import baselines.tuning as tuning
import drill_env  # noqa: F401
from baselines import paper_gains
from baselines.tuning import EQ6, Axis, Grid, branch_and_bound, tune, tuned_dynwob, tuned_pi
from drill_env.params import Actuators, BitRockLaw, Controller, Scenario
from drill_env.simulate import simulate_metrics


def _full_J(scenario, pts, law=EQ6, dynamic=False):
    ctrls = [Controller(kp=a, ki=b, kw_kns=c, torque_min=0.0, torque_max=40e3) for a, b, c in pts]
    act = Actuators(wob_max_kn=1.2 * scenario.wob_kn) if dynamic else None
    return simulate_metrics(scenario, ctrls, law=law, actuators=act)["J"]


@pytest.mark.parametrize(("wob", "dynamic"), [(120.0, False), (150.0, True)])
def test_branch_and_bound_is_exact_against_the_full_batch(wob, dynamic):
    grid = Grid(Axis(300, 900, 7, "kp"), Axis(50, 350, 7, "ki"), Axis(0, 3, 2, "kw_kns") if dynamic else None)
    pts = grid.points()
    sc = Scenario(wob_kn=wob)
    J, stats = branch_and_bound(sc, pts, dynamic=dynamic)
    full = _full_J(sc, pts, dynamic=dynamic)
    done = np.isfinite(J)
    assert np.argmin(J) == np.argmin(full)
    np.testing.assert_allclose(J[done], full[done], rtol=0, atol=1e-12)  # the same samples, same rule
    assert np.all(full[~done] > J.min())  # nothing bounded out could have beaten the optimum
    assert stats["simulated_fraction"] < 1.0 and stats["n_finished"] < len(pts)


def test_tuned_optimum_is_the_sweeps_optimum_within_one_grid_cell():
    """The same grid through `python -m baselines.sweep`'s run_sweep (same law): the tuned gains (grid, then
    the refinement within one cell) are within one grid cell of the sweep's optimum."""
    from baselines.sweep import GainRange, SweepConfig, run_sweep

    kp, ki = (0.0, 1000.0, 21), (0.0, 500.0, 21)
    res = run_sweep(SweepConfig(wob_kn=(120.0,), kw_kns=(0.0,), kp=GainRange(*kp), ki=GainRange(*ki), law=EQ6),
                    progress=False)
    Jg = res.grid(0)
    i, j = np.unravel_index(np.nanargmin(Jg), Jg.shape)
    sweep_kp, sweep_ki = res.config.kp.values()[i], res.config.ki.values()[j]
    r = tune(120.0, grid=Grid(Axis(*kp, "kp"), Axis(*ki, "ki")), cache=False)
    assert abs(r.kp - sweep_kp) <= 50.0 + 1e-9 and abs(r.ki - sweep_ki) <= 25.0 + 1e-9, (r, sweep_kp, sweep_ki)
    assert (r.grid_kp, r.grid_ki) == (sweep_kp, sweep_ki)  # the grid's optimum is exactly the sweep's
    assert r.J <= np.nanmin(Jg) + 2e-3  # the sweep runs the PI unclipped; the tuning clips as the env does


@pytest.mark.slow
def test_pi_tuned_never_worse_than_the_paper_gains_at_the_paper_wobs(tmp_path):
    """41 x 41 grid, eq. (6) law, through the env as evaluate.py scores them."""
    from baselines import PIPolicy
    from drill_env.rollout import run_episodes

    for wob in (100.0, 120.0, 140.0, 160.0):
        r = tune(wob, cache_path=tmp_path)
        g = paper_gains(wob)
        kp, ki = np.array([r.kp, g["kp"]]), np.array([r.ki, g["ki"]])
        m = run_episodes(None, num_envs=2, env_kwargs={"wob_kn": wob, "friction_source": "eq6"},
                         make_policy=lambda v, kp=kp, ki=ki: PIPolicy.for_env(v, kp=kp, ki=ki))
        assert m["J"][0] <= m["J"][1] + 1e-4, (wob, r, m["J"])
        assert r.J == pytest.approx(m["J"][0], abs=3e-3)  # the env reproduces the kernel's J
        assert abs(r.kp - r.grid_kp) <= 25.0 and abs(r.ki - r.grid_ki) <= 12.5  # within one grid cell


def test_cache_second_call_does_not_sweep_and_the_key_tracks_its_inputs(tmp_path, monkeypatch):
    grid = Grid(Axis(400, 800, 3, "kp"), Axis(100, 300, 3, "ki"))
    a = tune(100.0, grid=grid, t_end=20.0, cache_path=tmp_path, refine=False)
    assert not a.from_cache and len(list(tmp_path.glob("pi-*.json"))) == 1

    def boom(*args, **kwargs):
        raise AssertionError("swept again")

    monkeypatch.setattr(tuning, "branch_and_bound", boom)
    b = tune(100.0, grid=grid, t_end=20.0, cache_path=tmp_path, refine=False)
    assert b.from_cache and (b.kp, b.ki, b.J) == (a.kp, a.ki, a.J)
    assert b.settings["kernel"] == drill_env._jit.source_fingerprint()
    # anything the result depends on changes the key: law, grid, horizon, scenario, actuation, kernel
    keys = {a.key}
    for s in (dict(a.settings, law={**a.settings["law"], "source": "table2"}),
              dict(a.settings, scenario={**a.settings["scenario"], "t_end": 40.0}),
              dict(a.settings, grid={**a.settings["grid"], "kp": {**a.settings["grid"]["kp"], "n": 5}}),
              dict(a.settings, torque_max_knm=30.0), dict(a.settings, kernel="0" * 64)):
        keys.add(tuning.cache_key(s))
    assert len(keys) == 6
    with pytest.raises(AssertionError, match="swept again"):
        tune(100.0, grid=grid, t_end=40.0, cache_path=tmp_path, refine=False)
    # a corrupt entry is recomputed, not trusted
    monkeypatch.undo()
    path = next(tmp_path.glob("pi-*.json"))
    path.write_text("{not json")
    c = tune(100.0, grid=grid, t_end=20.0, cache_path=tmp_path, refine=False)
    assert not c.from_cache and (c.kp, c.ki) == (a.kp, a.ki)
    assert json.loads(path.read_text())["kp"] == a.kp


def test_tuned_policies_use_the_nominal_scenario_and_the_envs_law(tmp_path, monkeypatch):
    monkeypatch.setenv("DRILL_ENV_CACHE", str(tmp_path))
    grid = Grid(Axis(500, 700, 3, "kp"), Axis(100, 200, 3, "ki"))
    env = gym.make("DrillString-v0", wob_kn=130.0, rpm=90.0, t_end=10.0,
                   randomize={"wob_kn": (100.0, 160.0), "rpm": (60.0, 120.0)})
    env.reset(seed=3)
    pol = tuned_pi(env, grid=grid)
    assert (pol.tuning.wob_kn, pol.tuning.rpm) == (130.0, 90.0)  # the nominal, not the draw
    assert pol.tuning.settings["law"]["source"] == "eq6"
    assert pol.tuning.settings["scenario"]["t_end"] == 10.0
    assert (pol.kp, pol.ki) == (pol.tuning.kp, pol.tuning.ki)
    assert list(tmp_path.glob("tuning/pi-*.json"))
    dyn = tuned_dynwob(env, grid=Grid(grid.kp, grid.ki, Axis(0.0, 2.0, 2, "kw_kns")))
    assert dyn.kw_kns == dyn.tuning.kw and dyn.tuning.dynamic
    same = gym.make("DrillString-v0", wob_kn=130.0, rpm=90.0, t_end=10.0)  # another env, same nominal scenario
    assert tuned_pi(same, grid=grid).tuning.from_cache
    # the rig's nominal actuators are part of the tuning (and of its key); its randomized draws are not
    rig = gym.make("DrillStringRig-v0", wob_kn=130.0, rpm=90.0, t_end=10.0)
    r = tuned_dynwob(rig, grid=Grid(grid.kp, grid.ki, Axis(0.0, 2.0, 2, "kw_kns"))).tuning
    assert not r.from_cache and r.key != dyn.tuning.key
    act = r.settings["actuators"]
    assert (act["torque_lag_s"], act["wob_lag_s"], act["wob_slew_kn_s"]) == (0.08, 1.0, 10.0)
    assert act["wob_max_kn"] == pytest.approx(1.2 * 130.0)


def test_published_gains_are_candidates_and_grid_optimum_reported():
    grid = Grid(Axis(0, 1000, 3, "kp"), Axis(0, 500, 3, "ki"))  # a coarse grid the paper's 675/175 beats
    r = tune(120.0, grid=grid, cache=False, refine=False)
    assert r.source == "paper" and (r.kp, r.ki) == (675.0, 175.0)
    assert r.J < r.grid_J
    off = tune(120.0, grid=grid, cache=False, refine=False, published=False)
    assert off.source == "grid" and off.J == off.grid_J


@pytest.mark.parametrize(("call", "match"), [
    (lambda: Axis(0, 1000, 1.5, "kp"), "kp grid n"),
    (lambda: Axis(500, 100, 5, "kp"), "must be below stop"),
    (lambda: Axis(-1, 100, 5, "kp"), r"kp grid start = -1 .*allowed: \[0, 1e\+06\]"),
    (lambda: tune(120.0, law="eq6", cache=False), "law must be"),
    (lambda: tune(120.0, dynamic=True, grid=Grid(), cache=False), "kw axis"),
    (lambda: tune(20.0, cache=False), r"wob_kn = 20.0 kN is out of range; allowed: \[60, 200\] kN"),
])
def test_bad_tuning_input_is_one_line(call, match):
    with pytest.raises(ValueError, match=match) as e:
        call()
    assert "\n" not in str(e.value)


def test_law_changes_the_tuning():
    grid = Grid(Axis(500, 700, 3, "kp"), Axis(100, 200, 3, "ki"))
    a = tune(120.0, grid=grid, t_end=30.0, cache=False, refine=False, published=False)
    b = tune(120.0, grid=grid, t_end=30.0, cache=False, refine=False, published=False,
             law=BitRockLaw(source="table2"))
    assert a.J != b.J
