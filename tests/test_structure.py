"""The import structure of ``ftmas_env`` (read from the source, nothing imported): no cycle but the scenario
registration loop, and an engine that imports neither the faces nor anything above the core."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "ftmas_env"
REGISTRATION_LOOP = {"ftmas_env.registry", "ftmas_env.scenarios", "ftmas_env.scenarios.integrator_chain",
                     "ftmas_env.scenarios.large", "ftmas_env.scenarios.paper", "ftmas_env.scenarios.perturbed"}
FACES = {"ftmas_env.env", "ftmas_env.centralized", "ftmas_env.vector", "ftmas_env.render", "ftmas_env.cli"}


def _modules() -> dict[str, Path]:
    out = {}
    for path in ROOT.rglob("*.py"):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _imports(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the modules it imports anywhere in its file (at import time or in a function), packages above
    it left out; names outside ``ftmas_env`` kept as their top-level package."""
    graph = {}
    for name, path in modules.items():
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                subs = [f"{node.module}.{a.name}" for a in node.names]
                targets = [t for t in subs if t in modules] or [node.module]
            else:
                continue
            for target in targets:
                while target not in modules and "." in target and target.startswith("ftmas_env"):
                    target = target.rpartition(".")[0]
                if not target.startswith("ftmas_env"):
                    target = target.partition(".")[0]
                if target != name and not name.startswith(target + "."):
                    found.add(target)
        graph[name] = found
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(comp)

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_the_only_import_cycle_is_the_scenario_registration_loop():
    assert _cycles(_imports(_modules())) == [REGISTRATION_LOOP]


def test_the_engine_imports_no_face_and_nothing_above_the_core():
    graph = _imports(_modules())
    for name, targets in graph.items():
        if name.startswith("ftmas_env.engine"):
            assert not targets & (FACES | {"training", "baselines", "benchmarks", "gymnasium.vector"}), name


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [{"a", "b", "c"}]
