"""The ``pneumo`` command line.

Every sub-command lives in :mod:`cosim.commands`; this module only dispatches and maps user errors
(``ValueError``, ``OSError``) to a one-line message and exit code 2, so that no raw traceback reaches
the user for bad input.
"""
from __future__ import annotations

import argparse
import importlib
import sys

# Order is the order shown by ``pneumo --help``.
COMMAND_MODULES = [
    "demo",
    "run",
    "scenarios",
    "params",
    "linearize",
    "identify",
    "build_fmu",
    "export_modelica",
    "sweep",
    "study",
    "fmu",
]

EXIT_USAGE = 2


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pneumo",
        description="Pneumatic servo-actuator co-simulation and adaptive control (Bobrow & Jabbari).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"cosim.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"cosim.commands.{name}":
                continue  # command not available in this build
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(args.func(args) or 0)
    except (ValueError, OSError) as exc:
        print(f"pneumo {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"pneumo {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
