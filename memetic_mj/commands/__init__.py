"""The commands of ``memetic-mj``, one module each, found like the learners' registry finds them.

A command module has ``NAME`` (the word on the command line, and the module's name), ``ORDER``
(its place in ``--help``), ``parser_args()`` (its sub-parser's help, description and epilog),
``add_arguments(parser)`` and ``run(args) -> int``. Every module of this package that has them is
a command (:data:`COMMANDS`), so adding a command is one new module. What several commands share
(argument types and groups, the run context, progress lines) is
:mod:`memetic_mj.commands.common`.
"""

from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType

_PARTS = ("NAME", "ORDER", "parser_args", "add_arguments", "run")


def _found() -> tuple[str, ...]:
    modules = []
    for info in pkgutil.iter_modules(__path__):
        if info.name.startswith("_") or info.name == "common":
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        missing = [part for part in _PARTS if not hasattr(module, part)]
        if missing:
            raise ImportError(f"{module.__name__} is in the commands package but lacks {', '.join(missing)}")
        if module.NAME != info.name:
            raise ImportError(f"{module.__name__}'s NAME is '{module.NAME}': a command's NAME is its module's name")
        modules.append(module)
    return tuple(m.NAME for m in sorted(modules, key=lambda m: (m.ORDER, m.NAME)))


COMMANDS = _found()
"""The command modules, in the order of ``memetic-mj --help`` (each module's ``ORDER``)."""


def command(name: str) -> ModuleType:
    """The module of command ``name``."""
    return importlib.import_module(f"{__name__}.{name}")
