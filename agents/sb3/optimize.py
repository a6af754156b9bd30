"""``train.py --optimize N_TRIALS``: an Optuna search over our own YAML keys, then confirmation on full horizons.

    python train.py --algo ppo --optimize 14 --optimize-timesteps 120000 --optimize-seeds 2 --confirm-top 1 \
        --run-dir runs/ppo_optimize          # the study behind agents/hyperparams/ppo.yml (again: resumes it)

The search (the command above and :data:`SEARCH_SPACE` make it reproducible):

* the base config is the run config ``train.py`` would train (YAML section + command-line overrides), saved
  as ``<dir>/base_config.yml`` at the first call and reused on resume; its own values of the search space are
  the study's first trial (the reference the search has to beat);
* each trial draws the keys of :data:`SEARCH_SPACE` (dotted paths into the run config: ``hyperparameters.*``,
  ``policy_kwargs.*`` inside ``hyperparameters.policy_kwargs``, ``normalize.norm_obs``, ``n_envs``) with TPE
  (``optuna.samplers.TPESampler(seed=--seed)``) and trains ``--optimize-timesteps`` env steps (a short horizon)
  for each of ``--optimize-seeds K`` training seeds (``--seed`` + 0..K-1) in ``<dir>/trials/trial_<n>[_seed<k>]``
  with the run's own evaluation every ``eval_freq`` steps (the score that selects its best model: J_mean over
  ``eval_wob_kn``, or J over the ``selection`` episodes -- training / selection scenarios only, never a test
  case); each evaluation's score is reported to Optuna (seed k's at k x the short horizon + its step) and the
  trial is pruned by the median rule (``MedianPruner``: worse than the median of earlier trials at the same
  step); its value is the **worst** over its seeds of their best score, so a configuration that learns on one
  seed only does not win;
* the study lives in ``<dir>/study.db`` (sqlite): the same command continues it up to N_TRIALS trials;
* confirmation: the ``--confirm-top K`` best finished trials are trained again on the full horizon
  (``--confirm-timesteps``, default the base config's ``n_timesteps``) in ``<dir>/confirm/trial_<n>``; the one
  with the lowest best score is written as ``<dir>/best.yml``, a hyperparameter YAML (one section for the
  env id) that can be shipped as ``agents/hyperparams/<algo>.yml``; ``<dir>/confirm.json`` has every result.
"""

from __future__ import annotations

import copy
import json
import sys
import time
from pathlib import Path
from typing import Any

from agents.config import CONFIG_KEYS, write_config
from agents.rundir import RunPaths
from drill_env.cli import CLIError

#: The search space: dotted config key -> ("loguniform" | "uniform", low, high) or ("categorical", choices).
#: PPO's, narrowed to the keys that move a 12-16 trial study (issue 17): the ingredients the ablation found
#: necessary stay fixed in the base config (centred torque, initial-state mix, raw observations, the train
#: split, ``wob_penalty``), and so do n_envs 8 and gSDE (without it the Gaussian noise per tick runs the bit away).
SEARCH_SPACE: dict[str, tuple] = {
    "hyperparameters.learning_rate": ("loguniform", 1e-4, 1e-3),
    "hyperparameters.n_steps": ("categorical", [256, 512, 1024]),
    "hyperparameters.batch_size": ("categorical", [128, 256, 512]),
    "hyperparameters.n_epochs": ("categorical", [5, 10, 20]),
    "hyperparameters.gamma": ("categorical", [0.95, 0.98, 0.99]),
    "hyperparameters.gae_lambda": ("categorical", [0.9, 0.95, 0.98]),
    "hyperparameters.clip_range": ("categorical", [0.1, 0.2, 0.3]),
    "hyperparameters.ent_coef": ("loguniform", 1e-6, 1e-2),
    "policy_kwargs.log_std_init": ("uniform", -3.0, -1.0),
    "policy_kwargs.net_arch": ("categorical", ["64x64", "256x256", "linear_actor"]),
}
#: The network choices of ``policy_kwargs.net_arch`` (Optuna's categorical choices must be plain values).
NET_ARCHS = {"64x64": [64, 64], "256x256": [256, 256], "linear_actor": {"pi": [], "vf": [64, 64]}}
STUDY_NAME = "train_optimize"
BASE_CONFIG, STUDY_DB, BEST_YAML, CONFIRM_JSON = "base_config.yml", "study.db", "best.yml", "confirm.json"


def sample(trial, space: dict[str, tuple] = SEARCH_SPACE) -> dict[str, Any]:
    """One trial's values of the search space, by dotted key."""
    out = {}
    for key, spec in space.items():
        kind = spec[0]
        if kind == "categorical":
            out[key] = trial.suggest_categorical(key, spec[1])
        elif kind in ("loguniform", "uniform"):
            out[key] = trial.suggest_float(key, spec[1], spec[2], log=kind == "loguniform")
        else:
            raise ValueError(f"search space {key}: unknown kind {kind!r}")
    return out


