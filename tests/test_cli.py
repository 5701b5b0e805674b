"""The command line: help on every command, error paths (one line, exit code 2, nothing written)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from ucat_twin.app.cli import EXIT_BAD_INPUT, build_parser, main

REPO = Path(__file__).resolve().parents[1]
COMMANDS = ["list", "run", "render", "view", "report", "bench"]


def _cli(*args, cwd=None, timeout=120):
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    return subprocess.run([sys.executable, "-m", "ucat_twin", *args], capture_output=True, text=True,
                          cwd=cwd or REPO, timeout=timeout, env=env)


@pytest.mark.parametrize("command", COMMANDS)
def test_help_has_an_example(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "example" in out and "ucat-twin" in out


def test_view_help_lists_the_keys(capsys):
    with pytest.raises(SystemExit):
        main(["view", "--help"])
    out = capsys.readouterr().out
    for key in ("1-4", "0 heals", "space"):
        assert key in out


def test_list_shows_the_paper_scenarios(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in ("nominal_pid", "nominal_smc", "fr_smc", "rl_pid"):
        assert name in out


def test_unknown_scenario_name_suggests(capsys, tmp_path):
    rc = main(["run", "nominal_smx", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT
    assert "nominal_smx" in err and "nominal_smc" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_bad_scenario_file_exit_2_no_traceback_nothing_written(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\nduration = -3.0\n[controller]\ntype = "smc"\n')
    out = tmp_path / "out"
    p = _cli("run", str(bad), "--out", str(out))
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert "duration" in p.stderr and "-3" in p.stderr
    assert not out.exists() or not any(out.rglob("*"))


def test_unwritable_output_folder_is_bad_input(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc = main(["run", "nominal_smc", "--duration", "0.1", "--out", str(blocker / "sub")])
    assert rc == EXIT_BAD_INPUT
    assert "--out" in capsys.readouterr().err


def test_bad_option_values_exit_2():
    for args in (["run", "nominal_smc", "--duration", "-1"], ["render", "nominal_smc", "--width", "33"],
                 ["render", "nominal_smc", "--fps", "0"], ["render", "nominal_smc", "--camera", "side"]):
        with pytest.raises(SystemExit) as exc:
            main(args)
        assert exc.value.code == EXIT_BAD_INPUT, args


def test_render_needs_a_scenario_or_all(capsys):
    assert main(["render"]) == EXIT_BAD_INPUT
    assert "--all" in capsys.readouterr().err


def test_report_rejects_a_folder_that_is_not_a_run(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == EXIT_BAD_INPUT
    assert "metrics.json" in capsys.readouterr().err


def test_run_writes_metrics_and_log(tmp_path, capsys):
    rc = main(["run", "nominal_smc", "--duration", "0.5", "--out", str(tmp_path)])
    assert rc == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith("nominal_smc: rms x")
    assert (tmp_path / "nominal_smc" / "metrics.json").is_file()
    assert (tmp_path / "nominal_smc" / "log.csv").is_file()
    # nothing else, in particular no leftover temporary file
    assert sorted(p.name for p in (tmp_path / "nominal_smc").iterdir()) == ["log.csv", "metrics.json"]


def test_parser_has_all_commands():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(COMMANDS) <= set(sub.choices)


def test_report_of_a_finished_run_writes_into_out(tmp_path, capsys):
    assert main(["run", "nominal_smc", "--duration", "0.5", "--out", str(tmp_path / "runs")]) == 0
    out = tmp_path / "figs"
    assert main(["report", str(tmp_path / "runs" / "nominal_smc"), "--out", str(out)]) == 0
    written = [line.removeprefix("wrote ") for line in capsys.readouterr().out.splitlines() if line.startswith("wrote ")]
    assert written and all(Path(w).parent == out and Path(w).is_file() for w in written)
