"""``ucat-twin camera-survey``: what the onboard camera would see on the nominal lap.

The nominal lap runs as always (ideal sensing, the loop unchanged: the camera only watches). At
the camera's 10 Hz (every ``round(0.1 / control_period)`` ticks, ``SURVEY_RATE``) the
``hull_camera`` is rendered from the true state of that tick (fins where they are), its markers
are detected and a fix solved (:class:`ucat_twin.plant.camera.CameraSensor`, the scenario's
``[sensors.camera]``). Reported: each fix's error against the true pose at the image's time
(horizontal, depth, heading: mean, 95th percentile, max), the markers seen over time, the share
of frames that give a fix, and where the time per frame goes (render, detect, solve; wall
clock, informational: ``bench`` gives the cost figure).

Depth sweep: the lap holds 0.3 m, so it cannot say what happens deeper. For every
``SWEEP_EVERY``-th frame of the lap the robot is put at the same x, y and attitude at each depth
of ``SWEEP_DEPTHS`` (fins at rest, :func:`ucat_twin.plant.camera.place_robot`) and the frame
detected: the detection rate and the markers seen against depth answer the paper's "the tags can
no longer be detected when going deeper" (Sec. 4.1).

Writes ``OUT/camera_survey.png``, ``OUT/camera_survey.md`` and ``OUT/camera_survey.json``.
"""

from __future__ import annotations

import io
import math
import time
from pathlib import Path

import numpy as np

SURVEY_RATE = 10.0
"""Hz, the camera's frame rate in the survey (Paper, Sec. 4.1: 10 Hz)."""
SWEEP_DEPTHS = tuple(round(0.1 * k, 2) for k in range(0, 12))
"""m, robot depths of the sweep: 0 to 1.1 m (the camera 0.11 m lower; the floor at 1.3 m)."""
SWEEP_EVERY = 10
"""every how many lap frames the sweep takes a pose (about 105 poses per depth on a lap)."""
SCENARIO = "nominal_smc"


def _stats(v: np.ndarray) -> dict:
    v = np.asarray(v, float)
    if v.size == 0:
        return {"mean": None, "p95": None, "max": None}
    return {"mean": float(np.mean(v)), "p95": float(np.percentile(v, 95)), "max": float(np.max(v))}


