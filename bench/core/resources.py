"""Where the shipped data lives: the CAN databases and profiles, the plants, the sessions.

In a source checkout (and an editable install) they are the repository's top-level
``dbc/``, ``plants/`` and ``sessions/``; a wheel or a plain ``pip install .`` carries the
same files inside the package as ``bench/dbc``, ``bench/plants`` and ``bench/sessions``
(pyproject.toml maps them), so relative references between them (a session's
``../dbc/c30_electric.yaml``) hold in both layouts.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parents[1]  # bench/
_CHECKOUT = _PACKAGE.parent

#: the data directories a build ships
NAMES = ("dbc", "plants", "sessions")


def data_dir(name: str) -> Path:
    """The directory of shipped data ``name`` (one of :data:`NAMES`).

    The checkout's copy wins when the package runs from a source tree (``pyproject.toml``
    beside it), so edits there take effect without reinstalling.

    :raises ValueError: ``name`` is not one of :data:`NAMES`.
    """
    if name not in NAMES:
        raise ValueError(f"unknown data directory {name!r} (one of {', '.join(NAMES)})")
    if (_CHECKOUT / "pyproject.toml").is_file() and (_CHECKOUT / name).is_dir():
        return _CHECKOUT / name
    return _PACKAGE / name
