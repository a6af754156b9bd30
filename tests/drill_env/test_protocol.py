"""The declared benchmark protocol (drill_env.protocol, issue 16 item 1): its suites are valid env cases,
v0-test is off the training grid and inside its box, and no shipped training or selection leaks into the
test suites -- read from the real configs: agents/hyperparams/*.yml, the CMA-ES defaults and every shipped
agent's config.yml. The leak check is shown to fail on deliberately leaking configs."""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import drill_env  # noqa: F401  (registers the ids)
from drill_env import protocol as P
from drill_env.env_config import EnvConfig
from drill_env.presets import RIG_RANDOMIZE

ROOT = Path(__file__).resolve().parents[2]
HYPERPARAMS = ROOT / "agents" / "hyperparams"
PRETRAINED = ROOT / "agents" / "pretrained"
FRICTION_DIMS = ("friction_a1", "friction_a2", "friction_beta")
RIG_IDS = (P.RIG_ID, drill_env.RIG_V1_ENV_ID)  # both draw the rig's randomization (v1 adds the anti-reverse)


# --------------------------------------------------------------------------------------------------
# training sources from the trainers' configs (what each trainer resets its envs with)


def _randomize(env_id: str, kwargs: dict) -> dict:
    if "randomize" in kwargs:
        r = kwargs["randomize"]
        return P.grid_randomize() if r == P.TRAIN_RANDOMIZE else dict(r or {})
    return dict(RIG_RANDOMIZE) if env_id in RIG_IDS else {}


def _ranged_dim(spec) -> P.Dim:
    """A randomized WOB / rpm / initial speed: a choice is a discrete set, a (low, high) pair an interval."""
    if isinstance(spec, dict):
        return tuple(float(v) for v in spec["choice"])
    return P.Interval(*(float(v) for v in spec))


def _dims(env_id: str, kwargs: dict, pinned: dict | None = None) -> dict:
    """Per dimension: the values a reset option pins (``pinned``: it stops that quantity's randomization), else
    the randomized range, else the env kwarg (or the env default)."""
    r, pinned = _randomize(env_id, kwargs), pinned or {}

    def dim(key):
        if key in pinned:
            return tuple(float(v) for v in pinned[key])
        if key in r:
            return _ranged_dim(r[key])
        return (float(kwargs.get(key, getattr(EnvConfig, key))),)

    x = float(r.get("friction_scale", 0.0))
    ff = kwargs.get("friction_factors", EnvConfig.friction_factors)
    fr = {n: P.Interval(f * (1 - x), f * (1 + x)) if x > 0 else (float(f),)
          for n, f in zip(FRICTION_DIMS, ff, strict=True)}
    return {"wob_kn": dim("wob_kn"), "rpm": dim("rpm"), "initial_rpm": dim("initial_rpm"), **fr,
            "string_length_m": (float(kwargs.get("string_length_m", EnvConfig.string_length_m)),)}


def cmaes_sources(name: str, cfg: dict, env_id: str) -> list[P.TrainingSource]:
    """CMA-ES: every generation resets the train_scenarios rows (reset options wob_kn, rpm[, initial_rpm]) with
    agents.direct.trainer.seeds_for; the best is selected on the same rows (its fitness), or with a
    ``selection`` on the protocol's selection set (selection seeds)."""
    from agents.direct.config import DEFAULTS, grid_env_kwargs, scenarios_of
    from agents.direct.trainer import seeds_for

    cfg = {**copy.deepcopy(DEFAULTS), "seed": 0, **cfg}
    scen = scenarios_of(cfg)
    n = len(scen)
    first, last = seeds_for(cfg, 0, n), seeds_for(cfg, int(cfg["generations"]) - 1, n)
    span = (min(first + last), max(first + last) + 1)
    pinned = {k: sorted({sc[i] for sc in scen}) for i, k in enumerate(("wob_kn", "rpm", "initial_rpm")[:len(scen[0])])}
    dims = _dims(env_id, grid_env_kwargs(cfg, env_id), pinned)
    train = P.TrainingSource(f"{name} (cmaes)", env_id, dims, (span,))
    if not cfg.get("selection"):  # the best training fitness: selected on the training rows
        return [train, P.TrainingSource(f"{name} (cmaes)", env_id, dims, (span,), "selection")]
    from agents.direct.config import selection_scenarios

    opts, seeds = selection_scenarios({**cfg, "env_id": env_id})
    kw = {**grid_env_kwargs(cfg, env_id), **opts[0]}  # the reset options' randomize replaces the env's
    return [train, P.TrainingSource(f"{name} (cmaes selection)", env_id, _dims(env_id, kw),
                                    ((min(seeds), max(seeds) + 1),), "selection")]