def base_values(base: dict[str, Any], space: dict[str, tuple] = SEARCH_SPACE) -> dict[str, Any]:
    """The base config's own values of the search space's keys (inside each key's range or choices; a key
    the base does not set, or sets outside the space, is left out): the study's first trial, the reference."""
    from agents.sb3.hyperparams import _dict_expr

    hp = base.get("hyperparameters") or {}
    pk = hp.get("policy_kwargs") or {}
    pk = dict(_dict_expr(pk, "policy_kwargs") if isinstance(pk, str) else pk)
    norm = base.get("normalize")
    norm = norm if isinstance(norm, dict) else {"norm_obs": bool(norm), "norm_reward": bool(norm)}
    out = {}
    for key, spec in space.items():
        head, _, name = key.partition(".")
        src = {"hyperparameters": hp, "policy_kwargs": pk, "normalize": norm}.get(head, base)
        k = name or head
        if k not in src:
            continue
        v = src[k]
        if key == "policy_kwargs.net_arch":
            v = next((n for n, a in NET_ARCHS.items() if a == v), None)
        if spec[0] == "categorical" and v in spec[1]:
            out[key] = v
        elif spec[0] != "categorical" and isinstance(v, (int, float)) and spec[1] <= float(v) <= spec[2]:
            out[key] = float(v)
    return out


