"""Start-up of a command: warming numba's cache (``ucat-twin warm``) and the start-up figures of
``ucat-twin bench`` (a command's time by phase, the CLI lap against the physics floor, the first
run with numba's cache cold).

Every per-tick equation is a numba kernel compiled at its first call and kept in numba's cache
(``cache=True``, :mod:`ucat_twin.core.jit`): beside the package's modules, or in numba's user
cache where the package folder is read-only, or in ``NUMBA_CACHE_DIR`` when that is set. The
first command after an install compiles the kernels it calls; :func:`warm` compiles every kernel
of every path (a run compiled between events, tick by tick as ``render`` and ``view`` step, and
lockstep batches as campaigns step them) so that no later command compiles anything.

Numba's ahead-of-time compiler (``numba.pycc``) does not fit: it is deprecated, and the engine's
compiled run calls MuJoCo's C ``mj_step`` through a function pointer found at run time
(ucat_twin.plant.mjc), which an extension module built ahead of time cannot take as a global.

The probe that times a ``run`` phase by phase is a program of its own
(:mod:`ucat_twin.app.startup_probe`, started as a process, imported by nothing); this module and
the probe import only the standard library at their top, so the probe measures the imports of
the command, not its own.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

WARM_DURATION = 0.3
"""s simulated per scenario by :func:`warm` (a scheduled fault later than that moves to mid-run)."""

STARTUP_TARGET_S = 1.0
"""s, warm start-up of ``run`` (everything but stepping), the target printed beside the figure."""
CLI_LAP_TARGET = 0.25
"""A full ``ucat-twin run`` lap (start-up, stepping, log, exit) as a fraction of the floor: target."""
STARTUP_SCENARIO = "fr_smc"
"""The scenario of the start-up figures: one lap, full log, as ``ucat-twin run`` writes it."""
STARTUP_FILE = "bench_startup"
"""renders/bench_startup.md and .json: the start-up figures of the last bench (docs include them)."""


# -- warm -------------------------------------------------------------------------------------
def shortened(path: Path, duration: float, seed: int | None = None, source: str | None = None):
    """The scenario file at ``path`` cut to ``duration`` s, a fault scheduled at or after the new
    end moved to mid-run (so that its fault paths run too); ``seed`` replaces its seed; ``source``
    names it in errors (default "NAME (warm)"). ``warm`` and ``bench`` build their short runs here."""
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario, scenario_from_dict

    data = load_scenario(path).to_dict()
    data["duration"] = float(duration)
    if seed is not None:
        data["seed"] = int(seed)
    period = float(data.get("sim", {}).get("control_period", 0.01))
    for f in data.get("faults", []):
        if f["time"] >= duration:
            f["time"] = round(duration / 2 / period) * period
    return scenario_from_dict(data, source=source or f"{path.name} (warm)", base_dir=SCENARIO_DIR)


def kernels() -> list:
    """Every numba kernel (dispatcher) of the package's imported modules."""
    from numba.core.dispatcher import Dispatcher

    seen, out = set(), []
    for name, mod in list(sys.modules.items()):
        if not name.startswith("ucat_twin.") or mod is None:
            continue
        for obj in list(vars(mod).values()):
            if isinstance(obj, Dispatcher) and id(obj) not in seen:
                seen.add(id(obj))
                out.append(obj)
    return out


