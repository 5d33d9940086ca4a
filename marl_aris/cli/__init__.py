"""The ``marl-aris`` command line: train, evaluate, record, sweep, bench, reproduce, config.

Each sub-command lives in its own module with ``register(subparsers)``; a
:class:`~marl_aris.errors.UserError` anywhere becomes one line on stderr and exit status 2, and
so does an ``OSError`` that escapes a command (a file that cannot be read or written).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from marl_aris.errors import UserError

COMMANDS = ["train", "evaluate", "record", "sweep", "bench", "reproduce", "config"]
"""sub-command modules under ``marl_aris.cli``, in help order"""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line and exit 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="marl-aris", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        importlib.import_module(f"marl_aris.cli.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"marl-aris {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        where = f"{exc.filename}: {exc.strerror}" if exc.filename is not None else str(exc)
        print(f"marl-aris {args.command}: error: {where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"marl-aris {args.command}: interrupted", file=sys.stderr)
        return 130
