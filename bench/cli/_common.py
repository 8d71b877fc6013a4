"""Helpers shared by subcommand modules."""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import textwrap
import threading


def command_parser(sub, name: str, *, help: str, description: str, examples: str) -> argparse.ArgumentParser:
    """Add subcommand ``name`` with a description and an 'examples:' epilog, plus ``--debug``."""
    p = sub.add_parser(
        name,
        help=help,
        description=description,
        epilog="examples:\n" + textwrap.indent(textwrap.dedent(examples).strip("\n"), "  "),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--debug", dest="debug_sub", action="store_true", help="show tracebacks instead of one-line errors")
    return p


@contextlib.contextmanager
def stop_on_signals(stop: threading.Event, signals=(signal.SIGINT, signal.SIGTERM)):
    """Within the block, the given signals set ``stop`` instead of killing the process.

    A node's loop then ends cleanly and its summary, recording or stats file is written.
    Outside the main thread (tests calling ``main``) signals cannot be handled; the block
    then runs unchanged.
    """
    old = {}
    for sig in signals:
        try:
            old[sig] = signal.signal(sig, lambda *_: stop.set())
        except ValueError:  # not the main thread
            pass
    try:
        yield stop
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def write_stats_json(path: str, summary: dict) -> None:
    """Write a node's exit summary as JSON.

    :raises BenchError: the file cannot be written (one line naming it).
    """
    from bench.core.errors import BenchError

    try:
        with open(path, "w") as f:
            json.dump(summary, f, indent=2)
    except OSError as exc:
        raise BenchError(f"{path}: cannot write: {exc.strerror or exc}") from None


def write_json_out(path: str, doc: dict) -> bool:
    """``--json PATH``: ``doc`` to stdout for ``-`` (returns True: print nothing else), else to the file.

    :raises BenchError: the file cannot be written (one line naming it).
    """
    if path == "-":
        print(json.dumps(doc, indent=2))
        return True
    write_stats_json(path, doc)
    return False


def add_estimator_arguments(p: argparse.ArgumentParser) -> None:
    """The F_ext corrections shared by ``bench estimate`` (real time) and ``bench forces`` (offline)."""
    p.add_argument("--mass-compensate", type=float, default=None, metavar="KG",
                   help="add the rolling resistance of KG more mass (0.013*g*KG) to F_ext while moving (thesis 5.1.2)")
    p.add_argument("--wheel-inertia", type=float, default=None, metavar="KGM2",
                   help="rotating inertia of all wheels with tyres [kg m^2], added as J/r^2 to the mass "
                        "(default: the profile's inertia_kgm2.wheels, else 0 as the thesis)")
    p.add_argument("--drive-inertia", type=float, default=0.0, metavar="KGM2",
                   help="electric: motor rotor + reduction input [kg m^2] (adds J*(g/r)^2); diesel: crankshaft + "
                        "flywheel, whose J*dw/dt never reaches the wheels (default: the profile's, else 0)")
    p.add_argument("--gearbox-inertia", type=float, default=0.0, metavar="KGM2",
                   help="diesel: gearbox input shaft with the clutch disc [kg m^2], spun with the wheels through the "
                        "engaged gear (default: the profile's, else 0)")
    p.add_argument("--no-auto-zero", action="store_true",
                   help="keep the torque signal's offset (default: its median at rest is taken off, if under 1 %% of range)")
    p.add_argument("--no-engine-balance", action="store_true",
                   help="diesel: correct the propulsion-torque signal by the clutch/ratio rules instead of rebuilding it "
                        "from the engine torque and the engine's balance")
    p.add_argument("--no-diesel-correction", action="store_true",
                   help="pass the diesel propulsion-torque signal on as logged (to see the clutch artefacts)")


def add_node_run_arguments(p: argparse.ArgumentParser) -> None:
    """``--time-scale``, ``--duration``, ``--stats-json`` and ``--quiet`` of the real-time node commands."""
    p.add_argument("--time-scale", type=float, default=1.0, metavar="F",
                   help="run in recording time of a replay at --speed F (bench run sets it; default 1 = wall time)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument("--stats-json", default=None, metavar="PATH", help="write the exit summary as JSON")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")


def node_clock(args: argparse.Namespace):
    """The node's clock: wall time, or recording time at ``--time-scale F``.

    :raises ParameterError: ``--time-scale`` is not a finite number > 0.
    """
    import math

    from bench.core.clock import MonotonicClock, ScaledClock
    from bench.core.errors import ParameterError

    f = args.time_scale
    if not (f > 0 and math.isfinite(f)):
        raise ParameterError(f"--time-scale must be a finite number > 0 (got {f})")
    return MonotonicClock() if f == 1.0 else ScaledClock(MonotonicClock(), f)