def sb3_sources(name: str, cfg: dict, env_id: str) -> list[P.TrainingSource]:
    """SB3: n_envs envs seeded seed + i with the config's env kwargs; the best model is selected by the eval
    callback on agents.envs.eval_env_kwargs at eval_wob_kn (and the eval env's own WOB), seeds seed + e."""
    from agents.sb3.envs import eval_env_kwargs

    seed, kwargs = int(cfg.get("seed", 0)), cfg.get("env_kwargs") or {}
    train = P.TrainingSource(f"{name} (sb3)", env_id, _dims(env_id, kwargs),
                             ((seed, seed + int(cfg["n_envs"])),))
    ecfg = {"env_id": env_id, "env_kwargs": kwargs, "eval_env_kwargs": cfg.get("eval_env_kwargs"),
            "selection": cfg.get("selection"), "eval_episodes": cfg.get("eval_episodes", P.SELECTION_EPISODES)}
    ev = eval_env_kwargs(ecfg)
    if cfg.get("selection"):  # a protocol selection set: the eval env draws contexts from selection seeds
        from agents.sb3.envs import selection_seeds

        seeds = selection_seeds(ecfg)
        return [train, P.TrainingSource(f"{name} (sb3 selection)", env_id, _dims(env_id, ev),
                                        ((min(seeds), max(seeds) + 1),), "selection")]
    wobs = [*cfg.get("eval_wob_kn", []), ev["wob_kn"]]
    select = P.TrainingSource(f"{name} (sb3 selection)", env_id, _dims(env_id, ev, {"wob_kn": wobs}),
                              ((seed, seed + int(cfg.get("eval_episodes", 1))),), "selection")
    return [train, select]


def config_sources(name: str, cfg: dict, env_id: str) -> list[P.TrainingSource]:
    algo = cfg.get("algo")
    if algo == "cmaes" or "train_scenarios" in cfg or "generations" in cfg:
        return cmaes_sources(name, cfg, env_id)
    return sb3_sources(name, cfg, env_id)


def shipped_sources() -> list[P.TrainingSource]:
    from agents.direct.config import DEFAULTS

    out = []
    for path in sorted(HYPERPARAMS.glob("*.yml")):
        for env_id, section in yaml.safe_load(path.read_text()).items():
            cfg = {"algo": path.stem, **section}
            out += config_sources(f"{path.name} [{env_id}]", cfg, env_id)
    for env_id in (P.V0_ID, P.RIG_ID):
        out += cmaes_sources(f"agents.direct.config.DEFAULTS [{env_id}]", copy.deepcopy(DEFAULTS), env_id)
    for path in sorted(PRETRAINED.glob("*/config.yml")):
        cfg = yaml.safe_load(path.read_text())
        out += config_sources(f"agents/pretrained/{path.parent.name}", cfg, cfg["env_id"])
    return out


# --------------------------------------------------------------------------------------------------
# the suites


def test_protocol_is_named_and_versioned_and_light():
    assert P.PROTOCOL_NAME and P.PROTOCOL_VERSION
    assert set(P.SUITES) == {"paper", "v0-test", "v0-ood", "rig-test"}
    code = "import sys, drill_env.protocol; print('numba' in sys.modules, 'drill_env.env' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"], out  # no kernel, no env module pulled in
    with pytest.raises(ValueError, match="unknown suite 'v0-tset'; allowed: paper, v0-test"):
        P.suite("v0-tset")


