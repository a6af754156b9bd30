"""The causal part of the start-up floor (issue 18): ``python -m evaluation.startup_floor``.

From the paper's start (every node at 70 rpm, untwisted, full WOB on the bit) nothing the table does reaches the
bit before the torsional wave has crossed the string, t_w = L / c, c = sqrt(G / rho) (0.95 s for the paper's
3000 m). Until then the WOB is the bit's only lever, and the least WOB (the action's lower bound, -frac) slows
the bit's deceleration most. So the deviation integral over [0, t_w] with the WOB action at -1 is a floor for
that window's share of J under any policy (the FE model's wave front is not sharp: the top torque's effect on
this number is printed beside it, as the spread between table torque 0 and T_max).

Printed per env and WOB: t_w, the window's contribution to J (percentage points of a 100-s J) at WOB -1 with
the table torque at 0 and at T_max, and at the full WOB with the torque at T_max, for comparison.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from drill_env import ENV_ID, RIG_ENV_ID
from drill_env.cli import CLIError, OneLineErrorParser, guarded_main

PROG = "python -m evaluation.startup_floor"


class _Const:
    def __init__(self, a):
        self.a = np.asarray(a, dtype=np.float32)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.a, None


def wave_time_s() -> float:
    from drill_env.params import DrillString

    ds = DrillString()
    return ds.length / math.sqrt(ds.shear_modulus / ds.density)


def window_points(env_id: str, wob_kn: float, action, t_end_j: float = 100.0, seed: int = 0) -> float:
    """Percentage points of a ``t_end_j``-s J from [0, L / c] under the constant ``action``."""
    import gymnasium as gym

    import drill_env  # noqa: F401
    from drill_env.rollout import run_episode
    from evaluation.optimal import Problem

    tw = wave_time_s()
    kw = {**Problem(env_id, wob_kn).env_kwargs(), "t_end": max(0.5, math.ceil(2 * tw))}
    env = gym.make(env_id, **kw)
    try:
        tr = run_episode(env, _Const(action), seed=seed)
    finally:
        env.close()
    t, wb, wr = tr["t"], tr["omega_bit"], float(tr["omega_ref"])
    sel = t <= tw + 1e-12
    return 100.0 * float(np.trapezoid(np.abs(wb[sel] - wr) / wr, t[sel])) / t_end_j


def main_args(args) -> int:
    tw = wave_time_s()
    print(f"L / c = {tw:.4f} s")
    print("| env | WOB kN | floor pts (WOB -1, torque 0) | WOB -1, torque T_max | full WOB +1, torque T_max |")
    print("|---|---|---|---|---|")
    for e in args.env:
        for w in args.wob_kn:
            if not (math.isfinite(w) and w > 0):
                raise CLIError(f"--wob-kn = {w:g} is out of range; allowed: > 0")
            lo, hi, full = (window_points(e, w, a) for a in ((-1.0, -1.0), (1.0, -1.0), (1.0, 1.0)))
            print(f"| {e} | {w:g} | {lo:.4f} | {hi:.4f} | {full:.4f} |")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = OneLineErrorParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("--env", nargs="+", default=[ENV_ID, RIG_ENV_ID], choices=[ENV_ID, RIG_ENV_ID])
    p.add_argument("--wob-kn", nargs="+", type=float, default=[100.0, 120.0, 140.0, 160.0])
    return guarded_main(PROG, main_args, p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
