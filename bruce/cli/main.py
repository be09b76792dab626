"""Entry point of the ``bruce`` console script."""

from __future__ import annotations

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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        # a command group without its subcommand, or no command at all
        p = getattr(args, "_parser", parser)
        p.print_help(sys.stderr)
        return 2
    try:
        rc = func(args)
    except UserError as e:
        sys.stderr.write(f"bruce {args.command}: error: {e}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130
    except BrokenPipeError:
        return 0
    return int(rc or 0)


if __name__ == "__main__":
    raise SystemExit(main())
