"""Control laws, chosen by name from a registry (no if/elif chain).

Registered names:
  ``pid``        Eq. 42, Table 4 gains, errors in the body frame through J(eta)^-1 (Eqs. 40-41).
  ``smc``        Eq. 44, tanh boundary layer, Table 5 gains, nominal Fossen model.
  ``open_loop``  a constant body-frame wrench tau = [X, Y, Z, K, M, N] (identification runs).

``make_controller("smc", dofs=("x", "z", "psi"), dt=0.01)`` builds one; an unknown name or option
raises a ConfigError that lists what is allowed. A new law subclasses
:class:`~ucat_twin.control.laws.base.ControlLaw` and is decorated with ``@register("name")``; a
user's Python law (a class or a function, returning a wrench or fin commands) is registered with
:func:`~ucat_twin.control.laws.user.register_controller`.
"""

from __future__ import annotations

from ucat_twin.control.laws.base import DEFAULT_DOFS, ControlLaw
from ucat_twin.control.laws.registry import REGISTRY, controller_options, make_controller, register
from ucat_twin.control.laws import open_loop, pid, smc  # noqa: E402,F401  (populate the registry)
from ucat_twin.control.laws.base import LAW_P_SIZE, LAW_S_SIZE  # noqa: E402
from ucat_twin.control.laws.kernels import law_reset_kernel, law_step_kernel  # noqa: E402
from ucat_twin.control.laws.user import controllers, register_controller, unregister_controller  # noqa: E402

__all__ = ["REGISTRY", "register", "make_controller", "controller_options", "ControlLaw", "DEFAULT_DOFS",
           "law_step_kernel", "law_reset_kernel", "LAW_P_SIZE", "LAW_S_SIZE", "register_controller",
           "unregister_controller", "controllers"]
