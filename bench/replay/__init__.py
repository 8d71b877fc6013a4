"""The replay stage: put a recording's frames back on buses with the log's timing.

:class:`Replayer` (with :class:`ReplayOptions` and :class:`ReplayStats`) lives in
:mod:`bench.replay.scheduler`; the names are re-exported here, so ``bench.replay.Replayer``
keeps working.
"""

from bench.replay.scheduler import Replayer, ReplayOptions, ReplayStats

__all__ = ["Replayer", "ReplayOptions", "ReplayStats"]
