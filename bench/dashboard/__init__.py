"""The live terminal dashboard: ``model`` (state fed by frames), ``render`` (rich layout),
``app`` (the live loop and :func:`run_dashboard` for ``--dashboard`` on node commands)."""

from __future__ import annotations

from bench.dashboard.app import Dashboard, command_frame, run_dashboard
from bench.dashboard.model import DashboardModel, Snapshot
from bench.dashboard.render import render, sparkline

__all__ = ["Dashboard", "DashboardModel", "Snapshot", "command_frame", "render", "run_dashboard", "sparkline"]
