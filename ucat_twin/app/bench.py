"""``ucat-twin bench``: the twin measured against its physics floor (issues 6 and 10).

Prints, with the machine it ran on, figures each measured in its own fresh process (so no
figure inherits another's CPU pin, patched functions, memory, GL context or Mesa threads); the
one-core figures pinned to one CPU where the OS allows, the both-core and render figures
unpinned. Every ratio is measured within this one run and printed beside its target:

1. the physics floor: bare ``mj_step`` throughput of the twin's own model at its timestep, one
   core: one Python call per step, ``nstep`` steps per call as a tick steps it, and a compiled
   loop calling MuJoCo's C ``mj_step`` with no Python at all (as the engine's physics runs):
   that last one is *the floor*. On a machine shared with other work the floor's wall-clock rate
   moves with the load, so every one-core figure below measures the floor again in its own
   process, just before and just after itself (:func:`local_floor`), and divides by that: wall
   rate by wall rate, CPU rate by CPU rate (the CPU clock is not slowed by other processes);
2. one run: ``Simulation(nominal_smc).run()`` with the full log, kernels compiled and cached
   before timing, in simulated seconds per wall second and as a fraction of the floor (target
   >= 0.8), split into physics (the same run's own ``mj_step`` calls, timed one tick at a time:
   the tick-by-tick path steps the same states bit for bit, which the bench checks) and the rest
   (kernels and engine); and the tick-by-tick path itself (the render path) with its stages;
3. lockstep: an :class:`~ucat_twin.sim.engine.Engine` of N different scenarios (the pool
   scenarios that share the nominal model, cycled, each sim with its own seed, mid-run faults
   moved inside the short run) with ``log="none"``, N = 1, 16, 64, 256, 1024: simulated seconds
   per wall second over all sims as a fraction of the one-core floor, on one thread pinned to
   one core (target >= 0.85 at N >= 64) and with ``nthread=2`` unpinned (target >= 1.7);
3b. the tuner (``ucat-twin tune``): one generation of the tuner, a population of nominal laps
   with gains drawn from the tuning box (seeded), evaluated as the tuner does (one lockstep batch,
   ucat_twin.app.tune.evaluate, one thread pinned to one core): nominal laps per wall second and
   simulated seconds per wall second as a fraction of the floor measured around it;
4. render throughput through EGL at 640 x 360 and 960 x 540 (frames per second, render only and
   render + H.264 encode; the simulation advanced by ``Simulation.tick`` between frames, as
   ``render`` does), today's renderer against the one before the frame-cost work (RENDER_VARIANTS), the CPU
   per frame of physics, rendering and encoding, the main job's wall time estimated from it
   (target <= 8 min), and optionally the whole ten-scenario main job measured;
5. memory: the peak resident set size of an Engine of 1,000 sims built and stepped a few ticks,
   minus its process's baseline, per 1,000 sims; and the largest measurement process.
6. start-up (:func:`startup_figure`);
7. a user's Python controller (:func:`user_controller_figure`): CPU per control tick of a lap
   with the built-in SMC and with Python laws registered by ``register_controller`` (the same SMC
   as a Python law, a NumPy PD, constant fin commands), as fractions of the built-in lap's speed;
8. the onboard camera (:func:`camera_figure`): CPU and wall time per 10 Hz frame of physics,
   rendering, marker detection and pose, and the camera lap in simulated s per wall s;
9. the camera in the loop (:func:`camera_lap_figure`): a nominal lap with the camera's fixes
   and the estimator in the loop, simulated s per wall s, split into rendering, detection, the rest.

Figures are ratios measured within one run; absolute times drift from run to run on a shared
machine. Nothing here is asserted by a test.
"""

from __future__ import annotations

import copy
import gc
import io
import os
import platform
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ucat_twin.core.jit import njit

LOCKSTEP_N = (1, 16, 64, 256, 1024)
"""Batch sizes of the lockstep figures (``--quick``: QUICK_LOCKSTEP_N)."""
QUICK_LOCKSTEP_N = (1, 64)
LOCKSTEP_SIM_S = {False: (2048.0, 2.0, 240.0), True: (64.0, 1.0, 20.0)}
"""(simulated seconds over all sims, shortest and longest run in s) per lockstep figure, full
and quick: each sim runs clip(total / N, shortest, longest) seconds."""
MEMORY_SIMS = {False: 1000, True: 250}
"""Sims in the memory figure (full, quick); reported per 1,000 sims."""
MEMORY_TICKS = 50
"""Ticks the memory figure's engine is stepped after it is built."""
TUNE_FIGURE = {False: (36, None), True: (12, 10.0)}
"""(population, lap duration in s: None for the whole lap) of the tuner figure, full and quick."""
TARGETS = {"run": 0.8, "lockstep_1": 0.85, "lockstep_1_from_n": 64, "lockstep_2": 1.7, "main_job_min": 8.0}
"""The benchmark's targets, printed beside the figures (never asserted)."""


def _pin_one_core() -> str:
    try:
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[-1]})
        return f"pinned to CPU {cpus[-1]} of {len(cpus)}"
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return "not pinned (no sched_setaffinity)"


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def machine_description() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import mujoco
    import numba

    return (f"{cpu}; {os.cpu_count()} cores; Python {platform.python_version()}; "
            f"MuJoCo {mujoco.__version__}; numpy {np.__version__}; numba {numba.__version__}")


def _scenario(name: str = "nominal_smc", duration: float | None = None):
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

    sc = load_scenario(SCENARIO_DIR / f"{name}.toml")
    return sc.with_overrides(duration=duration) if duration is not None else sc


def _short_scenario(name: str, duration: float, seed: int | None = None):
    """Scenario ``name`` cut to ``duration`` s; a fault scheduled at or after the new end moves to
    the middle of the run (so a short run still has its mid-run fault); ``seed`` replaces its seed
    (:func:`ucat_twin.app.startup.shortened`)."""
    from ucat_twin.app.startup import shortened
    from ucat_twin.sim.scenario import SCENARIO_DIR

    return shortened(SCENARIO_DIR / f"{name}.toml", duration, seed=seed,
                     source=f"{name} (bench, {duration:g} s)")


def lockstep_pool(reference: str = "nominal_smc") -> list[str]:
    """The scenario files whose plant compiles to the same model as ``reference`` (one engine
    steps one model): the lockstep figures cycle through them."""
    from ucat_twin.sim.build import build_twin
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

    key = build_twin(_scenario(reference)).model_key
    names = []
    for path in sorted(SCENARIO_DIR.glob("*.toml")):
        if build_twin(load_scenario(path)).model_key == key:
            names.append(path.stem)
    return names


def lockstep_scenarios(n: int, duration: float, pool: list[str]) -> list:
    """N different scenarios: the pool cycled, sim i with seed i."""
    return [_short_scenario(pool[i % len(pool)], duration, seed=i) for i in range(n)]


@njit
def _c_step_loop(step, mp, dp, n):
    for _ in range(n):
        step(mp, dp)


def _best(samples: list[tuple], units: float) -> tuple[float, float]:
    """(wall, CPU) seconds per unit: the fastest of repeated samples of (wall s, CPU s, ...) each
    covering ``units`` (best of k, each clock on its own: on a shared machine a sample is only
    ever slowed down by others)."""
    return min(x[0] for x in samples) / units, min(x[1] for x in samples) / units


def _machine_busy_s() -> float:
    """CPU seconds every process on the machine has used since boot (Linux /proc/stat; 0 elsewhere)."""
    try:
        with open("/proc/stat") as fh:
            f = [int(x) for x in fh.readline().split()[1:]]
        busy = f[0] + f[1] + f[2] + sum(f[5:8])  # user nice system (irq softirq steal); not idle, iowait
        return busy / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):  # pragma: no cover - not Linux
        return 0.0


def _clocks() -> tuple[float, float, float]:
    return time.perf_counter(), time.process_time(), _machine_busy_s()


def _since(t: tuple[float, float, float]) -> tuple[float, float, float]:
    """(wall s, this process's CPU s, the CPU s every other process used) since ``t``."""
    wall, cpu = time.perf_counter() - t[0], time.process_time() - t[1]
    return wall, cpu, max(0.0, _machine_busy_s() - t[2] - cpu)


def _others(samples: list[tuple]) -> float:
    """CPUs other processes kept busy during the samples (their CPU s per wall s)."""
    return sum(x[2] for x in samples) / max(sum(x[0] for x in samples), 1e-9)


_FLOOR_TWIN = []


def _floor_twin():
    """A twin of the nominal model that has run one second under a nominal command (fins
    flapping): the state every floor is measured from."""
    if not _FLOOR_TWIN:
        from ucat_twin.core.types import FinCommand
        from ucat_twin.plant.twin import Twin

        twin = Twin()
        twin.command(FinCommand(np.full(4, 0.8), np.zeros(4)))
        for _ in range(100):
            twin.advance()
        _FLOOR_TWIN.append(twin)
    return _FLOOR_TWIN[0]


def local_floor(seconds: float = 0.3, reps: int = 3) -> tuple[float, float]:
    """(wall s, CPU s) per physics step of the floor, measured here and now: MuJoCo's C mj_step
    from a compiled loop (nstep calls from Python where the library cannot be found), the best
    of ``reps`` samples. A one-core figure measures it just before and just after itself, so that
    its ratio compares with the floor under the same load on a shared machine."""
    import mujoco

    from ucat_twin.plant.mjc import MJ_STEP, pointers

    twin = _floor_twin()
    m = twin.model
    got = []
    for _ in range(reps):
        d = copy.copy(twin.data)
        if MJ_STEP is not None:
            mp, dp = pointers(m, d)
            _c_step_loop(MJ_STEP, mp, dp, 10)
        steps = 0
        t = _clocks()
        while time.perf_counter() - t[0] < seconds / reps:
            if MJ_STEP is not None:
                _c_step_loop(MJ_STEP, mp, dp, 1000)
            else:  # pragma: no cover - a MuJoCo without its shared library in the package
                for _ in range(200):
                    mujoco.mj_step(m, d, nstep=5)
            steps += 1000
        w, c, _ = _since(t)
        got.append((w / steps, c / steps))
    return _best(got, 1.0)


def _with_local_floor(out: dict, before: tuple[float, float], after: tuple[float, float], dt: float) -> dict:
    """Add the floor measured around a figure (the mean of before and after, per step)."""
    wall, cpu = (before[0] + after[0]) / 2, (before[1] + after[1]) / 2
    out["local_floor_sim_s_per_wall_s"] = dt / wall
    out["local_floor_sim_s_per_cpu_s"] = dt / cpu
    out["local_floor_drift"] = max(before[0], after[0]) / min(before[0], after[0])
    return out


