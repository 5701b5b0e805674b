"""The ``ucat-twin`` command line (also ``python -m ucat_twin``).

Exit codes: 0 success; 1 a failure of the simulation or of the world (the run diverged, a full
disk, no permission); 2 bad input (scenario, option, path, model file); 128 + N after signal N
(130 SIGINT, 143 SIGTERM, 129 SIGHUP). Every error is one line naming what failed (file, field,
value and what is allowed; or the path and the cause), never a traceback. All input of every
scenario of a command, down to its compiled model, is checked before anything is written.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ucat_twin.core.constants import CAMERAS, DEFAULT_DECIMATE, LOG_MODES, RENDER_SIZE_MAX, RENDER_SIZE_MIN
from ucat_twin.core.constants import CAMPAIGN_MAX_SAMPLES, CONNECT_TIMEOUT_S, WORKERS_PER_CORE
from ucat_twin.sim.runfolder import LOG_FILE, METRICS_FILE, RUNS_SUBDIR, is_run_folder

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2

RENDERS_DIR = Path("renders")
"""Default output folder of render and report: renders/ in the current directory (never the install)."""


class BadInput(Exception):
    """A command-line input problem: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse's own errors: exit 2 with the usage line
        self.print_usage(sys.stderr)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _shown(arg: str, limit: int = 80) -> str:
    """A command-line argument for a message: repr, shortened when very long."""
    text = repr(arg)
    return text if len(text) <= limit else f"{text[:limit - 5]}...' ({len(arg)} characters)"


