"""vibrotactile/hi5 against its bridge emulator on a loopback TCP port, with injected faults.

Most tests share a :class:`SimClock` between the backend and the emulator, so the 1 Hz
schedule is exact and no test sleeps through it (they never advance the clock while the
sender thread may be mid-send, so the emulator stamps each command with its send time); one
test runs the rate limit in real time.
Each test runs twice: against the Python emulator and against the device program, the bridge
program of ``device_side/hi5_bridge`` (C# on Mono, simulated motor) behind a relay that applies
the same faults and sets the program's clock to the test's before each request
(:class:`hil_fixtures.hi5_bridge.Hi5BridgeProgram`).
Device calls go through ``hil_guard.call`` (hangs and unhandled exceptions are counted).
"""

from __future__ import annotations

import os
import socket
import threading
import time

import pytest

from hil_fixtures.hi5_bridge import Hi5BridgeEmulator, Hi5BridgeProgram, bridge_command, missing_tools
from hil_fixtures.pytest_plugin import _emulators
from hil_fixtures.waiting import wait_for
from semgpbd.clock import SimClock
from semgpbd.drivers.vibrotactile import Pattern, Pulse
from semgpbd.errors import (DeviceFaultError, DeviceTimeoutError, NotConnectedError, ProtocolError)
from semgpbd_vibro import hi5_protocol as hp
from semgpbd_vibro.hi5 import Hi5Vibrotactile

TIMEOUT = 0.3  # s, per reply
SLACK = 0.5    # s allowed beyond a timeout
LIMIT = TIMEOUT + SLACK

FB1 = Pattern("FB#1", (Pulse(0.0, 1.0),))
FB2 = Pattern("FB#2", (Pulse(0.0, 0.25), Pulse(0.5, 0.25)))
SPACED = Pattern("spaced", (Pulse(0.0, 0.25), Pulse(1.2, 0.5)))  # playable pulse by pulse at 1 Hz


DEVICES = ("python emulator", "device program")


def _bridge_or_skip() -> list[str]:
    """The bridge program; without Mono the tests that need it are skipped, with the reason,
    unless SEMGPBD_REQUIRE_DEVICE_TOOLS=1 (.ci/run, once every tool is there) makes it a failure."""
    missing = missing_tools()
    if missing:
        if os.environ.get("SEMGPBD_REQUIRE_DEVICE_TOOLS") == "1":
            pytest.fail(f"SEMGPBD_REQUIRE_DEVICE_TOOLS=1 but {missing} is missing")
        pytest.skip(f"the Hi5 bridge program needs {missing} (Debian: mono-mcs mono-runtime)")
    return bridge_command()


@pytest.fixture(scope="session")
def hi5_program() -> list[str]:
    """The bridge program (built here with make when missing or out of date)."""
    return _bridge_or_skip()


@pytest.fixture(params=DEVICES)
def make_hi5_bridge(request):
    """The plugin's factory, once per device: the emulator, then the bridge program."""
    if request.param == "python emulator":
        cls = Hi5BridgeEmulator
    else:
        cmd = request.getfixturevalue("hi5_program")
        def cls(**options):
            return Hi5BridgeProgram(cmd, **options)
    yield from _emulators(request, cls, request.param)


@pytest.fixture
def make_hi5_emulator(request):
    """The Python emulator alone (its lenient mode and its sockets)."""
    yield from _emulators(request, Hi5BridgeEmulator, "hi5 bridge emulator")


@pytest.fixture
def clock():
    return SimClock(1000.0)


@pytest.fixture
def bridge(make_hi5_bridge, clock):
    return make_hi5_bridge(clock=clock)


@pytest.fixture
def glove(bridge, clock):
    dev = Hi5Vibrotactile(url=bridge.url, hand="right", timeout=TIMEOUT, clock=clock)
    yield dev
    dev.close()


