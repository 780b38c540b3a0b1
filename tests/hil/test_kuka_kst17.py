"""The Sunrise emulator follows the KST 1.7 LTS server's reply and thread rules, as an
independent KST client (iiwaPy3, the KST MATLAB toolbox) sees them (issue 14): the servo-mode
``EEfP`` queries answer the end-effector pose, force comes from ``EEfFrelEEF``;
``stopDirectServoJoints`` ends every servo mode; the socket-reader commands are answered in
every mode and the main-loop ones not while a servo runs; the flange I/O, ``TFtrans_`` and
``cArtixanPosition_`` are answered; a bare CR ends a line. Each test failed before the fix."""

from __future__ import annotations

import time

import numpy as np
import pytest

from semgpbd.drivers.transports import TcpTransport
from semgpbd.errors import DeviceTimeoutError
from semgpbd_kuka import sunrise_protocol as sp


class Wire:
    """A bare KST client: send a line, read reply lines."""

    def __init__(self, port: int) -> None:
        self.t = TcpTransport("127.0.0.1", port)
        self.r = sp.LineReader()

    def send(self, line: bytes) -> None:
        self.t.write(line)

    def read(self, timeout: float = 1.0) -> str:
        deadline = time.monotonic() + timeout
        while (got := self.r.next_line()) is None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise DeviceTimeoutError("no reply")
            try:
                self.r.feed(self.t.read(4096, min(left, 0.05)))
            except DeviceTimeoutError:
                continue
        return got

    def ask(self, line: bytes, timeout: float = 1.0) -> str:
        self.send(line)
        return self.read(timeout)

    def silent(self, line: bytes, wait: float = 0.25) -> bool:
        """True when ``line`` gets no reply within ``wait`` s."""
        self.send(line)
        try:
            self.read(wait)
        except DeviceTimeoutError:
            return True
        return False

    def close(self) -> None:
        self.t.close()


@pytest.fixture
def wire(kuka_sunrise):
    w = Wire(kuka_sunrise.port)
    yield w
    w.close()


def _flange_force(emu, f_base):
    from hil_fixtures.kuka_sunrise import _rot

    r = _rot(emu.sim_state()["flange_orientation"])
    return r.T @ np.asarray(f_base)


def test_eefp_answers_the_pose_and_eeffrel_eef_the_force(kuka_sunrise, wire):
    kuka_sunrise.apply_hand_force((5.0, -3.0, 2.0))
    time.sleep(0.3)
    pose = np.array(sp.parse_numbers(wire.ask(sp.EEF_POS), 6))
    assert wire.ask(sp.START_DIRECT_SERVO_JOINTS) == "done"
    q = kuka_sunrise.sim_state()["q"]
    got = sp.parse_numbers(wire.ask(sp.encode_jp_query(q, "eef_pose")), 6)        # x y z mm, A B C rad
    assert np.allclose(got[:3], pose[:3], atol=1.0)
    assert abs(float(sp.abc_to_quaternion(*got[3:]) @ sp.abc_to_quaternion(*pose[3:]))) > 0.9999   # A, B, C wrap at ±π
    force = sp.parse_numbers(wire.ask(sp.encode_jp_query(q, "eef_force")), 3)
    assert np.allclose(force, _flange_force(kuka_sunrise, (5.0, -3.0, 2.0)), atol=0.3)
    assert wire.ask(sp.STOP_DIRECT_SERVO_JOINTS) == "done"
    assert wire.ask(sp.ST_DC_EEF) == "done"
    got = sp.parse_numbers(wire.ask(sp.encode_dc_se_car(pose, "eef_pose")), 6)
    assert np.allclose(got[:3], pose[:3], atol=1.0)
    force = sp.parse_numbers(wire.ask(sp.encode_dc_se_car(pose, "eef_force")), 3)
    assert np.allclose(force, _flange_force(kuka_sunrise, (5.0, -3.0, 2.0)), atol=0.5)
    assert wire.ask(sp.STOP_DIRECT_SERVO_JOINTS) == "done"


def test_legacy_option_answers_eefp_with_the_force_like_pre_2019_servers(make_kuka_sunrise):
    emu = make_kuka_sunrise(legacy_eefp_force=True)
    w = Wire(emu.port)
    try:
        assert w.ask(sp.START_DIRECT_SERVO_JOINTS) == "done"
        q = emu.sim_state()["q"]
        assert len(sp.parse_numbers(w.ask(sp.encode_jp_query(q, "eef_pose")), 3)) == 3
    finally:
        w.close()


