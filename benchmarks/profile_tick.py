"""Where the env tick's time goes: the compiled tick against the bare kernel step, on the same trajectories.

    python benchmarks/profile_tick.py [--envs 1024] [--ticks 400] [--repeats 5] [--id DrillString-v0]

Single-threaded (serial tick) so that CPU per env-step is measured without thread scheduling. For one
batch of ``--envs`` systems under random actions it times, on copies of the same start and the same
actions:

* ``tick``: the env's compiled tick (``_envstep.tick_serial``: action map, kernel, info, observation,
  reward);
* ``kernel in tick layout``: only the action map and the kernel step, on the packed ``systems`` rows;
* ``kernel, own arrays``: the kernel's :func:`drill_env.kernel.advance` (serial) on contiguous state
  arrays, one 10 ms step per call, the actions applied by numpy between calls;
* ``observe``: only the info channels + observation (``_observe``), per system;
* ``tick + direct policy``: the linear direct policy (the shipped layout, 100 parameters) and the tick of every
  row in one compiled call over all the ticks (:class:`agents.direct.compiled.CompiledPolicyLoop`, what the
  CMA-ES evaluation runs), the policy's actions instead of the random ones.

Medians over ``--repeats``; us of CPU per env-step.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import drill_env  # noqa: E402,F401
from drill_env import _envstep as es  # noqa: E402
from drill_env import kernel  # noqa: E402


@njit(cache=False)
def _kernel_only(systems, flags, string, settings):
    nd = string.shape[1]
    ne = nd - 1
    ns = systems.shape[1] - es.COL_STATE
    work = np.empty((9, ns))
    rec = np.empty((0, kernel.N_OUT))
    n_sub = int(settings[es.SET_N_SUB])
    dt = settings[es.SET_DT]
    alpha = settings[es.SET_ALPHA]
    k_el, m_off = string[es.STRING_K_EL, :ne], string[es.STRING_M_OFF, :ne]
    cp, inv = string[es.STRING_CP], string[es.STRING_INV]
    for b in range(systems.shape[0]):
        ep = systems[b, es.COL_EPISODE:es.COL_EPISODE + es.N_EPISODE]
        c = systems[b, es.COL_CTRL:es.COL_CTRL + kernel.N_CTRL]
        a0 = min(max(systems[b, es.COL_ACTION], -1.0), 1.0)
        a1 = min(max(systems[b, es.COL_ACTION + 1], -1.0), 1.0)
        c[kernel.C_TORQUE_CMD] = 0.5 * (a0 + 1.0) * ep[es.EP_TORQUE_MAX]
        c[kernel.C_WOB_CMD] = ep[es.EP_WOB_REF] * (1.0 + ep[es.EP_WOB_FRAC] * a1)
        y = systems[b, es.COL_STATE:]
        ph, tb, ok = kernel._advance_one(y, flags[b, es.FLAG_PHASE], systems[b, es.COL_TIME], n_sub, dt, c,
                                         systems[b, es.COL_LAW:es.COL_LAW + kernel.N_LAW], k_el, m_off, cp, inv,
                                         alpha, rec, 0, work)
        flags[b, es.FLAG_PHASE] = ph
        systems[b, es.COL_TIME] = tb
        systems[b, es.COL_TICKS] += 1.0


@njit(cache=False)
def _observe_only(systems, flags, string, settings, sensor_log, obs):
    for b in range(systems.shape[0]):
        es._observe(b, systems, flags, string, settings, sensor_log, obs, False)


def _batch(env_id: str, n: int, seed: int = 0):
    env = gym.make_vec(env_id, num_envs=n, parallel=False)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(300):  # past the start-up, into stick-slip
        env.step(rng.uniform(-1, 1, (n, 2)))
    return env.unwrapped._batch if hasattr(env, "unwrapped") else env._batch


def _time(fn, n_ticks, n_envs) -> float:
    c0 = time.process_time()
    fn()
    return (time.process_time() - c0) / (n_ticks * n_envs) * 1e6


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--envs", type=int, default=1024)
    p.add_argument("--ticks", type=int, default=400)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--id", default="DrillString-v0")
    args = p.parse_args(argv)
    n, nt = args.envs, args.ticks
    b = _batch(args.id, n)
    acts = np.random.default_rng(1).uniform(-1, 1, (nt, n, 2))
    snap = [a.copy() for a in b._args]

    def restore():
        for a, s in zip(b._args, snap, strict=True):
            a[...] = s

    def run_tick():
        for k in range(nt):
            b.action[...] = acts[k]
            es.tick_serial(*b._args)

    def run_kernel_layout():
        for k in range(nt):
            b.action[...] = acts[k]
            _kernel_only(b.systems, b.flags, b.string, b.settings)

    def run_observe():
        for _ in range(nt):
            _observe_only(*b._args)

    from agents.direct.compiled import CompiledPolicyLoop
    from agents.direct.features import PolicyConfig, initial_params, new_history

    pcfg = PolicyConfig()  # the shipped direct policies' layout (100 parameters), at the dynwob warm start
    rows = np.repeat(initial_params(pcfg, "dynwob")[None], n, axis=0)

    def run_policy_tick():
        loop = CompiledPolicyLoop(pcfg, b, rows, new_history(pcfg, n), with_rate=False)
        loop.run(0, nt)

    sp = b.sp
    state0 = np.ascontiguousarray(b.state)
    phase0, t0, status0 = b.phase.copy(), b.t.copy(), b.status.copy()
    ctrl0, law0 = np.ascontiguousarray(b.ctrl), np.ascontiguousarray(b.law)
    tmax = b.episode[:, es.EP_TORQUE_MAX].copy()
    wref = b.episode[:, es.EP_WOB_REF].copy()
    frac = b.episode[:, es.EP_WOB_FRAC].copy()
    dt = float(b.settings[es.SET_DT])

    def run_kernel_own():
        state, phase, t, status, ctrl = state0.copy(), phase0.copy(), t0.copy(), status0.copy(), ctrl0.copy()
        c0 = time.process_time()
        for k in range(nt):
            a = np.clip(acts[k], -1.0, 1.0)
            ctrl[:, kernel.C_TORQUE_CMD] = 0.5 * (a[:, 0] + 1.0) * tmax
            ctrl[:, kernel.C_WOB_CMD] = wref * (1.0 + frac * a[:, 1])
            kernel.advance(sp, state, phase, t, status, ctrl, law0, dt, 1, parallel=False)
        return time.process_time() - c0

    # compile
    for fn in (run_tick, run_kernel_layout, run_observe, run_policy_tick):
        restore()
        fn()
    run_kernel_own()
    res = {"tick": [], "tick + direct policy, one compiled call": [], "kernel (tick layout)": [], "observe": [],
           "kernel (own arrays, numpy actions)": []}
    for _ in range(args.repeats):
        restore()
        res["tick"].append(_time(run_tick, nt, n))
        restore()
        res["tick + direct policy, one compiled call"].append(_time(run_policy_tick, nt, n))
        restore()
        res["kernel (tick layout)"].append(_time(run_kernel_layout, nt, n))
        restore()
        res["observe"].append(_time(run_observe, nt, n))
        res["kernel (own arrays, numpy actions)"].append(run_kernel_own() / (nt * n) * 1e6)
    print(f"{args.id}, {n} envs, {nt} ticks, serial, CPU us per env-step (median of {args.repeats})")
    for k, v in res.items():
        print(f"  {k:<40}{statistics.median(v):8.3f}")


if __name__ == "__main__":
    main()
