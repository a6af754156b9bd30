"""The PPO ablation of issue 17: each ingredient on an equal budget, several seeds, one table.

    python benchmarks/ablation_ppo.py --budget 300000 --seeds 0 1 2 --out runs/ablation_ppo
    python benchmarks/ablation_ppo.py --out runs/ablation_ppo --table-only      # the table of what has run

Every variant is ``python train.py`` with its YAML (``benchmarks/ablation_ppo.yml`` -- the plain PPO config of
before issue 17 -- for PPO, else ``agents/hyperparams/<algo>.yml``) and the overrides of
:data:`VARIANTS`, ``-n BUDGET`` env steps, seed k, run folder ``<out>/<variant>_seed<k>``; runs one at a
time (the 2-core machine), a finished run (its ``model.zip``) is not redone. The score of a run is the J of
its best model (selected on the paper-WOB evaluation during training, ``best.json``) at each of the four
paper WOBs; the table gives per variant the IQM over seeds x WOBs with the 95 % stratified bootstrap
interval of the scoreboard (:func:`evaluation.scoreboard.stats.interval`, rliable), the mean J per WOB, the
number of seeds whose J is below the paper's PI at every WOB, the final evaluation's J_mean, and the
training throughput (env-steps/s from ``timing.json``, evaluations included). Variants that fail are kept.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

WOBS = (100, 120, 140, 160)
#: The PPO variants' base: agents/hyperparams/ppo.yml as it was before issue 17 (frozen beside this script).
BASE_PPO = Path(__file__).with_suffix(".yml")
MIX = "initial_mix={sliding: 0.3, stuck: 0.2, steady: 0.5}"
CENTRED = "action_mode=centred_torque"
NO_OBS_NORM = "normalize={norm_obs: false, norm_reward: true}"
#: name -> (algo, extra --env-kwargs, extra -params, what it is)
VARIANTS: dict[str, tuple[str, list[str], list[str], str]] = {
    "plain": ("ppo", [], [], "ppo.yml before issue 17: table torque 0..T_max, the paper's start"),
    "rawobs": ("ppo", [], [NO_OBS_NORM], "observations not normalized (rewards still are)"),
    "centred": ("ppo", [CENTRED], [], "torque centred on T_0"),
    "mix": ("ppo", [MIX], [], "initial states sliding 0.3 / stuck 0.2 / steady 0.5"),
    "centred+mix": ("ppo", [CENTRED, MIX], [], "both"),
    "centred+mix+rawobs": ("ppo", [CENTRED, MIX], [NO_OBS_NORM], "both, observations not normalized"),
    "speed_setpoint": ("ppo", ["action_mode=speed_setpoint"], [], "action 0 sets the drive's PI set point"),
    "rppo+centred+mix+rawobs": ("rppo", [CENTRED, MIX], [NO_OBS_NORM],
                                "RecurrentPPO (LSTM, no obs history), both, observations not normalized"),
    "tqc": ("tqc", [], [], "TQC with SAC's recipe (PI warm-up, table torque)"),
}
#: The variants run by default (TQC only on request: ~9x PPO's cost per step, like SAC).
DEFAULT_VARIANTS = [v for v in VARIANTS if v != "tqc"]


def run_dir(out: Path, name: str, seed: int) -> Path:
    return out / f"{name.replace('+', '_')}_seed{seed}"


def train(out: Path, name: str, seed: int, budget: int, extra: list[str]) -> int:
    """Run one variant and seed (skipped when its model.zip exists); train.py's exit code."""
    algo, env_kw, params, _ = VARIANTS[name]
    d = run_dir(out, name, seed)
    if (d / "model.zip").is_file():
        return 0
    if d.exists():  # an interrupted run: start it again (the budget is short)
        import shutil

        shutil.rmtree(d)
    cmd = [sys.executable, "train.py", "--algo", algo, "--seed", str(seed), "-n", str(budget), "--run-dir", str(d),
           "--no-progress", *extra]
    if algo == "ppo":  # the plain PPO of before issue 17, not the shipped config
        cmd += ["-conf", str(BASE_PPO)]
    if env_kw:
        cmd += ["--env-kwargs", *env_kw]
    if params:
        cmd += ["-params", *params]
    print("[ablation]", " ".join(cmd), flush=True)
    return subprocess.call(cmd, cwd=ROOT)