def test_v0_test_is_off_the_training_grid_inside_its_box():
    ctx = P.V0_TEST_CONTEXTS
    assert len(ctx) >= 12 and len(set(ctx)) == len(ctx)
    g = P.TRAINING_GRID
    for c in ctx:
        assert not g.is_node(c), c
        assert g.in_box(c), c
        # every coordinate off the grid, and a friction triple that is not the nominal one
        assert c.wob_kn not in g.wob_kn and c.rpm not in g.rpm and c.initial_rpm not in g.initial_rpm, c
        assert c.friction_factors != (1.0, 1.0, 1.0), c
    # the checks can fail: a grid node and a point outside the box
    assert g.is_node(P.Context(120.0, 80.0, 50.0, (0.9, 1.0, 1.1)))
    assert not g.in_box(P.Context(110.0, 130.0, 60.0)) and not g.in_box(P.Context(110.0, 90.0, 60.0, (0.8, 1, 1)))
    assert all(not g.in_box(c) for c in P.V0_OOD_CONTEXTS)
    assert all(g.in_box(c) for c in P.PAPER_CONTEXTS) and all(g.is_node(c) for c in P.PAPER_CONTEXTS)


def test_suite_seeds_are_reserved_test_seeds_and_rig_test_is_400_plus_nominal():
    seen = []
    for s in P.SUITES.values():
        if s.name != "paper":
            assert all(c.seed in P.TEST_SEEDS for c in s.cases), s.name
            seen += [c.seed for c in s.cases]
    assert len(seen) == len(set(seen))  # no two cases share a seed
    rig = P.suite("rig-test")
    randomized = [c for c in rig.cases if c.context is None]
    nominal = [c for c in rig.cases if c.context is not None]
    assert len(randomized) >= 400 and all(c.env_id == P.RIG_ID and "randomize" not in c.env_kwargs
                                          for c in randomized)
    assert [c.context.wob_kn for c in nominal] == [100.0, 120.0, 140.0, 160.0]
    assert all(c.in_training_box and c.env_kwargs["randomize"] is None for c in nominal)
    assert P.suite("v0-ood").target is False and P.suite("v0-test").target
    for a, b in ((P.TRAINING_SEEDS, P.SELECTION_SEEDS), (P.SELECTION_SEEDS, P.TEST_SEEDS),
                 (P.TRAINING_SEEDS, P.TEST_SEEDS)):
        assert not a.overlaps(b.start, b.stop)
    from agents.config import MAX_SEED

    assert P.TEST_SEEDS.stop - 1 <= MAX_SEED  # evaluate.py --seed accepts every test seed


@pytest.mark.parametrize("name", ["v0-test", "v0-ood", "paper"])
def test_every_context_case_constructs_a_valid_env_on_its_context(name):
    for case in P.suite(name).cases:
        env = gym.make(case.env_id, **case.env_kwargs)
        obs, info = env.reset(seed=case.seed)
        c = case.context
        assert env.observation_space.contains(obs), case.label
        assert (info["wob_ref_kn"], info["rpm_ref"], info["initial_rpm"]) == (c.wob_kn, c.rpm, c.initial_rpm)
        assert (info["scale_a1"], info["scale_a2"], info["scale_beta"]) == c.friction_factors
        assert info["string_length_m"] == c.string_length_m
        sc = env.unwrapped.scenario
        assert sc == c.scenario() and env.unwrapped.friction == c.law()
        env.step(env.action_space.sample() * 0)
        env.close()


def test_rig_test_cases_construct_valid_envs():
    rig = P.suite("rig-test")
    for case in rig.cases[:3] + rig.cases[-4:]:
        env = gym.make(case.env_id, **case.env_kwargs)
        _, info = env.reset(seed=case.seed)
        lo, hi = RIG_RANDOMIZE["wob_kn"]
        assert lo <= info["wob_ref_kn"] <= hi and info["sensor_noise"] == 0.01
        if case.context is not None:
            assert info["wob_ref_kn"] == case.context.wob_kn and info["scale_a1"] == 1.0
        env.close()


