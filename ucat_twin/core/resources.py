"""Where the shipped data lives: the MJCF models and the scenario files.

The repository keeps them in its top-level ``models/`` and ``scenarios/`` folders. The wheel ships
them *inside* the package, as ``ucat_twin/models`` and ``ucat_twin/scenarios`` (``setup.py`` maps
the two folders into the package as package data). :func:`data_dir` finds them through
:mod:`importlib.resources`: the folder inside the installed package if it is there (a wheel),
otherwise the folder beside the package (a source checkout: editable install or ``PYTHONPATH``).
Nothing is ever written there: outputs go to the current directory (``runs/``, ``renders/``).
"""
from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from ucat_twin.core.errors import ConfigError

DATA_FOLDERS = ("models", "scenarios")
"""The shipped data folders (repository root / NAME, or ucat_twin / NAME in a wheel)."""


def data_dir(name: str) -> Path:
    """The folder of shipped data ``name`` (one of :data:`DATA_FOLDERS`), as a file-system path.

    Installed wheel: ``.../site-packages/ucat_twin/NAME``. Source checkout: ``<repo>/NAME``. If
    neither exists, the in-package path is returned (so a broken install names where it looked).
    """
    if name not in DATA_FOLDERS:
        raise ConfigError(f"data folder {name!r}: allowed {', '.join(DATA_FOLDERS)}")
    # A wheel is installed unpacked, and a checkout is a folder: the package root is a real path.
    pkg = Path(os.fspath(resources.files("ucat_twin")))
    inside = pkg / name
    if inside.is_dir():
        return inside
    beside = pkg.parent / name
    return beside if beside.is_dir() else inside


__all__ = ["DATA_FOLDERS", "data_dir"]
