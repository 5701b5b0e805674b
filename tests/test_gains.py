"""Gains in the scenario: [controller.pid] (Eq. 42's Kp, Ki, Kd) and [controller.smc] (Eq. 44's K,
alpha, A) over Tables 4 and 5, their checks, inheritance, metrics.json, campaign gain axes, the
lockstep batch, and a control law registered from Python after every module is imported."""

from __future__ import annotations

import json
import math
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

from ucat_twin.campaign.runner import run_samples
from ucat_twin.campaign.spec import load_campaign
from ucat_twin.control.laws import REGISTRY, ControlLaw, register
from ucat_twin.control.laws.base import pose_error
from ucat_twin.core.errors import ConfigError, ScenarioError
from ucat_twin.core.params import PIDGains, SMCGains
from ucat_twin.sim.build import build_controller
from ucat_twin.sim.engine import Engine
from ucat_twin.sim.loop import Simulation
from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario, scenario_from_dict

HEAD = 'name = "t"\nduration = 10.0\n'
PID = HEAD + '[controller]\ntype = "pid"\n'
SMC = HEAD + '[controller]\ntype = "smc"\n'

_MSG_RE = re.compile(r"^(?P<file>.+?): (?P<field>\S+): (?P<problem>.+) \(got (?P<got>.+); allowed (?P<allowed>.+)\)$")