def pi_reference() -> dict[int, float]:
    """J of the paper's PI (Table 3 gains, baseline ``pi``) at each paper WOB on the agents' interface."""
    import gymnasium as gym

    from baselines.registry import make_baseline
    from drill_env.rollout import episode_metrics, run_episode

    out = {}
    for w in WOBS:
        env = gym.make("DrillString-v0", wob_kn=float(w), control_dt=0.1, torque_max_knm=16.0)
        out[w] = episode_metrics(run_episode(env, make_baseline("pi", env), seed=0))["J"]
    return out


def read_run(d: Path) -> dict | None:
    try:
        best = json.loads((d / "best.json").read_text())
        timing = json.loads((d / "timing.json").read_text())
    except (OSError, ValueError):
        return None
    last = None
    if (d / "eval_progress.csv").is_file():  # the run's last evaluation (the one reader of its records)
        from evaluation.time_to_beat import read_progress

        prog = read_progress(d, wobs=WOBS)
        last = float(np.mean([prog.J[w][-1] for w in WOBS]))
    steps = float(timing.get("env_steps", timing.get("steps", 0)))
    wall = float(timing.get("wall_s", 0.0))
    return {"J": [float(best[f"J_{w}kN"]) for w in WOBS], "final_J_mean": last, "steps_per_s": steps / max(wall, 1e-9),
            "wall_s": wall, "rop": float(best.get("rop_ratio", float("nan")))}


def table(out: Path, seeds: list[int], budget: int | None) -> str:
    from evaluation.scoreboard.stats import interval

    pi = pi_reference()
    lines = [
        "| variant | seeds | IQM J (%) [95 % CI] | J per WOB 100 / 120 / 140 / 160 kN (%) "
        "| seeds below PI at every WOB | final J_mean (%) | env-steps/s |",
        "|---|---:|---:|---|---:|---:|---:|",
    ]
    for name, (_, _, _, what) in VARIANTS.items():
        runs = [r for s in seeds if (r := read_run(run_dir(out, name, s))) is not None]
        if not runs:
            continue
        x = np.array([r["J"] for r in runs]) * 100.0
        est = interval(x, "iqm")
        below = sum(all(j < pi[w] * 100.0 for j, w in zip(row, WOBS, strict=True)) for row in x)
        per_wob = " / ".join(f"{v:.1f}" for v in x.mean(axis=0))
        finals = [r["final_J_mean"] for r in runs if r["final_J_mean"] is not None]
        sps = np.mean([r["steps_per_s"] for r in runs])
        lines.append(f"| `{name}` ({what}) | {len(runs)} | {est.value:.1f} [{est.lo:.1f}, {est.hi:.1f}] | {per_wob} | "
                     f"{below}/{len(runs)} | {np.mean(finals) * 100:.1f} | {sps:.0f} |")
    pi_row = " / ".join(f"{100 * pi[w]:.1f}" for w in WOBS)
    budget_txt = f"{budget} env steps per run" if budget else "the budget of each run's config"
    sac = json.loads((ROOT / "agents" / "pretrained" / "sac" / "timing.json").read_text())
    sac_txt = (f"SAC for comparison (the shipped agents/pretrained/sac, timing.json): {sac['env_steps']} env steps in "
               f"{sac['wall_s']:.0f} s = {sac['env_steps'] / sac['wall_s']:.0f} env-steps/s")
    return ("\n".join(lines) + f"\n\nPaper's PI (Table 3 gains, 0.1 s tick): {pi_row} %. {budget_txt}. {sac_txt}. "
            "Env-steps/s include the evaluations, on the shared 2-core machine.\n")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--budget", type=int, default=300_000, help="env steps per run")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=DEFAULT_VARIANTS)
    p.add_argument("--out", type=Path, default=Path("runs/ablation_ppo"))
    p.add_argument("--table-only", action="store_true", help="only write the table of the runs already there")
    args = p.parse_args(argv)
    out = args.out if args.out.is_absolute() else ROOT / args.out
    if not args.table_only:
        for seed in args.seeds:  # seed-major: every variant has its first seed before any has its third
            for name in args.variants:
                train(out, name, seed, args.budget, ["--eval-freq", "20000"])
    text = table(out, args.seeds, args.budget)
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
