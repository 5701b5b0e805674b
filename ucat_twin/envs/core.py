"""The batch behind both Gymnasium environments: N sims of one lockstep Engine, each with its own
episode tick, seed and faults, stepped by the split-tick kernels (ucat_twin.sim.engine:
observe_one, act_kernel, _post_one) with the command written into the compiled
external-action input (ucat_twin.control.controller.EXTERNAL_INPUT). Per env step the Python
here is NumPy over the whole batch and a few compiled calls; nothing runs per sim unless a sim
needs it (a reset, a fault due, a noise refill).

The environment's definition (stated here once; docs/gym.md quotes it):

Observation (OBS_SIZE = 24 float64, from the measurement and the guidance's reference of the
tick the action is for; angles in rad, body frame = Fossen's x forward, y starboard, z down):
  0-2   position error R(eta)^T (p_d - p), m (Eq. 2's rotation of the measured attitude)
  3     heading error wrap(psi_d - psi), rad
  4-5   roll phi, pitch theta, rad
  6-11  body velocities nu = [u, v, w, p, q, r], m/s and rad/s
  12-14 the reference's velocity in the body frame R^T p_d', m/s
  15    the reference's yaw rate psi_d', rad/s
  16-19 the filtered amplitudes the fins follow (A_f, Eq. 33), rad
  20-23 1.0 for each fin the allocation treats as failed (what the controller knows), else 0.0

Action (Box(-1, 1)): ``"wrench"``: one entry per controlled DOF of the scenario ([controller]
dofs; surge, heave and yaw by default), times wrench_scale: the largest demand along that DOF
alone that the nominal allocation meets with four healthy fins without saturating (Eqs. 5-32),
through the allocation (fault-tolerant per ``fault_tolerant``) and the filters;
``"fins"``: 8 entries, amplitudes A_i = (a_i + 1) / 2 A_max and zero-directions phi_i = pi a_{4+i},
bypassing the allocation.

Reward per step (REWARD): -( |p_d - p|^2 / (1 m^2) + wrap(psi_d - psi)^2 / (1 rad^2) ) - C_SAT s,
with the true pose after the step against the reference of the step (the pairing of the run
log's RMS), and s = 1 when the allocation saturated (scaled the demand down; in ``"fins"``
mode never, the action space is within the limits). Metres and radians weigh alike, as the
paper's RMS table reports each unweighted; C_SAT = 0.01 prices a saturated tick like a 0.1 m
error, above the paper's few centimetres of RMS, so a policy learns to ask what the fins can
give rather than lean on the allocation's scaling. Written down before any training.

Terminated: the sim diverged (the engine's PhysicsError) or left the pool (true x or y outside
the pool grid, z above the surface or below the floor; pool scenes only). Truncated: the
episode's length (default the scenario's duration: one lap).

Faults: ``reset(options={"faults": [...]})`` (FaultSpec, or dicts with fin, kind, effectiveness,
time); else the env's ``fault_distribution``: None (the scenario's own [[faults]]) or
"single_dead" (FAULT_DISTRIBUTIONS: each episode one of five cases with equal probability,
nominal or one of FR, RR, RL, FL dead from t = 0: the paper's five cases), drawn from the
episode's seed. ``fault_tolerant=False`` fails the twin's fin without telling the controller
(the nominal allocation stays; the agent must learn the fault).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ucat_twin.control.allocation import AO_SAT
from ucat_twin.control.controller import CS_FAULTY, CS_LAST_AMP, ST_LP, I_ALLOC, I_AMP_F, I_REF, I_ZERO_F
from ucat_twin.control.guidance import R_ETA_D, R_ETA_D_DOT
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.jit import njit
from ucat_twin.core.kinematics import jacobian_inverse_kernel, wrap_angle_float
from ucat_twin.core.params import DOF_NAMES, FIN_NAMES, FinParams, WaterParams
from ucat_twin.core.types import M_ETA, M_NU, FaultSpec
from ucat_twin.plant import kernels as pk
from ucat_twin.sim import engine as eg

OBS_SIZE = 24
ACTION_TYPES: tuple[str, ...] = ("wrench", "fins")
FAULT_DISTRIBUTIONS: tuple[str, ...] = ("single_dead",)
C_SAT = 0.01
"""The reward's price of one saturated tick (module docstring: REWARD)."""
REWARD = "-(|p_d - p|^2 / 1 m^2 + wrap(psi_d - psi)^2 / 1 rad^2) - 0.01 saturated"
SEED_SPAN = 2**31 - 1
_FAULT_KEYS = ("fin", "kind", "effectiveness", "time")