def apply(base: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
    """The run config ``base`` with the sampled ``values`` (dotted keys) put in."""
    from agents.sb3.hyperparams import _dict_expr

    cfg = copy.deepcopy(base)
    hp = cfg.setdefault("hyperparameters", {})
    pk = hp.get("policy_kwargs") or {}
    pk = dict(_dict_expr(pk, "policy_kwargs") if isinstance(pk, str) else pk)
    for key, v in values.items():
        head, _, name = key.partition(".")
        if head == "hyperparameters":
            hp[name] = v
        elif head == "policy_kwargs":
            pk[name] = NET_ARCHS[v] if name == "net_arch" else v
        elif head == "normalize":
            norm = cfg.get("normalize")
            norm = dict(norm) if isinstance(norm, dict) else ({"norm_obs": True, "norm_reward": True} if norm else {})
            norm[name] = v
            cfg["normalize"] = norm
        elif not name and head in CONFIG_KEYS:
            cfg[head] = v
        else:
            raise ValueError(f"search space key {key!r} is not a config key")
    if pk:
        hp["policy_kwargs"] = pk
    if not hp.get("use_sde", False):
        hp.pop("sde_sample_freq", None)
    return cfg


def train_config(cfg: dict[str, Any], root: Path, watcher=None) -> float:
    """Train the run config ``cfg`` in the run folder ``root`` (reused when it already holds a finished run);
    its best selection score (J_mean or J; inf when no evaluation ran). ``watcher(eval_callback, model) ->
    bool``: called at every step, False stops the training."""
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    from agents.sb3.callbacks import PaperEvalCallback
    from agents.sb3.trainer import build_callbacks, build_envs, build_model, learn_and_save, write_run_folder

    run = RunPaths(root)
    if not (run.model.is_file() and run.best_json.is_file()):
        if root.exists():
            import shutil

            shutil.rmtree(root)  # a trial interrupted midway is run again from its start
        venv, eval_env, eval_vec = build_envs(cfg, run, None)
        model = build_model(cfg, venv, None, device="cpu", verbose=0)
        callbacks, stop = build_callbacks(cfg, run, eval_env, eval_vec)
        write_run_folder(run, cfg, f"train.py --optimize (trial in {root})", new=True)
        if watcher is not None:
            evals = [c for c in callbacks.callbacks if isinstance(c, PaperEvalCallback)]

            class _Watch(BaseCallback):
                def _on_step(self) -> bool:
                    return watcher(evals[0] if evals else None, self.model)

            callbacks = CallbackList([callbacks, _Watch()])
        code = learn_and_save(model, cfg, run, callbacks, stop, resumed=False, progress=False)
        venv.close()
        if code != 0:
            raise CLIError(f"a trial's training failed (exit {code}); see {root}")
    try:
        best = json.loads(run.best_json.read_text())
        return float(best.get("J_mean", best["J"]))
    except (OSError, ValueError, KeyError):
        return float("inf")


def trial_dir(root: Path, number: int, k: int, n_seeds: int) -> Path:
    """The run folder of a trial's ``k``-th training seed (``trial_<n>`` alone when a trial has one seed)."""
    name = f"trial_{number}" if n_seeds == 1 else f"trial_{number}_seed{k}"
    return root / "trials" / name


def _pruning_watch(trial, offset: int):
    """A ``train_config`` watcher reporting each new evaluation's score to Optuna at ``offset`` + the model's
    step (the k-th seed of a trial at k x the short horizon: every trial's seed k is compared at the same
    steps) and stopping the training when the median rule prunes the trial."""
    seen = {"n": 0}

    def watch(ev, model) -> bool:
        if ev is None or ev.n_evaluations == seen["n"] or ev.last_metrics is None:
            return True
        seen["n"] = ev.n_evaluations
        trial.report(float(ev.last_metrics[ev.select_key]), offset + int(model.num_timesteps))
        return not trial.should_prune()

    return watch


def _base_config(args, root: Path) -> dict[str, Any]:
    from agents.config import read_config
    from agents.sb3.run_config import resolve_config

    path = root / BASE_CONFIG
    if path.is_file():
        return read_config(path)
    cfg = resolve_config(args)
    if int(cfg.get("eval_freq", -1)) <= 0:
        raise CLIError("--optimize needs an evaluation (eval_freq > 0): it scores the best model's selection J")
    root.mkdir(parents=True, exist_ok=True)
    write_config(path, cfg)
    return cfg


def best_yaml(cfg: dict[str, Any]) -> dict[str, Any]:
    """A hyperparameter YAML (``{env id: section}``) of a run config: its CONFIG_KEYS, nothing run-specific."""
    section = {k: copy.deepcopy(cfg[k]) for k in CONFIG_KEYS if k in cfg}
    return {cfg["env_id"]: section}


def optimize(args) -> int:
    """Run (or continue) the study of ``args.optimize`` trials, then the confirmation; exit code 0."""
    import optuna
    import torch
    import yaml

    from drill_env.files import atomic_write_text

    torch.set_num_threads(max(1, int(args.torch_threads)))
    n_trials = int(args.optimize)
    if n_trials < 1:
        raise CLIError(f"--optimize = {n_trials} is out of range; allowed: integer >= 1")
    n_seeds = int(args.optimize_seeds)
    if n_seeds < 1:  # before the study or its folder exist
        raise CLIError(f"--optimize-seeds = {n_seeds} is out of range; allowed: integer >= 1")
    if args.resume:
        raise CLIError("--optimize resumes its own study from --run-dir; not with --resume")
    root = Path(args.run_dir or f"runs/{args.algo}_optimize")
    base = _base_config(args, root)
    short = int(args.optimize_timesteps)
    full = int(args.confirm_timesteps or base["n_timesteps"])
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        study_name=STUDY_NAME, storage=f"sqlite:///{(root / STUDY_DB).resolve()}", load_if_exists=True,
        direction="minimize", sampler=optuna.samplers.TPESampler(seed=int(base.get("seed") or 0)),
        pruner=optuna.pruners.MedianPruner(n_startup_trials=3, n_warmup_steps=2 * int(base["eval_freq"])))
    done = [t for t in study.trials if t.state in (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)]
    seed0 = int(base.get("seed") or 0)
    if not study.trials:
        study.enqueue_trial(base_values(base), user_attrs={"reference": "the base config"})

    def objective(trial) -> float:
        values = sample(trial)
        scores = []
        for k in range(n_seeds):
            cfg = apply({**base, "n_timesteps": short, "seed": seed0 + k}, values)
            where = trial_dir(root, trial.number, k, n_seeds)
            scores.append(train_config(cfg, where, _pruning_watch(trial, k * short)))
            if trial.should_prune():
                raise optuna.TrialPruned()
        trial.set_user_attr("scores", scores)
        return max(scores)

    for _ in range(max(0, n_trials - len(done))):
        w0, c0 = time.perf_counter(), time.process_time()
        study.optimize(objective, n_trials=1, catch=(CLIError,))
        t = study.trials[-1]
        print(f"[optimize] trial {t.number}: {t.state.name.lower()}, value {t.value} (seeds: "
              f"{t.user_attrs.get('scores')}; wall {time.perf_counter() - w0:.0f} s, CPU "
              f"{time.process_time() - c0:.0f} s) {t.params}", flush=True)
    finished = sorted((t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE), key=lambda t: t.value)
    if not finished:
        print("[optimize] no trial finished (all pruned or failed): no confirmation, no best.yml", file=sys.stderr)
        return 1
    results = []
    for t in finished[: int(args.confirm_top)]:
        values = {k: t.params[k] for k in SEARCH_SPACE if k in t.params}
        cfg = apply({**base, "n_timesteps": full}, values)
        j = train_config(cfg, root / "confirm" / f"trial_{t.number}")
        results.append({"trial": t.number, "short_score": t.value, "confirm_score": j, "params": values})
        print(f"[optimize] confirm trial {t.number}: score {j:.4f} at {full} steps (short: {t.value:.4f})", flush=True)
    best = min(results, key=lambda r: r["confirm_score"])
    cfg = apply({**base, "n_timesteps": full}, best["params"])
    text = (f"# train.py --optimize: trial {best['trial']} of study {STUDY_NAME} ({root / STUDY_DB}), confirmed score "
            f"{best['confirm_score']:.4f} at {full} env steps\n" + yaml.safe_dump(best_yaml(cfg), sort_keys=False))
    atomic_write_text(root / BEST_YAML, text)
    atomic_write_text(root / CONFIRM_JSON, json.dumps({"best": best, "confirmed": results}, indent=1) + "\n")
    print(f"[optimize] best: trial {best['trial']} -> {root / BEST_YAML}", flush=True)
    return 0
