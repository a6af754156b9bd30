"""Copy a trained run into ``agents/pretrained/<name>/`` (model, VecNormalize stats, config, command).

    python -m agents.ship runs/sac_20250101-120000 sac [--final]

Takes the run's best model (lowest eval J on the paper scenario; ``--final`` for the final one) and writes
``model.zip``, ``vecnormalize.pkl``, ``config.yml``, ``command.txt`` (the training command), ``best.json``
(the eval metrics at selection) and ``timing.json`` (training wall time and env steps) into the target
folder, which ``evaluate.py`` accepts as a policy. The folder is written whole (a fresh temporary folder, then
renamed): an existing name is refused unless ``--force``, and then replaced entirely. A direct-search run
(train.py --algo cmaes) ships its ``best_policy.json`` (``--final``: ``mean_policy.json``, the last distribution
mean) as ``policy.json``.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

from agents.rundir import RunPaths
from drill_env.cli import EXIT_BAD_INPUT, CLIError, OneLineErrorParser, print_error
from drill_env.files import temp_folder


def _check_name(name: str) -> None:
    """CLIError unless ``name`` is one plain path component (no separator, not '', '.' or '..', no leading dot)."""
    if not name or name in (".", "..") or "/" in name or "\\" in name or name.startswith(".") or "\0" in name:
        raise CLIError(f"name {name!r} is not allowed; allowed: one plain folder name such as sac_rop (no '/', "
                       f"not empty, not starting with '.')")


def _files(run: RunPaths, final: bool) -> dict[str, Path]:
    """{name in the shipped folder: source file} of a run; CLIError if a required one is missing."""
    if (run.root / "best_policy.json").is_file():  # direct search
        from agents.direct.config import MEAN_POLICY_FILE
        from agents.direct.policy import RUN_POLICY_FILE, SHIPPED_POLICY_FILE

        required = {SHIPPED_POLICY_FILE: run.root / (MEAN_POLICY_FILE if final else RUN_POLICY_FILE)}
        optional = {}
    else:
        model, vn = (run.model, run.vecnormalize) if final else (run.best_model, run.best_vecnormalize)
        required = {"model.zip": model}
        optional = {"vecnormalize.pkl": vn}
    required |= {"config.yml": run.config, "command.txt": run.command}
    optional |= {run.timing.name: run.timing} | ({} if final else {"best.json": run.best_json})
    for p in required.values():
        if not p.is_file():
            raise CLIError(f"{p} is missing")
    return required | {k: p for k, p in optional.items() if p.is_file()}


def ship(run_dir: Path, name: str, final: bool = False, root: Path | None = None, force: bool = False) -> Path:
    """Ship the run ``run_dir`` as ``<root>/<name>/`` (root: agents/pretrained): its files are written into a
    fresh temporary folder beside the target, which then replaces the target whole -- nothing of an earlier
    agent of that name survives. CLIError for a name that is not one plain folder name, a name that is
    taken (unless ``force``) or a run that lacks a required file."""
    _check_name(name)
    run = RunPaths(Path(run_dir))
    if not run.root.is_dir():
        raise CLIError(f"no such run folder {str(run.root)!r}")
    root = root or Path(__file__).resolve().parent / "pretrained"
    dest = root / name
    if dest.exists() and not force:
        raise CLIError(f"{dest} already exists; pass --force to replace it whole")
    if dest.exists() and not dest.is_dir():
        raise CLIError(f"{dest} is a file, not a shipped folder")
    files = _files(run, final)
    root.mkdir(parents=True, exist_ok=True)
    tmp = temp_folder(root, prefix=f".{name}.")
    old = None
    try:
        for target, src in files.items():
            shutil.copyfile(src, tmp / target)
        if dest.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{name}.old.", dir=root))
            dest.replace(old / name)
        tmp.replace(dest)
    except BaseException:
        if old is not None and not dest.exists():
            (old / name).replace(dest)  # put the earlier agent back
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    return dest


def main(argv=None) -> int:
    p = OneLineErrorParser(prog="python -m agents.ship", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument("name")
    p.add_argument("--final", action="store_true", help="ship the final model instead of the best one")
    p.add_argument("--force", action="store_true", help="replace an agent of that name (the folder whole)")
    args = p.parse_args(argv)
    try:
        dest = ship(args.run_dir, args.name, args.final, force=args.force)
    except CLIError as exc:
        print_error(p.prog, str(exc))
        return EXIT_BAD_INPUT
    print(f"shipped {args.run_dir} -> {dest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
