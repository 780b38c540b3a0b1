"""arm/kuka-sunrise against its Sunrise emulator (loopback TCP, real-time pybullet iiwa), with
injected faults. Motions are short: the emulator runs in real time. Device calls in the fault
tests go through ``hil_guard.call`` (hangs and unhandled exceptions are counted)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from semgpbd.drivers.arm import ArmMode, Pose
from semgpbd.drivers.transports import TcpTransport
from semgpbd.errors import DeviceFaultError, DeviceTimeoutError, NotConnectedError, ProtocolError
from semgpbd_kuka import sunrise_protocol as sp
from semgpbd_kuka.sunrise import KukaSunriseArm

TIMEOUT = 0.25
LIMIT = TIMEOUT * 3 + 1.0
K_STIFF = np.array([5000.0, 5000.0, 5000.0, 100.0, 100.0, 100.0])
K_SOFT = np.array([300.0, 300.0, 300.0, 20.0, 20.0, 20.0])
D = np.array([120.0, 120.0, 120.0, 1.5, 1.5, 1.5])


@pytest.fixture
def arm(kuka_sunrise):
    dev = KukaSunriseArm(host="127.0.0.1", port=kuka_sunrise.port, timeout=TIMEOUT)
    yield dev
    dev.close()


def _stream(arm, start: Pose, goal_xyz, seconds: float, k=K_STIFF, rate=100.0):
    n = max(1, int(seconds * rate))
    t0 = time.monotonic()
    for i in range(1, n + 1):
        p = start.position + (np.asarray(goal_xyz) - start.position) * i / n
        arm.command(Pose(p, start.orientation), k, D)
        arm.state()
        time.sleep(max(0.0, t0 + i / rate - time.monotonic()))


def wait_sim(emu, seconds: float, limit_s: float = 10.0) -> None:
    """Wait until the emulator's physics ran ``seconds`` (on a loaded machine it may run
    slower than the wall clock)."""
    t_end = emu.sim_state()["t"] + seconds
    deadline = time.monotonic() + limit_s
    while emu.sim_state()["t"] < t_end:
        assert time.monotonic() < deadline, "the emulator's physics stalled"
        time.sleep(0.01)


# -- happy path -----------------------------------------------------------------------------------
def test_state_equals_the_emulators_pybullet_state(kuka_sunrise, arm):
    arm.open()
    assert arm.info.model.startswith("KUKA LBR iiwa") and arm.info.firmware == "semgpbd extensions 1"
    kuka_sunrise.apply_hand_force((6.0, 0.0, -4.0))    # a steady push: non-zero wrench and torques
    time.sleep(0.5)
    before = kuka_sunrise.sim_state()
    st = arm.state()
    sent = kuka_sunrise.last_state          # the pybullet values the answering state line was made of
    assert before["mode"] == "ci" and st.mode is ArmMode.REPLAY
    # exactly the emulator's pybullet state (numbers round-trip through Java-style text)
    assert np.array_equal(st.q, sent["q"]) and np.array_equal(st.wrench, sent["wrench"])
    assert np.array_equal(st.tau_ext, sent["tau_ext"])
    assert np.allclose(st.tcp.position, sent["tcp_position"], rtol=0, atol=1e-15)
    assert abs(abs(float(st.tcp.orientation @ sent["tcp_orientation"])) - 1.0) < 1e-12
    # and close to an independent look at the sim just before (the arm is holding still)
    for key, mine, tol in (("q", st.q, 2e-3), ("tcp_position", st.tcp.position, 2e-4), ("tau_ext", st.tau_ext, 0.2)):
        assert np.allclose(mine, before[key], atol=tol), key
    assert abs(abs(float(st.tcp.orientation @ before["tcp_orientation"])) - 1.0) < 1e-6
    assert np.allclose(st.wrench[:3], [6.0, 0.0, -4.0], atol=0.05)      # the hand force, at the TCP
    assert np.linalg.norm(st.tau_ext) > 0.5                             # it loads the joints
    # the TCP is the WSG50 grasp centre: 117 mm below the flange along the tool axis (tool down)
    assert np.allclose(before["tcp_position"] - before["flange_position"], [0, 0, -0.117], atol=1e-3)
    assert st.dq.shape == (7,) and np.all(np.isfinite(st.dq))
    h = arm.health
    assert h.connected and h.errors == 0 and h.samples >= 1


def test_servo_streaming_moves_the_simulated_arm_to_a_target(kuka_sunrise, arm):
    arm.open()
    start = arm.state().tcp
    goal = start.position + np.array([0.03, -0.02, 0.02])
    _stream(arm, start, goal, 0.5)
    wait_sim(kuka_sunrise, 0.4)
    for _ in range(3):
        arm.command(Pose(goal, start.orientation), K_STIFF, D)
        time.sleep(0.02)
    sim = kuka_sunrise.sim_state()
    assert np.linalg.norm(sim["tcp_position"] - goal) < 0.003
    assert np.linalg.norm(arm.state().tcp.position - goal) < 0.003
    assert len(kuka_sunrise.servo_events()) >= 40          # one sgCi per command


def test_stiffness_and_damping_reach_the_emulator(kuka_sunrise, arm):
    arm.open()
    pose = arm.state().tcp
    arm.command(pose, K_SOFT, D)
    ev = kuka_sunrise.servo_events()[-1]
    assert np.allclose(ev.values[6:12], K_SOFT)
    zeta = np.clip(D / (2 * np.sqrt(K_SOFT * arm.apparent_mass)), 0.1, 1.0)
    assert np.allclose(ev.values[12:18], zeta)
    _, _, k, d = kuka_sunrise.sim_state()["setpoint"]
    assert np.allclose(k, K_SOFT)                           # the sim arm runs with it
    assert np.allclose(d, 2 * zeta * np.sqrt(K_SOFT * kuka_sunrise.apparent_mass))
    assert arm.health.extra["damping_clipped"] >= 1          # 120 N·s/m on 300 N/m is over ζ = 1


def test_hand_guiding_lets_an_external_force_move_the_arm(kuka_sunrise, arm):
    arm.open()
    arm.set_mode(ArmMode.KINESTHETIC)
    assert kuka_sunrise.sim_state()["mode"] == "gc" and kuka_sunrise.sim_state()["sim_mode"] == "kinesthetic"
    y0 = arm.state().tcp.position[1]
    kuka_sunrise.apply_hand_force((0.0, 15.0, 0.0))
    wait_sim(kuka_sunrise, 0.6)
    kuka_sunrise.apply_hand_force((0.0, 0.0, 0.0))
    st = arm.state()
    assert st.mode is ArmMode.KINESTHETIC and st.tcp.position[1] - y0 > 0.01
    # a stiff mode holds against the same push
    arm.set_mode(ArmMode.TELEOPERATED)
    y1 = arm.state().tcp.position[1]
    kuka_sunrise.apply_hand_force((0.0, 15.0, 0.0))
    wait_sim(kuka_sunrise, 0.4)
    kuka_sunrise.apply_hand_force((0.0, 0.0, 0.0))
    assert arm.state().tcp.position[1] - y1 < 0.005
    assert kuka_sunrise.sim_state()["mode"] == "ci"


def test_ptp_in_joint_space(kuka_sunrise, arm, hil_guard):
    arm.open()
    q0 = arm.state().q
    goal = q0 + np.array([0.1, -0.05, 0.0, 0.05, 0.0, 0.0, 0.1])
    hil_guard.call(arm.move_joints, goal, 0.5, limit_s=10.0)
    assert np.max(np.abs(kuka_sunrise.sim_state()["q"] - goal)) < 0.01
    assert arm.state().mode is ArmMode.REPLAY and kuka_sunrise.sim_state()["mode"] == "ci"   # back in its mode
    names = [e.cmd for e in kuka_sunrise.log]
    i = names.index("jRelVel")
    assert names[i - 1:i + 4] == ["sgCiStop", "jRelVel", "jp", "doPTPinJS", "sgCiStart"]


def test_kst_queries_and_direct_servo_on_the_wire(kuka_sunrise):
    t = TcpTransport("127.0.0.1", kuka_sunrise.port)
    reader = sp.LineReader()

    def ask(line: bytes, timeout: float = 1.0) -> str:
        t.write(line)
        deadline = time.monotonic() + timeout
        while (got := reader.next_line()) is None:
            reader.feed(t.read(4096, max(1e-3, deadline - time.monotonic())))
        return got

    try:
        sim = kuka_sunrise.sim_state()
        assert np.allclose(sp.parse_numbers(ask(sp.GET_JOINTS_POSITIONS), 7), sim["q"], atol=2e-4)
        frame = sp.parse_numbers(ask(sp.EEF_POS), 6)        # the flange (no sgTcp sent): mm, A B C
        assert np.allclose(np.array(frame[:3]) / 1000, sim["flange_position"], atol=2e-5)
        assert len(sp.parse_numbers(ask(sp.TORQUES_EXT_J), 7)) == 7
        assert len(sp.parse_numbers(ask(sp.TORQUES_M_J), 7)) == 7
        assert len(sp.parse_numbers(ask(sp.EEF_FORCE), 3)) == 3
        assert sp.parse_ack(ask(sp.START_DIRECT_SERVO_JOINTS)) is sp.Ack.DONE
        # KST 1.7: the reader thread answers getJointsPositions in every mode; the main loop's
        # queries (Eef_pos, Torques_*) are not answered while a servo mode runs
        assert len(sp.parse_numbers(ask(sp.GET_JOINTS_POSITIONS), 7)) == 7
        with pytest.raises(DeviceTimeoutError):
            ask(sp.EEF_POS, timeout=0.2)
        q = np.array(sim["q"]) + np.array([0, 0, 0, 0, 0, 0, 0.2])
        t.write(sp.encode_jf(q))                               # no reply
        got = sp.parse_numbers(ask(sp.encode_jp_query(q, "joints")), 7)
        assert len(got) == 7
        wait_sim(kuka_sunrise, 0.4)
        assert sp.parse_ack(ask(sp.encode_jp(q))) is sp.Ack.DONE
        assert abs(kuka_sunrise.sim_state()["q"][6] - q[6]) < 0.02
        assert sp.parse_ack(ask(sp.STOP_DIRECT_SERVO_JOINTS)) is sp.Ack.DONE
        t.write(b"noSuchCommand_1.0_\n")                      # unknown: no reply
        assert len(sp.parse_numbers(ask(sp.GET_JOINTS_POSITIONS), 7)) == 7
        assert kuka_sunrise.unknown_commands == 1
        # one client only: a second connection is closed at once
        with pytest.raises(NotConnectedError):
            t2 = TcpTransport("127.0.0.1", kuka_sunrise.port)
            try:
                t2.read(1, 1.0)
            finally:
                t2.close()
    finally:
        t.close()


# -- faults -------------------------------------------------------------------------------------
def test_dropped_mid_command_is_not_connected_within_the_timeout(kuka_sunrise, arm, hil_guard):
    hil_guard.call(arm.open, limit_s=LIMIT)
    pose = hil_guard.call(arm.state, limit_s=LIMIT).tcp
    kuka_sunrise.inject("drop", match=("sgCi",))
    with pytest.raises(NotConnectedError, match="dropped"):
        hil_guard.call(arm.command, pose, K_STIFF, D, limit_s=LIMIT)
    assert hil_guard.last_elapsed < TIMEOUT + 0.5
    with pytest.raises(NotConnectedError):
        hil_guard.call(arm.state, limit_s=LIMIT)
    assert not arm.health.connected and arm.health.extra["disconnects"] == 1
    hil_guard.call(arm.close, limit_s=LIMIT)
    hil_guard.call(arm.open, limit_s=LIMIT)                    # a new connection works
    assert hil_guard.call(arm.state, limit_s=LIMIT).q.shape == (7,)


def test_connection_dropped_by_the_server(kuka_sunrise, arm, hil_guard):
    hil_guard.call(arm.open, limit_s=LIMIT)
    kuka_sunrise.drop_connection()
    with pytest.raises(NotConnectedError):
        hil_guard.call(arm.state, limit_s=LIMIT)


def test_garbled_reply_is_a_protocol_error_and_the_next_command_works(kuka_sunrise, arm, hil_guard):
    hil_guard.call(arm.open, limit_s=LIMIT)
    kuka_sunrise.inject("garble", match=("sgState",))
    with pytest.raises(ProtocolError, match="sgState"):
        hil_guard.call(arm.state, limit_s=LIMIT)
    st = hil_guard.call(arm.state, limit_s=LIMIT)
    assert np.all(np.isfinite(st.q))
    # garbage in front of a good reply: the stale reply is skipped by the resync
    kuka_sunrise.inject("garble", match=("sgCi",), replace=False, data=b"1.0_x_\n")
    with pytest.raises(ProtocolError):
        hil_guard.call(arm.command, st.tcp, K_STIFF, D, limit_s=LIMIT)
    hil_guard.call(arm.command, st.tcp, K_STIFF, D, limit_s=LIMIT)
    assert np.allclose(hil_guard.call(arm.state, limit_s=LIMIT).tcp.position, st.tcp.position, atol=1e-3)
    h = arm.health.extra
    assert h["protocol_errors"] == 2 and h["resyncs"] == 2 and h["stale_replies"] >= 1


def test_delayed_reply_is_a_timeout(kuka_sunrise, arm, hil_guard):
    hil_guard.call(arm.open, limit_s=LIMIT)
    kuka_sunrise.inject("delay", delay_s=0.8, match=("sgState",))
    with pytest.raises(DeviceTimeoutError, match="sgState"):
        hil_guard.call(arm.state, limit_s=LIMIT)
    assert hil_guard.last_elapsed < TIMEOUT + 0.3
    time.sleep(0.8)                                            # the late reply arrives meanwhile
    assert hil_guard.call(arm.state, limit_s=LIMIT).q.shape == (7,)
    assert arm.health.extra["timeouts"] == 1 and arm.health.extra["stale_replies"] >= 1


def test_server_that_stops_answering_times_out(kuka_sunrise, arm, hil_guard):
    hil_guard.call(arm.open, limit_s=LIMIT)
    kuka_sunrise.inject("mute", match=("sgState",))
    for _ in range(2):
        with pytest.raises(DeviceTimeoutError):
            hil_guard.call(arm.state, limit_s=LIMIT)
    kuka_sunrise.unmute()
    assert hil_guard.call(arm.state, limit_s=LIMIT).q.shape == (7,)


def test_nak_is_a_device_fault_naming_the_refused_command(kuka_sunrise, arm, hil_guard):
    hil_guard.call(arm.open, limit_s=LIMIT)
    pose = hil_guard.call(arm.state, limit_s=LIMIT).tcp
    kuka_sunrise.inject("nak", match=("sgCi",))
    with pytest.raises(DeviceFaultError, match="refused sgCi") as exc:
        hil_guard.call(arm.command, pose, K_STIFF, D, limit_s=LIMIT)
    assert exc.value.name == "nak"
    hil_guard.call(arm.command, pose, K_STIFF, D, limit_s=LIMIT)   # the next one is accepted
    # a real refusal: a joint target outside the iiwa's limits (A2 is limited to ±120°)
    bad = hil_guard.call(arm.state, limit_s=LIMIT).q.copy()
    bad[1] = 2.5
    with pytest.raises(DeviceFaultError, match="refused jp"):
        hil_guard.call(arm.move_joints, bad, limit_s=LIMIT)
    assert arm.health.extra["faults"] == 2


def test_interrupted_ptp_is_a_device_fault(kuka_sunrise, arm, hil_guard):
    hil_guard.call(arm.open, limit_s=LIMIT)
    q = hil_guard.call(arm.state, limit_s=LIMIT).q + np.array([0.1, 0, 0, 0, 0, 0, 0])
    kuka_sunrise.inject("interrupted", match=("doPTPinJS",))
    with pytest.raises(DeviceFaultError, match="interrupted") as exc:
        hil_guard.call(arm.move_joints, q, 0.5, limit_s=10.0)
    assert exc.value.name == "interrupted"
    st = hil_guard.call(arm.state, limit_s=LIMIT)            # back in replay, taking targets
    hil_guard.call(arm.command, st.tcp, K_STIFF, D, limit_s=LIMIT)
    assert st.mode is ArmMode.REPLAY and kuka_sunrise.sim_state()["mode"] == "ci"


# -- argument checks ----------------------------------------------------------------------------
def test_bad_commands_are_refused_before_anything_is_sent(kuka_sunrise, arm):
    arm.open()
    pose = arm.state().tcp
    sent = len(kuka_sunrise.servo_events())
    with pytest.raises(ValueError, match="stiffness"):
        arm.command(pose, np.array([math.nan, 0, 0, 0, 0, 0]), D)
    with pytest.raises(ValueError, match=r"stiffness\[0\].*5000"):
        arm.command(pose, np.array([6000.0, 0, 0, 0, 0, 0]), D)
    with pytest.raises(ValueError, match=r"stiffness\[4\].*300"):
        arm.command(pose, np.array([0, 0, 0, 0, 400.0, 0]), D)
    with pytest.raises(ValueError, match="max_step_m"):
        arm.command(Pose(pose.position + [0.2, 0, 0], pose.orientation), K_STIFF, D)
    with pytest.raises(ValueError):
        Pose([math.nan, 0, 0], [0, 0, 0, 1])
    assert len(kuka_sunrise.servo_events()) == sent
    for bad in ({"port": 0}, {"timeout": math.nan}, {"tcp_offset": [0, 0, math.nan]}, {"servo_rate_hz": -1}):
        with pytest.raises(ValueError):
            KukaSunriseArm(host="127.0.0.1", **bad)


def test_a_kst_server_without_the_extensions_is_named(make_kuka_sunrise, hil_guard):
    emu = make_kuka_sunrise()
    emu.inject("no_reply", match=("sgVersion",))
    dev = KukaSunriseArm(host="127.0.0.1", port=emu.port, timeout=TIMEOUT)
    with pytest.raises(DeviceTimeoutError, match="extensions"):
        hil_guard.call(dev.open, limit_s=LIMIT)
    assert not dev.is_open


def test_nothing_listening_is_not_connected(hil_guard):
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    with pytest.raises(NotConnectedError):
        hil_guard.call(KukaSunriseArm(host="127.0.0.1", port=port).open, limit_s=LIMIT)


def test_reopen_right_after_close(kuka_sunrise, hil_guard):
    dev = KukaSunriseArm(host="127.0.0.1", port=kuka_sunrise.port, timeout=TIMEOUT)
    for _ in range(3):
        hil_guard.call(dev.open, limit_s=LIMIT)
        assert hil_guard.call(dev.state, limit_s=LIMIT).q.shape == (7,)
        hil_guard.call(dev.close, limit_s=LIMIT)
    assert kuka_sunrise.connections == 3 and kuka_sunrise.refused_connections == 0


def test_cartesian_direct_servo_and_hand_guiding_on_the_wire(kuka_sunrise):
    t = TcpTransport("127.0.0.1", kuka_sunrise.port)
    reader = sp.LineReader()

    def read(timeout: float = 1.0) -> str:
        deadline = time.monotonic() + timeout
        while (got := reader.next_line()) is None:
            reader.feed(t.read(4096, max(1e-3, deadline - time.monotonic())))
        return got

    try:
        t.write(sp.EEF_POS)
        frame = list(sp.parse_numbers(read(), 6))
        t.write(sp.ST_DC_EEF)
        assert read() == "done"
        frame[2] += 15.0                                       # 15 mm up (flange frame target)
        t.write(sp.encode_dc_se_car(frame))                    # no reply
        t.write(sp.encode_dc_se_car(frame, "joints"))
        assert len(sp.parse_numbers(read(), 7)) == 7
        wait_sim(kuka_sunrise, 0.5)
        assert abs(kuka_sunrise.sim_state()["flange_position"][2] * 1000 - frame[2]) < 2.0
        t.write(sp.STOP_DIRECT_SERVO_JOINTS)                   # ends the Cartesian servo (KST 1.7)
        assert read() == "done" and kuka_sunrise.sim_state()["mode"] == "idle"
        t.write(sp.HAND_GUIDING)                               # acked when the session ends
        with pytest.raises(DeviceTimeoutError):
            read(0.2)
        assert kuka_sunrise.sim_state()["sim_mode"] == "kinesthetic"
        kuka_sunrise.end_hand_guiding()
        assert read() == "done" and kuka_sunrise.sim_state()["mode"] == "idle"
        t.write(sp.END)                                        # no reply; the server lets the client go
        with pytest.raises(NotConnectedError):
            read(1.0)
    finally:
        t.close()


def test_accept_timeout_like_kst(make_kuka_sunrise):
    emu = make_kuka_sunrise(accept_timeout_s=0.2)
    time.sleep(0.5)
    assert emu.accept_timed_out
    with pytest.raises(NotConnectedError):
        KukaSunriseArm(host="127.0.0.1", port=emu.port, connect_timeout=0.5).open()
