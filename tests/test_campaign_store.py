"""The campaign store: one campaign, one design, never mixed; damaged stores and full disks in one
line; a lock against a second writer; one file when the campaign is done.

Rows are made in-process (run_samples on 0.5 s runs) so that most cases need no cluster.
"""
from __future__ import annotations

import errno
import json
import os
import shutil
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from ucat_twin.app.cli import main
from ucat_twin.campaign.runner import code_version, run_samples
from ucat_twin.campaign.spec import load_campaign
from ucat_twin.campaign.store import DB_FILE, Store, StoreError
from ucat_twin.core.errors import OutputError
from ucat_twin.sim.scenario import SCENARIO_DIR

REPO = Path(__file__).resolve().parents[1]
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0


def _setup(tmp_path: Path, seeds=(1, 2)) -> tuple[Path, Path]:
    """A base scenario file of its own and a campaign over it (seeds), 0.5 s runs."""
    base = tmp_path / "b.toml"
    base.write_text(f'name = "b"\nbase = "{(SCENARIO_DIR / "nominal_smc.toml").as_posix()}"\nduration = 0.5\n')
    camp = tmp_path / "c.toml"
    camp.write_text(textwrap.dedent(f"""
        name = "store_case"
        base = ["b.toml"]
        [axes.seed]
        values = {list(seeds)}
        """))
    return base, camp


def _fill(camp_path: Path, out: Path) -> None:
    """The campaign's store with every sample done, run in this process."""
    camp = load_campaign(camp_path)
    tasks = camp.tasks()
    st = Store.open(out, camp)
    try:
        st.write(tasks, run_samples(tasks), camp.file_hash)
    finally:
        st.close()