def survey(scenario: str = SCENARIO, duration: float | None = None, *, sweep_every: int = SWEEP_EVERY,
           sweep_depths=SWEEP_DEPTHS, progress=None) -> dict:
    """The survey's numbers (see the module doc); ``duration`` shortens the lap (tests)."""
    import mujoco

    from ucat_twin.core.params import WaterParams
    from ucat_twin.plant.camera import CameraSensor, place_robot
    from ucat_twin.sim.loop import Simulation
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

    sc = load_scenario(SCENARIO_DIR / f"{scenario}.toml")
    if duration is not None:
        sc = sc.with_overrides(duration=duration)
    sim = Simulation(sc, log="none")
    params = sc.sensors.camera
    every = max(1, int(round(1.0 / (SURVEY_RATE * sc.sim.control_period))))
    frames: list[dict] = []
    cost = {"render": 0.0, "detect": 0.0, "solve": 0.0}
    with CameraSensor(sim.twin.model, params, seed=sc.seed) as cam:

        def on_tick(s):
            if s.tick_count % every:
                return
            eta = s.twin.true_state().eta
            t0 = time.perf_counter()
            img = cam.render(s.twin.data)
            t1 = time.perf_counter()
            corners, ids = cam.detect(img)
            t2 = time.perf_counter()
            fix = cam.solve(corners, ids, s.t)
            t3 = time.perf_counter()
            cost["render"] += t1 - t0
            cost["detect"] += t2 - t1
            cost["solve"] += t3 - t2
            rec = {"t": float(s.t), "eta": [float(v) for v in eta], "n_detected": 0 if ids is None else int(len(ids)),
                   "fix": None}
            if fix is not None:
                rec["fix"] = {"x": fix.x, "y": fix.y, "z": fix.z, "psi": fix.psi, "n_markers": fix.n_markers,
                              "reproj_px": fix.reproj_px, "t_ready": fix.t_ready}
            frames.append(rec)

        sim.run(on_tick=on_tick)
        lap_rejected = int(cam.rejected)  # the lap's fixes rejected by the reprojection rule
        if progress:
            progress(f"lap: {len(frames)} frames")
        # the depth sweep: the lap's poses at other depths
        model = sim.twin.model
        data = mujoco.MjData(model)
        sweep = []
        poses = [f["eta"] for f in frames[::max(1, sweep_every)]]
        for z in sweep_depths:
            n_fix, seen, err = 0, [], []
            for eta in poses:
                e = list(eta)
                e[2] = float(z)
                place_robot(model, data, e)
                corners, ids = cam.detect(cam.render(data))
                fix = cam.solve(corners, ids, 0.0)
                seen.append(0 if ids is None else len(ids))
                if fix is not None:
                    n_fix += 1
                    err.append(math.hypot(fix.x - e[0], fix.y - e[1]))
            sweep.append({"depth": float(z), "camera_height": float(WaterParams().depth - z - params.position[2]),
                          "poses": len(poses), "detection_rate": n_fix / max(1, len(poses)),
                          "markers_mean": float(np.mean(seen)) if seen else 0.0,
                          "horizontal_error": _stats(err)})
            if progress:
                progress(f"sweep depth {z:.2f} m: {n_fix}/{len(poses)} fixes")
    got = [f for f in frames if f["fix"] is not None]
    horiz = [math.hypot(f["fix"]["x"] - f["eta"][0], f["fix"]["y"] - f["eta"][1]) for f in got]
    depth = [abs(f["fix"]["z"] - f["eta"][2]) for f in got]
    head = [abs(math.degrees(math.remainder(f["fix"]["psi"] - f["eta"][5], 2 * math.pi))) for f in got]
    n = max(1, len(frames))
    return {
        "scenario": sc.name, "duration_s": float(sc.duration), "frame_rate_hz": SURVEY_RATE,
        "camera": {f: (list(v) if isinstance(v, tuple) else v) for f, v in params.__dict__.items()},
        "frames": len(frames), "fixes": len(got), "detection_rate": len(got) / n, "rejected": lap_rejected,
        "markers_seen": _stats([f["n_detected"] for f in frames]) | {"min": int(min((f["n_detected"] for f in frames),
                                                                                  default=0))},
        "horizontal_error_m": _stats(horiz), "depth_error_m": _stats(depth), "heading_error_deg": _stats(head),
        "reprojection_px": _stats([f["fix"]["reproj_px"] for f in got]), "latency_s": params.latency,
        "wall_ms_per_frame": {k: 1e3 * v / n for k, v in cost.items()},
        "sweep_every": int(sweep_every), "depth_sweep": sweep, "_frames": frames,
    }


