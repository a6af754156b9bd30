"""The train-split sampler (issue 16): ``randomize`` choices ({"choice": [...]}) and ``randomize="train"``, the
protocol's training grid, drawn in the env's fixed draw order, on both ids, single and vector env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding

import drill_env  # noqa: F401  (registers the ids)
from drill_env import protocol as P
from drill_env.env_config import EnvConfig, draw_system

G = P.TRAINING_GRID


def _info(env_id, seed, **kw):
    env = gym.make(env_id, **kw)
    try:
        return env.reset(seed=seed)[1]
    finally:
        env.close()


@pytest.mark.parametrize("env_id", [P.V0_ID, P.RIG_ID])
def test_train_draws_grid_nodes_with_one_integers_per_key_then_friction(env_id):
    for seed in (0, 7, 123):
        info = _info(env_id, seed, randomize="train")
        rng, _ = seeding.np_random(seed)  # the env's generator: one rng.integers per ranged key, in order
        want = [G.wob_kn[rng.integers(4)], G.rpm[rng.integers(4)], G.initial_rpm[rng.integers(3)]]
        assert [info["wob_ref_kn"], info["rpm_ref"], info["initial_rpm"]] == want
        f = rng.uniform(1 - G.friction_scale, 1 + G.friction_scale, size=3)
        assert [info["scale_a1"], info["scale_a2"], info["scale_beta"]] == list(f)
    if env_id == P.RIG_ID:  # "train" replaces the rig's randomization: no actuator_scale
        assert info["torque_lag_s"] == 0.08


def test_train_is_the_grid_dict_and_covers_every_node():
    cfg = EnvConfig(randomize="train")
    assert cfg.randomize == EnvConfig(randomize=P.grid_randomize()).randomize
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(1500):
        ep = draw_system(cfg, rng)
        sc, law = ep.scenario, ep.law
        seen.add((sc.wob_kn, sc.rpm, sc.initial_rpm))
        assert all(0.85 <= f <= 1.15 for f in (law.scale_a1, law.scale_a2, law.scale_beta))
    nodes = {(w, r, i) for w in G.wob_kn for r in G.rpm for i in G.initial_rpm}
    assert seen == nodes  # only nodes, and every one of the 48


def test_train_as_reset_option_and_a_pinned_key():
    env = gym.make(P.V0_ID)
    a = env.reset(seed=3, options={"randomize": "train"})[1]
    b = _info(P.V0_ID, 3, randomize="train")
    assert {k: a[k] for k in ("wob_ref_kn", "rpm_ref", "initial_rpm", "scale_a1")} == \
        {k: b[k] for k in ("wob_ref_kn", "rpm_ref", "initial_rpm", "scale_a1")}
    # a pinned value stops that key's draw (and its rng.integers): the next key takes the first draw
    c = env.reset(seed=3, options={"randomize": "train", "wob_kn": 110.0})[1]
    rng, _ = seeding.np_random(3)
    assert (c["wob_ref_kn"], c["rpm_ref"]) == (110.0, G.rpm[rng.integers(4)])
    env.close()


@pytest.mark.parametrize("env_id", [P.V0_ID, P.RIG_ID])
def test_vector_env_draws_as_the_single_envs(env_id):
    kw = {"randomize": {"wob_kn": {"choice": [100, 140]}, "rpm": (60.0, 120.0), "initial_rpm": {"choice": [50]},
                        "friction_scale": 0.1}}
    venv = gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point", **kw)
    info = venv.reset(seed=10)[1]
    for i in range(4):
        one = _info(env_id, 10 + i, **kw)
        for k in ("wob_ref_kn", "rpm_ref", "initial_rpm", "scale_a1", "scale_beta", "torque_lag_s"):
            assert info[k][i] == one[k], (i, k)
    assert set(info["wob_ref_kn"]) <= {100.0, 140.0} and set(info["initial_rpm"]) == {50.0}
    info = venv.reset(seed=10, options={"randomize": "train"})[1]
    assert info["wob_ref_kn"][0] == _info(env_id, 10, randomize="train")["wob_ref_kn"]
    venv.close()


def test_a_pair_draws_as_before():
    """The (low, high) form is unchanged: rng.uniform per key (the bitwise digests hold it for every id)."""
    info = _info(P.V0_ID, 5, randomize={"wob_kn": (100, 160), "rpm": (60, 120)})
    rng, _ = seeding.np_random(5)
    assert (info["wob_ref_kn"], info["rpm_ref"]) == (rng.uniform(100, 160), rng.uniform(60, 120))


@pytest.mark.parametrize("bad, match", [
    ("trian", r"^randomize = 'trian' is not allowed; allowed: None, 'train' \(the training grid"),
    ({"wob_kn": {"choice": []}}, r"^randomize\['wob_kn'\] = .* allowed: \{'choice': \[v, ...\]\} \(at least one"),
    ({"wob_kn": {"pick": [100]}}, r"allowed: \{'choice': \[v, ...\]\}"),
    ({"wob_kn": {"choice": [100], "x": 1}}, r"allowed: \{'choice': \[v, ...\]\}"),
    ({"rpm": {"choice": [100, 1000]}}, r"^randomize\['rpm'\]\['choice'\]\[1\] = 1000 rpm is out of range; allowed: "
                                      r"\[10, 300\] rpm"),
    ({"rpm": {"choice": "abc"}}, r"allowed: \{'choice'"),
    ({"initial_rpm": "abc"}, r"must be a \(low, high\) pair in \[0, 300\] rpm or \{'choice': \[v, ...\]\}"),
])
def test_bad_randomize_is_one_clear_line(bad, match):
    with pytest.raises(ValueError, match=match) as exc:
        EnvConfig(randomize=bad)
    assert "\n" not in str(exc.value)
    env = gym.make(P.V0_ID)
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options={"randomize": bad})
    env.close()
