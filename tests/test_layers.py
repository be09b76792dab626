"""The house's layers, checked: every import of a bruce module (module level or inside a function) goes down the
layers or stays in its own package, and the module-level import graph has no cycle.

Layers, bottom up (a package imports its own layer and the layers below):
  0 errors, config, enums, jsonout   1 model, shm   2 control, analysis, sysid, log   3 sim, hw   4 threads
  5 bridge, viz, campaign   6 bench   7 cli
"""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1] / "bruce"
LAYER = {"errors": 0, "config": 0, "enums": 0, "jsonout": 0, "model": 1, "shm": 1, "control": 2, "analysis": 2, "sysid": 2,
         "log": 2, "sim": 3, "hw": 3, "threads": 4, "bridge": 5, "viz": 5, "campaign": 5, "bench": 6, "cli": 7}


def _modules() -> dict[str, pathlib.Path]:
    out = {}
    for f in ROOT.rglob("*.py"):
        rel = f.relative_to(ROOT.parent).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        out[".".join(parts)] = f
    return out


MODULES = _modules()


def _imports(tree: ast.AST, toplevel_only: bool) -> list[tuple[int, str]]:
    nodes = tree.body if toplevel_only else list(ast.walk(tree))
    out = []
    for n in nodes:
        if isinstance(n, ast.Import):
            out += [(n.lineno, a.name) for a in n.names]
        elif isinstance(n, ast.ImportFrom) and n.module and n.level == 0:
            # `from pkg import mod` depends on pkg.mod (a submodule), `from mod import name` on mod
            subs = [f"{n.module}.{a.name}" for a in n.names if f"{n.module}.{a.name}" in MODULES]
            out += [(n.lineno, m) for m in subs] if len(subs) == len(n.names) else [(n.lineno, n.module)]
    return [(ln, m) for ln, m in out if m == "bruce" or m.startswith("bruce.")]


def layer_violations() -> list[str]:
    bad = []
    for name, f in MODULES.items():
        parts = name.split(".")
        if len(parts) < 2:
            continue
        me = parts[1]
        for ln, m in _imports(ast.parse(f.read_text()), toplevel_only=False):
            mp = m.split(".")
            if len(mp) < 2 or mp[1] not in LAYER or me not in LAYER or mp[1] == me:
                continue
            if LAYER[mp[1]] > LAYER[me]:
                bad.append(f"{f.relative_to(ROOT.parent)}:{ln} ({me}, layer {LAYER[me]}) imports "
                           f"{'.'.join(mp[:2])} (layer {LAYER[mp[1]]})")
    return sorted(set(bad))


def module_cycles() -> list[list[str]]:
    mods = MODULES
    graph = {}
    for name, f in mods.items():
        deps = {m for _, m in _imports(ast.parse(f.read_text()), toplevel_only=True) if m in mods and m != name}
        graph[name] = deps
    index, low, stack, on, sccs, counter = {}, {}, [], set(), [], [0]

    def strong(v: str) -> None:  # Tarjan
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                sccs.append(sorted(comp))

    for v in graph:
        if v not in index:
            strong(v)
    return sccs


def test_every_package_has_a_layer():
    pkgs = {p.name.removesuffix(".py") for p in ROOT.iterdir() if not p.name.startswith("_")
            and (p.is_dir() and (p / "__init__.py").exists() or p.suffix == ".py")}
    assert pkgs - set(LAYER) == set()


def test_imports_go_down_the_layers():
    assert layer_violations() == []


def test_no_import_cycle_at_module_level():
    assert module_cycles() == []


if __name__ == "__main__":
    for v in layer_violations():
        print(v)
    for c in module_cycles():
        print("cycle:", " -> ".join(c))


def test_import_linter_contracts_are_kept():
    """The same rule as import-linter contracts (``[tool.importlinter]`` of pyproject.toml), run by the tool itself:
    it also sees indirect chains and imports inside functions."""
    tool = pathlib.Path(sys.executable).parent / "lint-imports"      # the console script of the installed package
    r = subprocess.run([str(tool), "--config", "pyproject.toml", "--no-cache"], cwd=ROOT.parent, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0 and "0 broken" in r.stdout, r.stdout[-3000:] + r.stderr[-2000:]
