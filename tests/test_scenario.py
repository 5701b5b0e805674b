"""Scenario loader: bad input (table-driven), inheritance, shipped files, defaults, overrides."""

from __future__ import annotations

import ast
import json
import math
import re
from pathlib import Path

import pytest

from ucat_twin.sim import scenario as sc
from ucat_twin.core.errors import ConfigError, ScenarioError
from ucat_twin.control.laws import REGISTRY
from ucat_twin.core.params import FinParams, HullParams, SimParams
from ucat_twin.sim.scenario import (
    SCENARIO_DIR,
    FaultSpec,
    ScheduledFault,
    Scenario,
    list_scenarios,
    load_scenario,
    scenario_from_dict,
)

GOOD_HEAD = 'name = "t"\nduration = 10.0\nseed = 0\n'

# (id, TOML text, field named in the message, value named in the message, a fragment of the allowed text)
BAD_CASES = [
    ("unknown_top_key", GOOD_HEAD + "durations = 3\n", "durations", "'durations'", "did you mean 'duration'"),
    ("unknown_table", GOOD_HEAD + "[senors]\ndepth_noise = 0.1\n", "senors", "'senors'", "did you mean 'sensors'"),
    ("unknown_controller_key", GOOD_HEAD + '[controller]\nalocation = "heaviside"\n', "controller.alocation",
     "'alocation'", "did you mean 'allocation'"),
    ("unknown_fault_key", GOOD_HEAD + '[[faults]]\nfn = "FR"\nkind = "dead"\n', "faults[0].fn", "'fn'",
     "did you mean 'fin'"),
    ("duration_string", 'name = "t"\nduration = "10"\n', "duration", "'10'", "expected a number"),
    ("duration_bool", 'name = "t"\nduration = true\n', "duration", "True", "not bool"),
    ("duration_negative", 'name = "t"\nduration = -5.0\n', "duration", "-5.0", "(0, 3600]"),
    ("duration_zero", 'name = "t"\nduration = 0\n', "duration", "0", "(0, 3600]"),
    ("duration_inf", 'name = "t"\nduration = inf\n', "duration", "inf", "not a finite number"),
    ("duration_nan", 'name = "t"\nduration = nan\n', "duration", "nan", "not a finite number"),
    ("seed_float", 'name = "t"\nduration = 1.0\nseed = 1.5\n', "seed", "1.5", "expected an integer"),
    ("seed_negative", 'name = "t"\nduration = 1.0\nseed = -1\n', "seed", "-1", "[0, 9223372036854775807]"),
    ("a_max_above_pi", GOOD_HEAD + "[controller]\na_max = 3.5\n", "controller.a_max", "3.5", "(0, 3.14159]"),
    ("a_max_zero", GOOD_HEAD + "[controller]\na_max = 0.0\n", "controller.a_max", "0.0", "(0, 3.14159]"),
    ("fin_unknown", GOOD_HEAD + '[[faults]]\nfin = "XX"\nkind = "dead"\n', "faults[0].fin", "'XX'",
     "FR | RR | RL | FL"),
    ("fin_lowercase", GOOD_HEAD + '[[faults]]\nfin = "fr"\nkind = "dead"\n', "faults[0].fin", "'fr'",
     "did you mean 'FR'"),
    ("fault_kind_unknown", GOOD_HEAD + '[[faults]]\nfin = "FR"\nkind = "broken"\n', "faults[0].kind",
     "'broken'", "dead | stuck | partial"),
    ("effectiveness_on_dead", GOOD_HEAD + '[[faults]]\nfin = "FR"\nkind = "dead"\neffectiveness = 0.5\n',
     "faults[0].effectiveness", "0.5", "only with kind = 'partial'"),
    ("effectiveness_one", GOOD_HEAD + '[[faults]]\nfin = "FR"\nkind = "partial"\neffectiveness = 1.0\n',
     "faults[0].effectiveness", "1.0", "(0, 1)"),
    ("partial_without_effectiveness", GOOD_HEAD + '[[faults]]\nfin = "RR"\nkind = "partial"\n',
     "faults[0].effectiveness", "nothing", "(0, 1)"),
    ("fault_time_negative", GOOD_HEAD + '[[faults]]\nfin = "FR"\nkind = "dead"\ntime = -1.0\n',
     "faults[0].time", "-1.0", "[0, 10) s"),
    ("fault_without_fin", GOOD_HEAD + '[[faults]]\nkind = "dead"\n', "faults[0].fin", "nothing", "FR | RR"),
    ("fault_time_after_end", GOOD_HEAD + '[[faults]]\nfin = "FR"\nkind = "dead"\ntime = 200.0\n',
     "faults[0].time", "200.0", "before the end of the run"),
    ("fault_time_at_end", GOOD_HEAD + '[[faults]]\nfin = "FR"\nkind = "dead"\ntime = 10.0\n',
     "faults[0].time", "10.0", "[0, 10) s"),
    ("control_period_not_multiple", GOOD_HEAD + "[sim]\ntimestep = 0.002\ncontrol_period = 0.015\n",
     "sim.control_period", "0.015", "sim.timestep = 0.002 s"),
    ("timestep_too_large", GOOD_HEAD + "[sim]\ntimestep = 0.005\ncontrol_period = 0.01\n", "sim.timestep",
     "0.005", "[1e-05, 0.002]"),
    ("timestep_zero", GOOD_HEAD + "[sim]\ntimestep = 0.0\n", "sim.timestep", "0.0", "[1e-05, 0.002]"),
    ("control_period_too_long", GOOD_HEAD + "[sim]\ncontrol_period = 0.5\n", "sim.control_period", "0.5",
     "[0.001, 0.1]"),
    ("control_period_too_short", GOOD_HEAD + "[sim]\ntimestep = 0.0005\ncontrol_period = 0.0005\n",
     "sim.control_period", "0.0005", "[0.001, 0.1]"),
    ("current_two_numbers", GOOD_HEAD + "[water]\ncurrent = [0.0, 0.1]\n", "water.current", "[0.0, 0.1]",
     "3 finite numbers"),
    ("current_string_element", GOOD_HEAD + '[water]\ncurrent = [0.0, "a", 0.0]\n', "water.current[1]", "'a'",
     "3 finite numbers"),
    ("current_nan", GOOD_HEAD + "[water]\ncurrent = [0.0, nan, 0.0]\n", "water.current[1]", "nan",
     "not a finite number"),
    ("current_not_a_list", GOOD_HEAD + "[water]\ncurrent = 0.05\n", "water.current", "0.05", "3 finite numbers"),
    ("tau_with_smc", GOOD_HEAD + '[controller]\ntype = "smc"\ntau = [1, 0, 0, 0, 0, 0]\n', "controller.tau",
     "[1, 0, 0, 0, 0, 0]", "only with type = 'open_loop'"),
    ("open_loop_without_tau", GOOD_HEAD + '[controller]\ntype = "open_loop"\n', "controller.tau", "nothing",
     "6 finite numbers"),
    ("tau_five_numbers", GOOD_HEAD + '[controller]\ntype = "open_loop"\ntau = [1, 0, 0, 0, 0]\n',
     "controller.tau", "[1, 0, 0, 0, 0]", "6 finite numbers"),
    ("controller_type_unknown", GOOD_HEAD + '[controller]\ntype = "lqr"\n', "controller.type", "'lqr'",
     " | ".join(REGISTRY)),
    ("allocation_unknown", GOOD_HEAD + '[controller]\nallocation = "lsq"\n', "controller.allocation", "'lsq'",
     "heaviside | pseudoinverse | constrained"),
    ("heading_unknown", GOOD_HEAD + '[controller]\nheading = "straight"\n', "controller.heading",
     "'straight'", "los | paper | tangent"),
    ("dofs_unknown", GOOD_HEAD + '[controller]\ndofs = ["x", "q"]\n', "controller.dofs[1]", "'q'",
     "x | y | z | phi | theta | psi"),
    ("fault_mode_unknown", GOOD_HEAD + '[fault_handling]\nmode = "oracle"\n', "fault_handling.mode",
     "'oracle'", "known | detector"),
    ("detection_delay_negative", GOOD_HEAD + "[fault_handling]\ndetection_delay = -0.5\n",
     "fault_handling.detection_delay", "-0.5", "[0, 3600]"),
    ("noise_negative", GOOD_HEAD + "[sensors]\nposition_noise = -0.01\n", "sensors.position_noise", "-0.01",
     ">= 0"),
    ("position_rate_zero", GOOD_HEAD + "[sensors]\nposition_rate = 0.0\n", "sensors.position_rate", "0.0",
     "(0, 100]"),
    ("position_rate_above_control_rate", GOOD_HEAD + "[sensors]\nposition_rate = 200.0\n",
     "sensors.position_rate", "200.0", "(0, 100]"),
    ("duplicate_fault_fin", GOOD_HEAD + '[[faults]]\nfin = "FR"\nkind = "dead"\n[[faults]]\nfin = "FR"\n'
     'kind = "stuck"\n', "faults[1].fin", "'FR'", "at most one fault per fin"),
    ("three_failed_fins", GOOD_HEAD + "".join(f'[[faults]]\nfin = "{f}"\nkind = "dead"\n' for f in
                                              ("FR", "RR", "RL")), "faults[2].fin", "'RL'",
     "at most 2 fins dead or stuck"),
    ("render_width_odd", GOOD_HEAD + "[render]\nwidth = 961\n", "render.width", "961", "even integer"),
    ("render_width_too_big", GOOD_HEAD + "[render]\nwidth = 4000\n", "render.width", "4000", "[16, 3840]"),
    ("render_width_below_renderer_minimum", GOOD_HEAD + "[render]\nwidth = 2\n", "render.width", "2", "[16, 3840]"),
    ("render_height_float", GOOD_HEAD + "[render]\nheight = 540.0\n", "render.height", "540.0",
     "expected an integer"),
    ("render_fps_zero", GOOD_HEAD + "[render]\nfps = 0\n", "render.fps", "0", "[1, 120]"),
    ("render_fps_too_high", GOOD_HEAD + "[render]\nfps = 240\n", "render.fps", "240", "[1, 120]"),
    ("camera_unknown", GOOD_HEAD + '[render]\ncamera = "side"\n', "render.camera", "'side'", "chase | top"),
    ("model_path_missing", GOOD_HEAD + '[model]\npath = "no_such_model.xml"\n', "model.path",
     "'no_such_model.xml'", "relative to the scenario file"),
    ("name_unsafe", 'name = "../evil"\nduration = 1.0\n', "name", "'../evil'", "A-Z a-z 0-9"),
    ("initial_above_surface", GOOD_HEAD + "[initial]\neta = [0, 0, -0.2, 0, 0, 0]\n", "initial.eta[2]", "-0.2",
     "0 <= z <= 1.3 m"),
    ("table_not_a_table", GOOD_HEAD + "sim = 5\n", "sim", "5", "[sim] with keys"),
    ("faults_not_a_list", GOOD_HEAD + 'faults = "FR"\n', "faults", "'FR'", "[[faults]] tables"),
    ("base_missing", 'base = "nowhere.toml"\nname = "t"\n', "base", "'nowhere.toml'", "an existing scenario file"),
    ("description_multiline", GOOD_HEAD + 'description = """a\nb"""\n', "description", "'a\\nb'",
     "one line of at most 500 printable characters"),
]

