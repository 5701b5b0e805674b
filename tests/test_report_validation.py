"""``report`` on odd run folders. Every folder is checked (metrics.json against the
schema, log.csv's columns and plotted values) before anything is written: a bad one gives one
line naming the folder, the file, the field and what is allowed, exit 2 from the CLI, and an
empty output folder.

Run folders are small and real in form (tests/report_runs.py)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from ucat_twin.app.cli import EXIT_BAD_INPUT, main
from ucat_twin.core.errors import ConfigError
from ucat_twin.report import make_report
from ucat_twin.report import findings as fnd
from ucat_twin.report.schema import PLOTTED_COLUMNS, VALUE_MAX
from ucat_twin.sim.runlog import COLUMNS

from report_runs import run_folder as _run_folder


@pytest.fixture
def good(tmp_path) -> Path:
    return _run_folder(tmp_path / "runs", "nominal_pid")


def _bad_metrics(root: Path, edit) -> Path:
    folder = _run_folder(root / "runs", "fr_pid")
    m = json.loads((folder / "metrics.json").read_text())
    edit(m)
    (folder / "metrics.json").write_text(json.dumps(m))
    return folder


def _set(path: str, value):
    def edit(m):
        keys = path.split(".")
        d = m
        for k in keys[:-1]:
            d = d[int(k)] if isinstance(d, list) else d[k]
        if value is _DELETE:
            del d[keys[-1]]
        else:
            d[keys[-1]] = value
    return edit


_DELETE = object()

METRICS_CASES = [  # (edit, field named in the message)
    (_set("faults", "FR"), "faults: got 'FR' (string)"),
    (_set("faults", ["FR"]), "faults[0]: got 'FR'"),
    (_set("faults.0.fin", "XX"), "faults[0].fin: got 'XX' (string); allowed: one of FR, RR, RL, FL"),
    (_set("faults.0.time", "1.0"), "faults[0].time: got '1.0' (string)"),
    (_set("faults.0.effectiveness", 1.5), "faults[0].effectiveness: got 1.5"),
    (_set("complete", "yes"), "complete: got 'yes' (string); allowed: true or false"),
    (_set("complete", 1), "complete: got 1 (number)"),
    (_set("rms", [0.1, 0.2]), "rms: got [0.1, 0.2] (list)"),
    (_set("rms.x", "0.1"), "rms.x: got '0.1' (string)"),
    (_set("rms.psi", _DELETE), "rms.psi: missing"),
    (_set("rms_position", 1e308), "rms_position: got 1e+308 (number); allowed: a number in [0, 1e+10]"),
    (_set("rms_position", -0.1), "rms_position: got -0.1"),
    (_set("scenario", 3), "scenario: got 3 (number); allowed: a non-empty string"),
    (_set("controller", None), "controller: got None (null)"),
    (_set("duration_s", None), "duration_s: got None (null)"),
    (_set("duration_requested_s", _DELETE), "duration_requested_s: missing"),
    (_set("saturation_fraction", 2.0), "saturation_fraction: got 2.0"),
    (_set("detected", {"FR": "soon"}), "detected.FR: got 'soon' (string)"),
    (_set("detected", {"XX": 1.0}), "detected key 'XX'"),
    (_set("error_time_s", "late"), "error_time_s: got 'late' (string)"),
]


def _assert_refused(run_dirs, out: Path, *fragments: str) -> str:
    with pytest.raises(ConfigError) as info:
        make_report(run_dirs, out)
    msg = str(info.value)
    assert "\n" not in msg and len(msg) < 400, msg
    for frag in fragments:
        assert frag in msg, msg
    assert not out.exists() or not any(out.iterdir()), "something was written"
    return msg


@pytest.mark.parametrize("edit, field", METRICS_CASES, ids=[c[1].split(":")[0] for c in METRICS_CASES])
def test_metrics_with_a_wrong_type_or_range_is_refused_before_anything_is_written(tmp_path, good, edit, field):
    bad = _bad_metrics(tmp_path, edit)
    _assert_refused([good, bad], tmp_path / "out", f"run folder {str(bad)!r}: metrics.json: {field}", "allowed")


LOG_CASES = [  # (column, row, value written into log.csv)
    ("x", 5, "1e308"),
    ("A_cmd_FR", 7, "nan"),
    ("psi_d", 0, "inf"),
    ("phi_real_RL", 39, "-inf"),
    ("t", 3, "nan"),
    ("y", 12, "2e10"),
]


def _edit_log(folder: Path, column: str, row: int, value: str) -> None:
    lines = (folder / "log.csv").read_text().splitlines()
    cells = lines[1 + row].split(",")
    cells[COLUMNS.index(column)] = value
    lines[1 + row] = ",".join(cells)
    (folder / "log.csv").write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("column, row, value", LOG_CASES)
def test_a_non_finite_or_huge_plotted_value_is_refused(tmp_path, good, column, row, value):
    bad = _run_folder(tmp_path / "runs", "rl_smc", "smc")
    _edit_log(bad, column, row, value)
    _assert_refused([good, bad], tmp_path / "out",
                    f"run folder {str(bad)!r}: log.csv: column {column!r}: got {float(value)!r} in data row {row + 1}",
                    f"allowed: finite numbers within +-{VALUE_MAX:g}")


def test_log_column_missing_unknown_or_not_numbers_is_refused(tmp_path, good):
    bad = _run_folder(tmp_path / "runs", "rl_smc", "smc")
    text = (bad / "log.csv").read_text()
    i = COLUMNS.index("psi")
    rows = [line.split(",") for line in text.splitlines()]
    (bad / "log.csv").write_text("\n".join(",".join(r[:i] + r[i + 1:]) for r in rows) + "\n")
    _assert_refused([good, bad], tmp_path / "out", f"{str(bad)!r}: log.csv: column 'psi' missing;", "allowed: the")
    (bad / "log.csv").write_text(text.replace("psi_d", "heading_d", 1))
    _assert_refused([good, bad], tmp_path / "out", "log.csv: column 'psi_d' missing")
    (bad / "log.csv").write_text(text + "1,2,3\n")
    _assert_refused([good, bad], tmp_path / "out", "log.csv: not a table of numbers (", "allowed: one row of")
    lines = text.splitlines()
    cells = lines[3].split(",")
    cells[4] = "abc"
    lines[3] = ",".join(cells)
    (bad / "log.csv").write_text("\n".join(lines) + "\n")
    _assert_refused([good, bad], tmp_path / "out", "log.csv: not a table of numbers (", "'abc'")


def test_a_diverged_runs_last_row_may_be_non_finite_but_no_other_row(tmp_path, good):
    """The loop logs the tick where the simulation diverged (NaN/inf state): the report draws
    such a run; a NaN anywhere else, or in the last row of a complete run, is refused."""
    stopped = _run_folder(tmp_path / "runs", "rl_pid", stopped=True)
    assert json.loads((stopped / "metrics.json").read_text())["complete"] is False
    out = tmp_path / "ok"
    written = make_report([good, stopped], out)
    assert (out / "fig6_paths_pid.png") in written and not list(out.glob(".*tmp*"))
    _edit_log(stopped, "x", 38, "nan")
    _assert_refused([good, stopped], tmp_path / "out", "column 'x': got nan in data row 39")
    complete = _run_folder(tmp_path / "runs", "fl_pid")
    _edit_log(complete, "x", 39, "nan")
    _assert_refused([good, complete], tmp_path / "out2", "column 'x': got nan in data row 40")


def test_unreadable_metrics_json_is_one_line(tmp_path, good):
    bad = _run_folder(tmp_path / "runs", "rl_smc", "smc")
    for text in ("{not json", "[" * 100_000, "[1, 2]"):
        (bad / "metrics.json").write_text(text)
        _assert_refused([good, bad], tmp_path / "out", f"run folder {str(bad)!r}: metrics.json")


def test_plotted_columns_are_log_columns():
    assert set(PLOTTED_COLUMNS) <= set(COLUMNS)
    assert {"x", "y", "z", "psi", "x_d", "psi_d", "A_cmd_FL", "phi_real_FR"} <= set(PLOTTED_COLUMNS)


def test_cli_report_on_a_bad_folder_exits_2_with_one_line_and_writes_nothing(tmp_path, good, capsys):
    bad = _bad_metrics(tmp_path, _set("faults", "FR"))
    out = tmp_path / "out"
    assert main(["report", str(good), str(bad), "--out", str(out)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: run folder ") and "metrics.json: faults:" in err, err
    assert not out.exists(), "the output folder was made before the input was checked"
    bad2 = _run_folder(tmp_path / "runs2", "fr_smc", "smc")
    _edit_log(bad2, "z", 2, "1e308")
    assert main(["report", str(good), str(bad2), "--out", str(out)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "log.csv: column 'z': got 1e+308" in err, err
    assert not out.exists(), "the output folder was made before the input was checked"


def test_findings_check_the_fields_they_read():
    m = {"complete": True, "rms": {"x": 0.1, "y": 0.1, "z": 0.1, "psi": 0.1}, "rms_position": math.sqrt(0.03),
         "duration_s": 110.0, "duration_requested_s": 110.0}
    assert fnd.findings_from_metrics({"nominal_pid": m})[0]["holds"] is None  # nominal_smc not run
    with pytest.raises(ConfigError, match=r"metrics of 'nominal_pid': rms.x: got '0.1' \(string\)"):
        fnd.findings_from_metrics({"nominal_pid": {**m, "rms": {**m["rms"], "x": "0.1"}}})
    with pytest.raises(ConfigError, match=r"metrics of 'fr_smc': complete: missing"):
        fnd.findings_from_metrics({"fr_smc": {k: v for k, v in m.items() if k != "complete"}})
    # the command fields the claims read: optional, but numbers where present
    tv = {"zero_direction": {"FR": 1.0, "RR": "fast"}, "amplitude": {}}
    with pytest.raises(ConfigError, match=r"metrics of 'rr_pid': command_tv_per_s: got"):
        fnd.findings_from_metrics({"rr_pid": {**m, "command_tv_per_s": tv}})
    with pytest.raises(ConfigError, match=r"zero_direction_near_pi_fraction: got \[0.5\]"):
        fnd.findings_from_metrics({"fl_pid": {**m, "zero_direction_near_pi_fraction": [0.5]}})


def test_two_other_runs_drawn_into_one_file_are_refused(tmp_path):
    a = _run_folder(tmp_path / "runs", "my run")
    b = _run_folder(tmp_path / "runs", "my_run")
    _assert_refused([a, b], tmp_path / "out", "would be drawn into 'run_my_run.png'")
