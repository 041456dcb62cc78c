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


def test_no_experiment_is_named_outside_the_learners_and_the_study_files():
    """Experiments live in study files: no module outside learners/ spells an experiment of the
    paper's study (those whose names are not also a learner or a config section) or builds an
    ExperimentSpec from a literal learner name."""
    from memetic_mj.analysis.study import load_study
    from memetic_mj.learners import REGISTRY, SECTIONS

    names = set(load_study().experiments) - set(REGISTRY) - set(SECTIONS)
    assert {"ga_k1", "ga_k5", "memetic_async", "ga_k1_async_matched"} <= names  # the check has teeth
    literal_spec = re.compile(r"""ExperimentSpec\(\s*["']""")
    for p in PKG.rglob("*.py"):
        if "learners" in p.parts:
            continue
        text = p.read_text()
        assert not literal_spec.search(text), f"{p.relative_to(PKG)} builds an ExperimentSpec of a named learner"
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                assert node.value not in names, f"{p.relative_to(PKG)} names the experiment {node.value!r}"


LAYERS = [
    ("memetic_mj", "memetic_mj.config", "memetic_mj.rng", "memetic_mj.results_io", "memetic_mj.gl"),
    ("memetic_mj.resources", "memetic_mj.jit"),
    ("memetic_mj.rig",),
    ("memetic_mj.engine",),
    ("memetic_mj.learners",),
    ("memetic_mj.analysis",),
    ("memetic_mj.readers", "memetic_mj.tracking"),
    ("memetic_mj.experiments", "memetic_mj.envs"),
    ("memetic_mj.tools",),
    ("memetic_mj.commands",),
    ("memetic_mj.cli", "memetic_mj.__main__"),
]
"""docs/reference/layout.md's layers, top to bottom: a module may import only its own layer and
the ones above it."""


def _layer(module: str) -> int:
    best = None
    for i, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and (best is None or len(p) > best[1]):
                best = (i, len(p))
    assert best is not None, module
    return best[0]


def test_no_import_goes_up_a_layer():
    """Counting imports inside functions: no module imports one from a layer below its own (the
    study layer reads an experiment's spec through a protocol, the reference pages get the parser
    they describe)."""
    up = [(m, n) for m, deps in import_graph().items() for n in deps if _layer(n) > _layer(m) and not n.startswith(m + ".")]
    assert up == [], up


def test_a_command_is_one_module_found_in_the_commands_package(tmp_path, monkeypatch):
    """Adding a command is one file: a module of the commands package with NAME, ORDER,
    parser_args, add_arguments and run is listed in --help at its ORDER; one lacking a part is
    refused by name."""
    import sys

    import memetic_mj.commands as commands

    (tmp_path / "hello.py").write_text(
        'NAME = "hello"\nORDER = 15\n\n\ndef parser_args():\n    return {"help": "say hello"}\n\n\n'
        "def add_arguments(p):\n    pass\n\n\ndef run(args):\n    print('hello')\n    return 0\n"
    )
    monkeypatch.setattr(commands, "__path__", [*commands.__path__, str(tmp_path)])
    monkeypatch.delitem(sys.modules, "memetic_mj.commands.hello", raising=False)
    found = commands._found()
    assert found[:3] == ("train", "hello", "reproduce") and len(found) == len(commands.COMMANDS) + 1
    (tmp_path / "broken.py").write_text('NAME = "broken"\nORDER = 1\n')
    import pytest

    with pytest.raises(ImportError, match="broken is in the commands package but lacks parser_args, add_arguments, run"):
        commands._found()
    for name in ("memetic_mj.commands.hello", "memetic_mj.commands.broken"):
        sys.modules.pop(name, None)
