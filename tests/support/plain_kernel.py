"""The plant's step functions as plain Python in this process, beside the compiled ones (not a test module).

``with plain_kernel():`` loads :mod:`bench.plant.kernel` a second time with ``BENCH_NO_NUMBA=1``
(numba's fallback, the same source run by the interpreter) and points the offline simulator, the
batch and the stepper at it, so a test can compare both executions of the one step function.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

from bench.plant import batch, kernel, model, offline


def load_plain() -> ModuleType:
    old = os.environ.get("BENCH_NO_NUMBA")
    os.environ["BENCH_NO_NUMBA"] = "1"
    try:
        spec = importlib.util.spec_from_file_location("bench.plant._kernel_plain", kernel.__file__)
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod  # dataclasses look their module up there
        spec.loader.exec_module(mod)
    finally:
        if old is None:
            del os.environ["BENCH_NO_NUMBA"]
        else:
            os.environ["BENCH_NO_NUMBA"] = old
    assert not mod.COMPILED
    return mod


@contextmanager
def plain_kernel() -> Iterator[ModuleType]:
    mod = load_plain()
    saved = (offline.kernel, batch.kernel, model.K)
    offline.kernel = batch.kernel = model.K = mod
    try:
        yield mod
    finally:
        offline.kernel, batch.kernel, model.K = saved
