"""gripper/wsg50 against its emulator on a loopback TCP port, with injected faults.

Device calls go through ``hil_guard.call`` (hangs and unhandled exceptions are counted);
faults go through the emulator's FaultPlan (counted in the run's HIL tally).
"""

from __future__ import annotations

import math
import socket
import threading
import time

import pytest

from hil_fixtures.waiting import wait_for
from semgpbd.drivers.gripper import GraspState
from semgpbd.errors import DeviceFaultError, DeviceTimeoutError, NotConnectedError, ProtocolError
from semgpbd_weiss import wsg50_protocol as wp
from semgpbd_weiss.wsg50 import Update, Wsg50Gripper
from semgpbd_weiss.wsg50_protocol import SystemState

TIMEOUT = 0.3   # s, per non-motion reply
SLACK = 0.5     # s allowed beyond a timeout
LIMIT = TIMEOUT + SLACK
MOTION = 3.0    # s, per motion
FAST = 0.4      # m/s finger speed: quick motions


@pytest.fixture
def emu(wsg50_emulator):
    return wsg50_emulator  # a 30 mm object between the jaws, fingers fully open (110 mm)


@pytest.fixture
def gripper(emu):
    dev = Wsg50Gripper(host=emu.host, port=emu.port, timeout=TIMEOUT)
    yield dev
    dev.close()


def call(guard, fn, *args, limit_s=LIMIT, **kw):
    return guard.call(fn, *args, limit_s=limit_s, **kw)



# -- happy path --------------------------------------------------------------------------------
def test_happy_path_home_move_grasp_release(emu, gripper, hil_guard):
    call(hil_guard, gripper.open)
    info = gripper.info
    assert (info.model, info.firmware, info.serial) == ("WSG 50", "4.0.3", "50000123")
    lim = gripper.limits
    assert (lim.max_width, lim.max_speed, lim.min_speed, lim.max_force) == pytest.approx((0.110, 0.420, 0.005, 80.0))

    call(hil_guard, gripper.home, MOTION, limit_s=MOTION + SLACK)
    assert SystemState.REFERENCED in call(hil_guard, gripper.system_state)
    call(hil_guard, gripper.move, 0.050, FAST, MOTION, limit_s=MOTION + SLACK)
    st = call(hil_guard, gripper.state)
    assert st.width == pytest.approx(0.050, abs=1e-4) and st.grasp is GraspState.IDLE and st.speed == 0.0
    assert abs(emu.width_mm - 50.0) < 0.1  # the move returned once the fingers were there

    st = call(hil_guard, gripper.grasp, 0.030, FAST, 25.0, MOTION, limit_s=MOTION + SLACK)
    assert st.grasp is GraspState.HOLDING and st.width == pytest.approx(0.030, abs=1e-4) and st.force == pytest.approx(25.0)
    assert call(hil_guard, gripper.force_limit) == pytest.approx(25.0)
    assert SystemState.FORCECNTL_MODE in call(hil_guard, gripper.system_state)

    call(hil_guard, gripper.release, 0.070, FAST, MOTION, limit_s=MOTION + SLACK)
    st = call(hil_guard, gripper.state)
    assert st.grasp is GraspState.IDLE and st.width == pytest.approx(0.070, abs=1e-4) and st.force == 0.0
    assert all(math.isfinite(x) for x in (st.width, st.speed, st.force))
    names = [e.name for e in emu.log]
    assert names[:2] == ["SYSTEM_INFO", "SYSTEM_LIMITS"] and "GRASP" in names and "RELEASE" in names
    h = gripper.health
    assert h.connected and h.errors == 0 and h.extra["timeouts"] == h.extra["crc_errors"] == 0
    call(hil_guard, gripper.close)
    assert not gripper.health.connected


def test_settings_acceleration_and_soft_limits(emu, gripper, hil_guard):
    with gripper:
        call(hil_guard, gripper.set_acceleration, 2.0)
        assert call(hil_guard, gripper.acceleration) == pytest.approx(2.0)
        assert call(hil_guard, gripper.soft_limits) is None
        call(hil_guard, gripper.set_soft_limits, 0.020, 0.090)
        assert call(hil_guard, gripper.soft_limits) == pytest.approx((0.020, 0.090))
        n = len(emu.log)
        with pytest.raises(ValueError, match="soft limits"):
            gripper.move(0.100, FAST)
        assert len(emu.log) == n  # refused before sending
        call(hil_guard, gripper.move, 0.090, FAST, MOTION, limit_s=MOTION + SLACK)
        assert SystemState.SOFT_LIMIT_PLUS in call(hil_guard, gripper.system_state)
        call(hil_guard, gripper.clear_soft_limits)
        call(hil_guard, gripper.move, 0.100, FAST, MOTION, limit_s=MOTION + SLACK)
        assert call(hil_guard, gripper.opening) == pytest.approx(0.100, abs=1e-4)


