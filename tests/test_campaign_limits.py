"""Hostile campaign files: everything is bounded before it is built, every refusal is one line.

The design's size is computed from its axes (nothing expanded), a quick look validates only what
will run, deep nesting and control characters are refused like the scenario loader refuses them,
and the campaign's identity follows its parsed content, not its bytes.
"""
from __future__ import annotations

import os
import textwrap
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

import ucat_twin.campaign.spec as spec
from ucat_twin.app.cli import main
from ucat_twin.campaign.spec import MAX_SAMPLES, CampaignError, load_campaign
from ucat_twin.core.errors import ConfigError


def _write(tmp_path: Path, text: str, name: str = "c.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def test_a_huge_grid_is_refused_from_its_size_before_anything_is_expanded(tmp_path):
    path = _write(tmp_path, """
        base = ["nominal_smc"]
        [axes.depth_noise]
        range = [0.0, 0.05]
        steps = 10000
        [axes.current_speed]
        range = [0.0, 0.5]
        steps = 10000
        [axes.position_noise]
        range = [0.0, 0.1]
        steps = 10000
        """)
    tracemalloc.start()
    try:
        with pytest.raises(CampaignError, match=r"axes: design too large \(points x bases\) \(got 1000000000000; "
                                                rf"allowed at most {MAX_SAMPLES} samples\)"):
            load_campaign(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 50e6, f"{peak / 1e6:.0f} MB allocated to refuse the design"


def test_a_grid_quick_look_builds_only_its_points(tmp_path):
    path = _write(tmp_path, """
        base = ["nominal_smc"]
        duration = 2.0
        [axes.fault_fin]
        values = ["FR", "RR", "RL"]
        [axes.fault_time]
        range = [0.0, 1.0]
        steps = 5
        [axes.seed]
        values = [1, 2, 3, 4]
        """)
    camp = load_campaign(path)
    full = camp.design()
    assert len(full) == camp.design_size() == 60
    for n in (1, 2, 7, 59, 60, 200):
        idx = np.unique(np.round(np.linspace(0, 59, n)).astype(int)) if n < 60 else range(60)
        assert camp.design(n) == [full[i] for i in idx]
        assert camp.n_points(n) == len(camp.design(n))


def test_samples_beyond_the_documented_maximum_are_one_line_exit_2(tmp_path, capsys):
    path = _write(tmp_path, 'base = ["nominal_smc"]\n[axes.seed]\nvalues = [1, 2]\n')
    for bad in ("1000000000", "0", "-3", str(MAX_SAMPLES + 1)):
        with pytest.raises(SystemExit) as ex:
            main(["campaign", str(path), "--out", str(tmp_path / "out"), "--samples", bad])
        assert ex.value.code == 2
        line = capsys.readouterr().err.splitlines()[-1]  # (after argparse's usage lines)
        assert line.endswith(f"--samples must be an integer in [1, {MAX_SAMPLES}], got {bad!r}")
    assert not (tmp_path / "out").exists()
    big = _write(tmp_path, f'base = ["nominal_smc"]\nsampling = "sobol"\nsamples = {MAX_SAMPLES + 1}\n'
                 '[axes.seed]\nrange = [0, 9]\n', "big.toml")
    with pytest.raises(CampaignError, match=rf"samples: not a sample count \(got {MAX_SAMPLES + 1}; allowed an "
                                            rf"integer in \[1, {MAX_SAMPLES}\]\)"):
        load_campaign(big)


def test_a_quick_look_at_a_large_design_validates_only_what_runs(tmp_path, monkeypatch):
    path = _write(tmp_path, f"""
        base = ["fr_smc", "rl_smc"]
        duration = 2.0
        sampling = "sobol"
        samples = {MAX_SAMPLES // 2}
        [axes.fault_time]
        range = [0.0, 1.5]
        [axes.current_speed]
        range = [0.0, 0.2]
        """)
    calls = []
    real = spec.scenario_from_dict

    def counted(*a, **k):
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(spec, "scenario_from_dict", counted)
    camp = load_campaign(path, samples=2)
    # 2 points x 2 bases that will run, and the structural check: each axis's two ends on each base
    assert len(camp.tasks(2)) == 4
    assert len(calls) <= 4 + 2 * 2 * 2
    assert camp.design_size() == MAX_SAMPLES // 2


def test_a_value_no_base_can_take_is_refused_by_the_structural_check(tmp_path, monkeypatch):
    path = _write(tmp_path, """
        base = ["nominal_smc"]
        duration = 2.0
        sampling = "sobol"
        samples = 50000
        [axes.fault_fin]
        values = ["FR", "RR"]
        [axes.fault_kind]
        values = ["dead", "partial"]
        """)
    # partial without an effectiveness: the first design points may all be dead faults
    with pytest.raises(ConfigError, match="design check .*effectiveness"):
        load_campaign(path, samples=1)


def test_deep_nesting_is_one_line_not_a_recursion_error(tmp_path, capsys):
    deep = _write(tmp_path, "name = \"deep\"\nbase = [\"nominal_smc\"]\nx = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(CampaignError, match="TOML syntax error: nesting too deep|nested too deep"):
        load_campaign(deep)
    table = _write(tmp_path, "base = [\"nominal_smc\"]\n" + "[axes" + ".a" * 200 + "]\nvalues = [1]\n", "t.toml")
    with pytest.raises(CampaignError, match="nested too deep"):
        load_campaign(table)
    assert main(["campaign", str(deep), "--out", str(tmp_path / "out")]) == 2
    assert _one_line(capsys.readouterr().err).startswith(f"error: {deep}: ")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("text", ["\\u001b[31mred", "bell\\u0007", "line\\u2028sep", "tab\\there"])
def test_control_characters_in_a_description_are_refused_like_a_scenarios(tmp_path, text):
    path = _write(tmp_path, f'description = "{text}"\nbase = ["nominal_smc"]\n[axes.seed]\nvalues = [1]\n')
    with pytest.raises(CampaignError, match=r"description: holds the control or separator character U\+") as ex:
        load_campaign(path)
    assert str(ex.value).isprintable()


def test_identity_follows_the_parsed_content_not_the_bytes(tmp_path):
    body = 'base = ["nominal_smc"]\nduration = 2.0\n[axes.seed]\nvalues = [1, 2]\n'
    a = load_campaign(_write(tmp_path, body, "a.toml"))
    b = load_campaign(_write(tmp_path, "# a comment\n" + body.replace("= ", "=   ") + "\n\n", "a2.toml"))
    assert (a.file_hash, a.design_hash) == (b.file_hash, b.design_hash)
    c = load_campaign(_write(tmp_path, body.replace("[1, 2]", "[1, 3]"), "a3.toml"))
    assert c.file_hash != a.file_hash and c.design_hash != a.design_hash


def test_the_design_digest_follows_the_base_scenarios_content(tmp_path):
    base = tmp_path / "b.toml"
    base.write_text('name = "b"\nbase = "' + str(spec.SCENARIO_DIR / "nominal_smc.toml") + '"\nduration = 2.0\n')
    camp = _write(tmp_path, 'base = ["b.toml"]\n[axes.seed]\nvalues = [1]\n')
    one = load_campaign(camp)
    base.write_text(base.read_text() + "[water]\nnet_buoyancy = 0.01\n")
    two = load_campaign(camp)
    assert one.file_hash == two.file_hash  # the campaign file is the same ...
    assert one.design_hash != two.design_hash  # ... its resolved design is not


def test_workers_are_bounded_by_the_documented_rule(tmp_path, capsys):
    from ucat_twin.app.cli import max_workers
    from ucat_twin.core.constants import WORKERS_PER_CORE

    cores = len(os.sched_getaffinity(0))
    assert max_workers() == WORKERS_PER_CORE * cores
    path = _write(tmp_path, 'base = ["nominal_smc"]\n[axes.seed]\nvalues = [1, 2]\n')
    for bad in ("1000", "0", str(max_workers() + 1)):
        with pytest.raises(SystemExit) as ex:
            main(["campaign", str(path), "--out", str(tmp_path / "out"), "--workers", bad])
        assert ex.value.code == 2
        assert capsys.readouterr().err.splitlines()[-1].endswith(
            f"--workers must be an integer in [1, {max_workers()}] ({WORKERS_PER_CORE} per usable core), got {bad!r}")
    assert not (tmp_path / "out").exists()