def warm(duration: float = WARM_DURATION) -> dict:
    """Compile every kernel into numba's cache (or load it from there): every shipped scenario
    run briefly as ``run`` runs it (a batch of one, compiled between events), one of them tick by
    tick (``render`` and ``view``), and every group of scenarios sharing a model as one lockstep
    batch (campaigns) in each log mode; first the package's modules are byte-compiled
    (:func:`compile_package`). Returns {"kernels", "compiled", "loaded", "seconds", "cache",
    "bytecode"}: ``compiled`` counts the kernel signatures numba had to compile, ``loaded`` those
    it found in its cache, ``bytecode`` whether every module has its ``.pyc``."""
    t0 = time.perf_counter()
    compiled_modules = compile_package()
    from ucat_twin.sim.engine import Engine
    from ucat_twin.sim.loop import Simulation
    from ucat_twin.sim.scenario import SCENARIO_DIR

    scenarios = [shortened(p, duration) for p in sorted(SCENARIO_DIR.glob("*.toml"))]
    groups: dict[tuple, list] = {}
    for sc in scenarios:
        sim = Simulation(sc)
        sim.run()
        groups.setdefault((sim.twin.model_key, sc.sim.control_period), []).append(sc)  # one engine, one model
    sim = Simulation(scenarios[0])
    while not sim.done:  # the tick-by-tick path of render and view
        sim.tick()
    for group in groups.values():
        if len(group) > 1:
            Engine(group, log="none").run()
            Engine(group[:2], log="decimated").run()
            Engine(group[:2], log="full").run()
    found = kernels()
    compiled = sum(sum(k.stats.cache_misses.values()) for k in found)
    loaded = sum(sum(k.stats.cache_hits.values()) for k in found)
    return {"kernels": len(found), "compiled": compiled, "loaded": loaded,
            "seconds": time.perf_counter() - t0, "cache": cache_location(), "bytecode": compiled_modules}


def compile_package() -> bool:
    """Byte-compile the package's modules where no up-to-date ``.pyc`` is kept (what an install
    from a wheel does; an editable install, or Python run with ``PYTHONDONTWRITEBYTECODE``, leaves
    it to each import, which then compiles every module from source in every process). Returns
    whether every module has its ``.pyc`` now (False where the package folder is read-only)."""
    import compileall

    import ucat_twin

    return bool(compileall.compile_dir(str(Path(ucat_twin.__file__).parent), quiet=2, workers=1))


def cache_location() -> str:
    """Where numba keeps this package's kernels (the folder of the engine's compiled run)."""
    from ucat_twin.sim import engine

    cache = getattr(engine.run_single_kernel, "_cache", None)
    path = getattr(cache, "cache_path", None) or getattr(cache, "_cache_path", None)
    return str(path) if path else "numba's cache (location unknown)"


def warm_cli() -> int:
    """``ucat-twin warm``: :func:`warm`, one line of what it did."""
    r = warm()
    print(f"warm: {r['kernels']} kernels ready in {r['seconds']:.1f} s ({r['compiled']} signatures compiled now, "
          f"{r['loaded']} loaded from the cache); cache: {r['cache']}; the package's modules "
          f"{'byte-compiled' if r['bytecode'] else 'not byte-compiled (folder read-only)'}")
    return 0


# -- the figures (bench) ----------------------------------------------------------------------
def _pin(cpu: int | None):
    if cpu is None:
        return None

    def pre():
        try:
            os.sched_setaffinity(0, {cpu})
        except (AttributeError, OSError):  # pragma: no cover - not Linux
            pass

    return pre


def _child_env(extra: dict | None = None) -> dict:
    import ucat_twin

    env = dict(os.environ)
    root = str(Path(ucat_twin.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in [env.get("PYTHONPATH")] if p])
    env.update(extra or {})
    return env


def cli_lap(scenario: str, out: Path, *, cpu: int | None = None, env: dict | None = None,
            args: tuple = ()) -> dict:
    """One ``python -m ucat_twin run SCENARIO --out OUT`` as a user runs it, timed from the
    parent: wall from before the process is started to after it ended, CPU of the child."""
    import subprocess

    r0, t0 = os.times(), time.monotonic()
    p = subprocess.run([sys.executable, "-m", "ucat_twin", "run", scenario, "--out", str(out), *args],
                       capture_output=True, text=True, env=_child_env(env), preexec_fn=_pin(cpu), timeout=900)
    t1, r1 = time.monotonic(), os.times()
    if p.returncode != 0:
        tail = (p.stderr or p.stdout).strip().splitlines()[-1:] or [f"exit {p.returncode}"]
        raise RuntimeError(f"ucat-twin run {scenario} failed: {tail[0]}")
    return {"wall_s": t1 - t0,
            "cpu_s": (r1.children_user - r0.children_user) + (r1.children_system - r0.children_system)}