def motor_log(bridge) -> list[tuple]:
    out = []
    for e in bridge.motor_commands():
        arg = {"vibrate": e.ms, "duty": e.duty, "stop": None}[e.cmd]
        out.append((round(e.t - 1000.0, 6), e.cmd, arg))
    return out



def test_happy_path(bridge, glove, clock, hil_guard):
    hil_guard.call(glove.open, limit_s=LIMIT)
    info = glove.info
    assert (info.model, info.firmware, info.serial) == ("Noitom Hi5 (emulated)", "emu-1.0", "HI5-EMU-0001")
    assert info.extra["protocol"] == 1 and info.extra["hands"] == ["left", "right"]
    assert bridge.hellos == 1 and bridge.motor_commands() == []  # hello does not touch the motor

    hil_guard.call(glove.play, FB1, limit_s=LIMIT)
    clock.advance(1.0)
    hil_guard.call(glove.play, FB2, limit_s=LIMIT)      # 0.25 + 0.25 s, 0.5 s apart → one 500 ms
    clock.advance(1.0)
    hil_guard.call(glove.set_intensity, 0.3, limit_s=LIMIT)  # duty cycle 30 % of each second
    clock.advance(1.0)
    hil_guard.call(glove.off, limit_s=LIMIT)
    clock.advance(1.0)
    hil_guard.call(glove.play, Pattern("silence", (Pulse(0.0, 0.5, 0.0),)), limit_s=LIMIT)
    assert motor_log(bridge) == [(0.0, "vibrate", 1000), (1.0, "vibrate", 500), (2.0, "duty", 0.3),
                                 (3.0, "stop", None), (4.0, "stop", None)]
    assert bridge.rate_violations == 0
    h = glove.health
    assert h.connected and h.errors == 0 and h.extra["merged"] == h.extra["dropped"] == 0
    assert h.extra["sent"] == h.extra["acked"] == 5 and h.samples == 5
    hil_guard.call(glove.close, limit_s=LIMIT)
    wait_for(lambda: bridge.log and bridge.log[-1].cmd == "release")  # the bridge stops the motor


def test_a_pattern_playable_at_1_hz_keeps_its_timing(bridge, glove, clock, hil_guard):
    with glove:
        hil_guard.call(glove.play, SPACED, limit_s=LIMIT)
        assert motor_log(bridge) == [(0.0, "vibrate", 250)]
        clock.advance(1.2)
        hil_guard.call(glove.flush, 2.0, limit_s=2.5)
        assert motor_log(bridge) == [(0.0, "vibrate", 250), (1.2, "vibrate", 500)]
        assert glove.health.extra["deferred"] == 0  # the second pulse was scheduled, not delayed


def test_a_new_command_preempts_the_rest_of_a_pattern(bridge, glove, clock, hil_guard):
    with glove:
        hil_guard.call(glove.play, SPACED, limit_s=LIMIT)
        clock.advance(0.5)
        hil_guard.call(glove.off, limit_s=LIMIT)  # deferred to 1.0; SPACED's 1.2 s pulse is cancelled
        clock.advance(0.5)
        hil_guard.call(glove.flush, 2.0, limit_s=2.5)
        clock.advance(2.0)
        time.sleep(0.05)
        assert motor_log(bridge) == [(0.0, "vibrate", 250), (1.0, "stop", None)]
        assert glove.health.extra["preempted"] == 1 and glove.health.extra["merged"] == 0


