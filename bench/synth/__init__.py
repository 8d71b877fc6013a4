"""Synthetic drives with ground truth: route, driver, weather, truth vehicle models, CAN writer.

``bench synth`` builds a drive of a documented *truth* vehicle (C30 Electric or C30
Diesel) along a route, in a weather, driven by a seeded human driver, and writes every
signal of the vehicle's DBC at its cycle times to a BLF, with the ground truth beside it.
See :mod:`bench.synth.electric` and :mod:`bench.synth.diesel` for what each truth model
includes and leaves out.
"""
