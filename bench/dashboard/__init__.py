"""The live terminal dashboard and bus monitor: ``model`` (state fed by frames, read as
snapshots; the frame table's :class:`TableQuery`), ``render`` (rich: bench panels, frame table,
trace, signal panel), ``app`` (keys, the live loop and :func:`run_dashboard` for ``--dashboard``
on node commands)."""

from __future__ import annotations

from bench.dashboard.app import Dashboard, command_frame, run_dashboard
from bench.dashboard.model import DashboardModel, Snapshot, TableQuery
from bench.dashboard.render import ViewState, render, sparkline

__all__ = [
    "Dashboard",
    "DashboardModel",
    "Snapshot",
    "TableQuery",
    "ViewState",
    "command_frame",
    "render",
    "run_dashboard",
    "sparkline",
]
