"""The results table: Parquet or CSV (by the file's suffix), rewritten atomically (:class:`ResultTable`)."""

from __future__ import annotations

import csv
import io
import os
import pathlib
import tempfile
from collections.abc import Iterable, Sequence
from typing import Any

from bench.core.errors import BenchError
from bench.orchestrate.sweep.grid import INPUT_COLUMNS, OPT_PREFIX, SET_PREFIX
from bench.orchestrate.sweep.tasks import RUN_COLUMNS, error_line


class ResultTable:
    """The results file: Parquet (``.parquet``/``.pq``, needs pyarrow) or CSV (``.csv``).

    Rows are dicts; :meth:`write` replaces the whole file atomically (temporary file in
    the same directory, fsync, rename), so a reader never sees a half-written table.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = pathlib.Path(path)
        suffix = self.path.suffix.lower()
        if suffix in (".parquet", ".pq"):
            self.format = "parquet"
        elif suffix == ".csv":
            self.format = "csv"
        else:
            raise BenchError(f"{self.path}: results table must end in .parquet, .pq or .csv")
        if self.format == "parquet":
            _pyarrow()

    def read(self) -> list[dict]:
        """The rows already in the file ([] if it does not exist).

        :raises BenchError: the file exists but is not a readable results table.
        """
        if not self.path.exists():
            return []
        try:
            if self.format == "parquet":
                pa, pq = _pyarrow()
                rows = pq.read_table(self.path).to_pylist()
            else:
                with open(self.path, newline="", encoding="utf-8") as fh:
                    rows = [{k: (v if v != "" else None) for k, v in r.items()} for r in csv.DictReader(fh)]
        except Exception as exc:  # noqa: BLE001 -- any parse failure means the same thing to the user
            raise BenchError(
                f"{self.path}: cannot read the existing results table ({error_line(exc)}); "
                "move it away or pass --no-resume"
            ) from None
        if rows and ("key" not in rows[0] or "status" not in rows[0]):
            raise BenchError(
                f"{self.path}: not a sweep results table (no 'key'/'status' columns); move it away or pass --no-resume"
            )
        return rows

    def write(self, rows: Sequence[dict]) -> None:
        """Replace the file with ``rows`` (columns: inputs, ``set.*``, figures, run info)."""
        columns = order_columns(rows)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                if self.format == "parquet":
                    _write_parquet(fh, rows, columns)
                else:
                    text = io.StringIO()
                    w = csv.DictWriter(text, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
                    w.writeheader()
                    for r in rows:
                        w.writerow({c: ("" if r.get(c) is None else r.get(c)) for c in columns})
                    fh.write(text.getvalue().encode("utf-8"))
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise


def order_columns(rows: Sequence[dict]) -> list[str]:
    """Inputs first, then ``set.*`` and ``opt.*`` (first-seen order), figures (first-seen), run info."""
    seen: dict[str, None] = {}
    for r in rows:
        for k in r:
            seen.setdefault(k, None)
    sets = [k for k in seen if k.startswith(SET_PREFIX)]
    opts = [k for k in seen if k.startswith(OPT_PREFIX)]
    fixed = set(INPUT_COLUMNS) | set(RUN_COLUMNS) | set(sets) | set(opts)
    figures = [k for k in seen if k not in fixed]
    return [*INPUT_COLUMNS, *sets, *opts, *figures, *RUN_COLUMNS]


def _pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise BenchError("Parquet output needs pyarrow: pip install 'xev-bench[dask]', or write a .csv table") from None
    return pa, pq


def _column_type(values: Iterable[Any]):
    pa, _ = _pyarrow()
    kinds = {
        ("bool" if isinstance(v, bool) else "int" if isinstance(v, int) else "float" if isinstance(v, float) else "str")
        for v in values
        if v is not None
    }
    if not kinds:
        return pa.string()
    if kinds == {"bool"}:
        return pa.bool_()
    if kinds == {"int"}:
        return pa.int64()
    if kinds <= {"int", "float"}:
        return pa.float64()
    return pa.string()


def _write_parquet(fh, rows: Sequence[dict], columns: Sequence[str]) -> None:
    pa, pq = _pyarrow()
    arrays = []
    for c in columns:
        values = [r.get(c) for r in rows]
        typ = _column_type(values)
        if typ == pa.string():
            values = [None if v is None else str(v) for v in values]
        elif typ == pa.float64():
            values = [None if v is None else float(v) for v in values]
        arrays.append(pa.array(values, type=typ))
    pq.write_table(pa.table(arrays, names=list(columns)), fh)
