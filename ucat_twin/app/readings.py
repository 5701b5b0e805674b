"""``ucat-twin readings``: the paper's claims under four readings of its trial, side by side.

The paper tuned both controllers on its robot in the nominal case and ran the faults with the
gains frozen (Sec. 4.1); its SMC (Eq. 44) uses the authors' own model M of the robot, which they
do not publish. The twin can read that trial in more than one way; this command runs the paper's
ten runs and the ``findings_robustness`` campaign (the ten runs on plants drawn from the derived
set's uncertainty box) in each of the first three readings, and the ten runs in the fourth:

(a) ``paper_gains_plant_model``: Tables 4 and 5's gains; the SMC's nominal model is the plant's
    own parameter set (``[controller] nominal_model = "plant"``: the designer's best model of
    this robot, as Eq. 1 calls M "the mass matrix of the robot");
(b) ``paper_gains_lab_sim_model``: Tables 4 and 5's gains; the nominal model is the ``lab_sim``
    set (``nominal_model = "lab_sim"``, the twin's behaviour before the model was a scenario
    field);
(c) ``tuned_gains``: the gains ``ucat-twin tune`` found on this plant's nominal lap
    (``scenarios/gains/tuned_pid.toml``, ``scenarios/gains/tuned_smc.toml``), frozen for every
    fault run, with the nominal model they were tuned with (the file's ``[controller]`` fields, as
    a scenario that bases on the file gets them);
(d) ``camera_in_the_loop``: reading (a) with the robot's own sensing, as on the robot (Sec. 4.1):
    position fixes from the hull camera's marker detections, position and velocity from the state
    estimator (``[sensors] position_source = "camera"``, ``velocity_source = "estimated"``); the
    ten runs only (no campaign). ``--only camera_in_the_loop --merge`` recomputes it alone and
    keeps the other readings of the existing readings.json.

Each reading changes the scenarios only: the plants, faults, seeds and the claims table are the
same. No reading, band or tuning objective was chosen by looking at the fault runs or at the
claims' verdicts; the readings are the three the paper's text allows, fixed before any was run.

A reading whose scenarios cannot be built (a gains file not written yet, a scenario field this
version does not know) is reported as not available, with the one-line reason, and the others
run. Outputs: ``OUT/readings.md`` (the claims with one verdict column per reading, and the
robustness fractions: the share of sampled plants on which each claim holds) and
``OUT/readings.json`` (every number behind them); the campaigns' stores go to
``RUNS/<reading>/findings_robustness`` (resumable, as any campaign).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.io import json_text, write_text

CAMPAIGN = "findings_robustness"
"""The campaign each reading runs (scenarios/campaigns/findings_robustness.toml)."""
DEFAULT_RUNS = Path("runs") / "readings"
STATEMENT = ("No reading, band or tuning objective was chosen by looking at the fault runs or at the claims' "
             "verdicts: the readings are the three the paper's text allows and the paper's own sensing (the camera "
             "in the loop, with the estimator's model and noise stated before it ran), the claims' readings and bands "
             "were written from its words, and the tuning objective was fixed, before any of them was run; the "
             "results are reported whatever they are.")


@dataclass(frozen=True)
class Reading:
    """One reading of the paper's trial: how each paper scenario is changed."""

    key: str
    label: str
    description: str
    controller: dict
    """``[controller]`` fields set in every scenario (e.g. nominal_model)."""
    gains_files: dict
    """controller type -> gains file under scenarios/ whose ``[controller.<type>]`` table replaces
    the scenario's gains (empty: the paper's Tables 4 and 5)."""
    sensors: dict = dataclasses.field(default_factory=dict)
    """``[sensors]`` fields set in every scenario (the camera reading's sources)."""
    campaign: bool = True
    """False: the ten paper runs only (the camera reading: 640 camera laps are beyond its budget)."""


