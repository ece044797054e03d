"""The architecture's one-way data flow: no import circle inside ``acslam_env``.

DESIGN.md: the simulation knows nothing of the server or the env; the server is built over the
simulation; the env maps agent names onto both. The reward (``acslam_env.reward``) sits between:
the server calls it, it reads the simulation's robots and planner, and knows nothing of the
server or the env. A circle of imports would let a lower part
reach back up. Every import counts, those only for type checking too, so that a circle cannot
hide behind ``TYPE_CHECKING``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import acslam_env

PACKAGE = Path(acslam_env.__file__).parent


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Module -> the acslam_env modules it imports (a package counts as its ``__init__``)."""
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                base = node.module
                for alias in node.names:  # "from acslam_env.world import grid" names a module
                    sub = f"{base}.{alias.name}"
                    targets.add(sub if sub in modules else base)
            elif isinstance(node, ast.Import):
                targets.update(alias.name for alias in node.names)
        graph[name] = {t for t in targets if t in modules and t != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle as [a, b, ..., a], or None (depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return [*path[path.index(nxt) :], nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        path.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state and (found := visit(start)):
            return found
    return None


def test_the_cycle_finder_finds_a_planted_circle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert find_cycle(graph) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_import_circle_inside_acslam_env():
    graph = import_graph()
    assert "acslam_env.simulation" in graph and "acslam_env.server" in graph["acslam_env.env"]
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph))


def test_the_simulation_knows_nothing_of_the_server_or_the_env():
    graph = import_graph()
    for low in ("acslam_env.simulation", "acslam_env.navigation", "acslam_env.robot"):
        assert not graph[low] & {"acslam_env.server", "acslam_env.env"}, low
    assert "acslam_env.env" not in graph["acslam_env.server"]


def test_the_reward_is_below_the_server_and_above_the_simulation():
    graph = import_graph()
    reward = {name for name in graph if name.startswith("acslam_env.reward")}
    assert "acslam_env.reward.matrix" in reward
    assert "acslam_env.reward" in graph["acslam_env.server"]
    for name in reward:
        assert not graph[name] & {"acslam_env.server", "acslam_env.env"}, name
    for low in ("acslam_env.simulation", "acslam_env.navigation", "acslam_env.robot"):
        assert not graph[low] & reward, low
