"""Sunrise (KST + semgpbd extensions) codec: byte-exact lines, Java number formats, KUKA
A-B-C orientations, strict reply parsing, line framing, fuzzing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semgpbd.drivers.arm import Pose
from semgpbd.errors import ProtocolError
from semgpbd_kuka import sunrise_protocol as sp

# -- byte-exact vectors (the ones in the module docstring) ---------------------------------------
VECTORS = [
    (lambda: sp.encode_jp([0, 0.5, 0, -1.5, 0, 1.0e-4, 0]), b"jp_0.0_0.5_0.0_-1.5_0.0_1.0E-4_0.0_\n"),
    (lambda: sp.encode_ci_start([5000] * 3 + [300] * 3, [0.7] * 6, 10),
     b"sgCiStart_5000.0_5000.0_5000.0_300.0_300.0_300.0_0.7_0.7_0.7_0.7_0.7_0.7_10.0_\n"),
]


@pytest.mark.parametrize("encode, expected", VECTORS)
def test_documented_vectors(encode, expected):
    assert encode() == expected
    assert expected.decode().rstrip("\n") in sp.__doc__.replace("\n  ", "")


def test_kst_commands_are_the_server_strings():
    # the strings MatlabToolboxServer.java / BackgroundTask.java dispatch on
    assert sp.GET_JOINTS_POSITIONS == b"getJointsPositions\n"
    assert sp.EEF_POS == b"Eef_pos\n" and sp.EEF_FORCE == b"Eef_force\n"
    assert sp.TORQUES_EXT_J == b"Torques_ext_J\n" and sp.TORQUES_M_J == b"Torques_m_J\n"
    assert sp.START_DIRECT_SERVO_JOINTS == b"startDirectServoJoints\n"
    assert sp.STOP_DIRECT_SERVO_JOINTS == b"stopDirectServoJoints\n"
    assert sp.ST_DC_EEF == b"stDcEEf_\n" and sp.HAND_GUIDING == b"handGuiding\n"
    assert sp.encode_jf([0.1] * 7) == b"jf_" + b"0.1_" * 7 + b"\n"
    assert sp.encode_jp_query([0.0] * 7, "external_torques").startswith(b"jpExT_0.0_")
    assert sp.encode_jp_query([0.0] * 7, "joints").startswith(b"jpJP_")
    assert sp.encode_dc_se_car([400, 0, 300, math.pi, 0, math.pi]) == \
        b"DcSeCar_400.0_0.0_300.0_3.141592653589793_0.0_3.141592653589793_\n"
    assert sp.encode_dc_se_car([1, 2, 3, 0, 0, 0], "eef_pose").startswith(b"DcSeCarEEfP_1.0_")
    assert sp.encode_j_rel_vel(0.25) == b"jRelVel_0.25_\n"
    assert sp.encode_tcp([0, 0, 0.117]) == b"sgTcp_0.0_0.0_117.0_\n"
    line = sp.encode_ci([450, 300, 250, 0, 0, math.pi], [300] * 3 + [20] * 3, [1.0] * 6)
    assert line.startswith(b"sgCi_450.0_300.0_250.0_0.0_0.0_3.141592653589793_300.0_") and line.count(b"_") == 19


def test_command_names():
    assert sp.command_name("jp_0.1_0.2_") == "jp"
    assert sp.command_name("Eef_pos") == "Eef_pos" and sp.command_name("Torques_ext_J") == "Torques_ext_J"
    assert sp.command_name("stDcEEf_") == "stDcEEf" and sp.command_name("sgCiStop") == "sgCiStop"


# -- Java Double.toString ------------------------------------------------------------------------
@pytest.mark.parametrize("x, text", [
    (1.0e-4, "1.0E-4"), (1.0e7, "1.0E7"), (0.001, "0.001"), (123.456, "123.456"), (-0.0, "-0.0"),
    (0.0, "0.0"), (1.0, "1.0"), (-2.5, "-2.5"), (9999999.0, "9999999.0"), (12345678.9, "1.23456789E7"),
    (-3.5e-7, "-3.5E-7"), (1e-300, "1.0E-300"), (5000, "5000.0"), (0.1 + 0.2, "0.30000000000000004"),
])
def test_numbers_are_written_like_java(x, text):
    assert sp.format_number(x) == text
    assert sp.parse_number(text) == x


@pytest.mark.parametrize("text, value", [("1.0E-4", 1e-4), ("1.0E7", 1e7), ("-12", -12.0), ("3.25e+2", 325.0),
                                         ("0.5", 0.5)])
def test_numbers_are_read(text, value):
    assert sp.parse_number(text) == value


@pytest.mark.parametrize("bad", ["NaN", "Infinity", "-Infinity", "", " 1.0", "1.0 ", "0x10", "1_0", "1.", ".5",
                                 "1e999", "+1.0", "1.0E", "--1", "1,5", "١"])
def test_malformed_numbers_are_protocol_errors(bad):
    with pytest.raises(ProtocolError):
        sp.parse_number(bad)


def test_non_finite_numbers_are_refused_when_encoding():
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match="finite"):
            sp.format_number(bad)
    with pytest.raises(ValueError, match="finite"):
        sp.encode_jp([0, 0, 0, math.nan, 0, 0, 0])


@given(st.floats(allow_nan=False, allow_infinity=False))
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_number_round_trip(x):
    assert sp.parse_number(sp.format_number(x)) == x


# -- replies -----------------------------------------------------------------------------------
def test_number_lists_are_parsed_strictly():
    assert sp.parse_numbers("1.0E-4_-2.5_3.0E7_", 3) == (0.0001, -2.5, 30000000.0)
    for bad in ("1.0_2.0", "1.0__2.0_", "_1.0_", "1.0_x_", "done", "1.0_2.0_3.0_"):
        with pytest.raises(ProtocolError):
            sp.parse_numbers(bad, 2)


def test_acks_are_classified():
    assert sp.parse_ack("done") is sp.Ack.DONE
    assert sp.parse_ack("nak") is sp.Ack.NAK
    assert sp.parse_ack("interrupted") is sp.Ack.INTERRUPTED
    for bad in ("Done", "done ", "1.0_", ""):
        with pytest.raises(ProtocolError):
            sp.parse_ack(bad)
    assert sp.parse_reply("nak", 7) is sp.Ack.NAK
    with pytest.raises(ProtocolError):
        sp.parse_reply("done", 7)


def test_state_line_round_trip():
    s = sp.SunriseState(tuple(np.linspace(-1, 1, 7)), (450.0, 300.0, 250.0, 0.1, -0.2, 3.0),
                        tuple(np.linspace(0, 1e-4, 7)), (1.0, -2.0, 1.0e7), (0.0, -0.0, 1e-5))
    line = s.encode()
    assert line.endswith(b"_\n") and line.count(b"_") == sp.STATE_FIELDS
    assert sp.parse_state(line.decode().rstrip("\n")) == s
    assert sp.parse_state("nak") is sp.Ack.NAK
    with pytest.raises(ProtocolError, match="26"):
        sp.parse_state("1.0_" * 25)


# -- orientation: KUKA A, B, C = intrinsic Z-Y'-X'' ---------------------------------------------
def _rz(a):
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


def _ry(b):
    return np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])


def _rx(c):
    return np.array([[1, 0, 0], [0, math.cos(c), -math.sin(c)], [0, math.sin(c), math.cos(c)]])


def _matrix(q):
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@given(st.floats(-math.pi, math.pi), st.floats(-1.5, 1.5), st.floats(-math.pi, math.pi))
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_abc_is_rz_ry_rx(a, b, c):
    q = sp.abc_to_quaternion(a, b, c)
    assert np.allclose(_matrix(q), _rz(a) @ _ry(b) @ _rx(c), atol=1e-12)
    a2, b2, c2 = sp.quaternion_to_abc(q)
    assert np.allclose(_matrix(sp.abc_to_quaternion(a2, b2, c2)), _matrix(q), atol=1e-9)


def test_frames_convert_mm_to_m():
    pose = sp.frame_to_pose([450.0, -100.0, 250.0, 0.0, 0.0, math.pi])   # tool pointing down
    assert np.allclose(pose.position, [0.45, -0.1, 0.25])
    assert np.allclose(np.abs(pose.orientation), [1, 0, 0, 0], atol=1e-12)
    back = sp.pose_to_frame(Pose(pose.position, pose.orientation))
    assert np.allclose(back[:3], [450.0, -100.0, 250.0])


def test_gain_limits_are_sunrise_s():
    with pytest.raises(ValueError, match=r"stiffness\[0\].*5000"):
        sp.encode_ci([0] * 6, [5001] + [0] * 5, [0.5] * 6)
    with pytest.raises(ValueError, match=r"stiffness\[3\].*300"):
        sp.encode_ci_start([0] * 3 + [301, 0, 0], [0.5] * 6)
    with pytest.raises(ValueError, match="damping ratio"):
        sp.encode_ci([0] * 6, [0] * 6, [0.05] * 6)


# -- line framing ------------------------------------------------------------------------------
def test_line_reader_splits_and_tolerates_cr():
    r = sp.LineReader()
    r.feed(b"done\r\n1.0_2.")
    assert r.next_line() == "done"
    assert r.next_line() is None
    r.feed(b"0_\n")
    assert r.next_line() == "1.0_2.0_"


def test_line_reader_refuses_garbage_then_resynchronises():
    r = sp.LineReader(max_line=64)
    r.feed(b"\x00\xff garbled \x7f\ndone\n")
    with pytest.raises(ProtocolError, match="non-printable"):
        r.next_line()
    assert r.next_line() == "done"
    r.feed(b"x" * 100)
    with pytest.raises(ProtocolError, match="longer"):
        r.next_line()
    r.feed(b"yyyy\nnak\n")          # the rest of the over-long line is skipped quietly
    assert r.next_line() == "nak"
    assert r.discarded > 100


@given(st.lists(st.binary(max_size=80), max_size=20))
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_fuzz_line_reader_and_parsers_raise_only_protocol_errors(chunks):
    r = sp.LineReader(max_line=128)
    for c in chunks:
        r.feed(c)
        for _ in range(200):       # bounded: never hangs
            try:
                line = r.next_line()
            except ProtocolError:
                continue
            if line is None:
                break
            for parse in (lambda l: sp.parse_state(l), lambda l: sp.parse_ack(l),
                          lambda l: sp.parse_reply(l, 7), lambda l: sp.parse_numbers(l)):
                try:
                    parse(line)
                except ProtocolError:
                    pass
        else:
            pytest.fail("the line reader kept returning lines")


_token = st.one_of(st.floats(allow_nan=False, allow_infinity=False).map(sp.format_number),
                   st.sampled_from(["NaN", "Infinity", "", "1e999", "done", "-", "1.0E", "0x1", " "]),
                   st.text(alphabet="0123456789.-Ee+_ x", max_size=8))


@given(st.lists(_token, max_size=30), st.booleans())
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_fuzz_mutated_number_lines(tokens, trailing):
    line = "_".join(tokens) + ("_" if trailing else "")
    for n in (None, 7, sp.STATE_FIELDS):
        try:
            out = sp.parse_numbers(line, n)
        except ProtocolError:
            continue
        assert all(math.isfinite(v) for v in out)
        assert n is None or len(out) == n