# ------------------------------------------------------------------------------------ kernels
@njit
def observation_kernel(active, MEAS, INFO, CS, obs):
    """OBS rows (module docstring) of the active sims from their measurement and reference."""
    j = np.empty(36)
    for i in range(active.shape[0]):
        if not active[i]:
            continue
        m, info, o = MEAS[i], INFO[i], obs[i]
        phi, theta, psi = m[M_ETA + 3], m[M_ETA + 4], m[M_ETA + 5]
        jacobian_inverse_kernel(math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi),
                                math.sin(psi), j, 0)
        for r in range(3):
            e, v = 0.0, 0.0
            for c in range(3):
                e += j[6 * r + c] * (info[I_REF + R_ETA_D + c] - m[M_ETA + c])
                v += j[6 * r + c] * info[I_REF + R_ETA_D_DOT + c]
            o[r] = e
            o[12 + r] = v
        o[3] = wrap_angle_float(info[I_REF + R_ETA_D + 5] - psi)
        o[4], o[5] = phi, theta
        for c in range(6):
            o[6 + c] = m[M_NU + c]
        o[15] = info[I_REF + R_ETA_D_DOT + 5]
        for f in range(4):
            o[16 + f] = CS[i, CS_LAST_AMP + f]
            o[20 + f] = CS[i, CS_FAULTY + f]


@njit
def reward_kernel(active, PS, INFO, c_sat, bounds, reward, out_of_pool):
    """The step's reward (module docstring) from the true pose after the step and the step's
    reference; out_of_pool[i] = 1 when the true position left bounds (x_lo, x_hi, y_lo, y_hi,
    z_lo, z_hi; NED)."""
    for i in range(active.shape[0]):
        if not active[i]:
            continue
        ps, info = PS[i], INFO[i]
        cost = 0.0
        for c in range(3):
            d = info[I_REF + R_ETA_D + c] - ps[pk.PS_ETA + c]
            cost += d * d
        e = wrap_angle_float(info[I_REF + R_ETA_D + 5] - ps[pk.PS_ETA + 5])
        reward[i] = -(cost + e * e) - c_sat * info[I_ALLOC + AO_SAT]
        x, y, z = ps[pk.PS_ETA], ps[pk.PS_ETA + 1], ps[pk.PS_ETA + 2]
        out_of_pool[i] = not (bounds[0] <= x <= bounds[1] and bounds[2] <= y <= bounds[3] and bounds[4] <= z <= bounds[5])


@njit
def post_kernel(K, T, active, status, PP, PS, CS, INFO, FC, ACC, LOG, log_every, qpos, qvel, mocap, warn, warn0, row, SS):
    """The engine's post stage of tick K[i] for every active sim, then K[i] += 1; status[i] = E_*."""
    n = 0
    for i in range(active.shape[0]):
        if active[i]:
            status[i] = eg._post_one(i, K[i], T, PP, PS, CS, INFO, FC, ACC, LOG, log_every, qpos, qvel, mocap, warn,
                                     warn0, row, SS)
            K[i] += 1
            if status[i] != eg.E_OK:
                n += 1
    return n


@njit
def observe_kernel(K, T, active, status, MT, SP, SS, ZB, PS, CP, CS, MEAS, INFO):
    """The observe stage (sensors, guidance) of tick K[i] for every active sim; status[i] = E_*."""
    n = 0
    for i in range(active.shape[0]):
        if active[i]:
            status[i] = eg.observe_one(i, K[i], T, MT, SP, SS, ZB, PS, CP, CS, MEAS, INFO)
            if status[i] != eg.E_OK:
                n += 1
    return n


# ------------------------------------------------------------------------------------ helpers
def resolve_scenario(scenario):
    """A Scenario from a Scenario, a shipped scenario's name or a file path."""
    from ucat_twin.sim.scenario import SCENARIO_DIR, Scenario, load_scenario

    if isinstance(scenario, Scenario):
        return scenario
    if not isinstance(scenario, (str, Path)):
        raise ConfigError(f"scenario = {scenario!r} is invalid; allowed: a Scenario, a shipped scenario's name or a file")
    p = Path(scenario)
    if p.suffix == ".toml" or p.exists():
        return load_scenario(p)
    shipped = sorted(f.stem for f in SCENARIO_DIR.glob("*.toml"))
    if str(scenario) not in shipped:
        raise ConfigError(f"scenario = {scenario!r} is invalid; allowed: a file or one of {', '.join(shipped)}")
    return load_scenario(SCENARIO_DIR / f"{scenario}.toml")


