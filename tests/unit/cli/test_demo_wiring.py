"""`semgpbd demo wiring` end to end (small), and a SIGKILL'd demo leaves a usable journal."""

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from semgpbd.cli import main


def test_small_wiring_demo(tmp_path, capsys):
    code = main(["demo", "wiring", "--subjects", "1", "--repetitions", "2", "--study-repetitions", "2",
                 "--workers", "1", "--out", str(tmp_path), "--json", "-q"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    for key in ("subjects", "repetitions", "programming_success_rate", "replay_success_rate",
                "displaced_success_rate", "feedback", "per_subject"):
        assert key in doc
    assert doc["programming_success_rate"] == 1.0
    assert doc["replay_success_rate"] == 1.0 and doc["displaced_success_rate"] == 1.0
    ab = doc["ablation_low_compliance_displaced"]
    assert ab["replays"] == 1 and ab["success_rate"] == 0.0
    for cond in ("with", "without"):
        f = doc["feedback"][cond]
        assert set(f) >= {"failure_rate", "T_P1", "T_P2", "T_G", "T_C", "cumulative_cc_pct"}
    assert doc["feedback"]["with"]["failure_rate"] <= doc["feedback"]["without"]["failure_rate"]
    assert (tmp_path / "summary.json").exists()
    journals = sorted(p.name for p in (tmp_path / "subjects" / "s00").glob("*.journal"))
    assert journals == ["ablation-low.journal", "replay1.journal", "replay2.journal", "teach.journal"]
    assert all(os.path.exists(p) for p in doc["figures"].values()) and doc["figures"]


def _rows(path):
    try:
        db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            return db.execute("SELECT COUNT(*) FROM robot").fetchone()[0]
        finally:
            db.close()
    except sqlite3.Error:
        return 0


def test_sigkilled_demo_leaves_a_journal_that_report_opens(tmp_path):
    out = tmp_path / "demo"
    proc = subprocess.Popen([sys.executable, "-m", "semgpbd.cli", "demo", "wiring", "--subjects", "1",
                             "--repetitions", "2", "--workers", "1", "--out", str(out), "-q"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    journal = out / "subjects" / "s00" / "teach.journal"
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and _rows(journal) < 2000:  # ~8 s of teaching recorded
            time.sleep(0.2)
        assert _rows(journal) >= 2000, "the demo did not get far enough to be killed mid-teach"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    from semgpbd.storage.journal import JournalReader

    with JournalReader(journal) as r:
        robot = r.robot()
        assert len(robot["t"]) >= 2000
        assert r.events()  # FSM/phase events survived too
    code = main(["report", str(journal), "--out", str(tmp_path / "fig"), "-q"])
    assert code == 0
    assert (tmp_path / "fig" / "trajectories_xy.png").exists()