def measure_floor(seconds: float = 2.0, reps: int = 3) -> dict:
    """Bare mj_step throughput of the twin's model with the fins flapping (state taken from a
    twin that has run one second under a nominal command): one Python call per step, ``nstep``
    steps per call, and MuJoCo's C mj_step called from a compiled loop (no Python); each the best
    of ``reps`` samples, by wall time and by CPU time."""
    import mujoco

    from ucat_twin.plant.mjc import MJ_STEP, pointers

    twin = _floor_twin()
    m = twin.model
    n = twin.n_substeps
    dt = m.opt.timestep

    def sample(block, steps_per_block: int) -> tuple[float, float]:
        part = seconds / (3 * reps)
        got = []
        for _ in range(reps):
            d = copy.copy(twin.data)
            steps = 0
            t = _clocks()
            while time.perf_counter() - t[0] < part:
                block(d)
                steps += steps_per_block
            w, c, _ = _since(t)
            got.append((w / steps, c / steps))
        return _best(got, 1.0)

    def per_call(d):
        for _ in range(500):
            mujoco.mj_step(m, d)

    def per_nstep(d):
        for _ in range(100):
            mujoco.mj_step(m, d, nstep=n)

    variants = {"": sample(per_call, 500), "_nstep": sample(per_nstep, 100 * n)}
    if MJ_STEP is not None:
        def c_loop(d):
            _c_step_loop(MJ_STEP, *pointers(m, d), 1000)

        c_loop(copy.copy(twin.data))  # compiled (or loaded from the cache) before timing
        variants["_c"] = sample(c_loop, 1000)
    out = {"timestep_s": dt, "substeps_per_tick": n}
    for suffix, (wall, cpu) in variants.items():
        out[f"steps_per_s{suffix}"] = 1.0 / wall
        out[f"sim_s_per_wall_s{suffix}"] = dt / wall
        out[f"sim_s_per_cpu_s{suffix}"] = dt / cpu
    best = "_c" if "_c" in variants else "_nstep"  # the physics as the engine runs it: no Python per step
    out["floor_kind"] = best
    out["floor_sim_s_per_wall_s"] = out[f"sim_s_per_wall_s{best}"]
    out["floor_sim_s_per_cpu_s"] = out[f"sim_s_per_cpu_s{best}"]
    return out


class _Timed:
    """Wraps a function and accumulates its wall and CPU time."""

    def __init__(self, fn):
        self.fn = fn
        self.total = 0.0
        self.cpu = 0.0
        self.calls = 0

    def __call__(self, *a, **k):
        c0, t0 = time.process_time(), time.perf_counter()
        try:
            return self.fn(*a, **k)
        finally:
            self.total += time.perf_counter() - t0
            self.cpu += time.process_time() - c0
            self.calls += 1


def _warm_up(pool: list[str] | None = None) -> None:
    """Load every engine kernel (compiled, or from numba's cache) before anything is timed: a
    batch of one run compiled and tick by tick, and a batch of two."""
    from ucat_twin.sim.engine import Engine
    from ucat_twin.sim.loop import Simulation

    names = pool or ["nominal_smc", "fr_smc"]
    sim = Simulation(_short_scenario(names[0], 0.5))
    sim.run()
    sim = Simulation(_short_scenario(names[0], 0.1))
    while not sim.done:
        sim.tick()
    Engine([_short_scenario(nm, 0.2, seed=i) for i, nm in enumerate(names[:4])], log="none").run()


def measure_run(duration: float | None = None, name: str = "nominal_smc", reps: int = 3) -> dict:
    """One run, ``Simulation(scenario).run()`` with the full log (the batch of one, compiled
    between events), timed after a warm-up (best of ``reps``); then the same run tick by tick
    (the render path) with its stages timed: the pre kernel, mj_step, the post kernel, and the
    Python around them (the fastest of ``reps``). The two paths step the same states (checked:
    the logs and running metrics are compared bit for bit), so the tick path's mj_step time is the
    compiled run's physics (plus the Python call of each mj_step: an upper bound). The split is
    in CPU time (this process's clock, which other processes on the core do not slow down)."""
    import mujoco

    import ucat_twin.sim.engine as engine_module
    from ucat_twin.sim.loop import Simulation

    _warm_up()
    sc = _scenario(name, duration)
    samples, ref = [], None
    before = local_floor()
    for _ in range(reps):
        sim = Simulation(sc, log="full")
        t = _clocks()
        result = sim.run()
        samples.append(_since(t))
        ref = ref or sim
    after = local_floor()
    ticks = sim.tick_count
    wall, cpu = _best(samples, ticks)
    others = _others(samples)
    T = sim.control_period

    # the same run tick by tick, its stages timed
    best = None
    same = True
    for _ in range(reps):
        sim2 = Simulation(sc, log="full")
        pre, post = _Timed(engine_module.tick_pre_kernel), _Timed(engine_module.tick_post_kernel)
        step = _Timed(mujoco.mj_step)
        saved = engine_module.tick_pre_kernel, engine_module.tick_post_kernel, mujoco.mj_step
        engine_module.tick_pre_kernel, engine_module.tick_post_kernel, mujoco.mj_step = pre, post, step
        try:
            t = _clocks()
            while not sim2.done:
                sim2.tick()
            w2, c2, _ = _since(t)
        finally:
            engine_module.tick_pre_kernel, engine_module.tick_post_kernel, mujoco.mj_step = saved
        same = same and (sim2.tick_count == ticks and np.array_equal(ref.engine.LOG[0], sim2.engine.LOG[0])
                         and np.array_equal(ref.engine.ACC[0], sim2.engine.ACC[0]))
        if best is None or c2 < best[0]:  # the sample least disturbed by other processes
            best = (c2, w2, pre.cpu, step.cpu, post.cpu, step.calls)
    c2, w2, pre_s, step_s, post_s, calls = best
    us = 1e6 / ticks
    return _with_local_floor({
        "scenario": name,
        "simulated_s": ticks * T,
        "sim_s_per_wall_s": T / wall,
        "sim_s_per_cpu_s": T / cpu,
        "tick_us": 1e6 * wall,
        "tick_cpu_us": 1e6 * cpu,
        "complete": result.complete,
        "tick_path_us": w2 * us,
        "tick_path_cpu_us": c2 * us,
        "tick_path_sim_s_per_wall_s": ticks * T / w2,
        "tick_path_sim_s_per_cpu_s": ticks * T / c2,
        "pre_kernel_cpu_us": pre_s * us,
        "mj_step_cpu_us": step_s * us,
        "mj_step_calls_per_tick": calls / ticks,
        "post_kernel_cpu_us": post_s * us,
        "python_cpu_us": (c2 - pre_s - post_s - step_s) * us,
        "same_numbers": bool(same),
        "reps": reps,
        "others_cpus": others,
    }, before, after, float(sc.sim.timestep))