def test_motion_replies_come_in_two_stages(emu, hil_guard):
    """On the wire: E_CMD_PENDING at once, the final status when the fingers arrive."""
    with socket.create_connection((emu.host, emu.port), timeout=2.0) as s:
        dec = wp.FrameDecoder()
        s.sendall(wp.preposition(60.0, 200.0))
        replies = []
        while len(replies) < 2:
            dec.feed(s.recv(4096))
            while (f := dec.next_frame()) is not None:
                replies.append((time.monotonic(), wp.decode_reply(f)))
    (t1, first), (t2, final) = replies
    assert (first.id, first.status_name) == (0x21, "E_CMD_PENDING")
    assert (final.id, final.status_name) == (0x21, "E_SUCCESS")
    assert t2 - t1 > 0.1  # 50 mm at 200 mm/s takes ~0.25 s


def test_a_motion_call_waits_for_the_final_status(emu, gripper, hil_guard):
    with gripper:
        t0 = time.monotonic()
        call(hil_guard, gripper.move, 0.060, 0.2, MOTION, limit_s=MOTION + SLACK)
        assert time.monotonic() - t0 > 0.1 and abs(emu.width_mm - 60.0) < 0.1
        with pytest.raises(DeviceTimeoutError, match="final reply"):  # pending came, the final did not in time
            call(hil_guard, gripper.move, 0.110, 0.01, 0.2, limit_s=0.2 + SLACK)
        wait_for(lambda: emu.commands("STOP"))  # the backend stopped the fingers it gave up on
        assert gripper.health.extra["timeouts"] == 1


def test_grasp_with_no_part_and_a_move_into_the_object(make_wsg50, hil_guard):
    emu = make_wsg50()  # no object
    with Wsg50Gripper(host=emu.host, port=emu.port, timeout=TIMEOUT) as g:
        st = call(hil_guard, g.grasp, 0.020, FAST, 10.0, MOTION, limit_s=MOTION + SLACK)
        assert st.grasp is GraspState.NO_PART and st.width == pytest.approx(0.015, abs=1e-4)
        assert g.health.errors == 0
    emu = make_wsg50(object_width_mm=40.0)
    with Wsg50Gripper(host=emu.host, port=emu.port, timeout=TIMEOUT) as g:
        with pytest.raises(DeviceFaultError, match="E_AXIS_BLOCKED") as info:
            call(hil_guard, g.move, 0.020, FAST, MOTION, limit_s=MOTION + SLACK)
        assert (info.value.name, info.value.code) == ("E_AXIS_BLOCKED", 29)
        assert g.opening() == pytest.approx(0.040, abs=1e-4)
        assert SystemState.BLOCKED_MINUS in g.system_state()


def test_a_held_part_that_goes_is_lost_and_moving_while_holding_is_refused(emu, gripper, hil_guard):
    with gripper:
        assert call(hil_guard, gripper.grasp, 0.030, FAST, 20.0, MOTION, limit_s=MOTION + SLACK).grasp is GraspState.HOLDING
        with pytest.raises(DeviceFaultError) as info:
            call(hil_guard, gripper.move, 0.08, FAST, MOTION, limit_s=MOTION + SLACK)
        assert info.value.name == "E_ACCESS_DENIED"
        emu.remove_object()
        wait_for(lambda: emu.grasp_state == "part_lost")
        assert call(hil_guard, gripper.grasping_state) is GraspState.PART_LOST


def test_an_unreferenced_gripper_needs_homing(make_wsg50, hil_guard):
    emu = make_wsg50(referenced=False, width_mm=40.0)
    with Wsg50Gripper(host=emu.host, port=emu.port, timeout=TIMEOUT) as g:
        with pytest.raises(DeviceFaultError) as info:
            call(hil_guard, g.move, 0.05, FAST)
        assert info.value.name == "E_NOT_INITIALIZED"
    with Wsg50Gripper(host=emu.host, port=emu.port, timeout=TIMEOUT, home_on_open=True) as g:
        assert SystemState.REFERENCED in g.system_state() and g.opening() == pytest.approx(0.110, abs=1e-4)
        call(hil_guard, g.move, 0.05, FAST, MOTION, limit_s=MOTION + SLACK)