def test_five_commands_in_one_second_in_real_time(make_hi5_bridge, hil_guard):
    """The rate limit on the real clock: 5 requests 0.2 s apart; at most 2 reach the bridge,
    the newest one last, none faster than 1 Hz, and health counts the merged ones."""
    bridge = make_hi5_bridge()
    with Hi5Vibrotactile(url=bridge.url, timeout=TIMEOUT) as glove:
        t0 = time.monotonic()
        for i, x in enumerate((0.2, 0.4, 0.6, 0.8, 1.0)):
            time.sleep(max(0.0, t0 + 0.2 * i - time.monotonic()))
            hil_guard.call(glove.set_intensity, x, limit_s=LIMIT)
        within_the_second = len(bridge.motor_commands())
        hil_guard.call(glove.flush, 2.0, limit_s=2.5)
        got = bridge.motor_commands()
        h = glove.health
    assert within_the_second == 1
    assert 1 <= len(got) <= 2 and [e.duty for e in got] == [0.2, 1.0]
    assert got[1].interval_s >= 1.0 - bridge.rate_tolerance_s and bridge.rate_violations == 0
    assert (h.extra["merged"], h.extra["deferred"], h.extra["dropped"]) == (3, 4, 0)


def test_requests_pending_at_close_are_dropped_and_counted(bridge, glove, clock, hil_guard):
    with glove:
        hil_guard.call(glove.play, FB1, limit_s=LIMIT)
        hil_guard.call(glove.play, FB2, limit_s=LIMIT)  # waits for the slot ...
    assert glove.health.extra["dropped"] == 1         # ... which never opens
    assert [e.cmd for e in bridge.motor_commands()] == ["vibrate"]
    assert not any(t.name.startswith("semgpbd-hi5-sender") for t in threading.enumerate())


def test_a_strict_bridge_never_has_to_refuse_anything(make_hi5_bridge, clock, hil_guard):
    """Four requests a second for three seconds against a bridge that refuses anything faster
    than 1 Hz: one command a second goes out (the newest), the rest are merged."""
    bridge = make_hi5_bridge(clock=clock, strict=True)
    with Hi5Vibrotactile(url=bridge.url, timeout=TIMEOUT, clock=clock) as glove:
        for i in range(12):
            hil_guard.call(glove.set_intensity, (i % 4) / 4, limit_s=LIMIT)
            clock.advance(0.25)
            if i % 4 == 3:  # a whole second has passed: the newest request goes now
                hil_guard.call(glove.flush, 2.0, limit_s=2.5)  # (never move the clock mid-send)
        assert glove.health.errors == 0 and glove.health.extra["merged"] == 12 - 4
    assert bridge.rate_violations == 0
    assert [(e.t, e.duty) for e in bridge.motor_commands()] == [(1000.0, None), (1001.0, 0.75), (1002.0, 0.75),
                                                                (1003.0, 0.75)]


# -- faults -----------------------------------------------------------------------------------
def test_connection_dropped_mid_pattern_then_a_clean_reconnect(bridge, glove, clock, hil_guard):
    hil_guard.call(glove.open, limit_s=LIMIT)
    bridge.inject("drop", skip=1)          # the bridge goes at the pattern's second command
    hil_guard.call(glove.play, SPACED, limit_s=LIMIT)
    clock.advance(1.2)                     # the second pulse is due: the sender sends it
    t0 = time.monotonic()
    with pytest.raises(NotConnectedError, match="closed by the peer"):
        hil_guard.call(glove.flush, TIMEOUT + SLACK, limit_s=LIMIT + 0.5)
    assert time.monotonic() - t0 < TIMEOUT + SLACK
    assert not glove.health.connected and glove.health.extra["disconnects"] == 1
    with pytest.raises(NotConnectedError, match="dropped earlier"):
        hil_guard.call(glove.off, limit_s=LIMIT)
    wait_for(lambda: bridge.log and bridge.log[-1].cmd == "release")

    hil_guard.call(glove.close, limit_s=LIMIT)
    clock.advance(1.0)
    hil_guard.call(glove.open, limit_s=LIMIT)
    assert glove.health.connected and bridge.connections == 2
    hil_guard.call(glove.play, FB1, limit_s=LIMIT)
    assert [(e.cmd, e.ms) for e in bridge.motor_commands()] == [("vibrate", 250), ("vibrate", 1000)]


