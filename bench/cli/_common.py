"""Helpers shared by subcommand modules."""

from __future__ import annotations

import argparse
import json
import sys
import textwrap
from typing import NoReturn


class BenchArgumentParser(argparse.ArgumentParser):
    """argparse with the bench's error style: one line ``error: ...`` and a hint, exit 2.

    argparse prints the whole usage before a bad flag's message; the bench prints only
    ``error: bench simulate: argument --soc-initial: ... (bench simulate --help)``.
    Subcommand parsers are of the same class (argparse makes them with the parent's).
    """

    def error(self, message: str) -> NoReturn:
        from bench.core.errors import one_line

        print(f"error: {self.prog}: {one_line(message)} ({self.prog} --help)", file=sys.stderr)
        sys.exit(2)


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


def write_stats_json(path: str, summary: dict) -> None:
    """Write a node's exit summary as JSON.

    :raises BenchError: the file cannot be written (one line naming it).
    """
    from bench.core.errors import BenchError

    try:
        with open(path, "w") as f:
            json.dump(summary, f, indent=2)
    except OSError as exc:
        raise BenchError(f"{path}: cannot write: {exc.strerror or exc}") from None


def write_json_out(path: str, doc: dict) -> bool:
    """``--json PATH``: ``doc`` to stdout for ``-`` (returns True: print nothing else), else to the file.

    :raises BenchError: the file cannot be written (one line naming it).
    """
    if path == "-":
        print(json.dumps(doc, indent=2))
        return True
    write_stats_json(path, doc)
    return False