READINGS: tuple[Reading, ...] = (
    Reading("paper_gains_plant_model", "(a) paper gains, model = plant",
            "Tables 4 and 5's gains; the SMC's nominal model is the plant's own parameter set",
            {"nominal_model": "plant"}, {}),
    Reading("paper_gains_lab_sim_model", "(b) paper gains, model = lab_sim",
            "Tables 4 and 5's gains; the SMC's nominal model is the lab_sim parameter set",
            {"nominal_model": "lab_sim"}, {}),
    Reading("tuned_gains", "(c) gains tuned on nominal, frozen",
            "the gains ucat-twin tune found on this plant's nominal lap, the same for every fault run",
            {}, {"pid": "gains/tuned_pid.toml", "smc": "gains/tuned_smc.toml"}),
    Reading("camera_in_the_loop", "(d) camera in the loop, paper gains, model = plant",
            "reading (a) with the robot's own sensing: position from the hull camera's marker fixes "
            "(position_source = camera), position and velocity from the Kalman filter (velocity_source = estimated)",
            {"nominal_model": "plant"}, {}, {"position_source": "camera", "velocity_source": "estimated"}, False),
)
READING_KEYS = tuple(r.key for r in READINGS)


def _shown_path(path: Path) -> str:
    """A gains file's path as the messages show it: relative to the shipped scenarios' parent
    (``scenarios/gains/tuned_pid.toml``) when it is there, else as given."""
    from ucat_twin.sim.scenario import SCENARIO_DIR

    try:
        return str(Path(path).resolve().relative_to(SCENARIO_DIR.resolve().parent))
    except ValueError:
        return str(path)


def _gains_file(path: Path, ctype: str) -> dict:
    """The ``[controller]`` table of a gains file (its ``<ctype>`` gain table and any other field it
    sets, e.g. the nominal model the gains were tuned with); ConfigError naming what is wrong."""
    shown = _shown_path(path)
    if not path.is_file():
        raise ConfigError(f"{shown}: missing (write it with: ucat-twin tune {ctype} --out {shown})")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise ConfigError(f"{shown}: not a readable gains file ({' '.join(str(err).split())})") from None
    ctl = data.get("controller")
    if not isinstance(ctl, dict) or not isinstance(ctl.get(ctype), dict) or not ctl[ctype]:
        raise ConfigError(f"{shown}: controller.{ctype}: missing; allowed: the gain table written by ucat-twin tune")
    if ctl.get("type", ctype) != ctype:
        raise ConfigError(f"{shown}: controller.type: got {ctl['type']!r}; allowed: {ctype!r}")
    return ctl


def reading_scenario(reading: Reading, base, scenario_dir: Path | None = None):
    """The scenario ``base`` (a Scenario) as the reading runs it; raises ConfigError (a
    ScenarioError naming the field) when the reading cannot be built on this version."""
    from ucat_twin.sim.scenario import SCENARIO_DIR, scenario_from_dict

    folder = Path(scenario_dir) if scenario_dir is not None else SCENARIO_DIR
    data = copy.deepcopy(base.to_dict())
    ctl = data.setdefault("controller", {})
    ctl.update(reading.controller)
    if reading.sensors:
        data["sensors"] = {**(data.get("sensors") or {}), **reading.sensors}
    ctype = ctl.get("type")
    if ctype in reading.gains_files:
        # as a scenario that bases on the gains file: its [controller] fields over the scenario's
        # (the nominal model the gains were tuned with, if it names one), its gain table merged key by key
        fctl = _gains_file(folder / reading.gains_files[ctype], ctype)
        merged = dict(ctl.get(ctype) or {})
        for gain, per_dof in fctl[ctype].items():
            merged[gain] = {**(merged.get(gain) or {}), **per_dof} if isinstance(per_dof, dict) else per_dof
        ctl.update({k: v for k, v in fctl.items() if k not in ("type", ctype)})
        ctl[ctype] = merged
    return scenario_from_dict(data, source=f"reading {reading.key}: {base.name}")


def _tasks(scenarios, duration: float | None):
    from ucat_twin.campaign.spec import SampleTask

    out = []
    for i, sc in enumerate(scenarios):
        d = sc.to_dict()
        if duration is not None:
            d["duration"] = duration
        key = hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()
        out.append(SampleTask(index=i, key=key, base=sc.name, point={}, scenario=d, controller=sc.controller.type))
    return out


