"""Campaigns: the design, bad files, the Dask driver, the store's resume, the report.

Sample counts and durations are small (1-3 s runs) so that the file runs in well under a minute.
"""
from __future__ import annotations

import csv
import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from ucat_twin.app.cli import main
from ucat_twin.campaign.driver import run_campaign
from ucat_twin.campaign.maps import (CURRENT_PNG, FAULT_TIME_PNG, SUMMARY_MD, findings_table, wilson_interval)
from ucat_twin.campaign.runner import STATE_DONE, STATE_ERROR, run_sample, run_samples
from ucat_twin.campaign.spec import SampleTask, load_campaign
from ucat_twin.campaign.store import CSV_FILE, DB_FILE, Store
from ucat_twin.core.errors import ConfigError
from ucat_twin.sim.loop import Simulation
from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario, scenario_from_dict

REPO = Path(__file__).resolve().parents[1]

GRID = """
name = "tiny_grid"
base = ["nominal_pid", "nominal_smc"]
duration = 3.0
[axes.fault_fin]
values = ["FR"]
[axes.fault_time]
values = [0.0, 1.5]
[axes.current_speed]
values = [0.0, 0.05]
[axes.current_direction_deg]
values = [0.0, 90.0]
"""

SOBOL = """
base = ["nominal_pid", "fr_smc"]
duration = 3.0
sampling = "sobol"
samples = 5
seed = 7
[axes.fault_time]
range = [0.0, 2.5]
[axes.fault_fin]
values = ["FR", "RR", "RL", "FL", "none"]
[axes.current_direction_deg]
range = [0.0, 360.0]
[axes.seed]
range = [0, 9]
"""