_MSG_RE = re.compile(r"^(?P<file>.+?): (?P<field>\S+): (?P<problem>.+) \(got (?P<got>.+); allowed (?P<allowed>.+)\)$")


def _load_text(tmp_path: Path, text: str, name: str = "case.toml") -> Scenario:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return load_scenario(path)


@pytest.mark.parametrize("text, fld, value, allowed", [c[1:] for c in BAD_CASES], ids=[c[0] for c in BAD_CASES])
def test_bad_input_names_file_field_value_and_allowed(tmp_path, text, fld, value, allowed):
    with pytest.raises(ScenarioError) as info:
        _load_text(tmp_path, text)
    msg = str(info.value)
    assert "\n" not in msg
    m = _MSG_RE.match(msg)
    assert m, msg
    assert m.group("file").endswith("case.toml"), msg
    assert m.group("field") == fld, msg
    assert value in m.group("got"), msg
    assert allowed in msg, msg
    assert info.value.field == fld


def test_enough_bad_cases():
    assert len(BAD_CASES) >= 25
    assert len({c[0] for c in BAD_CASES}) == len(BAD_CASES)


def test_control_period_message_has_both_values(tmp_path):
    with pytest.raises(ScenarioError) as info:
        _load_text(tmp_path, GOOD_HEAD + "[sim]\ntimestep = 0.002\ncontrol_period = 0.015\n")
    assert "0.015" in str(info.value) and "0.002" in str(info.value)
    assert "7.5" in str(info.value)  # the ratio that is not whole


