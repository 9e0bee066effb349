"""The package's layering: no import cycles between grasptune's modules (function-level imports
included), and the learning package imports nothing from the evaluation."""

from __future__ import annotations

import ast
from pathlib import Path

import grasptune

PACKAGE = Path(grasptune.__file__).resolve().parent


def module_graph() -> dict[str, set[str]]:
    """grasptune module -> the grasptune modules it imports anywhere in its source."""
    modules = {}
    for path in PACKAGE.rglob("*.py"):
        parts = ("grasptune", *path.relative_to(PACKAGE).with_suffix("").parts)
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        modules[name] = path
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [f"{node.module}.{a.name}" for a in node.names] + [node.module]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            for target in targets:
                if target in modules and target != name:
                    graph[name].add(target)
                    break
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_the_graph_sees_known_imports():
    graph = module_graph()
    assert "grasptune.plan.candidates" in graph["grasptune.plan.planner"]
    assert "grasptune.plan.planner" in graph["grasptune.evaluation.trials"]  # function-level


def test_no_import_cycles():
    assert cycles(module_graph()) == []


def test_cycle_detection_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_learning_imports_nothing_from_the_evaluation():
    graph = module_graph()
    learning = [m for m in graph if m.startswith("grasptune.learn")]
    assert learning
    for module in learning:
        assert not {t for t in graph[module] if t.startswith("grasptune.evaluation")}, module


def test_the_online_path_imports_nothing_from_the_evaluation_or_the_simulator():
    graph = module_graph()
    for module in (m for m in graph if m.startswith(("grasptune.plan", "grasptune.sensing"))):
        assert not {
            t for t in graph[module] if t.startswith(("grasptune.evaluation", "grasptune.sim"))
        }, module
