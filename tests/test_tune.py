"""``ucat-twin tune``: the objective, the box, one batch per generation, the gains file, bad input."""
from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from ucat_twin.app import tune
from ucat_twin.app.cli import EXIT_BAD_INPUT, main
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import DOF_NAMES, PIDGains, SMCGains
from ucat_twin.sim.engine import Engine
from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

SHORT = 2.0
"""s: the shortened lap of the CLI tests."""


def _metrics(x=0.1, y=0.2, z=0.05, psi=0.3, sat=0.25, complete=True):
    return {"complete": complete, "rms": {"x": x, "y": y, "z": z, "psi": psi}, "saturation_fraction": sat}


# -- the objective, the box, the budget ---------------------------------------------------------
def test_lap_cost_is_the_stated_objective():
    m = _metrics()
    want = math.sqrt((0.1**2 + 0.2**2 + 0.05**2 + (0.28 * 0.3) ** 2) / 4) + 0.1 * 0.25
    assert tune.HEADING_LENGTH_M == pytest.approx(0.28)
    assert tune.lap_cost(m) == pytest.approx(want, rel=1e-15)
    # each term counts: more error or more saturation costs more
    assert tune.lap_cost(_metrics(y=0.3)) > tune.lap_cost(m)
    assert tune.lap_cost(_metrics(psi=0.4)) > tune.lap_cost(m)
    assert tune.lap_cost(_metrics(sat=0.5)) == pytest.approx(tune.lap_cost(m) + 0.025, rel=1e-12)


def test_a_diverged_or_non_finite_lap_costs_the_stated_large_cost():
    assert tune.lap_cost(_metrics(complete=False)) == tune.DIVERGED_COST_M == 10.0
    assert tune.lap_cost(_metrics(x=float("nan"))) == 10.0
    assert tune.lap_cost(_metrics(sat=float("inf"))) == 10.0
    assert tune.lap_cost({"complete": True, "rms": {"x": None}}) == 10.0
    # above any completed lap in the pool: errors of the pool's diagonal, saturated throughout
    d = math.sqrt(3.0**2 + 4.0**2 + 1.3**2)
    assert tune.lap_cost(_metrics(x=d, y=d, z=d, psi=math.pi, sat=1.0)) < tune.DIVERGED_COST_M


@pytest.mark.parametrize("controller, table", [("pid", PIDGains()), ("smc", SMCGains())])
def test_the_box_is_table_4_or_5_within_a_factor_10_in_log_space(controller, table):
    space = tune.GainSpace(controller)
    assert space.size == 9
    for name, g0, lo, hi in zip(space.names, space.centre, space.low, space.high):
        gain, dof = name.split(".")
        assert g0 == getattr(table, gain)[DOF_NAMES.index(dof)] > 0
        assert (lo, hi) == pytest.approx((g0 / 10, g0 * 10), rel=1e-15)
    np.testing.assert_array_equal(space.gains(np.zeros(9)), space.centre)
    np.testing.assert_allclose(space.gains(-np.ones(9)), space.low, rtol=1e-15)
    np.testing.assert_allclose(space.gains(np.ones(9)), space.high, rtol=1e-15)
    u = np.linspace(-1, 1, 9)
    np.testing.assert_allclose(np.log10(space.gains(u) / space.centre), u, atol=1e-15)
    tables = space.tables(space.centre)
    assert list(tables) == list(tune.GAIN_NAMES[controller])
    assert all(list(t) == ["x", "z", "psi"] for t in tables.values())


def test_the_budget_sets_population_and_generations():
    assert tune.plan(720) == (36, 20)
    assert tune.plan(100) == (36, 2)
    assert tune.plan(30) == (15, 2)
    assert tune.plan(10) == (5, 2)
    assert tune.plan(7) == (5, 1)
    for bad in (4, 0, -3, 2.5, True):
        with pytest.raises(ConfigError, match="budget"):
            tune.plan(bad)


