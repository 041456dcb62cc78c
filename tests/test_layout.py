"""The package layout: no import cycles between modules (counting imports inside functions too),
and no learner name tested outside the learner registry."""

import ast
import re
from pathlib import Path

import memetic_mj

PKG = Path(memetic_mj.__file__).parent


def _module(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def import_graph() -> dict[str, set[str]]:
    mods = {_module(p): p for p in PKG.rglob("*.py")}
    graph = {m: set() for m in mods}
    for m, p in mods.items():
        for node in ast.walk(ast.parse(p.read_text())):
            names = []
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("memetic_mj"):
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names if a.name.startswith("memetic_mj")]
            graph[m] |= {n for n in names if n in mods and n != m}
    return graph


def find_cycle(graph):
    state = {}

    def visit(m, stack):
        state[m] = 1
        for n in graph[m]:
            if state.get(n) == 1:
                return stack + [m, n]
            if n not in state:
                found = visit(n, stack + [m])
                if found:
                    return found
        state[m] = 2
        return None

    for m in graph:
        if m not in state:
            found = visit(m, [])
            if found:
                return found
    return None


def test_no_import_cycles():
    graph = import_graph()
    # a package's __init__ importing its own modules is not a cycle with them
    for m in graph:
        graph[m] = {n for n in graph[m] if not (n.startswith(m + ".") or m.startswith(n + ".") and n != "memetic_mj")}
    assert find_cycle(graph) is None, f"import cycle: {' -> '.join(find_cycle(graph))}"


def test_the_cycle_finder_finds_cycles():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) is not None
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_no_learner_name_is_tested_outside_the_learners():
    pattern = re.compile(r"""learner\s*(==|!=|in)\s*\(?["'](rl|ga|memetic|sarsa)["']""")
    for p in PKG.rglob("*.py"):
        if "learners" in p.parts:
            continue
        assert not pattern.search(p.read_text()), f"{p.relative_to(PKG)} tests a learner's name"