# --------------------------------------------------------------------------------------------------
# leaks


def test_no_shipped_training_or_selection_leaks_into_the_test_suites():
    sources = shipped_sources()
    names = {s.name.split(" (")[0] for s in sources}
    assert {f"agents/pretrained/{p.parent.name}" for p in PRETRAINED.glob("*/config.yml")} <= names
    assert len(sources) >= 2 * (len(list(PRETRAINED.glob("*/config.yml"))) + 2 + 6)  # both roles of each
    assert P.context_leaks(sources) == []
    assert P.seed_leaks(sources) == []


def test_leak_checks_fail_on_deliberately_leaking_configs():
    # a CMA-ES config training on a v0-test context (110 kN, 70 rpm, from 60 rpm, friction drawn around it)
    leaky = {"algo": "cmaes", "train_scenarios": {"wob_kn": [110], "rpm": [70]},
             "env_kwargs": {"initial_rpm": 60, "randomize": {"friction_scale": 0.15}}}
    lines = P.context_leaks(config_sources("leaky-cmaes", leaky, P.V0_ID))
    assert lines and all("v0-test case '110 kN, 70 rpm, from 60 rpm" in s for s in lines), lines
    # the same config on the rig env does not train on v0 contexts
    assert P.context_leaks(config_sources("leaky-cmaes", leaky, P.RIG_ID)) == []
    # an SB3 config randomizing over the whole box covers every v0-test context
    box = {"algo": "sac", "n_envs": 8, "env_kwargs": {"randomize": {
        "wob_kn": [100, 160], "rpm": [60, 120], "initial_rpm": [50, 90], "friction_scale": 0.15}}}
    covered = P.context_leaks(sb3_sources("box-sac", box, P.V0_ID))
    assert len(covered) == len(P.V0_TEST_CONTEXTS)
    # seeds: an SB3 run seeded in the test range, a CMA-ES run whose resampled seeds walk into it
    assert P.seed_leaks(sb3_sources("late-seed", {**box, "seed": 2_000_000_003}, P.V0_ID))
    walk = {"algo": "cmaes", "seed": 1_999_990_000, "generations": 300, "resample_seeds": True}
    assert any("cmaes" in s for s in P.seed_leaks(cmaes_sources("walk", walk, P.RIG_ID)))
    assert P.seed_leaks(cmaes_sources("walk", {**walk, "resample_seeds": False}, P.RIG_ID)) == []


def test_shipped_agents_on_v0_test_are_out_of_sample():
    """What each shipped agent trained on, against v0-test (the data behind the README's train-split lines)."""
    sources = [s for s in shipped_sources() if s.name.startswith("agents/pretrained/")]
    for s in sources:
        if s.env_id == P.V0_ID:  # trained on v0: fixed start 70 rpm and nominal friction, which v0-test is not;
            g = P.TRAINING_GRID  # or the train split: only grid nodes, none of them a v0-test coordinate
            on_grid = all(isinstance(s.dims[k], tuple) and set(s.dims[k]) <= set(v) for k, v in
                          (("wob_kn", g.wob_kn), ("rpm", g.rpm), ("initial_rpm", g.initial_rpm)))
            assert on_grid or (s.dims["initial_rpm"] == (70.0,) and s.dims["friction_a1"] == (1.0,)), s.name
        assert not any(s.covers(c) for c in P.V0_TEST_CONTEXTS if s.env_id == P.V0_ID), s.name


# --------------------------------------------------------------------------------------------------
# the env kwargs the suites need: friction factors and the string length


