"""The Gymnasium environments (ucat_twin.envs): Gymnasium's own checker, determinism, the vector
env equal to SyncVectorEnv of the single env bit for bit (autoreset and faults included), the
registration from a fresh interpreter, termination, faults, rendering and bad input."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from ucat_twin.core.errors import ConfigError  # noqa: E402
from ucat_twin.core.types import FaultSpec  # noqa: E402
from ucat_twin.envs import ENV_ID, FinTrackEnv, FinTrackVecEnv  # noqa: E402
from ucat_twin.envs.core import OBS_SIZE, wrench_scale  # noqa: E402
from ucat_twin.core.params import FinParams  # noqa: E402


@pytest.mark.parametrize("action_type", ["wrench", "fins"])
def test_check_env_passes(action_type):
    env = FinTrackEnv(action_type=action_type, episode_s=0.5, fault_distribution="single_dead")
    check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (OBS_SIZE,)
    assert env.action_space.shape == ((3,) if action_type == "wrench" else (8,))


def _episode(env, seed, n_steps, actions_seed=7, options=None):
    rng = np.random.default_rng(actions_seed)
    out = [env.reset(seed=seed, options=options)[0]]
    for _ in range(n_steps):
        obs, r, te, tr, _ = env.step(rng.uniform(-1, 1, env.action_space.shape))
        out.append(np.hstack([obs, r, te, tr]))
        if te or tr:
            break
    return np.array([np.hstack([out[0], 0.0, 0.0, 0.0])] + out[1:])


def test_the_same_seed_gives_the_same_episode_bit_for_bit():
    env = FinTrackEnv(fault_distribution="single_dead", episode_s=0.6)
    a = _episode(env, 11, 80)
    b = _episode(env, 11, 80)
    np.testing.assert_array_equal(a, b)
    assert a[-1, -1] == 1.0 and len(a) == 61  # truncated at the episode length, 60 ticks
    c = _episode(env, 12, 80)
    assert not np.array_equal(a, c)


def test_the_vector_env_equals_sync_vector_env_of_the_single_env_bit_for_bit():
    """Each sub-env of one Engine batch = FinTrackEnv with the same seed, across NEXT_STEP
    autoresets (two episodes and a half, each with its own fault drawn from the seed)."""
    n, kw = 5, dict(episode_s=0.25, fault_distribution="single_dead")
    vec = gymnasium.make_vec(ENV_ID, num_envs=n, **kw)
    assert isinstance(vec.unwrapped, FinTrackVecEnv)
    sync = gymnasium.vector.SyncVectorEnv([lambda: FinTrackEnv(**kw) for _ in range(n)])
    o1, _ = vec.reset(seed=100)
    o2, _ = sync.reset(seed=100)
    np.testing.assert_array_equal(o1, o2)
    faulted = set()
    rng = np.random.default_rng(0)
    for k in range(65):
        act = rng.uniform(-1, 1, (n, 3))
        r1 = vec.step(act)
        r2 = sync.step(act)
        for x, y in zip(r1[:4], r2[:4]):
            np.testing.assert_array_equal(x, y, err_msg=f"step {k}")
        faulted.update(np.flatnonzero(r1[0][:, 20:24].any(axis=1)).tolist())
    assert r1[3].sum() == 0 and k == 64  # 65 steps = 2 episodes of 25 + 2 resets + 13
    assert faulted  # some episodes drew a dead fin (the allocation's flags in the observation)


def test_make_and_make_vec_find_the_id_from_a_fresh_interpreter():
    code = ("import gymnasium\n"
            "env = gymnasium.make('ucat_twin.envs:ucat_twin/FinTrack-v0', episode_s=0.05)\n"
            "env.reset(seed=0); env.step(env.action_space.sample())\n"
            "import ucat_twin.envs\n"
            "v = gymnasium.make_vec('ucat_twin/FinTrack-v0', num_envs=3, episode_s=0.05)\n"
            "print(type(env.unwrapped).__name__, type(v).__name__, v.reset(seed=0)[0].shape)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["FinTrackEnv", "FinTrackVecEnv", "(3,", "24)"]


def test_faults_from_options_and_the_fault_tolerant_switch():
    for ft in (True, False):
        env = FinTrackEnv(fault_tolerant=ft, episode_s=1.0)
        obs, _ = env.reset(seed=0, options={"faults": [FaultSpec("FR", "dead"), {"fin": "RL", "time": 0.5}]})
        assert obs[20:24].tolist() == ([1.0, 0.0, 0.0, 0.0] if ft else [0.0] * 4)
        assert env.core.engine.twins[0].faults == {"FR": "dead"}
        for _ in range(50):
            obs, *_ = env.step(np.zeros(3))
        assert env.core.engine.twins[0].faults == {"FR": "dead", "RL": "dead"}
        assert obs[20:24].tolist() == ([1.0, 0.0, 1.0, 0.0] if ft else [0.0] * 4)
        obs, _ = env.reset(seed=0)  # a new episode: healthy again
        assert env.core.engine.twins[0].faults == {} and not obs[20:24].any()


def test_wrench_scale_is_the_largest_demand_per_dof_the_allocation_meets_unsaturated():
    from ucat_twin.control.allocation import allocate
    from ucat_twin.control.allocation.thrust import max_thrust, wrench_from_fins

    s = wrench_scale(FinParams())
    f = np.full(4, max_thrust())
    for dof in (0, 2, 5):
        tau = np.zeros(6)
        tau[dof] = s[dof] * 0.999
        assert not allocate(tau).saturated
        tau[dof] = s[dof] * 1.01
        assert allocate(tau).saturated
        # never more than four fins at full thrust could give along the DOF (Eq. 5)
        bound = sum(np.hypot(wrench_from_fins(f * (np.arange(4) == i), np.zeros(4))[dof],
                             wrench_from_fins(f * (np.arange(4) == i), np.full(4, np.pi / 2))[dof]) for i in range(4))
        assert 0.3 * bound < s[dof] <= bound * (1 + 1e-12)


def test_leaving_the_pool_terminates_and_a_step_after_it_needs_a_reset():
    env = FinTrackEnv(episode_s=60.0)
    env.reset(seed=0)
    for k in range(6000):
        obs, r, te, tr, _ = env.step(np.array([1.0, 0.0, 0.0]))  # full surge, no heave or yaw control
        if te or tr:
            break
    assert te and not tr
    x, y, z = env.core.engine.twins[0].true_state().eta[:3]
    assert not (-2.0 <= x <= 2.0 and -1.5 <= y <= 1.5 and 0.0 <= z <= 1.3)  # the pool grid and water column
    with pytest.raises(gymnasium.error.ResetNeeded, match="after the episode ended"):
        env.step(np.zeros(3))


def test_bad_input_is_refused_with_a_clear_error():
    env = FinTrackEnv(episode_s=0.1)
    with pytest.raises(gymnasium.error.ResetNeeded, match="before reset"):
        env.step(np.zeros(3))
    env.reset(seed=0)
    before = env.core.engine.CS.copy()
    for bad, msg in ((np.array([np.nan, 0, 0]), "action value nan is invalid"),
                     (np.array([0, np.inf, 0]), "action value inf is invalid"),
                     (np.zeros(4), r"action of shape \(4,\) is invalid; allowed: shape \(3,\)"),
                     ("fast", "invalid")):
        with pytest.raises(ConfigError, match=msg):
            env.step(bad)
    np.testing.assert_array_equal(env.core.engine.CS, before)  # nothing reached the engine
    with pytest.raises(ConfigError, match=r"options\[\"faults\"\]\[0\]: .*kind.*'broken'"):
        env.reset(options={"faults": [{"fin": "FR", "kind": "broken"}]})
    with pytest.raises(ConfigError, match="fin"):
        env.reset(options={"faults": [{"fin": "XX"}]})
    with pytest.raises(ConfigError, match="key 'when' is invalid; allowed: fin, kind, effectiveness, time"):
        env.reset(options={"faults": [{"fin": "FR", "when": 1.0}]})
    with pytest.raises(ConfigError, match="options key 'fault' is invalid; allowed: faults"):
        env.reset(options={"fault": []})
    with pytest.raises(ConfigError, match="num_envs = 0 is invalid; allowed: an integer >= 1"):
        gymnasium.make_vec(ENV_ID, num_envs=0)
    with pytest.raises(ConfigError, match="action_type = 'torque' is invalid; allowed: wrench, fins"):
        FinTrackEnv(action_type="torque")
    with pytest.raises(ConfigError, match="fault_distribution = 'all' is invalid"):
        FinTrackEnv(fault_distribution="all")
    vec = FinTrackVecEnv(2, episode_s=0.1)
    with pytest.raises(gymnasium.error.ResetNeeded, match="before reset"):
        vec.step(np.zeros((2, 3)))
    vec.reset(seed=0)
    with pytest.raises(ConfigError, match=r"action of shape \(3,\) is invalid; allowed: shape \(2, 3\)"):
        vec.step(np.zeros(3))
    with pytest.raises(ConfigError, match="action value nan"):
        vec.step(np.array([[0, 0, 0], [0, np.nan, 0]]))


def test_rgb_array_renders_the_chase_camera():
    import os

    if os.environ.get("MUJOCO_GL") not in ("egl", "osmesa"):
        pytest.skip("offscreen rendering needs MUJOCO_GL=egl (or osmesa) set before MuJoCo is imported")
    env = FinTrackEnv(render_mode="rgb_array", episode_s=0.1, width=160, height=96)
    env.reset(seed=0)
    env.step(np.zeros(3))
    frame = env.render()
    assert frame.shape == (96, 160, 3) and frame.dtype == np.uint8 and frame.std() > 1.0
    env.close()


def test_the_docs_ten_lines_step_the_env():
    """docs/gym.md's ten lines, run as written (the code block under "Ten lines")."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "gym.md").read_text()
    section = text.split("## Ten lines", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert len([ln for ln in code.splitlines() if ln.strip()]) <= 10
    scope: dict = {}
    exec(compile(code, "docs/gym.md", "exec"), scope)
    env = scope["env"]
    assert env.unwrapped.core.K[0] > 0 and np.isfinite(scope["obs"]).all()


def test_a_saturating_wrench_with_the_constrained_allocation_goes_through_its_lp():
    """The "constrained" allocation solves a saturated demand in Python (its LP): the env's
    command stage hands such a sim back and finishes it, and the run goes on with the LP's answer."""
    from ucat_twin.control.allocation import allocate
    from ucat_twin.control.controller import CS_PREV_ZERO
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario, scenario_from_dict

    d = load_scenario(SCENARIO_DIR / "nominal_pid.toml").to_dict()
    d["controller"]["allocation"] = "constrained"
    sc = scenario_from_dict(d, source="constrained", base_dir=SCENARIO_DIR)
    env = FinTrackEnv(sc, episode_s=0.2)
    env.reset(seed=0)
    ctrl = env.core.engine.controllers[0]
    for _ in range(20):
        prev = env.core.engine.CS[0, CS_PREV_ZERO:CS_PREV_ZERO + 4].copy()
        obs, r, te, tr, _ = env.step(np.ones(3))  # beyond what the fins give along surge, heave and yaw at once
        got = ctrl.info
        want = allocate(got.tau, None, method="constrained", previous_zero_direction=prev)
        assert got.allocation.saturated and want.saturated
        np.testing.assert_allclose(got.amplitude_cmd, want.amplitude, rtol=0, atol=1e-9)
    assert tr and np.isfinite(obs).all()