def measure_lockstep(n: int, duration: float, nthread: int = 1, pool: list[str] | None = None,
                     reps: int = 2) -> dict:
    """An Engine of ``n`` different scenarios (:func:`lockstep_scenarios`), ``log="none"``, run to
    the end after a warm-up, best of ``reps`` (each a new engine): build time, and simulated
    seconds per wall (and per CPU) second over all sims."""
    from ucat_twin.sim.engine import Engine

    pool = pool or lockstep_pool()
    _warm_up(pool)
    scs = lockstep_scenarios(n, duration, pool)
    samples, builds, floors = [], [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        eng = Engine(scs, log="none", nthread=nthread)
        builds.append(time.perf_counter() - t0)
        gc.collect()
        floors.append(local_floor())
        t = _clocks()
        eng.run()
        samples.append(_since(t))
        floors.append(local_floor())
        sim_ticks = float(eng.ticks_done.sum())
        diverged = sum(e is not None for e in eng.errors)
        del eng
        gc.collect()
    wall, cpu = _best(samples, sim_ticks)
    T = scs[0].sim.control_period
    best = min(range(reps), key=lambda k: samples[k][0])  # the floor around the fastest sample
    return _with_local_floor({"n": n, "nthread": nthread, "duration_s": duration, "cpus": _cpus(), "build_s": min(builds),
            "simulated_s": sim_ticks * T, "sim_s_per_wall_s": T / wall, "sim_s_per_cpu_s": T / cpu,
            "cpu_per_wall": cpu / wall, "us_per_sim_tick": 1e6 * wall,
            "diverged": diverged, "scenarios": len(set(s.name for s in scs)), "reps": reps,
            "others_cpus": _others(samples)},
        floors[2 * best], floors[2 * best + 1], float(scs[0].sim.timestep))


def measure_tune(controller: str = "smc", population: int = 36, duration: float | None = None, reps: int = 1,
                 seed: int = 0) -> dict:
    """One generation of ``ucat-twin tune``: ``population`` nominal laps of ``controller`` (cut to
    ``duration`` s if given) with gains drawn uniformly from the tuning box in log space (seeded),
    evaluated as the tuner does (:func:`ucat_twin.app.tune.evaluate`: one lockstep batch, one
    thread), after a warm-up, best of ``reps``: nominal laps (evaluations) per wall second, and
    simulated seconds per wall (and CPU) second against the floor measured just before and after."""
    from ucat_twin.app import tune
    from ucat_twin.sim.scenario import ONE_LAP

    sc = _scenario(tune.DEFAULT_SCENARIO[controller], duration)
    space = tune.GainSpace(controller)
    rng = np.random.default_rng(seed)
    gains = [space.gains(rng.uniform(-1.0, 1.0, space.size)) for _ in range(population)]
    tune.evaluate(sc.with_overrides(duration=0.2), controller, gains[:2])  # kernels loaded before timing
    samples, floors, diverged = [], [], 0
    for _ in range(reps):
        gc.collect()
        floors.append(local_floor())
        t = _clocks()
        ms = tune.evaluate(sc, controller, gains, threads=1)
        samples.append(_since(t))
        floors.append(local_floor())
        diverged = sum(not m.get("complete") for m in ms)
    sim_s = sum(float(m.get("duration_s") or 0.0) for m in ms)
    wall, cpu = min(x[0] for x in samples), min(x[1] for x in samples)
    best = min(range(reps), key=lambda k: samples[k][0])
    return _with_local_floor({"controller": controller, "population": population, "lap_s": float(sc.duration),
                              "simulated_s": sim_s, "laps_per_wall_s": population / wall,
                              "laps_per_cpu_s": population / cpu, "sim_s_per_wall_s": sim_s / wall,
                              "sim_s_per_cpu_s": sim_s / cpu, "full_laps_per_wall_s": sim_s / wall / ONE_LAP,
                              "diverged": diverged, "reps": reps,
                              "others_cpus": _others(samples)},
                             floors[2 * best], floors[2 * best + 1], float(sc.sim.timestep))


def _rss_mib() -> float:
    """This process's resident set size now (Linux /proc; else its peak)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):  # pragma: no cover - not Linux
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure_memory(n: int = 1000, ticks: int = MEMORY_TICKS, pool: list[str] | None = None,
                   batch_only: bool = False) -> dict:
    """Peak resident memory of an Engine of ``n`` sims (log="none", as a campaign runs them)
    built and stepped ``ticks`` ticks, minus this process's baseline (imports, kernels and a
    small engine run before, freed). ``batch_only``: MuJoCo's part alone, a bare
    ``mujoco.batch.Batch`` of ``n`` sims of the same model stepped as many ticks."""
    from ucat_twin.sim import runlog as rl
    from ucat_twin.sim.engine import Engine

    pool = pool or lockstep_pool()
    _warm_up(pool)
    scs = lockstep_scenarios(n, 5.0, pool)
    if batch_only:
        from mujoco.batch import Batch

        from ucat_twin.sim.build import build_twin

        tw = build_twin(scs[0])
        nsub, T = tw.n_substeps, tw.control_period
    gc.collect()
    base = _rss_mib()
    base_peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    if batch_only:
        b = Batch(tw.model, nsim=n, nthread=1)
        built = _rss_mib()
        for _ in range(ticks):
            b.step(None, nstep=nsub)
    else:
        eng = Engine(scs, log="none")
        built = _rss_mib()
        eng.run_until(ticks)
        T = eng.T
    stepped = _rss_mib()
    peak = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, stepped)
    return {"n": n, "ticks": ticks, "batch_only": batch_only, "baseline_mib": base, "baseline_peak_mib": base_peak,
            "built_mib": built - base, "stepped_mib": stepped - base,
            "peak_mib": peak - base, "per_1000_mib": (peak - base) * 1000.0 / n,
            "full_log_mib_per_sim_s_per_1000": rl.L_SIZE * 8 / T * 1000 / 2**20}


RENDER_VARIANTS = {
    # the renderer before the frame-cost work: MuJoCo's trilinear texture filter, the deck drawn,
    # the decorations made by two MuJoCo calls per geom, RGB frames converted to yuv420p by ffmpeg,
    # x264's own thread count (llvmpipe with one thread, as a render worker runs it); only the
    # caption's compiled blend (the same bytes) is today's
    "before": {"options": {"texture_filter": "linear_mip", "deck": True, "yuv": "ffmpeg", "encoder_threads": 0},
               "block_copy": False, "env": {"LP_NUM_THREADS": "1"}},
    # today's defaults, as a render worker runs them (LP_NUM_THREADS=1, see viz.pool)
    "after": {"options": {}, "block_copy": True, "env": {"LP_NUM_THREADS": "1"}},
}
"""The render set-ups bench compares, each measured in its own process."""

RENDER_STEPS = {
    "texture_filter": {"texture_filter": "linear_mip"},
    "deck": {"deck": True},
    "block_copy": {},
    "yuv": {"yuv": "ffmpeg"},
    "encoder_threads": {"encoder_threads": 0},
}
"""The frame-cost changes one by one: the options that set each back to before (block_copy: the
decorations made by MuJoCo calls, viz.geomblock); ``bench --render-cost`` measures today's renderer
with each undone."""
RENDER_STEP_LABELS = {
    "texture_filter": "floor texture in the nearest mipmap level (not trilinear)",
    "deck": "deck left out of the chase view",
    "block_copy": "decorations copied as kept geoms",
    "yuv": "yuv420p made in the render process (not by ffmpeg)",
    "encoder_threads": "x264 with one thread (not its own count)",
}


def measure_render(width: int, height: int, frames: int = 120, variant: str = "after",
                   undo: str | None = None) -> dict:
    """Frames per second of the renderer (EGL) on a nominal run: render only, and render +
    H.264 encode, the simulation advanced one frame period between frames (timed apart), with
    the CPU seconds per frame of each part (this process for physics and rendering, its ffmpeg
    child plus the writer's conversion to yuv420p in this process for the encoding). Call it in a fresh process: the GL backend and LP_NUM_THREADS are
    fixed when MuJoCo and Mesa load. ``undo``: one of RENDER_STEPS, today's renderer with that one
    change set back to before."""
    from ucat_twin.sim.loop import Simulation
    from ucat_twin.viz.frames import FrameRenderer
    from ucat_twin.viz.options import RenderOptions
    from ucat_twin.viz.video import open_writer

    warm = Simulation(_scenario("nominal_smc", duration=0.1))  # the kernels loaded before timing, as in a
    while not warm.done:                                       # render worker after its first scenario
        warm.tick()
    sim = Simulation(_scenario("nominal_smc", duration=frames / 30.0 + 1.0))
    options, block_copy = _variant_setup(variant, undo)
    opts = RenderOptions(width=width, height=height, fps=30, **options)
    fr = FrameRenderer(sim, opts)
    fr.block_copy = fr.block_copy and block_copy
    ticks_per_frame = max(1, int(round(1.0 / (30 * sim.control_period))))
    render_t = encode_t = physics_t = 0.0
    render_cpu = physics_cpu = convert_cpu = 0.0
    children0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    with tempfile.TemporaryDirectory() as tmp:
        writer = open_writer(Path(tmp) / "bench.mp4", fr.options)
        try:
            for _ in range(frames):
                c0, t0 = time.process_time(), time.perf_counter()
                for _ in range(ticks_per_frame):
                    sim.tick()
                    fr.observe(sim)
                c1, t1 = time.process_time(), time.perf_counter()
                frame = fr.render(sim)
                c2, t2 = time.process_time(), time.perf_counter()
                writer.append_data(frame)
                convert_cpu += time.process_time() - c2  # the writer's part in this process (yuv)
                encode_t += time.perf_counter() - t2
                render_t += t2 - t1
                physics_t += t1 - t0
                render_cpu += c2 - c1
                physics_cpu += c1 - c0
            t3 = time.perf_counter()
            writer.close()  # the encoder's tail: part of its time
            encode_t += time.perf_counter() - t3
        finally:
            writer.abort()
            fr.close()
    children1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    ffmpeg_cpu = (children1.ru_utime + children1.ru_stime) - (children0.ru_utime + children0.ru_stime)
    encode_cpu = ffmpeg_cpu + convert_cpu
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        cpus = os.cpu_count() or 1
    return {
        "size": f"{width}x{height}",
        "variant": variant,
        "cpus": cpus,
        "gl_renderer": fr.gl_renderer,
        "render_fps": frames / render_t,
        "render_encode_fps": frames / (render_t + encode_t),
        "ticks_per_frame": ticks_per_frame,
        "physics_cpu_ms_per_frame": 1e3 * physics_cpu / frames,
        "render_cpu_ms_per_frame": 1e3 * render_cpu / frames,
        "encode_cpu_ms_per_frame": 1e3 * encode_cpu / frames,
        "convert_cpu_ms_per_frame": 1e3 * convert_cpu / frames,
        "ffmpeg_cpu_ms_per_frame": 1e3 * ffmpeg_cpu / frames,
    }


def _variant_setup(variant: str, undo: str | None) -> tuple[dict, bool]:
    options = dict(RENDER_VARIANTS[variant]["options"])
    block_copy = RENDER_VARIANTS[variant]["block_copy"]
    if undo == "block_copy":
        block_copy = False
    elif undo is not None:
        options.update(RENDER_STEPS[undo])
    return options, block_copy


def measure_render_paired(width: int = 960, height: int = 540, frames: int = 150) -> dict:
    """The render set-ups of ``bench --render-cost`` measured side by side in this one process, on
    the same frames: "before", "after" and "after" with each of RENDER_STEPS undone, each with its
    own renderer (GL context) and its own ffmpeg; at every frame each set-up renders and encodes
    the same state (in an order rotated frame by frame), so load drifts hit all alike. CPU ms per
    frame of each: rendering (this process around ``render``), the writer's part here (yuv and the
    pipe) and its ffmpeg (reaped with its own CPU time); physics once (shared)."""
    from ucat_twin.sim.loop import Simulation
    from ucat_twin.viz.frames import FrameRenderer
    from ucat_twin.viz.options import RenderOptions
    from ucat_twin.viz.video import open_writer

    warm = Simulation(_scenario("nominal_smc", duration=0.1))
    while not warm.done:
        warm.tick()
    sim = Simulation(_scenario("nominal_smc", duration=frames / 30.0 + 1.0))
    names = ["before", "after"] + [f"undo:{k}" for k in RENDER_STEPS]
    setups = {}
    for name in names:
        options, block = _variant_setup("after" if name.startswith("undo:") else name,
                                        name[5:] if name.startswith("undo:") else None)
        fr = FrameRenderer(sim, RenderOptions(width=width, height=height, fps=30, **options))
        fr.block_copy = fr.block_copy and block
        setups[name] = fr
    ticks_per_frame = max(1, int(round(1.0 / (30 * sim.control_period))))
    cpu = {n: {"render": 0.0, "convert": 0.0} for n in names}
    physics = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        writers = {n: open_writer(Path(tmp) / f"{i}.mp4", setups[n].options) for i, n in enumerate(names)}
        try:
            for k in range(frames):
                c0 = time.process_time()
                for _ in range(ticks_per_frame):
                    sim.tick()
                    for fr in setups.values():
                        fr.observe(sim)
                physics += time.process_time() - c0
                for j in range(len(names)):
                    n = names[(j + k) % len(names)]
                    c1 = time.process_time()
                    frame = setups[n].render(sim)
                    c2 = time.process_time()
                    writers[n].append_data(frame)
                    c3 = time.process_time()
                    cpu[n]["render"] += c2 - c1
                    cpu[n]["convert"] += c3 - c2
            for n, w in writers.items():
                w.close()
                cpu[n]["ffmpeg"] = w.cpu_seconds if w.cpu_seconds is not None else float("nan")
        finally:
            for w in writers.values():
                w.abort()
            for fr in setups.values():
                fr.close()
    # physics: the ticks once per frame, shared by the set-ups (all their observe() calls included)
    out = {"frames": frames, "ticks_per_frame": ticks_per_frame, "gl_renderer": setups["after"].gl_renderer,
           "physics_cpu_ms_per_frame": 1e3 * physics / frames}
    out["setups"] = {n: {f"{k}_cpu_ms_per_frame": 1e3 * v / frames for k, v in c.items()} for n, c in cpu.items()}
    for c in out["setups"].values():
        c["encode_cpu_ms_per_frame"] = c["convert_cpu_ms_per_frame"] + c["ffmpeg_cpu_ms_per_frame"]
    return out


CAMERA_TARGET = 10.0
"""simulated s per wall s of a camera-in-the-loop lap on one core (the onboard camera's target)."""


def measure_camera(frames: int = 200, reps: int = 2) -> dict:
    """The onboard camera's cost per 10 Hz frame on the nominal lap, on one core: the physics of
    the frame's ten control ticks, the render of ``hull_camera`` (ucat_twin.plant.camera,
    default ``[sensors.camera]``), the marker detection and the pose solve, each timed apart (wall
    and CPU, best of ``reps`` passes of ``frames`` frames), then the camera lap in simulated s per
    wall s and per CPU s (0.1 s of simulation per frame) and the floor measured around it. Call it
    in a fresh process (GL backend and Mesa threads fixed at load)."""
    from ucat_twin.plant.camera import CameraSensor
    from ucat_twin.plant.opencv import require_cv2
    from ucat_twin.sim.loop import Simulation

    require_cv2().setNumThreads(1)  # one core: no OpenCV worker threads
    warm = Simulation(_scenario("nominal_smc", duration=0.1))
    while not warm.done:
        warm.tick()
    sc = _scenario("nominal_smc", duration=frames * 0.1 + 1.0)
    every = max(1, int(round(0.1 / sc.sim.control_period)))
    before = local_floor()
    best: dict[str, list] = {k: [] for k in ("physics", "render", "detect", "solve")}
    markers = fixes = 0
    for _ in range(reps):
        sim = Simulation(sc, log="none")
        with CameraSensor(sim.twin.model, sc.sensors.camera, seed=sc.seed) as cam:
            cam.fix(sim.twin.data, sim.t)  # first frame outside the timing (GL warm-up)
            acc = {k: [0.0, 0.0] for k in best}
            markers = fixes = 0
            for _ in range(frames):
                c0, t0 = time.process_time(), time.perf_counter()
                for _ in range(every):
                    sim.tick()
                c1, t1 = time.process_time(), time.perf_counter()
                img = cam.render(sim.twin.data)
                c2, t2 = time.process_time(), time.perf_counter()
                corners, ids = cam.detect(img)
                c3, t3 = time.process_time(), time.perf_counter()
                fix = cam.solve(corners, ids, sim.t)
                c4, t4 = time.process_time(), time.perf_counter()
                for k, (w, c) in zip(best, ((t1 - t0, c1 - c0), (t2 - t1, c2 - c1), (t3 - t2, c3 - c2),
                                            (t4 - t3, c4 - c3))):
                    acc[k][0] += w
                    acc[k][1] += c
                markers += 0 if ids is None else len(ids)
                fixes += fix is not None
            for k in best:
                best[k].append(acc[k])
    after = local_floor()
    out = {"frames": frames, "size": f"{sc.sensors.camera.width}x{sc.sensors.camera.height}",
           "markers_per_frame": markers / frames, "fix_rate": fixes / frames}
    for k, samples in best.items():
        out[f"{k}_wall_ms"] = 1e3 * min(x[0] for x in samples) / frames
        out[f"{k}_cpu_ms"] = 1e3 * min(x[1] for x in samples) / frames
    wall = sum(out[f"{k}_wall_ms"] for k in best)
    cpu = sum(out[f"{k}_cpu_ms"] for k in best)
    out.update(frame_wall_ms=wall, frame_cpu_ms=cpu, sim_s_per_wall_s=100.0 / wall, sim_s_per_cpu_s=100.0 / cpu)
    return _with_local_floor(out, before, after, _floor_twin().model.opt.timestep)


def camera_figure(say, quick: bool = False) -> dict | None:
    """Print the onboard camera's cost line (one pinned process, LP_NUM_THREADS=1 as in a render
    worker); None when the camera cannot run here (no OpenCV, no EGL)."""
    from ucat_twin.viz.pool import worker_environment

    env = {"MUJOCO_GL": worker_environment()["MUJOCO_GL"], "LP_NUM_THREADS": "1"}
    try:
        r = _measure_in_child("camera", {"frames": 40 if quick else 200, "reps": 1 if quick else 2}, pin=True, env=env)
    except Exception as err:  # noqa: BLE001 - a machine without OpenCV or EGL still gets the other figures
        say(f"8. camera frame    : unavailable ({err})")
        return None
    w, c = r["sim_s_per_wall_s"], r["sim_s_per_cpu_s"]
    parts = ", ".join(f"{k} {r[f'{k}_wall_ms']:.2f} ({r[f'{k}_cpu_ms']:.2f})" for k in ("physics", "render", "detect",
                                                                                     "solve"))
    say(f"8. camera frame    : {r['frame_wall_ms']:.1f} ms wall ({r['frame_cpu_ms']:.1f} ms CPU) per 10 Hz frame of the "
        f"nominal lap at {r['size']} = {w:.1f} simulated s per wall s, {c:.1f} per CPU s, one core "
        f"[target >= {CAMERA_TARGET:g}: {_mark(w, CAMERA_TARGET)} by wall time, {_mark(c, CAMERA_TARGET)} by CPU time]; "
        f"= {w / r['local_floor_sim_s_per_wall_s']:.3f} of the floor by wall time "
        f"(floor here {r['local_floor_sim_s_per_wall_s']:.0f} sim s/wall s)")
    say(f"   per frame, ms   : wall (CPU): {parts}; {r['markers_per_frame']:.1f} markers per frame, "
        f"{100 * r['fix_rate']:.0f}% of frames give a fix; a lap of 1,047 frames: "
        f"{1047 * r['frame_wall_ms'] / 1e3:.0f} s wall")
    return r


def main_job_frames() -> tuple[int, int, int]:
    """(scenarios, frames, control ticks) of the main job ``render --all``: every scenario file at
    its own duration and fps."""
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario
    from ucat_twin.viz.options import frame_count

    scenarios = [load_scenario(p) for p in sorted(SCENARIO_DIR.glob("*.toml"))]
    frames = sum(frame_count(sc.duration, sc.render.fps) for sc in scenarios)
    return len(scenarios), frames, sum(int(sc.n_ticks) for sc in scenarios)


def estimate_main_job(r: dict, cores: int) -> dict:
    """The main job's wall time from one render measurement at its size: every control tick costs
    its physics (and logging) CPU, every frame its rendering and its encoding CPU; one worker
    per core keeps every core busy (so wall = total CPU / cores; the report is not included)."""
    n, frames, ticks = main_job_frames()
    parts = {k: frames * r[f"{k}_cpu_ms_per_frame"] / 1e3 for k in ("render", "encode")}
    parts = {"physics": ticks * r["physics_cpu_ms_per_frame"] / r["ticks_per_frame"] / 1e3, **parts}
    total = sum(parts.values())
    return {"scenarios": n, "frames": frames, "cpu_s": parts, "wall_s": total / max(cores, 1)}


def measure_main_job() -> dict:
    """Wall time of the main job: the ten paper scenarios rendered at the default size on all
    cores (into a temporary folder), then the report."""
    from ucat_twin.sim.scenario import PAPER_SCENARIOS
    from ucat_twin.viz.render import RenderOptions, render_many
    from ucat_twin.report import make_report

    scenarios = [_scenario(n) for n in PAPER_SCENARIOS]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        t0 = time.perf_counter()
        results = render_many(scenarios, [out / f"{s.name}.mp4" for s in scenarios], RenderOptions(),
                              runs_dir=out / "runs")
        t1 = time.perf_counter()
        make_report([out / "runs" / s.name for s in scenarios], out)
        t2 = time.perf_counter()
    return {"render_s": t1 - t0, "report_s": t2 - t1, "total_s": t2 - t0,
            "ok": all(r.get("ok") for r in results)}


def _measure_in_child(what: str, kwargs: dict, *, pin: bool = False, env: dict | None = None,
                      timeout: float = 600.0) -> dict:
    """Run one measurement in a fresh Python process and return its result: every figure starts
    from a clean state (no CPU pin, no patched mj_step, no GL context or Mesa threads left by
    another figure). ``pin``: pin that process to one CPU; ``env``: variables to set (None
    removes one)."""
    import json
    import subprocess

    import ucat_twin

    child_env = dict(os.environ)
    for k, v in (env or {}).items():
        if v is None:
            child_env.pop(k, None)
        else:
            child_env[k] = v
    root = str(Path(ucat_twin.__file__).resolve().parents[1])
    child_env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in [child_env.get("PYTHONPATH")] if p])
    request = json.dumps({"what": what, "kwargs": kwargs, "pin": pin})
    p = subprocess.run([sys.executable, "-c", "from ucat_twin.app.bench import _child_main; _child_main()"],
                       input=request, capture_output=True, text=True, env=child_env, timeout=timeout)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if p.returncode != 0 or not lines:
        tail = (p.stderr or p.stdout).strip().splitlines()[-1:] or [f"exit {p.returncode}"]
        raise RuntimeError(f"{what} measurement failed: {tail[0]}")
    out = json.loads(lines[-1])
    if "error" in out:
        raise RuntimeError(out["error"])
    return out


