"""``ucat-twin bench``: the twin measured against its physics floor (issue 6).

Prints, with the machine it ran on, figures each measured in its own fresh process (so no
figure inherits another's CPU pin, patched ``mj_step``, GL context or Mesa threads); the physics
figures pinned to one CPU where the OS allows, the render figures unpinned:

1. the physics floor: bare ``mj_step`` throughput of the twin's own model at its timestep
   (one Python call per step, and ``nstep`` steps per call as the twin uses it);
2. the full loop (physics, thrust model, controller plugin, logging) in simulated seconds per
   wall second, and as a fraction of the floor;
3. the controller plugin's time per control tick as a fraction of the physics time per tick;
4. render throughput through EGL at 640 x 360 and 960 x 540 (frames per second, render only and
   render + H.264 encode), today's renderer against the one before issue 10 (RENDER_VARIANTS),
   the CPU per frame of physics, rendering and encoding, the main job's wall time estimated from
   it, and optionally the whole ten-scenario main job measured;
5. peak memory (resident set size).

Figures are ratios measured within one run; absolute times drift from run to run on a shared
machine. Nothing here is asserted by a test.
"""

from __future__ import annotations

import copy
import os
import platform
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _pin_one_core() -> str:
    try:
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[-1]})
        return f"pinned to CPU {cpus[-1]} of {len(cpus)}"
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return "not pinned (no sched_setaffinity)"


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

    return (f"{cpu}; {os.cpu_count()} cores; Python {platform.python_version()}; "
            f"MuJoCo {mujoco.__version__}; numpy {np.__version__}")


def _scenario(name: str = "nominal_smc", duration: float | None = None):
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

    sc = load_scenario(SCENARIO_DIR / f"{name}.toml")
    return sc.with_overrides(duration=duration) if duration is not None else sc


def measure_floor(seconds: float = 2.0) -> dict:
    """Bare mj_step throughput of the twin's model with the fins flapping (state taken from a
    twin that has run one second under a nominal command)."""
    import mujoco

    from ucat_twin.core.types import FinCommand
    from ucat_twin.plant.twin import Twin

    twin = Twin()
    twin.command(FinCommand(np.full(4, 0.8), np.zeros(4)))
    for _ in range(100):
        twin.advance()
    m = twin.model
    d = copy.copy(twin.data)
    n = twin.n_substeps
    # one Python call per physics step
    steps = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds / 2:
        for _ in range(500):
            mujoco.mj_step(m, d)
        steps += 500
    per_call = (time.perf_counter() - t0) / steps
    # n steps per call (as the twin advances one control period)
    d = copy.copy(twin.data)
    calls = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds / 2:
        for _ in range(100):
            mujoco.mj_step(m, d, nstep=n)
        calls += 100
    per_step_n = (time.perf_counter() - t0) / (calls * n)
    dt = m.opt.timestep
    return {
        "timestep_s": dt,
        "substeps_per_tick": n,
        "steps_per_s": 1.0 / per_call,
        "steps_per_s_nstep": 1.0 / per_step_n,
        "sim_s_per_wall_s": dt / per_call,
        "sim_s_per_wall_s_nstep": dt / per_step_n,
    }


class _Timed:
    """Wraps a bound method and accumulates its wall time."""

    def __init__(self, fn):
        self.fn = fn
        self.total = 0.0
        self.calls = 0

    def __call__(self, *a, **k):
        t0 = time.perf_counter()
        try:
            return self.fn(*a, **k)
        finally:
            self.total += time.perf_counter() - t0
            self.calls += 1


def measure_loop(duration: float = 20.0, name: str = "nominal_smc") -> dict:
    """The full loop of a scenario, with its parts timed inside the same run."""
    import mujoco

    from ucat_twin.sim.loop import Simulation

    sim = Simulation(_scenario(name, duration))
    step = _Timed(sim.controller.step)
    advance = _Timed(sim.twin.advance)
    mj = _Timed(mujoco.mj_step)
    sim.controller.step = step
    sim.twin.advance = advance
    import ucat_twin.plant.twin as twin_module

    saved = getattr(twin_module, "mujoco").mj_step
    twin_module.mujoco.mj_step = mj  # the twin calls mujoco.mj_step through its module
    try:
        t0 = time.perf_counter()
        result = sim.run()
        wall = time.perf_counter() - t0
    finally:
        twin_module.mujoco.mj_step = saved
    ticks = sim.tick_count
    sim_time = ticks * sim.control_period
    return {
        "scenario": name,
        "simulated_s": sim_time,
        "wall_s": wall,
        "sim_s_per_wall_s": sim_time / wall,
        "tick_us": 1e6 * wall / ticks,
        "plugin_us_per_tick": 1e6 * step.total / ticks,
        "advance_us_per_tick": 1e6 * advance.total / ticks,
        "mj_step_us_per_tick": 1e6 * mj.total / ticks,
        "rest_us_per_tick": 1e6 * (wall - step.total - advance.total) / ticks,
        "complete": result.complete,
    }


