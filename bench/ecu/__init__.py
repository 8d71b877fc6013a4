"""ECU emulators (a BMS, an inverter controller) with fault injection, for tests and demos.

:class:`~bench.ecu.base.EcuEmulator` owns the schedule (each message at its DBC cycle
time, absolute deadlines), the alive counters and checksums (:mod:`bench.codec.protected`) and
the injected faults (:mod:`bench.ecu.faults`); :mod:`bench.ecu.bms` and
:mod:`bench.ecu.inverter` add what the ECU computes.
"""
