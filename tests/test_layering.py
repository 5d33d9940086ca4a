"""The layers import only downward (docs/layout.md): read from the source with ``ast``, every
import counted (module level, inside functions and under ``TYPE_CHECKING``)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("marl_aris", "baselines")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports() -> dict[str, set[str]]:
    """module -> the project modules it imports (``from a.b import c`` counts as ``a.b.c`` when
    that is a module, else ``a.b``)."""
    files = {_module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        is_pkg = path.name == "__init__.py"
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative import
                    anchor = name.split(".") if is_pkg else name.split(".")[:-1]
                    anchor = anchor[: len(anchor) - node.level + 1]
                    base = ".".join(anchor + ([base] if base else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in files else base for a in node.names]
            else:
                continue
            deps.update(t for t in targets if t.split(".")[0] in PACKAGES)
        deps.discard(name)
        graph[name] = deps
    return graph


GRAPH = _imports()


def _within(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def _offenders(layer: str, allowed) -> list[str]:
    return sorted(
        f"{m} -> {d}" for m, deps in GRAPH.items() if _within(m, layer) for d in deps if not allowed(d)
    )


def test_the_graph_reads_the_package():
    assert {
        "marl_aris.spec",
        "marl_aris.task",
        "marl_aris.sim.action",
        "marl_aris.physics.ris",
        "baselines.los",
    } <= set(GRAPH)
    assert "marl_aris.task.contract" in GRAPH["marl_aris.task.task"]


def test_physics_imports_nothing_above_it():
    assert _offenders("marl_aris.physics", lambda d: _within(d, "marl_aris.physics")) == []


def test_spec_and_algo_import_only_the_spec():
    assert GRAPH["marl_aris.spec"] == set()
    allowed = lambda d: _within(d, "marl_aris.algo") or d == "marl_aris.spec"  # noqa: E731
    assert _offenders("marl_aris.algo", allowed) == []


def test_the_simulator_never_imports_the_task_the_faces_or_the_learner():
    above = ("marl_aris.task", "marl_aris.envs", "marl_aris.train", "marl_aris.algo", "baselines")
    assert _offenders("marl_aris.sim", lambda d: not any(_within(d, a) for a in above)) == []


def test_the_task_imports_no_face_learner_or_baseline():
    above = ("marl_aris.envs", "marl_aris.train", "marl_aris.algo", "baselines")
    assert _offenders("marl_aris.task", lambda d: not any(_within(d, a) for a in above)) == []


@pytest.mark.parametrize("layer", ["marl_aris.envs", "marl_aris.train"])
def test_envs_and_train_import_nothing_from_the_baselines(layer):
    assert _offenders(layer, lambda d: not _within(d, "baselines")) == []


def test_no_subpackage_imports_the_package_root():
    """The root (``marl_aris/__init__.py``) sits on top of the package: it registers the gym id
    and hands out the env factories lazily; nothing of the package imports it back."""
    assert sorted(m for m, deps in GRAPH.items() if m.startswith("marl_aris.") and "marl_aris" in deps) == []


def _circles() -> list[tuple[str, ...]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[tuple[str, ...]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in GRAPH.get(v, ()):
            if w not in GRAPH:
                continue
            if w not in index:
                visit(w)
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
                out.append(tuple(sorted(comp)))

    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    return sorted(out)


def test_no_module_imports_itself_back_through_others():
    assert _circles() == []
