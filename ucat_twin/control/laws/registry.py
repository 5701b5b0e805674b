"""The registry of control laws: name -> class (see :mod:`ucat_twin.control.laws`)."""

from __future__ import annotations

import inspect

from ucat_twin.core.errors import ConfigError
from ucat_twin.control.laws.base import ControlLaw

REGISTRY: dict[str, type] = {}
"""Registered control-law classes by name."""


def register(name: str):
    """Class decorator: register a ControlLaw subclass under ``name`` (and set its ``name``)."""
    if not isinstance(name, str) or not name:
        raise ConfigError(f"controller name must be a non-empty string, got {name!r}")

    def deco(cls):
        if name in REGISTRY and REGISTRY[name] is not cls:
            raise ConfigError(f"controller name {name!r} is already registered by {REGISTRY[name].__name__}")
        cls.name = name
        REGISTRY[name] = cls
        return cls

    return deco


def controller_options(name: str) -> tuple[str, ...]:
    """The keyword options that the controller ``name`` accepts."""
    cls = _lookup(name)
    sig = inspect.signature(cls.__init__)
    return tuple(p.name for p in sig.parameters.values() if p.name != "self" and p.kind is p.KEYWORD_ONLY)


def _lookup(name):
    if not isinstance(name, str) or name not in REGISTRY:
        raise ConfigError(f"unknown controller {name!r}; allowed: {', '.join(sorted(REGISTRY))}")
    return REGISTRY[name]


def make_controller(name: str, **kw) -> ControlLaw:
    """A new control law registered as ``name``, built with the keyword options ``kw``."""
    cls = _lookup(name)
    allowed = controller_options(name)
    unknown = sorted(set(kw) - set(allowed))
    if unknown:
        raise ConfigError(
            f"controller {name!r} has no option {unknown[0]!r}; allowed: {', '.join(allowed) or '(none)'}"
        )
    return cls(**kw)


__all__ = ["REGISTRY", "register", "make_controller", "controller_options"]
