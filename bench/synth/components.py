"""A small, independent reader of ``plants/components/*.yaml`` for the truth car.

The truth vehicle reads the same C30 Electric component files as the plant (the
physical car's characteristics) but with its own loader and interpolation, so an
error in one does not hide in the other. Lookups are bilinear inside the axes and
clamp outside (the files' documented convention).
"""

from __future__ import annotations

import bisect
from pathlib import Path

import yaml

from bench.core.errors import ParameterError

COMPONENTS_DIR = Path(__file__).resolve().parent.parent.parent / "plants" / "components"


class Lookup1D:
    """Piecewise-linear y(x), clamped."""

    def __init__(self, x, y, where: str):
        if len(x) != len(y) or len(x) < 2 or any(b <= a for a, b in zip(x, x[1:])):
            raise ParameterError(f"{where}: axis must increase strictly and match the values")
        self.x, self.y = [float(v) for v in x], [float(v) for v in y]

    def __call__(self, x: float) -> float:
        xs = self.x
        if x <= xs[0]:
            return self.y[0]
        if x >= xs[-1]:
            return self.y[-1]
        i = bisect.bisect_right(xs, x) - 1
        f = (x - xs[i]) / (xs[i + 1] - xs[i])
        return self.y[i] + f * (self.y[i + 1] - self.y[i])


class Lookup2D:
    """Bilinear z(x, y), clamped; ``z[i][j]`` at ``x[i]``, ``y[j]``."""

    def __init__(self, x, y, z, where: str):
        if len(z) != len(x) or any(len(r) != len(y) for r in z):
            raise ParameterError(f"{where}: table shape does not match its axes")
        for a in (x, y):
            if any(b <= c for c, b in zip(a, a[1:])):
                raise ParameterError(f"{where}: axes must increase strictly")
        self.x, self.y = [float(v) for v in x], [float(v) for v in y]
        self.z = [[float(v) for v in r] for r in z]

    def __call__(self, x: float, y: float) -> float:
        xs, ys, z = self.x, self.y, self.z
        if x <= xs[0]:
            i, fx = 0, 0.0
        elif x >= xs[-1]:
            i, fx = len(xs) - 2, 1.0
        else:
            i = bisect.bisect_right(xs, x) - 1
            fx = (x - xs[i]) / (xs[i + 1] - xs[i])
        if y <= ys[0]:
            j, fy = 0, 0.0
        elif y >= ys[-1]:
            j, fy = len(ys) - 2, 1.0
        else:
            j = bisect.bisect_right(ys, y) - 1
            fy = (y - ys[j]) / (ys[j + 1] - ys[j])
        r0, r1 = z[i], z[i + 1]
        a = r0[j] + fy * (r0[j + 1] - r0[j])
        b = r1[j] + fy * (r1[j + 1] - r1[j])
        return a + fx * (b - a)


class Component:
    """Scalars and lookups of one component file."""

    def __init__(self, path: Path):
        self.path = path
        try:
            doc = yaml.safe_load(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ParameterError(f"{path}: component file not found") from None
        except yaml.YAMLError as exc:
            raise ParameterError(f"{path}: invalid YAML: {exc}") from None
        if not isinstance(doc, dict) or doc.get("format") != "xev-bench-component/1":
            raise ParameterError(f"{path}: key 'format': expected xev-bench-component/1")
        self.scalars = {k: float(v) for k, v in (doc.get("scalars") or {}).items()}
        axes = doc.get("axes") or {}
        self.tables: dict[str, Lookup1D | Lookup2D] = {}
        for name, t in (doc.get("tables") or {}).items():
            where = f"{path}: table {name!r}"
            names = t.get("axes") or []
            try:
                ax = [axes[a] for a in names]
            except KeyError as exc:
                raise ParameterError(f"{where}: unknown axis {exc}") from None
            if len(ax) == 1:
                self.tables[name] = Lookup1D(ax[0], t["values"], where)
            elif len(ax) == 2:
                self.tables[name] = Lookup2D(ax[0], ax[1], t["values"], where)
            else:
                raise ParameterError(f"{where}: 1 or 2 axes expected")

    def scalar(self, key: str) -> float:
        try:
            return self.scalars[key]
        except KeyError:
            raise ParameterError(f"{self.path}: missing scalar {key!r}") from None

    def table(self, key: str):
        try:
            return self.tables[key]
        except KeyError:
            raise ParameterError(f"{self.path}: missing table {key!r}") from None


def load_component(name: str, directory: Path | None = None) -> Component:
    """Load ``plants/components/<name>.yaml`` (or from ``directory``)."""
    return Component((directory or COMPONENTS_DIR) / f"{name}.yaml")
