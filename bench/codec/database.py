"""Loading CAN databases (DBC, ARXML, KCD, SYM through cantools), strictly or not.

Strict (the default, as cantools): a database whose signals overlap or do not fit their message
is refused, with cantools' reason. Not strict (``--no-strict``, a profile's ``dbc_strict: false``;
cantools' ``strict=False``): such messages load as cantools loads them, and
:func:`read_database` counts what was tolerated, per message ("2 overlapping signals in
PCS_HUD").

Some public DBCs are refused by cantools even when not strict, for defects that do not change
how any frame decodes. Not strict, a DBC file is then repaired in memory and loaded again,
and the repair is reported:

* value tables (``VAL_``) for signals that do not exist (opendbc's ``tesla_can.dbc``,
  ``rivian_primary_actuator.dbc``): the orphan tables are dropped;
* message or signal names that start with a digit, which the DBC grammar does not allow
  (opendbc's ``mazda_2017.dbc``: ``BO_ 1275 2017_5``): they get a leading ``_``
  (``_2017_5``) wherever they appear outside quoted strings.

Anything else cantools refuses stays refused, strict or not. The file on disk is never changed.
"""

from __future__ import annotations

import dataclasses
import pathlib
import re
import sys
from collections.abc import Callable

import cantools
from cantools.database.can import Database, Message

from bench.core.errors import DatabaseError, one_line

__all__ = ["LoadedDatabase", "read_database", "load_dbc", "message_problems"]

#: cantools' reason for value tables of signals it does not know (one ``VAL_ id name`` a line)
_UNUSED_VAL = re.compile(r"unused VAL_ entries in DBC:(?P<entries>(?:\s+VAL_ \d+ \w+)+)")
_SYNTAX = re.compile(r"Invalid syntax at line (\d+), column (\d+)")
_STRING = re.compile(r'("(?:[^"\\]|\\.)*")', re.S)
# a message name (BO_ id NAME:) or a signal name (SG_ NAME ...) that starts with a digit
_DIGIT_NAMES = re.compile(r"^\s*(?:BO_\s+\d+\s+(\d\w*)\s*:|SG_\s+(\d\w*)\b)", re.M)
# a one-line value table whose ';' is missing (the next line starts a new statement)
_UNTERMINATED_VAL = re.compile(r'^(VAL_ \d+ \w+(?: -?\d+ "[^"\n]*")+)[ \t]*$(?=\n\s*(?:[A-Z_]+ |$))', re.M)
_MAX_REPAIRS = 4  # rounds of repair (each is one cantools load); the known defects need 1-2


@dataclasses.dataclass(frozen=True)
class LoadedDatabase:
    """A loaded CAN database and, when loaded not strict, what was tolerated and repaired.

    ``tolerated`` and ``repaired`` are short phrases ("2 overlapping signals in PCS_HUD",
    "dropped 1 value table of a signal that does not exist: VAL_ 568 UI_mapSpeedLimit").
    """

    path: pathlib.Path
    db: Database
    strict: bool
    tolerated: tuple[str, ...] = ()
    repaired: tuple[str, ...] = ()

    def notes(self) -> list[str]:
        """One line for what was tolerated and one for what was repaired (none if neither)."""
        out = []
        if self.tolerated:
            out.append(f"{self.path}: not strict: tolerated {_join(self.tolerated)}")
        if self.repaired:
            out.append(f"{self.path}: not strict: repaired {_join(self.repaired)}")
        return out


def _join(items: tuple[str, ...], most: int = 4) -> str:
    shown = "; ".join(items[:most])
    return shown if len(items) <= most else f"{shown}; and {len(items) - most} more"


def _signal_bits(sig, length_bytes: int) -> tuple[list[int], bool]:
    """The payload bits (byte * 8 + bit) ``sig`` occupies, and whether all of them are in the message."""
    bits = []
    pos = int(sig.start)
    for _ in range(int(sig.length)):
        bits.append(pos)
        if sig.byte_order == "little_endian":
            pos += 1
        else:  # Motorola "sawtooth": MSB first, down a byte then on to the next byte's MSB
            pos = pos + 15 if pos % 8 == 0 else pos - 1
    n = 8 * length_bytes
    return bits, all(0 <= b < n for b in bits)


def message_problems(msg: Message) -> tuple[set[str], set[str]]:
    """(overlapping signals, signals that do not fit) of ``msg``, by name, as cantools' strict check sees them.

    Signals of different values of the same multiplexer may share bits; any other shared bit is
    an overlap (both signals counted).
    """
    overlapping: set[str] = set()
    not_fitting: set[str] = set()
    by_name = {s.name: s for s in msg.signals}

    def place(occupied: dict[int, str], name: str) -> None:
        bits, fits = _signal_bits(by_name[name], msg.length)
        if not fits:
            not_fitting.add(name)
        for b in bits:
            other = occupied.get(b)
            if other is not None and other != name:
                overlapping.update((name, other))
            occupied[b] = name

    def walk(occupied: dict[int, str], tree) -> None:
        for node in tree:
            if isinstance(node, dict):
                mux, children = next(iter(node.items()))
                place(occupied, mux)
                base = dict(occupied)
                for child in children.values():
                    branch = dict(base)
                    walk(branch, child)
                    occupied.update(branch)
            else:
                place(occupied, node)

    walk({}, msg.signal_tree)
    return overlapping, not_fitting