def test_stop_direct_servo_joints_ends_the_cartesian_servo(kuka_sunrise, wire):
    frame = list(sp.parse_numbers(wire.ask(sp.EEF_POS), 6))
    assert wire.ask(sp.ST_DC_EEF) == "done"
    assert kuka_sunrise.sim_state()["mode"] == "cart_servo"
    assert wire.ask(sp.STOP_DIRECT_SERVO_JOINTS) == "done"
    assert kuka_sunrise.sim_state()["mode"] == "idle"
    # a KST script goes on: later main-loop queries are answered again
    assert len(sp.parse_numbers(wire.ask(sp.EEF_POS), 6)) == 6
    assert len(sp.parse_numbers(wire.ask(sp.TORQUES_EXT_J), 7)) == 7
    assert frame


def test_stop_direct_servo_joints_also_ends_the_impedance_servo(kuka_sunrise, wire):
    assert wire.ask(sp.encode_ci_start([2000.0] * 3 + [200.0] * 3, [0.7] * 6)) == "done"
    assert kuka_sunrise.sim_state()["mode"] == "ci"
    assert wire.ask(sp.STOP_DIRECT_SERVO_JOINTS) == "done"
    assert kuka_sunrise.sim_state()["mode"] == "idle"


def test_reader_thread_commands_are_answered_in_a_servo_and_main_loop_ones_are_not(kuka_sunrise, wire):
    assert wire.ask(sp.START_DIRECT_SERVO_JOINTS) == "done"
    q = sp.parse_numbers(wire.ask(sp.GET_JOINTS_POSITIONS), 7)        # reader thread: answered
    assert np.allclose(q, kuka_sunrise.sim_state()["q"], atol=0.01)
    assert wire.ask(b"blueOn\n") == "done"
    assert wire.silent(sp.encode_j_rel_vel(0.3))                        # main loop: not answered
    assert wire.silent(sp.TORQUES_EXT_J)
    assert wire.silent(sp.EEF_POS)
    assert wire.ask(sp.STOP_DIRECT_SERVO_JOINTS) == "done"
    assert wire.ask(sp.encode_j_rel_vel(0.3)) == "done"                 # answered again
    assert kuka_sunrise.main_loop_unanswered == 3


def test_flange_io_tool_and_cartesian_position_commands_are_answered(kuka_sunrise, wire):
    for cmd in (b"blueOn\n", b"blueOff\n", b"pin1on\n", b"pin1off\n", b"pin11on\n", b"pin2off\n", b"pin12on\n"):
        assert wire.ask(cmd) == "done", cmd
    for cmd in (b"getPin10\n", b"getPin16\n", b"getPin13\n", b"getPin3\n", b"getPin4\n"):
        assert wire.ask(cmd) == "1" and wire.read() == "", cmd        # '1\n\n' on the flangeless build
    assert wire.ask(b"cArtixanPosition_400.0_0.0_300.0_3.14_0.0_3.14_\n") == "done"
    assert wire.ask(b"cArtixanPositionCirc1_400.0_0.0_300.0_3.14_0.0_3.14_\n") == "done"
    before = kuka_sunrise.sim_state()
    assert wire.ask(b"TFtrans_0.0_0.0_117.0_0.0_0.0_0.0_\n") == "done"
    pos = np.array(sp.parse_numbers(wire.ask(sp.EEF_POS), 6)[:3]) / 1000.0     # now the tool's TCP
    assert np.allclose(pos - before["flange_position"], [0.0, 0.0, -0.117], atol=2e-3)
    assert wire.ask(b"TFtrans_0.0_0.0_\n") == "nak"                        # not six numbers
    assert kuka_sunrise.unknown_commands == 0


@pytest.mark.parametrize("end", [b"\r", b"\r\n", b"\n"])
def test_a_bare_cr_ends_a_line(kuka_sunrise, wire, end):
    wire.send(b"getJointsPositions" + end)
    assert len(sp.parse_numbers(wire.read(), 7)) == 7
    wire.send(b"sgVersion" + end)
    assert wire.read() == "1_7_"
    assert kuka_sunrise.unknown_commands == 0


def test_unknown_commands_get_no_reply_not_even_with_a_known_prefix(kuka_sunrise, wire):
    for line in (b"sgNoSuch_1.0_\n", b"noSuchCommand\n", b"Eef_nothing\n", b"jpNoSuch_1.0_\n", b"pin9on\n"):
        assert wire.silent(line, 0.15), line
    assert kuka_sunrise.unknown_commands == 5 and kuka_sunrise.unsupported_commands == 0
    assert wire.ask(sp.SG_VERSION) == "1_7_"
