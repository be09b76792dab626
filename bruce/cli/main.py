"""Entry point of the ``bruce`` console script."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import bruce.cli
from bruce.cli.common import Parser
from bruce.errors import UserError


def build_parser() -> Parser:
    parser = Parser(prog="bruce", description="BRUCE biped runtime: simulation, control stack, tools. "
                    "Run 'bruce <command> --help' for the options of each command.")
    parser.add_argument("--version", action="version", version=f"bruce {bruce.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="<command>", parser_class=Parser)
    for info in sorted(pkgutil.iter_modules(bruce.cli.__path__), key=lambda m: m.name):
        if info.name in ("main", "common") or info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"bruce.cli.{info.name}")
        reg = getattr(mod, "register", None)
        if reg is not None:
            reg(sub)
    return parser


def _command_parser(parser: Parser, argv: list[str]) -> Parser:
    """The deepest (sub)command parser that ``argv`` names (``bruce sim --vxx`` -> the ``sim`` parser)."""
    p = parser
    for tok in argv:
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs or tok not in subs[0].choices:
            if not tok.startswith("-") and subs:
                break
            continue
        p = subs[0].choices[tok]
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args, extras = parser.parse_known_args(argv)
    if extras:  # reported by the command that was given them, not by 'bruce'
        _command_parser(parser, argv).unknown_arguments(extras)
    func = getattr(args, "func", None)
    if func is None:
        # a command group without its subcommand, or no command at all
        p = getattr(args, "_parser", parser)
        p.print_help(sys.stderr)
        return 2
    try:
        rc = func(args)
    except UserError as e:
        sys.stderr.write(f"{_command_parser(parser, argv).prog}: error: {e}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130
    except BrokenPipeError:
        return 0
    return int(rc or 0)


if __name__ == "__main__":
    raise SystemExit(main())
