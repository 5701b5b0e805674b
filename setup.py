"""Packaging beyond what pyproject.toml can say: ship the repository's top-level ``models/`` and
``scenarios/`` folders (the layout is fixed) inside the package as ``ucat_twin/models`` and
``ucat_twin/scenarios`` (with every subfolder of scenarios, e.g. ``campaigns/``), so an installed
wheel finds them through :mod:`importlib.resources` (``ucat_twin/core/resources.py``); and the
data files that live beside the code (``ucat_twin/report/claims.toml``).
Everything else (name, version, dependencies, scripts) is in pyproject.toml.
"""
from pathlib import Path

from setuptools import find_packages, setup

ROOT = Path(__file__).resolve().parent
#: package name -> repository folder holding its data, and the file patterns shipped from it.
DATA = {"ucat_twin.models": ("models", ["*.xml", "*.npz"]), "ucat_twin.scenarios": ("scenarios", ["*.toml"])}


def _data_packages():
    """Each data package and each of its subfolders (``ucat_twin.scenarios.campaigns``) with its
    patterns; a subfolder is a package of its own so setuptools ships it without a warning."""
    out = {}
    for pkg, (folder, patterns) in DATA.items():
        out[pkg] = patterns
        for sub in sorted(p for p in (ROOT / folder).rglob("*") if p.is_dir() and p.name != "__pycache__"):
            out[".".join([pkg, *sub.relative_to(ROOT / folder).parts])] = patterns
    return out


_PACKAGE_DATA = _data_packages()
#: data files that live inside a code package (the report's claims table).
CODE_PACKAGE_DATA = {"ucat_twin.report": ["claims.toml"]}
setup(
    packages=find_packages(include=["ucat_twin", "ucat_twin.*"]) + list(_PACKAGE_DATA),
    package_dir={pkg: folder for pkg, (folder, _) in DATA.items()},
    package_data={**_PACKAGE_DATA, **CODE_PACKAGE_DATA},
)
