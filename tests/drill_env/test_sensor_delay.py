"""The measurement delay as a time (issue 21, item 9): ``sensor_delay_s`` is rounded up to ticks of any
``control_dt``; ``DrillStringRig-v0`` gets 20 ms at every tick; ``sensor_delay_ticks`` works as before."""

import gymnasium as gym
import numpy as np
import pytest

import drill_env  # noqa: F401  (registers the ids)
from drill_env.env_config import EnvConfig
from drill_env.presets import RIG, RIG_SENSOR_DELAY_S, PresetDelay, delay_ticks, rig_sensor_delay_ticks


@pytest.mark.parametrize(("delay_s", "dt", "ticks"), [
    (0.02, 0.01, 2), (0.02, 0.1, 1), (0.02, 0.005, 4), (0.02, 0.001, 20), (0.02, 0.015, 2), (0.02, 0.03, 1),
    (0.0, 0.01, 0), (0.3, 0.1, 3), (0.03, 0.01, 3), (0.021, 0.01, 3), (0.07, 0.01, 7)])
def test_delay_ticks_rounds_up_without_float_error(delay_s, dt, ticks):
    assert delay_ticks(delay_s, dt) == ticks
    assert ticks * dt >= delay_s - 1e-12  # never shorter than asked


@pytest.mark.parametrize(("dt", "ticks"), [(0.01, 2), (0.1, 1), (0.005, 4), (0.001, 20)])
def test_rig_gets_20_ms_at_every_control_dt_and_says_so_in_the_reset_info(dt, ticks):
    env = gym.make("DrillStringRig-v0", control_dt=dt, t_end=1.0)
    _, info = env.reset(seed=0)
    assert env.unwrapped.config.sensor_delay_ticks == ticks == rig_sensor_delay_ticks(dt)
    assert info["sensor_delay_ticks"] == ticks and info["sensor_delay_s"] == pytest.approx(ticks * dt)
    vec = gym.make_vec("DrillStringRig-v0", num_envs=2, control_dt=dt, t_end=1.0)
    _, vinfo = vec.reset(seed=0)
    assert (vinfo["sensor_delay_ticks"] == ticks).all()
    env.close(), vec.close()


def test_rig_default_tick_is_bitwise_the_old_two_ticks():
    """At the default 10 ms tick the registered 20 ms is exactly the rig's former sensor_delay_ticks = 2."""
    def run(**kw):
        env = gym.make("DrillStringRig-v0", t_end=1.0, **kw)
        obs = [env.reset(seed=7)[0]]
        rng = np.random.default_rng(1)
        for _ in range(100):
            obs.append(env.step(rng.uniform(-1, 1, 2).astype(np.float32))[0])
        return np.array(obs)

    assert np.array_equal(run(), run(sensor_delay_ticks=2))
    assert np.array_equal(run(sensor_delay_s=0.02), run(sensor_delay_ticks=2))
    assert not np.array_equal(run(), run(sensor_delay_ticks=1))


def test_explicit_ticks_replace_the_rigs_preset_seconds_and_v0_has_no_delay():
    assert gym.make("DrillStringRig-v0", control_dt=0.1, sensor_delay_ticks=3).unwrapped.config.sensor_delay_ticks == 3
    assert gym.make("DrillStringRig-v0", sensor_delay_s=0.05).unwrapped.config.sensor_delay_ticks == 5
    assert gym.make("DrillString-v0", control_dt=0.1).unwrapped.config.sensor_delay_ticks == 0
    assert gym.make("DrillString-v0", control_dt=0.1, sensor_delay_s=0.02).unwrapped.config.sensor_delay_ticks == 1
    assert isinstance(RIG["sensor_delay_s"], PresetDelay) and RIG["sensor_delay_s"] == RIG_SENSOR_DELAY_S
    # validated once: the folded config rebuilds itself
    cfg = EnvConfig(sensor_delay_s=0.02)
    assert (cfg.sensor_delay_ticks, cfg.sensor_delay_s) == (2, None) and EnvConfig(**cfg.as_kwargs()) == cfg


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"sensor_delay_ticks": 2, "sensor_delay_s": 0.02}, "both set; give the measurement delay once"),
    ({"sensor_delay_ticks": 0, "sensor_delay_s": 0.0}, "both set"),
    ({"sensor_delay_s": -0.01}, r"sensor_delay_s = -0.01 .*allowed: \[0, 10\] s"),
    ({"sensor_delay_s": float("nan")}, "sensor_delay_s"),
    ({"sensor_delay_s": "0.02"}, "sensor_delay_s must be a finite number"),
    ({"sensor_delay_s": 2.0, "t_end": 1.0}, r"sensor_delay_ticks = 200 \(sensor_delay_s = 2 s at control_dt"),
])
def test_bad_delay_is_one_clear_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        EnvConfig(**kwargs)


def test_rig_refuses_plain_seconds_together_with_ticks():
    with pytest.raises(ValueError, match="both set"):
        gym.make("DrillStringRig-v0", sensor_delay_ticks=1, sensor_delay_s=0.02)
