"""FinTrackVecEnv: N sims of the tracking task as one ``gymnasium.vector.VectorEnv`` on one Engine
batch (definitions: ucat_twin.envs.core). Sub-env i equals FinTrackEnv reset with the same seed,
bit for bit; autoreset follows Gymnasium 1.x's NEXT_STEP mode (as SyncVectorEnv's default): the
step after a sub-env's episode ended resets it (its action is ignored) and returns its first
observation with reward 0, terminated and truncated False."""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from ucat_twin.core.errors import ConfigError
from ucat_twin.envs.core import OBS_SIZE, TrackBatch, check_seed
from ucat_twin.envs.fintrack import check_actions


class FinTrackVecEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` sims of :class:`~ucat_twin.envs.fintrack.FinTrackEnv` (the same keyword
    arguments, no rendering) stepped together: per step one compiled command stage, one MuJoCo
    batch step and one compiled post/observe stage over all sims."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, scenario="nominal_pid", *, action_type: str = "wrench",
                 fault_tolerant: bool = True, fault_distribution: str | None = None, episode_s: float | None = None,
                 render_mode: str | None = None):
        if render_mode is not None:
            raise ConfigError(f"render_mode = {render_mode!r} is invalid for the vector env; allowed: None "
                              "(render one sub-env with FinTrackEnv)")
        self.core = TrackBatch(num_envs, scenario, action_type=action_type, fault_tolerant=fault_tolerant,
                               fault_distribution=fault_distribution, episode_s=episode_s)
        self.num_envs = self.core.n
        self.single_action_space = spaces.Box(-1.0, 1.0, (self.core.action_size,), dtype=np.float64)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (OBS_SIZE,), dtype=np.float64)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.render_mode = None
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._ready = False

    def _rng(self, i: int) -> np.random.Generator:
        if self._rngs[i] is None:
            self._rngs[i], _ = seeding.np_random(None)
        return self._rngs[i]

    def reset(self, *, seed=None, options: dict | None = None):
        """Reset every sub-env (``options["reset_mask"]``: only those); ``seed``: an int (sub-env i
        gets seed + i, as SyncVectorEnv), a list of N seeds or None; ``options["faults"]``: for all."""
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed) if isinstance(seed, (list, tuple)) else None
            if seeds is None or len(seeds) != n:
                raise ConfigError(f"seed = {seed!r} is invalid; allowed: None, an integer or a list of {n} seeds")
        for s in seeds:
            check_seed(s)
        opts = dict(options or {}) if options is None or isinstance(options, dict) else options
        if not isinstance(opts, dict):
            raise ConfigError(f"options = {options!r} is invalid; allowed: None or a dict")
        mask = opts.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(n, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_:
                raise ConfigError(f"options['reset_mask'] of shape {mask.shape} and dtype {mask.dtype} is invalid; "
                                  f"allowed: a bool array of shape ({n},)")
        self.core.draw(np.random.default_rng(0), opts)  # validates the options before any sub-env changes
        for i in np.flatnonzero(mask):
            i = int(i)
            if seeds[i] is not None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
            sc_seed, faults = self.core.draw(self._rng(i), opts)
            self.core.reset_sim(i, sc_seed, faults)
            self._autoreset[i] = False
        self._ready = True
        return self.core.obs.copy(), {}

    def step(self, actions):
        if not self._ready:
            raise gymnasium.error.ResetNeeded("step() called before reset(); call reset() first")
        core = self.core
        a = check_actions(actions, self.action_space.shape)
        again = np.flatnonzero(self._autoreset)
        for i in again:  # NEXT_STEP autoreset: these sub-envs start a new episode and are not stepped
            sc_seed, faults = core.draw(self._rng(int(i)), None)
            core.reset_sim(int(i), sc_seed, faults)
        if again.size:
            core.running[again] = False
        core.command_rows(a, slice(None))
        reward, terminated, truncated = core.step()
        if again.size:
            core.running[again] = True
            core.engine.active[again] = True
        self._autoreset = terminated | truncated
        if not core.running.any() and not self._autoreset.any():
            raise gymnasium.error.ResetNeeded("no sub-env is running; call reset()")
        return core.obs.copy(), reward, terminated, truncated, {}

    def metrics(self, i: int) -> dict:
        """Sub-env i's episode metrics so far (ucat_twin.sim.metrics: RMS per DOF, saturation, ...)."""
        return self.core.metrics(i)