def peak_memory_mib() -> dict:
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    return {"self_mib": own, "children_mib": children}


USER_CONTROLLER_FILE = "bench_user_controller"
"""renders/bench_user_controller.md and .json: figure 7 (docs/python-api.md includes the .md)."""
USER_LAWS = ("python_smc", "python_pd", "python_fins")
"""The user controllers of figure 7: the built-in SMC as a Python law (the same numbers, the
hook's cost alone), a small NumPy PD returning a wrench, a constant fin command."""


def _register_user_laws() -> None:
    """Register figure 7's Python laws as a user would (once per process)."""
    import ucat_twin
    from ucat_twin.control.laws.base import LAW_PYTHON
    from ucat_twin.control.laws.smc import SMC

    if "python_smc" in ucat_twin.controllers():
        return

    class PythonSMC(SMC):
        """Eq. 44 as a Python law: the built-in SMC's own compute, called from the engine's hook."""

        compiled = False
        law_code = LAW_PYTHON

    def python_pd(t, meas, ref):
        e = ucat_twin.pose_error(ref.eta_d, meas.eta)
        c, s = np.cos(meas.eta[5]), np.sin(meas.eta[5])
        return np.array([4.0 * (c * e[0] + s * e[1]), 0.0, 20.0 * e[2], 0.0, 0.0, 1.0 * e[5]])

    fins = ucat_twin.FinCommand([0.3, 0.3, 0.3, 0.3], [0.0, 0.0, 0.0, 0.0])
    ucat_twin.register_controller("python_smc", PythonSMC)
    ucat_twin.register_controller("python_pd", python_pd)
    ucat_twin.register_controller("python_fins", lambda t, meas, ref: fins, output="fins")


