"""The generated reference pages, committed as ``docs/reference/cli.md`` and ``config.md`` so that
they can be read in the repository too (``make reference``, which calls
:func:`memetic_mj.cli.write_reference_pages`; a test fails when they drift from the code):

* :func:`cli_reference` - every subcommand of ``memetic-mj``, from the argparse parser itself:
  its usage, description, every option with its default and help, and its epilog;
* :func:`config_reference` - every config key of every section (``[task]``, ``[regime]``,
  ``[fleet]``, each learner's and ``[comms]``), from the params dataclasses: type, default, unit,
  the range its ``validate`` checks (read from the ``check_range`` calls in its source), the
  choices and the field's docstring.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import dataclasses
import inspect
import os
import textwrap
from pathlib import Path

UNITS = {
    "_mps": "m/s",
    "_m": "m",
    "_s": "s",
    "_deg": "deg",
    "_kg": "kg",
    "_radps": "rad/s",
}


def _esc(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _option_row(action: argparse.Action, parser: argparse.ArgumentParser) -> str:
    flags = ", ".join(f"`{s}`" for s in action.option_strings) or f"`{action.dest}`"
    if action.metavar:
        flags += f" `{action.metavar}`" if action.option_strings else ""
    elif action.choices and action.option_strings and not isinstance(action, argparse._SubParsersAction):
        flags += " `{" + ",".join(map(str, action.choices)) + "}`"
    default = "" if action.default in (None, False, argparse.SUPPRESS) or action.nargs == 0 else f"`{action.default}`"
    help_text = (action.help or "") % {"default": action.default, "prog": parser.prog} if action.help else ""
    return f"| {flags} | {default} | {_esc(help_text)} |"


WIDTH = 100
"""The width the usage lines are wrapped at (argparse's own wrapping otherwise follows the terminal)."""


@contextlib.contextmanager
def _columns(width: int):
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(width)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old


def cli_reference(parser: argparse.ArgumentParser) -> str:
    """Markdown for every subcommand and option of ``parser`` (``memetic_mj.cli.build_parser()``;
    usage wrapped at :data:`WIDTH` whatever the terminal)."""
    with _columns(WIDTH):
        return _cli_reference(parser)


def _cli_reference(parser: argparse.ArgumentParser) -> str:
    out = [
        "# Command line",
        "",
        "Generated from the command line's own parser (`make reference`; a test fails when this page drifts from it). "
        "`memetic-mj COMMAND --help` prints the same.",
        "",
        "```text",
        parser.format_usage().strip(),
        "```",
        "",
        _esc(parser.description or ""),
        "",
    ]
    subs = _subcommands(parser)
    out += ["| command | what it does |", "|---|---|"]
    helps = {a.dest: a.help for a in parser._subparsers._group_actions[0]._choices_actions}
    out += [f"| [`{name}`](#{name}) | {_esc(helps.get(name, ''))} |" for name in subs]
    for name, sp in subs.items():
        about = _esc(sp.description or helps.get(name, ""))
        out += ["", f"## {name}", "", about, "", "```text", sp.format_usage().strip(), "```", ""]
        for group in sp._action_groups:
            actions = [a for a in group._group_actions if not isinstance(a, argparse._HelpAction)]
            if not actions:
                continue
            title = {"positional arguments": "arguments", "options": "options"}.get(group.title, group.title)
            out += [f"**{title}**", "", "| option | default | meaning |", "|---|---|---|"]
            out += [_option_row(a, sp) for a in actions]
            out.append("")
        if sp.epilog:
            out += ["```text", textwrap.dedent(sp.epilog).strip(), "```", ""]
    return "\n".join(out) + "\n"


def _ranges(cls: type) -> dict[str, str]:
    """key -> the range its ``validate`` checks, from the literal-named ``check_range`` calls in
    the class's source ({} where the source is not available)."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError, SyntaxError):
        return {}
    out = {}
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Call) and getattr(node.func, "id", None) == "check_range" and len(node.args) >= 3):
            continue
        name = node.args[0]
        if not (isinstance(name, ast.Constant) and isinstance(name.value, str)):
            continue
        key = name.value.split(".")[-1]
        kw = {k.arg: k.value for k in node.keywords}
        lo = ast.unparse(node.args[2]).replace("self.", "") if len(node.args) > 2 else None
        hi = ast.unparse(node.args[3]).replace("self.", "") if len(node.args) > 3 else None
        for k in ("lo", "hi"):
            if k in kw:
                v = ast.unparse(kw[k]).replace("self.", "")
                lo, hi = (v, hi) if k == "lo" else (lo, v)
        lo_open = isinstance(kw.get("lo_open"), ast.Constant) and kw["lo_open"].value
        hi_open = isinstance(kw.get("hi_open"), ast.Constant) and kw["hi_open"].value
        integer = isinstance(kw.get("integer"), ast.Constant) and kw["integer"].value
        if lo in (None, "None") and hi in (None, "None"):
            continue
        text = f"{'(' if lo_open else '['}{lo if lo not in (None, 'None') else '-inf'}, "
        text += f"{hi if hi not in (None, 'None') else 'inf'}{')' if hi_open else ']'}"
        out[key] = text + (" integer" if integer else "")
    if hasattr(cls, "RANGES"):
        out |= {k: f"({lo:g}, {hi:g}]" for k, (lo, hi) in cls.RANGES.items()}
    return out


def _unit(name: str) -> str:
    for suffix, unit in UNITS.items():
        if name.endswith(suffix):
            return unit
    return ""


def config_sections() -> dict[str, type]:
    """Every TOML section of a config file and its params dataclass (plug-in learners' too)."""
    from memetic_mj.config import Fleet, Regime, TaskConfig
    from memetic_mj.learners import SECTIONS

    return {"task": TaskConfig, "regime": Regime, "fleet": Fleet} | {k: v for k, v in SECTIONS.items() if k != "task"}


def config_reference() -> str:
    """Markdown of every config key (module doc)."""
    from memetic_mj.config import field_docs

    out = [
        "# Configuration keys",
        "",
        "Generated from the config dataclasses (`make reference`; a test fails when this page drifts from them). "
        "A TOML file (`--config FILE.toml`) "
        "may hold any of these sections; every key is optional, and an unknown key or an out-of-range value is "
        "one clear error. `config.json` beside every result records the values used.",
        "",
    ]
    for section, cls in config_sections().items():
        docs, ranges = field_docs(cls), _ranges(cls)
        out += [f"## [{section}]", "", _esc((inspect.getdoc(cls) or "").split("\n\n")[0]), ""]
        out += ["| key | type | default | unit | range | meaning |", "|---|---|---|---|---|---|"]
        for f in dataclasses.fields(cls):
            if not f.init or f.name.startswith("_"):
                continue
            default = f.default if f.default is not dataclasses.MISSING else None
            if f.default_factory is not dataclasses.MISSING:  # a nested section
                continue
            kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
            choices = f.metadata.get("choices")
            rng = ranges.get(f.name, "")
            if choices:
                rng = " \\| ".join(f"`{c}`" for c in choices)
            out.append(f"| `{f.name}` | {_esc(kind)} | `{default!r}` | {_unit(f.name)} | {rng} | {_esc(docs.get(f.name, ''))} |")
        out.append("")
    return "\n".join(out + encoding_reference()) + "\n"


def encoding_reference() -> list[str]:
    """The ``[encoding]`` section's lines: ``kind``, then each built-in kind's parameters."""
    from memetic_mj.config import field_docs
    from memetic_mj.encoding import BUILTIN, keys

    out = ["## [encoding]", "", _esc((inspect.getdoc(__import__("memetic_mj.encoding").encoding) or "").split("\n\n")[0]), ""]
    out += [f"`kind`: one of {', '.join(f'`{k}` ({c.title})' for k, c in BUILTIN.items())}; default `grid`.", ""]
    for kind, cls in BUILTIN.items():
        docs = {}
        for base in reversed(cls.__mro__):
            if dataclasses.is_dataclass(base):
                docs |= field_docs(base)
        out += [f'`kind = "{kind}"` ({cls.title}):', "", "| key | type | default | range | meaning |", "|---|---|---|---|---|"]
        for key, name in keys(cls).items():
            f = next(f for f in dataclasses.fields(cls) if f.name == name)
            lo, hi = f.metadata.get("range", ("", ""))
            kind_t = f.type if isinstance(f.type, str) else f.type.__name__
            out.append(f"| `{key}` | {kind_t} | `{f.default!r}` | [{lo}, {hi}] | {_esc(docs.get(name, ''))} |")
        out.append("")
    return out


def pages(parser: argparse.ArgumentParser) -> dict[str, str]:
    """Each committed reference page's name and its text as the code gives it now (``parser``:
    the command line's); only the built-in learners (a plug-in installed here would add its own
    to the pages)."""
    from memetic_mj.learners import PLUGINS

    if PLUGINS:
        raise RuntimeError(
            f"plug-in learners are installed ({', '.join(PLUGINS)}): the committed pages describe the built-in ones; "
            "write them from an environment without plug-ins"
        )
    return {"cli.md": cli_reference(parser), "config.md": config_reference()}


def write_pages(parser: argparse.ArgumentParser, folder: str | Path = "docs/reference") -> None:
    """Write :func:`pages` into ``folder`` (``make reference``)."""
    from memetic_mj.results_io import atomic_write_bytes

    for name, text in pages(parser).items():
        atomic_write_bytes(Path(folder) / name, text.encode())
        print(f"-> {Path(folder) / name}")