# -- automatic updates ------------------------------------------------------------------------
def test_subscriptions_push_values_by_id(emu, gripper, hil_guard):
    got: list[Update] = []
    with gripper:
        call(hil_guard, gripper.subscribe, "opening", period_s=0.01, callback=got.append)
        call(hil_guard, gripper.subscribe, "grasping_state", period_s=0.0, on_change=True)
        assert emu.subscriptions["OPENING"] == wp.AutoUpdate(True, False, 10)
        call(hil_guard, gripper.move, 0.050, 0.2, MOTION, limit_s=MOTION + SLACK)
        wait_for(lambda: len(got) >= 20)
        widths = [u.value for u in got]
        assert max(widths) <= 0.110 + 1e-6 and min(widths) >= 0.050 - 1e-6
        assert any(0.051 < w < 0.109 for w in widths)  # seen mid-motion
        assert all(a >= b - 1e-9 for a, b in zip(widths, widths[1:]))  # closing: never re-opens
        wait_for(lambda: gripper.latest("grasping_state").value is GraspState.IDLE)  # pushed on the change
        # the queries of the same ids still get their replies, and the pushes go on
        assert call(hil_guard, gripper.opening) == pytest.approx(0.050, abs=1e-4)
        call(hil_guard, gripper.unsubscribe, "opening")
        n = len(got)
        time.sleep(0.1)
        assert len(got) <= n + 1 and "OPENING" not in emu.subscriptions
        assert gripper.health.extra["updates"] >= 20 and gripper.health.extra["unsolicited"] <= 1


def test_on_change_updates_only_when_the_value_changes(emu, gripper, hil_guard):
    got: list[Update] = []
    with gripper:
        call(hil_guard, gripper.subscribe, "grasping_state", period_s=0.005, on_change=True, callback=got.append)
        time.sleep(0.1)
        assert [u.value for u in got] == [GraspState.IDLE]  # the value now (the reply), then nothing changed
        call(hil_guard, gripper.grasp, 0.030, FAST, 20.0, MOTION, limit_s=MOTION + SLACK)
        wait_for(lambda: got[-1].value is GraspState.HOLDING)
        time.sleep(0.05)
        seen = [u.value for u in got]
        # grasp() itself asks for the grasping state: that reply is a value of the same id too
        changes = [v for i, v in enumerate(seen) if i == 0 or v is not seen[i - 1]]
        assert changes == [GraspState.IDLE, GraspState.GRASPING, GraspState.HOLDING] and len(seen) <= 4


# -- FAST STOP -------------------------------------------------------------------------------
def test_fast_stop_refuses_motion_until_acknowledged(emu, gripper, hil_guard):
    with gripper:
        call(hil_guard, gripper.fast_stop)
        assert SystemState.FAST_STOP in call(hil_guard, gripper.system_state)
        assert call(hil_guard, gripper.grasping_state) is GraspState.ERROR
        for motion in (lambda: gripper.move(0.05, FAST), lambda: gripper.grasp(0.03, FAST, 20.0),
                       lambda: gripper.release(0.08, FAST)):
            with pytest.raises(DeviceFaultError, match="E_ACCESS_DENIED") as info:
                call(hil_guard, motion)
            assert info.value.name == "E_ACCESS_DENIED" and info.value.code == 16
        call(hil_guard, gripper.acknowledge_fault)
        assert SystemState.FAST_STOP not in call(hil_guard, gripper.system_state)
        call(hil_guard, gripper.move, 0.05, FAST, MOTION, limit_s=MOTION + SLACK)
        assert call(hil_guard, gripper.opening) == pytest.approx(0.05, abs=1e-4)


def test_fast_stop_from_another_thread_aborts_a_running_motion(emu, gripper, hil_guard):
    with gripper:
        box = {}

        def slow_move():
            try:
                gripper.move(0.010, 0.02, MOTION)  # 100 mm at 20 mm/s: 5 s
            except Exception as exc:
                box["exc"] = exc

        t = threading.Thread(target=slow_move)
        t.start()
        wait_for(lambda: emu.width_mm < 105.0)
        call(hil_guard, gripper.fast_stop)
        t.join(MOTION + SLACK)
        assert not t.is_alive()
        assert isinstance(box["exc"], DeviceFaultError) and box["exc"].name == "E_CMD_ABORTED"
        w = emu.width_mm
        time.sleep(0.05)
        assert emu.width_mm == w  # stopped
        call(hil_guard, gripper.acknowledge_fault)


def test_stop_aborts_a_motion(emu, gripper, hil_guard):
    with gripper:
        t = threading.Thread(target=lambda: pytest.raises(DeviceFaultError, gripper.move, 0.010, 0.02, MOTION))
        t.start()
        wait_for(lambda: emu.width_mm < 105.0)
        call(hil_guard, gripper.stop)
        t.join(MOTION + SLACK)
        assert SystemState.AXIS_STOPPED in gripper.system_state()
        call(hil_guard, gripper.move, 0.09, FAST, MOTION, limit_s=MOTION + SLACK)  # no acknowledge needed


