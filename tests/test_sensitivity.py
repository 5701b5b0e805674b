"""app/sensitivity.py: the plants of the study and the flip table (logic on hand-made findings; the
runs themselves are the paper runs, tested elsewhere)."""

import pytest

from ucat_twin.app import sensitivity as sens
from ucat_twin.core import paramsets as ps


def test_every_uncertain_value_at_both_ends():
    plants = sens.plants("derived")
    assert plants[0] == ("nominal", {})
    assert len(plants) == 1 + 2 * len(ps.parameter_set("derived").uncertain)
    u = ps.parameter_set("derived").uncertain["blade_cn"]
    assert ("blade_cn:low", {"blade_cn": u.low}) in plants and ("blade_cn:high", {"blade_cn": u.high}) in plants
    for _, ov in plants[1:]:
        ps.vary("derived", **ov)  # every end is inside its own range


def _plant(holds):
    return {"overrides": {}, "runs": {}, "n_runs": 10,
            "findings": {f: {"holds": h, "explanation": ""} for f, h in zip(sens.FINDING_IDS, holds)}}


def test_flip_table_names_fragile_findings_and_what_flips_them():
    study = {"set": "derived", "plants": {
        "nominal": _plant([True, False, True, None, True]),
        "drag_surge:low": _plant([False, False, True, None, True]),
        "drag_surge:high": _plant([True, True, True, None, True]),
        "blade_cn:low": {"overrides": {}, "runs": {}, "n_runs": 10},  # not finished: left out
    }}
    rows = {r["id"]: r for r in sens.flip_table(study)}
    f = sens.FINDING_IDS
    assert rows[f[0]]["verdict"] == "fragile"
    assert rows[f[0]]["flipped_by"] == ["drag_surge:low"]
    assert rows[f[1]]["verdict"].startswith("not reproduced; holds at some end")
    assert rows[f[1]]["flipped_by"] == ["drag_surge:high"]
    assert rows[f[2]]["verdict"] == "robust"
    assert rows[f[3]]["verdict"] == "not evaluated"
    assert rows[f[5]]["verdict"] == "not evaluated"  # no plant has a verdict for it
    md = sens.study_markdown(study)
    assert f"| {f[0]} | holds | fragile | drag_surge:low |" in md
    assert "blade_cn:low |" not in md


def test_bad_options_are_refused(tmp_path):
    from ucat_twin.core.errors import ConfigError

    with pytest.raises(ConfigError, match="--only 'thrust'"):
        sens.run_cli(tmp_path, only=["thrust"])
    with pytest.raises(ConfigError, match="--jobs"):
        sens.run_cli(tmp_path, jobs=0)


def test_cli_writes_the_study_into_out(tmp_path, capsys):
    """`ucat-twin sensitivity --out DIR` end to end: three plants (nominal, one value at both ends)
    x the ten paper runs, 0.5 s each; the study lands in DIR, complete, with a flip row per finding."""
    import json

    from ucat_twin.app.cli import main

    out = tmp_path / "sens"
    rc = main(["sensitivity", "--out", str(out), "--jobs", "1", "--duration", "0.5", "--only", "blade_cn"])
    assert rc == 0, capsys.readouterr().err
    study = json.loads((out / "sensitivity.json").read_text())
    assert study["complete"] is True
    assert set(study["plants"]) == {"nominal", "blade_cn:low", "blade_cn:high"}
    assert all(p["n_runs"] == 10 for p in study["plants"].values())
    assert [r["id"] for r in study["flips"]] == list(sens.FINDING_IDS)
    assert (out / "sensitivity.md").is_file()