def test_the_tuner_refuses_anything_but_a_nominal_lap_of_its_controller():
    with pytest.raises(ConfigError, match=r"faults: tuning runs the nominal lap only .*FR dead"):
        tune.check_scenario(load_scenario(SCENARIO_DIR / "fr_pid.toml"), "pid")
    with pytest.raises(ConfigError, match="controller.type"):
        tune.check_scenario(load_scenario(SCENARIO_DIR / "nominal_smc.toml"), "pid")
    with pytest.raises(ConfigError, match="cannot be tuned"):
        tune.check_scenario(load_scenario(SCENARIO_DIR / "nominal_pid.toml"), "lqr")
    tune.check_scenario(load_scenario(SCENARIO_DIR / "nominal_pid.toml"), "pid")
    # the evaluation itself refuses a fault run, before any lap
    with pytest.raises(ConfigError, match="nominal lap only"):
        tune.evaluate(load_scenario(SCENARIO_DIR / "rl_smc.toml"), "smc", [tune.GainSpace("smc").centre])


# -- evaluation -----------------------------------------------------------------------------------
@pytest.mark.parametrize("controller", ["pid", "smc"])
def test_a_batch_gives_each_member_its_lap_alone(controller):
    sc = load_scenario(SCENARIO_DIR / f"nominal_{controller}.toml").with_overrides(duration=1.5)
    space = tune.GainSpace(controller)
    rng = np.random.default_rng(5)
    gains = [space.centre] + [space.gains(rng.uniform(-1, 1, space.size)) for _ in range(2)]
    batch = tune.evaluate(sc, controller, gains, threads=2)
    alone = [tune.evaluate(sc, controller, [g])[0] for g in gains]
    for b, a in zip(batch, alone):
        assert b == a
    # the gains reach the law through the scenario's gain table: three gain sets, three different laps
    assert len({tune.lap_cost(m) for m in batch}) == 3
    for g, m in zip(gains, batch):
        table = tune.candidate(sc, controller, g).controller.gains_table()
        assert table == space.tables(g) == m["gains"]
    # Table 4/5 is the scenario's own run
    eng = Engine([sc], log="none")
    eng.run()
    assert batch[0] == eng.metrics(0)


# -- the command ----------------------------------------------------------------------------------
def _tune(tmp_path, name, *extra):
    out = tmp_path / name
    rc = main(["tune", "pid", "--budget", "10", "--duration", str(SHORT), "--threads", "1", "--out", str(out),
               *extra])
    return rc, out


