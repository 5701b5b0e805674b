"""How robust is each of the paper's claims against the plant's uncertain parameters?

``ucat-twin sensitivity`` (or ``python -m ucat_twin.app.sensitivity``) runs the paper's ten runs
(PAPER_SCENARIOS, one lap each) on the ``derived`` plant at its nominal values, then for each
uncertain value of the set (ucat_twin.core.paramsets.ParameterSet.uncertain) at the low and the
high end of its range, the others nominal: 1 + 2 x 14 = 29 plants, 290 runs, on a process pool.
Each plant's runs give the claims' verdicts (ucat_twin.report findings_from_metrics: one per plain
claim, one per band of a banded claim, ids FINDING_IDS); a verdict that
holds at the nominal plant but not at some end of a range is *fragile*, named with the parameter
and end that flip it (and one that fails at the nominal plant but holds at some end is reported
with what would make it hold).

Written under ``renders/`` (or ``--out``): ``sensitivity.json`` (every run's RMS and each plant's
findings), ``sensitivity.md`` (the flip table and, per plant, the ten position RMS values).

Controllers, gains, scenarios and seeds are the paper runs' own; only the plant changes, so a
flip is the plant's doing. The runs are deterministic: the same command gives the same files.
"""

from __future__ import annotations

import argparse
import math
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.io import write_json, write_text
from ucat_twin.core.paramsets import DEFAULT_SET, parameter_set, vary

from ucat_twin.report.findings import FINDING_IDS


def _findings_from_metrics(metrics: dict) -> list[dict]:
    from ucat_twin.report.findings import findings_from_metrics

    return findings_from_metrics(metrics)


ORDER = ("added_inertia_yaw", "drag_surge", "blade_cn", "added_mass_heave", "added_mass_surge", "drag_sway",
         "net_buoyancy", "cob_height", "drag_yaw", "drag_heave", "added_mass_sway", "blade_ca",
         "added_inertia_roll", "added_inertia_pitch")
"""Order in which the uncertain values are studied (the yaw and surge loops' inertia and damping
first: the PID's Routh margins, shared/fidelity_notes.md); values of a set not named here follow."""


def plants(set_name: str = DEFAULT_SET) -> list[tuple[str, dict]]:
    """(label, uncertain-value overrides) of every plant of the study: "nominal", then
    "NAME:low" and "NAME:high" per uncertain value (in ORDER)."""
    p = parameter_set(set_name)
    out = [("nominal", {})]
    names = [n for n in ORDER if n in p.uncertain] + [n for n in p.uncertain if n not in ORDER]
    for name, u in ((n, p.uncertain[n]) for n in names):
        out.append((f"{name}:low", {name: u.low}))
        out.append((f"{name}:high", {name: u.high}))
    return out


def _run(job: tuple[str, str, str, dict, float | None]) -> tuple[str, str, dict]:
    """One run (worker process): (plant label, scenario name, metrics)."""
    label, scenario_name, set_name, overrides, duration = job
    from dataclasses import replace

    from ucat_twin.sim.loop import Simulation, build_twin
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

    sc = load_scenario(SCENARIO_DIR / f"{scenario_name}.toml")
    if duration is not None:
        sc = replace(sc, duration=duration)
    if "net_buoyancy" in overrides:  # the scenario's [water] net_buoyancy is what the twin is built with
        sc = replace(sc, water=replace(sc.water, net_buoyancy=float(overrides["net_buoyancy"])))
    pset = vary(set_name, **overrides) if overrides else parameter_set(set_name)
    sim = Simulation(sc, twin=build_twin(sc, parameters=pset))
    result = sim.run()
    m = result.metrics
    keep = {k: m.get(k) for k in ("rms", "rms_position", "saturation_fraction", "complete", "duration_s",
                                   "duration_requested_s", "error", "faults", "mean_error", "command_tv_per_s",
                                   "zero_direction_near_pi_fraction", "zero_direction_sign_changes_per_s")}
    return label, scenario_name, keep


def _evaluate(results: dict) -> None:
    for r in results.values():
        if "findings" not in r and len(r["runs"]) == r["n_runs"]:
            r["findings"] = {f["id"]: {"holds": f["holds"], "explanation": f["explanation"]}
                             for f in _findings_from_metrics(r["runs"])}


def run_study(*, set_name: str = DEFAULT_SET, jobs: int = 2, duration: float | None = None,
              only: list[str] | None = None, progress=None, on_plant=None) -> dict:
    """Run every plant's ten paper runs; returns {"plants": {label: {"overrides", "runs", "findings"}}}.
    ``on_plant(study)`` is called whenever a plant's runs are complete (partial studies can be
    written as they grow: plants without findings yet are left out of the tables)."""
    from ucat_twin.sim.scenario import PAPER_SCENARIOS

    todo = plants(set_name)
    if only:
        todo = [t for t in todo if t[0] == "nominal" or t[0].split(":")[0] in only]
    work = [(label, name, set_name, ov, duration) for label, ov in todo for name in PAPER_SCENARIOS]
    results: dict[str, dict] = {label: {"overrides": ov, "runs": {}, "n_runs": len(PAPER_SCENARIOS)}
                                for label, ov in todo}
    study = {"set": set_name, "duration": duration, "plants": results}

    def take(label, name, m):
        results[label]["runs"][name] = m
        if progress:
            progress(label, name, m)
        if len(results[label]["runs"]) == results[label]["n_runs"]:
            _evaluate(results)
            if on_plant:
                on_plant(study)

    if jobs <= 1:
        for label, name, m in map(_run, work):
            take(label, name, m)
    else:
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            for label, name, m in ex.map(_run, work, chunksize=1):
                take(label, name, m)
    _evaluate(results)
    return study


