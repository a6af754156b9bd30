"""Copy a trained run into ``agents/pretrained/<name>/`` (model, VecNormalize stats, config, command).

    python -m agents.ship runs/sac_20250101-120000 sac [--final]

Takes the run's best model (lowest eval J on the paper scenario; ``--final`` for the final one) and writes
``model.zip``, ``vecnormalize.pkl``, ``config.yml``, ``command.txt`` (the training command), ``best.json``
(the eval metrics at selection) and ``timing.json`` (training wall time and env steps) into the target
folder, which ``evaluate.py`` accepts as a policy. A direct-search run (train.py --algo cmaes) ships its
``best_policy.json`` (``--final``: ``mean_policy.json``, the last distribution mean) as ``policy.json``.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from agents.rundir import RunPaths
from drill_env.cli import EXIT_BAD_INPUT, CLIError, OneLineErrorParser, print_error


def ship(run_dir: Path, name: str, final: bool = False, root: Path | None = None) -> Path:
    run = RunPaths(run_dir)
    dest = (root or Path(__file__).resolve().parent / "pretrained") / name
    if (run.root / "best_policy.json").is_file():  # direct search
        from agents.direct.config import MEAN_POLICY_FILE
        from agents.direct.policy import RUN_POLICY_FILE, SHIPPED_POLICY_FILE

        src = run.root / (MEAN_POLICY_FILE if final else RUN_POLICY_FILE)
        for p in (src, run.config, run.command):
            if not p.is_file():
                raise CLIError(f"{p} is missing")
        dest.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dest / SHIPPED_POLICY_FILE)
        for p in (run.config, run.command, run.best_json, run.timing):
            if p.is_file() and not (final and p == run.best_json):
                shutil.copyfile(p, dest / p.name)
        return dest
    model, vn = (run.model, run.vecnormalize) if final else (run.best_model, run.best_vecnormalize)
    for p in (model, run.config, run.command):
        if not p.is_file():
            raise CLIError(f"{p} is missing")
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(model, dest / "model.zip")
    if vn.is_file():
        shutil.copyfile(vn, dest / "vecnormalize.pkl")
    shutil.copyfile(run.config, dest / "config.yml")
    shutil.copyfile(run.command, dest / "command.txt")
    if not final and run.best_json.is_file():
        shutil.copyfile(run.best_json, dest / "best.json")
    if run.timing.is_file():
        shutil.copyfile(run.timing, dest / run.timing.name)
    return dest


def main(argv=None) -> int:
    p = OneLineErrorParser(prog="python -m agents.ship", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument("name")
    p.add_argument("--final", action="store_true", help="ship the final model instead of the best one")
    args = p.parse_args(argv)
    try:
        dest = ship(args.run_dir, args.name, args.final)
    except CLIError as exc:
        print_error(p.prog, str(exc))
        return EXIT_BAD_INPUT
    print(f"shipped {args.run_dir} -> {dest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
