"""Optional numba compilation of the plant's step function (the ``fast`` extra).

:func:`bench.plant.kernel.run` is written so that numba compiles it unchanged; this module
compiles it (and its table lookups) on first use, with the tables as numpy arrays. The pure
Python function stays the default everywhere; ``engine="numba"`` in
:func:`bench.plant.offline.simulate_arrays` and :func:`bench.plant.batch.simulate_batch`
selects this one. Results are the same to rounding (tests compare both when numba is there).
"""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Any

import numpy as np

from bench.core.errors import ParameterError
from bench.plant import kernel
from bench.plant.tables import FloatArray

_compiled: Callable[..., int] | None = None


def available() -> bool:
    """True when numba can be imported."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _compile() -> Callable[..., int]:
    global _compiled
    if _compiled is None:
        try:
            import numba
        except ImportError:
            raise ParameterError("engine 'numba' needs numba: pip install 'xev-bench[fast]'") from None
        l1 = numba.njit(cache=False, fastmath=False)(kernel._l1)
        l2 = numba.njit(cache=False, fastmath=False)(kernel._l2)
        g = dict(kernel.run.__globals__)
        g["_l1"], g["_l2"] = l1, l2
        f = types.FunctionType(kernel.run.__code__, g, "run_numba", kernel.run.__defaults__, kernel.run.__closure__)
        compiled: Callable[..., int] = numba.njit(cache=False)(f)
        _compiled = compiled
    return _compiled


_ARRAYS: dict[int, tuple[kernel.Values, FloatArray]] = {}


def _array(values: kernel.Values) -> FloatArray:
    # the uniform tables are cached objects (bench.plant.tables), so their identity is a good key
    hit = _ARRAYS.get(id(values))
    if hit is None or hit[0] is not values:
        if len(_ARRAYS) > 256:
            _ARRAYS.clear()
        hit = _ARRAYS[id(values)] = (values, np.asarray(values, dtype=float))
    return hit[1]


def pack_arrays(pk: kernel.Packed) -> kernel.Packed:
    """``pk`` with every table's values as a float64 array (what numba wants)."""
    rep: dict[str, Any] = {}
    for name in ("ttrac", "treg", "lmot", "linv"):
        t = getattr(pk, name)
        rep[name] = (float(t[0]), float(t[1]), int(t[2]), float(t[3]), float(t[4]), int(t[5]), _array(t[6]))
    for name in ("pdis", "pchg", "eta", "drag"):
        t = getattr(pk, name)
        rep[name] = (float(t[0]), float(t[1]), int(t[2]), _array(t[3]))
    scalars: dict[str, Any] = {k: float(getattr(pk, k)) for k in kernel.Packed._fields if k not in rep}
    return pk._replace(**scalars, **rep)


def run(
    pk: kernel.Packed,
    st: FloatArray,
    acc: FloatArray,
    vref: kernel.Series,
    fext: kernel.Series,
    iaux: kernel.Series,
    dt_in: float,
    t0_s: float,
    dt: float,
    n: int,
    rec_every: int,
    rec: FloatArray,
) -> int:
    """:func:`bench.plant.kernel.run`, compiled (arrays in, arrays updated in place)."""
    f = _compile()
    return int(
        f(
            pk,
            st,
            acc,
            np.ascontiguousarray(vref, dtype=float),
            np.ascontiguousarray(fext, dtype=float),
            np.ascontiguousarray(iaux, dtype=float),
            float(dt_in),
            float(t0_s),
            float(dt),
            int(n),
            int(rec_every),
            rec,
        )
    )
