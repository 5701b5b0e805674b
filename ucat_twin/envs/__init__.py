"""Gymnasium environments on the twin: ``ucat_twin/FinTrack-v0``, the paper's tracking task (one
lap of the ellipse, Eqs. 45-49) driven by an agent's body wrench or fin commands, with fin faults.

Importing this package registers the id (``gymnasium.make`` and ``gymnasium.make_vec`` then find
it; ``gymnasium.make("ucat_twin.envs:ucat_twin/FinTrack-v0")`` imports it first)::

    import gymnasium, ucat_twin.envs
    env = gymnasium.make("ucat_twin/FinTrack-v0")                  # FinTrackEnv
    envs = gymnasium.make_vec("ucat_twin/FinTrack-v0", num_envs=64)  # FinTrackVecEnv: one Engine batch

Needs the optional extra ``gym`` (``pip install ucat-twin[gym]``). The observation, action,
reward, termination and fault distribution are defined in :mod:`ucat_twin.envs.core`.
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError as err:  # pragma: no cover - the extra is installed in CI
    raise ImportError(f"ucat_twin.envs needs gymnasium: pip install 'ucat-twin[gym]' ({err})") from err

from ucat_twin.envs.fintrack import FinTrackEnv
from ucat_twin.envs.vector import FinTrackVecEnv

ENV_ID = "ucat_twin/FinTrack-v0"
"""The registered id of :class:`FinTrackEnv` (vector entry point :class:`FinTrackVecEnv`)."""

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="ucat_twin.envs.fintrack:FinTrackEnv",
                       vector_entry_point="ucat_twin.envs.vector:FinTrackVecEnv")

__all__ = ["ENV_ID", "FinTrackEnv", "FinTrackVecEnv"]
