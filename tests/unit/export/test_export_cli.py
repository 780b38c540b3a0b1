"""`semgpbd export`: default output beside the journal, no overwrite without --force, usage
errors exit 2 before any work, a missing optional package names the extra, and a failing
writer leaves neither the output nor a temporary file behind."""

from __future__ import annotations

import shutil
import sys

import pytest

from semgpbd.cli import main


@pytest.fixture
def jdir(journals, tmp_path):
    d = tmp_path / "s"
    d.mkdir()
    shutil.copy(journals["teach"], d / "p.teach.journal")
    shutil.copy(journals["replay"], d / "p.replay.journal")
    return d


def test_default_output_beside_the_journal_and_no_overwrite(jdir, capsys):
    j = str(jdir / "p.teach.journal")
    assert main(["export", j, "--to", "csv", "-q"]) == 0
    assert (jdir / "p.teach.csv.d" / "emg_raw.csv").is_file()
    before = (jdir / "p.teach.csv.d" / "emg_raw.csv").stat().st_mtime_ns
    capsys.readouterr()
    assert main(["export", j, "--to", "csv"]) == 2
    err = capsys.readouterr().err
    assert "already exists" in err and "--force" in err and err.count("\n") == 1
    assert (jdir / "p.teach.csv.d" / "emg_raw.csv").stat().st_mtime_ns == before
    assert main(["export", j, "--to", "csv", "--force", "-q"]) == 0
    assert sorted(p.name for p in jdir.iterdir()) == ["p.replay.journal", "p.teach.csv.d", "p.teach.journal"]


def test_two_journals_to_mcap_with_json(jdir, capsys):
    import json

    assert main(["export", str(jdir / "p.teach.journal"), str(jdir / "p.replay.journal"), "--to", "mcap",
                 "--json", "-q"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [d["kind"] for d in doc["exports"]] == ["teach", "replay"]
    assert (jdir / "p.teach.mcap").is_file() and (jdir / "p.replay.mcap").is_file()


@pytest.mark.parametrize("argv, needle", [
    (["--to", "xdf"], "not an export format"),
    (["--to", "rosbag2", "--storage", "db3"], "not a rosbag2 storage"),
    (["SECOND", "--to", "mcap", "--out", "X.mcap"], "one output but 2 journals"),
])
def test_usage_errors_exit_2_and_write_nothing(jdir, capsys, argv, needle):
    j = str(jdir / "p.teach.journal")
    argv = [a if a != "SECOND" else str(jdir / "p.replay.journal") for a in argv]
    argv = [a if a != "X.mcap" else str(jdir / "x.mcap") for a in argv]
    assert main(["export", j, *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1
    assert sorted(p.name for p in jdir.iterdir()) == ["p.replay.journal", "p.teach.journal"]


def test_not_a_journal_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "x.journal"
    bad.write_bytes(b"not sqlite at all" * 10)
    assert main(["export", str(bad), "--to", "mcap"]) == 2
    err = capsys.readouterr().err
    assert "x.journal" in err and "Traceback" not in err and err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.journal"]


@pytest.mark.parametrize("fmt, module", [("edf", "edfio"), ("mcap", "foxglove"), ("rosbag2", "rosbags.rosbag2")])
def test_a_missing_optional_package_names_the_extra(jdir, capsys, monkeypatch, fmt, module):
    monkeypatch.setitem(sys.modules, module, None)   # import fails as if not installed
    assert main(["export", str(jdir / "p.teach.journal"), "--to", fmt]) == 2
    err = capsys.readouterr().err
    assert "pip install 'semgpbd[export]'" in err and err.count("\n") == 1
    assert sorted(p.name for p in jdir.iterdir()) == ["p.replay.journal", "p.teach.journal"]


def test_a_writer_that_fails_midway_leaves_nothing(jdir, monkeypatch):
    import semgpbd.export.csv as csvmod

    def boom(tl, out):
        (out / "emg_raw.csv").write_text("partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(csvmod, "write_csv", boom)
    assert main(["export", str(jdir / "p.teach.journal"), "--to", "csv", "-q"]) == 1
    assert sorted(p.name for p in jdir.iterdir()) == ["p.replay.journal", "p.teach.journal"]


def test_a_missing_second_journal_is_refused_before_the_first_is_exported(jdir, capsys):
    assert main(["export", str(jdir / "p.teach.journal"), str(jdir / "gone.journal"), "--to", "csv"]) == 2
    err = capsys.readouterr().err
    assert "gone.journal does not exist" in err and err.count("\n") == 1
    assert sorted(p.name for p in jdir.iterdir()) == ["p.replay.journal", "p.teach.journal"]


def test_a_second_file_that_is_no_journal_is_refused_before_the_first_is_exported(jdir, capsys):
    bad = jdir / "bad.journal"
    bad.write_bytes(b"\0" * 300)
    assert main(["export", str(jdir / "p.teach.journal"), str(bad), "--to", "csv"]) == 2
    err = capsys.readouterr().err
    assert "bad.journal" in err and err.count("\n") == 1
    assert sorted(p.name for p in jdir.iterdir()) == ["bad.journal", "p.replay.journal", "p.teach.journal"]