@pytest.mark.parametrize("text, line", [
    ('name = "t"\nduration = \n', 2),
    ('name = "t"\nseed = 0\nduration = = 3\n', 3),
    ('name = "t"\n[sim\ntimestep = 0.002\n', 2),
    ('name = "t"\nduration = 1.0\nduration = 2.0\n', 3),
])
def test_toml_syntax_error_names_line(tmp_path, text, line):
    with pytest.raises(ScenarioError) as info:
        _load_text(tmp_path, text)
    msg = str(info.value)
    assert msg.startswith(str(tmp_path / "case.toml") + f": line {line}: TOML syntax error"), msg
    assert "\n" not in msg


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError) as info:
        load_scenario(tmp_path / "absent.toml")
    assert "absent.toml" in str(info.value) and "not found" in str(info.value)


def test_directory_is_not_a_scenario(tmp_path):
    with pytest.raises(ScenarioError, match="not a regular file"):
        load_scenario(tmp_path)


def test_not_utf8(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes('name = "t"\ndescription = "caf\u00e9"\n'.encode("latin-1"))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert "latin1.toml: line 2: file is not UTF-8 text" in msg and "\\xe9" in msg


def test_utf8_bom_accepted(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + b'name = "bom"\nduration = 2.0\n')
    assert load_scenario(path).duration == 2.0


def test_scenario_error_is_a_config_and_value_error(tmp_path):
    with pytest.raises(ValueError):
        _load_text(tmp_path, 'name = "t"\nduration = -1.0\n')
    assert issubclass(ScenarioError, ConfigError)


def test_dict_errors_name_source_and_reject_odd_python_values():
    with pytest.raises(ScenarioError, match=r"^mine: duration: "):
        scenario_from_dict({"name": "a", "duration": None}, source="mine")
    with pytest.raises(ScenarioError, match=r"^<dict>: <top>: "):
        scenario_from_dict(["not", "a", "dict"])  # type: ignore[arg-type]
    with pytest.raises(ScenarioError, match=r"^<dict>: name: missing required key"):
        scenario_from_dict({"duration": 1.0})
    with pytest.raises(ScenarioError, match=r"seed: wrong type"):
        scenario_from_dict({"name": "a", "seed": True})
    with pytest.raises(ScenarioError, match=r"unprintable int"):
        scenario_from_dict({"name": "a", "seed": 10**5000})


# ----------------------------------------------------------------------------- inheritance


def _write(folder: Path, name: str, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


BASE_TEXT = """name = "base"
description = "the base"
duration = 50.0
seed = 7
[controller]
type = "pid"
a_max = 1.0
heading = "paper"
[[faults]]
fin = "FR"
kind = "dead"
time = 5.0
[water]
current = [0.1, 0.0, 0.0]
"""


def test_child_overrides_key_by_key_and_inherits_the_rest(tmp_path):
    _write(tmp_path, "base.toml", BASE_TEXT)
    child = _write(tmp_path, "child.toml", 'base = "base.toml"\nduration = 20.0\n[controller]\na_max = 0.8\n')
    s = load_scenario(child)
    assert s.duration == 20.0 and s.seed == 7
    assert s.controller.type == "pid" and s.controller.a_max == 0.8 and s.controller.heading == "paper"
    assert s.faults == (ScheduledFault(FaultSpec("FR", "dead"), 5.0),)
    assert s.water.current == (0.1, 0.0, 0.0)
    # identity is not inherited
    assert s.name == "child" and s.description == ""
    assert s.inherits == ((tmp_path / "base.toml").resolve(),)


def test_child_faults_replace_the_base_list(tmp_path):
    _write(tmp_path, "base.toml", BASE_TEXT)
    c1 = _write(tmp_path, "c1.toml", 'base = "base.toml"\n[[faults]]\nfin = "RL"\nkind = "stuck"\ntime = 1.0\n')
    c2 = _write(tmp_path, "c2.toml", 'base = "base.toml"\nfaults = []\n')
    assert load_scenario(c1).faults == (ScheduledFault(FaultSpec("RL", "stuck"), 1.0),)
    assert load_scenario(c2).faults == ()


def test_three_level_chain_and_relative_paths(tmp_path, monkeypatch):
    lib = tmp_path / "lib"
    _write(lib, "model.xml", "<mujoco/>")
    _write(lib, "root.toml", 'name = "root"\nduration = 30.0\n[model]\npath = "model.xml"\n')
    _write(lib, "mid.toml", 'base = "root.toml"\nseed = 3\n')
    leaf = _write(tmp_path / "runs", "leaf.toml", 'base = "../lib/mid.toml"\n[render]\ncamera = "top"\n')
    monkeypatch.chdir(Path("/"))  # paths resolve against the files, not the working directory
    s = load_scenario(leaf)
    assert s.model.path == (lib / "model.xml").resolve()
    assert (s.duration, s.seed, s.render.camera) == (30.0, 3, "top")
    assert s.inherits == ((lib / "mid.toml").resolve(), (lib / "root.toml").resolve())


def test_inheritance_loop_names_the_chain(tmp_path):
    a = _write(tmp_path, "a.toml", 'base = "b.toml"\nname = "a"\n')
    _write(tmp_path, "b.toml", 'base = "a.toml"\nname = "b"\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(a)
    msg = str(info.value)
    assert "inheritance loop" in msg
    assert re.search(r"a\.toml -> .*b\.toml -> .*a\.toml", msg), msg
    assert msg.startswith(str(tmp_path / "b.toml") + ": base:"), msg


def test_self_inheritance_is_a_loop(tmp_path):
    a = _write(tmp_path, "a.toml", 'base = "a.toml"\n')
    with pytest.raises(ScenarioError, match="inheritance loop"):
        load_scenario(a)


def test_missing_base_names_the_chain(tmp_path):
    _write(tmp_path, "mid.toml", 'base = "gone.toml"\n')
    top = _write(tmp_path, "top.toml", 'base = "mid.toml"\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(top)
    msg = str(info.value)
    assert "base file not found" in msg and "top.toml -> " in msg and "mid.toml -> " in msg and "gone.toml" in msg


def test_error_in_base_names_the_base_file(tmp_path):
    _write(tmp_path, "base.toml", 'duration = 10.0\n[controller]\na_max = 5.0\n')
    child = _write(tmp_path, "child.toml", 'base = "base.toml"\nseed = 1\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(child)
    assert str(info.value).startswith(str(tmp_path / "base.toml") + ": controller.a_max:"), str(info.value)


def test_child_can_fix_a_base_value(tmp_path):
    _write(tmp_path, "base.toml", 'duration = -1.0\n')
    child = _write(tmp_path, "child.toml", 'base = "base.toml"\nduration = 5.0\n')
    assert load_scenario(child).duration == 5.0


def test_unknown_key_in_base_names_the_base(tmp_path):
    _write(tmp_path, "base.toml", '[water]\ncurent = [0, 0, 0]\n')
    child = _write(tmp_path, "child.toml", 'base = "base.toml"\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(child)
    assert str(info.value).startswith(str(tmp_path / "base.toml") + ": water.curent: unknown key")
    assert "did you mean 'current'" in str(info.value)


# ----------------------------------------------------------------------------- shipped files

PAPER = [(f, c) for f in ("nominal", "rr", "rl", "fl", "fr") for c in ("pid", "smc")]
EXTRA = ["fr_fails_mid_smc", "cross_current_smc", "two_faults_smc", "fr_detector_smc", "camera_10hz_smc",
         "open_loop_surge", "open_loop_surge_open_water"]


def test_every_shipped_scenario_loads_with_its_file_name():
    listed = list_scenarios()
    names = [n for _, n, _ in listed]
    expected = {f"{f}_{c}" for f, c in PAPER} | set(EXTRA)
    assert set(names) == expected
    assert names == sorted(names)
    for path, name, description in listed:
        assert path.stem == name
        assert description and len(description) > 20


@pytest.mark.parametrize("fault, ctl", PAPER)
def test_paper_scenarios(fault, ctl):
    s = load_scenario(SCENARIO_DIR / f"{fault}_{ctl}.toml")
    assert s.duration == pytest.approx(2 * math.pi / 0.06, abs=0.01)
    assert s.seed == 0 and s.controller.type == ctl
    assert s.controller.dofs == ("x", "z", "psi") and s.controller.heading == "los"
    assert s.water.current == (0.0, 0.0, 0.0) and s.fault_handling.mode == "known"
    if fault == "nominal":
        assert s.faults == () and s.inherits == ()
    else:
        assert s.faults == (ScheduledFault(FaultSpec(fault.upper(), "dead"), 0.0),)
        assert s.inherits == ((SCENARIO_DIR / f"nominal_{ctl}.toml").resolve(),)


def test_extra_scenarios():
    get = {n: load_scenario(SCENARIO_DIR / f"{n}.toml") for n in EXTRA}
    assert get["fr_fails_mid_smc"].faults == (ScheduledFault(FaultSpec("FR", "dead"), 30.0),)
    assert get["fr_fails_mid_smc"].fault_handling.mode == "known"
    assert get["cross_current_smc"].water.current == (0.0, 0.05, 0.0)
    assert get["cross_current_smc"].faults == ()
    two = get["two_faults_smc"].faults
    assert len(two) == 2 and all(f.failed and f.time == 0.0 for f in two) and {f.fin for f in two} == {"FR", "RL"}
    det = get["fr_detector_smc"]
    assert det.fault_handling.mode == "detector" and det.faults == (ScheduledFault(FaultSpec("FR", "dead"), 30.0),)
    cam = get["camera_10hz_smc"].sensors
    assert cam.position_rate == 10.0 and cam.position_noise == 0.01
    ol = get["open_loop_surge"]
    assert ol.controller.type == "open_loop" and ol.controller.tau == (5.0, 0, 0, 0, 0, 0) and ol.duration == 20.0
    assert all(s.controller.type == "smc" for n, s in get.items() if n.endswith("_smc"))


def test_shipped_files_round_trip_through_to_dict():
    for path, _, _ in list_scenarios():
        s = load_scenario(path)
        d = s.to_dict()
        json.dumps(d)  # JSON-serialisable, for metrics.json
        back = scenario_from_dict(d, source=str(path))
        assert back == Scenario(**{**s.__dict__, "source": None, "inherits": ()})


# ----------------------------------------------------------------------------- defaults, helpers


def test_defaults_come_from_params():
    s = scenario_from_dict({"name": "d"})
    assert s.sim.timestep == SimParams().timestep and s.sim.control_period == SimParams().control_period
    assert s.controller.a_max == FinParams().a_max
    assert s.water.net_buoyancy == HullParams().net_buoyancy
    assert s.duration == pytest.approx(104.7198, abs=1e-4)
    assert (s.controller.type, s.controller.allocation, s.controller.heading) == ("smc", "heaviside", "los")
    assert s.sensors.position_rate is None and s.initial.eta is None and s.model.path is None
    assert (s.render.width, s.render.height, s.render.fps, s.render.camera) == (960, 540, 30, "chase")
    assert s.sim.substeps == 5 and s.sim.control_rate == pytest.approx(100.0)
    assert s.n_ticks == 10472


@pytest.mark.parametrize("ts, cp, n", [(0.002, 0.01, 5), (0.002, 0.006, 3), (0.001, 0.01, 10), (0.002, 0.002, 1),
                                       (0.0005, 0.1, 200)])
def test_control_period_multiples_accepted(ts, cp, n):
    s = scenario_from_dict({"name": "m", "sim": {"timestep": ts, "control_period": cp}})
    assert s.sim.substeps == n


def test_dofs_are_kept_in_canonical_order():
    s = scenario_from_dict({"name": "d", "controller": {"dofs": ["psi", "x", "y"]}})
    assert s.controller.dofs == ("x", "y", "psi")


def test_partial_fault_and_stuck_fault():
    s = scenario_from_dict({"name": "p", "duration": 5.0, "faults": [
        {"fin": "RR", "kind": "partial", "time": 1.0, "effectiveness": 0.4},
        {"fin": "FL", "kind": "stuck"}]})
    assert s.faults[0] == ScheduledFault(FaultSpec("RR", "partial", 0.4), 1.0) and not s.faults[0].failed
    assert s.faults[1].failed and s.faults[1].time == 0.0
    assert [f.fin_index for f in s.faults] == [1, 3]


def test_partial_faults_do_not_count_as_failed_fins():
    faults = [{"fin": "FR", "kind": "dead"}, {"fin": "RR", "kind": "stuck"},
              {"fin": "RL", "kind": "partial", "effectiveness": 0.5}]
    assert len(scenario_from_dict({"name": "p", "faults": faults}).faults) == 3


def test_position_rate_at_control_rate_allowed():
    s = scenario_from_dict({"name": "r", "sensors": {"position_rate": 100.0}})
    assert s.sensors.position_rate == 100.0
    with pytest.raises(ScenarioError, match=r"sensors.position_rate: out of range \(got 60.0; allowed \(0, 50\]"):
        scenario_from_dict({"name": "r", "sim": {"control_period": 0.02}, "sensors": {"position_rate": 60.0}})


def test_model_path_relative_to_base_dir(tmp_path):
    (tmp_path / "m.xml").write_text("<mujoco/>")
    s = scenario_from_dict({"name": "m", "model": {"path": "m.xml"}}, base_dir=tmp_path)
    assert s.model.path == (tmp_path / "m.xml").resolve()
    with pytest.raises(ScenarioError, match="model file not found"):
        scenario_from_dict({"name": "m", "model": {"path": "m.xml"}}, base_dir=tmp_path / "elsewhere")


def test_with_overrides():
    s = load_scenario(SCENARIO_DIR / "fr_fails_mid_smc.toml")
    t = s.with_overrides(duration=40.0, seed=12)
    assert (t.duration, t.seed, t.faults, t.name) == (40.0, 12, s.faults, s.name)
    assert t.source == s.source and t.inherits == s.inherits
    assert s.with_overrides() is s
    with pytest.raises(ScenarioError, match=r"\(with --duration\): duration: out of range \(got -3.0"):
        s.with_overrides(duration=-3.0)
    with pytest.raises(ScenarioError, match=r"faults\[0\]\.time: fault time outside the run \(got 30.0"):
        s.with_overrides(duration=10.0)
    with pytest.raises(ScenarioError, match=r"\(with --seed\): seed: out of range \(got -1"):
        s.with_overrides(seed=-1)


def test_list_scenarios_raises_on_a_broken_file(tmp_path):
    _write(tmp_path, "ok.toml", 'duration = 1.0\n')
    assert [n for _, n, _ in list_scenarios(tmp_path)] == ["ok"]
    _write(tmp_path, "zz_bad.toml", 'duration = "x"\n')
    with pytest.raises(ScenarioError, match="zz_bad.toml: duration"):
        list_scenarios(tmp_path)
    with pytest.raises(ScenarioError, match="scenario folder not found"):
        list_scenarios(tmp_path / "nope")


def test_loader_is_data_only():
    """No eval/exec/pickle/dynamic import anywhere in the loader's source."""
    tree = ast.parse(Path(sc.__file__).read_text())
    banned_calls = {"eval", "exec", "__import__", "import_module"}
    banned_modules = {"pickle", "marshal", "importlib", "shelve", "runpy", "subprocess"}
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            fn = node.func
            name = fn.id if isinstance(fn, ast.Name) else fn.attr if isinstance(fn, ast.Attribute) else ""
            assert name not in banned_calls, name
            assert not (isinstance(fn, ast.Name) and fn.id == "compile")  # the builtin, not re.compile
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            mods = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
            assert not any(m.split(".")[0] in banned_modules for m in mods), mods


def test_strings_that_look_like_code_stay_strings(tmp_path):
    s = _load_text(tmp_path, 'name = "t"\ndescription = "__import__(\'os\').system(\'false\')"\n')
    assert s.description == "__import__('os').system('false')"


def test_lookahead_distance_reaches_the_guidance(tmp_path):
    from ucat_twin.sim.loop import build_controller
    from ucat_twin.core.params import GuidanceParams

    f = tmp_path / "la.toml"
    f.write_text('name = "la"\nduration = 1.0\n[controller]\nlookahead_distance = 0.0\n')
    sc = load_scenario(f)
    assert sc.controller.lookahead_distance == 0.0
    assert build_controller(sc).guidance.config.lookahead_distance == 0.0
    default = load_scenario(SCENARIO_DIR / "nominal_smc.toml")
    assert default.controller.lookahead_distance == GuidanceParams().lookahead_distance
    f.write_text('name = "la"\n[controller]\nlookahead_distance = 7.0\n')
    with pytest.raises(ScenarioError, match=r"controller\.lookahead_distance.*7"):
        load_scenario(f)


def test_each_vocabulary_has_one_home():
    """The scenario's allowed words are the ones of the code that uses them, not copies."""
    from ucat_twin.control import allocation, controller, guidance
    from ucat_twin.core import constants

    assert sc.CONTROLLER_TYPES == tuple(REGISTRY)
    assert sc.HEADINGS is guidance.HEADINGS and "tangent" in sc.HEADINGS
    assert sc.CAMERAS is constants.CAMERAS
    assert sc.FAULT_KINDS is constants.FAULT_KINDS
    assert sc.FAULT_MODES is controller.FAULT_MODES
    assert sc.ALLOCATIONS is allocation.NOMINAL_METHODS
    assert sc.MAX_FAILED_FINS == controller.MAX_ALLOCATION_FAULTS
    assert sc.MAX_RENDER_SIZE == constants.RENDER_SIZE_MAX
    assert sc._TABLES["sensors"] == tuple(f.name for f in __import__("dataclasses").fields(sc.SensorParams)) + ("camera",)
    assert sc._NESTED["sensors.camera"] == (tuple(f.name for f in __import__("dataclasses").fields(sc.CameraParams)),)


def test_the_tangent_heading_of_the_guidance_is_allowed_and_reaches_it(tmp_path):
    from ucat_twin.sim.loop import build_controller

    s = _load_text(tmp_path, GOOD_HEAD + '[controller]\nheading = "tangent"\n')
    assert s.controller.heading == "tangent"
    assert build_controller(s).guidance.heading == "tangent"


def test_every_sensor_field_is_read_from_the_file(tmp_path):
    from dataclasses import fields

    names = [f.name for f in fields(sc.SensorParams) if f.name != "position_rate" and "allowed" not in f.metadata]
    body = "".join(f"{n} = {0.001 * (k + 1)}\n" for k, n in enumerate(names))
    s = _load_text(tmp_path, GOOD_HEAD + "[sensors]\nposition_rate = 10.0\n" + body)
    assert s.sensors.position_rate == 10.0
    assert [getattr(s.sensors, n) for n in names] == [0.001 * (k + 1) for k in range(len(names))]
    assert scenario_from_dict(s.to_dict()).sensors == s.sensors


def _readme_row(key: str) -> str:
    """The row of ``key`` in the scenario-format table that the documentation generates
    (docs/scenarios.md, written by docs/hooks.py from the loader's own definitions)."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "docs" / "hooks.py"
    spec = importlib.util.spec_from_file_location("ucat_docs_hooks", path)
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    return hooks.scenario_field_row(key)


def test_the_docs_document_the_enforced_ranges_and_words():
    import re

    from ucat_twin.core.constants import RENDER_SIZE_MAX, RENDER_SIZE_MIN

    assert f"[{RENDER_SIZE_MIN}, {RENDER_SIZE_MAX}]" in _readme_row("[render] width")
    assert f"[{RENDER_SIZE_MIN}, {RENDER_SIZE_MAX}]" in _readme_row("[render] height")
    assert f"[{sc.FPS_RANGE[0]}, {sc.FPS_RANGE[1]}]" in _readme_row("[render] fps")
    assert re.search(rf"(at most|<=|, ){sc.MAX_CONTROL_PERIOD:g}\b", _readme_row("[sim] control_period"))
    timestep = f"[{sc.MIN_TIMESTEP:.0e}, {sc.MAX_TIMESTEP:g}]"
    assert timestep in _readme_row("[sim] timestep") or timestep.replace("e-05", "e-5") in _readme_row("[sim] timestep")
    for key, words in (("[controller] type", sc.CONTROLLER_TYPES), ("[controller] heading", sc.HEADINGS),
                       ("[controller] allocation", sc.ALLOCATIONS), ("[render] camera", sc.CAMERAS),
                       ("[[faults]] kind", sc.FAULT_KINDS), ("[fault_handling] mode", sc.FAULT_MODES)):
        row = _readme_row(key)
        assert all(re.search(rf"(?<![\w-]){re.escape(w)}(?![\w-])", row) for w in words), (key, words, row)