def _files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir()) if folder.exists() else []


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture(scope="module")
def filled(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("filled")
    base, camp = _setup(tmp)
    _fill(camp, tmp / "out")
    return tmp, base, camp, tmp / "out"


def _copy(filled, tmp_path: Path) -> tuple[Path, Path, Path]:
    src, _, _, out = filled
    for name in ("b.toml", "c.toml"):
        shutil.copy(src / name, tmp_path / name)
    shutil.copytree(out, tmp_path / "out")
    return tmp_path / "b.toml", tmp_path / "c.toml", tmp_path / "out"


def test_a_changed_base_scenario_is_another_design_and_is_refused(filled, tmp_path, capsys):
    base, camp, out = _copy(filled, tmp_path)
    before = (out / DB_FILE).read_bytes()
    base.write_text(base.read_text() + "[water]\nnet_buoyancy = 0.01\n")
    assert main(["campaign", str(camp), "--out", str(out)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "holds another design of campaign 'store_case'" in line and "changed base scenarios" in line
    assert (out / DB_FILE).read_bytes() == before and _files(out) == [DB_FILE]


def test_a_store_without_its_identity_adopts_nothing(filled, tmp_path, capsys):
    _, camp, out = _copy(filled, tmp_path)
    with sqlite3.connect(out / DB_FILE) as c:
        c.execute("DELETE FROM meta")
    c.close()
    before = (out / DB_FILE).read_bytes()
    assert main(["campaign", str(camp), "--out", str(out)]) == 2
    assert "the store's identity is missing" in _one_line(capsys.readouterr().err)
    assert main(["report", str(out)]) == 2
    assert "the store's identity is missing" in _one_line(capsys.readouterr().err)
    assert (out / DB_FILE).read_bytes() == before and _files(out) == [DB_FILE]


def test_a_comment_in_the_campaign_file_keeps_its_store(filled, tmp_path, capsys):
    _, camp, out = _copy(filled, tmp_path)
    camp.write_text("# the same campaign, commented\n" + camp.read_text().replace("= [", "=  ["))
    assert main(["campaign", str(camp), "--out", str(out)]) == 0  # nothing left to run: no cluster
    assert "nothing left to run" in capsys.readouterr().out


def test_a_second_writer_is_refused_while_the_first_holds_the_lock(filled, tmp_path):
    _, camp_path, out = _copy(filled, tmp_path)
    camp = load_campaign(camp_path)
    first = Store.open(out, camp)
    try:
        with pytest.raises(StoreError, match="in use by another campaign run"):
            Store.open(out, camp)
        # (and from another process, as a second `ucat-twin campaign` would be)
        code = ("import sys; from ucat_twin.campaign.spec import load_campaign; from ucat_twin.campaign.store "
                f"import Store\ntry:\n  Store.open({str(out)!r}, load_campaign({str(camp_path)!r}))\n"
                "except Exception as e:\n  print(e); sys.exit(3)")
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
        assert p.returncode == 3 and "in use by another campaign run" in p.stdout
    finally:
        first.close()
    Store.open(out, camp).close()  # released


def test_a_finished_store_is_one_file_and_knows_its_resolved_design(filled):
    tmp, _, camp_path, out = filled
    assert _files(out) == [DB_FILE]  # no -wal, no -shm, no -journal
    st = Store.read(out)
    try:
        meta = st.meta()
        rows = st.rows()
    finally:
        st.close()
    camp = load_campaign(camp_path)
    assert meta["design_hash"] == camp.design_hash and meta["file_hash"] == camp.file_hash
    assert Path(meta["source"]).is_absolute() and Path(meta["source"]) == camp_path.resolve()
    design = json.loads(meta["design_json"])
    assert design["bases"]["b"] == camp.bases[0].to_dict() and design["axes"][0]["values"] == [1, 2]
    assert sorted(json.loads(r["scenario_json"])["seed"] for r in rows) == [1, 2]


def test_report_works_from_another_folder_with_a_relative_campaign_path(filled, tmp_path, monkeypatch, capsys):
    src, _, _, _ = filled
    work = tmp_path / "w"
    work.mkdir()
    for name in ("b.toml", "c.toml"):
        shutil.copy(src / name, work / name)
    monkeypatch.chdir(work)
    _fill(Path("c.toml"), Path("out"))  # the campaign named by a relative path
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["report", str(work / "out"), "--out", "rep"]) == 0, capsys.readouterr().err
    assert (elsewhere / "rep" / "summary.md").is_file()


def _damage(out: Path, how: str) -> None:
    db = out / DB_FILE
    if how == "zero_bytes":
        db.write_bytes(b"")
    elif how == "truncated":
        db.write_bytes(db.read_bytes()[:3000])
    elif how == "garbage":
        db.write_bytes(b"not a database at all" * 100)
    elif how == "corrupted_pages":
        raw = bytearray(db.read_bytes())
        raw[4096:8192] = b"\xff" * 4096
        db.write_bytes(bytes(raw))
    elif how == "no_samples_table":
        with sqlite3.connect(db) as c:
            c.execute("DROP TABLE samples")
        c.close()
    elif how == "bad_metrics_json":
        with sqlite3.connect(db) as c:
            c.execute("UPDATE samples SET metrics_json = '{not json' WHERE rowid = (SELECT MIN(rowid) FROM samples)")
        c.close()


@pytest.mark.parametrize("how, cause", [
    ("zero_bytes", "empty file (0 bytes)"),
    ("truncated", "damaged campaign store"),
    ("garbage", "not a SQLite database"),
    ("corrupted_pages", "damaged campaign store"),
    ("no_samples_table", "not a campaign store (no samples table)"),
    ("bad_metrics_json", "has invalid JSON"),
])
def test_a_damaged_store_is_one_line_exit_2_and_nothing_written(filled, tmp_path, capsys, how, cause):
    _, camp, out = _copy(filled, tmp_path)
    _damage(out, how)
    before = (out / DB_FILE).read_bytes()
    commands = [["report", str(out)], ["report", str(out), "--out", str(tmp_path / "rep")]]
    if how != "bad_metrics_json":  # (a resume reads only the done keys: a bad row's JSON is the report's)
        commands.insert(0, ["campaign", str(camp), "--out", str(out)])
    for argv in commands:
        assert main(argv) == 2, argv
        line = _one_line(capsys.readouterr().err)
        assert line.startswith(f"error: {out / DB_FILE}: ") and cause in line, line
        assert (out / DB_FILE).read_bytes() == before and _files(out) == [DB_FILE]
        assert not (tmp_path / "rep").exists()


@pytest.fixture
def mount_point(tmp_path):
    if not (IS_ROOT and shutil.which("mount")):
        pytest.skip("needs root and mount (a real tmpfs)")
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("mount -t tmpfs refused here")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_a_read_only_store_is_one_line_exit_2_for_a_run(filled, tmp_path, mount_point, capsys):
    _, camp, out = _copy(filled, tmp_path)
    shutil.copytree(out, mount_point / "out")
    subprocess.run(["mount", "-o", "remount,ro", str(mount_point)], check=True)
    assert main(["campaign", str(camp), "--out", str(mount_point / "out")]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "read-only campaign store" in line and str(mount_point / "out" / DB_FILE) in line


def test_a_full_disk_when_the_store_is_made_names_the_cause_and_leaves_no_store(filled, tmp_path, mount_point):
    _, camp_path, _ = _copy(filled, tmp_path)
    camp = load_campaign(camp_path)
    filler = mount_point / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT)
    try:  # fill the 256 KiB disk up to its last bytes
        while True:
            os.write(fd, b"\0" * 4096)
    except OSError as exc:
        assert exc.errno == errno.ENOSPC
    finally:
        os.close(fd)
    out = mount_point / "out"
    with pytest.raises(OutputError) as ex:
        Store.open(out, camp)
    msg = str(ex.value)
    assert msg.startswith(f"{out / DB_FILE}: cannot create the campaign store (")
    assert os.strerror(errno.ENOSPC) in msg and "rollback" not in msg
    assert _files(mount_point) == ["filler"]  # no store, no temporary, no folder made


def test_the_code_version_is_the_packages_own_inside_another_repository(tmp_path):
    import ucat_twin

    assert code_version().startswith(ucat_twin.__version__ + "+g")  # this checkout: its commit
    other = tmp_path / "someone_elses_repo"
    site = other / "venv" / "site-packages"
    shutil.copytree(REPO / "ucat_twin", site / "ucat_twin", ignore=shutil.ignore_patterns("__pycache__"))
    git = ["git", "-c", "user.email=a@b", "-c", "user.name=a"]
    subprocess.run(git + ["init", "-q", str(other)], check=True)
    subprocess.run(git + ["-C", str(other), "commit", "-q", "--allow-empty", "-m", "x"], check=True)
    code = "from ucat_twin.campaign.runner import code_version; print(code_version())"
    env = dict(os.environ, PYTHONPATH=str(site))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=other,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == ucat_twin.__version__