def paper_runs(reading: Reading, duration: float | None = None, scenario_dir: Path | None = None) -> dict[str, dict]:
    """The paper's ten runs in the reading, as lockstep batches: run name -> metrics (a run that
    could not be run at all: absent, its error in ``metrics["error"]`` of a stub)."""
    from ucat_twin.campaign.runner import run_samples
    from ucat_twin.sim.scenario import PAPER_SCENARIOS, SCENARIO_DIR, load_scenario

    scs = [reading_scenario(reading, load_scenario(SCENARIO_DIR / f"{n}.toml"), scenario_dir) for n in PAPER_SCENARIOS]
    rows = run_samples(_tasks(scs, duration))
    out = {}
    for name, row in zip(PAPER_SCENARIOS, rows):
        if row.get("metrics") is None:
            raise ConfigError(f"reading {reading.key}: {name} could not run ({row.get('error')})")
        out[name] = row["metrics"]
    return out


def reading_campaign(reading: Reading, duration: float | None = None, scenario_dir: Path | None = None):
    """The findings_robustness campaign with each base scenario in the reading."""
    from ucat_twin.campaign.spec import load_campaign, resolve_campaign_path

    camp = load_campaign(resolve_campaign_path(CAMPAIGN))
    bases = tuple(reading_scenario(reading, b, scenario_dir) for b in camp.bases)
    return dataclasses.replace(camp, bases=bases, duration=duration if duration is not None else camp.duration,
                               description=f"{camp.description}; reading {reading.key}")


def robustness(reading: Reading, folder: Path, *, samples: int | None, workers: int | None,
               duration: float | None, scenario_dir: Path | None = None) -> dict:
    """Run (or resume) the reading's campaign in ``folder``; per flat verdict the share of plants on
    which it holds (campaign.maps.findings_table)."""
    from ucat_twin.campaign.driver import run_campaign
    from ucat_twin.campaign.maps import design_rows, findings_by_point, findings_table
    from ucat_twin.campaign.store import Store

    camp = reading_campaign(reading, duration, scenario_dir)
    res = run_campaign(camp, folder, samples=samples, workers=workers)
    store = Store.read(folder)
    try:
        rows = design_rows(camp, store, samples)
    finally:
        store.close()
    per_point, missing = findings_by_point(rows)
    return {"plants": len(per_point), "points_missing_a_run": missing, "samples_run": res.ran,
            "table": findings_table(per_point)}


def run_readings(*, keys: Sequence[str] = READING_KEYS, samples: int | None = None, workers: int | None = None,
                 duration: float | None = None, runs_dir: Path = DEFAULT_RUNS, campaign: bool = True,
                 progress=None, scenario_dir: Path | None = None) -> dict:
    """Every reading in ``keys``: its availability, the ten runs' claims, the campaign's fractions.
    ``scenario_dir``: where the gains files are looked for (default the shipped scenarios/)."""
    from ucat_twin.report.claims import shipped_claims
    from ucat_twin.report.findings import claims_from_metrics

    out = {"readings": [], "statement": STATEMENT, "samples": samples, "duration": duration}
    for reading in READINGS:
        if reading.key not in keys:
            continue
        entry = {"key": reading.key, "label": reading.label, "description": reading.description,
                 "available": True, "reason": None}
        try:
            from ucat_twin.sim.scenario import PAPER_SCENARIOS, SCENARIO_DIR, load_scenario

            for n in PAPER_SCENARIOS:  # every scenario of the reading builds, before anything runs
                reading_scenario(reading, load_scenario(SCENARIO_DIR / f"{n}.toml"), scenario_dir)
        except ConfigError as err:
            entry["available"], entry["reason"] = False, " ".join(str(err).split())
            out["readings"].append(entry)
            if progress:
                progress(f"{reading.key}: not available ({entry['reason']})")
            continue
        if progress:
            progress(f"{reading.key}: the ten paper runs")
        metrics = paper_runs(reading, duration, scenario_dir)
        entry["runs"] = {n: {k: m.get(k) for k in ("complete", "rms", "rms_position", "saturation_fraction", "gains",
                                                    "nominal_model", "fix_error", "estimator") if k in m}
                         for n, m in metrics.items()}
        entry["claims"] = claims_from_metrics(metrics)
        if campaign and reading.campaign:
            if progress:
                progress(f"{reading.key}: campaign {CAMPAIGN}")
            entry["robustness"] = robustness(reading, Path(runs_dir) / reading.key / CAMPAIGN, samples=samples,
                                             workers=workers, duration=duration, scenario_dir=scenario_dir)
        out["readings"].append(entry)
    table = shipped_claims()
    out["bands"] = list(table.bands)
    out["claims"] = [{"id": c.id, "title": c.title, "where": c.where, "banded": c.banded, "evaluator": c.evaluator}
                     for c in table.claims]
    return out


