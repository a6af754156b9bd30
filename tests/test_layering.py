"""The layering of issue 19: ``drill_env <- baselines <- agents <- evaluation <- scripts`` (tools/import_graph.py)."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The one-release alias modules that point up to where their command moved.
ALIASES = {("agents.scoreboard.__main__", "evaluation.scoreboard"), ("baselines.table", "evaluation.baseline_table")}


def _graph():
    spec = importlib.util.spec_from_file_location("import_graph", ROOT / "tools" / "import_graph.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.report(ROOT)


def test_no_import_cycle_and_imports_only_go_up_the_layers():
    r = _graph()
    assert r["cycles"] == []
    assert {tuple(e) for e in r["upward_imports"]} <= ALIASES


def test_one_episode_loop_and_one_traj_keys():
    """The Python episode loops live in drill_env/rollout.py and TRAJ_KEYS is written once; the only other
    place that steps an env is CMA-ES's batched population evaluator (tested against the loop in
    tests/agents/test_cmaes.py), beside the SB3 VecEnv adapter's own step."""
    def files_with(text, pkgs=("drill_env", "baselines", "agents", "evaluation")):
        return {str(p.relative_to(ROOT)) for pkg in pkgs for p in (ROOT / pkg).rglob("*.py") if text in p.read_text()}

    assert files_with("TRAJ_KEYS = (") == {"drill_env/rollout.py"}
    assert files_with(".step(", ("baselines", "agents", "evaluation")) == {
        "agents/direct/evaluator.py", "agents/sb3/vec_adapter.py"}
