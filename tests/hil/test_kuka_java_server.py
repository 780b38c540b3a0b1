"""The device-side Java Sunrise server (device_side/kuka_sunrise) against our own driver:
build.sh compiles both robot implementations (skipped only without ``javac``), the server with
its simulated robot is started as a process, and ``arm/kuka-sunrise`` talks to it over TCP:
the arm contract suite, the servo-rate/flush tests, a taught program replayed (positions only;
physics stays in the Python emulator), and KST 1.7's reply and thread rules on the wire.

The contract and servo-rate tests are the same functions as in tests/contract/test_arm.py and
tests/hil/test_kuka_sunrise_servo_rate.py, collected here again with this module's fixtures:
``rig`` builds the arm on the Java server, ``kuka_sunrise`` is the Java server."""

from __future__ import annotations

import importlib.util
import pathlib
import sys
import time

import numpy as np
import pytest

from semgpbd.clock import MonotonicClock
from semgpbd.control.modes import ControlGains
from semgpbd.drivers.arm import ArmMode, Pose
from semgpbd.errors import DeviceFaultError, NotConnectedError
from semgpbd.pbd.program import Recorder
from semgpbd.runtime.replay import run_replay
from semgpbd_kuka import sunrise_protocol as sp
from semgpbd_kuka.sunrise import KukaSunriseArm

TESTS = pathlib.Path(__file__).resolve().parent.parent


def _load(rel: str, name: str, package: str | None = None):
    if name in sys.modules:
        return sys.modules[name]
    if package is not None and package not in sys.modules:
        init = TESTS / rel.rsplit("/", 1)[0] / "__init__.py"
        spec = importlib.util.spec_from_file_location(package, init, submodule_search_locations=[str(init.parent)])
        mod = importlib.util.module_from_spec(spec)
        sys.modules[package] = mod
        spec.loader.exec_module(mod)
    spec = importlib.util.spec_from_file_location(name, TESTS / rel)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


_contract = _load("contract/test_arm.py", "tests.contract.test_arm", "tests.contract")
_servo = _load("hil/test_kuka_sunrise_servo_rate.py", "test_kuka_sunrise_servo_rate_for_java")
_kst = _load("hil/test_kuka_kst17.py", "test_kuka_kst17_for_java")

# the arm contract suite, on the Java server
for _name in dir(_contract):
    if _name.startswith("test_") and _name != "test_the_bundled_arm_backends_are_registered":
        globals()[f"{_name}_on_java"] = getattr(_contract, _name)
# the servo-rate / flush tests, on the Java server (their make_arm fixture uses kuka_sunrise)
make_arm = _servo.make_arm
for _name in dir(_servo):
    if _name.startswith("test_"):
        globals()[f"{_name}_on_java"] = getattr(_servo, _name)


@pytest.fixture
def kuka_sunrise(kuka_java_server):
    """For the reused servo-rate tests: the Java server in the emulator's place."""
    return kuka_java_server


@pytest.fixture
def rig(kuka_java_server):
    return _contract.Rig(make=lambda: KukaSunriseArm(host="127.0.0.1", port=kuka_java_server.port, timeout=0.5),
                         wait=time.sleep)


@pytest.fixture
def arm(kuka_java_server):
    dev = KukaSunriseArm(host="127.0.0.1", port=kuka_java_server.port, timeout=0.5)
    yield dev
    dev.close()


def test_build_compiles_the_simulated_and_the_real_robot(kuka_java_classes):
    out = pathlib.Path(kuka_java_classes).parent
    for cls in ("classes/org/semgpbd/sunrise/ProtocolServer.class", "classes/org/semgpbd/sunrise/sim/SimRobot.class",
                "kuka/org/semgpbd/sunrise/kuka/LbrRobot.class",
                "kuka/org/semgpbd/sunrise/kuka/SemgpbdSunriseServer.class"):
        assert (out / cls).is_file(), cls
    # the runnable part does not depend on the RoboticsAPI (nor carry the stub)
    assert not (out / "classes" / "com").exists()
    src = pathlib.Path(__file__).resolve().parents[2] / "device_side" / "kuka_sunrise" / "src" / "main"
    assert not any("com.kuka" in p.read_text() for p in src.rglob("*.java"))