def wrench_scale(fin: FinParams, method: str = "heaviside", water: WaterParams = WaterParams()) -> np.ndarray:
    """(6,) N, N m: per DOF the largest demand along it alone that the nominal allocation
    (``method``, Eqs. 5-32) meets without saturating: a demand beyond it is scaled down by the
    common factor (Eq. 32's saturation), so the limit is demand x scale for any larger demand."""
    from ucat_twin.control.allocation import allocate

    big = 1.0e4
    out = np.zeros(6)
    for d in range(6):
        tau = np.zeros(6)
        tau[d] = big
        out[d] = big * allocate(tau, None, method=method, fin=fin, water=water).scale
    return out


def parse_faults(faults, episode_s: float) -> list[tuple[FaultSpec, float]]:
    """[(FaultSpec, time s)] of ``options["faults"]``: FaultSpecs (time 0) or dicts (fin, kind,
    effectiveness, time). A bad entry raises a ConfigError naming it."""
    if isinstance(faults, (str, bytes, dict)) or not hasattr(faults, "__iter__"):
        raise ConfigError(f'options["faults"] = {faults!r} is invalid; allowed: a list of FaultSpec or dicts')
    out = []
    for n, f in enumerate(faults):
        where = f'options["faults"][{n}]'
        if isinstance(f, FaultSpec):
            out.append((f, 0.0))
            continue
        if not isinstance(f, dict):
            raise ConfigError(f"{where} = {f!r} is invalid; allowed: a FaultSpec or a dict with keys {', '.join(_FAULT_KEYS)}")
        unknown = sorted(set(f) - set(_FAULT_KEYS))
        if unknown:
            raise ConfigError(f"{where} key {unknown[0]!r} is invalid; allowed: {', '.join(_FAULT_KEYS)}")
        if "fin" not in f:
            raise ConfigError(f"{where} has no 'fin'; allowed fins: {', '.join(FIN_NAMES)}")
        try:
            spec = FaultSpec(fin=f["fin"], kind=f.get("kind", "dead"), effectiveness=f.get("effectiveness"))
        except ConfigError as err:
            raise ConfigError(f"{where}: {err}") from None
        t = f.get("time", 0.0)
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not (0.0 <= float(t) < episode_s):
            raise ConfigError(f"{where} time = {t!r} is invalid; allowed: a time in s in [0, {episode_s})")
        out.append((spec, float(t)))
    return out


def check_seed(seed):
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
        raise ConfigError(f"seed = {seed!r} is invalid; allowed: None or an integer >= 0")


