"""The simulated electric powertrain (thesis chapter 3, Appendix A.2).

One module per component — :mod:`~bench.plant.driver`, :mod:`~bench.plant.motor` (machine and
inverter), :mod:`~bench.plant.transmission`, :mod:`~bench.plant.chassis`,
:mod:`~bench.plant.battery`, :mod:`~bench.plant.rex` (range-extender genset) — with their
parameters loaded and validated by :mod:`~bench.plant.params` from ``plants/*.yaml`` and the
component files (:mod:`~bench.plant.tables` for the lookups). Their equations are evaluated
per step by one function, :func:`bench.plant.kernel.run`, which the stepper
(:mod:`~bench.plant.model`), the offline simulator (:mod:`~bench.plant.offline`), the batch
simulator (:mod:`~bench.plant.batch`, numpy), the optional compiled engine
(:mod:`~bench.plant.accel`, numba) and the real-time node (:mod:`~bench.hil.plant_node`) share.
"""