def test_a_taught_program_replays_positions_only(kuka_java_server, arm, hil_guard):
    """A 1.2 s program taught at 250 Hz (a 3 cm stroke out and back, grasp and release) replays
    in real time: every tick's set-point is the program's, in order, and the arm ends on its
    last sample."""
    hil_guard.call(arm.open, limit_s=5.0)
    p0 = hil_guard.call(arm.state, limit_s=5.0).tcp
    rec = Recorder(250.0)
    n = 300
    for i in range(n):
        s = 0.5 - 0.5 * np.cos(2 * np.pi * i / (n - 1))          # out and back
        rec.add(i / 250.0, p0.position + np.array([0.03 * s, 0.0, 0.01 * s]), p0.orientation,
                mode="kinesthetic", compliance=0.0, gripper_closed=60 <= i < 200, cc=0.0)
    program = rec.to_program()

    class Gripper:
        limits = None

        def __init__(self) -> None:
            self.seen: list[str] = []

        def grasp(self, *args) -> None:
            self.seen.append("close")

        def release(self, *args) -> None:
            self.seen.append("open")

    gripper = Gripper()
    gains = ControlGains()
    n_before = len(kuka_java_server.servo_events())
    res = hil_guard.call(run_replay, program, arm, gripper, MonotonicClock(),
                         stiffness_for=lambda c: gains.gains_for("replay", c), limit_s=20.0)
    assert res.completed and res.stop_reason is None, res
    assert gripper.seen == ["close", "open"]
    targets = np.array([e.values[:3] for e in kuka_java_server.servo_events()[n_before:]]) / 1000.0
    assert len(targets) >= 0.5 * n                                   # the servo rate keeps some back
    # each set-point is a program sample (mm rounding aside), and they come in the program's order
    j = 0
    for tgt in targets:                          # a forward walk through the program matches them all
        while j < n and np.linalg.norm(program.position[j] - tgt) > 1e-6:
            j += 1
        assert j < n, f"set-point {tgt} is not the program's next samples"
    final = kuka_java_server.sim_state()["tcp_position"]
    assert np.linalg.norm(final - program.position[-1]) < 1e-6
    assert res.max_tracking_error_m < 0.002


def test_kst_reply_and_thread_rules_on_the_wire(kuka_java_server):
    """What an independent KST client sees: reader-thread commands answered in a servo, the
    main loop's not; stopDirectServoJoints ends the servo; EEfP is the pose; flange I/O,
    TFtrans_, cArtixanPosition_ answered; a bare CR ends a line; unknown commands: no reply."""
    w = _kst.Wire(kuka_java_server.port)
    try:
        pose = sp.parse_numbers(w.ask(sp.EEF_POS), 6)
        assert w.ask(sp.START_DIRECT_SERVO_JOINTS) == "done"
        q = sp.parse_numbers(w.ask(sp.GET_JOINTS_POSITIONS), 7)            # reader: answered
        assert np.allclose(sp.parse_numbers(w.ask(sp.encode_jp_query(q, "eef_pose")), 6), pose)
        assert len(sp.parse_numbers(w.ask(sp.encode_jp_query(q, "eef_force")), 3)) == 3
        assert w.silent(sp.encode_j_rel_vel(0.3)) and w.silent(sp.TORQUES_EXT_J) and w.silent(sp.EEF_POS)
        assert w.ask(sp.STOP_DIRECT_SERVO_JOINTS) == "done"
        assert w.ask(sp.ST_DC_EEF) == "done"
        assert len(sp.parse_numbers(w.ask(sp.encode_dc_se_car(pose, "eef_pose")), 6)) == 6
        assert w.ask(sp.STOP_DIRECT_SERVO_JOINTS) == "done"                # ends the Cartesian servo
        assert w.ask(sp.encode_j_rel_vel(0.3)) == "done"                   # the main loop listens again
        for cmd in (b"blueOn\n", b"blueOff\n", b"pin1on\n", b"pin12off\n"):
            assert w.ask(cmd) == "done", cmd
        assert w.ask(b"getPin10\n") == "1" and w.read() == ""
        assert w.ask(b"cArtixanPosition_400.0_0.0_300.0_3.14_0.0_3.14_\n") == "done"
        assert w.ask(b"TFtrans_0.0_0.0_117.0_0.0_0.0_0.0_\n") == "done"
        assert np.allclose(sp.parse_numbers(w.ask(sp.EEF_POS), 6)[:3], [pose[0], pose[1], pose[2] - 117.0], atol=1e-6)
        assert w.ask(b"TFtrans_0.0_0.0_\n") == "nak"
        assert w.silent(b"noSuchCommand_1.0_\n")
        for end in (b"\r", b"\r\n", b"\n"):
            w.send(b"sgVersion" + end)
            assert w.read() == "1_7_"
        assert [e.reply for e in kuka_java_server.log if e.cmd == "noSuchCommand"] == ["unknown"]
    finally:
        w.close()