# -- limits -------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad, match", [
    (lambda g: g.move(0.111, FAST), r"width \(m\).*0.11"),
    (lambda g: g.move(-0.001, FAST), r"width \(m\)"),
    (lambda g: g.move(0.05, 0.5), r"speed \(m/s\).*0.42"),
    (lambda g: g.move(0.05, 0.001), r"speed \(m/s\).*0.005"),
    (lambda g: g.move(float("nan"), FAST), r"width"),
    (lambda g: g.grasp(0.03, FAST, 81.0), r"force \(N\).*80"),
    (lambda g: g.grasp(0.03, FAST, 2.0), r"force \(N\).*5"),
    (lambda g: g.release(0.2, FAST), r"width"),
    (lambda g: g.set_acceleration(10.0), r"acceleration.*5"),
    (lambda g: g.set_force_limit(100.0), r"force limit"),
    (lambda g: g.set_soft_limits(0.05, 0.02), r"soft limit"),
    (lambda g: g.subscribe("temperature"), r"one of"),
])
def test_values_outside_the_reported_limits_are_refused_before_sending(emu, gripper, hil_guard, bad, match):
    with gripper:
        n = len(emu.log)
        with pytest.raises(ValueError, match=match):
            call(hil_guard, bad, gripper)
        assert len(emu.log) == n


def test_the_limits_come_from_the_device(make_wsg50, hil_guard):
    emu = make_wsg50(limits=wp.SystemLimits(85.0, 10.0, 100.0, 50.0, 1000.0, 10.0, 40.0, 60.0))
    with Wsg50Gripper(host=emu.host, port=emu.port, timeout=TIMEOUT) as g:
        assert (g.limits.max_width, g.limits.max_speed, g.limits.max_force) == pytest.approx((0.085, 0.1, 40.0))
        with pytest.raises(ValueError, match="0.085"):
            g.move(0.09, 0.05)


# -- faults -------------------------------------------------------------------------------------
def test_connection_dropped_mid_command_then_a_clean_reconnect(emu, gripper, hil_guard):
    call(hil_guard, gripper.open)
    emu.inject("drop", match=("PREPOSITION",), after_pending=True)  # pending comes, then the link goes
    t0 = time.monotonic()
    with pytest.raises(NotConnectedError):
        call(hil_guard, gripper.move, 0.05, 0.05, MOTION, limit_s=MOTION + SLACK)
    assert time.monotonic() - t0 < TIMEOUT + SLACK
    assert not gripper.health.connected and gripper.health.extra["disconnects"] == 1
    with pytest.raises(NotConnectedError, match="dropped earlier"):
        call(hil_guard, gripper.opening)
    call(hil_guard, gripper.close)
    call(hil_guard, gripper.open)
    assert gripper.health.connected and emu.connections == 2
    assert call(hil_guard, gripper.opening) > 0
    wait_for(lambda: not emu.motion_running, timeout=MOTION)  # the motion went on without us
    assert abs(emu.width_mm - 50.0) < 0.1
    call(hil_guard, gripper.move, 0.06, FAST, MOTION, limit_s=MOTION + SLACK)
    assert gripper.health.extra["unsolicited"] == 0  # the old motion's final reply went to nobody


def test_connection_dropped_on_receipt_of_a_query(emu, gripper, hil_guard):
    with gripper:
        emu.inject("drop", match=("OPENING",))
        t0 = time.monotonic()
        with pytest.raises(NotConnectedError):
            call(hil_guard, gripper.opening)
        assert time.monotonic() - t0 < TIMEOUT + SLACK


def test_emulator_killed_mid_motion(make_wsg50, hil_guard):
    emu = make_wsg50()
    with Wsg50Gripper(host=emu.host, port=emu.port, timeout=TIMEOUT) as g:
        box = {}

        def slow():
            try:
                g.move(0.010, 0.02, MOTION)
            except Exception as exc:
                box["exc"] = exc

        t = threading.Thread(target=slow)
        t.start()
        wait_for(lambda: emu.width_mm < 108.0)
        emu.faults.note("kill", "PREPOSITION")  # counted in the run's tally like an injected fault
        emu.stop()
        t.join(MOTION)
        assert isinstance(box.get("exc"), NotConnectedError)
        with pytest.raises(NotConnectedError):
            call(hil_guard, g.state)


def test_a_corrupted_crc_is_a_protocol_error_and_the_stream_resynchronises(emu, gripper, hil_guard):
    with gripper:
        emu.inject("corrupt_crc", match=("OPENING",))
        with pytest.raises(ProtocolError, match="CRC"):
            call(hil_guard, gripper.opening)
        assert call(hil_guard, gripper.opening) == pytest.approx(0.110, abs=1e-4)  # the next command works
        emu.inject("corrupt_crc", match=("PREPOSITION",))  # the pending frame is the bad one
        with pytest.raises(ProtocolError):
            call(hil_guard, gripper.move, 0.06, FAST, MOTION, limit_s=MOTION + SLACK)
        # the failed call sent STOP: no motion outlives it
        wait_for(lambda: not emu.motion_running)
        assert emu.commands("STOP")
        assert call(hil_guard, gripper.opening) == pytest.approx(emu.width_mm / 1000.0, abs=1e-4)
        h = gripper.health
        assert h.extra["crc_errors"] == 2 and h.extra["resyncs"] == 2 and h.connected


