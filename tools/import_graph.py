"""The tree's import graph: import cycles, the largest modules and each package's size.

    python tools/import_graph.py [--root DIR] [--top N] [--json FILE]

Reads every ``*.py`` of the project packages and the top-level scripts (statically, with :mod:`ast`; nothing
is imported), resolves ``import x`` / ``from x import y`` (absolute and relative, including imports inside
functions) to project modules, and prints

- the import cycles (strongly connected components of more than one module, and each one's shortest cycle),
- the ``--top`` largest modules (lines),
- each package's size (modules, lines),
- upward imports across the layers ``drill_env <- baselines <- agents <- evaluation <- scripts``.

Exit status 0 always (it is a measurement, not a check; ``tests`` assert the no-cycle rule).
"""
from __future__ import annotations

import argparse
import ast
import json
from collections import defaultdict
from pathlib import Path

PACKAGES = ("drill_env", "baselines", "agents", "evaluation")
SCRIPTS = ("train.py", "evaluate.py")
LAYERS = {"drill_env": 0, "baselines": 1, "agents": 2, "evaluation": 3, "scripts": 4}


def modules(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for the project packages and the top-level scripts."""
    out: dict[str, Path] = {}
    for pkg in PACKAGES:
        for f in sorted((root / pkg).rglob("*.py")) if (root / pkg).is_dir() else ():
            parts = list(f.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
    for s in SCRIPTS:
        if (root / s).is_file():
            out[s[:-3]] = root / s
    return out


def _resolve(name: str, mods: dict[str, Path]) -> str | None:
    """The longest project module that ``name`` (a dotted import target) lies in."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        cand = ".".join(parts[:k])
        if cand in mods:
            return cand
    return None


def imports(mod: str, path: Path, mods: dict[str, Path]) -> set[str]:
    """Project modules that ``mod`` imports (any depth in the file; ``if TYPE_CHECKING`` ones excluded)."""
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for b in node.body for n in ast.walk(b))
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                pkg = base[:len(base) - (node.level - 1)] if node.level > 1 else base
                prefix = ".".join(pkg + ([node.module] if node.module else []))
            else:
                prefix = node.module or ""
            # ``from pkg import sub`` names the submodule; ``from mod import name`` the module itself
            targets = [f"{prefix}.{a.name}" if f"{prefix}.{a.name}" in mods else prefix for a in node.names]
        else:
            continue
        for t in targets:
            r = _resolve(t, mods)
            # a module's own ancestor packages are imported first anyway: not an edge
            if r is not None and r != mod and not mod.startswith(r + "."):
                out.add(r)
    return out


def sccs(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components (iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on.add(start)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return out


def shortest_cycle(comp: list[str], graph: dict[str, set[str]]) -> list[str]:
    """A shortest cycle inside one component (breadth-first from each member)."""
    members = set(comp)
    best: list[str] = []
    for s in comp:
        prev = {s: None}
        queue = [s]
        found = None
        while queue and found is None:
            nxt = []
            for v in queue:
                for w in sorted(graph[v] & members):
                    if w == s:
                        found = v
                        break
                    if w not in prev:
                        prev[w] = v
                        nxt.append(w)
                if found:
                    break
            queue = nxt
        if found is not None:
            path = [found]
            while prev[path[-1]] is not None:
                path.append(prev[path[-1]])
            cyc = list(reversed(path)) + [s]
            if not best or len(cyc) < len(best):
                best = cyc
    return best


def _layer(mod: str) -> int:
    top = mod.split(".")[0]
    return LAYERS.get(top, LAYERS["scripts"])


def graph_of(root: Path) -> tuple[dict[str, Path], dict[str, set[str]]]:
    mods = modules(root)
    return mods, {m: imports(m, p, mods) for m, p in mods.items()}


def report(root: Path, top: int = 20) -> dict:
    mods, g = graph_of(root)
    lines = {m: len(p.read_text().splitlines()) for m, p in mods.items()}
    comps = sccs(g)
    pkgs: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    for m, n in lines.items():
        key = ".".join(m.split(".")[:2]) if m.split(".")[0] in PACKAGES and "." in m and \
            (root / m.split(".")[0] / m.split(".")[1]).is_dir() else m.split(".")[0]
        if key in SCRIPTS or m in [s[:-3] for s in SCRIPTS]:
            key = "scripts"
        pkgs[key][0] += 1
        pkgs[key][1] += n
    upward = sorted((a, b) for a, deps in g.items() for b in deps if _layer(b) > _layer(a))
    return {
        "cycles": [{"modules": c, "shortest": shortest_cycle(c, g)} for c in comps],
        "largest": sorted(lines.items(), key=lambda kv: -kv[1])[:top],
        "packages": {k: {"modules": v[0], "lines": v[1]} for k, v in sorted(pkgs.items())},
        "total_lines": sum(lines.values()),
        "upward_imports": upward,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default=str(Path(__file__).resolve().parents[1]))
    ap.add_argument("--top", type=int, default=20)
    ap.add_argument("--json", default=None, metavar="FILE")
    a = ap.parse_args(argv)
    r = report(Path(a.root), a.top)
    print(f"import cycles: {len(r['cycles'])}")
    for c in r["cycles"]:
        print("  " + " -> ".join(c["shortest"]) + f"   (component of {len(c['modules'])})")
    print(f"\nlargest {a.top} modules (lines):")
    for m, n in r["largest"]:
        print(f"  {n:5d}  {m}")
    print("\npackages (modules, lines):")
    for k, v in r["packages"].items():
        print(f"  {k:28s} {v['modules']:3d} {v['lines']:6d}")
    print(f"  {'total':28s}     {r['total_lines']:6d}")
    print(f"\nupward imports across layers: {len(r['upward_imports'])}")
    for a_, b in r["upward_imports"]:
        print(f"  {a_} -> {b}")
    if a.json:
        Path(a.json).write_text(json.dumps(r, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