def _tolerated(db: Database) -> tuple[str, ...]:
    out = []
    for m in db.messages:
        over, unfit = message_problems(m)
        if over:
            out.append(f"{len(over)} overlapping signals in {m.name}")
        if unfit:
            what = "signal that does not fit" if len(unfit) == 1 else "signals that do not fit"
            out.append(f"{len(unfit)} {what} in {m.name}")
    return tuple(out)


def _outside_strings(text: str, fn: Callable[[str], str]) -> str:
    parts = _STRING.split(text)
    return "".join(p if k % 2 else fn(p) for k, p in enumerate(parts))


def _repair(text: str, reason: str) -> tuple[str, str] | None:
    """``text`` with the defect cantools names in ``reason`` repaired, and what was done; None if not repairable."""
    m = _UNUSED_VAL.search(reason)
    if m:
        entries = [e.split()[1:] for e in m["entries"].strip().splitlines()]
        for frame_id, name in entries:
            pattern = re.compile(rf'VAL_\s+{frame_id}\s+{re.escape(name)}(?:\s+-?\d+\s+"(?:[^"\\]|\\.)*")*\s*;')
            text, found = pattern.subn("", text, count=1)
            if not found:
                return None  # not a table this repair can find: leave cantools' reason standing
        listed = ", ".join(f"VAL_ {i} {n}" for i, n in entries)
        what = "value table of a signal" if len(entries) == 1 else "value tables of signals"
        return text, f"dropped {len(entries)} {what} that do{'es' if len(entries) == 1 else ''} not exist ({listed})"
    if not _SYNTAX.search(reason):
        return None
    # an all-digit "name" would also match numbers: not a defect this repair can mend
    names = sorted(n for n in {a or b for a, b in _DIGIT_NAMES.findall(text)} if not n.isdigit())
    if names:
        alternation = re.compile(r"(?<![\w.])(" + "|".join(map(re.escape, names)) + r")(?!\w)")
        text = _outside_strings(text, lambda s: alternation.sub(r"_\1", s))
        shown = ", ".join(f"{n} -> _{n}" for n in names[:3]) + (", ..." if len(names) > 3 else "")
        return text, f"renamed {len(names)} names starting with a digit ({shown})"
    text, n = _UNTERMINATED_VAL.subn(r"\1 ;", text)
    if n:
        return text, f"closed {n} VAL_ {'statement' if n == 1 else 'statements'} missing their ';'"
    return None


def _reason(exc: Exception) -> str:
    return one_line(str(exc)) or type(exc).__name__


def read_database(path: str | pathlib.Path, *, strict: bool = True) -> LoadedDatabase:
    """Load a CAN database by its extension (.dbc, .arxml, .kcd, .sym) with cantools.

    :param strict: refuse overlapping signals and signals that do not fit (cantools' strict);
        when False, tolerate them and repair the benign defects of the module docstring.
    :raises DatabaseError: one line, ``<file>: no such file`` or ``<file>: <cantools' reason>``.
    """
    p = pathlib.Path(path)
    if not p.is_file():
        raise DatabaseError(f"{p}: no such file")
    try:
        db = cantools.database.load_file(str(p), strict=strict)
    except Exception as exc:  # cantools raises several types; all mean "bad file"
        if strict:
            raise DatabaseError(f"{p}: {_reason(exc)}{_hint(p)}") from None
        if p.suffix.lower() != ".dbc":
            raise DatabaseError(f"{p}: {_reason(exc)}") from None
        db, repaired = _load_repaired(p, exc)
    else:
        repaired = []
    if not isinstance(db, Database):
        raise DatabaseError(f"{p}: not a CAN database (a diagnostics database?)")
    return LoadedDatabase(p, db, strict, () if strict else _tolerated(db), tuple(repaired))


def _hint(p: pathlib.Path) -> str:
    """After a strict refusal: say so when the file loads not strict."""
    try:
        read_database(p, strict=False)
    except DatabaseError:
        return ""
    return " (it loads not strict: --no-strict, or dbc_strict: false in a profile)"


def _load_repaired(p: pathlib.Path, exc: Exception) -> tuple[Database, list[str]]:
    first = _reason(exc)
    try:
        text = p.read_text(encoding="cp1252")  # cantools' default for DBC
    except (OSError, UnicodeDecodeError):
        raise DatabaseError(f"{p}: {first}") from None
    repaired: list[str] = []
    reason = str(exc)
    for _ in range(_MAX_REPAIRS):
        fixed = _repair(text, reason)
        if fixed is None:
            break
        text, what = fixed
        repaired.append(what)
        try:
            db = cantools.database.load_string(text, database_format="dbc", strict=False)
        except Exception as again:
            reason = str(again)
            continue
        if not isinstance(db, Database):
            break
        return db, repaired
    tail = f" (after it {'; '.join(repaired)})" if repaired else ""
    raise DatabaseError(f"{p}: {_reason_text(reason)}{tail}") from None


def _reason_text(reason: str) -> str:
    return one_line(reason) or "does not load"


def _stderr(line: str) -> None:
    print(f"warning: {line}", file=sys.stderr)


def load_dbc(
    path: str | pathlib.Path, *, strict: bool = True, warn: Callable[[str], None] | None = _stderr
) -> Database:
    """:func:`read_database`'s database; what a non-strict load tolerated or repaired goes to
    ``warn`` one line each (default: ``warning: ...`` on stderr; None: dropped).

    :raises DatabaseError: one line, ``<file>: no such file`` or ``<file>: <cantools' reason>``.
    """
    loaded = read_database(path, strict=strict)
    if warn is not None:
        for line in loaded.notes():
            warn(line)
    return loaded.db
