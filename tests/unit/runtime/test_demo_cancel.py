"""Issue 12 item 6: Ctrl-C (SIGINT) or SIGTERM to the wiring demo's main process cancels the
subjects that have not started and exits within 2 s; no subject starts after the signal, and
the interrupted subjects' journals say so.

A subprocess run with 2 workers and 5 subjects: it takes ~30 s on a loaded 2-core machine (two
spawned workers import the simulator and calibrate before teaching), which is why only Ctrl-C
is run here; SIGTERM takes the same path (runtime.signals raises Terminated for both) and the
replay HIL test sends it for real."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from semgpbd.storage.journal import JournalReader


def _started(subjects_dir):
    return sorted(p.name for p in subjects_dir.iterdir()) if subjects_dir.is_dir() else []


def _robot_rows(path):
    import sqlite3

    try:
        db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            return db.execute("SELECT COUNT(*) FROM robot").fetchone()[0]
        finally:
            db.close()
    except sqlite3.Error:
        return 0


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130)])
def test_a_signal_to_the_demo_cancels_queued_subjects_and_exits_within_2_s(tmp_path, sig, code):
    out = tmp_path / "demo"
    subj = out / "subjects"
    proc = subprocess.Popen([sys.executable, "-m", "semgpbd.cli", "demo", "wiring", "--subjects", "5",
                             "--repetitions", "2", "--study-repetitions", "1", "--workers", "2",
                             "--out", str(out), "-q"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 180
        # both workers are teaching (their teach journals have robot rows)
        while time.monotonic() < deadline and proc.poll() is None and \
                sum(_robot_rows(subj / s / "teach.journal") > 0 for s in _started(subj)) < 2:
            time.sleep(0.1)
        assert proc.poll() is None, proc.stderr.read()
        started_before = _started(subj)
        assert len(started_before) == 2, started_before
        t_sig = time.monotonic()
        os.kill(proc.pid, sig)               # the main process only, as `kill` or systemd do
        rc = proc.wait(timeout=30)
        took = time.monotonic() - t_sig
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = proc.stderr.read()
    assert rc == code, err
    assert took < 2.0, f"exit took {took:.2f} s"
    assert "Traceback" not in err and signal.Signals(sig).name in err
    time.sleep(0.5)                           # nothing started after the signal, even late
    assert _started(subj) == started_before
    for s in started_before:
        with JournalReader(subj / s / "teach.journal") as r:
            # the running subjects were stopped by the main process's SIGTERM and closed their journals
            assert r.end["text"] == "interrupted by signal SIGTERM", r.end
    assert not (out / "summary.json").exists()