def probe(scenario: str, out: Path, *, cpu: int | None = None, env: dict | None = None,
          duration: float | None = None) -> dict:
    """The phases of one ``run`` (ucat_twin.app.startup_probe, a program of its own, in a fresh
    process); "exit" is measured here."""
    import subprocess

    code = "from ucat_twin.app.startup_probe import probe_main; probe_main()"
    t_spawn = time.monotonic()
    r0 = os.times()
    p = subprocess.run([sys.executable, "-c", code], input=json.dumps({"t_spawn": t_spawn, "scenario": scenario,
                       "out": str(out), "duration": duration}), capture_output=True, text=True, env=_child_env(env),
                       preexec_fn=_pin(cpu), timeout=900)
    t_exit, r1 = time.monotonic(), os.times()
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if p.returncode != 0 or not lines:
        tail = (p.stderr or p.stdout).strip().splitlines()[-1:] or [f"exit {p.returncode}"]
        raise RuntimeError(f"start-up probe failed: {tail[0]}")
    r = json.loads(lines[-1])
    r["phases"]["exit"] = [t_exit - r["t_end"], None]
    r["wall_s"] = t_exit - t_spawn
    r["cpu_s"] = (r1.children_user - r0.children_user) + (r1.children_system - r0.children_system)
    return r


PHASES = ("python", "imports", "scenario", "model", "numba", "prepare", "stepping", "log", "exit")
PHASE_TEXT = {
    "python": "Python itself: interpreter, site, the entry point",
    "imports": "imports: the CLI, NumPy, MuJoCo, numba, the package's run path",
    "scenario": "the scenario file read and validated",
    "model": "the robot and pool model compiled (MjSpec; scene textures from models/)",
    "numba": "numba: its CPU target set up at the first kernel call, every kernel loaded from the cache",
    "prepare": "the rest of the set-up: twin, controller, engine, the output folder checked",
    "stepping": "stepping: the lap itself (compiled run, full log rows in memory)",
    "log": "log.csv and metrics.json formatted and written",
    "exit": "the interpreter's exit",
}


def measure_startup(scenario: str = STARTUP_SCENARIO, reps: int = 3, cold: bool = True, cpu: int | None = None,
                    floor=None) -> dict:
    """The start-up figures: the phases of ``run`` (the probe least disturbed of ``reps``, by CPU
    time), the real CLI lap (best of ``reps``, wall and CPU), the floor around them (``floor``: a
    callable giving the floor's simulated s per wall s and per CPU s), and with ``cold`` the
    first lap with numba's cache empty (a fresh NUMBA_CACHE_DIR), ``ucat-twin warm`` from an
    empty cache, and a lap after it."""
    import tempfile

    out: dict = {"scenario": scenario, "reps": reps, "bytecode": compile_package()}  # as after an install
    with tempfile.TemporaryDirectory(prefix="ucat-startup-") as tmp:
        tmp = Path(tmp)
        cli_lap(scenario, tmp / "runs", cpu=cpu)  # everything in the OS's file cache and numba's
        before = floor() if floor else None
        laps = [cli_lap(scenario, tmp / "runs", cpu=cpu) for _ in range(reps)]
        probes = [probe(scenario, tmp / "probe", cpu=cpu) for _ in range(reps)]
        after = floor() if floor else None
        out["lap_wall_s"] = min(x["wall_s"] for x in laps)
        out["lap_cpu_s"] = min(x["cpu_s"] for x in laps)
        best = min(probes, key=lambda r: r["cpu_s"])
        out["probe"] = best
        out["simulated_s"] = best["simulated_s"]
        if before and after:
            out["floor_wall"] = (before[0] + after[0]) / 2
            out["floor_cpu"] = (before[1] + after[1]) / 2
        if cold:
            cache = tmp / "numba-cold"
            env = {"NUMBA_CACHE_DIR": str(cache)}
            out["cold_lap"] = cli_lap(scenario, tmp / "cold", cpu=cpu, env=env)
            out["cold_lap_warm_after"] = cli_lap(scenario, tmp / "cold", cpu=cpu, env=env)
            import subprocess

            cache2 = tmp / "numba-warm"
            t0, r0 = time.monotonic(), os.times()
            p = subprocess.run([sys.executable, "-m", "ucat_twin", "warm"], capture_output=True, text=True,
                               env=_child_env({"NUMBA_CACHE_DIR": str(cache2)}), preexec_fn=_pin(cpu), timeout=1800)
            t1, r1 = time.monotonic(), os.times()
            if p.returncode != 0:
                raise RuntimeError(f"ucat-twin warm failed: {(p.stderr or p.stdout).strip()[-300:]}")
            out["warm_cmd"] = {"wall_s": t1 - t0, "cpu_s": (r1.children_user - r0.children_user)
                               + (r1.children_system - r0.children_system), "line": p.stdout.strip()}
            out["after_warm_lap"] = cli_lap(scenario, tmp / "cold", cpu=cpu, env={"NUMBA_CACHE_DIR": str(cache2)})
    return out