def test_connection_dropped_while_idle_is_noticed_by_the_next_command(bridge, glove, clock, hil_guard):
    with glove:
        bridge.drop_connection()
        t0 = time.monotonic()
        with pytest.raises(NotConnectedError):
            hil_guard.call(glove.set_intensity, 0.5, limit_s=LIMIT)
        assert time.monotonic() - t0 < TIMEOUT + SLACK


def test_a_garbage_line_is_a_protocol_error_and_the_stream_resynchronises(bridge, glove, clock, hil_guard):
    with glove:
        bridge.inject("garbage")  # a garbage line, then the real reply
        with pytest.raises(ProtocolError, match="not UTF-8|not JSON"):
            hil_guard.call(glove.play, FB1, limit_s=LIMIT)
        clock.advance(1.0)
        hil_guard.call(glove.play, FB2, limit_s=LIMIT)  # the next good line is understood
        clock.advance(1.0)
        bridge.inject("garbage", data=b'{"id": 1, "ok": "maybe"}\n', replace=True)
        with pytest.raises(ProtocolError, match="boolean 'ok'"):
            hil_guard.call(glove.off, limit_s=LIMIT)
        clock.advance(1.0)
        hil_guard.call(glove.off, limit_s=LIMIT)
        h = glove.health
        assert h.extra["protocol_errors"] == 2 and h.extra["stale_replies"] == 1 and h.connected


def test_delayed_reply_past_the_timeout_is_a_timeout(bridge, glove, clock, hil_guard):
    with glove:
        bridge.inject("delay", delay_s=TIMEOUT + 0.2)
        t0 = time.monotonic()
        with pytest.raises(DeviceTimeoutError, match="no reply to vibrate"):
            hil_guard.call(glove.play, FB1, limit_s=LIMIT)
        assert TIMEOUT - 0.01 <= time.monotonic() - t0 < TIMEOUT + SLACK
        time.sleep(0.3)
        clock.advance(1.0)
        hil_guard.call(glove.off, limit_s=LIMIT)  # the late reply is told apart by its id
        assert glove.health.extra["stale_replies"] == 1 and glove.health.extra["timeouts"] == 1


def test_missing_reply_is_a_timeout(bridge, glove, clock, hil_guard):
    with glove:
        bridge.inject("no_reply")
        with pytest.raises(DeviceTimeoutError):
            hil_guard.call(glove.set_intensity, 0.5, limit_s=LIMIT)
        clock.advance(1.0)
        hil_guard.call(glove.off, limit_s=LIMIT)


@pytest.mark.parametrize("error", ["hand_not_connected", "sdk_error", "rate_limited"])
def test_bridge_reported_error_is_a_fault_with_the_bridges_name(bridge, glove, clock, hil_guard, error):
    with glove:
        bridge.inject("error", error=error, message="from the emulator")
        with pytest.raises(DeviceFaultError, match=error) as info:
            hil_guard.call(glove.play, FB1, limit_s=LIMIT)
        assert (info.value.name, info.value.code) == (error, hp.ERROR_CODES[error])
        assert glove.health.extra["faults"] == 1 and glove.health.connected
        clock.advance(1.0)
        hil_guard.call(glove.play, FB1, limit_s=LIMIT)
    assert len(bridge.motor_commands()) == 1  # the refused one did nothing


def test_a_pattern_whose_first_command_fails_plays_none_of_the_rest(bridge, glove, clock, hil_guard):
    with glove:
        bridge.inject("error", error="hand_not_connected")
        with pytest.raises(DeviceFaultError, match="hand_not_connected"):
            hil_guard.call(glove.play, SPACED, limit_s=LIMIT)   # the caller was told it failed...
        clock.advance(2.0)
        hil_guard.call(glove.flush, 2.0, limit_s=2.5)
        time.sleep(0.05)
        assert motor_log(bridge) == []                          # ... so its 1.2 s pulse never plays
        assert glove.health.extra["abandoned"] == 1


