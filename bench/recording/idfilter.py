"""CAN id lists and ranges: ``--include 0x100-0x1FF,0x3A0`` / ``--exclude ...``.

Ids are hexadecimal, with or without ``0x`` (as in candump and canplayer filters):
``100-1FF,3A0`` and ``0x100-0x1FF,0x3A0`` mean the same. Items are separated by
commas; ``A-B`` is an inclusive range. Used by record, replay and the dashboard.
"""

from __future__ import annotations

import bisect
import dataclasses
from collections.abc import Iterable

from bench.core.errors import ParameterError

MAX_CAN_ID = 0x1FFFFFFF


def _parse_id(token: str, spec: str) -> int:
    t = token.strip()
    if not t:
        raise ParameterError(f"id list {spec!r}: empty id")
    try:
        value = int(t[2:] if t[:2].lower() == "0x" else t, 16)
    except ValueError:
        raise ParameterError(f"id list {spec!r}: {token.strip()!r} is not a hexadecimal CAN id") from None
    if not 0 <= value <= MAX_CAN_ID:
        raise ParameterError(f"id list {spec!r}: {token.strip()!r} is outside 0x0-0x1FFFFFFF")
    return value


@dataclasses.dataclass(frozen=True)
class IdFilter:
    """A set of CAN ids as sorted, merged, inclusive ranges; ``arb_id in f`` tests membership."""

    ranges: tuple[tuple[int, int], ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "_lows", [lo for lo, _ in self.ranges])

    @classmethod
    def from_ranges(cls, ranges: Iterable[tuple[int, int]]) -> IdFilter:
        merged: list[list[int]] = []
        for lo, hi in sorted(ranges):
            if merged and lo <= merged[-1][1] + 1:
                merged[-1][1] = max(merged[-1][1], hi)
            else:
                merged.append([lo, hi])
        return cls(tuple((lo, hi) for lo, hi in merged))

    def __contains__(self, arb_id: int) -> bool:
        i = bisect.bisect_right(self._lows, arb_id) - 1  # type: ignore[attr-defined]
        return i >= 0 and arb_id <= self.ranges[i][1]

    def __str__(self) -> str:
        return ",".join(f"0x{lo:X}" if lo == hi else f"0x{lo:X}-0x{hi:X}" for lo, hi in self.ranges)


def parse_id_list(spec: str) -> IdFilter:
    """Parse ``"0x100-0x1FF,0x3A0"`` into an :class:`IdFilter`.

    :raises ParameterError: an item is not a hexadecimal id, a range is reversed,
        or an id is outside 0x0-0x1FFFFFFF.
    """
    ranges = []
    for item in spec.split(","):
        if "-" in item:
            a, b = item.split("-", 1)
            lo, hi = _parse_id(a, spec), _parse_id(b, spec)
            if hi < lo:
                raise ParameterError(f"id list {spec!r}: range {item.strip()!r} ends before it starts")
        else:
            lo = hi = _parse_id(item, spec)
        ranges.append((lo, hi))
    return IdFilter.from_ranges(ranges)


class IdSelector:
    """``include``/``exclude`` combined into one cached predicate on arbitration ids.

    A frame passes when it is in ``include`` (or ``include`` is None) and not in
    ``exclude``. Results are cached per id: logs carry a few hundred distinct ids.
    """

    def __init__(self, include: IdFilter | None = None, exclude: IdFilter | None = None) -> None:
        self.include = include
        self.exclude = exclude
        self._cache: dict[int, bool] = {}

    @property
    def passes_all(self) -> bool:
        return self.include is None and self.exclude is None

    def __call__(self, arb_id: int) -> bool:
        try:
            return self._cache[arb_id]
        except KeyError:
            ok = (self.include is None or arb_id in self.include) and not (
                self.exclude is not None and arb_id in self.exclude
            )
            if len(self._cache) < 1 << 16:
                self._cache[arb_id] = ok
            return ok


def selector_from_args(include: str | None, exclude: str | None) -> IdSelector:
    """Build an :class:`IdSelector` from ``--include``/``--exclude`` strings (either may be None)."""
    return IdSelector(
        parse_id_list(include) if include else None,
        parse_id_list(exclude) if exclude else None,
    )