def figure(res: dict) -> bytes:
    """The survey's figure: fix error and markers seen over the lap; detection against depth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frames = res["_frames"]
    t = np.array([f["t"] for f in frames])
    seen = np.array([f["n_detected"] for f in frames])
    got = [f for f in frames if f["fix"] is not None]
    tg = np.array([f["t"] for f in got])
    eh = np.array([1e3 * math.hypot(f["fix"]["x"] - f["eta"][0], f["fix"]["y"] - f["eta"][1]) for f in got])
    ez = np.array([1e3 * (f["fix"]["z"] - f["eta"][2]) for f in got])
    fig, ax = plt.subplots(2, 2, figsize=(11, 6.6), constrained_layout=True)
    a = ax[0, 0]
    a.plot(tg, eh, ".", ms=2.5, label="horizontal |error|")
    a.plot(tg, ez, ".", ms=2.5, label="depth error")
    a.set(xlabel="t [s]", ylabel="fix error [mm]", title=f"fix error ({len(got)} of "
          f"{len(frames)} frames give a fix)")
    a.legend(loc="upper right", fontsize=8)
    a.grid(alpha=0.3)
    a = ax[0, 1]
    a.plot(t, seen, lw=0.8)
    a.set(xlabel="t [s]", ylabel="markers detected", title="markers seen per frame")
    a.grid(alpha=0.3)
    a = ax[1, 0]
    eta = np.array([f["eta"] for f in frames])
    sc = a.scatter(eta[:, 1], eta[:, 0], c=seen, s=6, cmap="viridis")
    fig.colorbar(sc, ax=a, label="markers detected")
    a.set(xlabel="y east [m]", ylabel="x north [m]", title="where the markers were seen (true path)")
    a.set_aspect("equal")
    a.grid(alpha=0.3)
    a = ax[1, 1]
    sw = res["depth_sweep"]
    d = [s["depth"] for s in sw]
    a.plot(d, [100 * s["detection_rate"] for s in sw], "o-", label="frames with a fix [%]")
    a.set(xlabel="robot depth [m] (floor at 1.3 m)", ylabel="frames with a fix [%]", ylim=(-3, 103),
          title="detection against depth (the lap's poses at each depth)")
    a.axvline(float(np.median(eta[:, 2])), color="grey", ls=":", lw=1)
    a2 = a.twinx()
    a2.plot(d, [s["markers_mean"] for s in sw], "s--", color="C1", ms=4, label="markers per frame (mean)")
    a2.set_ylabel("markers per frame (mean)")
    h1, l1 = a.get_legend_handles_labels()
    h2, l2 = a2.get_legend_handles_labels()
    a.legend(h1 + h2, l1 + l2, loc="center left", fontsize=8)
    a.grid(alpha=0.3)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def _f(v, scale=1.0, digits=1) -> str:
    return "n/a" if v is None else f"{v * scale:.{digits}f}"


def floor_markdown() -> str:
    """One paragraph on the floor's markers, from the layout itself (the docs quote its numbers)."""
    from ucat_twin.core.params import PoolParams, WaterParams
    from ucat_twin.plant import scene
    from ucat_twin.plant.camera import ADAPTIVE_WINDOW_MIN, MIN_CELL_PX, REPROJ_REJECT_PX

    water, pool = WaterParams(), PoolParams()
    layout = scene.marker_layout(water, pool)
    big = sum(m.size == pool.big_marker for m in layout)
    small = len(layout) - big
    tex = scene.marker_floor_texture()
    cells = scene.MARKER_BITS + 2
    return (f"Floor: {len(layout)} markers, ids 0 to {len(layout) - 1} of OpenCV's `{pool.marker_dictionary}` "
            f"({scene.MARKER_BITS} x {scene.MARKER_BITS} bits in a one-cell border, {cells} cells a side): {big} of "
            f"{pool.big_marker:g} m and {small} of {pool.small_marker:g} m (the paper's total of 328 is not "
            f"{big} + {small} = {len(layout)}), on the {water.pool_x:g} m x {water.pool_y:g} m grid in "
            f"{pool.tiles[0]} x {pool.tiles[1]} tiles. Texture: {tex.shape[1]} x {tex.shape[0]} px at "
            f"{scene.FLOOR_PX_PER_M} px/m, {scene.FLOOR_PX_PER_M * pool.small_marker / cells:.0f} px per cell of a "
            f"{pool.small_marker:g} m marker and {scene.FLOOR_PX_PER_M * pool.big_marker / cells:.0f} px per cell of a "
            f"{pool.big_marker:g} m one; corners on a grid of 1/{scene.FLOOR_PX_PER_M} m. Detector: sub-pixel corners, "
            f"adaptive-threshold windows from {ADAPTIVE_WINDOW_MIN} px, candidates of at least {MIN_CELL_PX:g} px per "
            f"cell; a fix reprojecting beyond {REPROJ_REJECT_PX:g} px RMS is rejected.")


