"""CAN id filters: ``--include 0x100-0x1FF,0x3A0,18DAF100:1FFFFF00`` / ``--exclude ...``.

Ids and masks are hexadecimal, with or without ``0x`` (as in candump and canplayer):
``100-1FF,3A0`` and ``0x100-0x1FF,0x3A0`` mean the same. Items are separated by commas
and a frame passes a filter when it matches any item:

* ``ID`` — that id; ``A-B`` — an inclusive range;
* ``ID:MASK`` — candump's mask filter: ``received_id & MASK == ID & MASK``;
* ``ID~MASK`` — candump's inverse filter: every frame that ``ID:MASK`` does not match.

11 and 29 bits are told apart as candump does: an id written with 8 hex digits
(``00000100``, ``0x18DAF100``), with an ``x`` suffix (``100x``) or above 0x7FF is a
29-bit id and matches only extended frames (``is_extended_id``); any other id is an
11-bit id and matches only standard frames. A range is 29-bit when either end is.
Used by record and replay.
"""

from __future__ import annotations

import bisect
import dataclasses
import re
from collections.abc import Iterable

from bench.core.errors import ParameterError

MAX_CAN_ID = 0x1FFFFFFF
MAX_STD_ID = 0x7FF
_HEX = re.compile(r"^(?:0[xX])?(?P<digits>[0-9a-fA-F]+)(?P<ext>[xX]?)$")

Ranges = tuple[tuple[int, int], ...]


def _parse_id(token: str, spec: str, what: str, *, mask: bool = False) -> tuple[int, bool]:
    """``token`` as ``(value, is_29_bit)``."""
    t = token.strip()
    kind = "mask" if mask else "id"
    if not t:
        raise ParameterError(f"{what} {spec!r}: empty {kind}")
    m = _HEX.match(t)
    if m is None or (mask and m["ext"]):
        raise ParameterError(f"{what} {spec!r}: {t!r} is not a hexadecimal CAN {kind}")
    value = int(m["digits"], 16)
    if value > MAX_CAN_ID:
        raise ParameterError(f"{what} {spec!r}: {t!r} is outside 0x0-0x1FFFFFFF")
    return value, bool(m["ext"]) or len(m["digits"]) == 8 or value > MAX_STD_ID


def _merge(ranges: Iterable[tuple[int, int]]) -> Ranges:
    merged: list[list[int]] = []
    for lo, hi in sorted(ranges):
        if merged and lo <= merged[-1][1] + 1:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    return tuple((lo, hi) for lo, hi in merged)


def _in(ranges: Ranges, lows: list[int], arb_id: int) -> bool:
    i = bisect.bisect_right(lows, arb_id) - 1
    return i >= 0 and arb_id <= ranges[i][1]


@dataclasses.dataclass(frozen=True)
class MaskRule:
    """candump's ``ID:MASK`` (``inverse``: ``ID~MASK``) for 11-bit or 29-bit (``extended``) frames."""

    can_id: int
    mask: int
    extended: bool
    inverse: bool = False

    def matches(self, arb_id: int, is_extended: bool) -> bool:
        hit = is_extended == self.extended and (arb_id & self.mask) == (self.can_id & self.mask)
        return hit != self.inverse

    def __str__(self) -> str:
        width = 8 if self.extended else 3
        return f"{self.can_id:0{width}X}{'~' if self.inverse else ':'}{self.mask:0{width}X}"


@dataclasses.dataclass(frozen=True)
class IdFilter:
    """Sorted, merged, inclusive id ranges for 11-bit (``std``) and 29-bit (``ext``) frames, and
    mask rules; :meth:`matches` tests a frame."""

    std: Ranges = ()
    ext: Ranges = ()
    masks: tuple[MaskRule, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "_std_lows", [lo for lo, _ in self.std])
        object.__setattr__(self, "_ext_lows", [lo for lo, _ in self.ext])

    @classmethod
    def from_ranges(
        cls, std: Iterable[tuple[int, int]] = (), ext: Iterable[tuple[int, int]] = (), masks: Iterable[MaskRule] = ()
    ) -> IdFilter:
        return cls(_merge(std), _merge(ext), tuple(masks))

    def matches(self, arb_id: int, is_extended: bool) -> bool:
        """True when a frame with this id and id kind (``can.Message.is_extended_id``) is in the filter."""
        if is_extended:
            if _in(self.ext, self._ext_lows, arb_id):  # type: ignore[attr-defined]
                return True
        elif _in(self.std, self._std_lows, arb_id):  # type: ignore[attr-defined]
            return True
        return any(r.matches(arb_id, is_extended) for r in self.masks)

    def __str__(self) -> str:
        def ranges(rs: Ranges, width: int) -> list[str]:
            return [f"0x{lo:0{width}X}" if lo == hi else f"0x{lo:0{width}X}-0x{hi:0{width}X}" for lo, hi in rs]

        return ",".join([*ranges(self.std, 3), *ranges(self.ext, 8), *(str(r) for r in self.masks)])


def parse_id_list(spec: str, *, what: str = "id list") -> IdFilter:
    """Parse ``"0x100-0x1FF,0x3A0,18DAF100:1FFFFF00,7DF~7FF"`` into an :class:`IdFilter`.

    :param what: how error messages name the text (e.g. ``--include``).
    :raises ParameterError: an item is not a hexadecimal id, a range is reversed, or an
        id or mask is outside 0x0-0x1FFFFFFF.
    """
    std: list[tuple[int, int]] = []
    ext: list[tuple[int, int]] = []
    masks: list[MaskRule] = []
    for item in spec.split(","):
        if ":" in item or "~" in item:
            sep = ":" if ":" in item else "~"
            a, b = item.split(sep, 1)
            (can_id, extended), (mask, _) = _parse_id(a, spec, what), _parse_id(b, spec, what, mask=True)
            masks.append(MaskRule(can_id, mask, extended, inverse=sep == "~"))
            continue
        if "-" in item:
            a, b = item.split("-", 1)
            (lo, ext_lo), (hi, ext_hi) = _parse_id(a, spec, what), _parse_id(b, spec, what)
            if hi < lo:
                raise ParameterError(f"{what} {spec!r}: range {item.strip()!r} ends before it starts")
            extended = ext_lo or ext_hi
        else:
            lo, extended = _parse_id(item, spec, what)
            hi = lo
        (ext if extended else std).append((lo, hi))
    return IdFilter.from_ranges(std, ext, masks)


class IdSelector:
    """``include``/``exclude`` combined into one cached predicate on (id, is_extended_id).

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

    def __call__(self, arb_id: int, is_extended: bool) -> bool:
        key = arb_id | (1 << 32) if is_extended else arb_id
        try:
            return self._cache[key]
        except KeyError:
            ok = (self.include is None or self.include.matches(arb_id, is_extended)) and not (
                self.exclude is not None and self.exclude.matches(arb_id, is_extended)
            )
            if len(self._cache) < 1 << 16:
                self._cache[key] = ok
            return ok


def selector_from_args(include: str | None, exclude: str | None) -> IdSelector:
    """Build an :class:`IdSelector` from ``--include``/``--exclude`` strings (either may be None)."""
    return IdSelector(
        parse_id_list(include, what="--include") if include else None,
        parse_id_list(exclude, what="--exclude") if exclude else None,
    )
