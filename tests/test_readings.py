"""``ucat-twin readings``: a reading's scenarios (gains files merged, fields set), a reading that
cannot be built reported with its reason, and the whole command on a tiny configuration (1 s runs,
2 sampled plants): the claims per reading and the robustness fractions in readings.json/.md."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ucat_twin.app import readings as rd
from ucat_twin.app.cli import main
from ucat_twin.core.errors import ConfigError
from ucat_twin.core.params import DOF_NAMES, PIDGains, SMCGains
from ucat_twin.report.findings import FINDING_IDS
from ucat_twin.sim.scenario import SCENARIO_DIR, load_scenario

TUNED = rd.READINGS[rd.READING_KEYS.index("tuned_gains")]


def _gains_dir(tmp_path: Path) -> Path:
    """Gains files as ``ucat-twin tune`` writes them (a [controller] type and its gain table)."""
    folder = tmp_path / "scen"
    (folder / "gains").mkdir(parents=True)
    (folder / "gains" / "tuned_pid.toml").write_text(
        '[controller]\ntype = "pid"\n\n[controller.pid]\nkp = { x = 2.5, z = 6.0, psi = 0.5 }\n')
    (folder / "gains" / "tuned_smc.toml").write_text(
        '[controller]\ntype = "smc"\na_max = 1.1\n\n[controller.smc]\nk = { x = 1.2 }\nalpha = { psi = 2.0 }\n')
    return folder


def test_tuned_reading_takes_the_gains_files_and_keeps_the_rest(tmp_path):
    folder = _gains_dir(tmp_path)
    x, z, psi = (DOF_NAMES.index(d) for d in ("x", "z", "psi"))
    pid = rd.reading_scenario(TUNED, load_scenario(SCENARIO_DIR / "rl_pid.toml"), folder)
    g = pid.controller.gains
    assert (g.kp[x], g.kp[z], g.kp[psi]) == (2.5, 6.0, 0.5)
    assert g.ki[x] == PIDGains().ki[x] and g.kd[psi] == PIDGains().kd[psi]  # Table 4 where the file is silent
    assert [f.fin for f in pid.faults] == ["RL"] and pid.name == "rl_pid"  # the scenario is otherwise its own
    smc = rd.reading_scenario(TUNED, load_scenario(SCENARIO_DIR / "fr_smc.toml"), folder)
    assert smc.controller.gains.k[x] == 1.2 and smc.controller.gains.alpha[psi] == 2.0
    assert smc.controller.gains.k[z] == SMCGains().k[z]
    assert smc.controller.a_max == 1.1  # the file's other [controller] fields come with its gains
    assert pid.controller.a_max == load_scenario(SCENARIO_DIR / "rl_pid.toml").controller.a_max
    (folder / "gains" / "tuned_pid.toml").write_text('[controller]\ntype = "smc"\n[controller.pid]\nkp = { x = 2.0 }\n')
    with pytest.raises(ConfigError, match=r"tuned_pid.toml: controller.type: got 'smc'; allowed: 'pid'"):
        rd.reading_scenario(TUNED, load_scenario(SCENARIO_DIR / "rl_pid.toml"), folder)
    with pytest.raises(ConfigError, match=r"tuned_pid.toml: missing \(write it with: ucat-twin tune pid"):
        rd.reading_scenario(TUNED, load_scenario(SCENARIO_DIR / "rl_pid.toml"), tmp_path / "nowhere")


def test_a_reading_that_cannot_be_built_is_reported_and_the_others_run(tmp_path):
    # the paper's gains with either model, 1 s runs, no campaign; the tuned reading without gains files
    out = tmp_path / "out"
    assert rd.run_cli(out, keys=rd.READING_KEYS[:3], duration=1.0, campaign=False, scenario_dir=tmp_path,
                      stream=None) == 0
    study = json.loads((out / "readings.json").read_text())
    a, b, c = study["readings"]
    assert c["available"] is False and "tuned_pid.toml: missing" in c["reason"] and "claims" not in c
    for entry, model in ((a, "plant"), (b, "lab_sim")):
        assert entry["available"] is True and len(entry["claims"]) == len(study["claims"])
        assert entry["runs"]["fr_smc"]["nominal_model"]["model"] == model
        assert entry["runs"]["fr_pid"]["gains"] == entry["runs"]["nominal_pid"]["gains"]  # Table 4, frozen
    # the PID takes no model: its runs are the same in both readings, bit for bit
    assert a["runs"]["rl_pid"] == b["runs"]["rl_pid"] and a["runs"]["rl_smc"] != b["runs"]["rl_smc"]
    md = (out / "readings.md").read_text()
    assert "*not available*" in md and rd.STATEMENT in md and "Robustness" not in md


def test_readings_command_on_a_tiny_configuration(tmp_path):
    folder = _gains_dir(tmp_path)
    out, runs = tmp_path / "out", tmp_path / "runs"
    rc = rd.run_cli(out, keys=["tuned_gains"], samples=2, workers=1, duration=1.0, runs_dir=runs,
                    scenario_dir=folder)
    assert rc == 0
    study = json.loads((out / "readings.json").read_text())
    (entry,) = study["readings"]
    assert entry["available"] is True and entry["key"] == "tuned_gains"
    assert set(entry["runs"]) == {f"{s}_{c}" for s in ("nominal", "rr", "rl", "fl", "fr") for c in ("pid", "smc")}
    assert [c["id"] for c in entry["claims"]] == [c["id"] for c in study["claims"]]
    assert all(c["full_lap"] is False for c in entry["claims"] if c["evaluator"] != "unscored")  # 1 s, not a lap
    rob = entry["robustness"]
    assert rob["plants"] == 2 and rob["points_missing_a_run"] == 0
    assert [t["id"] for t in rob["table"]] == list(FINDING_IDS)
    assert all(t["evaluated"] <= 2 and 0 <= t["holds"] <= t["evaluated"] for t in rob["table"])
    assert (runs / "tuned_gains" / rd.CAMPAIGN / "campaign.sqlite").is_file()
    md = (out / "readings.md").read_text()
    assert "| claim | (c) gains tuned on nominal, frozen |" in md and "(2 plants)" in md
    assert "runs of 1 s, not one lap" in md and md.rstrip().endswith(rd.STATEMENT)
    # the same command again: the campaign store already holds every sample, the verdicts are the same
    assert rd.run_cli(out, keys=["tuned_gains"], samples=2, workers=1, duration=1.0, runs_dir=runs,
                      scenario_dir=folder) == 0
    again = json.loads((out / "readings.json").read_text())
    assert again["readings"][0]["robustness"]["samples_run"] == 0
    assert again["readings"][0]["claims"] == entry["claims"]


def test_bad_options_are_one_line_exit_2(capsys, tmp_path):
    assert main(["readings", "--only", "mine", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "--only 'mine': not a reading" in err and "\n" not in err and "Traceback" not in err
    assert not (tmp_path / "o" / "readings.json").exists()


@pytest.mark.parametrize("option", ["--samples", "--workers"])
def test_counts_are_bounded_by_the_parser_as_in_campaign(option, capsys, tmp_path):
    """--samples and --workers have the campaign command's one bound and one message."""
    with pytest.raises(SystemExit) as ex:
        main(["readings", option, "0", "--out", str(tmp_path / "o")])
    assert ex.value.code == 2
    line = capsys.readouterr().err.splitlines()[-1]  # (after argparse's usage lines)
    assert f"{option} must be an integer in [1, " in line and line.endswith("got '0'")
    assert not (tmp_path / "o").exists()