# -- Markdown ------------------------------------------------------------------------------------------
def _fraction(t: dict | None) -> str:
    if t is None or not t["evaluated"]:
        return "-"
    return f"{t['fraction']:.2f}"


def readings_markdown(study: dict) -> str:
    """The claims with one verdict column per reading, then the robustness fractions."""
    from ucat_twin.report.claims import band_label, verdict_text

    rd = study["readings"]
    bands = study["bands"]
    lines = [f"The paper's claims in {len(rd)} readings of its trial: the verdict on the ten paper runs, one column "
             "per reading" + (f" (runs of {study['duration']:g} s, not one lap: a quick configuration)"
                              if study.get("duration") else "") + ".", ""]
    for r in rd:
        lines.append(f"- **{r['label']}**: {r['description']}" + ("" if r["available"] else
                                                                  f"; *not available*: {r['reason']}"))
    lines += ["", "| claim | " + " | ".join(r["label"] for r in rd) + " |", "|---|" + "---|" * len(rd)]
    by_reading = [{c["id"]: c for c in r.get("claims", [])} for r in rd]
    for c in study["claims"]:
        cells = []
        for r, res in zip(rd, by_reading):
            cells.append(verdict_text(res[c["id"]]) if c["id"] in res else "-")
        lines.append(f"| {c['title']} | " + " | ".join(cells) + " |")
    have = [r for r in rd if r.get("robustness")]
    if have:
        lines += ["", f"Robustness: the share of the sampled plants of `{CAMPAIGN}` on which each claim holds "
                  "(a banded claim: one share per band, " + ", ".join(band_label(b) for b in bands) + ").", ""]
        lines += ["| claim | " + " | ".join(f"{r['label']} ({r['robustness']['plants']} plants)" for r in have) + " |",
                  "|---|" + "---|" * len(have)]
        tables = [{t["id"]: t for t in r["robustness"]["table"]} for r in have]
        for c in study["claims"]:
            if c["evaluator"] == "unscored":
                continue
            ids = [f"{c['id']}@{100 * b:g}" for b in bands] if c["banded"] else [c["id"]]
            cells = [" / ".join(_fraction(t.get(i)) for i in ids) for t in tables]
            lines.append(f"| {c['title']} | " + " | ".join(cells) + " |")
    lines += _sensing_lines(rd)
    lines += ["", study["statement"]]
    return "\n".join(lines) + "\n"