def _write(tmp_path: Path, text: str, name: str = "c.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def _jsonable(m: dict) -> dict:
    return json.loads(json.dumps(m, sort_keys=True, default=float).replace("NaN", "null"))


# --------------------------------------------------------------------------- the design


def test_sampling_is_deterministic_and_inside_the_axes(tmp_path):
    path = _write(tmp_path, SOBOL)
    a, b = load_campaign(path), load_campaign(path)
    ta, tb = a.tasks(), b.tasks()
    assert [t.key for t in ta] == [t.key for t in tb] and [t.point for t in ta] == [t.point for t in tb]
    assert len(a.design()) == 5 and len({json.dumps(p, sort_keys=True) for p in a.design()}) == 5
    # a Sobol sequence: a quick look (--samples 2) is the start of the full design
    assert a.design(2) == a.design()[:2]
    for p in a.design(64):
        assert 0.0 <= p["fault_time"] <= 2.5 and 0.0 <= p["current_direction_deg"] <= 360.0
        assert p["fault_fin"] in ("FR", "RR", "RL", "FL", "none") and p["seed"] in range(10)
    # the sample scenario carries the point: fault, current direction (unit speed kept from the base: 0), seed
    for t in ta:
        sc = t.scenario
        assert sc["seed"] == t.point["seed"] and sc["duration"] == 3.0
        if t.point["fault_fin"] == "none":
            assert sc["faults"] == []
        else:
            assert sc["faults"] == [{"fin": t.point["fault_fin"], "kind": "dead", "time": t.point["fault_time"]}]
    # another seed, another design; LHS deterministic too
    c = load_campaign(_write(tmp_path, SOBOL.replace("seed = 7", "seed = 8"), "c2.toml"))
    assert c.design() != a.design()
    lhs = _write(tmp_path, SOBOL.replace('"sobol"', '"lhs"'), "lhs.toml")
    assert load_campaign(lhs).design() == load_campaign(lhs).design()


def test_grid_is_the_product_and_equal_scenarios_run_once(tmp_path):
    camp = load_campaign(_write(tmp_path, GRID))
    assert len(camp.design()) == 1 * 2 * 2 * 2
    tasks = camp.tasks()
    # with no current the direction does not matter: (speed 0, 90 deg) is the (speed 0, 0 deg) scenario
    assert len(tasks) == 2 * (8 - 2)
    t = next(t for t in tasks if t.point["current_speed"] == 0.05 and t.point["current_direction_deg"] == 90.0)
    n, e, d = t.scenario["water"]["current"]
    assert n == pytest.approx(0.0, abs=1e-15) and e == pytest.approx(0.05) and d == 0.0


BAD = [
    ("[axes.fin_fault]\nvalues = ['FR']\n", "axes.fin_fault: unknown axis"),
    ("[axes.fault_time]\nrange = [2.0, 2.0]\nsteps = 3\n", "axes.fault_time.range: empty range"),
    ("[axes.fault_time]\nvalues = []\n", "axes.fault_time.values: empty list"),
    ("[axes.fault_time]\nrange = [0.0, 50.0]\nsteps = 3\n[axes.fault_fin]\nvalues = ['FR']\n",
     "axes.fault_time.range: fault time outside the run"),
    ("[axes.fault_fin]\nvalues = ['FR', 'XX']\n", "axes.fault_fin.values[1]: not a valid fault_fin value"),
    ("[axes.fault_effectiveness]\nrange = [0.5, 1.5]\nsteps = 2\n[axes.fault_fin]\nvalues = ['FR']\n",
     "axes.fault_effectiveness.range[1]: outside the axis's allowed values"),
    ("[axes.current_speed]\nrange = [0.0, 0.1]\n", "axes.current_speed.steps: required by range"),
    ("[axes.plant.added_mass_surf]\nrange = 'documented'\n", "axes.plant.added_mass_surf: unknown uncertain value"),
    ("[axes.plant.drag_surge]\nscale = [0.2, 1.0]\nsteps = 2\n",
     "axes.plant.drag_surge.range[0]: outside the axis's allowed values"),
    ("[axes.fault_fin]\nvalues = ['FR']\n[axes.fault_effectiveness]\nvalues = [0.5]\n",
     "axes.fault_effectiveness: no sample has a partial fault"),
    ("[axes.fault_fin]\nvalues = ['FR']\n[axes.fault_kind]\nvalues = ['partial']\n",
     "faults[0].effectiveness: required by kind = 'partial'"),  # refused by the scenario loader
]


@pytest.mark.parametrize("axes, message", BAD, ids=[m.split(":")[0] for _, m in BAD])
def test_bad_campaign_files_are_refused_with_one_line_and_nothing_written(tmp_path, capsys, axes, message):
    path = tmp_path / "bad.toml"
    path.write_text('base = ["nominal_pid"]\nduration = 3.0\n' + axes)
    out = tmp_path / "out"
    rc = main(["campaign", str(path), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and message in err and str(path) in err and "Traceback" not in err
    assert not out.exists()
    with pytest.raises(ConfigError):
        load_campaign(path)


def test_unknown_top_key_and_bad_base(tmp_path):
    with pytest.raises(ConfigError, match="samplings: unknown key"):
        load_campaign(_write(tmp_path, 'base = "nominal_pid"\nsamplings = "grid"\n'))
    with pytest.raises(ConfigError, match="base: base scenario not found"):
        load_campaign(_write(tmp_path, 'base = "no_such_scenario"\n'))
    with pytest.raises(ConfigError, match="samples: required by sampling = 'sobol'"):
        load_campaign(_write(tmp_path, 'base = "nominal_pid"\nsampling = "sobol"\n[axes.seed]\nrange = [0, 3]\n'))


# --------------------------------------------------------------------------- running it


@pytest.fixture(scope="module")
def grid_run(tmp_path_factory):
    """The tiny grid campaign through the CLI on a two-worker LocalCluster, with CSV and report."""
    tmp = tmp_path_factory.mktemp("grid")
    path = tmp / "grid.toml"
    path.write_text(textwrap.dedent(GRID))
    out = tmp / "out"
    rc = main(["campaign", str(path), "--out", str(out), "--workers", "2", "--export", "csv", "--report"])
    return path, out, rc


def test_local_cluster_with_two_workers_runs_every_sample(grid_run):
    path, out, rc = grid_run
    assert rc == 0
    camp = load_campaign(path)
    st = Store.read(out)
    rows = st.rows()
    inv = st.invocations()
    st.close()
    assert sorted(r["key"] for r in rows) == sorted(t.key for t in camp.tasks())
    assert all(r["state"] == STATE_DONE and r["complete"] == 1 for r in rows)
    assert all(r["campaign_hash"] == camp.file_hash and r["code_version"] for r in rows)
    assert len(inv) == 1 and inv[0]["workers"] == 2 and "LocalCluster" in inv[0]["cluster"]
    assert inv[0]["simulated_s"] == pytest.approx(3.0 * len(rows))


def test_campaign_row_equals_the_same_scenario_run_alone(grid_run):
    path, out, _ = grid_run
    st = Store.read(out)
    rows = st.rows()
    st.close()
    row = next(r for r in rows if r["base"] == "nominal_smc" and r["params"]["fault_time"] == 1.5
               and r["params"]["current_speed"] == 0.05 and r["params"]["current_direction_deg"] == 90.0)
    # the same scenario written by hand from its file: FR dies at 1.5 s, 0.05 m/s toward east, 3 s
    data = load_scenario(SCENARIO_DIR / "nominal_smc.toml").to_dict()
    data.update(duration=3.0, faults=[{"fin": "FR", "kind": "dead", "time": 1.5}])
    data["water"]["current"] = [0.05 * math.cos(math.pi / 2), 0.05, 0.0]
    alone = Simulation(scenario_from_dict(data)).run().metrics
    assert _jsonable(row["metrics"]) == _jsonable(alone)
    assert row["rms_position"] == alone["rms_position"] and row["rms_psi"] == alone["rms"]["psi"]


def _alone(task) -> dict:
    """The sample run by itself, as ``ucat-twin run`` would (a Simulation: a batch of one)."""
    from ucat_twin.core.paramsets import vary
    from ucat_twin.sim.loop import build_twin

    sc = scenario_from_dict(task.scenario)
    twin = build_twin(sc, parameters=vary(sc.model.parameters, **task.plant)) if task.plant else None
    return Simulation(sc, twin=twin).run().metrics


def _plant_tasks(tmp_path, n: int = 2):
    camp = load_campaign(_write(tmp_path, f"""
        base = ["nominal_smc"]
        duration = 1.0
        [axes.plant.drag_surge]
        scale = [0.5, 2.0]
        steps = {n}
        """, "plants.toml"))
    return camp.tasks()


def test_twin_model_key_is_the_built_twins_without_compiling(tmp_path):
    from ucat_twin.core.paramsets import vary
    from ucat_twin.sim.build import build_twin, twin_model_key

    names = ["nominal_pid", "nominal_smc", "rl_smc", "cross_current_smc", "open_loop_surge_open_water",
             "camera_10hz_smc"]
    for name in names:
        sc = load_scenario(SCENARIO_DIR / f"{name}.toml")
        assert twin_model_key(sc) == build_twin(sc).model_key, name
        assert twin_model_key(sc, scene=False) == build_twin(sc, scene=False).model_key, name
    sc = load_scenario(SCENARIO_DIR / "nominal_smc.toml")
    pset = vary("derived", **_plant_tasks(tmp_path)[0].plant)
    assert twin_model_key(sc, parameters=pset) == build_twin(sc, parameters=pset).model_key
    # the plant, the net buoyancy and the time step change the model; faults, current and seed do not
    assert twin_model_key(sc, parameters=pset) != twin_model_key(sc)
    other = sc.to_dict()
    other["water"]["net_buoyancy"] = other["water"]["net_buoyancy"] + 0.01
    assert twin_model_key(scenario_from_dict(other)) != twin_model_key(sc)
    assert twin_model_key(load_scenario(SCENARIO_DIR / "rl_smc.toml")) == twin_model_key(sc)
    assert twin_model_key(load_scenario(SCENARIO_DIR / "cross_current_smc.toml")) == twin_model_key(sc)


def test_run_samples_batches_each_plant_and_every_row_equals_its_run_alone(tmp_path):
    grid = load_campaign(_write(tmp_path, GRID.replace("duration = 3.0", "duration = 2.0"))).tasks()
    plants = _plant_tasks(tmp_path)
    broken = SampleTask(index=99, key="broken", base="nominal_smc", point={}, controller="smc",
                        scenario=plants[0].scenario, plant={"drag_surge": -1.0})  # outside its range
    tasks = [grid[0], plants[0], broken] + grid[1:7] + [plants[1]] + grid[7:]
    from ucat_twin.campaign.runner import engine_group, prepare

    assert len({engine_group(*prepare(t)) for t in tasks if t is not broken}) == 3  # the grid's plant and two more
    rows = run_samples(tasks, batch_max=5)  # the grid's 12 samples as batches of 4
    assert [r["key"] for r in rows] == [t.key for t in tasks]
    bad = rows[2]
    assert bad["state"] == STATE_ERROR and "drag_surge" in bad["error"] and bad["metrics"] is None
    for t, r in zip(tasks, rows):
        if t is broken:
            continue
        assert r["state"] == STATE_DONE and r["error"] is None and r["simulated_s"] == pytest.approx(t.scenario["duration"])
        assert r["wall_s"] > 0.0
        # bit for bit: a batch gives each sim its result alone
        assert _jsonable(r["metrics"]) == _jsonable(_alone(t)), t.point


def test_a_batch_that_fails_runs_again_sample_by_sample(tmp_path, monkeypatch):
    """A crash inside a batch (here an exception raised by a stand-in for an unforeseen fault while
    stepping, for one sample's seed) costs only that sample: the others still get their rows."""
    import ucat_twin.sim.engine as engine_module

    class Crashing(engine_module.Engine):
        def run(self):
            if any(sc.seed == 13 for sc in self.scenarios):
                raise RuntimeError("stepping failed")
            super().run()

    monkeypatch.setattr(engine_module, "Engine", Crashing)
    camp = load_campaign(_write(tmp_path, 'base = ["nominal_pid"]\nduration = 0.5\n[axes.seed]\nvalues = [12, 13, 14]\n'))
    tasks = camp.tasks()
    rows = run_samples(tasks)
    assert [r["state"] for r in rows] == [STATE_DONE, STATE_ERROR, STATE_DONE]
    assert "RuntimeError: stepping failed" in rows[1]["error"]
    monkeypatch.undo()
    assert _jsonable(rows[0]["metrics"]) == _jsonable(_alone(tasks[0]))


def test_chunks_keep_a_plant_together(tmp_path):
    from ucat_twin.campaign.driver import default_chunk, plan_chunks

    grid = load_campaign(_write(tmp_path, GRID)).tasks()  # 12 samples of one plant
    plants = _plant_tasks(tmp_path, n=3)  # three plants, one sample each
    tasks = [plants[0]] + grid[:5] + [plants[1]] + grid[5:] + [plants[2]]
    chunks = plan_chunks(tasks, 5)
    assert sorted(t.key for c in chunks for t in c) == sorted(t.key for t in tasks)
    assert all(1 <= len(c) <= 5 for c in chunks)
    keys = {t.key for t in grid}
    grid_chunks = [c for c in chunks if any(t.key in keys for t in c)]
    assert [len(c) for c in grid_chunks] == [4, 4, 4] and all(t.key in keys for c in grid_chunks for t in c)
    assert sum(len(c) for c in chunks if c not in grid_chunks) == 3  # the three one-sample plants packed together
    assert [t.index for c in grid_chunks for t in c] == [t.index for t in grid]  # design order within a plant
    assert default_chunk(1000, 2) == 32 and default_chunk(4000, 2) == 64 and default_chunk(12, 2) == 1
    assert default_chunk(1, 8) == 1


def test_csv_export_and_report(grid_run):
    path, out, _ = grid_run
    with open(out / CSV_FILE, newline="") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == len(load_campaign(path).tasks())
    assert {"base", "fault_fin", "fault_time", "current_speed", "current_direction_deg", "state", "rms_position",
            "error", "code_version", "campaign_hash"} <= set(table[0])
    assert {r["fault_time"] for r in table} == {"0.0", "1.5"}
    for name in (FAULT_TIME_PNG, CURRENT_PNG):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (out / SUMMARY_MD).read_text()
    assert "12 done, of which 0 stopped" in md and "| nominal_smc | 6 |" in md
    # ucat-twin report on the campaign folder draws the same report elsewhere
    again = path.parent / "again"
    assert main(["report", str(out), "--out", str(again)]) == 0
    assert (again / SUMMARY_MD).read_text() == md and (again / FAULT_TIME_PNG).is_file()


def test_resume_after_the_driver_is_killed_runs_each_sample_once(tmp_path):
    path = _write(tmp_path, """
        base = ["nominal_smc"]
        duration = 2.0
        [axes.fault_time]
        values = [0.0, 0.5, 1.0, 1.5]
        [axes.fault_fin]
        values = ["FR", "RL"]
        """)
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "ucat_twin", "campaign", str(path), "--out", str(out),
                             "--workers", "1"], env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 180
        n = 0
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / DB_FILE).exists():
                try:
                    with sqlite3.connect(out / DB_FILE, timeout=5) as c:
                        n = c.execute("SELECT COUNT(*) FROM samples WHERE state = 'done'").fetchone()[0]
                except sqlite3.OperationalError:  # tables not created yet
                    n = 0
                if n >= 2:
                    break
            time.sleep(0.05)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the driver and its cluster (its own session)
        except ProcessLookupError:
            pass
        proc.wait(timeout=30)
    assert n >= 2, "the driver did not finish two samples in time"
    st = Store.read(out)
    before = {r["key"]: r for r in st.rows()}
    st.close()
    camp = load_campaign(path)
    total = len(camp.tasks())
    assert 2 <= len(before) < total, "kill came too late to test a resume"

    res = run_campaign(camp, out, workers=1, progress=False)
    assert res.already_done == len(before) and res.ran == total - len(before) and res.errors == 0
    st = Store.read(out)
    after = {r["key"]: r for r in st.rows()}
    inv = st.invocations()
    st.close()
    assert sorted(after) == sorted(t.key for t in camp.tasks())
    for k, r in before.items():  # finished rows never rewritten
        assert after[k] == r
    invocation_2 = inv[-1]["id"]
    assert {k for k, r in after.items() if r["invocation"] == invocation_2} == set(after) - set(before)
    again = run_campaign(camp, out, workers=1, progress=False)
    assert again.ran == 0 and again.already_done == total


def test_a_failing_sample_is_recorded_and_a_done_row_never_rewritten(tmp_path):
    camp = load_campaign(_write(tmp_path, 'base = ["nominal_pid"]\nduration = 1.0\n[axes.seed]\nvalues = [1, 2]\n'))
    good = camp.tasks()
    broken_dict = dict(good[0].scenario, duration=-1.0)  # not a scenario: the runner records the error
    broken = SampleTask(index=9, key="broken", base="nominal_pid", point={"seed": 3}, scenario=broken_dict,
                        controller="pid")
    rows = run_samples([good[0], broken])
    assert rows[0]["state"] == STATE_DONE and rows[0]["metrics"]["complete"]
    assert rows[1]["state"] == STATE_ERROR and "ScenarioError" in rows[1]["error"] and "duration" in rows[1]["error"]
    st = Store.open(tmp_path / "out", camp)
    st.write([good[0], broken], rows, camp.file_hash)
    first = {r["key"]: r for r in st.rows()}
    # the same done sample written again with other numbers: kept as it was
    other = dict(rows[0], metrics=dict(rows[0]["metrics"], rms_position=123.0))
    assert st.write([good[0]], [other], camp.file_hash) == 0
    assert {r["key"]: r for r in st.rows()}[good[0].key] == first[good[0].key]
    # an error row is replaced when the sample finally runs
    fixed = run_sample(good[1])
    assert st.write([broken], [fixed], camp.file_hash) == 1
    assert {r["key"]: r for r in st.rows()}["broken"]["state"] == STATE_DONE
    st.close()
    # another campaign file in the same folder is refused
    other_camp = load_campaign(_write(tmp_path, 'base = ["nominal_smc"]\nduration = 1.0\n', "other.toml"))
    with pytest.raises(ConfigError, match="holds another design of campaign"):
        Store.open(tmp_path / "out", other_camp)


# --------------------------------------------------------------------------- findings fractions


def test_wilson_interval_matches_published_values():
    # Newcombe (1998), Table I: 0/10 -> [0, 0.2775]; 5/10 -> [0.2366, 0.7634]; 10/10 -> [0.7225, 1]
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


def test_findings_table_counts_only_decided_points():
    def point(*verdicts):
        return {"point": {}, "findings": [{"id": f"f{i}", "claim": f"c{i}", "holds": v} for i, v in enumerate(verdicts)]}

    table = findings_table([point(True, False), point(True, None), point(False, True), point(True, True)])
    assert (table[0]["holds"], table[0]["evaluated"]) == (3, 4) and table[0]["fraction"] == 0.75
    assert (table[1]["holds"], table[1]["evaluated"]) == (2, 3)
    assert table[0]["ci95"] == pytest.approx(wilson_interval(3, 4))


def test_shipped_campaigns_load():
    for p in sorted((SCENARIO_DIR / "campaigns").glob("*.toml")):
        camp = load_campaign(p)
        assert camp.tasks(), p


def test_an_existing_scheduler_gets_the_same_tasks(tmp_path):
    from distributed import LocalCluster

    camp = load_campaign(_write(tmp_path, 'base = ["nominal_smc"]\nduration = 1.0\n[axes.seed]\nvalues = [1, 2]\n'))
    with LocalCluster(n_workers=1, processes=True, threads_per_worker=1, dashboard_address=":0") as cluster:
        res = run_campaign(camp, tmp_path / "out", scheduler=cluster.scheduler_address, progress=False)
    assert res.ran == 2 and res.done == 2 and res.workers == 1
    st = Store.read(tmp_path / "out")
    inv = st.invocations()
    rows = st.rows()
    st.close()
    assert cluster.scheduler_address in inv[0]["cluster"]
    # the seed reaches the run (no noise here, so the numbers agree; the scenario differs)
    assert sorted(json.loads(r["scenario_json"])["seed"] for r in rows) == [1, 2]


def test_plant_axes_vary_the_parameter_set_within_its_ranges(tmp_path):
    from ucat_twin.core.paramsets import parameter_set, vary
    from ucat_twin.sim.loop import build_twin

    camp = load_campaign(_write(tmp_path, """
        base = ["nominal_smc"]
        duration = 1.0
        [axes.plant.drag_surge]
        scale = [0.5, 2.0]
        steps = 2
        [axes.plant.net_buoyancy]
        range = "documented"
        steps = 2
        """))
    u = parameter_set("derived").uncertain
    tasks = camp.tasks()
    assert len(tasks) == 4 and len({t.key for t in tasks}) == 4
    assert {t.plant["drag_surge"] for t in tasks} == {0.5 * u["drag_surge"].nominal, 2.0 * u["drag_surge"].nominal}
    # net buoyancy is a scenario field: it goes to [water], not to the parameter set
    assert {t.scenario["water"]["net_buoyancy"] for t in tasks} == {u["net_buoyancy"].low, u["net_buoyancy"].high}
    assert all("net_buoyancy" not in t.plant for t in tasks)
    t = tasks[-1]
    row = run_sample(t)
    sc = scenario_from_dict(t.scenario)
    alone = Simulation(sc, twin=build_twin(sc, parameters=vary("derived", **t.plant))).run().metrics
    nominal = Simulation(sc).run().metrics
    assert _jsonable(row["metrics"]) == _jsonable(alone)
    assert row["metrics"]["rms_position"] != nominal["rms_position"]  # the varied plant is not the nominal one