def test_truncated_and_malformed_replies_are_protocol_errors(emu, gripper, hil_guard):
    with gripper:
        emu.inject("truncate", match=("FORCE",))  # half a frame, then the whole reply
        with pytest.raises(ProtocolError):
            call(hil_guard, gripper.force)
        assert call(hil_guard, gripper.force) == 0.0
        emu.inject("malformed", match=("OPENING",))  # a good CRC around a 1-byte payload
        with pytest.raises(ProtocolError, match="status"):
            call(hil_guard, gripper.opening)
        emu.inject("malformed", match=("OPENING",), data=b"\x00\x00\x01")  # status, then 1 byte, not an f32
        with pytest.raises(ProtocolError, match="4 data bytes"):
            call(hil_guard, gripper.opening)
        assert call(hil_guard, gripper.opening) == pytest.approx(0.110, abs=1e-4)
        assert gripper.health.extra["protocol_errors"] >= 3


def test_a_delayed_reply_is_a_timeout_and_the_late_reply_is_dropped(emu, gripper, hil_guard):
    with gripper:
        emu.inject("delay", match=("SPEED",), delay_s=TIMEOUT + 0.2)
        t0 = time.monotonic()
        with pytest.raises(DeviceTimeoutError, match="no a reply to SPEED|no a reply|SPEED"):
            call(hil_guard, gripper.speed)
        assert TIMEOUT - 0.01 <= time.monotonic() - t0 < TIMEOUT + SLACK
        wait_for(lambda: gripper.health.extra["stale_replies"] == 1)  # the late one is not taken
        assert call(hil_guard, gripper.speed) == 0.0
        assert gripper.health.extra["timeouts"] == 1


def test_a_missing_reply_is_a_timeout(emu, gripper, hil_guard):
    with gripper:
        emu.inject("no_reply", match=("GRASPING_STATE",))
        with pytest.raises(DeviceTimeoutError):
            call(hil_guard, gripper.grasping_state)
        assert call(hil_guard, gripper.grasping_state) is GraspState.IDLE


@pytest.mark.parametrize("status, command, do", [
    ("E_AXIS_BLOCKED", "PREPOSITION", lambda g: g.move(0.05, FAST, MOTION)),
    ("E_CMD_FAILED", "GRASP", lambda g: g.grasp(0.03, FAST, 20.0, MOTION)),
    ("E_TIMEOUT", "HOMING", lambda g: g.home(MOTION)),
    ("E_INSUFFICIENT_RESOURCES", "OPENING", lambda g: g.opening()),
    ("E_ACCESS_DENIED", "RELEASE", lambda g: g.release(0.08, FAST, MOTION)),
])
def test_a_device_reported_error_is_a_fault_with_its_name(emu, gripper, hil_guard, status, command, do):
    with gripper:
        emu.inject("error", match=(command,), status=status)
        with pytest.raises(DeviceFaultError, match=status) as info:
            call(hil_guard, do, gripper, limit_s=MOTION + SLACK)
        assert info.value.name == status and info.value.code == wp.STATUS_NAMES.index(status)
        assert gripper.health.extra["faults"] >= 1 and gripper.health.connected
        assert call(hil_guard, gripper.opening) > 0  # still works


def test_calls_after_close_are_refused(emu, gripper, hil_guard):
    with gripper:
        pass
    for fn in (gripper.state, gripper.stop, gripper.fast_stop, gripper.opening, lambda: gripper.move(0.05, FAST)):
        with pytest.raises(NotConnectedError):
            call(hil_guard, fn)


def test_nothing_listening_is_not_connected(hil_guard):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    with pytest.raises(NotConnectedError):
        call(hil_guard, Wsg50Gripper(host="127.0.0.1", port=port, timeout=TIMEOUT).open)


@pytest.mark.hardware
def test_real_gripper_reports_itself(hil_guard):
    """Needs a WSG 50 at $SEMGPBD_HW_GRIPPER_WSG50 (``host`` or ``host:port``)."""
    import os

    addr = os.environ.get("SEMGPBD_HW_GRIPPER_WSG50")
    if not addr:
        pytest.skip("real-hardware test: set SEMGPBD_HW_GRIPPER_WSG50=host[:port] to the gripper")
    host, _, port = addr.partition(":")
    with Wsg50Gripper(host=host, port=int(port or 1000), timeout=1.0) as g:
        assert g.info.model == "WSG 50" and g.limits.max_width > 0
        st = g.state()
        assert 0 <= st.width <= g.limits.max_width