class TrackBatch:
    """N sims of the tracking task on one Engine (module docstring). ``reset_sim`` starts one
    episode; ``act``, ``step_physics`` and ``finish`` make one env step of every running sim."""

    def __init__(self, n: int, scenario="nominal_pid", *, action_type: str = "wrench", fault_tolerant: bool = True,
                 fault_distribution: str | None = None, episode_s: float | None = None, nthread: int = 1):
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ConfigError(f"num_envs = {n!r} is invalid; allowed: an integer >= 1")
        if action_type not in ACTION_TYPES:
            raise ConfigError(f"action_type = {action_type!r} is invalid; allowed: {', '.join(ACTION_TYPES)}")
        if fault_distribution is not None and fault_distribution not in FAULT_DISTRIBUTIONS:
            raise ConfigError(f"fault_distribution = {fault_distribution!r} is invalid; allowed: None, "
                              f"{', '.join(FAULT_DISTRIBUTIONS)}")
        if not isinstance(fault_tolerant, bool):
            raise ConfigError(f"fault_tolerant = {fault_tolerant!r} is invalid; allowed: True or False")
        sc = resolve_scenario(scenario)
        self.base = sc
        self.T = float(sc.sim.control_period)
        if episode_s is None:
            episode_s = float(sc.duration)
        if isinstance(episode_s, bool) or not isinstance(episode_s, (int, float)) or not (
                math.isfinite(episode_s) and episode_s >= self.T):
            raise ConfigError(f"episode_s = {episode_s!r} is invalid; allowed: a time in s >= the control period {self.T}")
        self.episode_s = float(episode_s)
        self.episode_ticks = int(round(self.episode_s / self.T))
        self.n = int(n)
        self.action_type = action_type
        self.fault_tolerant = fault_tolerant
        self.fault_distribution = fault_distribution
        self.default_faults = [(f.spec, float(f.time)) for f in sc.faults if f.time < self.episode_s]
        dofs = tuple(sc.controller.dofs)
        self.dofs = np.array([DOF_NAMES.index(d) for d in dofs])
        fin = dataclasses.replace(FinParams(), a_max=sc.controller.a_max)
        self.a_max = float(fin.a_max)
        self.scale = wrench_scale(fin, sc.controller.allocation)[self.dofs]
        self.action_size = len(dofs) if action_type == "wrench" else 8
        self.pool = sc.scene.kind == "pool"
        w = WaterParams()
        inf = math.inf
        self.bounds = (np.array([-w.pool_x / 2, w.pool_x / 2, -w.pool_y / 2, w.pool_y / 2, 0.0, w.depth]) if self.pool
                       else np.array([-inf, inf, -inf, inf, -inf, inf]))
        self.engine = eg.Engine([self._scenario(0)] * self.n, log="none", nthread=1)
        e = self.engine
        e.active[:] = False
        self.K = np.zeros(self.n, dtype=np.int64)
        self.running = np.zeros(self.n, dtype=bool)
        self.status = np.zeros(self.n, dtype=np.int64)
        self.obs = np.zeros((self.n, OBS_SIZE))
        self.reward = np.zeros(self.n)
        self.out = np.zeros(self.n, dtype=np.bool_)
        self.cmd = np.zeros((self.n, 8))
        self._pending: list[list[tuple[int, FaultSpec]]] = [[] for _ in range(self.n)]
        self._next_fault = np.full(self.n, np.iinfo(np.int64).max, dtype=np.int64)
        self.errors: list = [None] * self.n

    def _scenario(self, seed: int):
        return dataclasses.replace(self.base, seed=int(seed), faults=(), duration=max(self.base.duration, self.episode_s))

    # -- episodes ------------------------------------------------------------------------------
    def draw(self, rng: np.random.Generator, options) -> tuple[int, list[tuple[FaultSpec, float]]]:
        """The episode's scenario seed and faults, drawn from ``rng`` in a fixed order (the seed
        first, then the fault case), whatever the options say, so episodes are reproducible."""
        sc_seed = int(rng.integers(0, SEED_SPAN))
        case = int(rng.integers(0, 5)) if self.fault_distribution == "single_dead" else -1
        if options is not None and not isinstance(options, dict):
            raise ConfigError(f"options = {options!r} is invalid; allowed: None or a dict")
        options = options or {}
        unknown = sorted(set(options) - {"faults"})
        if unknown:
            raise ConfigError(f"options key {unknown[0]!r} is invalid; allowed: faults")
        if "faults" in options:
            return sc_seed, parse_faults(options["faults"], self.episode_s)
        if self.fault_distribution == "single_dead":
            return sc_seed, ([] if case == 0 else [(FaultSpec(fin=FIN_NAMES[case - 1], kind="dead"), 0.0)])
        return sc_seed, list(self.default_faults)

    def reset_sim(self, i: int, sc_seed: int, faults) -> None:
        """Start sim i's episode: a fresh twin and controller, faults due at t = 0 applied, the
        observation of tick 0 in obs[i]."""
        e = self.engine
        e.restart(i, self._scenario(sc_seed))
        e.set_command_mode(self.action_type, [i])
        self.K[i] = 0
        self.errors[i] = None
        self._pending[i] = sorted(((eg._due_tick(t, self.T), s) for s, t in faults), key=lambda p: p[0])
        self._apply_faults(i, 0)
        self.running[i] = True
        e.active[i] = True
        self._observe(np.arange(i, i + 1))

    def _apply_faults(self, i: int, k: int) -> None:
        e = self.engine
        while self._pending[i] and self._pending[i][0][0] <= k:
            _, spec = self._pending[i].pop(0)
            if self.fault_tolerant:
                e.fail(i, spec, k)  # the controller first (it may refuse: FaultRefused), then the twin
            else:
                e.twins[i].inject_fault(spec)
                e._fault_codes(i)
        self._next_fault[i] = self._pending[i][0][0] if self._pending[i] else np.iinfo(np.int64).max

    def _observe(self, idx=None) -> None:
        """The observe stage of the running sims (or sims idx) and their observation rows."""
        e = self.engine
        if idx is None:
            mask = self.running
        elif isinstance(idx, np.ndarray) and idx.dtype == np.bool_:
            mask = idx
        else:
            mask = np.zeros(self.n, dtype=bool)
            mask[idx] = True
        if observe_kernel(self.K, self.T, mask, self.status, e.MT, e.SP, e.SS, e.ZB, e.PS, e.CP, e.CS, e.MEAS, e.INFO):
            for i in np.flatnonzero(mask & (self.status != eg.E_OK)):
                self._observe_slow(int(i))
        observation_kernel(mask, e.MEAS, e.INFO, e.CS, self.obs)

    def _observe_slow(self, i: int) -> None:
        e = self.engine
        st = int(self.status[i])
        while st in eg.SENSOR_REQUESTS:
            e.serve_sensors(i, int(self.K[i]), st)
            st = int(eg.observe_one(i, self.K[i], self.T, e.MT, e.SP, e.SS, e.ZB, e.PS, e.CP, e.CS, e.MEAS, e.INFO))
        if st >= eg.E_HOOK:
            e.controllers[i].finish_step(st - eg.E_HOOK, float(self.K[i] * self.T), e.MEAS[i])  # raises its ConfigError
        self.status[i] = eg.E_OK

    # -- one env step ----------------------------------------------------------------------------
    def command_rows(self, actions: np.ndarray, rows) -> None:
        """Write the normalised actions (len(rows), action_size) of sims ``rows`` into the buffer."""
        e = self.engine
        a = np.clip(actions, -1.0, 1.0)
        if self.action_type == "wrench":
            tau = np.zeros((a.shape[0], 6))
            tau[:, self.dofs] = a * self.scale
            e.CS[rows, eg.CS_EXT:eg.CS_EXT + 6] = tau
        else:
            e.CS[rows, eg.CS_EXT:eg.CS_EXT + 4] = (a[:, :4] + 1.0) * (0.5 * self.a_max)
            e.CS[rows, eg.CS_EXT + 4:eg.CS_EXT + 8] = a[:, 4:] * math.pi

    def step(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One control tick of every running sim with the commands already in the buffer; returns
        (reward, terminated, truncated) for all N (zeros for sims not running)."""
        e = self.engine
        run = self.running
        was = run.copy()
        lane = e.lanes[0]
        if eg.act_kernel(self.K, run, self.status, e.PP, e.PS, e.CP, e.CS, e.INFO, lane.act, lane.ctrl, lane.xfrc):
            for i in np.flatnonzero(run & (self.status != eg.E_OK)):
                i = int(i)
                st = int(self.status[i]) - eg.E_HOOK
                e.controllers[i].finish_step(st, float(self.K[i] * self.T), e.MEAS[i])  # the LP of "constrained"
                pk.plant_pre_kernel(e.PP[i], e.PS[i], self.K[i], e.INFO[i, I_AMP_F:I_AMP_F + 4],
                                    e.INFO[i, I_ZERO_F:I_ZERO_F + 4], lane.act[i], lane.ctrl[i], lane.xfrc[i])
                self.status[i] = eg.E_OK
        if not run.any():  # (an empty index list would step every sim of the batch)
            pass
        elif lane.batch is not None:
            lane.batch.step(None if run.all() else np.flatnonzero(run), nstep=e.nsub)
        else:
            import mujoco

            tw = e.twins[0]
            mujoco.mj_step(tw.model, tw.data, nstep=e.nsub)
        n_div = post_kernel(self.K, self.T, run, self.status, e.PP, e.PS, e.CS, e.INFO, e.FC, e.ACC, e.LOG, 0,
                            lane.qpos, lane.qvel, lane.mocap, lane.warn, lane.warn0, lane.row, e.SS)
        self.reward[:] = 0.0
        reward_kernel(run, e.PS, e.INFO, C_SAT, self.bounds, self.reward, self.out)
        terminated = run & self.out
        if n_div:
            for i in np.flatnonzero(run & (self.status == eg.E_DIVERGED)):
                e._diverged(int(i), int(self.K[i]) - 1, lane)
                self.errors[int(i)] = e.errors[int(i)]
                terminated[i] = True
        truncated = run & ~terminated & (self.K >= self.episode_ticks)
        done = terminated | truncated
        if done.any():
            run &= ~done
            e.active[:] = run
        if (self._next_fault <= self.K).any():
            for i in np.flatnonzero(run & (self._next_fault <= self.K)):
                self._apply_faults(int(i), int(self.K[i]))
        self._observe(was)  # a finished episode's final observation too
        return self.reward.copy(), terminated, truncated

    def metrics(self, i: int) -> dict:
        """Sim i's episode metrics so far (ucat_twin.sim.metrics: RMS per DOF, saturation, ...)."""
        from ucat_twin.sim.metrics import metrics_from_acc

        return metrics_from_acc(self.engine.ACC[i], self.engine.scenarios[i], error=self.errors[i], ticks=int(self.K[i]))
