"""The documentation: the site builds offline with warnings as errors, every number a page or the
README quotes comes from a generated file (docs/hooks.py's rule, tested here on fake pages too),
the README keeps CI's test command and its Python example runs, the words of the repository
speak of the project only, and ``bench --markdown`` writes the benchmark page's file."""
from __future__ import annotations

import importlib.util
import io
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
TEST_COMMAND = "MUJOCO_GL=egl .venv/bin/python -m pytest -q -n auto --dist loadfile --no-loadscope-reorder"


def _hooks():
    spec = importlib.util.spec_from_file_location("ucat_docs_hooks", ROOT / "docs" / "hooks.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


HOOKS = _hooks()


def _pages() -> list[Path]:
    return sorted((ROOT / "docs").rglob("*.md")) + [README]


# ------------------------------------------------------------------------------ the site

def test_the_site_builds_offline_with_warnings_as_errors(tmp_path):
    pytest.importorskip("mkdocs", reason="the docs extra is not installed (pip install -e '.[docs]')")
    pytest.importorskip("material")
    pytest.importorskip("mkdocstrings")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1", "DISABLE_MKDOCS_2_WARNING": "true"}
    p = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file",
                        str(ROOT / "mkdocs.yml"), "--site-dir", str(tmp_path / "site")],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    site = tmp_path / "site"
    scen = (site / "scenarios" / "index.html").read_text()
    # the scenario format is generated from the loader's own field definitions
    assert "control_period" in scen and "net_buoyancy" in scen and "lookahead_distance" in scen
    # every command's options come from the CLI's own parser
    assert "usage: ucat-twin campaign" in (site / "getting-started" / "index.html").read_text()
    # the API reference is rendered from the docstrings, the figures of renders/ are published
    assert "load_scenario" in (site / "api" / "sim" / "index.html").read_text()
    assert (site / "renders" / "fig10_rms.png").is_file()
    # the benchmark page includes bench --markdown's file, machine line and all
    bench = (site / "benchmark" / "index.html").read_text()
    assert "Machine:" in bench and "physics floor" in bench
    # no page of the built site loads anything from the network (fonts, scripts, styles)
    for page in site.rglob("*.html"):
        text = page.read_text()
        assert "fonts.googleapis" not in text and "fonts.gstatic" not in text, page
        assert not re.search(r"<(?:script|link)[^>]+(?:src|href)=\"https?://", text), page


# ------------------------------------------------------------------------------ number provenance

def test_the_checker_fails_a_page_with_a_hand_typed_number():
    generated = HOOKS.numbers_in("| nominal_pid | 0.151 | 0.026 |\n1,000 laps, 1e-09 m")
    page = ("# Results\n\nNominal PID: 0.151 m (Eq. 42, Table 4, Figs. 6-11).\n\n"
            "Nominal SMC: 0.1463 m and a 12.5x speed-up.\n")
    assert HOOKS.unsourced_numbers(page, generated, ()) == ["0.1463", "12.5"]
    # the same numbers in the generated file are found however they are written
    assert HOOKS.unsourced_numbers("1,000 laps; 1e-9 m; 0.026 rad", generated, ()) == []
    # a rounded quote of a generated number is still a hand-typed number
    assert HOOKS.unsourced_numbers("about 0.15 m", generated, ()) == ["0.15"]


def test_the_checker_exempts_only_what_its_rule_names():
    page = ("## 2. Install\n\n1. run `ucat-twin campaign current --samples 8` first\n"
            "```bash\nucat-twin run fr_smc --duration 12.5\n```\n"
            "Eqs. 35-39 and Table 2 of Remmas et al. (Ocean Engineering 285, 2023); Python 3.11+.\n"
            "Four fins, the paper's 1..4; [the figure](renders/fig6_paths_pid.png); <!-- 77.7 -->\n"
            '--8<-- "renders/rms_table.md"\n')
    assert HOOKS.quoted_numbers(page) == ["2023", "1"]
    assert HOOKS.unsourced_numbers(page, set(), ()) == []
    # a code parameter (core.params) may be quoted to the digits written, not a made-up one
    assert HOOKS.unsourced_numbers("omega_x = 0.06 rad/s, timestep 0.002 s, look-ahead 0.561 m", set(),
                                   (0.06, 0.002, 0.56)) == ["0.561"]
    # numbers inside prose words, paths and versions of names are not numbers of the text
    assert HOOKS.quoted_numbers("H.264, x264, mp4, fig10_rms.png, k_docs, 3D") == []