def test_one_client_and_stop_and_hold_when_it_leaves(kuka_java_server, hil_guard):
    a = KukaSunriseArm(host="127.0.0.1", port=kuka_java_server.port, timeout=0.5)
    hil_guard.call(a.open, limit_s=5.0)
    hil_guard.call(a.set_mode, ArmMode.KINESTHETIC, limit_s=5.0)
    assert kuka_java_server.sim_state()["mode"] == "gc"
    b = KukaSunriseArm(host="127.0.0.1", port=kuka_java_server.port, timeout=0.5)
    with pytest.raises(NotConnectedError):
        hil_guard.call(b.open, limit_s=5.0)                        # a second client is closed at once
    a._transport.close()                                           # the client vanishes (no sgGcOff)
    a.close()
    deadline = time.monotonic() + 5.0
    while not any(e.cmd == "disconnect" for e in kuka_java_server.log):
        assert time.monotonic() < deadline, "the server did not stop and hold"
        time.sleep(0.02)
    assert kuka_java_server.sim_state()["mode"] == "idle"          # gravity compensation ended: holding
    hil_guard.call(b.open, limit_s=5.0)                            # and it accepts the next client
    assert hil_guard.call(b.state, limit_s=5.0).mode is ArmMode.REPLAY
    b.close()


def test_refused_values_are_nak(kuka_java_server, arm, hil_guard):
    hil_guard.call(arm.open, limit_s=5.0)
    q = hil_guard.call(arm.state, limit_s=5.0).q.copy()
    q[1] = 2.5                                                     # A2 is limited to ±120°
    with pytest.raises(DeviceFaultError, match="refused doPTPinJS"):
        hil_guard.call(arm.move_joints, q, limit_s=5.0)
    p = hil_guard.call(arm.state, limit_s=5.0).tcp
    far = Pose(p.position + np.array([0.04, 0.0, 0.0]), p.orientation)
    hil_guard.call(arm.command, far, np.array([1000.0] * 3 + [100.0] * 3), np.array([60.0] * 3 + [5.0] * 3),
                   limit_s=5.0)
    assert hil_guard.call(arm.state, limit_s=5.0).mode is ArmMode.REPLAY


