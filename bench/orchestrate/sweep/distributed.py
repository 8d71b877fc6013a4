"""Running a sweep on a Dask cluster (``dask.distributed``, the optional extra ``dask``): :func:`execute_dask`."""

from __future__ import annotations

import os
from collections.abc import Generator, Sequence
from typing import Any

from bench.core.errors import BenchError
from bench.orchestrate.sweep.tasks import FileBundle, SimulateFn, Task, error_line, failed_row, plan_units, run_unit


def execute_dask(
    tasks: Sequence[Task],
    address: str,
    simulate: SimulateFn | None = None,
    bundles: dict[str, tuple] | None = None,
    *,
    connect_timeout_s: float = 30.0,
    wait_workers_s: float = 60.0,
    client: Any = None,
) -> Generator[tuple[Task, dict], None, None]:
    """Run tasks on the Dask cluster whose scheduler is at ``address``; yields (task, row).

    File bundles and loaded inputs are scattered to the cluster once each and shared by
    the tasks that need them. A task whose worker keeps dying ends as an error row (Dask's KilledWorker).

    :raises BenchError: dask is not installed, the scheduler cannot be reached, or no
        worker joins within ``wait_workers_s``.
    """
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise BenchError("--scheduler needs dask.distributed: pip install 'xev-bench[dask]'") from None
    own = client is None
    if own:
        try:
            client = Client(address, timeout=connect_timeout_s, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise BenchError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    futures: dict[Any, list[Task]] = {}
    try:
        try:
            client.wait_for_workers(1, timeout=wait_workers_s)
        except (TimeoutError, OSError):
            raise BenchError(
                f"no Dask worker joined the scheduler at {address} within {wait_workers_s:g} s "
                f"(start one with: dask worker {address})"
            ) from None
        scattered: dict[Any, Any] = {}  # by bundle digest, or by id for a loaded object

        def remote(b: Any) -> Any:
            if b is None:
                return None
            k = b.digest if isinstance(b, FileBundle) else id(b)
            if k not in scattered:
                scattered[k] = client.scatter(b, hash=False)
            return scattered[k]

        bundles = bundles or {}
        slots = sum(client.nthreads().values()) or 1
        for unit in plan_units(tasks, slots):
            args = [[remote(b) for b in bundles.get(t.key, ())] for t in unit]
            f = client.submit(
                run_unit, unit, simulate, args, key=f"bench-sweep-{unit[0].key}-{os.urandom(4).hex()}", pure=False
            )
            futures[f] = unit
        for f in as_completed(list(futures), loop=client.loop):
            unit = futures.pop(f)
            if f.status == "error":
                err = f.exception()
                for t in unit:
                    yield t, failed_row(error_line(err))
            elif f.status == "cancelled":
                for t in unit:
                    yield t, failed_row("cancelled on the cluster")
            else:
                yield from zip(unit, f.result(), strict=True)
            f.release()
    finally:
        if futures:
            try:
                client.cancel(list(futures), force=True)
            except Exception:  # noqa: BLE001 -- closing anyway
                pass
        if own:
            client.close()