def measure_user_controller(duration: float = 10.0, reps: int = 3) -> dict:
    """Figure 7: a lap of nominal_smc cut to ``duration`` s with the built-in (compiled) SMC, and
    with each of USER_LAWS in its place, ``Simulation(...).run()`` with the full log, best of
    ``reps`` after a warm-up: CPU microseconds per control tick, each user lap's speed as a
    fraction of the built-in lap's (CPU time: other processes do not slow it) and of the floor
    measured around the figure; ``same_numbers``: python_smc's log equals the built-in's bit for bit."""
    from ucat_twin.sim.loop import Simulation
    from ucat_twin.sim.scenario import scenario_from_dict

    _register_user_laws()
    base = _scenario("nominal_smc", duration)
    data = base.to_dict()
    scs = {"smc": base}
    for name in USER_LAWS:
        scs[name] = scenario_from_dict({**data, "name": f"bench_{name}", "controller": {
            **{k: v for k, v in data["controller"].items() if k not in ("smc", "tau")}, "type": name}})
    for sc in scs.values():  # kernels loaded and the laws' first calls made before timing
        Simulation(sc.with_overrides(duration=0.1)).run()
    before = local_floor()
    cpu_us, logs = {}, {}
    for name, sc in scs.items():
        samples = []
        for _ in range(reps):
            gc.collect()
            sim = Simulation(sc, log="full")
            t = _clocks()
            res = sim.run()
            samples.append(_since(t))
            logs[name] = res.log.data
        cpu_us[name] = 1e6 * min(x[1] for x in samples) / sim.tick_count
    after = local_floor()
    ticks = int(round(duration / base.sim.control_period))
    out = {"duration_s": duration, "ticks": ticks, "reps": reps, "tick_cpu_us": cpu_us,
           "speed_vs_builtin": {n: cpu_us["smc"] / cpu_us[n] for n in USER_LAWS},
           "hook_cpu_us_per_tick": {n: cpu_us[n] - cpu_us["smc"] for n in USER_LAWS},
           "same_numbers": bool(np.array_equal(logs["smc"], logs["python_smc"]))}
    _with_local_floor(out, before, after, float(base.sim.timestep))
    floor_tick_cpu_us = 1e6 * base.sim.control_period / out["local_floor_sim_s_per_cpu_s"]
    out["of_floor"] = {n: floor_tick_cpu_us / cpu_us[n] for n in cpu_us}
    return out


def user_controller_lines(r: dict) -> list[str]:
    """Figure 7's printed lines."""
    c, v, f = r["tick_cpu_us"], r["speed_vs_builtin"], r["of_floor"]
    lines = [f"7. user controller: a {r['duration_s']:g} s lap of nominal_smc ({r['ticks']} ticks, full log, best of "
             f"{r['reps']}, CPU time), the built-in SMC against Python laws registered with register_controller",
             f"   built-in smc    : {c['smc']:.1f} us per tick = {f['smc']:.2f} of the floor"]
    what = {"python_smc": "the same SMC as a Python law", "python_pd": "a NumPy PD, wrench",
            "python_fins": "constant fin commands"}
    for n in USER_LAWS:
        lines.append(f"   {n:<16}: {c[n]:.1f} us per tick = {v[n]:.2f} of the built-in lap's speed, {f[n]:.2f} of "
                     f"the floor ({what[n]}; the hook adds {c[n] - c['smc']:.1f} us per tick)")
    lines.append(f"   python_smc's log equals the built-in's bit for bit: {'yes' if r['same_numbers'] else 'NO'}")
    return lines


def user_controller_figure(say, quick: bool = False, out_dir: Path = Path("renders")) -> dict:
    """7. A user's Python controller against the built-in law (:func:`measure_user_controller`, in
    its own process pinned to one core); without ``quick`` the figure is also written to
    OUT_DIR/bench_user_controller.md and .json (a folder that cannot be written is said, not fatal)."""
    from ucat_twin.core.errors import OutputError
    from ucat_twin.core.io import write_json, write_text

    r = _measure_in_child("user_controller", {"duration": 5.0 if quick else 10.0, "reps": 1 if quick else 3},
                          pin=True)
    lines = user_controller_lines(r)
    for line in lines:
        say(line)
    if quick:
        return r
    r["machine"] = machine_description()
    r["measured_at"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    text = (f"<!-- written by `ucat-twin bench` (figure 7); regenerate it rather than edit it -->\n"
            f"**Measured:** {r['measured_at']} on {r['machine']}.\n\n```text\n" + "\n".join(lines) + "\n```\n")
    try:
        write_text(out_dir / f"{USER_CONTROLLER_FILE}.md", text)
        write_json(out_dir / f"{USER_CONTROLLER_FILE}.json", r)
        say(f"   wrote {out_dir / USER_CONTROLLER_FILE}.md and .json")
    except OutputError as err:
        say(f"   could not write the user-controller figure: {err}")
    return r


GYM_N = (1, 64, 256)
"""Batch sizes of the Gymnasium figures (``bench --gym``)."""
GYM_STEPS = {False: {1: 3000, 64: 400, 256: 120}, True: {1: 1000, 64: 120, 256: 40}}
"""Env steps timed per figure (full, quick), vector env; SyncVectorEnv: GYM_SYNC_STEPS."""
GYM_SYNC_STEPS = {False: {1: 3000, 64: 60, 256: 16}, True: {1: 1000, 64: 20, 256: 6}}
GYM_TARGETS = {"vector_per_sim": 0.7, "vector_from_n": 64, "vs_sync": 20.0, "vs_sync_n": 64}
"""The Gymnasium figures' targets: per-sim rate >= 0.7 of the floor at N >= 64 on one core, and
>= 20x SyncVectorEnv of the single env at N = 64 (printed beside the figures, never asserted)."""


def measure_gym(n: int, steps: int, kind: str = "vector", reps: int = 2) -> dict:
    """Env steps per second of ``ucat_twin/FinTrack-v0`` (wrench actions, nominal lap, fixed
    random actions drawn before timing) on this core: ``kind`` "vector" (FinTrackVecEnv, one
    Engine batch of n) or "sync" (gymnasium.vector.SyncVectorEnv of n FinTrackEnv), ``steps``
    vector steps after a warm-up, best of ``reps``, with the floor measured just before and after."""
    import gymnasium

    from ucat_twin.envs import FinTrackEnv, FinTrackVecEnv

    if kind == "vector":
        env = FinTrackVecEnv(n)
    else:
        env = gymnasium.vector.SyncVectorEnv([lambda: FinTrackEnv() for _ in range(n)])
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1.0, 1.0, (steps, n, env.single_action_space.shape[0]))
    samples, floors = [], []
    for r in range(reps):
        env.reset(seed=r)
        for k in range(5):
            env.step(np.zeros_like(acts[0]))
        gc.collect()
        floors.append(local_floor())
        t = _clocks()
        for k in range(steps):
            env.step(acts[k])
        samples.append(_since(t))
        floors.append(local_floor())
    env.close()
    wall, cpu = _best(samples, float(steps * n))
    T = 0.01
    best = min(range(reps), key=lambda k: samples[k][0])
    return _with_local_floor({"n": n, "kind": kind, "steps": steps, "env_steps_per_wall_s": 1.0 / wall,
                              "env_steps_per_cpu_s": 1.0 / cpu, "sim_s_per_wall_s": T / wall, "sim_s_per_cpu_s": T / cpu,
                              "us_per_env_step": 1e6 * wall, "others_cpus": _others(samples)},
                             floors[2 * best], floors[2 * best + 1], 0.002)


def measure_camera_lap(duration: float | None = None, reps: int = 1) -> dict:
    """A camera-in-the-loop lap: nominal_smc with ``[sensors] position_source = "camera"`` and
    ``velocity_source = "estimated"`` (the camera reading's sensing), ``Simulation.run`` with the
    full log, after a warm-up (best of ``reps``); the wall and CPU time split into rendering
    (CameraSensor.render: MuJoCo's offscreen render and the grey image), detection
    (CameraSensor.detect and .solve: ArUco detection and solvePnP) and the rest (physics, the
    compiled kernels and the engine's Python), each timed around the camera's own calls."""
    from dataclasses import replace

    from ucat_twin.plant.opencv import require_cv2
    from ucat_twin.sim.loop import Simulation

    require_cv2().setNumThreads(1)  # one core: no OpenCV worker threads (as figure 8)
    _warm_up()
    sc = _scenario("nominal_smc", duration)
    sc = replace(sc, sensors=replace(sc.sensors, position_source="camera", velocity_source="estimated"))
    warm = Simulation(replace(sc, duration=0.3))  # the camera's first GL context and OpenCV loaded
    warm.run()
    warm.engine.close()
    before = local_floor()
    best = None
    for _ in range(reps):
        sim = Simulation(sc, log="full")
        cam = sim.engine.camera(0)
        timed = {k: _Timed(getattr(cam, k)) for k in ("render", "detect", "solve")}
        for k, tm in timed.items():
            setattr(cam, k, tm)  # the instance's own calls (CameraSensor.fix) go through the timers
        t = _clocks()
        result = sim.run()
        w, c, o = _since(t)
        if best is None or w < best[0]:
            best = (w, c, o, {k: (tm.total, tm.cpu) for k, tm in timed.items()}, sim, result)
        sim.engine.close()
    after = local_floor()
    w, c, o, parts, sim, result = best
    sim_s = sim.tick_count * sim.control_period
    render_w, render_c = parts["render"]
    detect_w, detect_c = parts["detect"][0] + parts["solve"][0], parts["detect"][1] + parts["solve"][1]
    fe = result.metrics.get("fix_error", {})
    return _with_local_floor({
        "scenario": sc.name, "simulated_s": sim_s, "complete": result.complete,
        "sim_s_per_wall_s": sim_s / w, "sim_s_per_cpu_s": sim_s / c, "wall_s": w, "cpu_s": c,
        "render_wall_s": render_w, "render_cpu_s": render_c, "detect_wall_s": detect_w, "detect_cpu_s": detect_c,
        "rest_wall_s": w - render_w - detect_w, "rest_cpu_s": c - render_c - detect_c,
        "frames": int(fe.get("frames", 0)), "fixes": int(fe.get("fixes", 0)),
        "fix_error_mean_m": fe.get("mean_m"), "rms_position": result.metrics.get("rms_position"),
        "others_cpus": o / max(w, 1e-9), "reps": reps,
    }, before, after, float(sc.sim.timestep))


def camera_lap_figure(say, quick: bool = False) -> dict | None:
    """9. The camera-in-the-loop lap (:func:`measure_camera_lap`) beside its target, one line and
    its split; None (and a line saying why) when the camera cannot run here."""
    from ucat_twin.viz.pool import worker_environment

    env = {"MUJOCO_GL": worker_environment()["MUJOCO_GL"], "LP_NUM_THREADS": "1"}  # as figure 8's
    try:
        r = _measure_in_child("camera_lap", {"duration": 10.0 if quick else None, "reps": 1}, pin=True, env=env)
    except Exception as err:  # no GL backend or no OpenCV: the figure is unavailable, the rest stands
        say(f"9. camera in loop : unavailable ({' '.join(str(err).split())})")
        return None
    w = r["wall_s"]
    say(f"9. camera in loop : {r['sim_s_per_wall_s']:.1f} simulated s per wall s, {r['sim_s_per_cpu_s']:.1f} per CPU s "
        f"[target >= {CAMERA_TARGET:g} on one core: {_mark(r['sim_s_per_wall_s'], CAMERA_TARGET)} by wall time, "
        f"{_mark(r['sim_s_per_cpu_s'], CAMERA_TARGET)} by CPU time; on CPU {100 * r['cpu_s'] / w:.0f}% of the wall "
        f"time, other processes {r['others_cpus']:.2f} CPUs] ({r['scenario']} with position_source = camera, "
        f"velocity_source = estimated, {r['simulated_s']:.1f} s simulated, {r['frames']} frames, {r['fixes']} fixes; "
        f"{r['sim_s_per_wall_s'] / r['local_floor_sim_s_per_wall_s']:.3f} of "
        f"the floor here, {r['local_floor_sim_s_per_wall_s']:.0f} sim s/wall s)")
    say(f"   split (wall)    : rendering {100 * r['render_wall_s'] / w:.0f}%, detection {100 * r['detect_wall_s'] / w:.0f}%, "
        f"physics, kernels and engine {100 * r['rest_wall_s'] / w:.0f}%; per frame rendering "
        f"{1e3 * r['render_wall_s'] / max(r['frames'], 1):.1f} ms, detection {1e3 * r['detect_wall_s'] / max(r['frames'], 1):.1f} ms; "
        f"by CPU time rendering {100 * r['render_cpu_s'] / r['cpu_s']:.0f}%, detection {100 * r['detect_cpu_s'] / r['cpu_s']:.0f}%, "
        f"the rest {100 * r['rest_cpu_s'] / r['cpu_s']:.0f}%")
    return r