def test_the_emulator_started_by_hand_serves_the_backend():
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-u", "-m", "hil_fixtures.wsg50", "--port", "0", "--object-width-mm", "20"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert 'url="tcp://127.0.0.1:' in line, proc.stderr.read()
        url = line.split('url="', 1)[1].split('"')[0]
        with Wsg50Gripper(url=url, timeout=1.0) as g:
            assert g.grasp(0.020, FAST, 10.0).grasp is GraspState.HOLDING
    finally:
        proc.send_signal(signal.SIGINT)  # what Ctrl-C does
        try:
            assert proc.wait(timeout=5.0) == 0
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.stdout.close()
            proc.stderr.close()


def test_a_bad_frame_fails_only_the_call_it_was_for(emu, gripper, hil_guard):
    """A CRC error in the reply to one query does not fail a motion waiting at the same time."""
    with gripper:
        box = {}

        def move():
            try:
                gripper.move(0.06, 0.1, MOTION)
                box["ok"] = True
            except Exception as exc:
                box["exc"] = exc

        t = threading.Thread(target=move)
        t.start()
        wait_for(lambda: emu.width_mm < 105.0)
        emu.inject("corrupt_crc", match=("FORCE",))
        with pytest.raises(ProtocolError, match="CRC"):
            call(hil_guard, gripper.force)
        t.join(MOTION + SLACK)
        assert box == {"ok": True}
        assert call(hil_guard, gripper.opening) == pytest.approx(0.060, abs=1e-4)


def test_url_option_and_bad_urls(emu, hil_guard):
    with Wsg50Gripper(url=emu.url, timeout=TIMEOUT) as g:
        assert (g.host, g.port) == ("127.0.0.1", emu.port) and g.opening() > 0
    for bad in ("serial:///dev/ttyUSB0", "tcp://nohost", "192.168.1.20"):
        with pytest.raises(ValueError):
            Wsg50Gripper(url=bad)


class SpringyPart:
    """A FingerMechanics of the test's own: fingers that jump to their goal, a part of 25 mm
    that is caught by every grasp (what a pybullet world plugs in instead of the default)."""

    def __init__(self) -> None:
        self.commands: list[tuple] = []
        self.w = 0.0
        self.holding = False
        self.goal: float | None = None

    def reset(self, width_mm, t):
        self.w = width_mm

    def command(self, action, target_mm, speed_mm_s, acc_mm_s2, force_n, t):
        self.commands.append((action, target_mm, speed_mm_s, force_n))
        self.holding = action == "grasp"
        self.goal = 25.0 if self.holding else target_mm
        self.force = force_n

    def halt(self, t):
        self.goal = None

    def update(self, t):
        from hil_fixtures.wsg50 import FingerReading

        if self.goal is not None:
            self.w = self.goal
        return FingerReading(self.w, 0.0, self.force if self.holding else 0.0, contact=self.holding,
                             blocked=self.holding, arrived=self.goal is not None and not self.holding)


def test_the_finger_mechanics_are_pluggable(make_wsg50, hil_guard):
    from hil_fixtures.wsg50 import FingerMechanics

    mech = SpringyPart()
    assert isinstance(mech, FingerMechanics)
    emu = make_wsg50(mechanics=mech)
    with Wsg50Gripper(host=emu.host, port=emu.port, timeout=TIMEOUT) as g:
        call(hil_guard, g.move, 0.06, FAST)
        st = call(hil_guard, g.grasp, 0.028, FAST, 15.0)
        assert st.grasp is GraspState.HOLDING and st.width == pytest.approx(0.025) and st.force == pytest.approx(15.0)
        call(hil_guard, g.release, 0.07, FAST)
        assert call(hil_guard, g.grasping_state) is GraspState.IDLE
    assert [c[0] for c in mech.commands] == ["move", "grasp", "release"]
    assert mech.commands[1] == ("grasp", pytest.approx(28.0), pytest.approx(400.0), pytest.approx(15.0))


def test_close_from_another_thread_ends_a_waiting_motion_and_the_reader(emu, gripper, hil_guard):
    with gripper:
        box = {}

        def slow():
            try:
                gripper.move(0.010, 0.02, MOTION)
            except Exception as exc:
                box["exc"] = exc

        t = threading.Thread(target=slow)
        t.start()
        wait_for(lambda: emu.width_mm < 108.0)
        call(hil_guard, gripper.close)
        t.join(MOTION)
        assert isinstance(box.get("exc"), NotConnectedError) and "closed" in str(box["exc"])
    assert not any(th.name.startswith("semgpbd-wsg50-reader") and th.is_alive() for th in threading.enumerate())


def test_the_emulator_refuses_faults_it_cannot_apply(emu):
    for bad in (dict(kind="error", status="E_NOT_A_STATUS"), dict(kind="error", status=-1),
                dict(kind="delay", match=("OPEN_WIDTH",)), dict(kind="explode")):
        with pytest.raises(ValueError):
            emu.inject(**bad)
    assert emu.faults.pending == 0
    emu.inject("error", status=29, match=("OPENING",))  # a code works too
    assert emu.faults.pending == 1
    emu.faults.clear()


