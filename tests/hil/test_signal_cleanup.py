"""Issue 12 item 5: SIGTERM (as ``timeout``, systemd or ``docker stop`` send it) to a
``semgpbd replay`` running on the KUKA Sunrise + WSG 50 emulators over their wire protocols
cleans up like Ctrl-C: the emulator's command log shows ``sgCiStop`` after the last set-point
(the arm is not left in servo mode), the gripper got a STOP and is not moving (a held cable
stays held), the journal records "interrupted by signal SIGTERM" and has no -wal/-shm left,
and the process exits 143.

The replay runs as a subprocess (a signal to the test process would hit pytest); the
emulators run here, as in tests/hil/test_wsg50_kuka_replay.py. ~30 s: a short program is
taught on the sim first, then the replay runs in real time until the signal."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from contextlib import redirect_stdout

from semgpbd.cli import main
from semgpbd.storage.journal import JournalReader


def _teach(program, tmp_path) -> dict:
    buf = io.StringIO()
    with redirect_stdout(buf):
        code = main(["teach", "--json", "-q", "--out", str(program), "--calibration",
                     str(tmp_path / "cal.json"), "--max-seconds", "14"])   # grasp at T1, gates G1-G3
    assert code == 0
    return json.loads(buf.getvalue())


def _wait(pred, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def test_sigterm_mid_replay_ends_the_servo_leaves_the_gripper_safe_and_closes_the_journal(tmp_path, make_wsg50):
    import hil_fixtures.kuka_sunrise as kuka_mod
    from hil_fixtures.wsg50 import DelegatedFingers

    program = tmp_path / "P.json"
    taught = _teach(program, tmp_path)
    assert taught["scene"]["grasped"], taught
    kuka = kuka_mod.KukaSunriseEmulator(scene="wiring").start()
    wsg = None
    proc = None
    try:
        wsg = make_wsg50(mechanics=DelegatedFingers(
            start=lambda a, *args: kuka.gripper_command(a, *args, wait=False), read=kuka.gripper_state))
        proc = subprocess.Popen(
            [sys.executable, "-m", "semgpbd.cli", "replay", str(program), "-q",
             "--set", 'devices.arm.backend="kuka-sunrise"',
             "--set", 'devices.arm.options.host="127.0.0.1"',
             "--set", f"devices.arm.options.port={kuka.port}",
             "--set", 'devices.gripper.backend="wsg50"',
             "--set", 'devices.gripper.options.host="127.0.0.1"',
             "--set", f"devices.gripper.options.port={wsg.port}"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        # mid-replay: the cable grasped at T1, the arm servoing on towards the gates
        _wait(lambda: proc.poll() is not None or any(e.name == "GRASP" for e in wsg.log), 120, "the grasp")
        assert proc.poll() is None, proc.communicate()
        n_grasp = len(kuka.servo_events())
        _wait(lambda: proc.poll() is not None or len(kuka.servo_events()) > n_grasp + 100, 60,
              "set-points after the grasp")
        assert proc.poll() is None, proc.communicate()
        assert kuka.log[-1].mode == "ci" or any(e.cmd == "sgCi" for e in kuka.log[-5:])
        os.kill(proc.pid, signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 143, (out, err)
        assert "Traceback" not in err and "SIGTERM" in err, err
        cmds = [e.cmd for e in kuka.log]
        last_ci = max(i for i, c in enumerate(cmds) if c == "sgCi")
        assert "sgCiStop" in cmds[last_ci:], cmds[last_ci:]       # servo mode ended
        assert cmds.index("sgCiStart") < last_ci
        # the gripper: a STOP after the grasp, nothing running, the cable still held
        names = [e.name for e in wsg.log]
        assert "STOP" in names[names.index("GRASP"):], names
        assert not wsg.motion_running
        assert wsg.grasp_state.lower() in ("holding", "idle"), wsg.grasp_state
        assert not wsg.in_fast_stop
        assert kuka.errors == [] and wsg.errors == []
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        if wsg is not None:
            wsg.stop()
        kuka.stop()
    journal = tmp_path / "P.replay.journal"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("P.replay")) == ["P.replay.journal"]
    with JournalReader(journal) as r:
        assert r.end["text"] == "interrupted by signal SIGTERM"
        assert len(r.robot()["t"]) > 0
    assert not any(p.name.endswith(("-wal", "-shm")) for p in tmp_path.iterdir())
