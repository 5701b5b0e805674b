"""FinTrackEnv: one sim of the tracking task as a ``gymnasium.Env`` (definitions: ucat_twin.envs.core)."""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces

from ucat_twin.core.errors import ConfigError
from ucat_twin.envs.core import OBS_SIZE, TrackBatch, check_seed

RENDER_MODES = ("rgb_array", "human")


def check_actions(action, shape: tuple[int, ...]) -> np.ndarray:
    """The action as a float64 array of ``shape``; NaN, inf or another shape raise a ConfigError
    naming the value (nothing reaches the engine or MuJoCo). Finite values outside [-1, 1] are
    clipped to the box."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"action {action!r} is invalid; allowed: numbers in [-1, 1], shape {shape}") from None
    if a.shape != shape:
        raise ConfigError(f"action of shape {a.shape} is invalid; allowed: shape {shape}, numbers in [-1, 1]")
    if not np.isfinite(a).all():
        bad = a[~np.isfinite(a)].flat[0]
        raise ConfigError(f"action value {bad} is invalid (at index {np.argwhere(~np.isfinite(a))[0].tolist()}); "
                          "allowed: finite numbers in [-1, 1]")
    return a


class FinTrackEnv(gymnasium.Env):
    """The paper's tracking task for one robot (ucat_twin.envs.core: observation, action, reward).

    Args:
        scenario: a Scenario, a shipped scenario's name (default "nominal_pid": one lap, ideal
            sensors; its controller section gives the DOFs, A_max, heading and allocation) or a file.
        action_type: "wrench" (normalised body wrench over the controlled DOFs, through the
            allocation) or "fins" (8 normalised amplitudes and zero-directions, no allocation).
        fault_tolerant: True: a fault is told to the controller, whose allocation switches to
            the fault-tolerant one (Table 2); False: only the robot's fin fails.
        fault_distribution: None (the scenario's faults or ``reset``'s options) or "single_dead".
        episode_s: episode length in s (truncation; default the scenario's duration).
        render_mode: None, "rgb_array" (the chase camera, ``width`` x ``height``) or "human"
            (MuJoCo's viewer; needs a display).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 100}

    def __init__(self, scenario="nominal_pid", *, action_type: str = "wrench", fault_tolerant: bool = True,
                 fault_distribution: str | None = None, episode_s: float | None = None,
                 render_mode: str | None = None, width: int = 640, height: int = 360):
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ConfigError(f"render_mode = {render_mode!r} is invalid; allowed: None, {', '.join(RENDER_MODES)}")
        self.core = TrackBatch(1, scenario, action_type=action_type, fault_tolerant=fault_tolerant,
                               fault_distribution=fault_distribution, episode_s=episode_s)
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        self.action_space = spaces.Box(-1.0, 1.0, (self.core.action_size,), dtype=np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, (OBS_SIZE,), dtype=np.float64)
        self._phase = "new"  # new | running | done
        self._renderer = self._camera = self._viewer = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode (seed: the episode's draws, see TrackBatch.draw; options: {"faults": [...]})."""
        check_seed(seed)
        super().reset(seed=seed)
        sc_seed, faults = self.core.draw(self.np_random, options)
        self.core.reset_sim(0, sc_seed, faults)
        self._phase = "running"
        self._camera = None
        return self.core.obs[0].copy(), {}

    def step(self, action):
        if self._phase == "new":
            raise gymnasium.error.ResetNeeded("step() called before reset(); call reset() first")
        if self._phase == "done":
            raise gymnasium.error.ResetNeeded("step() called after the episode ended (terminated or truncated); "
                                              "call reset() first")
        a = check_actions(action, self.action_space.shape)
        self.core.command_rows(a[None, :], slice(0, 1))
        r, term, trunc = self.core.step()
        if term[0] or trunc[0]:
            self._phase = "done"
        if self.render_mode == "human":
            self.render()
        return self.core.obs[0].copy(), float(r[0]), bool(term[0]), bool(trunc[0]), {}

    # -- the episode's figures ---------------------------------------------------------------
    def metrics(self) -> dict:
        """The episode's metrics so far (ucat_twin.sim.metrics: RMS per DOF, saturation, ...)."""
        return self.core.metrics(0)

    # -- rendering -----------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        import mujoco

        tw = self.core.engine.twins[0]
        if self.render_mode == "rgb_array":
            from ucat_twin.viz.camera import ChaseCamera

            if self._renderer is None:
                self._renderer = mujoco.Renderer(tw.model, self.height, self.width)
            if self._camera is None:
                self._camera = ChaseCamera(tw.model, tw.hull_body_id)
            cam = self._camera.update(tw.data, tw.t)
            self._renderer.update_scene(tw.data, camera=cam)
            return self._renderer.render().copy()
        if self._viewer is None:
            import mujoco.viewer

            from ucat_twin.viz.viewer import _check_display

            _check_display()
            self._viewer = mujoco.viewer.launch_passive(tw.model, tw.data)
        self._viewer.sync()
        return None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        super().close()