def test_delegated_fingers_drive_a_pybullet_sim_gripper(make_wsg50, hil_guard):
    """The WSG 50 emulator on the fingers of ``gripper/sim-wsg50`` in a pybullet world, as it
    will run inside the KUKA emulator's world: the emulator's thread starts the sim gripper's
    actions without waiting and advances the world's clock with the wall clock."""
    pytest.importorskip("pybullet")
    from semgpbd.clock import SimClock
    from semgpbd.errors import DeviceTimeoutError as SimTimeout
    from semgpbd_sim.gripper import SimWsg50

    from hil_fixtures.wsg50 import DelegatedFingers, FingerMechanics

    clock = SimClock()
    sim = SimWsg50(world=f"wsg50-delegated-{id(clock)}", scene="none", clock=clock)
    sim.open()
    try:
        t0 = time.monotonic()

        def start(action, *args):
            fn = getattr(sim, action)
            if action == "stop":
                return fn()
            try:
                fn(*args, timeout=0.0)  # starts the motion; the world runs it as the clock advances
            except SimTimeout:
                pass

        def read():
            lag = (time.monotonic() - t0) - clock.now()
            clock.advance(min(max(lag, 0.0), 0.05))
            return sim.state()

        mech = DelegatedFingers(start, read)
        assert isinstance(mech, FingerMechanics)
        emu = make_wsg50(mechanics=mech)
        with Wsg50Gripper(host=emu.host, port=emu.port, timeout=TIMEOUT) as g:
            call(hil_guard, g.move, 0.050, 0.2, MOTION, limit_s=MOTION + SLACK)
            assert call(hil_guard, g.opening) == pytest.approx(0.050, abs=1.5e-3)
            st = call(hil_guard, g.grasp, 0.030, 0.2, 20.0, MOTION, limit_s=MOTION + SLACK)
            assert st.grasp is GraspState.NO_PART and st.width < 0.030  # nothing between the jaws
            call(hil_guard, g.release, 0.070, 0.2, MOTION, limit_s=MOTION + SLACK)
            assert call(hil_guard, g.grasping_state) is GraspState.IDLE
        assert emu.errors == []
    finally:
        emu_stop = locals().get("emu")
        if emu_stop is not None:
            emu_stop.stop()  # before the world closes: the emulator thread reads it
        sim.close()


# -- regressions from the review: a bad CRC of an id nobody waits for; timeouts ----------------
LONG_MOTION = 5.0  # s, for a slow motion another thread talks across


def _mover(gripper, width, speed, box):
    def run():
        try:
            gripper.move(width, speed, LONG_MOTION)
            box["ok"] = True
        except Exception as exc:  # noqa: BLE001 - the test looks at it
            box["exc"] = exc
    t = threading.Thread(target=run)
    t.start()
    return t


# -- 1. a bad CRC of an id nobody waits for fails nobody -------------------------------------
def test_a_corrupted_late_reply_does_not_fail_a_motion_in_another_thread(emu, gripper, hil_guard):
    with gripper:
        box: dict = {}
        t = _mover(gripper, 0.010, 0.02, box)  # ~5 s of travel at 20 mm/s... long enough
        wait_for(lambda: emu.width_mm < 108.0)
        # the corrupted reply goes out 0.3 s late: the query (timeout 0.05 s) has given up by then,
        # so the bad frame is owed to nobody waiting (without the delay it could beat the timeout)
        emu.inject("corrupt_crc", match=("OPENING",), delay_s=0.3)
        with pytest.raises(DeviceTimeoutError):
            call(hil_guard, gripper.opening, timeout=0.05)
        wait_for(lambda: gripper.health.extra["crc_errors"] == 1)
        time.sleep(0.1)
        assert "exc" not in box, box           # the move goes on waiting
        assert t.is_alive() and emu.motion_running
        call(hil_guard, gripper.stop)
        t.join(LONG_MOTION + SLACK)
        assert not t.is_alive()
        h = gripper.health.extra
        assert h["stale_replies"] >= 1
        assert call(hil_guard, gripper.opening) > 0.0  # the stream resynchronised


