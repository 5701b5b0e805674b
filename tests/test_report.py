"""Tests of ucat_twin.report: figures, RMS table and findings from synthetic run folders.

The run folders are built here: a RunLog whose rows follow the paper's ellipse (Eqs. 46-49,
Table 3) with known, constant tracking errors, and metrics.json from the real
ucat_twin.sim.metrics.compute_metrics, written through ucat_twin.app.cli.write_run's format.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from ucat_twin.report import figures, paper, runs
from ucat_twin.report import findings as fnd
from ucat_twin.report import make_report
from ucat_twin.report.claims import load_claims
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.io import write_json
from ucat_twin.sim.metrics import compute_metrics
from ucat_twin.core.params import FIN_NAMES
from ucat_twin.sim.runlog import RunLog

from conftest import scenario_stub

DT = 0.1  # s, coarser than the 10 ms control period: keeps the tests fast
LAP = 2 * math.pi / 0.06


def _scenario(name, controller, faults=(), duration=LAP):
    return scenario_stub(name, controller, [(f, "dead", t) for f, t in faults], duration=duration)


def make_log(err=(0.05, 0.02, 0.01, 0.03), faults=(), duration=LAP, stop_at=None):
    """A log along the ellipse with constant errors eta_d - eta = (ex, ey, ez, epsi)."""
    t = np.arange(0.0, duration + 1e-9, DT)
    if stop_at is not None:
        t = t[t <= stop_at]
    w = 0.06
    x_d = 1.2 * np.sin(w * t)
    y_d = 0.75 * (1.0 - np.cos(w * t))
    z_d = 0.3 * (1.0 - np.exp(-t / 5.0))
    psi_d = np.unwrap(np.arctan2(0.75 * w * np.sin(w * t), 1.2 * w * np.cos(w * t)))
    log = RunLog(capacity=len(t))
    ex, ey, ez, epsi = err
    for k, tk in enumerate(t):
        eta_d = np.array([x_d[k], y_d[k], z_d[k], 0.0, 0.0, psi_d[k]])
        eta = eta_d - np.array([ex, ey, ez, 0.0, 0.0, epsi])
        # the twin reports psi wrapped to [-pi, pi)
        eta[5] = (eta[5] + math.pi) % (2 * math.pi) - math.pi
        amp = 0.6 + 0.3 * np.sin(0.2 * tk + np.arange(4))
        phi = np.sin(0.1 * tk + np.arange(4)) * 2.5
        fault = np.zeros(4)
        for fin, tf in faults:
            if tk >= tf:
                i = FIN_NAMES.index(fin)
                amp[i] = 0.0
                fault[i] = 1.0
        log.append(t=tk, eta=eta, eta_d=eta_d, nu=np.zeros(6), tau=np.zeros(6),
                   amplitude_cmd=amp, zero_direction_cmd=phi, amplitude_real=amp * 0.95,
                   zero_direction_real=phi * 0.98, thrust=14.48 * (1 - np.cos(amp)),
                   force_alloc=np.ones(4), fault=fault, alloc_faulty=fault,
                   saturated=float(k % 4 == 0), scale=1.0)
    return log


def make_run(root: Path, name, controller, err=(0.05, 0.02, 0.01, 0.03), faults=(), stop_at=None) -> Path:
    from ucat_twin.core.errors import PhysicsError

    sc = _scenario(name, controller, faults)
    log = make_log(err, faults, stop_at=stop_at)
    error = PhysicsError("qacc is NaN", t=stop_at, quantity="qacc") if stop_at is not None else None
    folder = root / name
    folder.mkdir(parents=True)
    log.write_csv(folder / "log.csv")
    write_json(folder / "metrics.json", compute_metrics(log, sc, error=error))
    return folder


PAPER_ERRORS = {  # (ex, ey, ez, epsi): crafted so that the RMS claims hold
    "nominal_pid": (0.05, 0.03, 0.02, 0.05),
    "nominal_smc": (0.03, 0.02, 0.01, 0.03),
    "rr_pid": (0.08, 0.05, 0.09, 0.08),
    "rr_smc": (0.05, 0.03, 0.04, 0.05),
    "rl_pid": (0.20, 0.15, 0.10, 0.40),
    "rl_smc": (0.06, 0.04, 0.02, 0.06),
    "fl_pid": (0.15, 0.04, 0.03, 0.07),
    "fl_smc": (0.05, 0.03, 0.02, 0.05),
    "fr_pid": (0.40, 0.30, 0.10, 0.30),
    "fr_smc": (0.10, 0.08, 0.03, 0.10),
}


def _fault_of(name):
    scen = name.split("_")[0]
    fin = paper.SCENARIO_FAULTY_FIN[scen]
    return () if fin is None else ((fin, 0.0),)


@pytest.fixture(scope="module")
def paper_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    dirs = [make_run(root, n, n.split("_")[1], e, _fault_of(n)) for n, e in PAPER_ERRORS.items()]
    dirs.append(make_run(root, "fr_fails_mid_smc", "smc", (0.07, 0.05, 0.02, 0.06), (("FR", 30.0),)))
    return root, dirs


@pytest.fixture(scope="module")
def full_report(paper_runs, tmp_path_factory):
    _, dirs = paper_runs
    out = tmp_path_factory.mktemp("report")
    return out, make_report(dirs, out)


def test_synthetic_metrics_match_the_crafted_errors(paper_runs):
    root, _ = paper_runs
    m = json.loads((root / "rl_pid" / "metrics.json").read_text())
    ex, ey, ez, epsi = PAPER_ERRORS["rl_pid"]
    assert m["rms"]["x"] == pytest.approx(ex, rel=1e-9)
    assert m["rms"]["psi"] == pytest.approx(epsi, rel=1e-9)
    assert m["rms_position"] == pytest.approx(math.sqrt(ex**2 + ey**2 + ez**2), rel=1e-9)


def test_every_file_is_written_and_pngs_decode_at_their_size(full_report):
    out, written = full_report
    names = sorted(p.name for p in written)
    expected = sorted([
        "fig6_paths_pid.png", "fig7_paths_smc.png", "fig8_fins_pid.png", "fig9_fins_smc.png",
        "fig10_rms.png", "fig11_xy_errors.png", "saturation.png", "run_fr_fails_mid_smc.png",
        "rms_table.md", "rms_table.csv", "findings.json", "findings.md", "claims.md",
    ])
    assert names == expected
    kinds = {"fig6_paths_pid.png": "paths", "fig7_paths_smc.png": "paths", "fig8_fins_pid.png": "fins",
             "fig9_fins_smc.png": "fins", "fig10_rms.png": "rms", "fig11_xy_errors.png": "xy_errors",
             "saturation.png": "saturation", "run_fr_fails_mid_smc.png": "run"}
    for name, kind in kinds.items():
        img = imread(out / name)
        w, h = figures.figure_size_px(kind)
        assert img.shape[:2] == (h, w), name
        assert float(np.std(img[..., :3])) > 0.05, f"{name} looks blank"
    assert figures.figure_size_px("paths") == (1500, 1700)
    assert not list(out.glob(".*tmp*")), "temporary files left behind"


def test_table_numbers_equal_the_metrics(full_report, paper_runs):
    out, _ = full_report
    root, _ = paper_runs
    with (out / "rms_table.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["run"] for r in rows] == list(paper.PAPER_RUNS) + ["fr_fails_mid_smc"]
    md = (out / "rms_table.md").read_text().splitlines()
    assert len(md) == 2 + len(rows)
    for row, md_line in zip(rows, md[2:]):
        m = json.loads((root / row["run"] / "metrics.json").read_text())
        assert float(row["rms_x_m"]) == m["rms"]["x"]
        assert float(row["rms_y_m"]) == m["rms"]["y"]
        assert float(row["rms_z_m"]) == m["rms"]["z"]
        assert float(row["rms_psi_rad"]) == m["rms"]["psi"]
        assert float(row["rms_position_m"]) == m["rms_position"]
        assert float(row["saturation_fraction"]) == m["saturation_fraction"]
        assert row["complete"] == "true"
        assert row["controller"] == m["controller"]
        cells = [c.strip() for c in md_line.strip("|").split("|")]
        assert cells[0] == row["run"]
        assert float(cells[8]) == pytest.approx(m["rms_position"], abs=5e-5)
        assert float(cells[9]) == pytest.approx(100 * m["saturation_fraction"], abs=0.05)
    by = {r["run"]: r for r in rows}
    assert by["fr_fails_mid_smc"]["scenario"] == "other"
    assert by["fr_fails_mid_smc"]["faults"] == "FR dead at 30 s"
    assert by["rl_pid"]["scenario"] == "RL"
    # every 4th tick saturated in the synthetic logs
    assert float(by["nominal_smc"]["saturation_fraction"]) == pytest.approx(0.25, abs=0.01)


def test_claims_are_scored_from_the_runs_metrics(paper_runs, full_report):
    root, dirs = paper_runs
    out, _ = full_report
    data = json.loads((out / "findings.json").read_text())
    res = {r["id"]: r for r in data["claims"]}
    assert data["bands"] == [0.05, 0.1, 0.2, 0.5, 1.0]
    ex = {n: PAPER_ERRORS[n] for n in ("nominal_pid", "nominal_smc")}
    geo = math.prod(s / p for s, p in zip(ex["nominal_smc"], ex["nominal_pid"])) ** 0.25
    r = res["nominal_smc_lower_rms"]
    assert r["holds"] is True and r["numbers"]["nominal_smc/nominal_pid_geomean"] == pytest.approx(geo, rel=1e-9)
    # the largest nominal error over its scale: PID's x 0.05 m of L_y = 0.75 m
    assert res["nominal_accurate"]["numbers"]["largest_rms_over_scale"] == pytest.approx(0.05 / 0.75, rel=1e-9)
    assert res["nominal_accurate"]["holds_at"] == [False, True, True, True, True]
    assert res["fr_smc_all_dofs_better"]["holds"] is True and res["rl_pid_all_dofs_decline"]["holds_at"] == [True] * 5
    assert res["nominal_lag"]["holds"] is None and res["nominal_lag"]["evaluator"] == "unscored"
    # the synthetic logs give every fin the same command pattern in every run: no smoother controller
    assert res["rr_smc_smoother"]["holds_at"] == [False] * 5
    # the flat verdicts of the folders are the same results
    flat = fnd.findings(dirs)
    assert [f["id"] for f in flat] == list(fnd.FINDING_IDS)
    assert {f["id"]: f["holds"] for f in flat}["fl_pid_only_x@50"] == res["fl_pid_only_x"]["holds_at"][3]
    md = (out / "findings.md").read_text()
    assert md.count("\n## ") == len(data["claims"]) and "> For Scenario 1 (nominal), both the PID" in md
    table = (out / "claims.md").read_text().splitlines()
    assert table[0] == "| claim | where | verdict |"
    assert sum(line.startswith("| Nominal: both controllers track accurately |") for line in table) == 2


def _metrics(**errs):
    """Crafted metrics dicts: name -> (x, y, z, psi[, complete])."""
    out = {}
    for name, e in errs.items():
        x, y, z, psi = e[:4]
        complete = e[4] if len(e) > 4 else True
        out[name] = {"scenario": name, "controller": name.split("_")[1], "complete": complete, "faults": [],
                     "rms": {"x": x, "y": y, "z": z, "psi": psi},
                     "rms_position": math.sqrt(x * x + y * y + z * z), "duration_s": LAP,
                     "duration_requested_s": LAP}
    return out


def _base_metrics():
    return _metrics(**{n: e for n, e in PAPER_ERRORS.items()})


def test_findings_from_metrics_flip_where_the_crafted_metrics_contradict_the_paper():
    m = _base_metrics()
    before = {f["id"]: f["holds"] for f in fnd.findings_from_metrics(m)}
    assert before["smc_better_under_faults"] is True and before["fr_worst_case_pid"] is True
    bad = dict(m)
    bad.update(_metrics(rr_smc=(0.09, 0.06, 0.10, 0.09)))     # SMC worse than PID under RR
    bad.update(_metrics(rl_pid=(0.45, 0.35, 0.10, 0.40)))     # RL now PID's hardest
    res = {f["id"]: f for f in fnd.findings_from_metrics(bad)}
    assert res["smc_better_under_faults"]["holds"] is False and res["rr_smc_better"]["holds"] is False
    assert "rr_smc/rr_pid" in res["smc_better_under_faults"]["explanation"]
    assert res["fr_worst_case_pid"]["holds"] is False
    # metrics without the command fields (an older version): those claims are not evaluated
    assert res["rr_smc_smoother@20"]["holds"] is None and "lack command_tv_per_s" in res["rr_smc_smoother@20"][
        "explanation"]
    with pytest.raises(ConfigError, match="rms.x"):
        fnd.findings_from_metrics({"nominal_pid": {**m["nominal_pid"], "rms": {"x": "big", "y": 0, "z": 0, "psi": 0}}})


def test_findings_are_none_for_missing_runs():
    m = _base_metrics()
    del m["fr_pid"]
    res = {f["id"]: f for f in fnd.findings_from_metrics(m)}
    assert res["smc_better_under_faults"]["holds"] is None
    assert res["fr_worst_case_pid"]["holds"] is None
    assert "fr_pid" in res["fr_worst_case_pid"]["explanation"]
    assert res["nominal_smc_lower_rms"]["holds"] is True
    assert res["rl_smc_superior"]["holds"] is True


def test_subset_leaves_not_run_panels_and_is_deterministic(tmp_path, monkeypatch):
    monkeypatch.setattr(figures, "DPI", 50)  # a quarter of the pixels: keeps the test fast
    root = tmp_path / "runs"
    dirs = [make_run(root, "fr_smc", "smc", PAPER_ERRORS["fr_smc"], (("FR", 0.0),)),
            make_run(root, "rl_pid", "pid", PAPER_ERRORS["rl_pid"], (("RL", 0.0),), stop_at=40.0)]
    loaded = runs.load_runs(dirs)
    slots = runs.paper_slots(loaded)
    fig = figures.figure_paths(slots, "pid")
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert texts.count("not run") == 4 * 3  # four PID scenarios missing, three panels each
    assert any(t.startswith("run stopped at t = 40.0 s") for t in texts)
    fig = figures.figure_paths(slots, "smc")
    assert [t.get_text() for ax in fig.axes for t in ax.texts].count("not run") == 4 * 3
    a = make_report(dirs, tmp_path / "a")
    assert [p.name for p in a] == list(figures.FIGURES) + ["rms_table.md", "rms_table.csv", "findings.json",
                                                          "findings.md", "claims.md"]
    for name in ("fig6_paths_pid.png", "fig8_fins_pid.png"):  # same runs, same bytes
        again = figures.write_figure(name, runs.load_runs(dirs), tmp_path / "b")
        assert again.read_bytes() == (tmp_path / "a" / name).read_bytes(), name
    w, h = figures.figure_size_px("rms")
    assert imread(tmp_path / "a" / "fig10_rms.png").shape[:2] == (h, w) == (260, 850)
    rows = list(csv.DictReader((tmp_path / "a" / "rms_table.csv").open()))
    assert [(r["run"], r["complete"]) for r in rows] == [("rl_pid", "false"), ("fr_smc", "true")]
    assert all(f["holds"] is None for f in fnd.findings(dirs))
    md = (tmp_path / "a" / "findings.md").read_text()
    assert md.count(": not evaluated\n") == sum(c.banded or c.evaluator != "unscored" for c in load_claims().claims)


def test_folder_without_run_files_raises_config_error(tmp_path, paper_runs):
    _, dirs = paper_runs
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ConfigError, match=r"missing metrics.json and log.csv"):
        make_report([dirs[0], empty], tmp_path / "out")
    assert not (tmp_path / "out" / "fig6_paths_pid.png").exists()
    with pytest.raises(ConfigError, match="missing"):
        fnd.findings([tmp_path / "does_not_exist"])
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "metrics.json").write_text("{not json")
    (bad / "log.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ConfigError, match="metrics.json is not readable JSON"):
        runs.load_run(bad)
    (bad / "metrics.json").write_text((dirs[0] / "metrics.json").read_text())
    with pytest.raises(ConfigError, match=rf"log.csv: column 't' missing \(and {len(RunLog.columns) - 1} more\)"):
        runs.load_run(bad)
    with pytest.raises(ConfigError, match="empty list"):
        make_report([], tmp_path / "out")
    with pytest.raises(ConfigError, match="appears twice"):
        runs.load_runs([dirs[0], dirs[0]])
    assert issubclass(ConfigError, ValueError)


def test_real_scenario_files_are_classified(tmp_path):
    """The scenario files of scenarios/ (real loader): the paper's ten land in their slot with the
    right faulty fin, every other file is an 'other' run with its own figure name."""
    from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

    log = make_log(duration=1.0)
    seen = set()
    for path in sorted(SCENARIO_DIR.glob("*.toml")):
        sc = load_scenario(path)
        run = runs.Run(tmp_path, compute_metrics(log, sc), log)
        if sc.name in paper.PAPER_RUNS:
            scen, ctrl = run.slot
            seen.add(sc.name)
            assert ctrl == sc.controller.type
            want = paper.SCENARIO_FAULTY_FIN[scen]
            assert [f["fin"] for f in run.faults] == ([] if want is None else [want]), sc.name
            assert all(f["time"] == 0.0 for f in run.faults)
        else:
            assert run.slot is None, sc.name
            assert figures._safe_name(sc.name) == sc.name
    assert seen == set(paper.PAPER_RUNS)