def _shared_note(r: dict) -> str:
    """A note when the laps had the CPU for less than 90% of their wall time (a shared machine)."""
    share = r["lap_cpu_s"] / r["lap_wall_s"]
    if share >= 0.9:
        return ""
    return (f"; the CPU was shared (the lap on CPU {100 * share:.0f}% of its wall time): the CPU-time ratio "
            "and the CPU column are the steadier figures")


def startup_lines(r: dict) -> list[str]:
    """The bench's lines for :func:`measure_startup`'s result (targets beside the figures)."""
    ph = r["probe"]["phases"]
    start_wall = sum(ph[k][0] for k in PHASES if k != "stepping")
    lines = []
    lap, sim = r["lap_wall_s"], r["simulated_s"]
    if "floor_wall" in r:
        ratio, ratio_cpu = sim / lap / r["floor_wall"], sim / r["lap_cpu_s"] / r["floor_cpu"]
        lines.append(f"6. CLI lap         : `ucat-twin run {r['scenario']}` ({sim:.1f} s simulated, full log, a fresh "
                     f"process) {lap:.2f} s wall, {r['lap_cpu_s']:.2f} CPU s (best of {r['reps']}) = {ratio:.2f} "
                     f"of the floor by wall time, {ratio_cpu:.2f} by CPU time (floor here "
                     f"{r['floor_wall']:.0f} sim s/wall s) [target >= {CLI_LAP_TARGET}: "
                     f"{'met' if ratio >= CLI_LAP_TARGET else 'NOT met'} by wall time, "
                     f"{'met' if ratio_cpu >= CLI_LAP_TARGET else 'NOT met'} by CPU time]{_shared_note(r)}")
    parts = ", ".join(f"{k} {ph[k][0]:.2f}" for k in PHASES)
    start_cpu = sum(ph[k][1] for k in PHASES if k != "stepping" and ph[k][1] is not None)
    lines.append(f"   start-up        : {start_wall:.2f} s wall, {start_cpu:.2f} CPU s (everything but stepping, "
                 "warm cache; Python's start and the exit by wall time only) "
                 f"[target <= {STARTUP_TARGET_S}: {'met' if start_wall <= STARTUP_TARGET_S else 'NOT met'}]; "
                 f"by phase (s wall): {parts}; the probe's whole lap {r['probe']['wall_s']:.2f} s against "
                 f"the CLI's {lap:.2f} s")
    loads = r["probe"].get("numba_loads") or []
    if loads:
        first, rest = loads[0], loads[1:]
        lines.append(f"   numba           : {ph['numba'][0]:.2f} s wall, {ph['numba'][1]:.2f} CPU s = the first kernel "
                     f"call ({first[0]}: numba sets up its CPU target, then loads it) {first[1]:.2f} s, "
                     f"{first[2]:.2f} CPU s + {len(rest)} more kernels loaded from the cache "
                     f"{sum(x[1] for x in rest):.2f} s, {sum(x[2] for x in rest):.2f} CPU s")
    if "cold_lap" in r:
        lines.append(f"   cold cache      : the first run after an install (numba's cache empty) "
                     f"{r['cold_lap']['wall_s']:.1f} s wall, {r['cold_lap']['cpu_s']:.1f} CPU s (it compiles the "
                     f"run's kernels), the next {r['cold_lap_warm_after']['wall_s']:.2f} s; `ucat-twin warm` "
                     f"from an empty cache {r['warm_cmd']['wall_s']:.1f} s wall, {r['warm_cmd']['cpu_s']:.1f} CPU s, "
                     f"then a run {r['after_warm_lap']['wall_s']:.2f} s")
    return lines