def test_a_corrupted_automatic_update_does_not_fail_a_waiting_call(emu, gripper, hil_guard):
    with gripper:
        call(hil_guard, gripper.subscribe, "opening", period_s=0.01)
        real_reply = emu._reply
        armed = threading.Event()

        def reply(cmd, status, data=b"", fault=None, *, first=True):
            real_reply(cmd, status, data, fault, first=first)
            # corrupt one pushed OPENING frame (a push carries no fault of the plan)
            if armed.is_set() and cmd == wp.CMD.OPENING and fault is None:
                armed.clear()
                o = emu._out[-1]
                o.data = o.data[:-2] + bytes((o.data[-2] ^ 0xFF, o.data[-1]))

        emu._reply = reply  # the emulator thread calls self._reply
        box: dict = {}
        t = _mover(gripper, 0.080, 0.05, box)  # ~0.6 s
        wait_for(lambda: emu.width_mm < 108.0)
        armed.set()
        wait_for(lambda: gripper.health.extra["crc_errors"] == 1)
        t.join(LONG_MOTION + SLACK)
        assert box == {"ok": True}
        assert emu.width_mm == pytest.approx(80.0, abs=0.1)
        assert gripper.latest("opening") is not None
        emu._reply = real_reply


def test_a_motion_failing_with_a_protocol_error_stops_the_fingers(emu, gripper, hil_guard):
    with gripper:
        emu.inject("corrupt_crc", match=("PREPOSITION",))  # the pending frame is the bad one
        with pytest.raises(ProtocolError):
            call(hil_guard, gripper.move, 0.010, 0.02, LONG_MOTION, limit_s=LONG_MOTION + SLACK)
        wait_for(lambda: not emu.motion_running, timeout=1.0)  # STOP went out
        assert emu.width_mm > 20.0
        assert emu.commands("STOP")


# -- 2. timeouts: validated, bounded, before anything is sent (FAST STOP excepted) -----------
BAD_TIMEOUTS = [1e10, math.inf, -1.0, math.nan, "1", True, 3600.5]


@pytest.mark.parametrize("bad", BAD_TIMEOUTS)
def test_bad_timeouts_are_value_errors_naming_the_argument(emu, gripper, hil_guard, bad):
    with gripper:
        n = len(emu.commands())
        calls = [lambda: gripper.opening(timeout=bad), lambda: gripper.speed(timeout=bad),
                 lambda: gripper.force(timeout=bad), lambda: gripper.grasping_state(timeout=bad),
                 lambda: gripper.system_state(timeout=bad),
                 lambda: gripper.home(timeout=bad), lambda: gripper.move(0.05, 0.1, timeout=bad),
                 lambda: gripper.grasp(0.03, 0.1, 20.0, timeout=bad),
                 lambda: gripper.release(0.05, 0.1, timeout=bad),
                 lambda: gripper.acknowledge_fault(timeout=bad)]
        for fn in calls:
            with pytest.raises(ValueError, match="timeout"):
                call(hil_guard, fn)
        time.sleep(0.05)
        assert len(emu.commands()) == n  # nothing was sent
        assert not emu.in_fast_stop and not emu.motion_running
        assert call(hil_guard, gripper.opening) > 0.0


def test_fast_stop_with_a_bad_timeout_still_stops_then_says_so_and_the_largest_one_works(emu, gripper, hil_guard):
    with gripper:
        for bad in (math.inf, math.nan, -1.0):
            with pytest.raises(ValueError, match=r"timeout.*3600.*FAST STOP was sent anyway"):
                call(hil_guard, gripper.fast_stop, timeout=bad)
            assert emu.in_fast_stop          # an emergency stop is never held back by a bad argument
            call(hil_guard, gripper.acknowledge_fault)
            assert not emu.in_fast_stop
        call(hil_guard, gripper.fast_stop, timeout=3600.0)
        assert emu.in_fast_stop
        call(hil_guard, gripper.acknowledge_fault, timeout=3600.0)
        assert not emu.in_fast_stop
        assert call(hil_guard, gripper.opening, timeout=3600.0) > 0.0
        call(hil_guard, gripper.home, timeout=3600.0, limit_s=LONG_MOTION)


def test_the_constructor_timeout_is_bounded(emu):
    for bad in (1e10, math.inf, 0.0, -1.0):
        with pytest.raises(ValueError, match="timeout"):
            Wsg50Gripper(host=emu.host, port=emu.port, timeout=bad)


def test_an_unreferenced_gripper_starts_mid_stroke_and_homing_drives_there(make_wsg50, hil_guard):
    """A real WSG 50 switched on unreferenced stands wherever it was left: homing drives to the
    end stop at a quarter of the maximum speed (the emulator used to start at the end stop, so
    homing took no time at all)."""
    emu = make_wsg50(referenced=False)
    with Wsg50Gripper(host=emu.host, port=emu.port, timeout=TIMEOUT) as g:
        start = g.opening()
        assert start == pytest.approx(emu.limits.stroke / 2 / 1000.0, abs=1e-4)
        t0 = emu.clock.now()
        call(hil_guard, g.home, MOTION, limit_s=MOTION + SLACK)
        took = emu.clock.now() - t0
        assert g.opening() == pytest.approx(0.110, abs=1e-4)
        # 55 mm at max_speed / 4: the time of the drive, not an instant
        assert took >= 0.8 * (0.110 - start) * 1000.0 / (emu.limits.max_speed / 4)