MEASUREMENTS = {"floor": measure_floor, "run": measure_run, "lockstep": measure_lockstep, "memory": measure_memory,
                "render": measure_render, "tune": measure_tune, "user_controller": measure_user_controller,
                "gym": measure_gym, "render_paired": measure_render_paired, "camera": measure_camera,
                "camera_lap": measure_camera_lap}
"""What a measurement process can be asked for (_child_main)."""


def _child_main() -> None:  # pragma: no cover - runs in the measurement process
    import json

    req = json.loads(sys.stdin.read())
    result: dict = {}
    if req.get("pin"):
        result["pin"] = _pin_one_core()
    fn = MEASUREMENTS[req["what"]]
    try:
        result.update(fn(**req["kwargs"]))
    except Exception as err:  # noqa: BLE001 - reported by the parent as "unavailable"
        result = {"error": f"{type(err).__name__}: {err}"}
    print(json.dumps(result), flush=True)


def _mark(value: float, target: float) -> str:
    return "met" if value >= target else "NOT met"


def lockstep_duration(n: int, quick: bool) -> float:
    total, lo, hi = LOCKSTEP_SIM_S[quick]
    return float(min(hi, max(lo, round(total / n, 2))))


def main(quick: bool = False, main_job: bool = False, out=sys.stdout) -> int:
    """Print the figures, each measured in its own process (see _measure_in_child)."""
    from ucat_twin.viz.gl import use_offscreen
    from ucat_twin.viz.pool import worker_environment

    def say(text=""):
        print(text, file=out, flush=True)

    use_offscreen()  # the render measurements' backend: egl unless the user chose one
    cores = _cpus()
    t_start = time.perf_counter()
    say(f"machine: {machine_description()}")
    try:
        load = os.getloadavg()
        say(f"load   : {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (1, 5, 15 min) at the start on {cores} CPUs; "
            "figures on a shared machine drift with it")
    except (AttributeError, OSError):  # pragma: no cover - not Unix
        pass

    # 1. the floor
    reps = 1 if quick else 3
    floor = _measure_in_child("floor", {"seconds": 0.6 if quick else 3.0, "reps": reps}, pin=True)
    F, Fc = floor["floor_sim_s_per_wall_s"], floor["floor_sim_s_per_cpu_s"]
    say(f"process: each figure in its own process; one-core figures {floor.get('pin', 'not pinned')}, "
        f"both-core and render figures not pinned; timings best of {reps} (wall and CPU clocks each)")
    c_part = (f"; {floor['steps_per_s_c']:,.0f} steps/s = {floor['sim_s_per_wall_s_c']:.0f} sim s/wall s from a "
              "compiled loop (C mj_step, no Python)") if "steps_per_s_c" in floor else ""
    say(f"1. physics floor   : {floor['steps_per_s']:,.0f} mj_step/s at dt = {floor['timestep_s'] * 1e3:g} ms "
        f"= {floor['sim_s_per_wall_s']:.0f} simulated s per wall s (one Python call per step); "
        f"{floor['steps_per_s_nstep']:,.0f} steps/s = {floor['sim_s_per_wall_s_nstep']:.0f} sim s/wall s "
        f"with nstep={floor['substeps_per_tick']} per call{c_part}")
    say(f"   the floor       : {F:.0f} simulated s per wall s on one core, {Fc:.0f} per CPU s ("
        f"{'the compiled C loop' if floor['floor_kind'] == '_c' else 'nstep calls'}: the physics as the engine "
        "runs it); every figure below measures it again in its own process just before and after itself, on the "
        "same core, and is divided by that (wall by wall, CPU by CPU), so that a ratio compares like with like "
        "on a shared machine")

    def ratios(r: dict, target: float | None) -> str:
        """'w of the floor by wall time, c by CPU time [target] (context)' for a one-core figure."""
        w = r["sim_s_per_wall_s"] / r["local_floor_sim_s_per_wall_s"]
        c = r["sim_s_per_cpu_s"] / r["local_floor_sim_s_per_cpu_s"]
        share = r["sim_s_per_wall_s"] / r["sim_s_per_cpu_s"]
        text = f"{w:.2f} of the floor by wall time, {c:.2f} by CPU time"
        if target is not None:
            text += f" [target >= {target}: {_mark(w, target)} by wall time, {_mark(c, target)} by CPU time]"
        notes = [f"floor here {r['local_floor_sim_s_per_wall_s']:.0f} sim s/wall s",
                 f"on CPU {100 * share:.0f}% of the wall time", f"other processes {r['others_cpus']:.2f} CPUs"]
        if share < 0.9:
            notes.append("the core was shared: the CPU-time ratio is the steadier")
        if r["local_floor_drift"] > 1.1:
            notes.append(f"the floor moved {100 * (r['local_floor_drift'] - 1):.0f}% between before and after")
        return text + f" ({'; '.join(notes)})"

    # 2. one run
    run = _measure_in_child("run", {"duration": 10.0 if quick else None, "reps": reps}, pin=True)
    say(f"2. one run         : {run['sim_s_per_wall_s']:.1f} simulated s per wall s ({run['scenario']}, "
        f"{run['simulated_s']:.1f} s simulated, log=full, Simulation.run) = {ratios(run, TARGETS['run'])}")
    phys = run["mj_step_cpu_us"]
    floor_tick = 1e6 * floor["substeps_per_tick"] * floor["timestep_s"] / run["local_floor_sim_s_per_cpu_s"]
    say(f"   per tick (CPU)  : {run['tick_cpu_us']:.1f} us = physics {phys:.1f} + kernels and engine "
        f"{run['tick_cpu_us'] - phys:.1f} (physics: this run's own mj_step calls, {run['mj_step_calls_per_tick']:.0f} "
        f"per tick with nstep={floor['substeps_per_tick']}, timed on the tick-by-tick path from Python: an upper "
        f"bound; at the floor's rate the physics is {floor_tick:.1f} us, leaving {run['tick_cpu_us'] - floor_tick:.1f})")
    say(f"   tick by tick    : {run['tick_path_us']:.1f} us per tick = {run['tick_path_sim_s_per_wall_s']:.1f} sim s/wall s "
        f"= {run['tick_path_sim_s_per_wall_s'] / run['local_floor_sim_s_per_wall_s']:.2f} of the floor, "
        f"{run['tick_path_sim_s_per_cpu_s'] / run['local_floor_sim_s_per_cpu_s']:.2f} by CPU "
        f"time (Simulation.tick, the render path); CPU per tick {run['tick_path_cpu_us']:.1f} us = pre kernel "
        f"{run['pre_kernel_cpu_us']:.1f} + mj_step {phys:.1f} + post kernel {run['post_kernel_cpu_us']:.1f} + Python "
        f"{run['python_cpu_us']:.1f} (timers included); same numbers as the compiled run: "
        f"{'yes, bit for bit' if run['same_numbers'] else 'NO'}")

    # 3. lockstep
    pool = lockstep_pool()
    ns = QUICK_LOCKSTEP_N if quick else LOCKSTEP_N
    lreps = 1 if quick else 2
    say(f"3. lockstep        : Engine of N different scenarios ({len(pool)} pool scenarios sharing one model, "
        "cycled, seed = sim index, faults inside the run), log=none; simulated s per wall s over all sims / the "
        f"one-core floor (best of {lreps})")
    for n in ns:
        d = lockstep_duration(n, quick)
        one = _measure_in_child("lockstep", {"n": n, "duration": d, "nthread": 1, "pool": pool, "reps": lreps},
                                pin=True)
        target = TARGETS["lockstep_1"] if n >= TARGETS["lockstep_1_from_n"] else None
        say(f"   N = {n:>4}, {d:>5g} s: one core {ratios(one, target)}; {one['sim_s_per_wall_s']:.0f} sim s/wall s, "
            f"{one['us_per_sim_tick']:.1f} us per sim-tick; build {one['build_s']:.2f} s"
            + (f"; {one['diverged']} sims diverged" if one["diverged"] else ""))
        if n > 1:
            two = _measure_in_child("lockstep", {"n": n, "duration": d, "nthread": 2, "pool": pool, "reps": lreps},
                                    pin=False)
            r2 = two["sim_s_per_wall_s"] / two["local_floor_sim_s_per_wall_s"]
            say(f"{'':19}: nthread=2 on {two['cpus']} CPUs {r2:.2f}x the one-core floor "
                f"({two['sim_s_per_wall_s']:.0f} sim s/wall s; floor here {two['local_floor_sim_s_per_wall_s']:.0f}; "
                f"{two['cpu_per_wall']:.2f} CPUs busy, other processes {two['others_cpus']:.2f}, "
                f"{two['sim_s_per_cpu_s'] / two['local_floor_sim_s_per_cpu_s']:.2f} of the floor per CPU second) "
                f"[target >= {TARGETS['lockstep_2']}: {_mark(r2, TARGETS['lockstep_2'])}]"
                + (f"; {two['diverged']} sims diverged" if two["diverged"] else ""))

    # 3b. the tuner
    pop, lap = TUNE_FIGURE[quick]
    for ctrl in ("pid", "smc"):
        tn = _measure_in_child("tune", {"controller": ctrl, "population": pop, "duration": lap, "reps": 1}, pin=True)
        say(f"3b. tune {ctrl}       : {tn['laps_per_wall_s']:.2f} evaluations per wall s ({tn['laps_per_cpu_s']:.2f} per "
            f"CPU s; one generation of {tn['population']} nominal laps of {tn['lap_s']:g} s, gains drawn from the "
            f"tuning box, one batch, one thread) = {tn['full_laps_per_wall_s']:.2f} whole laps per wall s = "
            f"{tn['sim_s_per_wall_s']:.0f} sim s/wall s = {ratios(tn, None)}"
            + (f"; {tn['diverged']} laps diverged" if tn["diverged"] else ""))

    # 4. rendering and the main job
    gl_env = {"MUJOCO_GL": worker_environment()["MUJOCO_GL"]}
    measured: dict[tuple, dict] = {}
    for w, h in ((640, 360), (960, 540)):
        got = {}
        for variant in ("before", "after"):
            try:
                got[variant] = _measure_in_child(
                    "render", {"width": w, "height": h, "frames": 30 if quick else 150, "variant": variant},
                    env={**gl_env, **RENDER_VARIANTS[variant]["env"]})
            except Exception as err:  # a machine without EGL still gets the other figures
                say(f"4. render {w}x{h} ({variant}): unavailable ({err})")
        if "before" in got:
            measured[(w, h, "before")] = got["before"]
        if "after" in got:
            rr = got["after"]
            measured[(w, h)] = rr
            line = (f"4. render {rr['size']:>8}: {rr['render_fps']:.0f} frames/s rendering, {rr['render_encode_fps']:.0f} "
                    f"frames/s with H.264 encoding (GL: {rr['gl_renderer']})")
            if "before" in got:
                b = got["before"]
                line += (f"; before: {b['render_fps']:.0f} and {b['render_encode_fps']:.0f} "
                         f"= {rr['render_fps'] / b['render_fps']:.2f}x and "
                         f"{rr['render_encode_fps'] / b['render_encode_fps']:.2f}x")
            say(line + (" [target >= 60 at 640x360]" if w == 640 else ""))
            say(f"   render process  : on {rr['cpus']} of {cores} CPUs (not pinned), LP_NUM_THREADS="
                f"{RENDER_VARIANTS['after']['env']['LP_NUM_THREADS']} as in a render worker")
            def split(r):
                parts = " + ".join(f"{k} {r[f'{k}_cpu_ms_per_frame']:.1f}" for k in ("physics", "render", "encode"))
                total = sum(r[f"{k}_cpu_ms_per_frame"] for k in ("physics", "render", "encode"))
                return (f"{parts} = {total:.1f} ms (encode: ffmpeg {r['ffmpeg_cpu_ms_per_frame']:.1f} + yuv in the "
                        f"render process {r['convert_cpu_ms_per_frame']:.1f})")

            say(f"   CPU per frame   : {split(rr)}" + (f"; before: {split(got['before'])}" if "before" in got else ""))
            if "before" in got:
                tot = {v: sum(got[v][f"{k}_cpu_ms_per_frame"] for k in ("physics", "render", "encode"))
                       for v in ("before", "after")}
                say(f"   frame CPU ratio : {tot['after'] / tot['before']:.2f} of before (render "
                    f"{rr['render_cpu_ms_per_frame'] / got['before']['render_cpu_ms_per_frame']:.2f}, encode "
                    f"{rr['encode_cpu_ms_per_frame'] / got['before']['encode_cpu_ms_per_frame']:.2f})")
    if (960, 540) in measured:
        est = estimate_main_job(measured[(960, 540)], cores)
        parts = ", ".join(f"{k} {v / 60:.1f}" for k, v in est["cpu_s"].items())
        before = ""
        # the measure: the wall time times the floor measured in this run (simulated s the
        # bare mj_step would have done meanwhile on one core), comparable between machines
        floor_x = f"; wall x the floor = {est['wall_s'] * F / 1e3:,.0f}k simulated s"
        if (960, 540, "before") in measured:
            b_wall = estimate_main_job(measured[(960, 540, 'before')], cores)['wall_s']
            before = f"; before: {b_wall / 60:.1f} min"
            floor_x += f" against {b_wall * F / 1e3:,.0f}k before = {est['wall_s'] / b_wall:.2f} of before"
        m = est["wall_s"] / 60
        say(f"   main job (est.) : {m:.1f} min wall for `render --all` ({est['scenarios']} scenarios, "
            f"{est['frames']:,} frames at 960x540 on {cores} cores; CPU min: {parts}; report not included{before}{floor_x}) "
            f"[target <= {TARGETS['main_job_min']:g} min: {'met' if m <= TARGETS['main_job_min'] else 'NOT met'}]")
    if main_job and not quick:
        mj = measure_main_job()
        say(f"   main job        : {mj['total_s']:.0f} s wall = {mj['total_s'] / 60:.1f} min (render {mj['render_s']:.0f} s "
            f"on all cores, report {mj['report_s']:.0f} s){'' if mj['ok'] else ' [a run failed]'}")

    # 5. memory
    mem = _measure_in_child("memory", {"n": MEMORY_SIMS[quick], "pool": pool}, pin=True)
    bare = _measure_in_child("memory", {"n": MEMORY_SIMS[quick], "pool": pool, "batch_only": True}, pin=True)
    say(f"5. memory          : {mem['per_1000_mib']:.0f} MiB per 1,000 sims (peak RSS of an Engine of {mem['n']} sims, "
        f"log=none, built and stepped {mem['ticks']} ticks, minus the process baseline of "
        f"{mem['baseline_mib']:.0f} MiB; after building {mem['built_mib']:.0f} MiB, after stepping "
        f"{mem['stepped_mib']:.0f} MiB); of it MuJoCo's own: {bare['per_1000_mib']:.0f} MiB per 1,000 sims for a "
        f"bare mujoco.batch.Batch of {bare['n']} stepped alike")
    say(f"   full logs       : log=full adds {mem['full_log_mib_per_sim_s_per_1000']:.0f} MiB per simulated second per "
        "1,000 sims (a log row of 8-byte columns per tick, computed, not measured)")
    own = peak_memory_mib()
    say(f"   peak memory     : {own['self_mib']:.0f} MiB resident (this process), "
        f"{own['children_mib']:.0f} MiB (largest measurement process)")

    startup_figure(say, quick=quick)  # 6. start-up
    user_controller_figure(say, quick=quick)  # 7. a user's Python controller
    camera_figure(say, quick=quick)  # 8. the onboard camera
    camera_lap_figure(say, quick=quick)  # 9. the camera in the loop
    say(f"bench took {time.perf_counter() - t_start:.0f} s")
    return 0