def _load(tmp_path: Path, text: str, name: str = "case.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text), encoding="utf-8")
    return load_scenario(p)


def _sc(name: str, duration: float | None = None):
    s = load_scenario(SCENARIO_DIR / f"{name}.toml")
    return s.with_overrides(duration=duration) if duration is not None else s


def _with(name: str, duration: float, **tables):
    """A shipped scenario with [controller] entries replaced (e.g. pid={"kp": {"x": 2.0}})."""
    d = _sc(name).to_dict()
    d["duration"] = duration
    for k, v in tables.items():
        d["controller"][k] = v
    return scenario_from_dict(d)


# ------------------------------------------------------------------------------ defaults, overrides


def test_defaults_are_tables_4_and_5_and_reach_the_laws():
    pid, smc = _sc("nominal_pid"), _sc("nominal_smc")
    assert pid.controller.gains == PIDGains() and smc.controller.gains == SMCGains()
    assert _sc("open_loop_surge").controller.gains is None
    law = build_controller(pid).controller
    np.testing.assert_array_equal(law.kp, PIDGains().kp)
    np.testing.assert_array_equal(law.ki, PIDGains().ki)
    np.testing.assert_array_equal(law.kd, PIDGains().kd)
    law = build_controller(smc).controller
    np.testing.assert_array_equal(law.alpha, SMCGains().alpha)
    assert pid.controller.gains_table() == {"kp": {"x": 1.15, "z": 6.2, "psi": 0.35},
                                            "kd": {"x": 1.2, "z": 1.4, "psi": 1.5},
                                            "ki": {"x": 0.18, "z": 0.7, "psi": 0.8}}


def test_a_partial_table_overrides_only_the_keys_it_names(tmp_path):
    s = _load(tmp_path, PID + "[controller.pid]\nkp = { x = 2.5 }\nki = { psi = 0.4 }\n")
    g = s.controller.gains
    assert g.kp == (2.5, 0.0, 6.2, 0.0, 0.0, 0.35)
    assert g.ki == (0.18, 0.0, 0.7, 0.0, 0.0, 0.4)
    assert g.kd == PIDGains().kd
    law = build_controller(s).controller
    np.testing.assert_array_equal(law.kp, [2.5, 0.0, 6.2, 0.0, 0.0, 0.35])
    s = _load(tmp_path, SMC + "[controller.smc]\nalpha = { psi = 2.0 }\nk = { z = 0.5 }\na = { x = 3.0 }\n")
    assert s.controller.gains == SMCGains(k=(1.4, 0.0, 0.5, 0.0, 0.0, 0.9), alpha=(0.8, 0.0, 2.95, 0.0, 0.0, 2.0),
                                          a=(3.0, 0.0, 1.0, 0.0, 0.0, 1.0))
    np.testing.assert_array_equal(build_controller(s).controller.a, [3.0, 0.0, 1.0, 0.0, 0.0, 1.0])


def test_gains_are_inherited_key_by_key_through_base(tmp_path):
    (tmp_path / "gains.toml").write_text("[controller.pid]\nkp = { x = 2.0, z = 5.0 }\nkd = { psi = 1.1 }\n")
    (tmp_path / "mid.toml").write_text('base = "gains.toml"\n[controller]\ntype = "pid"\n'
                                       "[controller.pid]\nkp = { z = 7.0 }\n")
    s = _load(tmp_path, 'base = "mid.toml"\nname = "child"\nduration = 5.0\n[controller.pid]\nki = { x = 0.3 }\n')
    g = s.controller.gains
    assert g.kp == (2.0, 0.0, 7.0, 0.0, 0.0, 0.35)  # x from gains.toml, z from mid.toml, psi Table 4
    assert g.kd == (1.2, 0.0, 1.4, 0.0, 0.0, 1.1)
    assert g.ki == (0.3, 0.0, 0.7, 0.0, 0.0, 0.8)
    # a bad value in the gains file is named with that file
    (tmp_path / "gains.toml").write_text("[controller.pid]\nkp = { x = -2.0 }\n")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(tmp_path / "case.toml")
    m = _MSG_RE.match(str(exc.value))
    assert m and m["file"].endswith("gains.toml") and m["field"] == "controller.pid.kp.x", str(exc.value)


def test_a_gains_file_bases_a_shipped_scenario(tmp_path):
    """A gains TOML ([controller.pid] only) as the base of a scenario that names its type: the
    paper's fr_pid with the file's Kp."""
    (tmp_path / "tuned.toml").write_text("[controller.pid]\nkp = { x = 1.6 }\n")
    d = _sc("fr_pid").to_dict()
    del d["controller"]["pid"]
    d["base"] = "tuned.toml"
    s = scenario_from_dict(d, base_dir=tmp_path)
    assert s.controller.gains.kp[0] == 1.6 and s.controller.gains.kp[2] == 6.2 and len(s.faults) == 1


def test_to_dict_round_trips_the_gains(tmp_path):
    s = _load(tmp_path, SMC + '[controller.smc]\nalpha = { x = 1.25 }\n')
    d = s.to_dict()
    assert d["controller"]["smc"]["alpha"] == {"x": 1.25, "z": 2.95, "psi": 1.7}
    assert scenario_from_dict(json.loads(json.dumps(d))).controller == s.controller


# ------------------------------------------------------------------------------ bad input

BAD = [
    ("unknown_gain", PID + "[controller.pid]\nkq = { x = 1.0 }\n", "controller.pid.kq", "'kq'",
     "kp, ki, kd"),
    ("gain_of_the_other_law", PID + "[controller.pid]\nalpha = { x = 1.0 }\n", "controller.pid.alpha",
     "'alpha'", "kp, ki, kd"),
    ("unknown_dof", PID + "[controller.pid]\nkp = { w = 1.0 }\n", "controller.pid.kp.w", "'w'",
     "x, y, z, phi, theta, psi"),
    ("dof_not_controlled", PID + "[controller.pid]\nkp = { y = 1.0 }\n", "controller.pid.kp.y", "1.0",
     "controlled DOF (x, z, psi)"),
    ("zero", PID + "[controller.pid]\nkd = { z = 0.0 }\n", "controller.pid.kd.z", "0.0", "> 0"),
    ("negative", SMC + "[controller.smc]\nk = { x = -1.0 }\n", "controller.smc.k.x", "-1.0", "> 0"),
    ("nan", SMC + "[controller.smc]\nalpha = { psi = nan }\n", "controller.smc.alpha.psi", "nan",
     "finite number > 0"),
    ("inf", SMC + "[controller.smc]\na = { z = inf }\n", "controller.smc.a.z", "inf", "finite number > 0"),
    ("string", PID + '[controller.pid]\nkp = { x = "1.2" }\n', "controller.pid.kp.x", "'1.2'",
     "finite number > 0"),
    ("bool", PID + "[controller.pid]\nkp = { x = true }\n", "controller.pid.kp.x", "True", "finite number > 0"),
    ("smc_table_in_pid", PID + "[controller.smc]\nk = { x = 1.0 }\n", "controller.smc", "{'k': {'x': 1.0}}",
     "[controller.pid] for controller.type = 'pid'"),
    ("pid_table_in_open_loop", HEAD + '[controller]\ntype = "open_loop"\ntau = [1, 0, 0, 0, 0, 0]\n'
     "[controller.pid]\nkp = { x = 1.0 }\n", "controller.pid", "{'kp': {'x': 1.0}}",
     "no gain table for controller.type = 'open_loop'"),
    ("table_not_a_table", PID + "pid = 5\n", "controller.pid", "5", "a table with keys from kp, ki, kd"),
    ("gain_not_a_table", PID + "[controller.pid]\nkp = 1.15\n", "controller.pid.kp", "1.15",
     "a table with keys from x, y"),
]


@pytest.mark.parametrize("text, fld, value, allowed", [c[1:] for c in BAD], ids=[c[0] for c in BAD])
def test_bad_gains_are_one_line_errors(tmp_path, text, fld, value, allowed):
    with pytest.raises(ScenarioError) as exc:
        _load(tmp_path, text)
    msg = str(exc.value)
    assert "\n" not in msg
    m = _MSG_RE.match(msg)
    assert m, msg
    assert m["field"] == fld, msg
    assert m["got"] == value, msg
    assert allowed in m["allowed"], msg
    assert exc.value.field == fld


def test_a_bad_gain_on_the_cli_exits_2_with_one_line(tmp_path, capsys):
    from ucat_twin.app.cli import main

    p = tmp_path / "bad.toml"
    p.write_text(PID + "[controller.pid]\nkp = { x = -1.0 }\n")
    assert main(["run", str(p), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "controller.pid.kp.x" in err[0] and "-1.0" in err[0]
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------------------ runs and batches


def test_metrics_record_the_resolved_gains():
    s = _with("nominal_smc", 0.2, smc={"alpha": {"psi": 2.2}})
    m = Simulation(s).run().metrics
    assert m["gains"] == {"k": {"x": 1.4, "z": 1.3, "psi": 0.9}, "alpha": {"x": 0.8, "z": 2.95, "psi": 2.2},
                          "a": {"x": 1.0, "z": 1.0, "psi": 1.0}}
    json.dumps(m)
    assert Simulation(_sc("open_loop_surge", 0.05)).run().metrics["gains"] is None


def test_a_batch_with_different_gains_gives_each_sim_its_run_alone():
    scs = [_with("nominal_pid", 3.0), _with("nominal_pid", 3.0, pid={"kp": {"x": 3.0}, "kd": {"psi": 0.7}}),
           _with("nominal_smc", 3.0), _with("nominal_smc", 3.0, smc={"alpha": {"psi": 3.0}, "k": {"z": 2.0}}),
           _with("fr_pid", 3.0, pid={"ki": {"z": 1.5}})]
    eng = Engine(scs, log="full")
    eng.run()
    alone = [Simulation(s).run() for s in scs]
    for i, (s, a) in enumerate(zip(scs, alone)):
        np.testing.assert_array_equal(eng.log(i).data, a.log.data, err_msg=s.name)
        assert eng.metrics(i)["gains"] == a.metrics["gains"] == s.controller.gains_table()
    # and the gains matter: the tuned sims are not the default ones
    assert not np.array_equal(alone[0].log["tau"], alone[1].log["tau"])
    assert not np.array_equal(alone[2].log["tau"], alone[3].log["tau"])


# ------------------------------------------------------------------------------ campaigns


def test_a_gain_axis_sample_equals_the_scenario_run_alone(tmp_path):
    p = tmp_path / "g.toml"
    p.write_text(textwrap.dedent("""
        base = ["nominal_pid", "nominal_smc"]
        duration = 2.0
        [axes.gain.pid.kp.x]
        values = [0.6, 2.4]
        [axes.gain.smc.alpha.psi]
        values = [1.0, 2.5]
        """))
    camp = load_campaign(p)
    assert camp.axis_names == ("gain.pid.kp.x", "gain.smc.alpha.psi")
    tasks = camp.tasks()
    # 4 points x 2 bases; a gain axis of one law leaves the other law's base unchanged: 2 + 2 samples
    assert len(tasks) == 4
    rows = run_samples(tasks)
    for t, r in zip(tasks, rows):
        sc = scenario_from_dict(t.scenario)
        law = "pid" if t.controller == "pid" else "smc"
        key = "gain.pid.kp.x" if law == "pid" else "gain.smc.alpha.psi"
        g = sc.controller.gains_table()
        assert (g["kp"]["x"] if law == "pid" else g["alpha"]["psi"]) == t.point[key]
        # the same scenario written by hand, run alone
        extra = {"kp": {"x": t.point[key]}} if law == "pid" else {"alpha": {"psi": t.point[key]}}
        alone = Simulation(_with(f"nominal_{law}", 2.0, **{law: extra})).run().metrics
        got = json.loads(json.dumps(r["metrics"], default=float))
        want = json.loads(json.dumps(alone, default=float))
        want["scenario"] = got["scenario"]
        assert got == want, t.point


@pytest.mark.parametrize("axes, fld", [
    ("[axes.gain.lqr.kp.x]\nvalues = [1.0]\n", "axes.gain.lqr"),
    ("[axes.gain.pid.kq.x]\nvalues = [1.0]\n", "axes.gain.pid.kq"),
    ("[axes.gain.pid.kp.w]\nvalues = [1.0]\n", "axes.gain.pid.kp.w"),
    ("[axes.gain.pid.kp.y]\nvalues = [1.0]\n", "axes.gain.pid.kp.y"),
    ("[axes.gain.pid.kp.x]\nvalues = [0.0]\n", "axes.gain.pid.kp.x.values[0]"),
    ("[axes.gain.smc.k.x]\nvalues = [1.0]\n", "axes.gain.smc"),
])
def test_bad_gain_axes_are_refused(tmp_path, axes, fld):
    p = tmp_path / "g.toml"
    p.write_text('base = ["nominal_pid"]\nduration = 1.0\n' + axes)
    with pytest.raises(ConfigError) as exc:
        load_campaign(p)
    msg = str(exc.value)
    assert "\n" not in msg and f": {fld}: " in msg, msg


# ------------------------------------------------------------------------------ a law from Python


def test_a_law_registered_after_every_import_runs_from_a_scenario(tmp_path):
    import ucat_twin.app.cli  # noqa: F401  (every module imported before the law exists)
    import ucat_twin.sim.scenario as scenario_module

    name = "test_depth_pd"
    assert name not in scenario_module.CONTROLLER_TYPES

    @register(name)
    class DepthPD(ControlLaw):
        """A small Python law: proportional surge, heave and yaw on the earth-frame error."""

        def compute(self, t, meas, ref):
            e = pose_error(ref.eta_d, meas.eta)
            return self._masked(np.array([1.0 * e[0], 0.0, 8.0 * e[2], 0.0, 0.0, 0.5 * e[5]]))

    try:
        assert name in scenario_module.CONTROLLER_TYPES
        p = tmp_path / "py.toml"
        p.write_text(HEAD.replace("10.0", "2.0") + f'[controller]\ntype = "{name}"\n')
        s = load_scenario(p)
        assert s.controller.type == name and s.controller.gains is None
        res = Simulation(s).run()
        assert res.complete and res.metrics["ticks"] == 200
        assert all(math.isfinite(v) for v in res.metrics["rms"].values())
        assert np.all(np.isfinite(res.log["tau"])) and np.any(res.log["tau"] != 0.0)
        # a gain table is for pid and smc only
        p.write_text(HEAD + f'[controller]\ntype = "{name}"\n[controller.pid]\nkp = {{ x = 1.0 }}\n')
        with pytest.raises(ScenarioError, match=r"controller\.pid: only for controller\.type = 'pid'"):
            load_scenario(p)
    finally:
        REGISTRY.pop(name, None)
    p.write_text(HEAD + f'[controller]\ntype = "{name}"\n')
    with pytest.raises(ScenarioError, match=r"controller\.type: unknown controller type"):
        load_scenario(p)


def test_the_run_summary_names_the_gains_that_differ_from_the_paper():
    from ucat_twin.app.cli import _summary_line

    m = Simulation(_with("nominal_pid", 0.05, pid={"kp": {"x": 2.5}})).run().metrics
    assert "gains kp.x=2.5 (Table 4 else)" in _summary_line("t", m)
    assert "gains Table 5 " in _summary_line("t", Simulation(_sc("nominal_smc", 0.05)).run().metrics)