def _done(study: dict) -> dict:
    return {k: v for k, v in study["plants"].items() if "findings" in v}


def flip_table(study: dict) -> list[dict]:
    """Per finding: the nominal verdict and the plants (parameter:end) where the verdict differs."""
    plants_ = _done(study)
    if "nominal" not in plants_:
        return []
    nominal = plants_["nominal"]["findings"]
    rows = []
    for fid in FINDING_IDS:
        base = nominal.get(fid, {}).get("holds")
        flips = [label for label, r in plants_.items()
                 if label != "nominal" and r["findings"].get(fid, {}).get("holds") != base]
        if base is True:
            verdict = "fragile" if flips else "robust"
        elif base is False:
            verdict = "not reproduced; holds at some end" if flips else "not reproduced anywhere in the box"
        else:
            verdict = "not evaluated"
        rows.append({"id": fid, "nominal": base, "flipped_by": flips, "verdict": verdict})
    return rows


def _v(x) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.3f}"


def study_markdown(study: dict) -> str:
    from ucat_twin.sim.scenario import PAPER_SCENARIOS

    pset = parameter_set(study["set"])
    lines = [f"# Sensitivity of the paper's claims, plant set `{study['set']}`", "",
             "Each uncertain value at the low and high end of its range, the others nominal; the ten "
             "paper runs each (`ucat-twin sensitivity`).", "",
             "| claim (@band %) | nominal | verdict | flipped by |", "|---|---|---|---|"]
    for r in flip_table(study):
        nom = {True: "holds", False: "fails", None: "n/a"}[r["nominal"]]
        lines.append(f"| {r['id']} | {nom} | {r['verdict']} | {', '.join(r['flipped_by']) or '-'} |")
    lines += ["", "## Ranges", "", "| value | nominal | low | high | unit |", "|---|---:|---:|---:|---|"]
    for u in pset.uncertain.values():
        lines.append(f"| {u.name} | {u.nominal:.4g} | {u.low:.4g} | {u.high:.4g} | {u.unit} |")
    lines += ["", "## Position RMS (m) of the ten runs per plant, and the verdicts (1 = holds, in the order of "
              "the table above)", ""]
    head = "| plant | " + " | ".join(PAPER_SCENARIOS) + " | verdicts |"
    lines += [head, "|---|" + "---:|" * len(PAPER_SCENARIOS) + "---|"]
    for label, r in _done(study).items():
        cells = [_v(r["runs"].get(n, {}).get("rms_position")) for n in PAPER_SCENARIOS]
        fs = "".join({True: "1", False: "0", None: "-"}[r["findings"].get(f, {}).get("holds")] for f in FINDING_IDS)
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {fs} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ucat-twin sensitivity", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[2] / "renders",
                    help="output folder (default renders/)")
    ap.add_argument("--jobs", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--set", dest="set_name", default=DEFAULT_SET, help="parameter set (default derived)")
    ap.add_argument("--duration", type=float, default=None, help="s per run (default: the scenarios' lap)")
    ap.add_argument("--only", nargs="+", default=None, help="only these uncertain values (and nominal)")
    args = ap.parse_args(argv)
    return run_cli(args.out, jobs=args.jobs, set_name=args.set_name, duration=args.duration, only=args.only)


def run_cli(out: Path, *, jobs: int = 2, set_name: str = DEFAULT_SET, duration: float | None = None,
            only: list[str] | None = None) -> int:
    if not (isinstance(jobs, int) and jobs >= 1):
        raise ConfigError(f"--jobs={jobs!r} is invalid; allowed: an integer >= 1")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ConfigError(f"--duration={duration!r} s is invalid; allowed: a number > 0")
    p = parameter_set(set_name)  # ValueError names the sets
    if only:
        bad = [o for o in only if o not in p.uncertain]
        if bad:
            raise ConfigError(f"--only {bad[0]!r} is not an uncertain value of {set_name!r}; allowed: "
                              f"{', '.join(p.uncertain)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n = [0]

    def progress(label, name, m):
        n[0] += 1
        print(f"[{n[0]}] {label:<28} {name:<12} position RMS {_v(m.get('rms_position'))} m", flush=True)

    total = len(plants(set_name)) if not only else 1 + 2 * len(only)

    def write(study, final=False):
        done = len(_done(study))
        study["flips"] = flip_table(study)
        study["complete"] = final or done == total
        write_json(out / "sensitivity.json", study)
        md = study_markdown(study)
        if not study["complete"]:
            md = f"**Partial: {done} of {total} plants so far.**\n\n" + md
        write_text(out / "sensitivity.md", md)

    study = run_study(set_name=set_name, jobs=jobs, duration=duration, only=only, progress=progress,
                      on_plant=write)
    write(study, final=True)
    print(f"wrote {out / 'sensitivity.json'}\nwrote {out / 'sensitivity.md'}")
    return 0


__all__ = ["FINDING_IDS", "plants", "run_study", "flip_table", "study_markdown", "main", "run_cli"]

if __name__ == "__main__":  # pragma: no cover
    os.environ.setdefault("MUJOCO_GL", "egl")
    raise SystemExit(main())
