"""The commands of ``memetic-mj``, one module each, registered like the learners.

A command module has ``NAME``, ``parser_args()`` (its sub-parser's help, description and
epilog), ``add_arguments(parser)`` and ``run(args) -> int``; :data:`COMMANDS` lists them in the
order ``--help`` shows them. What several commands share (argument types and groups, the run
context, progress lines) is :mod:`memetic_mj.commands.common`. Adding a command is one new module
and its name here.
"""

from __future__ import annotations

import importlib
from types import ModuleType

COMMANDS = ("train", "reproduce", "ablate", "render", "plot", "compare", "plan", "bench", "transfer", "validate")
"""The command modules, in the order of ``memetic-mj --help``."""


def command(name: str) -> ModuleType:
    """The module of command ``name``."""
    return importlib.import_module(f"memetic_mj.commands.{name}")