def startup_markdown(r: dict, machine: str, load: str) -> str:
    """renders/bench_startup.md: the figures as tables (docs/startup.md includes the file)."""
    ph = r["probe"]["phases"]
    lap, sim = r["lap_wall_s"], r["simulated_s"]
    start_wall = sum(ph[k][0] for k in PHASES if k != "stepping")
    start_cpu = sum(ph[k][1] for k in PHASES if k != "stepping" and ph[k][1] is not None)
    rows = ["| phase | wall s | CPU s | what |", "|---|---|---|---|"]
    for k in PHASES:
        w, c = ph[k]
        rows.append(f"| {k} | {w:.3f} | {'' if c is None else f'{c:.3f}'} | {PHASE_TEXT[k]} |")
    rows.append(f"| **start-up** (all but stepping) | **{start_wall:.3f}** | {start_cpu:.3f} | target <= "
                f"{STARTUP_TARGET_S} s: **{'met' if start_wall <= STARTUP_TARGET_S else 'not met'}** |")
    when = r.get("measured_at") or time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    text = [f"Measured by `ucat-twin bench` on {when}: {machine}; "
            f"load {load}.", "",
            f"`ucat-twin run {r['scenario']}` ({sim:.1f} s simulated, full log), phase by phase (the probe that "
            f"does what `run` does, timed; the run least disturbed of {r['reps']} by CPU time; Python's own start "
            "and the exit have no CPU figure of their own):", "", *rows, ""]
    loads = r["probe"].get("numba_loads") or []
    if loads:
        first, rest = loads[0], loads[1:]
        text += [f"Of the numba phase, the first kernel call (`{first[0]}`, in the twin's reset: numba sets up its "
                 f"CPU target, its typing and lowering registries, then loads the kernel) took {first[1]:.3f} s wall, "
                 f"{first[2]:.3f} CPU s; the {len(rest)} other kernels of the run loaded from the cache in "
                 f"{sum(x[1] for x in rest):.3f} s wall, {sum(x[2] for x in rest):.3f} CPU s.", ""]
    if "floor_wall" in r:
        ratio, ratio_cpu = sim / lap / r["floor_wall"], sim / r["lap_cpu_s"] / r["floor_cpu"]
        text += ["| figure | measured | target |", "|---|---|---|",
                 f"| CLI lap, `ucat-twin run {r['scenario']}` as a user runs it (best of {r['reps']}) | {lap:.2f} s "
                 f"wall, {r['lap_cpu_s']:.2f} CPU s | |",
                 f"| its rate against the bare `mj_step` floor ({r['floor_wall']:.0f} sim s per wall s here) | "
                 f"**{ratio:.2f}** by wall time, {ratio_cpu:.2f} by CPU time | >= {CLI_LAP_TARGET}: "
                 f"**{'met' if ratio >= CLI_LAP_TARGET else 'not met'}** by wall time, "
                 f"**{'met' if ratio_cpu >= CLI_LAP_TARGET else 'not met'}** by CPU time{_shared_note(r)} |"]
        if "cold_lap" in r:
            text += [f"| first run after an install (numba's cache empty) | {r['cold_lap']['wall_s']:.1f} s wall, "
                     f"{r['cold_lap']['cpu_s']:.1f} CPU s; the next run {r['cold_lap_warm_after']['wall_s']:.2f} s | |",
                     f"| `ucat-twin warm` from an empty cache | {r['warm_cmd']['wall_s']:.1f} s wall, "
                     f"{r['warm_cmd']['cpu_s']:.1f} CPU s; then a run {r['after_warm_lap']['wall_s']:.2f} s | |"]
        text.append("")
    return "\n".join(text)
