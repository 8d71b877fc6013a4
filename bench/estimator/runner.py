"""The real-time estimator node as one call: ``bench estimate`` and ``bench run``'s estimator
process call :func:`run_estimator_node` with an :class:`EstimateJob`."""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable
from typing import Any

from bench.bus.spec import BusSettings, parse_bus_spec
from bench.bus.txsafety import TxSafety, make_tx_guard
from bench.core.clock import clock_for_time_scale
from bench.core.errors import ParameterError
from bench.core.signals import stop_on_signals
from bench.estimator.fext import DriveInertia


def drive_inertia(
    profile: Any,
    *,
    wheels_kgm2: float | None = None,
    drive_kgm2: float | None = None,
    gearbox_input_kgm2: float | None = None,
) -> DriveInertia:
    """The profile's rotating inertias [kg m^2], with the ones given (not None) in their place.

    :raises ParameterError: a given inertia < 0 (named by its flag).
    """
    given = {}
    for flag, field, v in (
        ("--wheel-inertia", "wheels_kgm2", wheels_kgm2),
        ("--drive-inertia", "drive_kgm2", drive_kgm2),
        ("--gearbox-inertia", "gearbox_input_kgm2", gearbox_input_kgm2),
    ):
        if v is None:
            continue
        if not v >= 0:
            raise ParameterError(f"{flag} must be >= 0 kg m^2 (got {v})")
        given[field] = float(v)
    return dataclasses.replace(DriveInertia.of(profile), **given)


@dataclasses.dataclass
class EstimateJob:
    """An estimator node to run (every field JSON-serialisable).

    :param vehicle: the logged vehicle's profile (file or shipped name).
    :param rate_hz: output and filter design rate; ``cutoff_hz``, ``order``: the causal Butterworth.
    :param stale_factor: a signal older than this many cycle times is stale.
    :param sync: ``frame`` (step after a needed input frame) or ``clock``.
    :param wheels_kgm2: inertias [kg m^2] in place of the profile's (None: the profile's).
    :param time_scale: run in recording time of a replay at this speed (1 = wall time).
    :param duration_s: stop after this long [s]; None = until ``stop``.
    """

    vehicle: str
    bus: BusSettings = dataclasses.field(default_factory=BusSettings)
    tx: TxSafety = dataclasses.field(default_factory=TxSafety)
    rate_hz: float = 100.0
    cutoff_hz: float = 2.0
    order: int = 2
    stale_factor: float = 10.0
    sync: str = "frame"
    mass_compensate_kg: float | None = None
    wheels_kgm2: float | None = None
    drive_kgm2: float | None = None
    gearbox_input_kgm2: float | None = None
    auto_zero: bool = True
    engine_balance: bool = True
    correct_diesel: bool = True
    time_scale: float = 1.0
    duration_s: float | None = None


def run_estimator_node(
    job: EstimateJob, stop: threading.Event | None = None, *, on_start: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Run the estimator node of ``job`` until ``stop`` or ``duration_s``; its exit summary.

    :param on_start: called with a one-line description once the node is set up.
    :raises BenchError: bad settings, a profile that does not load, a bus that cannot be
        opened or may not be sent on.
    """
    from bench.codec.frames import BenchCodec
    from bench.codec.profile import load_profile
    from bench.estimator.realtime import NODE_MESSAGES, EstimatorNode, RealtimeEstimator

    if job.order < 1 or job.order > 8:
        raise ParameterError(f"--order must be 1..8 (got {job.order})")
    if job.duration_s is not None and not job.duration_s > 0:
        raise ParameterError(f"--duration must be > 0 s (got {job.duration_s})")
    profile = load_profile(job.vehicle)
    inertia = drive_inertia(
        profile, wheels_kgm2=job.wheels_kgm2, drive_kgm2=job.drive_kgm2, gearbox_input_kgm2=job.gearbox_input_kgm2
    )
    est = RealtimeEstimator(
        profile,
        rate_hz=job.rate_hz,
        cutoff_hz=job.cutoff_hz,
        order=job.order,
        stale_factor=job.stale_factor,
        correct_diesel=job.correct_diesel,
        mass_compensate_kg=job.mass_compensate_kg,
        inertia=inertia,
        auto_zero=job.auto_zero,
        engine_balance=job.engine_balance,
    )
    clock = clock_for_time_scale(job.time_scale)
    spec = parse_bus_spec(job.bus.spec)
    stop = stop or threading.Event()
    with job.bus.open() as bus:
        codec = BenchCodec()
        tx = make_tx_guard(bus, spec, [codec.frame_id(n) for n in NODE_MESSAGES], job.tx, name="estimate")
        node = EstimatorNode(est, tx, clock, codec=codec, sync=job.sync)
        with stop_on_signals(stop):  # before on_start: a node that says it started obeys SIGTERM
            if on_start is not None:
                on_start(
                    f"estimate: {profile.name} on {spec}, {job.rate_hz:g} Hz, cutoff {job.cutoff_hz:g} Hz, "
                    f"output delay {est.delay_s * 1e3:.0f} ms, stale after {job.stale_factor:g} cycles, sync {job.sync}"
                )
            summary: dict[str, Any] = node.run(bus, stop, duration_s=job.duration_s)
    return summary