RENDER_VARIANTS = {
    # the renderer as it was before issue 10: skybox and translucent slab drawn, the model's
    # 1920 x 1080 offscreen buffer, x264 "veryfast", llvmpipe with its default threads
    "before": {"options": {"skybox": True, "water_slab": True, "offscreen": "model", "preset": "veryfast"},
               "env": {"LP_NUM_THREADS": None}},
    # today's defaults, as a render worker runs them (LP_NUM_THREADS=1, see viz.pool)
    "after": {"options": {}, "env": {"LP_NUM_THREADS": "1"}},
}
"""The render set-ups bench compares, each measured in its own process."""


def measure_render(width: int, height: int, frames: int = 120, variant: str = "after") -> dict:
    """Frames per second of the renderer (EGL) on a nominal run: render only, and render +
    H.264 encode, the simulation advanced one frame period between frames (timed apart), with
    the CPU seconds per frame of each part (this process for physics and rendering, its ffmpeg
    child for the encoding). Call it in a fresh process: the GL backend and LP_NUM_THREADS are
    fixed when MuJoCo and Mesa load."""
    from ucat_twin.sim.loop import Simulation
    from ucat_twin.viz.frames import FrameRenderer
    from ucat_twin.viz.options import RenderOptions
    from ucat_twin.viz.video import open_writer

    sim = Simulation(_scenario("nominal_smc", duration=frames / 30.0 + 1.0))
    opts = RenderOptions(width=width, height=height, fps=30, **RENDER_VARIANTS[variant]["options"])
    fr = FrameRenderer(sim, opts)
    ticks_per_frame = max(1, int(round(1.0 / (30 * sim.control_period))))
    render_t = encode_t = physics_t = 0.0
    render_cpu = physics_cpu = 0.0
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
    encode_cpu = (children1.ru_utime + children1.ru_stime) - (children0.ru_utime + children0.ru_stime)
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
    }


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


def peak_memory_mib() -> dict:
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    return {"self_mib": own, "children_mib": children}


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


def _child_main() -> None:  # pragma: no cover - runs in the measurement process
    import json

    req = json.loads(sys.stdin.read())
    result: dict = {}
    if req.get("pin"):
        result["pin"] = _pin_one_core()
    fn = {"floor": measure_floor, "loop": measure_loop, "render": measure_render}[req["what"]]
    try:
        result.update(fn(**req["kwargs"]))
    except Exception as err:  # noqa: BLE001 - reported by the parent as "unavailable"
        result = {"error": f"{type(err).__name__}: {err}"}
    print(json.dumps(result), flush=True)