def test_tune_writes_a_gains_file_that_scenarios_base_on(tmp_path, capsys):
    rc, out = _tune(tmp_path, "a.toml", "--seed", "3")
    assert rc == 0
    assert "best cost" in capsys.readouterr().out
    text = out.read_text()
    data = tomllib.loads(text)
    assert data["controller"]["type"] == "pid"
    space = tune.GainSpace("pid")
    got = np.array([data["controller"]["pid"][g][d] for g in ("kp", "ki", "kd") for d in ("x", "z", "psi")])
    assert np.all(np.isfinite(got))
    assert np.all(got >= space.low) and np.all(got <= space.high)
    for word in ("objective", "box", "budget 10", "seed 3", "best cost", "code version", "rms x"):
        assert word in text
    # a scenario bases on it: its gains are the file's, exactly
    child = tmp_path / "child.toml"
    child.write_text(f'name = "child"\nbase = "{out.name}"\nduration = {SHORT}\n')
    sc = load_scenario(child)
    assert sc.controller.type == "pid"
    for g in ("kp", "ki", "kd"):
        for d in ("x", "z", "psi"):
            assert getattr(sc.controller.gains, g)[DOF_NAMES.index(d)] == data["controller"]["pid"][g][d]
    # the reported best cost is the cost of the best gains run again alone, from the file
    best = float(re.search(r"# best cost: (\S+) m", text).group(1))
    eng = Engine([sc], log="none")
    eng.run()
    assert tune.lap_cost(eng.metrics(0)) == best
    # same seed, same file (bit for bit); another seed, other gains
    rc2, out2 = _tune(tmp_path, "b.toml", "--seed", "3")
    assert rc2 == 0 and out2.read_bytes() == out.read_bytes()
    rc3, out3 = _tune(tmp_path, "c.toml", "--seed", "4")
    assert rc3 == 0
    assert tomllib.loads(out3.read_text())["controller"]["pid"] != data["controller"]["pid"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.toml", "b.toml", "c.toml", "child.toml"]


def test_the_tuned_gains_are_never_worse_than_table_4_on_their_lap(tmp_path):
    rc, out = _tune(tmp_path, "a.toml")
    assert rc == 0
    text = out.read_text()
    best = float(re.search(r"# best cost: (\S+) m", text).group(1))
    table = float(re.search(r"# Table 4's gains on the same lap: cost (\S+) m", text).group(1))
    assert best <= table


def _bad(capsys, args, out: Path, match: str):
    rc = main(args)
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT, (args, err)
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert re.search(match, err), err
    assert not out.exists() or out.is_dir()


@pytest.mark.parametrize("args, match", [
    (["tune", "lqr"], r"unknown controller 'lqr'; allowed: pid, smc"),
    (["tune", "pid", "--budget", "0"], r"--budget: must be an integer >= 5, got '0'"),
    (["tune", "pid", "--budget", "-4"], r"--budget: must be an integer >= 5, got '-4'"),
    (["tune", "smc", "--budget", "many"], r"--budget: must be an integer >= 5"),
    (["tune", "pid", "--seed", "-1"], r"--seed"),
    (["tune", "pid", "--scenario", "fr_pid"], r"faults: tuning runs the nominal lap only"),
    (["tune", "smc", "--scenario", "nominal_pid"], r"controller.type"),
])
def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, capsys, args, match):
    out = tmp_path / "g.toml"
    _bad(capsys, args + ["--out", str(out), "--duration", "0.5"], out, match)
    assert not any(tmp_path.iterdir())


def test_an_unwritable_out_is_refused_before_any_lap(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    _bad(capsys, ["tune", "pid", "--budget", "5", "--out", str(blocker / "g.toml")], blocker / "g.toml",
         r"--out .*cannot write")
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    _bad(capsys, ["tune", "pid", "--budget", "5", "--out", str(folder)], folder, r"--out .*is a folder")
    _bad(capsys, ["tune", "pid", "--budget", "5", "--out", str(tmp_path / "g.txt")], tmp_path / "g.txt",
         r"--out .*must end in .toml")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "folder.toml"]
    assert not any(folder.iterdir())


def test_help_has_an_example(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["tune", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "example" in out and "ucat-twin tune pid" in out and "nominal lap only" in out



@pytest.mark.parametrize("controller", ["pid", "smc"])
def test_the_committed_tuned_gains_are_a_scenario_base_inside_the_box(tmp_path, controller):
    path = SCENARIO_DIR / "gains" / f"tuned_{controller}.toml"
    text = path.read_text()
    assert f"# command: ucat-twin tune {controller} --budget " in text
    assert "lap: scenario nominal_" + controller + ", 104.72 s" in text
    assert re.search(r"# best cost: \S+ m", text) and "# code version: " in text
    child = tmp_path / "fr.toml"
    child.write_text(f'name = "fr"\nbase = "{path.as_posix()}"\n[[faults]]\nfin = "FR"\nkind = "dead"\n')
    sc = load_scenario(child)
    # only the controller comes from the gains file: the lap is the paper's (the same ticks as fr_pid's)
    assert sc.controller.type == controller and sc.n_ticks == load_scenario(SCENARIO_DIR / "fr_pid.toml").n_ticks
    assert [f.fin for f in sc.faults] == ["FR"] and sc.model.parameters == "derived"
    space = tune.GainSpace(controller)
    table = sc.controller.gains_table()
    got = np.array([table[g][d] for g in tune.GAIN_NAMES[controller] for d in tune.TUNED_DOFS])
    assert np.all(got >= space.low) and np.all(got <= space.high)
    assert table == tomllib.loads(text)["controller"][controller]