@pytest.mark.parametrize("page", _pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_pages_quote_only_numbers_that_a_generated_file_holds(page):
    bad = HOOKS.unsourced_numbers(page.read_text())
    assert not bad, (f"{page.relative_to(ROOT)} quotes {sorted(set(bad))}, which no renders/ file and no "
                     "core.params value holds: include the generated file instead of typing its numbers")


def test_a_number_counts_only_from_the_generated_files_the_page_draws_on():
    table = (ROOT / "renders" / "rms_table.md").read_text()
    line = next(row for row in table.splitlines() if row.startswith("| nominal_pid"))
    value = next(v for v in HOOKS.quoted_numbers(line) if "." in v)  # the run's first RMS
    assert HOOKS.unsourced_numbers(f"A value of {value} (renders/rms_table.md).") == []
    assert HOOKS.unsourced_numbers(f"A value of {value}.") == [value]
    # a folder stands for its files; a path outside renders/ is no source
    assert HOOKS.sources_of("see renders/campaigns/") and not HOOKS.sources_of("see tests/data/")
    assert len(HOOKS.generated_numbers("renders/")) > 100, "renders/ has lost its generated tables"


# ------------------------------------------------------------------------------ the README

def test_readme_is_a_front_page_that_keeps_cis_test_command():
    lines = README.read_text().splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines; at most 200"
    assert TEST_COMMAND in lines, "the README must show the test command exactly"
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert TEST_COMMAND in ci, ".ci/run must run the README's test command"
    for link in re.findall(r"\]\(((?:docs|renders)/[^)#]+)", README.read_text()):
        assert (ROOT / link).exists(), f"README links to {link}, which does not exist"


def test_readmes_python_example_runs(tmp_path):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    assert len(blocks) == 1, "the README has one Python example"
    code = blocks[0]
    assert len(code.strip().splitlines()) <= 12
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    first = p.stdout.split()
    assert first[0] == "True" and 0.0 < float(first[1]) < 5.0, p.stdout


# ------------------------------------------------------------------------------ words

ISSUE_WORDS = re.compile(r"\bissue" + r" [0-9]", re.I)
OUTSIDE_NOTES = re.compile(r"\.\./" + r"shared|\bshared/[\w.-]+\.md|/" + r"work/|the " + r"lead\b|"
                           r"\b(?:paper|fidelity)[ _]" + r"notes\b|ucat_" + r"parameters\.md", re.I)


def _words_problems(text: str) -> list[str]:
    return [m.group(0) for m in (*ISSUE_WORDS.finditer(text), *OUTSIDE_NOTES.finditer(text))]


def test_the_words_check_catches_what_it_is_for():
    # (the fake's words are split across literals so that this file passes its own check)
    fake = ("Compiled kernels (iss" "ue 10): see ../sha" "red/paper_no" "tes.md and sha" "red/fidelity_no" "tes.md; "
            "the le" "ad unifies them at merge.")
    assert _words_problems(fake) == ["iss" "ue 1", "../sha" "red", "paper_no" "tes", "sha" "red/fidelity_no" "tes.md",
                                     "the le" "ad"]
    assert len(_words_problems("as the fidel" "ity notes say; see paper_" "notes.md")) == 2
    assert _words_problems("a shared machine; the leading blocks; tissue" " 3") == []


def test_code_tests_and_docs_speak_of_the_project_only():
    bad = []
    files = [*(ROOT / "ucat_twin").rglob("*.py"), *(ROOT / "tests").rglob("*.py"), *(ROOT / "docs").rglob("*"),
             README, ROOT / "mkdocs.yml"]
    for f in files:
        if f.is_file() and f.suffix in (".py", ".md", ".yml", ".toml"):
            bad += [f"{f.relative_to(ROOT)}: {w!r}" for w in _words_problems(f.read_text())]
    assert not bad, bad


# ------------------------------------------------------------------------------ bench --markdown

def test_bench_markdown_holds_the_command_the_machine_and_the_output():
    from ucat_twin.app import bench

    sink = io.StringIO()
    tee = bench.Tee(sink)
    print("machine: a CPU; 2 cores", file=tee)
    print("1. physics floor   : 123 mj_step/s", file=tee)
    assert sink.getvalue() == tee.getvalue()
    md = bench.markdown(tee.getvalue(), "ucat-twin bench --quick --markdown renders/bench.md")
    assert "**Machine:** a CPU; 2 cores." in md
    assert "`ucat-twin bench --quick --markdown renders/bench.md`" in md
    assert "```text\nmachine: a CPU; 2 cores\n1. physics floor   : 123 mj_step/s\n```" in md


@pytest.mark.parametrize("bad", ["bench.txt", ".md"])
def test_bench_markdown_refuses_a_bad_file_in_one_line(tmp_path, bad):
    p = subprocess.run([sys.executable, "-m", "ucat_twin", "bench", "--quick", "--markdown", bad], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stdout + p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "--markdown" in p.stderr and "Traceback" not in p.stderr
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------------ identify --markdown

def test_identify_writes_its_tables_as_markdown(tmp_path):
    from ucat_twin.app import identify

    md = identify.rig_markdown(["derived"], amplitudes=(0.8,))
    assert "**`derived`**" in md and "| 0.8 |" in md and "surge" in md and "stable" in md
    curves = {"derived": {"inflow": [0.0, 0.2], "amplitudes": [0.8], "force": {0.8: [4.35, 3.76]},
                          "eq32": {0.8: 4.39}}}
    checks = [{"set": "derived", "fin_force_N": 2.887, "amplitude_rad": 0.642, "reference_drag_speed": 0.299,
               "hull_drag_speed": 0.622, "hull_x_uu": 12.9, "rig_balance_speed": 0.399}]
    md = identify.thrust_inflow_markdown(curves, checks)
    assert "| 0.8 | 4.390 | 4.350 | 3.760 |" in md and "| `derived` | 2.887 | 0.642 | 0.299 | 0.622 | 0.399 |" in md
    p = subprocess.run([sys.executable, "-m", "ucat_twin.app.identify", "--markdown", "x.md"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "--markdown" in p.stderr and list(tmp_path.iterdir()) == []


def _first_claims_table(text: str) -> list[str]:
    lines = text.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("| claim |"))
    out = []
    for line in lines[i:]:
        if not line.startswith("|"):
            break
        out.append(line)
    return out


def test_readmes_results_table_is_the_generated_readings_table():
    """The README's table of verdicts is renders/readings.md's (written by `ucat-twin readings`),
    row for row: a re-run that changes a verdict cannot leave the front page behind."""
    generated = _first_claims_table((ROOT / "renders" / "readings.md").read_text())
    assert _first_claims_table(README.read_text()) == generated