def main(quick: bool = False, main_job: bool = False, out=sys.stdout) -> int:
    """Print the figures, each measured in its own process (see _measure_in_child)."""
    from ucat_twin.viz.gl import use_offscreen
    from ucat_twin.viz.pool import worker_environment

    def say(text=""):
        print(text, file=out, flush=True)

    use_offscreen()  # the render measurements' backend: egl unless the user chose one
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    say(f"machine: {machine_description()}")
    floor = _measure_in_child("floor", {"seconds": 0.5 if quick else 3.0}, pin=True)
    say(f"process: each figure in its own process; physics figures {floor.get('pin', 'not pinned')}")
    say(f"1. physics floor   : {floor['steps_per_s']:,.0f} mj_step/s at dt = {floor['timestep_s'] * 1e3:g} ms "
        f"= {floor['sim_s_per_wall_s']:.0f} simulated s per wall s (one call per step); "
        f"{floor['steps_per_s_nstep']:,.0f} steps/s = {floor['sim_s_per_wall_s_nstep']:.0f} sim s/wall s "
        f"with nstep={floor['substeps_per_tick']} per call")
    loop = _measure_in_child("loop", {"duration": 5.0 if quick else 30.0}, pin=True)
    frac = loop["sim_s_per_wall_s"] / floor["sim_s_per_wall_s"]
    frac_n = loop["sim_s_per_wall_s"] / floor["sim_s_per_wall_s_nstep"]
    say(f"2. full loop       : {loop['sim_s_per_wall_s']:.1f} simulated s per wall s ({loop['scenario']}, "
        f"{loop['simulated_s']:.0f} s simulated) = {frac:.2f} of the floor (one call per step), "
        f"{frac_n:.2f} of the nstep floor [target >= 100 sim s/wall s and >= 0.7]")
    say(f"   per tick        : {loop['tick_us']:.0f} us = plugin {loop['plugin_us_per_tick']:.0f} + twin.advance "
        f"{loop['advance_us_per_tick']:.0f} (of which mj_step {loop['mj_step_us_per_tick']:.0f}) + loop/log/measure "
        f"{loop['rest_us_per_tick']:.0f}")
    ctl_frac = loop["plugin_us_per_tick"] / loop["mj_step_us_per_tick"]
    say(f"3. controller      : {loop['plugin_us_per_tick']:.0f} us per control tick = {ctl_frac:.2f} x the physics "
        f"time per tick ({loop['mj_step_us_per_tick']:.0f} us of mj_step), "
        f"{loop['plugin_us_per_tick'] / loop['advance_us_per_tick']:.2f} x twin.advance")
    gl_env = {"MUJOCO_GL": worker_environment()["MUJOCO_GL"]}
    measured: dict[tuple[int, int], dict] = {}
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
            r = got["after"]
            measured[(w, h)] = r
            line = (f"4. render {r['size']:>8}: {r['render_fps']:.0f} frames/s rendering, {r['render_encode_fps']:.0f} "
                    f"frames/s with H.264 encoding (GL: {r['gl_renderer']})")
            if "before" in got:
                b = got["before"]
                line += (f"; before issue 10: {b['render_fps']:.0f} and {b['render_encode_fps']:.0f} "
                         f"= {r['render_fps'] / b['render_fps']:.2f}x and "
                         f"{r['render_encode_fps'] / b['render_encode_fps']:.2f}x")
            say(line + (" [target >= 60 at 640x360]" if w == 640 else ""))
            say(f"   render process  : on {r['cpus']} of {cores} CPUs (not pinned), LP_NUM_THREADS="
                f"{RENDER_VARIANTS['after']['env']['LP_NUM_THREADS']} as in a render worker")
            cpu = " + ".join(f"{k} {r[f'{k}_cpu_ms_per_frame']:.1f}" for k in ("physics", "render", "encode"))
            say(f"   CPU per frame   : {cpu} ms" + (
                "; before: " + " + ".join(f"{k} {got['before'][f'{k}_cpu_ms_per_frame']:.1f}"
                                         for k in ("physics", "render", "encode")) + " ms"
                if "before" in got else ""))
    if (960, 540) in measured:
        est = estimate_main_job(measured[(960, 540)], cores)
        parts = ", ".join(f"{k} {v / 60:.1f}" for k, v in est["cpu_s"].items())
        before = ""
        if (960, 540, "before") in measured:
            before = f"; before issue 10: {estimate_main_job(measured[(960, 540, 'before')], cores)['wall_s'] / 60:.1f} min"
        say(f"   main job (est.) : {est['wall_s'] / 60:.1f} min wall for `render --all` ({est['scenarios']} scenarios, "
            f"{est['frames']:,} frames at 960x540 on {cores} cores; CPU min: {parts}; report not included{before}) "
            "[target <= 8 min]")
    if main_job and not quick:
        mj = measure_main_job()
        say(f"   main job        : {mj['total_s']:.0f} s wall (render {mj['render_s']:.0f} s on all cores, report "
            f"{mj['report_s']:.0f} s){'' if mj['ok'] else ' [a run failed]'}")
    mem = peak_memory_mib()
    say(f"5. peak memory     : {mem['self_mib']:.0f} MiB resident (this process), "
        f"{mem['children_mib']:.0f} MiB (largest measurement process)")
    return 0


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
    ideal = floor["sim_s_per_wall_s_nstep"] * r["workers"]
    say(f"campaign          : {r['laps']} one-lap runs on {r['workers']} worker processes in {r['wall_s']:.0f} s wall "
        f"= {r['sim_s_per_wall_s']:.1f} simulated s per wall s ({r['core_s_per_lap']:.2f} core-s per lap, "
        f"{r['errors']} errors)")
    say(f"   vs floor x cores: mj_step floor {floor['sim_s_per_wall_s_nstep']:.0f} sim s/wall s (nstep) x "
        f"{r['workers']} = {ideal:.0f}: ratio {r['sim_s_per_wall_s'] / ideal:.3f} [target >= 0.8]")
    fl, fc = floor["sim_s_per_wall_s_nstep"], floor_cpu["sim_s_per_cpu_s"]
    say(f"   in the batches  : {r['batch_sim_s_per_core_s']:.0f} sim s per core-s of wall time = "
        f"{r['batch_sim_s_per_core_s'] / fl:.3f} of the floor; {r['batch_sim_s_per_cpu_s']:.0f} per CPU-s against "
        f"the floor's {fc:.0f} per CPU-s = {r['batch_sim_s_per_cpu_s'] / fc:.3f} (lockstep batches of at most "
        f"{BATCH_MAX}, twins built and stepped; per CPU-s is what other jobs on the cores do not change; the "
        "driver's wall beyond the batches: cluster start-up, Dask, the last chunks' tail)")
    return 0
