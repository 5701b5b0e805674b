"""The project's exceptions. Each refines the built-in it specialises, and its message names
what was expected and what came (field, value, allowed values)."""

from __future__ import annotations


class UcatError(Exception):
    """Base class of every error ucat-twin raises on purpose.

    Example::

        >>> import ucat_twin
        >>> issubclass(ucat_twin.PhysicsError, ucat_twin.UcatError)
        True
    """


class ConfigError(UcatError, ValueError):
    """A parameter or argument with an impossible value (names the parameter, value, allowed).

    Example::

        >>> import ucat_twin
        >>> try:
        ...     ucat_twin.load_scenario("no_such_scenario")
        ... except ucat_twin.ConfigError as err:
        ...     print(str(err)[:40])
        scenario 'no_such_scenario': no such fil
    """


class ScenarioError(ConfigError):
    """A scenario file that cannot be loaded: names the file, the field, the value, what is allowed."""


class PhysicsError(UcatError, RuntimeError):
    """The simulation diverged (NaN, infinity, MuJoCo warning): names the simulated time and quantity.

    ``t``: s, the simulated time; ``quantity``: what diverged. A run that diverges stops and its
    RunResult carries the error.

    Example::

        >>> import ucat_twin
        >>> err = ucat_twin.PhysicsError("qvel is not finite at t = 3 s", t=3.0, quantity="qvel")
        >>> err.t, err.quantity
        (3.0, 'qvel')
    """

    def __init__(self, message: str, t: float | None = None, quantity: str | None = None):
        super().__init__(message)
        self.t = t
        self.quantity = quantity


class OutputError(UcatError, OSError):
    """An output that cannot be written because of the world (full disk, no permission, read-only
    file system): the message names the path and the cause; ``errno`` is the system's, ``path``
    the output's. The CLI exits 1 (a failure of the world, not of the input)."""
