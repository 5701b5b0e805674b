"""A user's own controller in Python: registered after every module is imported, named by a
scenario, run with a fault injected mid-run, written as a run folder that the report reads; the
wrench path (through the fault-tolerant allocation) equal bit for bit to the compiled open loop;
the fin-command path (allocation skipped, filters on or off); bad returns refused with one line."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ucat_twin
from ucat_twin.control.laws import REGISTRY


@pytest.fixture
def registered():
    """Names registered by a test, removed afterwards."""
    names: list[str] = []
    yield names
    for n in names:
        REGISTRY.pop(n, None)


def _scenario(ctype: str, duration: float, **extra):
    return ucat_twin.scenario_from_dict({"name": f"user_{ctype}", "base": "nominal_smc", "duration": duration,
                                         "controller": {"type": ctype}, **extra})


def test_a_controller_registered_after_every_import_runs_with_a_mid_run_fault_and_reports(tmp_path, registered):
    import ucat_twin.app.cli  # noqa: F401  (every module imported before the law exists)
    import ucat_twin.report  # noqa: F401
    from ucat_twin.report import make_report

    name = "test_user_pd"
    assert name not in ucat_twin.controllers()
    calls = []

    @ucat_twin.register_controller(name)
    class UserPD(ucat_twin.ControlLaw):
        """Proportional surge (body frame), heave and yaw on the tracking error."""

        def compute(self, t, meas, ref):
            e = ucat_twin.pose_error(ref.eta_d, meas.eta)
            c, s = math.cos(meas.eta[5]), math.sin(meas.eta[5])
            tau = np.array([4.0 * (c * e[0] + s * e[1]), 0.0, 20.0 * e[2], 0.0, 0.0, 1.0 * e[5]])
            calls.append((t, tau, self.faulty))
            return tau

    registered.append(name)
    p = tmp_path / "mine.toml"
    p.write_text(f'name = "mine"\nbase = "{(ucat_twin.load_scenario("nominal_smc").source)}"\nduration = 6.0\n'
                 f'[controller]\ntype = "{name}"\n', encoding="utf-8")
    sc = ucat_twin.load_scenario(p)  # a file names the registered law; it imports no code
    assert sc.controller.type == name and sc.controller.gains is None
    sim = ucat_twin.Simulation(sc, scene=False)
    while sim.t < 3.0 - 1e-9:
        sim.tick()
    sim.fail(ucat_twin.FaultSpec("RL", "dead"))
    result = sim.run()
    assert result.complete and result.metrics["ticks"] == 600
    assert len(calls) == 600 and calls[0][0] == 0.0 and calls[-1][0] == pytest.approx(5.99)
    log = result.log
    # the demand logged is the law's own, tick by tick
    np.testing.assert_array_equal(np.stack([c[1] for c in calls]), log["tau"])
    # the fault reached the twin and the fault-tolerant allocation (known mode, no delay)
    k = int(round(3.0 / 0.01))
    assert np.all(log["fault_RL"][:k] == 0.0) and np.all(log["fault_RL"][k:] == 1.0)
    assert np.all(log["alloc_faulty_RL"][:k] == 0.0) and np.all(log["alloc_faulty_RL"][k:] == 1.0)
    assert result.metrics["detected"] == {"RL": 3.0}
    # the law is told which fins the controller treats as failed, from the tick of the switch
    assert [c[2] for c in calls] == [()] * k + [("RL",)] * (600 - k)
    # a dead fin's column is dropped: the allocation asks it for nothing after the switch
    assert np.all(log["force_alloc_RL"][k + 1:] == 0.0) and np.any(log["force_alloc_RL"][:k] != 0.0)
    folder = ucat_twin.write_run(result, tmp_path / "runs" / "mine")
    written = make_report([folder], tmp_path / "report")
    table = (tmp_path / "report" / "rms_table.md").read_text()
    assert any(w.name == "rms_table.md" for w in written) and "mine" in table


def test_the_wrench_path_equals_the_compiled_open_loop_bit_for_bit(registered):
    """A Python law returning open_loop_surge's constant wrench gives that scenario's log exactly:
    the Python path runs the same allocation and filters as the compiled one."""
    ref = ucat_twin.load_scenario("open_loop_surge", duration=3.0)
    tau = np.array(ref.controller.tau)
    ucat_twin.register_controller("test_py_open_loop", lambda t, meas, r: tau.copy())
    registered.append("test_py_open_loop")
    data = ref.to_dict()
    ctrl = {k: v for k, v in data["controller"].items() if k != "tau"}
    mine = ucat_twin.scenario_from_dict({**data, "name": "py_open_loop",
                                         "controller": {**ctrl, "type": "test_py_open_loop"}})
    a = ucat_twin.run(ref, scene=False).log
    b = ucat_twin.run(mine, scene=False).log
    np.testing.assert_array_equal(a.data, b.data)
    assert np.any(a["A_cmd_FR"] != 0.0)


def test_the_fin_command_path_skips_the_allocation_with_or_without_filters(registered):
    amp = np.array([0.6, 0.3, 0.3, 0.6])
    zero = np.array([0.0, 0.5, -0.5, 0.0])
    ucat_twin.register_controller("test_fins_raw", lambda t, m, r: ucat_twin.FinCommand(amp, zero),
                                  output="fins", fin_filters=False)
    ucat_twin.register_controller("test_fins_filtered", lambda t, m, r: (amp, zero), output="fins")
    registered += ["test_fins_raw", "test_fins_filtered"]
    raw = ucat_twin.run(_scenario("test_fins_raw", 2.0), scene=False)
    filt = ucat_twin.run(_scenario("test_fins_filtered", 2.0), scene=False)
    assert raw.complete and filt.complete
    for res in (raw, filt):
        assert np.all(res.log["tau"] == 0.0) and np.all(res.log["force_alloc"] == 0.0)
    # unfiltered: the fins follow the command from the first tick
    np.testing.assert_array_equal(raw.log["amplitude_cmd"], np.tile(amp, (200, 1)))
    np.testing.assert_array_equal(raw.log["zero_direction_cmd"], np.tile(zero, (200, 1)))
    # filtered (Eqs. 33-34 from rest): rising monotonically towards the command, never beyond it
    a = filt.log["amplitude_cmd"]
    assert np.all(a[0] < amp) and np.all(np.diff(a, axis=0) >= -1e-15) and np.all(a <= amp + 1e-12)
    np.testing.assert_allclose(a[-1], amp, rtol=1e-3)
    # the realised fin motion follows the command (a healthy fin, servo lag aside)
    np.testing.assert_allclose(raw.log["amplitude_real"][-1], amp, atol=0.1)


@pytest.mark.parametrize("bad, expected", [
    ("nan", r"returned \[0\.0, nan, 0\.0, 0\.0, 0\.0, 0\.0\]; a wrench must be 6 finite numbers .*\(not finite\)"),
    ("short", r"returned \[1\.0, 2\.0\]; a wrench must be 6 finite numbers .*\(got shape \(2,\)\)"),
    ("none", r"returned None; a wrench must be 6 finite numbers"),
    ("text", r"returned 'forward'; a wrench must be"),
])
def test_a_bad_wrench_stops_the_run_with_one_line_naming_the_value(bad, expected, registered):
    values = {"nan": [0.0, math.nan, 0.0, 0.0, 0.0, 0.0], "short": [1.0, 2.0], "none": None, "text": "forward"}
    ucat_twin.register_controller("test_bad", lambda t, m, r: values[bad])
    registered.append("test_bad")
    sim = ucat_twin.Simulation(_scenario("test_bad", 1.0), scene=False)
    with pytest.raises(ucat_twin.LawOutputError, match=r"^controller 'test_bad' at t = 0 s " + expected) as err:
        sim.run()
    assert "\n" not in str(err.value) and isinstance(err.value, ucat_twin.ConfigError)


def test_bad_fin_commands_are_refused_naming_the_fin_and_the_value(registered):
    out = {}
    ucat_twin.register_controller("test_bad_fins", lambda t, m, r: out["v"], output="fins")
    registered.append("test_bad_fins")
    sc = _scenario("test_bad_fins", 1.0)
    a_max = sc.controller.a_max
    cases = [
        (([0.1, 0.1, a_max * 1.5, 0.1], [0.0] * 4), rf"the amplitude {a_max * 1.5!r} rad for fin RL; allowed: \[0, "),
        (([0.1, -0.01, 0.1, 0.1], [0.0] * 4), r"the amplitude -0\.01 rad for fin RR"),
        (([0.1] * 4, [0.0, math.inf, 0.0, 0.0]), r"\(not finite\)"),
        (np.zeros((4, 2)), r"\(got shape \(4, 2\)\)"),
        ({"amplitude": 1}, r"fin commands must be a FinCommand or a pair"),
    ]
    for value, expected in cases:
        out["v"] = value
        with pytest.raises(ucat_twin.LawOutputError, match=expected) as err:
            ucat_twin.Simulation(sc, scene=False).run()
        assert "\n" not in str(err.value)


def test_the_cli_run_of_a_bad_controller_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, registered):
    from ucat_twin.app.cli import main

    ucat_twin.register_controller("test_cli_bad", lambda t, m, r: [math.nan] * 6)
    registered.append("test_cli_bad")
    p = tmp_path / "bad.toml"
    p.write_text(f'name = "bad"\nduration = 1.0\n[controller]\ntype = "test_cli_bad"\n', encoding="utf-8")
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: controller 'test_cli_bad' at t = 0 s returned [nan"), err
    assert not out.exists()


def test_a_scenario_names_only_registered_controllers(tmp_path):
    p = tmp_path / "x.toml"
    p.write_text('name = "x"\n[controller]\ntype = "not_registered_here"\n', encoding="utf-8")
    with pytest.raises(ucat_twin.ConfigError) as err:
        ucat_twin.load_scenario(p)
    msg = str(err.value)
    assert "\n" not in msg and "controller.type: unknown controller type" in msg
    assert all(n in msg for n in ("open_loop", "pid", "smc")), msg


def test_register_controller_refuses_what_is_not_a_law(registered):
    class NotALaw:
        pass

    with pytest.raises(ucat_twin.ConfigError, match="must subclass ControlLaw"):
        ucat_twin.register_controller("test_x", NotALaw)
    with pytest.raises(ucat_twin.ConfigError, match=r"output = 'torque' is invalid; allowed: wrench, fins"):
        ucat_twin.register_controller("test_x", lambda t, m, r: None, output="torque")
    with pytest.raises(ucat_twin.ConfigError, match=r"must take \(t, meas, ref\)"):
        ucat_twin.register_controller("test_x", lambda t: None)
    with pytest.raises(ucat_twin.ConfigError, match="expected a ControlLaw subclass or a function"):
        ucat_twin.register_controller("test_x", 42)
    with pytest.raises(ucat_twin.ConfigError, match="'smc' is already registered"):
        ucat_twin.register_controller("smc", lambda t, m, r: None)
    with pytest.raises(ucat_twin.ConfigError, match="is built in"):
        ucat_twin.unregister_controller("pid")
    with pytest.raises(ucat_twin.ConfigError, match="is built in"):
        ucat_twin.register_controller("smc", lambda t, m, r: None, replace=True)
    assert "test_x" not in ucat_twin.controllers()


def test_a_script_run_again_replaces_its_controller_only_when_it_says_so(registered):
    from ucat_twin.control.laws import make_controller

    registered.append("test_again")
    ucat_twin.register_controller("test_again", lambda t, m, r: [1.0] * 6)
    with pytest.raises(ucat_twin.ConfigError, match="'test_again' is already registered"):
        ucat_twin.register_controller("test_again", lambda t, m, r: [2.0] * 6)
    ucat_twin.register_controller("test_again", lambda t, m, r: [2.0] * 6, replace=True)
    assert make_controller("test_again").compute(0.0, None, None) == [2.0] * 6


def test_the_built_in_smc_as_a_python_law_gives_the_compiled_lap_bit_for_bit(registered):
    """The hook hands a Python law the same measurement, reference and time as the kernel gets,
    and its wrench takes the same path after: a mid-run fault included, the logs are equal."""
    from ucat_twin.control.laws.base import LAW_PYTHON
    from ucat_twin.control.laws.smc import SMC

    class PythonSMC(SMC):
        compiled = False
        law_code = LAW_PYTHON

    ucat_twin.register_controller("test_python_smc", PythonSMC)
    registered.append("test_python_smc")
    ref = ucat_twin.load_scenario("fr_fails_mid_smc")
    data = ref.to_dict()
    data["faults"] = [{**data["faults"][0], "time": 1.5}]
    compiled = ucat_twin.scenario_from_dict({**data, "duration": 3.0})
    python = ucat_twin.scenario_from_dict({**data, "duration": 3.0, "controller": {
        **{k: v for k, v in data["controller"].items() if k != "smc"}, "type": "test_python_smc"}})
    a, b = ucat_twin.run(compiled, scene=False), ucat_twin.run(python, scene=False)
    assert a.complete and b.complete and np.any(a.log["fault_FR"] != 0.0)
    np.testing.assert_array_equal(a.log.data, b.log.data)


def test_run_campaign_refuses_bad_input_before_anything_is_written(tmp_path):
    with pytest.raises(ucat_twin.ConfigError, match=r"campaign = 42 is invalid"):
        ucat_twin.run_campaign(42, tmp_path / "out")
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\nsamples = 0\n', encoding="utf-8")
    with pytest.raises(ucat_twin.ConfigError):
        ucat_twin.run_campaign(bad, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_run_campaign_runs_a_campaign_from_python(tmp_path):
    path = tmp_path / "pair.toml"
    path.write_text('name = "pair"\nbase = ["nominal_pid"]\nduration = 1.0\n[axes.fault_fin]\nvalues = ["FR", "RL"]\n',
                    encoding="utf-8")
    res = ucat_twin.run_campaign(path, tmp_path / "out", workers=1)
    assert (res.planned, res.done, res.errors) == (2, 2, 0) and res.store.is_file()
    again = ucat_twin.run_campaign(path, tmp_path / "out", workers=1)  # resumable: nothing left to run
    assert again.ran == 0 and again.already_done == 2
