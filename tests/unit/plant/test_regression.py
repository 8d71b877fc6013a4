"""The plant's results did not change: figures against tests/data/plant_regression.json.

The stored figures were made by tests/support/plant_regression.py before the step became one
function (issue 17). Compiled (numba) the whole set is checked; the plain-Python fallback
(``BENCH_NO_NUMBA=1``, in a subprocess) on the first 120 s of every drive, the batch and the
real-time step.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

import plant_regression as R
from bench.plant import kernel

STORED = json.loads(R.OUT.read_text())
REL = 1e-9


def _close(got: float, want: float, scale: float) -> bool:
    # 1e-9 relative; a figure that is zero (no genset: fuel) or nearly so (kinetic change at rest)
    # is compared against the scale of its books instead
    return math.isclose(got, want, rel_tol=REL, abs_tol=REL * scale)


def _compare(got: dict, want: dict, where: str) -> list[str]:
    assert set(got) == set(want), where
    if isinstance(want["batt_chem_j"], list):  # a batch: one figure per variant
        return [
            b
            for j in range(len(want["batt_chem_j"]))
            for b in _compare({k: x[j] for k, x in got.items()}, {k: x[j] for k, x in want.items()}, f"{where}[{j}]")
        ]
    scale = max(abs(want["batt_chem_j"]), abs(want["motor_dc_j"]), 1.0)
    return [
        f"{where} {k}: {got[k]!r} != {w!r}"
        for k, w in want.items()
        if not _close(got[k], w, scale if k.endswith(("_j", "_g")) else 1e-3)
    ]


def check(which: str) -> list[str]:
    """Recompute the figures of ``which`` ("full": everything; "short": the fallback's set) and compare."""
    bad: list[str] = []
    groups = ["offline_short", "batch", "realtime"] + (["offline"] if which == "full" else [])
    for g in groups:
        if g in ("offline", "offline_short"):
            for key, want in STORED[g].items():
                drive, plant = key.split("/")
                got = R.offline_figures(drive, plant, None if g == "offline" else R.SHORT_S)
                bad += _compare(got, want, f"{g} {key}")
        elif g == "batch":
            bad += _compare(R.batch_figures(None), STORED["batch"], "batch")
        else:
            got_rt = R.realtime_figures()
            for case, want in STORED["realtime"].items():
                bad += _compare(got_rt[case], want, f"realtime {case}")
    return bad


@pytest.mark.skipif(not kernel.COMPILED, reason="numba not importable (or BENCH_NO_NUMBA set)")
def test_compiled_step_gives_the_stored_figures():
    bad = check("full")
    assert not bad, "\n".join(bad[:20])


def test_plain_python_step_gives_the_stored_figures():
    root = Path(__file__).resolve().parents[3]
    env = {
        **os.environ,
        "BENCH_NO_NUMBA": "1",
        "PYTHONPATH": os.pathsep.join(str(p) for p in (root, root / "tests" / "support", Path(__file__).parent)),
    }
    code = (
        "import sys, test_regression as t\n"
        "assert not t.kernel.COMPILED\n"
        "bad = t.check('short')\n"
        "print('\\n'.join(bad[:20]))\n"
        "sys.exit(1 if bad else 0)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
