"""Local worker processes: a forkserver pool that replaces workers that die (:func:`execute_local`).

Workers come from multiprocessing's forkserver, started early with the simulation's modules
preloaded, so a worker starts in milliseconds. A worker process that dies (segfault, out of
memory) is replaced, and the combinations that were running with it are retried one at a time
so that only the one that kills a worker is reported.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import signal
import sys
import types
from collections import deque
from collections.abc import Generator, Sequence

from bench.orchestrate.sweep.tasks import SimulateFn, Task, error_line, failed_row, plan_units, run_unit


def _ignore_sigint() -> None:
    # Ctrl-C goes to the whole process group; the parent handles it and ends the workers
    signal.signal(signal.SIGINT, signal.SIG_IGN)


#: What the default simulation imports (some lazily); preloaded once in the forkserver.
_SIM_MODULES = (
    "bench.orchestrate.simulate",
    "bench.estimator.offline",
    "bench.codec.decode",
    "bench.recording.reader",
    "bench.recording.blf",
    "bench.codec.profile",
    "bench.plant.params",
)


def _main_imports() -> list[str]:
    # a forkserver child re-runs the main script (python -m pytest, bin/bench), importing what
    # it imports unless the server already has it; preloading those once saves seconds a worker
    main = sys.modules.get("__main__")
    names: set[str] = set()
    for v in vars(main).values() if main is not None else ():
        mod = v.__name__ if isinstance(v, types.ModuleType) else getattr(v, "__module__", None)
        if isinstance(mod, str) and mod not in ("__main__", "__mp_main__", "builtins") and mod in sys.modules:
            names.add(mod)
    return sorted(names)


def _start_forkserver(preload: Sequence[str]) -> bool:
    """Start multiprocessing's forkserver (if not running) with ``preload`` imported once.

    A forkserver child re-runs the main script (``bin/bench``, ``python -m pytest``) and
    imports the simulation (scipy.signal & co., seconds); with those preloaded in the
    server, each worker starts in milliseconds. Python < 3.12 does not give the server the
    parent's ``sys.path``, so it is passed in ``PYTHONPATH`` for the server's start.
    :returns: False where there is no forkserver (then use spawn).
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return False
    from multiprocessing import forkserver

    ctx = multiprocessing.get_context("forkserver")
    # the tasks module holds run_unit, what a worker unpickles and runs
    ctx.set_forkserver_preload(["bench.orchestrate.sweep.tasks", *preload, *_main_imports()])  # no effect once running
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p and os.path.isdir(p))
    try:
        forkserver.ensure_running()
    finally:
        if old is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = old
    return True


def _local_pool(workers: int, preload: Sequence[str] = ()) -> cf.ProcessPoolExecutor:
    # forkserver: children do not inherit the parent's threads (progress bar) mid-lock
    ctx = multiprocessing.get_context("forkserver" if _start_forkserver(preload) else "spawn")
    return cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_ignore_sigint)


def warm_up_local(simulate: SimulateFn | None = None) -> None:
    """Start the forkserver now, so that it imports the simulation while this process still
    loads profiles and plants (call before :func:`prepare_inputs`; harmless if it runs)."""
    _start_forkserver([*_SIM_MODULES, *([simulate.__module__] if simulate else [])])


def _kill_pool(pool: cf.ProcessPoolExecutor) -> None:
    terminate = getattr(pool, "terminate_workers", None)  # Python ≥ 3.14
    if terminate is not None:
        terminate()
        return
    for p in list((getattr(pool, "_processes", None) or {}).values()):
        try:
            p.terminate()
        except Exception:  # noqa: BLE001 -- already gone
            pass
    pool.shutdown(wait=False, cancel_futures=True)


def execute_local(
    tasks: Sequence[Task], workers: int, simulate: SimulateFn | None = None, bundles: dict[str, tuple] | None = None
) -> Generator[tuple[Task, dict], None, None]:
    """Run tasks in ``workers`` local processes; yields (task, row) as they finish.

    Tasks go in units (:func:`plan_units`), at most ``2·workers`` units queued at once.
    When a worker process dies the pool is replaced and the tasks that were in flight are
    retried one at a time; one that kills its worker alone gets an error row.
    """
    pending: deque[list[Task]] = deque(plan_units(tasks, workers))
    suspects: deque[Task] = deque()
    inflight: dict[cf.Future, list[Task]] = {}
    pool: cf.ProcessPoolExecutor | None = None
    bundles = bundles or {}

    def submit(unit: list[Task]) -> None:
        assert pool is not None  # made at the top of each round
        inflight[pool.submit(run_unit, unit, simulate, [bundles.get(t.key, ()) for t in unit])] = unit

    try:
        while pending or suspects or inflight:
            if pool is None:
                pool = _local_pool(workers, [*_SIM_MODULES, *([simulate.__module__] if simulate else [])])
            if suspects:
                if not inflight:
                    submit([suspects.popleft()])
            else:
                while pending and len(inflight) < 2 * workers:
                    submit(pending.popleft())
            # a pool that breaks with a single task in it was broken by that task
            solo = len(inflight) == 1 and len(next(iter(inflight.values()))) == 1
            done, _ = cf.wait(list(inflight), return_when=cf.FIRST_COMPLETED)
            broken = False
            for f in done:
                unit = inflight.pop(f)
                exc = f.exception()
                if exc is None:
                    yield from zip(unit, f.result(), strict=True)
                elif isinstance(exc, cf.process.BrokenProcessPool):
                    broken = True
                    if solo:
                        yield unit[0], _died_row(exc)
                    else:
                        suspects.extend(unit)
                else:  # a result that would not unpickle, and the like
                    for t in unit:
                        yield t, failed_row(error_line(exc))
            if broken:
                for f, unit in list(inflight.items()):
                    if f.done() and f.exception() is None:
                        yield from zip(unit, f.result(), strict=True)
                    else:
                        suspects.extend(unit)
                inflight.clear()
                _kill_pool(pool)
                pool = None
    finally:
        if pool is not None:
            if inflight or pending or suspects:
                _kill_pool(pool)
            else:
                pool.shutdown(wait=True)


def _died_row(exc: BaseException) -> dict:
    return failed_row(f"worker process died while simulating this combination ({type(exc).__name__})")