def _sensing_lines(rd: list) -> list[str]:
    """Per reading whose runs carry the estimator's metrics: per run the position RMS, the fixes'
    error against the truth, the detection rate and the estimate's error."""
    out: list[str] = []
    for r in rd:
        runs = {n: m for n, m in (r.get("runs") or {}).items() if m.get("fix_error")}
        if not runs:
            continue
        out += ["", f"Sensing in {r['label']}: per run the 3-D position RMS, the position fixes' horizontal error "
                "against the truth (mean / p95 / max), the share of camera frames that gave a fix, the mean fix "
                "latency, and the RMS of the estimate minus the truth (position x, y; body velocity u, v).", "",
                "| run | position RMS (m) | fix error mean / p95 / max (m) | detection rate | latency (s) | "
                "estimate x / y (m) | estimate u / v (m/s) |", "|---|---|---|---|---|---|---|"]
        for n, m in runs.items():
            fe, es = m["fix_error"], m.get("estimator") or {}
            pos = m.get("rms_position")
            out.append(f"| {n} | {'-' if pos is None else f'{pos:.3f}'} | {fe['mean_m']:.4f} / {fe['p95_m']:.4f} / "
                       f"{fe['max_m']:.4f} | {fe['detection_rate']:.3f} | {fe['latency_mean_s']:.3f} | "
                       f"{es.get('rms_x', 0.0):.4f} / {es.get('rms_y', 0.0):.4f} | "
                       f"{es.get('rms_u', 0.0):.4f} / {es.get('rms_v', 0.0):.4f} |")
    return out


def merged_study(path: Path, study: dict) -> dict:
    """``study`` with the readings it did not run taken from the study already at ``path``
    (``readings --merge``: one reading recomputed alone, the others kept), in READINGS' order.
    A study of another run length (``duration``) is not merged: ConfigError."""
    path = Path(path)
    if not path.is_file():
        return study
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
        kept = {r["key"]: r for r in old["readings"]}
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ConfigError(f"--merge: {path} is not a readings file ({' '.join(str(err).split())})") from None
    if old.get("duration") != study.get("duration"):
        raise ConfigError(f"--merge: {path} holds runs of duration {old.get('duration')!r}, not "
                          f"{study.get('duration')!r}; allowed: the same --duration")
    kept.update({r["key"]: r for r in study["readings"]})
    return {**study, "readings": [kept[k] for k in READING_KEYS if k in kept]}


def check_out(folder: Path) -> Path:
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"--out {str(folder)!r}: not a folder")
    return folder


def run_cli(out: Path, *, keys: Sequence[str] | None = None, samples: int | None = None, workers: int | None = None,
            duration: float | None = None, runs_dir: Path = DEFAULT_RUNS, campaign: bool = True, stream=None,
            scenario_dir: Path | None = None, merge: bool = False) -> int:
    """The command: check the options, run every reading, write OUT/readings.md and .json
    (``scenario_dir``: where the gains files are looked for, default the shipped scenarios/)."""
    import sys

    from ucat_twin.report.findings import findings_jsonable

    stream = sys.stderr if stream is None else stream
    keys = tuple(keys) if keys else READING_KEYS
    bad = [k for k in keys if k not in READING_KEYS]
    if bad:
        raise ConfigError(f"--only {bad[0]!r}: not a reading; allowed: {', '.join(READING_KEYS)}")
    if samples is not None and samples < 1:
        raise ConfigError(f"--samples: must be >= 1 (got {samples})")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers: must be >= 1 (got {workers})")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ConfigError(f"--duration: must be a number > 0 (got {duration})")
    out = check_out(out)
    runs_dir = Path(runs_dir)
    if runs_dir.exists() and not runs_dir.is_dir():
        raise ConfigError(f"--runs {str(runs_dir)!r}: not a folder")
    study = run_readings(keys=keys, samples=samples, workers=workers, duration=duration, runs_dir=runs_dir,
                         campaign=campaign, progress=lambda text: print(text, file=stream, flush=True),
                         scenario_dir=scenario_dir)
    if merge:
        study = merged_study(out / "readings.json", study)
    md = readings_markdown(study)
    text = json_text(findings_jsonable(study))
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "readings.json", text)
    write_text(out / "readings.md", md)
    print(f"wrote {out / 'readings.json'}\nwrote {out / 'readings.md'}")
    return 0


__all__ = ["CAMPAIGN", "READINGS", "READING_KEYS", "Reading", "STATEMENT", "paper_runs", "reading_campaign",
           "reading_scenario", "readings_markdown", "robustness", "run_cli", "run_readings", "merged_study"]