def test_friction_factors_scale_the_law_and_multiply_the_drawn_ones():
    env = gym.make("DrillString-v0", friction_factors=(0.9, 1.1, 1.05))
    _, info = env.reset(seed=0)
    assert (info["scale_a1"], info["scale_a2"], info["scale_beta"]) == (0.9, 1.1, 1.05)
    plain = gym.make("DrillString-v0", randomize={"friction_scale": 0.1})
    scaled = gym.make("DrillString-v0", randomize={"friction_scale": 0.1}, friction_factors=(0.9, 1.1, 1.05))
    a, b = plain.reset(seed=5)[1], scaled.reset(seed=5)[1]
    assert b["scale_a1"] == pytest.approx(0.9 * a["scale_a1"])
    assert b["scale_beta"] == pytest.approx(1.05 * a["scale_beta"])
    for bad, match in (((1, 1), "three factors"), ((1, 1, 3.0), r"friction_factors\[2\] = 3.0 .*\[0.5, 2\]"),
                       ("abc", "three factors")):
        with pytest.raises(ValueError, match=match):
            EnvConfig(friction_factors=bad)
    with pytest.raises(ValueError, match=r"string_length_m = 500.0 .*\[1000, 10000\] m"):
        EnvConfig(string_length_m=500.0)


@pytest.mark.parametrize("length", [2400.0, 3600.0])
def test_env_string_length_is_simulates_string(length):
    """The env on a 20 % shorter / longer string runs the kernel on DrillString(length=L): the bit speed after
    5 s of held torque equals drill_env.simulate's on that string, and differs from the paper string's."""
    from drill_env.params import BitRockLaw, Controller, DrillString, Scenario
    from drill_env.simulate import simulate

    def env_bit(L):
        env = gym.make("DrillString-v0", string_length_m=L, friction_factors=(0.9, 1.1, 1.05), t_end=5.0)
        env.reset(seed=0)
        for _ in range(500):
            info = env.step(np.array([-0.5, 0.0], dtype=np.float32))[4]
        return info["omega_bit"]

    ctrl = Controller(kp=0.0, ki=0.0, torque_cmd=10e3, torque_min=0.0, torque_max=40e3)
    law = BitRockLaw(source="eq6", scale_a1=0.9, scale_a2=1.1, scale_beta=1.05)
    tr = simulate(Scenario(t_end=5.0), ctrl, law=law, string=DrillString(length=length), t_end=5.0)
    assert env_bit(length) == float(tr["omega_bit"][0, -1])
    assert abs(env_bit(length) - env_bit(3000.0)) > 1.0


@pytest.mark.slow
@pytest.mark.parametrize("length", [2400.0, 3600.0])
def test_fast_kernel_matches_the_reference_on_the_ood_strings(length):
    """The fixed-step kernel stays accurate on the v0-ood strings (checked against scipy's RK45)."""
    from drill_env.params import BitRockLaw, Controller, DrillString, Scenario
    from drill_env.simulate import simulate

    ctrl = Controller(kp=0.0, ki=0.0, torque_cmd=10e3, torque_min=0.0, torque_max=40e3)
    kw = dict(law=BitRockLaw(source="eq6"), string=DrillString(length=length), t_end=5.0)
    fast = simulate(Scenario(t_end=5.0), ctrl, **kw)
    ref = simulate(Scenario(t_end=5.0), ctrl, integrator="reference", **kw)
    assert float(fast["omega_bit"][0, -1]) == pytest.approx(float(ref["omega_bit"][0, -1]), rel=1e-4)


