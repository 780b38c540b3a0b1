"""The emulators as a lab uses them: started by hand with ``python -m``, and their fault plan."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from hil_fixtures.faults import FaultPlan
from semgpbd_vibro.coin_serial import CoinSerialVibrotactile
from semgpbd_vibro.hi5 import Hi5Vibrotactile


def _start(args: list[str]) -> tuple[subprocess.Popen, str]:
    """Start an emulator module; returns the process and the url it prints."""
    proc = subprocess.Popen([sys.executable, "-u", "-m", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        if "url=" in line:
            return proc, line.split("url=", 1)[1].split()[0].strip('"')
    _stop(proc)
    raise AssertionError(f"{args[0]} printed no url; stderr: {proc.stderr.read()}")


def _stop(proc: subprocess.Popen) -> int:
    proc.send_signal(signal.SIGINT)  # what Ctrl-C does
    try:
        return proc.wait(timeout=5.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=5.0)
        raise AssertionError("the emulator did not stop on Ctrl-C")
    finally:
        proc.stdout.close()
        proc.stderr.close()


def test_coin_emulator_started_by_hand_serves_the_backend():
    proc, url = _start(["hil_fixtures.coin_serial"])
    try:
        with CoinSerialVibrotactile(url=url, timeout=1.0) as motor:
            assert motor.info.model == "coin-bracelet-emu"
            motor.set_intensity(0.5)
    finally:
        assert _stop(proc) == 0


def test_hi5_emulator_started_by_hand_serves_the_backend():
    proc, url = _start(["hil_fixtures.hi5_bridge", "--port", "0"])
    try:
        assert url.startswith("tcp://127.0.0.1:")
        with Hi5Vibrotactile(url=url, timeout=1.0) as glove:
            assert glove.info.model == "Noitom Hi5 (emulated)"
            glove.set_intensity(0.5)
    finally:
        assert _stop(proc) == 0


def test_fault_plan_skip_count_and_match():
    plan = FaultPlan(("delay", "nack"), default_match=("A", "B"))
    plan.inject("delay", skip=1, count=2)
    plan.inject("nack", match=("C",))
    assert [getattr(plan.take(c), "kind", None) for c in ("A", "C", "B", "X", "A", "A")] == \
        [None, "nack", "delay", None, "delay", None]
    assert plan.injected == 3 and plan.pending == 0
    assert plan.applied == [("C", "nack"), ("B", "delay"), ("A", "delay")]
    with pytest.raises(ValueError, match="unknown fault"):
        plan.inject("explode")
    with pytest.raises(ValueError, match="count"):
        plan.inject("delay", count=0)
