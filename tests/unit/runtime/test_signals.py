"""Issue 12 item 5: termination signals become runtime.signals.Terminated (cleanup runs, exit
128 + signal); shown in-process and on `semgpbd teach` (SIGHUP: the terminal went away)."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from semgpbd.runtime.signals import Terminated, exit_code_for, gripper_safe_on_interrupt, handle_termination
from semgpbd.storage.journal import JournalReader


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129), (signal.SIGINT, 130)])
def test_a_signal_raises_terminated_in_the_main_thread_and_the_handlers_come_back(sig, code):
    before = signal.getsignal(sig)
    cleaned = []
    with pytest.raises(Terminated) as ei:
        with handle_termination():
            try:
                os.kill(os.getpid(), sig)
                time.sleep(5)          # interrupted at once
            finally:
                cleaned.append(True)
    assert cleaned == [True]
    assert ei.value.exit_code == code == exit_code_for(ei.value)
    assert ei.value.name == signal.Signals(sig).name
    assert str(ei.value) == f"interrupted by signal {signal.Signals(sig).name}"
    assert isinstance(ei.value, KeyboardInterrupt) and not isinstance(ei.value, Exception)
    assert signal.getsignal(sig) is before


def test_a_second_signal_during_the_cleanup_is_ignored():
    done = []
    with pytest.raises(Terminated) as ei:
        with handle_termination() as state:
            try:
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(5)
            finally:
                os.kill(os.getpid(), signal.SIGTERM)   # cleanup must not be cut short
                time.sleep(0.01)
                done.append(state.ignored)
    assert done == [1] and ei.value.signum == signal.SIGTERM


def test_a_bare_keyboard_interrupt_exits_130():
    assert exit_code_for(KeyboardInterrupt()) == 130


class _Gripper:
    def __init__(self, fail=False):
        self.stops, self.fail = 0, fail

    def stop(self):
        self.stops += 1
        if self.fail:
            raise RuntimeError("link gone")


@pytest.mark.parametrize("fail", [False, True])
def test_the_gripper_is_stopped_on_an_interrupt_only(fail):
    g = _Gripper(fail)
    with gripper_safe_on_interrupt(g):
        pass
    with pytest.raises(ValueError):
        with gripper_safe_on_interrupt(g):
            raise ValueError("not an interrupt")
    assert g.stops == 0
    with pytest.raises(Terminated):       # a failing stop does not hide the interrupt
        with gripper_safe_on_interrupt(g):
            raise Terminated(signal.SIGTERM)
    assert g.stops == 1


def _robot_rows(path):
    try:
        db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            return db.execute("SELECT COUNT(*) FROM robot").fetchone()[0]
        finally:
            db.close()
    except sqlite3.Error:
        return 0


def test_sighup_to_teach_closes_the_journal_as_interrupted_and_exits_129(tmp_path):
    """~10 s: the simulated subject is calibrated first, then teaching runs until the signal."""
    out = tmp_path / "P.json"
    journal = tmp_path / "P.teach.journal"
    proc = subprocess.Popen([sys.executable, "-m", "semgpbd.cli", "teach", "--out", str(out),
                             "--calibration", str(tmp_path / "cal.json"), "--max-seconds", "600"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None and _robot_rows(journal) < 50:
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        os.kill(proc.pid, signal.SIGHUP)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 129, err
    assert "Traceback" not in err and "interrupted by signal SIGHUP" in err
    assert not out.exists()                               # no program from a cut demonstration
    with JournalReader(journal) as r:
        assert r.end["text"] == "interrupted by signal SIGHUP"
        assert len(r.robot()["t"]) >= 50                  # what was taught is kept
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("P.")) == ["P.teach.journal"]


def test_sigterm_to_monitor_exits_143_without_a_traceback(tmp_path):
    """monitor streams the simulated armband (as fast as the CPU allows without a terminal) for
    a simulated day; SIGTERM ends it through the normal cleanup. ~10 s (calibration first)."""
    cal = tmp_path / "cal.json"
    assert subprocess.run([sys.executable, "-m", "semgpbd.cli", "calibrate", "-q", "--out", str(cal)],
                          capture_output=True, timeout=300).returncode == 0
    proc = subprocess.Popen([sys.executable, "-m", "semgpbd.cli", "monitor", "--calibration", str(cal),
                             "--seconds", "86400"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().startswith("monitoring")    # streaming now
        proc.stdout.readline()
        os.kill(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, err
    assert "Traceback" not in err and "interrupted by signal SIGTERM" in err


def test_terminated_survives_pickling_as_a_worker_process_sends_it():
    import pickle

    e = pickle.loads(pickle.dumps(Terminated(signal.SIGHUP)))
    assert isinstance(e, Terminated) and e.signum == signal.SIGHUP and e.exit_code == 129
