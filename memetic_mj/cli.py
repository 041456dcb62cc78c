"""The ``memetic-mj`` command line: the registry of commands (:mod:`memetic_mj.commands`, one
module each), the top-level parser and ``main``.

Every bad input (unknown learner or backend, non-positive budgets, a bad TOML, an output folder
that holds another experiment, ...) ends with one line ``memetic-mj: error: ...`` and exit code 2.
"""

from __future__ import annotations

import argparse
import sys

from memetic_mj import __version__
from memetic_mj.commands import COMMANDS, command
from memetic_mj.commands.common import Parser, progress_line
from memetic_mj.config import ConfigError
from memetic_mj.gl import GL_HELP
from memetic_mj.results_io import reset_guard

__all__ = ["build_parser", "main", "progress_line"]


def build_parser() -> argparse.ArgumentParser:
    """The parser of every registered command."""
    p = Parser(
        prog="memetic-mj",
        description="Memetic learning, a genetic algorithm and eligibility-trace RL learning to back a "
        "truck with a hinged trailer (after Hougen et al.), on MuJoCo physics or a kinematic model.",
        epilog="Run 'memetic-mj COMMAND --help' for a command's options.",
    )
    p.add_argument("--version", action="version", version=f"memetic-mj {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=Parser)
    for name in COMMANDS:
        module = command(name)
        module.add_arguments(sub.add_parser(module.NAME, **module.parser_args()))
    return p


def write_reference_pages(folder: str = "docs/reference") -> None:
    """The committed reference pages (``docs/reference/cli.md`` and ``config.md``) from this
    parser and the config dataclasses (``make reference``)."""
    from memetic_mj.tools.reference import write_pages

    write_pages(build_parser(), folder)


def _import_mujoco() -> None:
    """MuJoCo loads its OpenGL backend (MUJOCO_GL) when imported; a broken one is a setup error."""
    import os

    try:
        import mujoco  # noqa: F401
    except Exception as exc:
        gl = os.environ.get("MUJOCO_GL", "")
        raise ConfigError(
            f"MuJoCo could not load its OpenGL backend (MUJOCO_GL={gl!r}: {type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''}); {GL_HELP}"
        ) from None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    reset_guard(args.command)
    try:
        return _main(args)
    finally:
        reset_guard()  # the report rule is the command's: Python code after it runs without


def _main(args) -> int:
    try:
        _import_mujoco()
        return command(args.command).run(args)
    except ConfigError as exc:
        print(f"memetic-mj: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a full disk, a missing or read-only folder, ...: one line, exit 2
        where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"memetic-mj: error: {exc.strerror or exc}{where} (nothing already saved was changed)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("memetic-mj: interrupted; nothing partial was written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