def resolve_scenario_path(arg: str) -> Path:
    """A scenario argument: a path to a TOML file, or a name of a file in scenarios/."""
    from ucat_twin.sim.scenario import SCENARIO_DIR

    p = Path(arg)
    try:
        if p.suffix == ".toml" or p.exists() or os.sep in arg:
            return p
        cand = SCENARIO_DIR / f"{arg}.toml"
        if cand.exists():
            return cand
    except (OSError, ValueError) as err:  # e.g. ENAMETOOLONG, an embedded NUL
        cause = getattr(err, "strerror", None) or str(err)
        raise BadInput(f"scenario {_shown(arg)}: not a usable path ({cause})") from None
    names = sorted(q.stem for q in SCENARIO_DIR.glob("*.toml"))
    import difflib

    close = difflib.get_close_matches(arg, names, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise BadInput(f"scenario {_shown(arg)}: no such file or scenario name{hint} (see 'ucat-twin list')")


def load_scenarios(args_list, duration=None, seed=None):
    """Every scenario of the command, validated; two with one name (their outputs would
    overwrite each other) are refused."""
    from ucat_twin.sim.scenario import load_scenario

    out = []
    by_name: dict[str, str] = {}
    for a in args_list:
        sc = load_scenario(resolve_scenario_path(a))
        if duration is not None or seed is not None:
            sc = sc.with_overrides(duration=duration, seed=seed)
        if sc.name in by_name:
            raise BadInput(f"scenarios {_shown(by_name[sc.name])} and {_shown(a)} both have the name "
                           f"{sc.name!r}: their outputs would overwrite each other (set a distinct name)")
        by_name[sc.name] = a
        out.append(sc)
    return out


def prepare_scenarios(scenarios, *, keep: bool, log: str = "full"):
    """Build every scenario's Simulation (robot model, pool, controller) before anything is
    written, so a broken ``[model] path`` of any of them stops the command first (one line,
    exit 2). ``keep``: return the Simulations (run uses them); else only the scenarios with
    their own model are built (render's workers build their own)."""
    from ucat_twin.sim.modelfile import prepare

    sims = []
    for sc in scenarios:
        if keep:
            sims.append(prepare(sc, log=log))
        elif sc.model.path is not None:
            prepare(sc)
    return sims


def check_writable_dir(path: Path, what: str = "--out") -> list[Path]:
    """Create ``path`` if needed and check it can be written; returns the folders it created
    (to remove again if nothing is written). BadInput (exit 2) for a path that cannot be a
    folder, OutputError (exit 1) when the world refuses (no permission, read-only, full)."""
    import errno

    from ucat_twin.core.errors import OutputError
    from ucat_twin.core.io import make_dirs

    try:
        created = make_dirs(path)
    except OutputError as err:
        if err.errno in (errno.ENOTDIR, errno.EEXIST, errno.ENAMETOOLONG, errno.EINVAL):
            raise BadInput(f"{what} {str(path)!r}: cannot create folder ({os.strerror(err.errno)})") from None
        raise
    if not path.is_dir():
        raise BadInput(f"{what} {str(path)!r}: not a folder")
    if not os.access(path, os.W_OK | os.X_OK):
        err = OutputError(f"{path}: cannot write (folder is not writable: {os.strerror(errno.EACCES)})")
        err.errno, err.path = errno.EACCES, str(path)
        raise err
    return created


def _positive_float(name):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not (v > 0 and v < float("inf")):
            raise argparse.ArgumentTypeError(f"{name} must be > 0 and finite, got {text!r}")
        return v

    return conv


def _nonneg_int(name):
    def conv(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if v < 0:
            raise argparse.ArgumentTypeError(f"{name} must be >= 0, got {text!r}")
        return v

    return conv


def _int_in(name, lo, hi, why: str = ""):
    """An integer option in [lo, hi] (``hi`` a number or a function giving it at parse time): the
    one bound and the one message of the option (the command does not check it again)."""
    def conv(text):
        top = hi() if callable(hi) else hi
        try:
            v = int(text)
        except ValueError:
            v = None
        if v is None or not lo <= v <= top:
            raise argparse.ArgumentTypeError(f"{name} must be an integer in [{lo}, {top}]{why}, got {text!r}")
        return v

    return conv


def max_workers() -> int:
    """The largest ``--workers``: WORKERS_PER_CORE x the cores this process may run on."""
    from ucat_twin.core.constants import WORKERS_PER_CORE

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return WORKERS_PER_CORE * max(1, cores)


def _seconds_in(name, lo, hi):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            v = None
        if v is None or not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{name} must be a number of seconds in [{lo:g}, {hi:g}], got {text!r}")
        return v

    return conv


def _size(name, lo=RENDER_SIZE_MIN, hi=RENDER_SIZE_MAX):
    def conv(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if not (lo <= v <= hi) or v % 2:
            raise argparse.ArgumentTypeError(f"{name} must be an even integer in [{lo}, {hi}], got {text!r}")
        return v

    return conv


def _fps(text):
    from ucat_twin.core.constants import RENDER_FPS_MAX, RENDER_FPS_MIN

    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--fps must be an integer, got {text!r}") from None
    if not RENDER_FPS_MIN <= v <= RENDER_FPS_MAX:
        raise argparse.ArgumentTypeError(f"--fps must be in [{RENDER_FPS_MIN}, {RENDER_FPS_MAX}], got {text!r}")
    return v


def _add_run_options(p):
    p.add_argument("--duration", type=_positive_float("--duration"), help="override the duration, s")
    p.add_argument("--seed", type=_nonneg_int("--seed"), help="override the seed (sensor noise)")


def _add_render_options(p):
    p.add_argument("--width", type=_size("--width"), help="frame width, px (default 960)")
    p.add_argument("--height", type=_size("--height"), help="frame height, px (default 540)")
    p.add_argument("--fps", type=_fps, help="frames per second (default 30)")
    p.add_argument("--camera", choices=CAMERAS, help=f"camera (default {CAMERAS[0]})")
    p.add_argument("--onboard", action="store_true",
                   help="picture-in-picture of the onboard camera with its detected markers (needs OpenCV)")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(
        prog="ucat-twin",
        description="MuJoCo digital twin of the U-CAT four-fin robot: fault-tolerant control allocation "
        "(Remmas, Chemori, Kruusmaa 2023).",
        epilog="example: ucat-twin run fr_smc --out runs/",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("list", help="list the scenarios with their descriptions",
                       description="List the scenario files in scenarios/.", epilog="example: ucat-twin list")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("run", help=f"run scenarios headless; write {METRICS_FILE} and {LOG_FILE}",
                       description=f"Run scenarios headless. Each run writes DIR/NAME/{METRICS_FILE} and "
                       f"DIR/NAME/{LOG_FILE} and prints a one-line RMS summary.",
                       epilog="example: ucat-twin run nominal_smc fr_smc --out runs/ --duration 30")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO", help="a scenario file or name (see list)")
    p.add_argument("--out", type=Path, default=Path("runs"), help="output folder (default runs/)")
    p.add_argument("--log", choices=LOG_MODES, default="full",
                   help=f"{LOG_FILE}: every control tick (full, default), every {DEFAULT_DECIMATE}th (decimated), "
                   f"or the header only (none); {METRICS_FILE} is the same in every mode")
    _add_run_options(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("render", help="render scenarios to MP4 offscreen (EGL)",
                       description="Render scenarios to H.264 MP4 offscreen through EGL, one process per "
                       f"scenario on all cores, with one progress bar. Each run's {METRICS_FILE} and {LOG_FILE} "
                       f"are written beside the videos (in OUT/{RUNS_SUBDIR}/NAME/).",
                       epilog="examples:\n  ucat-twin render fr_smc --out renders/fr_smc.mp4\n"
                       "  ucat-twin render --all --report      # the main job: all MP4s + figures in renders/",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenarios", nargs="*", metavar="SCENARIO", help="scenario files or names")
    p.add_argument("--all", action="store_true", help="every file in scenarios/")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder, or FILE.mp4 for a single scenario (default renders/)")
    p.add_argument("--jobs", type=_nonneg_int("--jobs"), default=None, help="processes (default: all cores)")
    p.add_argument("--report", action="store_true", help="write the report (figures, RMS table) afterwards")
    _add_run_options(p)
    _add_render_options(p)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("view", help="interactive passive viewer (workstations)",
                       description="Run a scenario in real time in MuJoCo's passive viewer under the "
                       "fault-tolerant controller. Keys: 1-4 fail FR, RR, RL, FL on the spot (the allocation "
                       "switches to the fault-tolerant one), 0 heals all fins, space pauses.",
                       epilog="example: ucat-twin view nominal_smc")
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("--max-time", type=_positive_float("--max-time"), default=None,
                   help="close the viewer after this much simulated time, s")
    _add_run_options(p)
    p.set_defaults(func=cmd_view)

    p = sub.add_parser("report", help="paper-style figures, the RMS table and the claims from finished runs",
                       description="Make the paper-style figures (Figs. 6-11), the RMS table and the paper's "
                       "claims scored (findings.md/.json, claims.md) from "
                       f"finished run folders (each holding {METRICS_FILE} and {LOG_FILE}).",
                       epilog="example: ucat-twin report runs/* --out renders/")
    p.add_argument("runs", nargs="+", type=Path, metavar="RUN_DIR")
    p.add_argument("--out", type=Path, default=RENDERS_DIR, help="output folder (default renders/)")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("campaign", help="run a campaign: many varied runs on all cores or a Dask cluster",
                       description="Run a campaign file (scenarios/campaigns/*.toml): its samples run on a Dask "
                       "LocalCluster (one worker process per core) or on an existing scheduler; each sample's "
                       "parameters and metrics go into OUT/campaign.sqlite. Started again with the same --out, "
                       "only the missing samples run.",
                       epilog="examples:\n  ucat-twin campaign fault_time --out runs/campaigns/fault_time --report\n"
                       "  ucat-twin campaign current --samples 8          # a quick look first\n"
                       "  ucat-twin campaign my.toml --scheduler tcp://host:8786 --export csv",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("campaign", metavar="FILE", help="a campaign file, or a name in scenarios/campaigns/")
    p.add_argument("--out", type=Path, default=None, help="output folder (default runs/campaigns/NAME)")
    p.add_argument("--samples", type=_int_in("--samples", 1, CAMPAIGN_MAX_SAMPLES), default=None,
                   help=f"run this many design points instead of the file's (a quick look; at most "
                   f"{CAMPAIGN_MAX_SAMPLES})")
    p.add_argument("--workers", type=_int_in("--workers", 1, max_workers, f" ({WORKERS_PER_CORE} per usable core)"),
                   default=None, help=f"local worker processes (default: one per core; at most {WORKERS_PER_CORE} "
                   "per core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler, tcp://HOST:PORT or tls://HOST:PORT (instead of a local "
                   "cluster); checked before anything is written")
    p.add_argument("--connect-timeout", type=_seconds_in("--connect-timeout", 0.1, 600.0), default=CONNECT_TIMEOUT_S,
                   metavar="S", help=f"seconds to wait for the --scheduler to answer (default {CONNECT_TIMEOUT_S:g})")
    p.add_argument("--export", choices=("csv",), default=None, help="also write OUT/campaign.csv (tidy)")
    p.add_argument("--report", action="store_true", help="also write the robustness maps and summary.md")
    p.set_defaults(func=cmd_campaign)

    p = sub.add_parser("tune", help="tune a controller's gains on the nominal lap (the paper's protocol)",
                       description="Tune the gains of the PID (Kp, Ki, Kd) or the SMC (K, alpha, A) for x, z and psi "
                       "on the nominal lap only, as the paper did (the fault runs are never evaluated: a scenario "
                       "with faults is refused), with differential evolution; each generation is one lockstep "
                       "batch of laps. Objective: sqrt((rms_x^2 + rms_y^2 + rms_z^2 + (0.28 m rms_psi)^2) / 4) "
                       "+ 0.1 m x saturated fraction; a diverged lap costs 10 m. Box: Table 4/5 / 10 to x 10, "
                       "log-spaced. Writes a gains TOML ([controller.pid] or [controller.smc]) that scenarios "
                       "base on.",
                       epilog="examples:\n  ucat-twin tune pid --budget 540 --seed 0 --out scenarios/gains/tuned_pid.toml\n"
                       "  ucat-twin tune smc --budget 20 --duration 5     # a quick look: 20 laps of 5 s",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("controller", metavar="CONTROLLER", help="pid or smc")
    p.add_argument("--budget", default="540", metavar="N",
                   help="nominal laps to evaluate, an integer >= 5 (default 540: 15 generations of 36)")
    p.add_argument("--seed", default="0", metavar="N", help="the optimizer's seed (default 0)")
    p.add_argument("--out", type=Path, default=None,
                   help="the gains file to write (default runs/tuned_CONTROLLER.toml)")
    p.add_argument("--scenario", default=None, metavar="SCENARIO",
                   help="the nominal lap to tune on (default nominal_pid / nominal_smc); one with faults is refused")
    p.add_argument("--duration", type=_positive_float("--duration"), default=None,
                   help="shorten the lap, s (a quick look; the tuned files use the whole lap)")
    p.add_argument("--threads", type=_nonneg_int("--threads"), default=None,
                   help="engine threads per batch (default or 0: all cores)")
    p.set_defaults(func=cmd_tune)

    p = sub.add_parser("bench", help="benchmark: physics floor, one run, lockstep batches, renderer, memory",
                       description="Measure the twin against its physics floor and print the figures "
                       "(ratios measured in one run).",
                       epilog="example: ucat-twin bench --quick")
    p.add_argument("--quick", action="store_true", help="shorter measurements, N = 1 and 64 only, no main-job timing")
    p.add_argument("--main-job", action="store_true", help="also time the whole ten-scenario main job")
    p.add_argument("--campaign", action="store_true",
                   help="campaign throughput on all cores against the mj_step floor x cores (instead)")
    p.add_argument("--campaign-laps", type=_int_in("--campaign-laps", 1, CAMPAIGN_MAX_SAMPLES), default=1000,
                   help="one-lap runs in the --campaign measurement (default 1000)")
    p.add_argument("--startup", action="store_true",
                   help="only the start-up figures: a CLI lap by phase, cold and warm numba cache (instead)")
    p.add_argument("--gym", action="store_true",
                   help="only the Gymnasium figures: env steps/s of the vector env and SyncVectorEnv at N = 1, 64, 256 "
                        "(instead; needs the [gym] extra)")
    p.add_argument("--render-cost", action="store_true",
                   help="only a video frame's CPU by part before and after the frame-cost work, the main job's "
                        "estimate, and the stills before/after (renders/render_cost_before_after.png) (instead)")
    p.add_argument("--markdown", metavar="FILE.md", default=None,
                   help="also write the output to FILE.md as Markdown, with the command and the machine "
                        "(the documentation's benchmark page includes renders/bench.md)")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("warm", help="compile every kernel into numba's cache (once after installing)",
                       description="Compile every numba kernel of every command into numba's cache (beside the "
                       "package, or in NUMBA_CACHE_DIR when set), so that no later command compiles anything: the "
                       "first run after an install otherwise compiles the kernels it calls.",
                       epilog="example: ucat-twin warm")
    p.set_defaults(func=cmd_warm)

    p = sub.add_parser("sensitivity", help="the paper's claims at the ends of every uncertain plant value",
                       description="Run the ten paper runs on the derived plant at its nominal values and "
                       "with each uncertain value at the low and high end of its range (the campaign "
                       "scenarios/campaigns/sensitivity.toml on the campaign engine); write "
                       "OUT/sensitivity.md (which parameters flip which finding) and OUT/sensitivity.json.",
                       epilog="example: ucat-twin sensitivity --jobs 2")
    p.add_argument("--out", type=Path, default=RENDERS_DIR, help="output folder (default renders/)")
    p.add_argument("--jobs", type=_nonneg_int("--jobs"), default=2, help="campaign worker processes (default 2)")
    p.add_argument("--parameters", choices=("derived", "lab_sim"), default="derived", help="plant set")
    p.add_argument("--duration", type=_positive_float("--duration"), default=None,
                   help="simulated s per run (default: one lap)")
    p.add_argument("--only", nargs="+", default=None, metavar="VALUE", help="only these uncertain values")
    p.add_argument("--store", type=Path, default=None, metavar="DIR",
                   help="campaign store of the study's runs (default runs/campaigns/sensitivity; resumed)")
    p.set_defaults(func=cmd_sensitivity)

    p = sub.add_parser("diagnose", help="measure why the PID tracks better with a fin dead and why the SMC tilts",
                       description="Run the five PID and five SMC paper runs (the SMC with both nominal models, "
                       "lab_sim and plant, and under counterfactuals: equal filter rates two ways, a_max = pi), "
                       "measure fin amplitudes, towing-rig damping at each operating point, the surge loop's Routh "
                       "margin, sideslip, and the unasked roll/pitch moments along the allocation-filter-fin chain; "
                       "write OUT/diagnostics.md, OUT/diagnostics.json and three figures.",
                       epilog="example: ucat-twin diagnose --duration 20 --out /tmp/diag")
    p.add_argument("--out", type=Path, default=RENDERS_DIR, help="output folder (default renders/)")
    p.add_argument("--duration", type=_positive_float("--duration"), default=None,
                   help="simulated s per run (default: one lap)")
    p.set_defaults(func=cmd_diagnose)

    p = sub.add_parser("camera-survey", help="what the onboard camera sees on the nominal lap: fix errors, markers, depth",
                       description="Run the nominal lap (ideal sensing: the camera only watches), render the onboard "
                       "camera at 10 Hz from the true state, detect the floor's ArUco markers and solve each fix; then "
                       "put the lap's poses at depths 0 to 1.1 m and measure the detection rate against depth; write "
                       "OUT/camera_survey.md, OUT/camera_survey.json and OUT/camera_survey.png. Needs OpenCV (the "
                       "camera extra) and an offscreen OpenGL backend (EGL).",
                       epilog="example: ucat-twin camera-survey --duration 10 --out /tmp/cam")
    p.add_argument("--out", type=Path, default=RENDERS_DIR, help="output folder (default renders/)")
    p.add_argument("--duration", type=_positive_float("--duration"), default=None,
                   help="simulated s of the lap (default: one lap)")
    p.set_defaults(func=cmd_camera_survey)

    p = sub.add_parser("readings", help="the paper's claims in four readings of its trial, side by side",
                       description="Run the ten paper runs and the findings_robustness campaign in each reading: "
                       "(a) the paper's gains with the plant as the SMC's nominal model, (b) the paper's gains with "
                       "the lab_sim model, (c) gains tuned on the nominal lap (scenarios/gains/tuned_*.toml), "
                       "frozen, (d) reading (a) with the camera in the loop and the state estimator (the ten runs "
                       "only); write OUT/readings.md (one verdict column per reading, the robustness fractions) "
                       "and OUT/readings.json. A reading that cannot be built is reported as not available.",
                       epilog="examples:\n  ucat-twin readings                       # full: 3 x (10 + 640) laps\n"
                       "  ucat-twin readings --samples 2 --duration 5 --out quick-look   # a quick look",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=RENDERS_DIR, help="output folder (default renders/)")
    p.add_argument("--runs", type=Path, default=None, help="campaign stores (default runs/readings/READING/)")
    p.add_argument("--samples", type=_int_in("--samples", 1, CAMPAIGN_MAX_SAMPLES), default=None,
                   help="sampled plants per campaign (default: the campaign file's)")
    p.add_argument("--workers", type=_int_in("--workers", 1, max_workers, f" ({WORKERS_PER_CORE} per usable core)"),
                   default=None, help="local worker processes (default: one per core)")
    p.add_argument("--duration", type=_positive_float("--duration"), default=None,
                   help="simulated s per run (default: one lap)")
    p.add_argument("--only", nargs="+", default=None, metavar="READING",
                   help="only these readings (paper_gains_plant_model, paper_gains_lab_sim_model, tuned_gains, "
                   "camera_in_the_loop)")
    p.add_argument("--no-campaign", action="store_true", help="the ten paper runs only, no robustness campaign")
    p.add_argument("--merge", action="store_true", help="keep the readings of OUT/readings.json that this run does "
                   "not compute (e.g. --only camera_in_the_loop --merge: the camera reading alone)")
    p.set_defaults(func=cmd_readings)
    return ap


# -- commands ---------------------------------------------------------------------------------
def printable(text: str) -> str:
    """``text`` with every control or separator character escaped (never raw to a terminal)."""
    from ucat_twin.core.inputs import printable as escaped

    return escaped(text)


def cmd_list(args) -> int:
    """Every scenario file with its plant set and description; a file that does not load is
    listed too, marked INVALID with its one-line error (and the exit code is 2)."""
    from ucat_twin.core.errors import ConfigError
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

    from ucat_twin.sim.build import nominal_model_note

    rows = []
    bad = 0
    for path in sorted(SCENARIO_DIR.glob("*.toml")):
        try:
            sc = load_scenario(path)
        except ConfigError as err:
            bad += 1
            rows.append((printable(path.stem), "INVALID", printable(err)))
            continue
        plant = sc.model.parameters  # the plant parameter set
        model = nominal_model_note(sc)  # the controller's model (laws that take one)
        plant += f"; model {model}" if model else ""
        rows.append((printable(sc.name), plant, printable(sc.description)))
    width = max((len(name) for name, _, _ in rows), default=4)
    pw = max((len(plant) for _, plant, _ in rows), default=1)
    for name, plant, desc in rows:
        print(f"{name:<{width}}  {'[' + plant + ']':<{pw + 2}}  {desc}")
    return EXIT_BAD_INPUT if bad else EXIT_OK


def _summary_line(name: str, m: dict) -> str:
    r = m.get("rms") or {}

    def f(v):
        return "nan" if v is None else f"{v:.3f}"

    from ucat_twin.sim.scenario import gains_note

    status = "ok" if m.get("complete") else f"INCOMPLETE ({m.get('error', '')})"
    gains = gains_note(m.get("controller", ""), m.get("gains"))
    nm = m.get("nominal_model")
    model = ""
    if isinstance(nm, dict):
        model = {"plant": f"plant = {nm.get('set')}", "rigid": f"rigid ({nm.get('set')})"}.get(nm.get("model"),
                                                                                              str(nm.get("model")))
        if nm.get("scale"):
            model += " x " + ", ".join(f"{k}={v:g}" for k, v in nm["scale"].items())
    return (f"{name}: rms x {f(r.get('x'))} m, y {f(r.get('y'))} m, z {f(r.get('z'))} m, psi {f(r.get('psi'))} rad, "
            f"position {f(m.get('rms_position'))} m, saturated {100 * (m.get('saturation_fraction') or 0):.0f}%, "
            f"plant {m.get('parameters', '?')}{', model ' + model if model else ''}"
            f"{', gains ' + gains if gains else ''} [{status}]")


def cmd_run(args) -> int:
    from ucat_twin.core.io import remove_empty_dirs

    scenarios = load_scenarios(args.scenarios, args.duration, args.seed)
    if any(sc.sensors.position_source == "camera" for sc in scenarios):
        from ucat_twin.viz.gl import use_offscreen_after_all

        use_offscreen_after_all()  # the onboard camera renders: EGL rather than no GL at all
    sims = prepare_scenarios(scenarios, keep=True, log=args.log)  # all input validated before anything is written
    out = args.out
    created = check_writable_dir(out)
    rc = EXIT_OK
    try:
        for sc, sim in zip(scenarios, sims):
            rc = max(rc, _run_one(sc, sim, out))
    finally:
        remove_empty_dirs(created)  # a folder this command made and left empty (interrupted early)
    return rc


def _run_one(sc, sim, out: Path) -> int:
    from tqdm import tqdm

    from ucat_twin.sim.runfolder import write_run

    with tqdm(total=sim.n_ticks, desc=sc.name, unit="tick", leave=False, disable=None,
              file=sys.stderr) as bar:
        result = sim.run(progress=_CheckedProgress(bar))
    check_signals()
    write_run(result, out / sc.name)
    print(_summary_line(sc.name, result.metrics))
    if not result.complete:
        print(f"error: {sc.name}: {result.error}", file=sys.stderr)
        return EXIT_FAILURE
    return EXIT_OK


def cmd_render(args) -> int:
    from ucat_twin.core.errors import ConfigError
    from ucat_twin.viz import render

    if args.all and args.scenarios:
        raise BadInput("render: give scenario names or --all, not both")
    if not args.all and not args.scenarios:
        raise BadInput("render: no scenario given (name one or more, or use --all)")
    if args.all:
        from ucat_twin.sim.scenario import SCENARIO_DIR

        names = [str(p) for p in sorted(SCENARIO_DIR.glob("*.toml"))]
    else:
        names = args.scenarios
    scenarios = load_scenarios(names, args.duration, args.seed)
    out = args.out if args.out is not None else RENDERS_DIR
    if out.suffix.lower() == ".mp4" and len(scenarios) != 1:
        raise BadInput(f"--out {str(out)!r}: a .mp4 file needs exactly one scenario, got {len(scenarios)}")
    options = render.RenderOptions.from_args(args)
    for sc in scenarios:  # every input checked before any folder is made
        try:
            options.resolve(sc)
        except ConfigError as err:
            raise BadInput(f"{sc.source or sc.name}: render options: {err}") from None
        if options.onboard and sc.scene.kind != "pool":
            raise BadInput(f"{sc.source or sc.name}: --onboard needs the pool's marker floor, and [scene] kind = "
                           f"{sc.scene.kind!r} has none; allowed: a pool scenario")
    if options.onboard:
        from ucat_twin.plant.opencv import require_cv2

        require_cv2("render --onboard")
    prepare_scenarios(scenarios, keep=False)
    if out.suffix.lower() == ".mp4":
        check_writable_dir(out.parent if str(out.parent) else Path("."))
        targets = [out]
        runs_dir = out.parent / RUNS_SUBDIR
    else:
        check_writable_dir(out)
        targets = [out / f"{sc.name}.mp4" for sc in scenarios]
        runs_dir = out / RUNS_SUBDIR
    results = render.render_many(scenarios, targets, options, runs_dir=runs_dir, processes=args.jobs)
    rc = EXIT_OK
    for sc, res in zip(scenarios, results):
        if res.get("ok"):
            print(_summary_line(sc.name, res["metrics"]) + f" -> {res['video']}")
        else:
            print(f"error: {sc.name}: {res.get('error')}", file=sys.stderr)
            rc = EXIT_FAILURE
    if args.report and rc == EXIT_OK:
        from ucat_twin.report import make_report

        run_dirs = [runs_dir / sc.name for sc in scenarios]
        written = make_report(run_dirs, out if out.suffix.lower() != ".mp4" else out.parent)
        for w in written:
            print(f"wrote {w}")
    return rc


def cmd_view(args) -> int:
    from ucat_twin.viz import viewer

    (sc,) = load_scenarios([args.scenario], args.duration, args.seed)
    prepare_scenarios([sc], keep=False)  # a broken [model] path: one line, before any window
    return viewer.view(sc, max_time=args.max_time)


def cmd_report(args) -> int:
    from ucat_twin.campaign.store import DB_FILE
    from ucat_twin.report import load_runs, write_report

    if len(args.runs) == 1 and (args.runs[0] / DB_FILE).exists():  # a campaign folder
        from ucat_twin.campaign import cli as campaign_cli
        from ucat_twin.core.io import remove_empty_dirs

        out, created = None, []
        if args.out != RENDERS_DIR:
            created = check_writable_dir(args.out)
            out = args.out
        try:
            return campaign_cli.report_folder(args.runs[0], out)
        except BaseException:
            remove_empty_dirs(created)  # nothing written: the folder this command made goes again
            raise
    for d in args.runs:
        if not is_run_folder(d):
            raise BadInput(f"report: {str(d)!r} is not a run folder (needs {METRICS_FILE} and {LOG_FILE})")
    runs = load_runs(args.runs, with_log=True)  # every folder checked before --out is made
    check_writable_dir(args.out)
    for w in write_report(runs, args.out):
        print(f"wrote {w}")
    return EXIT_OK


def cmd_campaign(args) -> int:
    from ucat_twin.campaign import cli as campaign_cli

    return campaign_cli.run(args)


def cmd_bench(args) -> int:
    from ucat_twin.app import bench
    from ucat_twin.core.io import write_text

    campaign = getattr(args, "campaign", False)  # --campaign-laps is bounded by the parser
    md = getattr(args, "markdown", None)
    if md is not None:
        md = Path(md)
        if md.suffix != ".md" or not md.stem:
            raise BadInput(f"--markdown {str(md)!r}: must name a file ending in .md")
        check_writable_dir(md.parent, "--markdown")
    out = bench.Tee(sys.stdout) if md is not None else sys.stdout
    if campaign:
        rc = bench.campaign_main(laps=args.campaign_laps, out=out)
        command = f"ucat-twin bench --campaign --campaign-laps {args.campaign_laps}"
    elif getattr(args, "gym", False):
        rc = bench.gym_main(quick=args.quick, out=out)
        command = "ucat-twin bench --gym" + " --quick" * args.quick
    elif getattr(args, "render_cost", False):
        rc = bench.render_cost_main(out=out)
        command = "ucat-twin bench --render-cost"
    elif getattr(args, "startup", False):
        rc = bench.startup_main(quick=args.quick, out=out)
        command = "ucat-twin bench --startup" + " --quick" * args.quick
    else:
        rc = bench.main(quick=args.quick, main_job=args.main_job, out=out)
        command = "ucat-twin bench" + " --quick" * args.quick + " --main-job" * args.main_job
    if md is not None:
        text = bench.markdown(out.getvalue(), f"{command} --markdown {md.as_posix()}")
        if getattr(args, "render_cost", False):  # the stills it drew, beside the file
            text += f"\n![stills before (left) and after (right)]({bench.RENDER_COST_PNG})\n"
        write_text(md, text)
    return rc


def cmd_warm(args) -> int:
    from ucat_twin.app.startup import warm_cli

    return warm_cli()


def cmd_readings(args) -> int:
    from ucat_twin.app import readings

    check_writable_dir(args.out)
    return readings.run_cli(args.out, keys=args.only, samples=args.samples, workers=args.workers,
                            duration=args.duration, runs_dir=args.runs or readings.DEFAULT_RUNS,
                            campaign=not args.no_campaign, merge=args.merge)


def _int_option(name: str, text: str, lo: int) -> int:
    """An integer option checked here, so that a bad value is one line (exit 2)."""
    try:
        v = int(text)
    except (TypeError, ValueError):
        raise BadInput(f"{name}: must be an integer >= {lo}, got {text!r}") from None
    if v < lo:
        raise BadInput(f"{name}: must be an integer >= {lo}, got {text!r}")
    return v


def cmd_tune(args) -> int:
    from ucat_twin.app import tune

    if args.controller not in tune.CONTROLLERS:
        raise BadInput(f"tune: unknown controller {_shown(args.controller)}; allowed: {', '.join(tune.CONTROLLERS)}")
    budget = _int_option("--budget", args.budget, tune.POPULATION_MIN)
    seed = _int_option("--seed", args.seed, 0)
    if seed >= 2**63:
        raise BadInput(f"--seed: must be an integer in [0, 2^63 - 1], got {args.seed!r}")
    threads = args.threads if args.threads else _cpu_count()
    out = args.out if args.out is not None else Path("runs") / f"tuned_{args.controller}.toml"
    command = " ".join(["ucat-twin tune", args.controller, "--budget", str(budget), "--seed", str(seed)]
                       + (["--scenario", args.scenario] if args.scenario else [])
                       + (["--duration", repr(args.duration)] if args.duration else []))  # what decides the gains
    (sc,) = load_scenarios([args.scenario or tune.DEFAULT_SCENARIO[args.controller]], args.duration)
    r = tune.run_cli(args.controller, sc, budget=budget, seed=seed, out=out, threads=threads, command=command,
                     check=check_signals)
    print(f"tune {args.controller}: best cost {r.cost:.6f} m after {r.evaluations} laps ({r.generations} generations "
          f"of {r.population}; {tune.TABLE_NAME[args.controller]}: {r.table_cost:.6f} m) -> {out}")
    return EXIT_OK


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def cmd_sensitivity(args) -> int:
    from ucat_twin.app import sensitivity

    check_writable_dir(args.out)
    return sensitivity.run_cli(args.out, jobs=max(1, args.jobs), set_name=args.parameters, duration=args.duration,
                               only=args.only, store=args.store)


def cmd_diagnose(args) -> int:
    from ucat_twin.app import diagnostics

    diagnostics.check_duration(args.duration)  # before any folder is made: a bad value is exit 2
    check_writable_dir(args.out)
    return diagnostics.run_cli(args.out, duration=args.duration)


def cmd_camera_survey(args) -> int:
    from ucat_twin.app import camera_survey
    from ucat_twin.plant.opencv import require_cv2

    require_cv2("camera-survey")  # before any folder is made: a missing OpenCV is exit 2
    check_writable_dir(args.out)
    return camera_survey.run_cli(args.out, duration=args.duration)


from ucat_twin.core.signals import RECEIVED as _RECEIVED  # noqa: E402  (signals received, in order)
from ucat_twin.core.signals import Terminated  # noqa: E402,F401  (SIGTERM/SIGHUP as an exception)


def _raise_terminated(signum, frame):
    _RECEIVED.append(signum)
    raise Terminated(signum)


def _raise_interrupt(signum, frame):
    """SIGINT: Python's own KeyboardInterrupt, recorded like the others (numba's compiler, which
    runs at a kernel's first call in a fresh cache, swallows an exception raised inside it:
    measured, a Ctrl-C during the first compile was lost and the run finished with exit 0)."""
    _RECEIVED.append(signum)
    raise KeyboardInterrupt


def check_signals() -> None:
    """Raise the signal already received again (ucat_twin.core.signals.check): Python swallows an
    exception that a signal handler raises while it runs a weakref callback or ``__del__``, and so
    does numba's compiler, so the command checks at each stretch of control ticks, between the
    report's files and before it writes: a signal is never lost."""
    from ucat_twin.core import signals

    signals.check()


def _unraisable(hook):
    """sys.unraisablehook that stays silent for a swallowed Terminated (check_signals raises it
    again) and leaves every other unraisable exception to ``hook``."""

    def quiet(unraisable):
        if isinstance(unraisable.exc_value, Terminated):
            return
        hook(unraisable)

    return quiet


class _CheckedProgress:
    """A progress bar whose update first checks for a signal received (check_signals)."""

    def __init__(self, bar):
        self.bar = bar

    def update(self, n: int = 1) -> None:
        check_signals()
        self.bar.update(n)


def _install_signal_handlers() -> dict:
    """SIGTERM and SIGHUP raise Terminated, SIGINT KeyboardInterrupt, each recorded, while a
    command runs (ignored ones stay ignored); returns the handlers before."""
    import signal

    from ucat_twin.core import signals

    return signals.install({signal.SIGTERM: _raise_terminated, signal.SIGHUP: _raise_terminated,
                            signal.SIGINT: _raise_interrupt})


def _restore_signal_handlers(previous: dict) -> None:
    """Back to the handlers before :func:`main` (the default: a signal ends the process). A
    signal after the command, while the interpreter shuts down, must not raise Terminated in an
    atexit hook (a traceback printed after the work was complete)."""
    from ucat_twin.core import signals

    try:
        signals.restore(previous)
    except KeyboardInterrupt:  # one more signal as the command ends: its work is done
        pass


WARNINGS: list[str] = []
"""Python warnings raised while a command ran (e.g. GLFW's "GLFWError: ... DISPLAY ..." in a
headless command), one line each: kept here, not printed, so that stderr holds the command's own
lines only. MuJoCo's warnings are routed likewise (ucat_twin.plant.mjc.WARNINGS)."""


def _record_warning(message, category, filename, lineno, file=None, line=None) -> None:
    WARNINGS.append(printable(" ".join(f"{category.__name__}: {message}".split())))


def main(argv: list[str] | None = None) -> int:
    import warnings

    _RECEIVED.clear()
    WARNINGS.clear()
    show = warnings.showwarning
    warnings.showwarning = _record_warning
    hook = sys.unraisablehook
    sys.unraisablehook = _unraisable(hook)
    previous = _install_signal_handlers()
    try:
        rc = _main(argv)
        if _RECEIVED and rc < 128:  # a swallowed signal after the last check: still reported
            print("interrupted" if _RECEIVED[0] == 2 else f"terminated by signal {_RECEIVED[0]}", file=sys.stderr)
            rc = 128 + _RECEIVED[0]
        return rc
    except KeyboardInterrupt as err:  # a signal during parsing or while an error is printed
        signum = err.signum if isinstance(err, Terminated) else 2
        return 128 + signum
    finally:
        _restore_signal_handlers(previous)
        _RECEIVED.clear()  # (the command's own: a later call in this process starts clean)
        sys.unraisablehook = hook
        warnings.showwarning = show


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that flushing it at exit cannot raise BrokenPipeError again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


def _one_line_of(err: BaseException) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    return printable(text if len(text) <= 500 else text[:497] + "...")


def _main(argv: list[str] | None) -> int:
    from ucat_twin.core.errors import ConfigError, OutputError, PhysicsError, UcatError

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    from ucat_twin.viz.gl import backend_for_command

    backend_for_command(args.command)  # MUJOCO_GL, once, before anything imports MuJoCo
    try:
        return int(args.func(args) or 0)
    except (BadInput, ConfigError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # the reader of stdout went away (`ucat-twin list | head`): nothing to say
        _silence_stdout()
        return EXIT_OK
    except OutputError as err:  # a failure of the world: full disk, no permission
        print(f"error: {err}", file=sys.stderr)
        return EXIT_FAILURE
    except OSError as err:  # any other refusal of the system, still one line with path and cause
        where = f"{err.filename}: " if getattr(err, "filename", None) else ""
        print(f"error: {where}{err.strerror or err}", file=sys.stderr)
        return EXIT_FAILURE
    except PhysicsError as err:
        print(f"error: simulation failed: {err}", file=sys.stderr)
        return EXIT_FAILURE
    except UcatError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_FAILURE
    except ValueError as err:  # bad input that no check caught at its source: still one line
        print(f"error: {_one_line_of(err)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RecursionError:
        print("error: input nested too deep (recursion limit reached)", file=sys.stderr)
        return EXIT_FAILURE
    except MemoryError:
        print("error: out of memory", file=sys.stderr)
        return EXIT_FAILURE
    except Exception as err:
        import sqlite3

        if not isinstance(err, sqlite3.Error):
            raise
        print(f"error: campaign store: {_one_line_of(err)}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt as err:
        signum = err.signum if isinstance(err, Terminated) else 2
        print("interrupted" if signum == 2 else f"terminated by signal {signum}", file=sys.stderr)
        return 128 + signum


GC_THRESHOLD0 = 10_000
"""Allocations between two young-generation collections in the program (Python's default: 700).
A command's start-up builds a large heap that lives to the end (NumPy, MuJoCo, numba's typing
and lowering registries: about 130,000 objects); with the default the collector ran 289 times
during a `run` of one lap (0.16 CPU s in all), with this 20 times (0.09 CPU s). Cycles are still
collected, later."""


def entry() -> None:
    """The program (the ``ucat-twin`` script and ``python -m ucat_twin``): :func:`main` with the
    garbage collector tuned for a command line, then exit with its code. After the command, every
    object left is frozen (``gc.freeze``): the interpreter's shutdown then skips walking and
    finalising the heap one object at a time, which took 0.7-1.3 s of wall time after a `run`
    (its outputs are all written and closed by then; 0.08-0.12 s frozen). :func:`main` itself,
    which tests call in one process many times, changes no collector setting."""
    import gc

    from ucat_twin.viz.gl import use_headless

    command = sys.argv[1] if len(sys.argv) > 1 else None
    use_headless(command)  # `run`, `warm`: no OpenGL backend loaded
    gc.set_threshold(GC_THRESHOLD0, *gc.get_threshold()[1:])
    rc = main()
    gc.freeze()  # the standard streams are still flushed at shutdown, as before
    if command in FAST_EXIT_COMMANDS and "coverage" not in sys.modules:
        exit_now(rc)
    sys.exit(rc)


FAST_EXIT_COMMANDS = ("run",)
"""Commands after which the program ends without the interpreter's shutdown (:func:`exit_now`):
when ``run`` returns, its outputs are written and closed, it started no process and no thread
that is not a daemon, and what the shutdown would still do is release memory (numba's
dispatchers, LLVM) that the process's end releases anyway. Not where a coverage tool is loaded
(it saves its data at shutdown)."""


def exit_now(rc: int) -> None:
    """End the process with ``rc`` now: the standard streams flushed (a reader that went away is
    not an error here), then ``os._exit``, without the interpreter's shutdown."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(rc)


if __name__ == "__main__":  # pragma: no cover
    entry()