def startup_figure(say, quick: bool = False, out_dir: Path = Path("renders")) -> dict:
    """6. Start-up (:mod:`ucat_twin.app.startup`): ``ucat-twin run fr_smc`` as a user runs it, as
    a fraction of the floor (measured just before and after, on the same CPU as the laps), and
    phase by phase; without ``quick`` also the first run with numba's cache empty and
    ``ucat-twin warm``, and the figures written to OUT_DIR/bench_startup.md and .json
    (docs/startup.md includes the Markdown; a folder that cannot be written is said, not fatal)."""
    from ucat_twin.app import startup
    from ucat_twin.core.errors import OutputError
    from ucat_twin.core.io import write_json, write_text

    try:
        cpu = sorted(os.sched_getaffinity(0))[-1]  # the CPU _pin_one_core gives the floor
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        cpu = None

    def floor():
        f = _measure_in_child("floor", {"seconds": 0.6, "reps": 1}, pin=True)
        return f["floor_sim_s_per_wall_s"], f["floor_sim_s_per_cpu_s"]

    r = startup.measure_startup(reps=1 if quick else 3, cold=not quick, cpu=cpu, floor=floor)
    for line in startup.startup_lines(r):
        say(line)
    try:
        load = "{:.2f} {:.2f} {:.2f} (1, 5, 15 min)".format(*os.getloadavg())
    except (AttributeError, OSError):  # pragma: no cover - not Unix
        load = "unknown"
    r["machine"], r["load"] = machine_description(), load
    r["measured_at"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    if quick:  # a quick look is printed only: the files keep the last full measurement
        return r
    try:
        write_text(out_dir / f"{startup.STARTUP_FILE}.md", startup.startup_markdown(r, r["machine"], load))
        write_json(out_dir / f"{startup.STARTUP_FILE}.json", r)
        say(f"   wrote {out_dir / startup.STARTUP_FILE}.md and .json")
    except OutputError as err:
        say(f"   could not write the start-up figures: {err}")
    return r


def gym_main(quick: bool = False, out=None) -> int:
    """``ucat-twin bench --gym``: Gymnasium env steps per second at N = GYM_N, FinTrackVecEnv (one
    Engine batch) and SyncVectorEnv of the single env, each in its own process pinned to one
    core, as a ratio to the floor measured around it and to each other, beside GYM_TARGETS."""
    out = sys.stdout if out is None else out

    def say(text=""):
        print(text, file=out, flush=True)

    t0 = time.perf_counter()
    say(f"machine: {machine_description()}")
    try:
        say("load   : {:.2f} {:.2f} {:.2f} (1, 5, 15 min) at the start".format(*os.getloadavg()))
    except (AttributeError, OSError):  # pragma: no cover - not Unix
        pass
    say("gym    : ucat_twin/FinTrack-v0, wrench actions, one nominal lap per episode; env steps (one control "
        "tick of one sub-env each) per wall second, each figure in its own process pinned to one core; "
        "'of the floor' = simulated s per wall s per sim / the floor measured just before and after it "
        "(the compiled C mj_step loop, best of 2)")
    tg = GYM_TARGETS
    for n in GYM_N:
        v = _measure_in_child("gym", {"n": n, "steps": GYM_STEPS[quick][n], "kind": "vector"}, pin=True)
        s = _measure_in_child("gym", {"n": n, "steps": GYM_SYNC_STEPS[quick][n], "kind": "sync"}, pin=True)
        rv = v["sim_s_per_wall_s"] / v["local_floor_sim_s_per_wall_s"]
        rs = s["sim_s_per_wall_s"] / s["local_floor_sim_s_per_wall_s"]
        speedup = v["env_steps_per_wall_s"] / s["env_steps_per_wall_s"]
        mark_v = f" [target >= {tg['vector_per_sim']}: {_mark(rv, tg['vector_per_sim'])}]" if n >= tg["vector_from_n"] else ""
        mark_s = f" [target >= {tg['vs_sync']:.0f}x: {_mark(speedup, tg['vs_sync'])}]" if n == tg["vs_sync_n"] else ""
        say(f"   N = {n:4d}: vector env {v['env_steps_per_wall_s']:,.0f} env steps/s = {rv:.2f} of the floor per sim"
            f"{mark_v} ({v['us_per_env_step']:.1f} us per env step; floor here {v['local_floor_sim_s_per_wall_s']:.0f} "
            f"sim s/wall s; other processes {v['others_cpus']:.2f} CPUs)")
        say(f"             SyncVectorEnv {s['env_steps_per_wall_s']:,.0f} env steps/s = {rs:.2f} of the floor "
            f"({s['us_per_env_step']:.1f} us per env step); the vector env {speedup:.1f}x faster{mark_s}")
    say(f"bench --gym took {time.perf_counter() - t0:.0f} s")
    return 0


def startup_main(quick: bool = False, out=None) -> int:
    """``ucat-twin bench --startup``: only the start-up figures (:func:`startup_figure`)."""
    out = sys.stdout if out is None else out

    def say(text=""):
        print(text, file=out, flush=True)

    say(f"machine: {machine_description()}")
    try:
        say("load   : {:.2f} {:.2f} {:.2f} (1, 5, 15 min) at the start".format(*os.getloadavg()))
    except (AttributeError, OSError):  # pragma: no cover - not Unix
        pass
    startup_figure(say, quick=quick)
    return 0


class Tee(io.StringIO):
    """A text stream that also forwards everything written to ``stream`` (``bench --markdown``)."""

    def __init__(self, stream):
        super().__init__()
        self._stream = stream

    def write(self, text: str) -> int:
        self._stream.write(text)
        return super().write(text)

    def flush(self) -> None:
        self._stream.flush()


def markdown(output: str, command: str) -> str:
    """The bench output as the Markdown file that the documentation's benchmark page includes:
    the command, when it ran (UTC) and the machine line, then the output itself, verbatim."""
    lines = output.rstrip("\n").splitlines()
    machine = next((ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("machine:")), "not printed")
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    fence = "````" if any(ln.startswith("```") for ln in lines) else "```"
    return (f"<!-- written by `{command}`; regenerate it rather than edit it -->\n"
            f"**Command:** `{command}`, run {when}.\n\n**Machine:** {machine}.\n\n"
            f"{fence}text\n" + "\n".join(lines) + f"\n{fence}\n")


def campaign_main(laps: int = 1000, workers: int | None = None, out=None) -> int:
    """``ucat-twin bench --campaign``: a ``laps``-lap campaign on all cores (ucat_twin.campaign)
    against the bare mj_step floor times the cores (target >= 0.8)."""
    from ucat_twin.campaign.bench import measure_campaign, measure_floor_cpu
    from ucat_twin.campaign.runner import BATCH_MAX

    out = sys.stdout if out is None else out

    def say(text=""):
        print(text, file=out, flush=True)

    say(f"machine: {machine_description()}")
    floor = measure_floor(2.0)
    floor_cpu = measure_floor_cpu(1.0)
    r = measure_campaign(laps, workers)
    ideal = floor["floor_sim_s_per_wall_s"] * r["workers"]
    say(f"campaign          : {r['laps']} one-lap runs on {r['workers']} worker processes in {r['wall_s']:.0f} s wall "
        f"= {r['sim_s_per_wall_s']:.1f} simulated s per wall s ({r['core_s_per_lap']:.2f} core-s per lap, "
        f"{r['errors']} errors)")
    say(f"   vs floor x cores: mj_step floor {floor['floor_sim_s_per_wall_s']:.0f} sim s/wall s (one core, "
        f"{'compiled C loop' if floor['floor_kind'] == '_c' else 'nstep'}) x {r['workers']} = {ideal:.0f}: ratio "
        f"{r['sim_s_per_wall_s'] / ideal:.3f} [target >= 0.8]")
    fl, fc = floor["floor_sim_s_per_wall_s"], floor_cpu["sim_s_per_cpu_s"]
    say(f"   in the batches  : {r['batch_sim_s_per_core_s']:.0f} sim s per core-s of wall time = "
        f"{r['batch_sim_s_per_core_s'] / fl:.3f} of the floor; {r['batch_sim_s_per_cpu_s']:.0f} per CPU-s against "
        f"the floor's {fc:.0f} per CPU-s = {r['batch_sim_s_per_cpu_s'] / fc:.3f} (lockstep batches of at most "
        f"{BATCH_MAX}, twins built and stepped; per CPU-s is what other jobs on the cores do not change; the "
        "driver's wall beyond the batches: cluster start-up, Dask, the last chunks' tail)")
    return 0


# ---------------------------------------------------------------------------- render cost
RENDER_COST_STILLS = (("nominal_smc", 45.0, "chase"), ("fr_fails_mid_smc", 75.0, "chase"),
                      ("nominal_smc", 45.0, "top"), ("open_loop_surge_open_water", 30.0, "chase"))
"""(scenario, t s, camera) of the stills ``bench --render-cost`` draws before and after, at the
gallery's size (480 x 270)."""
RENDER_COST_PNG = "render_cost_before_after.png"


def render_cost_stills(out_dir: Path = Path("renders"), size: tuple[int, int] = (480, 270)) -> list[dict]:
    """Each of RENDER_COST_STILLS rendered with the renderer before the frame-cost work and with
    today's, side by side (before left, after right, one scene a row) in OUT_DIR/RENDER_COST_PNG;
    returns per still the mean absolute difference (grey levels) and the share of pixels off by
    more than 8 levels in a channel. Runs in this process (MUJOCO_GL chosen by the caller)."""
    import imageio.v2 as imageio

    from ucat_twin.core.io import atomic_path
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario
    from ucat_twin.viz.render import render_still
    from ucat_twin.viz.options import RenderOptions

    rows, stats = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for name, t, camera in RENDER_COST_STILLS:
            sc = load_scenario(SCENARIO_DIR / f"{name}.toml")
            pics = {}
            for variant in ("before", "after"):
                opts = RenderOptions(width=size[0], height=size[1], camera=camera, **RENDER_VARIANTS[variant]["options"])
                path = Path(tmp) / f"{name}_{camera}_{variant}.png"
                render_still(sc, t, path, opts)
                pics[variant] = imageio.imread(path)[:, :, :3]
            d = np.abs(pics["before"].astype(int) - pics["after"].astype(int))
            stats.append({"scenario": name, "t": t, "camera": camera, "mean_abs": float(d.mean()),
                          "share_over_8": float((d.max(axis=2) > 8).mean())})
            gap = np.full((size[1], 6, 3), 255, np.uint8)
            rows.append(np.concatenate([pics["before"], gap, pics["after"]], axis=1))
    sep = np.full((6, rows[0].shape[1], 3), 255, np.uint8)
    image = np.concatenate([x for r in rows for x in (r, sep)][:-1], axis=0)
    out_dir.mkdir(parents=True, exist_ok=True)
    with atomic_path(out_dir / RENDER_COST_PNG) as tmp_png:
        imageio.imwrite(tmp_png, image, format="png")
    return stats


def render_cost_main(out=sys.stdout, frames: int = 150, reps: int = 3, stills: bool = True,
                     out_dir: Path = Path("renders")) -> int:
    """``bench --render-cost``: a 960 x 540 video frame's CPU by part, before the frame-cost work
    and today, and today's with each change undone alone, all measured side by side on the same
    frames in one process (:func:`measure_render_paired`), ``reps`` fresh processes (medians); the
    main job's estimate before and today and its wall time times the floor measured between them;
    and (``stills``) the side-by-side stills of :func:`render_cost_stills`."""
    import statistics

    from ucat_twin.viz.gl import use_offscreen
    from ucat_twin.viz.pool import worker_environment

    def say(text=""):
        print(text, file=out, flush=True)

    use_offscreen()
    cores = _cpus()
    t_start = time.perf_counter()
    say(f"machine: {machine_description()}")
    try:
        load = os.getloadavg()
        say(f"load   : {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (1, 5, 15 min) at the start on {cores} CPUs")
    except (AttributeError, OSError):  # pragma: no cover - not Unix
        pass
    gl_env = {"MUJOCO_GL": worker_environment()["MUJOCO_GL"], "LP_NUM_THREADS": "1"}
    floors, runs = [], []
    for _ in range(reps):
        floors.append(_measure_in_child("floor", {"seconds": 1.0, "reps": 1}, pin=True)["floor_sim_s_per_wall_s"])
        runs.append(_measure_in_child("render_paired", {"width": 960, "height": 540, "frames": frames}, env=gl_env))
    floors.append(_measure_in_child("floor", {"seconds": 1.0, "reps": 1}, pin=True)["floor_sim_s_per_wall_s"])
    F = statistics.median(floors)
    parts = ("render", "ffmpeg", "convert", "encode")
    physics = statistics.median(r["physics_cpu_ms_per_frame"] for r in runs)

    def med(name: str) -> dict:
        m = {k: statistics.median(r["setups"][name][f"{k}_cpu_ms_per_frame"] for r in runs) for k in parts}
        m["physics"] = physics
        return m

    def total(m: dict) -> float:
        return m["physics"] + m["render"] + m["encode"]

    b, a = med("before"), med("after")
    say(f"floor  : {F:.0f} simulated s per wall s (one core; median of {len(floors)}, measured before, between and "
        f"after the renders: {', '.join(f'{x:.0f}' for x in floors)})")
    say(f"frame  : 960x540 chase frame of nominal_smc, CPU ms per frame, medians of {reps} processes; in each, "
        f"every set-up renders and encodes the same {frames} frames side by side (GL: {runs[0]['gl_renderer']}, "
        "LP_NUM_THREADS=1 as a render worker)")
    say(f"{'':4}{'part':40}{'before':>8}{'after':>8}")
    for k, label in (("physics", "physics (control ticks, shared)"), ("render", "rendering (scene, GL, caption)"),
                     ("ffmpeg", "encoding: ffmpeg (x264, its conversion)"),
                     ("convert", "encoding: the writer here (yuv, pipe)")):
        say(f"{'':4}{label:40}{b[k]:8.1f}{a[k]:8.1f}")
    say(f"{'':4}{'total':40}{total(b):8.1f}{total(a):8.1f}   = {total(a) / total(b):.2f} of before")
    say("each change undone alone (today's frame with it set back; + = what the change saves):")
    for step in RENDER_STEPS:
        u = med(f"undo:{step}")
        say(f"{'':4}{RENDER_STEP_LABELS[step]:58} {total(u) - total(a):+5.1f} ms "
            f"(render {u['render'] - a['render']:+.1f}, encode {u['encode'] - a['encode']:+.1f})")
    r_b = {f"{k}_cpu_ms_per_frame": v for k, v in b.items()}
    r_a = {f"{k}_cpu_ms_per_frame": v for k, v in a.items()}
    r_b["ticks_per_frame"] = r_a["ticks_per_frame"] = runs[0]["ticks_per_frame"]
    eb, ea = estimate_main_job(r_b, cores), estimate_main_job(r_a, cores)
    say(f"main job (est.): `render --all`, {ea['scenarios']} scenarios, {ea['frames']:,} frames on {cores} cores, "
        f"report not included: {eb['wall_s'] / 60:.1f} min before, {ea['wall_s'] / 60:.1f} min after; wall x the floor "
        f"= {eb['wall_s'] * F / 1e3:,.0f}k and {ea['wall_s'] * F / 1e3:,.0f}k simulated s = "
        f"{ea['wall_s'] / eb['wall_s']:.2f} of before [target <= 0.5: "
        f"{'met' if ea['wall_s'] <= 0.5 * eb['wall_s'] else 'NOT met'}]")
    if stills:
        st = render_cost_stills(out_dir)
        say(f"stills : {out_dir.as_posix()}/{RENDER_COST_PNG} (before left, after right, 480x270):")
        for s_ in st:
            say(f"{'':4}{s_['scenario']} at {s_['t']:g} s, {s_['camera']}: mean difference {s_['mean_abs']:.2f} grey levels, "
                f"{100 * s_['share_over_8']:.1f}% of pixels off by more than 8")
    say(f"bench --render-cost took {time.perf_counter() - t_start:.0f} s")
    return 0
