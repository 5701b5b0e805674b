"""How robust is each of the paper's claims against the plant's uncertain parameters?

``ucat-twin sensitivity`` (or ``python -m ucat_twin.app.sensitivity``) runs the paper's ten runs
(PAPER_SCENARIOS, one lap each) on the ``derived`` plant at its nominal values, then for each
uncertain value of the set (ucat_twin.core.paramsets.ParameterSet.uncertain) at the low and the
high end of its range, the others nominal: 1 + 2 x 14 = 29 plants, 290 runs. The study is a
campaign, ``scenarios/campaigns/sensitivity.toml`` (``sampling = "one_at_a_time"`` over the plant
axes), run by the campaign engine and store (:mod:`ucat_twin.campaign`): lockstep batches on
worker processes, every finished run kept in the store (``--store``), so that a second invocation
runs only what is missing.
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
import dataclasses
import math
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path

from ucat_twin.campaign.spec import PLANT_PREFIX, Axis, AxisDef, Campaign, load_campaign, resolve_campaign_path
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.io import write_json, write_text
from ucat_twin.core.paramsets import DEFAULT_SET, parameter_set

from ucat_twin.report.findings import FINDING_IDS


def _findings_from_metrics(metrics: dict) -> list[dict]:
    from ucat_twin.report.findings import findings_from_metrics

    return findings_from_metrics(metrics)


ORDER = ("added_inertia_yaw", "drag_surge", "blade_cn", "added_mass_heave", "added_mass_surge", "drag_sway",
         "net_buoyancy", "cob_height", "drag_yaw", "drag_heave", "added_mass_sway", "blade_ca",
         "added_inertia_roll", "added_inertia_pitch")
"""Order in which the uncertain values are studied (the yaw and surge loops' inertia and damping
first: the PID's Routh margins, docs/model.md); values of a set not named here follow."""


def plants(set_name: str = DEFAULT_SET) -> list[tuple[str, dict]]:
    """(label, uncertain-value overrides) of every plant of the study: "nominal", then
    "NAME:low" and "NAME:high" per uncertain value (in ORDER)."""
    out = [("nominal", {})]
    for name, u in _ordered(set_name):
        out.append((f"{name}:low", {name: u.low}))
        out.append((f"{name}:high", {name: u.high}))
    return out


def _ordered(set_name: str) -> list:
    """(name, Uncertain) of the set's uncertain values in ORDER (values not named there follow)."""
    p = parameter_set(set_name)
    names = [n for n in ORDER if n in p.uncertain] + [n for n in p.uncertain if n not in ORDER]
    return [(n, p.uncertain[n]) for n in names]


STUDY_CAMPAIGN = "sensitivity"
"""The study's campaign file, scenarios/campaigns/sensitivity.toml (sampling = "one_at_a_time")."""
DEFAULT_STORE = Path("runs") / "campaigns" / STUDY_CAMPAIGN
"""Where the study's campaign store goes by default (relative to the working folder, like
``ucat-twin campaign``); a second invocation resumes from it."""

_KEEP = ("rms", "rms_position", "saturation_fraction", "complete", "duration_s", "duration_requested_s", "error",
         "faults", "mean_error", "command_tv_per_s", "zero_direction_near_pi_fraction",
         "zero_direction_sign_changes_per_s")
"""The metrics of a run that the study keeps."""


@dataclass(frozen=True)
class _Study(Campaign):
    """The study's campaign, with only some uncertain values (``--only``) studied: the points of
    the others are left out of the design (the store's columns stay the file's)."""

    only: tuple[str, ...] | None = None

    def design(self, samples: int | None = None) -> list[dict]:
        pts = super().design(samples)
        if self.only is None:
            return pts
        return [p for p in pts if not p or next(iter(p))[len(PLANT_PREFIX):] in self.only]


def study_campaign(set_name: str = DEFAULT_SET, duration: float | None = None,
                   only: list[str] | None = None) -> Campaign:
    """The study as a campaign: scenarios/campaigns/sensitivity.toml (the ten paper runs, each
    uncertain value of the derived set alone at both ends of its range), its bases on the plant set
    ``set_name`` (another set: that set's uncertain values as the axes), ``duration`` s per run
    (None: the file's, one lap), only the values ``only`` (None: all)."""
    camp = load_campaign(resolve_campaign_path(STUDY_CAMPAIGN))
    bases, axes = camp.bases, camp.axes
    if {b.model.parameters for b in bases} != {set_name}:
        bases = tuple(replace(b, model=replace(b.model, parameters=set_name)) for b in bases)
        axes = tuple(Axis(PLANT_PREFIX + n, range=(u.low, u.high),
                          adef=AxisDef(PLANT_PREFIX + n, "float", u.unit, u.reason, u.low, u.high))
                     for n, u in ((n, parameter_set(set_name).uncertain[n]) for n, _ in _ordered(set_name)))
    fields = {f.name: getattr(camp, f.name) for f in dataclasses.fields(Campaign)}
    fields.update(bases=bases, axes=axes, duration=camp.duration if duration is None else float(duration))
    return _Study(**fields, only=None if not only else tuple(only))


def _label(point: dict, axes) -> str:
    """The plant label of a design point: "nominal", or "NAME:low" / "NAME:high"."""
    if not point:
        return "nominal"
    (key, value), = point.items()
    axis = next(a for a in axes if a.name == key)
    return f"{key[len(PLANT_PREFIX):]}:{'low' if value == axis.range[0] else 'high'}"


def _evaluate(results: dict) -> None:
    for r in results.values():
        if "findings" not in r and len(r["runs"]) == r["n_runs"]:
            r["findings"] = {f["id"]: {"holds": f["holds"], "explanation": f["explanation"]}
                             for f in _findings_from_metrics(r["runs"])}


def run_study(*, set_name: str = DEFAULT_SET, jobs: int = 2, duration: float | None = None,
              only: list[str] | None = None, store: Path | None = None, progress: bool | None = None,
              log=None) -> dict:
    """Run the study's campaign (:func:`study_campaign`) on the campaign engine and store
    (:func:`ucat_twin.campaign.driver.run_campaign`, ``jobs`` worker processes, the store in
    ``store``, default :data:`DEFAULT_STORE`: samples already there are not run again); returns
    {"set", "duration", "plants": {label: {"overrides", "runs", "n_runs", "findings"}}, "campaign"}."""
    from ucat_twin.campaign.driver import run_campaign
    from ucat_twin.campaign.store import Store
    from ucat_twin.sim.scenario import PAPER_SCENARIOS

    camp = study_campaign(set_name, duration, only)
    folder = Path(store) if store is not None else (
        DEFAULT_STORE if set_name == DEFAULT_SET else DEFAULT_STORE.with_name(f"{STUDY_CAMPAIGN}_{set_name}"))
    t0 = time.perf_counter()
    run = run_campaign(camp, folder, workers=jobs, progress=progress, log=log)
    tasks = camp.tasks()
    st = Store.read(folder)
    try:
        by_key = {r["key"]: r for r in st.rows()}
    finally:
        st.close()
    results: dict[str, dict] = {}
    for t in tasks:
        label = _label(t.point, camp.axes)
        r = results.setdefault(label, {"overrides": {k[len(PLANT_PREFIX):]: v for k, v in t.point.items()},
                                       "runs": {}, "n_runs": len(PAPER_SCENARIOS)})
        row = by_key.get(t.key)
        if row is not None and row["state"] == "done":
            r["runs"][t.base] = {k: row["metrics"].get(k) for k in _KEEP}
    _evaluate(results)
    return {"set": set_name, "duration": duration, "plants": results,
            "campaign": {"file": f"scenarios/campaigns/{STUDY_CAMPAIGN}.toml", "samples": len(tasks)},
            # this invocation (not written to the study's files, which the same command reproduces)
            "_run": {"store": str(folder), "ran": run.ran, "errors": run.errors, "workers": run.workers,
                     "simulated_s": run.simulated_s, "wall_s": time.perf_counter() - t0}}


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
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--set", dest="set_name", default=DEFAULT_SET, help="parameter set (default derived)")
    ap.add_argument("--duration", type=float, default=None, help="s per run (default: the scenarios' lap)")
    ap.add_argument("--only", nargs="+", default=None, help="only these uncertain values (and nominal)")
    ap.add_argument("--store", type=Path, default=None, help=f"campaign store folder (default {DEFAULT_STORE})")
    args = ap.parse_args(argv)
    return run_cli(args.out, jobs=args.jobs, set_name=args.set_name, duration=args.duration, only=args.only,
                   store=args.store)


def run_cli(out: Path, *, jobs: int = 2, set_name: str = DEFAULT_SET, duration: float | None = None,
            only: list[str] | None = None, store: Path | None = None, progress: bool | None = None) -> int:
    if not (isinstance(jobs, int) and jobs >= 1):
        raise ConfigError(f"--jobs={jobs!r} is invalid; allowed: an integer >= 1")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ConfigError(f"--duration={duration!r} s is invalid; allowed: a number > 0")
    p = parameter_set(set_name)  # ConfigError names the sets
    if only:
        bad = [o for o in only if o not in p.uncertain]
        if bad:
            raise ConfigError(f"--only {bad[0]!r} is not an uncertain value of {set_name!r}; allowed: "
                              f"{', '.join(p.uncertain)}")
    if store is not None and Path(store).exists() and not Path(store).is_dir():
        raise ConfigError(f"--store {str(store)!r}: not a folder")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    study = run_study(set_name=set_name, jobs=jobs, duration=duration, only=only, store=store, progress=progress)
    run = study.pop("_run")
    total = len(study["plants"])
    done = len(_done(study))
    study["flips"] = flip_table(study)
    study["complete"] = done == total
    write_json(out / "sensitivity.json", study)
    md = study_markdown(study)
    if not study["complete"]:
        md = f"**Partial: {done} of {total} plants evaluated (runs with errors: see the store).**\n\n" + md
    write_text(out / "sensitivity.md", md)
    print(f"sensitivity: {study['campaign']['samples']} runs ({run['ran']} run now, {run['errors']} errors) on "
          f"{run['workers']} workers in {run['wall_s']:.1f} s wall -> {run['store']}")
    print(f"wrote {out / 'sensitivity.json'}\nwrote {out / 'sensitivity.md'}")
    return 0 if study["complete"] else 1


__all__ = ["DEFAULT_STORE", "FINDING_IDS", "STUDY_CAMPAIGN", "plants", "study_campaign", "run_study", "flip_table",
           "study_markdown", "main", "run_cli"]

if __name__ == "__main__":  # pragma: no cover
    os.environ.setdefault("MUJOCO_GL", "egl")
    raise SystemExit(main())
