"""The simulated electric powertrain (thesis chapter 3, Appendix A.2).

One module per component — :mod:`~bench.plant.driver`, :mod:`~bench.plant.motor` (machine and
inverter), :mod:`~bench.plant.transmission`, :mod:`~bench.plant.chassis`,
:mod:`~bench.plant.battery`, :mod:`~bench.plant.rex` (range-extender genset) — with their
parameters loaded and validated by :mod:`~bench.plant.params` from ``plants/*.yaml`` and the
component files (:mod:`~bench.plant.tables` for the lookups). Their equations are evaluated
per step by one function, :func:`bench.plant.kernel.step` (compiled by numba), which the
offline simulator (:mod:`~bench.plant.offline`, through :func:`bench.plant.kernel.run`), the
batch simulator (:mod:`~bench.plant.batch`, variants in parallel), the stepper
(:mod:`~bench.plant.model`) and through it the real-time node (:mod:`~bench.hil.plant_node`) and
the HIL plant (:mod:`~bench.hil.hil_plant`) all call.
"""