def test_move_joints_runs_a_ptp_and_returns_to_the_mode(kuka_java_server, arm, hil_guard):
    hil_guard.call(arm.open, limit_s=5.0)
    q0 = hil_guard.call(arm.state, limit_s=5.0).q
    goal = q0 + np.array([0.1, -0.05, 0.0, 0.05, 0.0, 0.0, 0.1])
    hil_guard.call(arm.move_joints, goal, 1.0, limit_s=10.0)
    assert np.allclose(hil_guard.call(arm.state, limit_s=5.0).q, goal, atol=1e-9)
    assert kuka_java_server.sim_state()["mode"] == "ci"
    names = [e.cmd for e in kuka_java_server.log]
    i = names.index("jRelVel")
    assert names[i - 1:i + 5] == ["sgCiStop", "jRelVel", "jp", "doPTPinJS", "doPTPinJS", "sgCiStart"]


def test_a_timed_out_ptp_is_ended_by_the_way_back_to_the_mode(kuka_java_server, arm, hil_guard):
    """move_joints gives up waiting for the arrival: going back to replay (sgCiStart) ends the
    PTP still under way on the server, as the emulator does, instead of being refused."""
    hil_guard.call(arm.open, limit_s=5.0)
    q0 = hil_guard.call(arm.state, limit_s=5.0).q
    with pytest.raises(Exception) as exc:
        hil_guard.call(arm.move_joints, q0 + np.array([1.0, 0, 0, 0, 0, 0, 0]), 0.05, 0.3, limit_s=10.0)
    assert type(exc.value).__name__ == "DeviceTimeoutError"
    st = hil_guard.call(arm.state, limit_s=5.0)
    assert st.mode is ArmMode.REPLAY and kuka_java_server.sim_state()["mode"] == "ci"
    hil_guard.call(arm.command, st.tcp, np.array([1000.0] * 3 + [100.0] * 3), np.array([60.0] * 3 + [5.0] * 3),
                   limit_s=5.0)
    assert abs(hil_guard.call(arm.state, limit_s=5.0).q[0] - q0[0]) < 0.9      # the PTP did not go on


def test_java_double_to_string_is_what_the_codec_reads(kuka_java_server):
    """Numbers written by the JVM's Double.toString (not by our Python formatter) parse back to
    the same double; where the JDK writes the shortest form, the text is format_number's."""
    w = _kst.Wire(kuka_java_server.port)
    try:
        assert w.ask(sp.START_DIRECT_SERVO_JOINTS) == "done"
        for q6 in (1.0e-4, 0.001, 1.0e-7, 0.1, 1.2345678901234567, -0.0, 2.0 / 3.0, -1.5e-3, 1.0e-300):
            q = [0.0, 0.5, 0.0, -1.5, 0.0, 1.0, q6]
            line = w.ask(sp.encode_jp_query(q, "joints"))             # jpJP_: the joints back, as Java writes them
            assert sp.parse_numbers(line, 7) == tuple(q), line
            text = line.split("_")[6]
            assert float(text) == q6 and (text == sp.format_number(q6) or len(text) > len(sp.format_number(q6)))
        assert w.ask(sp.STOP_DIRECT_SERVO_JOINTS) == "done"
    finally:
        w.close()


def test_garbage_and_overlong_lines_are_ignored_and_the_next_command_works(kuka_java_server):
    w = _kst.Wire(kuka_java_server.port)
    try:
        assert w.silent(b"\x00\xff\x07 garbage \x7f\n")
        assert w.silent(b"sgState" + b"x" * 5000 + b"\n")           # longer than 2048 bytes: dropped whole
        assert w.ask(b"jp_0.1_nan_0.0_0.0_0.0_0.0_0.0_\n") == "nak"   # not a number
        assert w.ask(b"sgCiStart_1.0_\n") == "nak"                   # too few numbers
        assert w.ask(b"sgCiStart_" + b"6000.0_" * 6 + b"0.7_" * 6 + b"10.0_\n") == "nak"   # over 5000 N/m
        assert kuka_java_server.sim_state()["mode"] == "idle"
        assert w.ask(sp.SG_VERSION) == "1_7_"
        assert len(sp.parse_numbers(w.ask(sp.SG_STATE), sp.STATE_FIELDS)) == sp.STATE_FIELDS
    finally:
        w.close()
