"""An ECU emulator as one call: ``bench ecu`` calls :func:`run_emulator` with an :class:`EcuJob`."""

from __future__ import annotations

import dataclasses
import signal
import threading
from collections.abc import Callable
from typing import Any

from bench.bus.spec import BusSettings, parse_bus_spec
from bench.bus.txsafety import TxSafety, make_tx_guard
from bench.codec.protected import ProtectedDatabase
from bench.core.clock import MonotonicClock
from bench.core.errors import SessionError
from bench.ecu.faults import FaultSpec, check_fault_rates


@dataclasses.dataclass
class EcuJob:
    """An emulator to run.

    :param kind: ``bms`` or ``inverter`` (None: the session node's).
    :param session: a session file whose emulator node this is (its ECU, DBC, bus and faults).
    :param node: which emulator node of the session (None: the only one).
    :param dbc: the ECU's database (None: the kind's default).
    :param dbc_strict: load ``dbc`` strictly (``--no-strict`` sets False).
    :param faults: faults to inject, after the session's.
    :param soc0_pct: bms: initial SOC [%] (None: the emulator's default).
    :param duration_s: stop after this long [s]; None = until ``stop``.
    """

    kind: str | None = None
    session: str | None = None
    node: str | None = None
    bus: BusSettings = dataclasses.field(default_factory=BusSettings)
    tx: TxSafety = dataclasses.field(default_factory=TxSafety)
    dbc: str | None = None
    dbc_strict: bool = True
    faults: list[FaultSpec] = dataclasses.field(default_factory=list)
    soc0_pct: float | None = None
    duration_s: float | None = None


@dataclasses.dataclass
class EcuResult:
    """What the emulator did."""

    kind: str
    sent: int
    failed: int
    refused: int
    listen_only: bool
    injected: int
    bad_inputs: int


def _from_session(job: EcuJob) -> tuple[ProtectedDatabase, list[FaultSpec], EcuJob]:
    """The database and faults of ``job``'s session emulator node, and ``job`` with its kind,
    bus and transmit settings filled in from the session."""
    from bench.hil.session_file import load_session

    assert job.session is not None
    s = load_session(job.session)
    node = s.pick_node("ecu", job.node, "emulator")
    kind = node.emulate
    if job.kind is not None and job.kind != kind:
        raise SessionError(f"{job.session}: node {node.name} emulates kind {kind}, not {job.kind}")
    bus = s.buses[node.bus]
    bs = job.bus
    if bs.spec is None:
        bs = dataclasses.replace(bs, spec=str(bus.spec), bitrate=bs.bitrate or bus.bitrate)
    tx = dataclasses.replace(
        job.tx, listen_only=job.tx.listen_only or bus.listen_only, allow_tx=job.tx.allow_tx or bus.allow_tx
    )
    if node.db is None:  # the loader gives every emulator node its DBC
        raise SessionError(f"{job.session}: node {node.name}: no DBC")
    return node.db, s.emulator_faults(node.name), dataclasses.replace(job, kind=kind, bus=bs, tx=tx)


def run_emulator(
    job: EcuJob, stop: threading.Event | None = None, *, on_start: Callable[[str], None] | None = None
) -> EcuResult:
    """Run the emulator of ``job`` until ``stop``, SIGTERM, Ctrl-C or ``duration_s``.

    :param on_start: called with a one-line description once the emulator is set up.
    :raises BenchError: bad settings, a session that does not load, a bus that cannot be
        opened or may not be sent on.
    """
    from bench.hil.session import DEFAULT_DBC, ECU_NODE, emulator_class

    if job.session:
        db, faults, job = _from_session(job)
    elif job.kind is None:
        raise SessionError("name the ECU (bms or inverter), or give --session FILE")
    else:
        db, faults = ProtectedDatabase(job.dbc or DEFAULT_DBC[job.kind], strict=job.dbc_strict), []
    assert job.kind is not None
    faults = faults + list(job.faults)
    kw: dict[str, Any] = {}
    if job.kind == "bms" and job.soc0_pct is not None:
        from bench.ecu.bms import BmsParams

        kw["params"] = BmsParams(soc0_pct=job.soc0_pct)
    cls = emulator_class(job.kind)
    cls(db, None, faults=faults, **kw)  # validate before touching the bus
    check_fault_rates(faults, job.bus.bitrate, messages=len(db.sent_by(ECU_NODE[job.kind])))
    spec = parse_bus_spec(job.bus.spec)
    ids = [pm.frame_id for pm in db.sent_by(ECU_NODE[job.kind])]
    stop = stop or threading.Event()
    with job.bus.open() as bus:
        tx = make_tx_guard(bus, spec, ids, job.tx, name=f"ecu {job.kind}")
        emu = cls(db, tx, faults=faults, **kw)
        old = signal.signal(signal.SIGTERM, lambda *_: stop.set())
        try:
            if on_start is not None:
                what = (
                    "listen-only, sending nothing"
                    if tx.listen_only
                    else "sending " + ", ".join(pm.name for pm in emu.outputs)
                )
                plan = "; ".join(
                    f"fault {f.kind} at {f.at_s:g} s" + (f" for {f.for_s:g} s" if f.for_s else "") for f in faults
                )
                on_start(f"bench ecu {job.kind}: on {spec}, {what}" + (f"; {plan}" if plan else ""))
            emu.run(bus, MonotonicClock(), stop, duration_s=job.duration_s)
        except KeyboardInterrupt:
            pass
        finally:
            signal.signal(signal.SIGTERM, old)
        return EcuResult(
            kind=job.kind,
            sent=tx.sent,
            failed=tx.failed,
            refused=tx.refused,
            listen_only=tx.listen_only,
            injected=sum(i.injected for i in emu.injectors),
            bad_inputs=emu.bad_inputs,
        )
