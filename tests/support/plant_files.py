"""Shared helpers of the plant tests (not a test module): speed cycles and editable plant copies."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import yaml

from bench.plant.params import PLANTS_DIR


def cycle(
    duration_s: float,
    period_s: float,
    ramp_s: float,
    accel_mps2: float,
    v_max_mps: float,
    decel_mps2: float,
    f_extra_n: float = 0.0,
    dt: float = 0.1,
):
    """Repeated launch-cruise-stop: ``(t [s], v_ref [m/s], F_ext [N])`` on a ``dt`` grid.

    Each ``period_s``: up at ``accel_mps2`` to ``v_max_mps`` for ``ramp_s``, then down at
    ``decel_mps2`` to rest; F_ext = 250 N + 0.4·v² + ``f_extra_n`` while moving.
    """
    t = np.arange(0.0, duration_s + dt / 2, dt)
    ph = t % period_s
    v = np.where(
        ph < ramp_s, np.minimum(ph * accel_mps2, v_max_mps), np.maximum(v_max_mps - (ph - ramp_s) * decel_mps2, 0.0)
    )
    f = np.where(v > 0.05, 250.0 + 0.4 * v * v + f_extra_n, 0.0)
    return t, v, f


def copy_plant(tmp_path: Path, edits=None) -> Path:
    """``plants/c30_electric.yaml`` and its components copied to ``tmp_path``; ``edits`` maps a
    component file name to a function that changes its parsed YAML in place. Returns the plant file."""
    comp = tmp_path / "components"
    shutil.copytree(PLANTS_DIR / "components", comp)
    dst = tmp_path / "p.yaml"
    shutil.copy(PLANTS_DIR / "c30_electric.yaml", dst)
    for name, fn in (edits or {}).items():
        f = comp / name
        doc = yaml.safe_load(f.read_text())
        fn(doc)
        f.write_text(yaml.safe_dump(doc))
    return dst
