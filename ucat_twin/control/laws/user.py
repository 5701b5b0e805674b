"""A user's own controller, registered from Python (no MuJoCo, no MjData).

:func:`register_controller` puts a Python control law in the registry under a name, at any time
(also after every module of the package is imported); a scenario then selects it with
``[controller] type = "name"``. A scenario file only names a registered law: it never imports
code, and an unregistered name is refused with the registered names listed.

The law is either a :class:`~ucat_twin.control.laws.base.ControlLaw` subclass that overrides
``compute(t, meas, ref)`` (state in attributes, cleared by ``reset``) or a plain function
``f(t, meas, ref)``. Each control tick the engine calls it with the simulated time ``t`` (s), the
:class:`~ucat_twin.core.types.Measurement` and the guidance
:class:`~ucat_twin.control.guidance.Reference`; it returns, by its ``output``:

``"wrench"``  a body wrench tau (6,) [X, Y, Z, K, M, N] (N, N m), Fossen body frame; it goes
              through the (fault-tolerant) allocation (Eqs. 5-39) and the command filters
              (Eqs. 33-34) as the built-in laws' demands do. It is used as given: the law
              zeroes the demands of the DOFs it does not control (``ControlLaw._masked``).
``"fins"``    fin commands: a :class:`~ucat_twin.core.types.FinCommand` or a pair (amplitude
              (4,), zero_direction (4,)) in rad, fins FR, RR, RL, FL; amplitudes in
              [0, controller.a_max]. The allocation is skipped (the log's tau and allocated
              forces are 0); the command filters run unless ``fin_filters=False``, which makes
              the commands the fins' Eq. 4 parameters as given.

A bad return (wrong type, shape, a NaN, an amplitude out of range) stops the run with a one-line
:class:`~ucat_twin.control.laws.base.LawOutputError` naming the law, the time and the value.
"""

from __future__ import annotations

import inspect

from ucat_twin.core.errors import ConfigError
from ucat_twin.control.laws.base import DEFAULT_DOFS, LAW_OUTPUTS, ControlLaw
from ucat_twin.control.laws.registry import REGISTRY, register


class FunctionLaw(ControlLaw):
    """A Python law made of a function ``function(t, meas, ref)`` (register_controller's wrapper)."""

    function = None

    def __init__(self, *, dofs=DEFAULT_DOFS, dt: float = 0.01):
        super().__init__(dofs=dofs, dt=dt)

    def compute(self, t, meas, ref):
        return type(self).function(t, meas, ref)


def _check_output(output, fin_filters) -> None:
    if output not in LAW_OUTPUTS:
        raise ConfigError(f"output = {output!r} is invalid; allowed: {', '.join(LAW_OUTPUTS)}")
    if not isinstance(fin_filters, bool):
        raise ConfigError(f"fin_filters = {fin_filters!r} is invalid; allowed: True or False")


def register_controller(name: str, law=None, *, output: str | None = None, fin_filters: bool | None = None,
                        replace: bool = False):
    """Register a user's controller under ``name`` so that scenarios can name it.

    Args:
        name: the registry name (``[controller] type`` of a scenario); a name already taken by
            another law is refused.
        law: a ``ControlLaw`` subclass overriding ``compute(t, meas, ref)``, or a function
            ``f(t, meas, ref)``; None to use ``register_controller`` as a decorator.
        output: ``"wrench"`` (a body wrench through the allocation) or ``"fins"`` (fin commands
            that bypass it); None keeps the class's ``output`` ("wrench" for a function).
        fin_filters: with ``output="fins"``, whether the commands go through the command
            filters (Eqs. 33-34); None keeps the class's (True for a function).
        replace: True replaces a user's controller already registered under ``name`` (a script
            or notebook cell run again); a built-in law is never replaced.

    Returns:
        the registered class or function unchanged (so it works as a decorator).

    Example::

        >>> import numpy as np
        >>> import ucat_twin
        >>> @ucat_twin.register_controller("doc_hover")
        ... def hover(t, meas, ref):
        ...     return np.array([0.0, 0.0, 5.0 * (ref.eta_d[2] - meas.eta[2]), 0.0, 0.0, 0.0])
        >>> "doc_hover" in ucat_twin.controllers()
        True
        >>> ucat_twin.unregister_controller("doc_hover")
    """
    if not isinstance(name, str) or not name:
        raise ConfigError(f"controller name must be a non-empty string, got {name!r}")
    if not isinstance(replace, bool):
        raise ConfigError(f"replace = {replace!r} is invalid; allowed: True or False")

    def deco(obj):
        if isinstance(obj, type):
            if not issubclass(obj, ControlLaw):
                raise ConfigError(f"controller {name!r}: a class must subclass ControlLaw, got {obj.__name__}")
            if obj.compiled:
                raise ConfigError(f"controller {name!r}: {obj.__name__} is compiled; a user's law is a Python "
                                  "law (compiled = False)")
            out = obj.output if output is None else output
            filt = obj.fin_filters if fin_filters is None else fin_filters
            _check_output(out, filt)
            cls = obj
            cls.output, cls.fin_filters = out, filt
        elif callable(obj):
            out = "wrench" if output is None else output
            filt = True if fin_filters is None else fin_filters
            _check_output(out, filt)
            try:
                inspect.signature(obj).bind(0.0, None, None)
            except TypeError:
                raise ConfigError(f"controller {name!r}: the function must take (t, meas, ref)") from None
            except ValueError:  # a builtin without a signature: trusted
                pass
            cls = type(f"FunctionLaw_{name}", (FunctionLaw,),
                       {"function": staticmethod(obj), "output": out, "fin_filters": filt,
                        "__doc__": obj.__doc__ or f"The function {getattr(obj, '__name__', name)} as a law."})
        else:
            raise ConfigError(f"controller {name!r}: expected a ControlLaw subclass or a function (t, meas, ref), "
                              f"got {type(obj).__name__}")
        if replace and name in REGISTRY and REGISTRY[name] is not cls:
            unregister_controller(name)  # refuses a built-in name
        register(name)(cls)
        return obj

    return deco if law is None else deco(law)


BUILT_IN = ("open_loop", "pid", "smc")
"""The package's own laws, which :func:`unregister_controller` never removes."""


def unregister_controller(name: str) -> None:
    """Remove a user's controller from the registry (a built-in law stays).

    Args:
        name: a name given to :func:`register_controller`.

    Returns:
        None. An unknown name raises a ConfigError listing the registered ones.

    Example::

        >>> import ucat_twin
        >>> _ = ucat_twin.register_controller("doc_idle", lambda t, meas, ref: [0.0] * 6)
        >>> ucat_twin.unregister_controller("doc_idle")
        >>> "doc_idle" in ucat_twin.controllers()
        False
    """
    if name in BUILT_IN:
        raise ConfigError(f"controller {name!r} is built in and stays registered")
    if not isinstance(name, str) or name not in REGISTRY:
        raise ConfigError(f"unknown controller {name!r}; registered: {', '.join(sorted(REGISTRY))}")
    del REGISTRY[name]


def controllers() -> tuple[str, ...]:
    """The registered controllers' names, built-in and the user's, sorted.

    Returns:
        a tuple of names that a scenario's ``[controller] type`` may take.

    Example::

        >>> import ucat_twin
        >>> [n for n in ucat_twin.controllers() if n in ("pid", "smc")]
        ['pid', 'smc']
    """
    return tuple(sorted(REGISTRY))


__all__ = ["register_controller", "unregister_controller", "controllers", "FunctionLaw", "BUILT_IN"]
