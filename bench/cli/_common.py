"""Helpers shared by subcommand modules."""

from __future__ import annotations

import argparse
import textwrap


def command_parser(sub, name: str, *, help: str, description: str, examples: str) -> argparse.ArgumentParser:
    """Add subcommand ``name`` with a description and an 'examples:' epilog, plus ``--debug``."""
    p = sub.add_parser(
        name,
        help=help,
        description=description,
        epilog="examples:\n" + textwrap.indent(textwrap.dedent(examples).strip("\n"), "  "),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--debug", dest="debug_sub", action="store_true", help="show tracebacks instead of one-line errors")
    return p
