"""Bit-exact fingerprints of the env and the kernel, to compare two checkouts (e.g. a speed-up against its base).

    python benchmarks/trajectory_digest.py [--out digests.json]       # in each checkout, then diff the files
    python benchmarks/trajectory_digest.py --compare a.json b.json

Runs fixed trajectories -- ``DrillString-v0`` and ``DrillStringRig-v0`` as single envs (random and bang-bang
actions, surface and full observations, a numerical failure), as ``make_vec`` serial and threaded (with
autoresets), and ``simulate`` on the paper's cases -- and prints one sha256 per trajectory over every
observation, reward, flag, info value and kernel state byte. Equal digests: bitwise-equal results.
``tests/test_tick_bitwise.py`` holds the digests of the commit the fast tick started from.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import drill_env  # noqa: E402,F401

#: The info keys of the commit the digests were recorded at (later keys, e.g. ``cost``, are not hashed).
INFO_KEYS = ("t", "omega_bit", "omega_table", "torque_table", "torque_bit", "wob", "stuck", "angle_error",
             "twist", "bit_rpm", "table_rpm", "reward_deviation", "reward_torque", "reward_wob")
#: The kernel state entries of that commit (u, v, the accumulators, the actuators; later entries not hashed).
BASE_STATE = 2 * 11 + 5


def _actions(rng: np.random.Generator, n_steps: int, shape) -> np.ndarray:
    a = rng.uniform(-1.2, 1.2, (n_steps, *shape))
    for k in range(n_steps):
        if k % 41 < 6:
            a[k] = rng.choice([-1.0, 1.0], shape)  # bang-bang stretches
    return a


def _feed(h, *arrays) -> None:
    for x in arrays:
        h.update(np.ascontiguousarray(np.asarray(x, dtype=np.float64)).tobytes())


def single(env_id: str, kwargs: dict, seed: int, n_steps: int, fail_at: int | None = None) -> str:
    env = gym.make(env_id, **kwargs)
    u = env.unwrapped
    h = hashlib.sha256()
    obs, info = env.reset(seed=seed)
    _feed(h, obs, [info[k] for k in INFO_KEYS])
    for k, a in enumerate(_actions(np.random.default_rng(seed), n_steps, (2,))):
        if fail_at is not None and k == fail_at:
            u._batch.state[0, 4] = np.nan
        obs, r, term, trunc, info = env.step(a)
        _feed(h, obs, [r, term, trunc], [info[k] for k in INFO_KEYS], u._batch.state[0, :BASE_STATE])
        if term or trunc:
            obs, info = env.reset()
            _feed(h, obs)
    return h.hexdigest()


def vector(env_id: str, n: int, parallel: bool, seed: int, n_steps: int, **kwargs) -> str:
    env = gym.make_vec(env_id, num_envs=n, parallel=parallel, **kwargs)
    b = env._batch
    h = hashlib.sha256()
    obs, info = env.reset(seed=seed)
    _feed(h, obs, [info[k] for k in INFO_KEYS])
    for a in _actions(np.random.default_rng(seed), n_steps, (n, 2)):
        obs, r, term, trunc, info = env.step(a)
        _feed(h, obs, r, term, trunc, [info[k] for k in INFO_KEYS], b.state[:, :BASE_STATE], b.phase)
    return h.hexdigest()


def kernel_runs() -> str:
    from drill_env.paper import PAPER_CASES
    from drill_env.params import Actuators, Controller, Scenario
    from drill_env.simulate import simulate

    h = hashlib.sha256()
    sc = [Scenario(wob_kn=c.wob_kn, t_end=30.0) for c in PAPER_CASES]
    co = [Controller(kp=c.kp, ki=c.ki, kw_kns=c.kw_kns) for c in PAPER_CASES]
    for act in (Actuators(), Actuators(torque_lag_s=0.08, torque_slew_knm_s=100.0, wob_lag_s=1.0,
                                       wob_slew_kn_s=10.0)):
        tr = simulate(sc, co, actuators=act)
        _feed(h, tr.t, *[tr.channels[k] for k in sorted(tr.channels)], *[tr.energy[k] for k in sorted(tr.energy)])
    return h.hexdigest()


def digests() -> dict[str, str]:
    out = {}
    for env_id in ("DrillString-v0", "DrillStringRig-v0"):
        out[f"{env_id}/single"] = single(env_id, {}, 0, 1500)
        out[f"{env_id}/single-full"] = single(env_id, {"obs_mode": "full", "t_end": 3.0}, 1, 700)
        out[f"{env_id}/single-fail"] = single(env_id, {}, 2, 200, fail_at=120)
        out[f"{env_id}/vec64-serial"] = vector(env_id, 64, False, 3, 400, t_end=2.0)
        out[f"{env_id}/vec256-threads"] = vector(env_id, 256, True, 4, 300, t_end=1.5)
    tick50 = {"control_dt": 0.05, "t_end": 20.0, "sensor_delay_ticks": 2}  # a133cd0's preset delay, in ticks
    out["DrillStringRig-v0/single-tick50ms"] = single("DrillStringRig-v0", tick50, 6, 500)
    out["DrillString-v0/table2-penalties"] = single(
        "DrillString-v0", {"friction_source": "table2", "wob_kn": 100.0, "torque_penalty": 0.3,
                           "wob_penalty": 1.0}, 5, 800)
    out["simulate/paper-cases"] = kernel_runs()
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", help="write the digests as JSON here")
    p.add_argument("--compare", nargs=2, metavar=("A", "B"), help="compare two digest files")
    args = p.parse_args(argv)
    if args.compare:
        a, b = (json.loads(Path(f).read_text()) for f in args.compare)
        bad = [k for k in a if a[k] != b.get(k)]
        for k in a:
            print(f"{'equal  ' if k not in bad else 'DIFFERS'} {k}")
        return 1 if bad else 0
    d = digests()
    for k, v in d.items():
        print(f"{v}  {k}")
    if args.out:
        Path(args.out).write_text(json.dumps(d, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