def summary_markdown(res: dict) -> str:
    """The survey's Markdown (the docs quote its numbers)."""
    cam = res["camera"]
    h, z, p = res["horizontal_error_m"], res["depth_error_m"], res["heading_error_deg"]
    lines = [
        "<!-- generated by `ucat-twin camera-survey` (ucat_twin/app/camera_survey.py); do not edit -->",
        f"Run: `{res['scenario']}`, {res['duration_s']:.2f} s, ideal sensing (the camera only watches), frames at "
        f"{res['frame_rate_hz']:.0f} Hz from the true state. Camera: {cam['width']} x {cam['height']} px, vertical "
        f"field of view {cam['fovy']:g} deg, {cam['position'][2]:.2f} m below the hull centre, looking down; "
        f"a fix needs {cam['min_markers']} markers; latency {cam['latency']:g} s.",
        "",
        floor_markdown(),
        "",
        "| frames | with a fix | markers per frame (mean / min / max) | horizontal error mean / p95 / max [mm] | "
        "depth error mean / p95 / max [mm] | heading error mean / p95 / max [deg] | reprojection RMS mean [px] |",
        "|---:|---:|---:|---:|---:|---:|---:|",
        f"| {res['frames']} | {100 * res['detection_rate']:.1f} % | {res['markers_seen']['mean']:.1f} / "
        f"{res['markers_seen']['min']} / {res['markers_seen']['max']:.0f} | {_f(h['mean'], 1e3, 2)} / "
        f"{_f(h['p95'], 1e3, 2)} / {_f(h['max'], 1e3, 2)} | {_f(z['mean'], 1e3, 2)} / {_f(z['p95'], 1e3, 2)} / "
        f"{_f(z['max'], 1e3, 2)} | {_f(p['mean'], 1, 3)} / {_f(p['p95'], 1, 3)} / {_f(p['max'], 1, 3)} | "
        f"{_f(res['reprojection_px']['mean'], 1, 2)} |",
        "",
        f"Fixes rejected by the reprojection rule on the lap: {res.get('rejected', 0)}.",
        "",
        f"Detection against depth (every {res.get('sweep_every', SWEEP_EVERY)}th frame of the lap, "
        f"{res['depth_sweep'][0]['poses'] if res['depth_sweep'] else 0} poses, at its x, y and attitude, put at each "
        f"depth, fins at rest):",
        "",
        "| robot depth [m] | camera above the floor [m] | frames with a fix | markers per frame (mean) | "
        "horizontal error p95 [mm] |",
        "|---:|---:|---:|---:|---:|",
    ]
    for s in res["depth_sweep"]:
        lines.append(f"| {s['depth']:.1f} | {s['camera_height']:.2f} | {100 * s['detection_rate']:.0f} % | "
                     f"{s['markers_mean']:.1f} | {_f(s['horizontal_error']['p95'], 1e3, 2)} |")
    w = res["wall_ms_per_frame"]
    lines += ["", f"Wall time per lap frame here (informational; `bench` gives the cost figure): render "
              f"{w['render']:.2f} ms, detect {w['detect']:.2f} ms, solve {w['solve']:.2f} ms.", ""]
    return "\n".join(lines)


def write_outputs(res: dict, out: Path) -> list[Path]:
    from ucat_twin.core.io import json_text
    from ucat_twin.report.output import write_bytes, write_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    png = figure(res)
    md = summary_markdown(res)
    js = json_text({k: v for k, v in res.items() if not k.startswith("_")})
    return [write_bytes(out / "camera_survey.png", png), write_text(out / "camera_survey.md", md),
            write_text(out / "camera_survey.json", js)]


def run_cli(out: Path, duration: float | None = None) -> int:
    """``ucat-twin camera-survey``: the survey, then its files in ``out``; progress on stderr."""
    import sys

    def progress(label):
        print(f"camera-survey: {label}", file=sys.stderr, flush=True)

    res = survey(duration=duration, progress=progress)
    for p in write_outputs(res, Path(out)):
        print(p)
    return 0


__all__ = ["SURVEY_RATE", "SWEEP_DEPTHS", "SWEEP_EVERY", "survey", "figure", "floor_markdown", "summary_markdown", "write_outputs",
           "run_cli"]
