"""Hypothesis profiles for the fuzz tests: ``ci`` (the default: derandomized, a bounded budget of
a couple of minutes in all on two cores) and ``long`` (by hand: many more examples, random, with
hypothesis' example database), chosen with ``--hypothesis-profile=long`` or ``BENCH_FUZZ_PROFILE``."""

from __future__ import annotations

import datetime
import os

import pytest

hypothesis = pytest.importorskip("hypothesis", reason="the fuzz tests need hypothesis (pip install -e '.[test]')")

from fuzz_harness import WALL_S  # noqa: E402

_COMMON = {
    # the per-example time bound is the worker's wall timeout (a hang is killed there); the
    # deadline reports an example that finished but took nearly as long
    "deadline": datetime.timedelta(seconds=WALL_S),
    "suppress_health_check": [hypothesis.HealthCheck.too_slow, hypothesis.HealthCheck.data_too_large],
    "print_blob": True,
}
hypothesis.settings.register_profile("ci", max_examples=60, derandomize=True, database=None, **_COMMON)
hypothesis.settings.register_profile("long", max_examples=3000, **_COMMON)
if hypothesis.settings.get_current_profile_name() == "default":  # --hypothesis-profile not given
    hypothesis.settings.load_profile(os.environ.get("BENCH_FUZZ_PROFILE", "ci"))