def test_an_error_on_the_sender_thread_is_raised_by_the_next_call(bridge, glove, clock, hil_guard):
    with glove:
        hil_guard.call(glove.play, FB1, limit_s=LIMIT)
        bridge.inject("error", error="sdk_error")
        hil_guard.call(glove.set_intensity, 0.5, limit_s=LIMIT)  # deferred: returns at once
        clock.advance(1.0)
        wait_for(lambda: glove.health.extra["faults"] == 1)
        with pytest.raises(DeviceFaultError, match="deferred") as info:
            hil_guard.call(glove.off, limit_s=LIMIT)
        assert info.value.name == "sdk_error"
        hil_guard.call(glove.off, limit_s=LIMIT)  # reported once; the link is fine ...
        clock.advance(1.0)  # ... and the refused command took the 1.0 s slot: this one goes at 2.0
        hil_guard.call(glove.flush, 2.0, limit_s=2.5)
        assert motor_log(bridge) == [(0.0, "vibrate", 1000), (2.0, "stop", None)]


def test_open_refuses_a_bridge_without_the_hand_or_of_another_protocol(make_hi5_bridge, hil_guard):
    one_hand = make_hi5_bridge(hands=("left",))
    with pytest.raises(DeviceFaultError, match="no right glove") as info:
        hil_guard.call(Hi5Vibrotactile(url=one_hand.url, hand="right", timeout=TIMEOUT).open, limit_s=LIMIT)
    assert info.value.name == "hand_not_connected"
    future = make_hi5_bridge(protocol=2)
    dev = Hi5Vibrotactile(url=future.url, timeout=TIMEOUT)
    with pytest.raises(ProtocolError, match="protocol 2"):
        hil_guard.call(dev.open, limit_s=LIMIT)
    assert not dev.is_open


def test_no_answer_to_hello_fails_the_open(bridge, glove, hil_guard):
    bridge.inject("no_reply", match=("hello",))
    with pytest.raises(DeviceTimeoutError, match="hello"):
        hil_guard.call(glove.open, limit_s=LIMIT)
    assert not glove.is_open
    hil_guard.call(glove.open, limit_s=LIMIT)
    assert glove.info.model is not None


def test_flush_with_a_schedule_that_cannot_finish_times_out(bridge, glove, clock, hil_guard):
    with glove:
        hil_guard.call(glove.play, SPACED, limit_s=LIMIT)  # the 1.2 s pulse needs the clock to move
        t0 = time.monotonic()
        with pytest.raises(DeviceTimeoutError, match="still scheduled"):
            hil_guard.call(glove.flush, 0.2, limit_s=LIMIT)
        assert time.monotonic() - t0 < 0.2 + SLACK


# -- the emulator by itself ------------------------------------------------------------------
def test_the_emulator_flags_commands_faster_than_1_hz_and_answers_bad_lines(make_hi5_emulator, clock):
    bridge = make_hi5_emulator(clock=clock)
    with socket.create_connection(("127.0.0.1", bridge.port), timeout=2.0) as s:
        f = s.makefile("rwb")
        for line in (hp.encode_vibrate(1, "left", 100), hp.encode_vibrate(2, "left", 100), b"nonsense\n",
                     hp.encode_vibrate(3, "right", 100)):
            f.write(line)
            f.flush()
            reply = hp.decode_reply(f.readline())
            assert reply.ok == (line != b"nonsense\n")
            clock.advance(0.5)
    left = [e for e in bridge.motor_commands() if e.hand == "left"]
    assert [e.too_fast for e in left] == [False, True] and left[1].interval_s == pytest.approx(0.5)
    assert bridge.rate_violations == 1 and bridge.bad_requests == 1


def test_the_emulator_binds_loopback_only_and_closes_its_sockets(make_hi5_emulator):
    bridge = make_hi5_emulator()
    assert bridge.url.startswith("tcp://127.0.0.1:") and bridge._server.getsockname()[0] == "127.0.0.1"
    port = bridge.port
    bridge.stop()
    assert not bridge.running
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
