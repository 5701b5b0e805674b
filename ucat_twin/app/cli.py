"""The ``ucat-twin`` command line (also ``python -m ucat_twin``).

Exit codes: 0 success, 1 simulation or rendering failure, 2 bad input (scenario, option, path).
Bad input prints one line naming the file, field, value and what is allowed, never a traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ucat_twin.sim.runfolder import RUNS_SUBDIR, is_run_folder

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2

RENDERS_DIR = Path("renders")
"""Default output folder of render and report: renders/ in the current directory (never the install)."""


class BadInput(Exception):
    """A command-line input problem: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse's own errors: exit 2 with the usage line
        self.print_usage(sys.stderr)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def resolve_scenario_path(arg: str) -> Path:
    """A scenario argument: a path to a TOML file, or a name of a file in scenarios/."""
    from ucat_twin.sim.scenario import SCENARIO_DIR

    p = Path(arg)
    if p.suffix == ".toml" or p.exists() or os.sep in arg:
        return p
    cand = SCENARIO_DIR / f"{arg}.toml"
    if cand.exists():
        return cand
    names = sorted(q.stem for q in SCENARIO_DIR.glob("*.toml"))
    import difflib

    close = difflib.get_close_matches(arg, names, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise BadInput(f"scenario {arg!r}: no such file or scenario name{hint} (see 'ucat-twin list')")


def load_scenarios(args_list, duration=None, seed=None):
    from ucat_twin.sim.scenario import load_scenario

    out = []
    for a in args_list:
        sc = load_scenario(resolve_scenario_path(a))
        if duration is not None or seed is not None:
            sc = sc.with_overrides(duration=duration, seed=seed)
        out.append(sc)
    return out


def check_writable_dir(path: Path, what: str = "--out") -> Path:
    """Create ``path`` if needed and check it can be written; BadInput otherwise."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise BadInput(f"{what} {str(path)!r}: cannot create folder ({err.strerror})") from None
    if not path.is_dir():
        raise BadInput(f"{what} {str(path)!r}: not a folder")
    if not os.access(path, os.W_OK | os.X_OK):
        raise BadInput(f"{what} {str(path)!r}: folder is not writable")
    return path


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


def _size(name, lo=16, hi=3840):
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
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--fps must be an integer, got {text!r}") from None
    if not 1 <= v <= 120:
        raise argparse.ArgumentTypeError(f"--fps must be in [1, 120], got {text!r}")
    return v


def _add_run_options(p):
    p.add_argument("--duration", type=_positive_float("--duration"), help="override the duration, s")
    p.add_argument("--seed", type=_nonneg_int("--seed"), help="override the seed (sensor noise)")


def _add_render_options(p):
    p.add_argument("--width", type=_size("--width"), help="frame width, px (default 960)")
    p.add_argument("--height", type=_size("--height"), help="frame height, px (default 540)")
    p.add_argument("--fps", type=_fps, help="frames per second (default 30)")
    p.add_argument("--camera", choices=("chase", "top"), help="camera (default chase)")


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

    p = sub.add_parser("run", help="run scenarios headless; write metrics.json and log.csv",
                       description="Run scenarios headless. Each run writes DIR/NAME/metrics.json and "
                       "DIR/NAME/log.csv and prints a one-line RMS summary.",
                       epilog="example: ucat-twin run nominal_smc fr_smc --out runs/ --duration 30")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO", help="a scenario file or name (see list)")
    p.add_argument("--out", type=Path, default=Path("runs"), help="output folder (default runs/)")
    _add_run_options(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("render", help="render scenarios to MP4 offscreen (EGL)",
                       description="Render scenarios to H.264 MP4 offscreen through EGL, one process per "
                       "scenario on all cores, with one progress bar. Each run's metrics.json and log.csv "
                       "are written beside the videos (in OUT/runs/NAME/).",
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
                       "controller plugin. Keys: 1-4 fail FR, RR, RL, FL on the spot (the allocation "
                       "switches to the fault-tolerant one), 0 heals all fins, space pauses.",
                       epilog="example: ucat-twin view nominal_smc")
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("--max-time", type=_positive_float("--max-time"), default=None,
                   help="close the viewer after this much simulated time, s")
    _add_run_options(p)
    p.set_defaults(func=cmd_view)

    p = sub.add_parser("report", help="paper-style figures and the RMS table from finished runs",
                       description="Make the paper-style figures (Figs. 6-11) and the RMS table from "
                       "finished run folders (each holding metrics.json and log.csv).",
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
    p.add_argument("--samples", type=_nonneg_int("--samples"), default=None,
                   help="run this many design points instead of the file's (a quick look)")
    p.add_argument("--workers", type=_nonneg_int("--workers"), default=None,
                   help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler, e.g. tcp://host:8786 (instead of a local cluster)")
    p.add_argument("--export", choices=("csv",), default=None, help="also write OUT/campaign.csv (tidy)")
    p.add_argument("--report", action="store_true", help="also write the robustness maps and summary.md")
    p.set_defaults(func=cmd_campaign)

    p = sub.add_parser("bench", help="benchmark: physics floor, full loop, controller, renderer, memory",
                       description="Measure the twin against its physics floor and print the figures "
                       "(ratios measured in one run).",
                       epilog="example: ucat-twin bench --quick")
    p.add_argument("--quick", action="store_true", help="shorter measurements, no main-job timing")
    p.add_argument("--main-job", action="store_true", help="also time the whole ten-scenario main job")
    p.add_argument("--campaign", action="store_true",
                   help="campaign throughput on all cores against the mj_step floor x cores (instead)")
    p.add_argument("--campaign-laps", type=_nonneg_int("--campaign-laps"), default=1000,
                   help="one-lap runs in the --campaign measurement (default 1000)")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("sensitivity", help="the paper's findings at the ends of every uncertain plant value",
                       description="Run the ten paper runs on the derived plant at its nominal values and "
                       "with each uncertain value at the low and high end of its range; write "
                       "OUT/sensitivity.md (which parameters flip which finding) and OUT/sensitivity.json.",
                       epilog="example: ucat-twin sensitivity --jobs 2")
    p.add_argument("--out", type=Path, default=RENDERS_DIR, help="output folder (default renders/)")
    p.add_argument("--jobs", type=_nonneg_int("--jobs"), default=2, help="processes (default 2)")
    p.add_argument("--parameters", choices=("derived", "lab_sim"), default="derived", help="plant set")
    p.add_argument("--duration", type=_positive_float("--duration"), default=None,
                   help="simulated s per run (default: one lap)")
    p.add_argument("--only", nargs="+", default=None, metavar="VALUE", help="only these uncertain values")
    p.set_defaults(func=cmd_sensitivity)
    return ap


# -- commands ---------------------------------------------------------------------------------
def cmd_list(args) -> int:
    from ucat_twin.sim.scenario import list_scenarios

    from ucat_twin.core.errors import ConfigError
    from ucat_twin.sim.scenario import load_scenario

    rows = list_scenarios()
    width = max((len(name) for _, name, _ in rows), default=4)
    for path, name, desc in rows:
        try:
            plant = load_scenario(path).model.parameters  # the plant parameter set
        except ConfigError:
            plant = "?"
        print(f"{name:<{width}}  [{plant}]  {desc}")
    return EXIT_OK


def _summary_line(name: str, m: dict) -> str:
    r = m.get("rms") or {}

    def f(v):
        return "nan" if v is None else f"{v:.3f}"

    status = "ok" if m.get("complete") else f"INCOMPLETE ({m.get('error', '')})"
    return (f"{name}: rms x {f(r.get('x'))} m, y {f(r.get('y'))} m, z {f(r.get('z'))} m, psi {f(r.get('psi'))} rad, "
            f"position {f(m.get('rms_position'))} m, saturated {100 * (m.get('saturation_fraction') or 0):.0f}%, "
            f"plant {m.get('parameters', '?')} [{status}]")


def cmd_run(args) -> int:
    from tqdm import tqdm

    from ucat_twin.sim.loop import Simulation
    from ucat_twin.sim.runfolder import write_run

    scenarios = load_scenarios(args.scenarios, args.duration, args.seed)
    out = check_writable_dir(args.out)
    rc = EXIT_OK
    for sc in scenarios:
        sim = Simulation(sc)
        with tqdm(total=sim.n_ticks, desc=sc.name, unit="tick", leave=False, disable=None,
                  file=sys.stderr) as bar:
            result = sim.run(progress=bar)
        write_run(result, out / sc.name)
        print(_summary_line(sc.name, result.metrics))
        if not result.complete:
            print(f"error: {sc.name}: {result.error}", file=sys.stderr)
            rc = EXIT_FAILURE
    return rc


def cmd_render(args) -> int:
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
    if out.suffix.lower() == ".mp4":
        if len(scenarios) != 1:
            raise BadInput(f"--out {str(out)!r}: a .mp4 file needs exactly one scenario, got {len(scenarios)}")
        check_writable_dir(out.parent if str(out.parent) else Path("."))
        targets = [out]
        runs_dir = out.parent / RUNS_SUBDIR
    else:
        check_writable_dir(out)
        targets = [out / f"{sc.name}.mp4" for sc in scenarios]
        runs_dir = out / RUNS_SUBDIR
    options = render.RenderOptions.from_args(args)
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
    return viewer.view(sc, max_time=args.max_time)


def cmd_report(args) -> int:
    from ucat_twin.campaign.store import DB_FILE
    from ucat_twin.report import make_report

    if len(args.runs) == 1 and (args.runs[0] / DB_FILE).is_file():  # a campaign folder
        from ucat_twin.campaign import cli as campaign_cli

        out = None if args.out == RENDERS_DIR else check_writable_dir(args.out)
        return campaign_cli.report_folder(args.runs[0], out)
    for d in args.runs:
        if not is_run_folder(d):
            raise BadInput(f"report: {str(d)!r} is not a run folder (needs metrics.json and log.csv)")
    out = check_writable_dir(args.out)
    for w in make_report(list(args.runs), out):
        print(f"wrote {w}")
    return EXIT_OK


def cmd_campaign(args) -> int:
    from ucat_twin.campaign import cli as campaign_cli

    return campaign_cli.run(args)


def cmd_bench(args) -> int:
    from ucat_twin.app import bench

    if getattr(args, "campaign", False):
        if args.campaign_laps < 1:
            raise BadInput(f"--campaign-laps: must be >= 1, got {args.campaign_laps}")
        return bench.campaign_main(laps=args.campaign_laps)
    return bench.main(quick=args.quick, main_job=args.main_job)


def cmd_sensitivity(args) -> int:
    from ucat_twin.app import sensitivity

    out = check_writable_dir(args.out)
    return sensitivity.run_cli(out, jobs=max(1, args.jobs), set_name=args.parameters, duration=args.duration,
                               only=args.only)


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised in the main thread so that it unwinds exactly like Ctrl-C:
    every atomic output in progress deletes its temporary file, complete earlier files stay."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _raise_terminated(signum, frame):
    raise Terminated(signum)


def _install_signal_handlers() -> None:
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return  # signal handlers can only be set in the main thread
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _raise_terminated)


def main(argv: list[str] | None = None) -> int:
    from ucat_twin.core.errors import ConfigError, OutputError, PhysicsError, UcatError

    _install_signal_handlers()
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        return int(args.func(args) or 0)
    except (BadInput, ConfigError, OutputError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except PhysicsError as err:
        print(f"error: simulation failed: {err}", file=sys.stderr)
        return EXIT_FAILURE
    except UcatError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt as err:
        signum = err.signum if isinstance(err, Terminated) else 2
        print("interrupted" if signum == 2 else f"terminated by signal {signum}", file=sys.stderr)
        return 128 + signum


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