def test_the_train_split_has_no_context_leak_while_a_box_over_the_same_ranges_has():
    """randomize="train" (and CMA-ES train_scenarios: train) draws only grid nodes: no v0-test context; a
    continuous box over the same ranges covers every one of them; a choice holding v0-test values leaks."""
    g = P.TRAINING_GRID
    split = {"algo": "sac", "n_envs": 8, "env_kwargs": {"randomize": P.TRAIN_RANDOMIZE}}
    assert P.context_leaks(sb3_sources("split-sac", split, P.V0_ID)) == []
    assert P.context_leaks(sb3_sources("split-sac", {**split, "env_kwargs": {"randomize": P.grid_randomize()}},
                                       P.V0_ID)) == []
    assert P.context_leaks(cmaes_sources("split-cmaes", {"algo": "cmaes", "train_scenarios": "train"}, P.V0_ID)) == []
    box = {"algo": "sac", "n_envs": 8, "env_kwargs": {"randomize": {
        "wob_kn": [min(g.wob_kn), max(g.wob_kn)], "rpm": [min(g.rpm), max(g.rpm)],
        "initial_rpm": [min(g.initial_rpm), max(g.initial_rpm)], "friction_scale": g.friction_scale}}}
    assert len(P.context_leaks(sb3_sources("box-sac", box, P.V0_ID))) == len(P.V0_TEST_CONTEXTS)
    leaky = {"algo": "sac", "n_envs": 8, "env_kwargs": {"randomize": {
        **P.grid_randomize(), "wob_kn": {"choice": [100, 110]}, "rpm": {"choice": [70, 80]},
        "initial_rpm": {"choice": [60, 80]}}}}
    lines = P.context_leaks(sb3_sources("leaky-choice", leaky, P.V0_ID))
    assert len(lines) == 2 and all("110 kN, 70 rpm" in s for s in lines), lines  # from 60 and from 80 rpm
    # selection on the protocol's selection set: grid contexts, selection seeds; on a box it would leak
    sel = sb3_sources("split-sac", {**split, "selection": "train-grid"}, P.V0_ID)[1]
    assert sel.role == "selection" and sel.dims["wob_kn"] == g.wob_kn and P.context_leaks([sel]) == []
    assert all(P.SELECTION_SEEDS.start <= lo < hi <= P.SELECTION_SEEDS.stop for lo, hi in sel.seed_spans)
    assert len(P.context_leaks(sb3_sources("box-sac", {**box, "selection": "env-random"}, P.V0_ID))) == \
        2 * len(P.V0_TEST_CONTEXTS)  # training and selection both cover them
    cm_sel = cmaes_sources("split-cmaes", {"algo": "cmaes", "train_scenarios": "train", "selection": "train-grid"},
                           P.V0_ID)
    assert P.context_leaks(cm_sel) == [] and P.seed_leaks(cm_sel) == []
    assert cm_sel[1].seed_spans == ((P.SELECTION_SEEDS.start, P.SELECTION_SEEDS.start + 16),)
    # CMA-ES on the grid's nodes with friction drawn: grid_env_kwargs adds the friction range on v0
    src = cmaes_sources("split-cmaes", {"algo": "cmaes", "train_scenarios": "train"}, P.V0_ID)[0]
    assert src.dims["initial_rpm"] == g.initial_rpm and src.dims["friction_a1"] == P.Interval(0.85, 1.15)


def test_the_rig_train_split_draws_training_seeds_and_selects_on_selection_seeds():
    """sac.yml [DrillStringRig-v1] (sac_rig_split): training episodes draw the rig's own randomization from the
    envs' reset seeds seed + i (training seeds), the best model is selected on env-random episodes from selection
    seeds; neither meets rig-test's reserved block, and the check fails on a config seeded inside it."""
    section = yaml.safe_load((HYPERPARAMS / "sac.yml").read_text())[drill_env.RIG_V1_ENV_ID]
    assert section["selection"] == "env-random" and section["env_kwargs"]["wob_penalty"] == 1.0
    rig_test = P.suite("rig-test")
    lo, hi = min(c.seed for c in rig_test.cases), max(c.seed for c in rig_test.cases) + 1
    for seed in (0, 1, 2):
        train, select = sb3_sources("rig-split", {"algo": "sac", **section, "seed": seed}, drill_env.RIG_V1_ENV_ID)
        assert train.dims["wob_kn"] == P.Interval(*RIG_RANDOMIZE["wob_kn"])  # the rig's randomization, not nominal
        assert select.dims["rpm"] == P.Interval(*RIG_RANDOMIZE["rpm"])
        assert train.seed_spans == ((seed, seed + 8),) and all(s in P.TRAINING_SEEDS for s in train.seed_spans[0])
        (slo, shi), = select.seed_spans
        assert P.SELECTION_SEEDS.start <= slo < shi <= P.SELECTION_SEEDS.stop and not (slo < hi and lo < shi)
        assert P.seed_leaks([train, select]) == [] and P.context_leaks([train, select]) == []
    assert P.seed_leaks(sb3_sources("late", {"algo": "sac", **section, "seed": lo + 5}, drill_env.RIG_V1_ENV_ID))
