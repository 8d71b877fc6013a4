"""Reading one component file (format ``xev-bench-component/1``, plants/components/README.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal, overload

import numpy as np
import yaml

from bench.core.errors import ParameterError, one_line, yaml_error_place
from bench.core.inputs import not_a_regular_file, one_line_errors, yaml_shape_problem, yaml_value_problem
from bench.plant.tables import Table1D, Table2D, has_unit, table_from_doc

FORMAT = "xev-bench-component/1"

#: libyaml's loader when PyYAML has it (~7x faster on the 20 kB motor/inverter maps); its
#: errors carry the same problem_mark line as the pure-Python SafeLoader's.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class ComponentFile:
    """A loaded component file: ``scalar(name)``, ``table(name)``; every error names the file and key.

    :raises ParameterError: unreadable file, wrong format or component kind, bad axes.
    """

    @one_line_errors
    def __init__(self, path: str | Path, kind: str) -> None:
        self.path = str(path)
        if problem := not_a_regular_file(path):
            raise ParameterError(f"{path}: cannot read component file: {problem}")
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as e:
            raise ParameterError(f"{path}: cannot read component file ({e.strerror})") from None
        except UnicodeDecodeError:
            raise ParameterError(f"{path}: cannot read component file (not a text file: YAML is UTF-8 text)") from None
        try:
            doc = yaml.load(text, Loader=_LOADER)  # noqa: S506 - a safe loader
        except yaml.YAMLError as e:
            raise ParameterError(yaml_error_place(path, e)) from None
        except RecursionError:
            raise ParameterError(f"{path}: invalid YAML (nested too deeply)") from None
        except (ValueError, OverflowError) as e:
            raise ParameterError(one_line(f"{path}: {yaml_value_problem(e)}")) from None
        if problem := yaml_shape_problem(doc):
            raise ParameterError(f"{path}: {problem}")
        if not isinstance(doc, dict):
            raise ParameterError(f"{path}: a component file is a mapping with format, component, scalars, axes, tables")
        if doc.get("format") != FORMAT:
            raise ParameterError(f"{path}: key 'format' must be '{FORMAT}' (got {doc.get('format')!r})")
        if doc.get("component") != kind:
            raise ParameterError(f"{path}: key 'component' is {doc.get('component')!r}, this slot needs '{kind}'")
        self.doc: dict[str, Any] = doc
        self.kind = kind
        self.name = str(doc.get("name", Path(path).stem))
        axes = doc.get("axes", {}) or {}
        if not isinstance(axes, dict):
            raise ParameterError(f"{path}: key 'axes' must be a mapping of axis name to list")
        self.axes = axes
        scalars = doc.get("scalars", {}) or {}
        if not isinstance(scalars, dict):
            raise ParameterError(f"{path}: key 'scalars' must be a mapping")
        for k, v in scalars.items():
            if not has_unit(k):
                raise ParameterError(f"{path}: scalars.{k}: name has no unit suffix (e.g. _nm, _kgm2, _v)")
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                raise ParameterError(f"{path}: scalars.{k}: must be a finite number (got {v!r})")
        self.scalars = scalars

    def scalar(
        self, name: str, *, lo: float | None = None, hi: float | None = None, default: float | None = None
    ) -> float:
        if name not in self.scalars:
            if default is not None:
                return float(default)
            raise ParameterError(f"{self.path}: missing scalar 'scalars.{name}'")
        v = float(self.scalars[name])
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise ParameterError(f"{self.path}: scalars.{name} = {v:g} outside [{lo}, {hi}]")
        return v

    @overload
    def table(self, name: str, ndim: Literal[1]) -> Table1D: ...
    @overload
    def table(self, name: str, ndim: Literal[2]) -> Table2D: ...
    def table(self, name: str, ndim: int) -> Table1D | Table2D:
        """Table ``tables.<name>`` with ``ndim`` axes. :raises ParameterError: missing, bad, or other axes."""
        t = table_from_doc(self.doc, name, self.path, self.axes)
        if (ndim == 1) != isinstance(t, Table1D):
            raise ParameterError(f"{self.path}: tables.{name} must have {ndim} axis/axes")
        return t
