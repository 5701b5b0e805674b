"""The start-up probe: a program that does what ``ucat-twin run SCENARIO --out OUT`` does, phase
by phase, with a clock read between the phases (started as a process by
:func:`ucat_twin.app.startup.probe`; imported by nothing, so it may import the CLI it mirrors).
Request (JSON) on stdin, result (JSON) on stdout. Only the standard library at the top: the
imports of the run path are its first timed phase.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

RUN_MODULES = ("ucat_twin.app.cli", "ucat_twin.core.io", "ucat_twin.viz.gl", "ucat_twin.sim.scenario",
               "ucat_twin.sim.modelfile", "ucat_twin.sim.loop", "ucat_twin.sim.runfolder", "ucat_twin.plant.scene",
               "tqdm", "mujoco", "numba")
"""What ``ucat-twin run`` imports (at its top or inside its functions), imported first by the
probe so that the imports are one phase; what numba imports when it first loads a kernel (its
lowering registries) stays in the numba phase."""


def _probe(t_spawn: float, t_start: float, scenario: str, out: str, duration: float | None = None,
           c_start: float | None = None) -> dict:
    """Do what ``ucat-twin run SCENARIO --out OUT [--duration D]`` does, phase by phase (wall and
    CPU clocks; ``c_start``: the CPU clock where ``t_start`` was read)."""
    c_start = time.process_time() if c_start is None else c_start
    marks = [("python", t_start, c_start)]

    def mark(name):
        marks.append((name, time.monotonic(), time.process_time()))

    import importlib

    for m in RUN_MODULES:
        importlib.import_module(m)
    mark("imports")

    from numba.core.dispatcher import Dispatcher

    numba_wall, numba_cpu, depth = [0.0], [0.0], [0]
    loads: list[tuple[str, float, float]] = []  # each kernel's first call
    original = Dispatcher.compile

    def compile_timed(self, sig):  # a kernel's first call: numba's target set up, then cache load
        depth[0] += 1
        t, c = time.monotonic(), time.process_time()
        try:
            return original(self, sig)
        finally:
            depth[0] -= 1
            if depth[0] == 0:
                dw, dc = time.monotonic() - t, time.process_time() - c
                numba_wall[0] += dw
                numba_cpu[0] += dc
                loads.append((self.py_func.__name__, dw, dc))

    Dispatcher.compile = compile_timed
    from ucat_twin.app import cli, startup
    from ucat_twin.plant import mjcf

    model_clock = [0.0, 0.0]
    compiled_model = mjcf.compiled_model

    def model_timed(**kw):
        t, c = time.monotonic(), time.process_time()
        try:
            return compiled_model(**kw)
        finally:
            model_clock[0] += time.monotonic() - t
            model_clock[1] += time.process_time() - c

    mjcf.compiled_model = model_timed
    from tqdm import tqdm

    from ucat_twin.sim.runfolder import write_run

    scenarios = cli.load_scenarios([scenario], duration)
    mark("scenario")
    sims = cli.prepare_scenarios(scenarios, keep=True, log="full")
    cli.check_writable_dir(Path(out))
    n_prepare = (numba_wall[0], numba_cpu[0])
    mark("prepare")
    sc, sim = scenarios[0], sims[0]
    with tqdm(total=sim.n_ticks, desc=sc.name, unit="tick", leave=False, disable=None, file=sys.stderr) as bar:
        result = sim.run(progress=cli._CheckedProgress(bar))
    mark("stepping")
    write_run(result, Path(out) / sc.name)
    print(cli._summary_line(sc.name, result.metrics), file=sys.stderr)
    mark("log")
    Dispatcher.compile = original
    mjcf.compiled_model = compiled_model

    phases = {"python": (t_start - t_spawn, None)}
    for (_, t0, c0), (name, t1, c1) in zip(marks, marks[1:]):
        phases[name] = (t1 - t0, c1 - c0)
    # numba's first loads happen inside prepare (the twin's reset calls the first kernel) and
    # stepping (the compiled run's kernel): their own phase, out of the two
    n_run = (numba_wall[0] - n_prepare[0], numba_cpu[0] - n_prepare[1])
    w, c = phases["prepare"]
    phases["model"] = model_clock[0], model_clock[1]
    phases["numba"] = numba_wall[0], numba_cpu[0]
    phases["prepare"] = (w - n_prepare[0] - model_clock[0], c - n_prepare[1] - model_clock[1])
    w, c = phases["stepping"]
    phases["stepping"] = (w - n_run[0], c - n_run[1])
    return {"phases": {k: list(v) for k, v in phases.items()}, "t_end": time.monotonic(),
            "simulated_s": float(sim.tick_count * sim.control_period), "complete": bool(result.complete),
            "kernels_loaded": len([k for k in startup.kernels() if k.signatures]),
            "numba_loads": [list(x) for x in loads]}


def probe_main() -> None:  # pragma: no cover - runs in the probe's process
    """The probe process: request (JSON) on stdin, result (JSON) on stdout; exits as entry() does."""
    import gc

    t_start, c_start = time.monotonic(), time.process_time()
    req = json.loads(sys.stdin.read())
    from ucat_twin.app.cli import GC_THRESHOLD0
    from ucat_twin.viz.gl import use_headless

    use_headless("run")  # as entry() does for `run`
    gc.set_threshold(GC_THRESHOLD0, *gc.get_threshold()[1:])
    result = _probe(req["t_spawn"], t_start, req["scenario"], req["out"], req.get("duration"), c_start)
    print(json.dumps(result), flush=True)
    gc.freeze()
    from ucat_twin.app.cli import FAST_EXIT_COMMANDS, exit_now

    if "run" in FAST_EXIT_COMMANDS and "coverage" not in sys.modules:  # as entry() ends `run`
        exit_now(0)
