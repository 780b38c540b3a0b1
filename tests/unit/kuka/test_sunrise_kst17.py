"""The codec follows the KST 1.7 LTS server (docs/protocols/kuka-sunrise.md): the servo-mode
``EEfP`` queries answer the 6-value end-effector pose, force comes from ``EEfFrelEEF``, the
command dispatch of the two server threads, and Scanner.nextLine's line ends (LF, CR, CRLF)."""

from __future__ import annotations

import math

import pytest

from semgpbd_kuka import sunrise_protocol as sp


def test_eefp_queries_are_the_pose_and_force_has_its_own_command():
    q = [0.0] * 7
    assert sp.encode_jp_query(q, "eef_pose").startswith(b"jpEEfP_0.0_")
    assert sp.encode_jp_query(q, "eef_force").startswith(b"jpEEfFrelEEF_0.0_")
    f = [400.0, 0.0, 300.0, 0.0, 0.0, math.pi]
    assert sp.encode_dc_se_car(f, "eef_pose").startswith(b"DcSeCarEEfP_400.0_")
    assert sp.encode_dc_se_car(f, "eef_force").startswith(b"DcSeCarEEfFrelEEF_400.0_")
    # what each answers: EEfP the pose (x y z mm, A B C rad), EEfFrelEEF three forces (N)
    assert sp.reply_fields("jpEEfP") == 6 and sp.reply_fields("DcSeCarEEfP") == 6
    assert sp.reply_fields("jpEEfFrelEEF") == 3 and sp.reply_fields("DcSeCarEEfFrelEEF") == 3
    assert sp.reply_fields("Eef_force") == 3 and sp.reply_fields("Eef_pos") == 6
    assert sp.reply_fields("jpExT") == 7 and sp.reply_fields("DcSeCarJP") == 7
    assert sp.reply_fields("sgState") == sp.STATE_FIELDS
    with pytest.raises(ValueError):
        sp.reply_fields("DcSeCar")          # no reply at all


@pytest.mark.parametrize("line, thread", [
    ("jf_0.1_0.2_", "reader"), ("end", "reader"), ("jp_0.1_", "reader"), ("jpEEfP_0.1_", "reader"),
    ("velJDC_0.0_", "reader"), ("cArtixanPosition_1.0_", "reader"), ("stopDirectServoJoints", "reader"),
    ("DcSeCar_1.0_", "reader"), ("DcSeCarEEfFrelEEF_1.0_", "reader"), ("getJointsPositions", "reader"),
    ("blueOn", "reader"), ("blueOff", "reader"), ("pin1on", "reader"), ("pin12off", "reader"),
    ("getPin10", "reader"), ("sgState", "reader"), ("sgCi_1.0_", "reader"), ("sgVersion", "reader"),
    ("TFtrans_0.0_", "main"), ("startDirectServoJoints", "main"), ("stDcEEf_", "main"),
    ("startSmartImpedneceJoints_1.0_", "main"), ("handGuiding", "main"), ("doPTPinJS", "main"),
    ("doPTPinCSRelEEF", "main"), ("jRelVel_0.2_", "main"), ("Torques_ext_J", "main"), ("Eef_force", "main"),
    ("Eef_pos", "main"), ("noSuchCommand_1.0_", None), ("", None), ("Eef_nothing", None),
])
def test_kst_thread_of_a_command(line, thread):
    assert sp.kst_thread(line) == thread


def test_line_reader_takes_cr_crlf_and_lf_like_scanner_nextline():
    r = sp.LineReader()
    r.feed(b"done\rnak\r\n1.0_\n")
    assert [r.next_line(), r.next_line(), r.next_line(), r.next_line()] == ["done", "nak", "1.0_", None]
    # a CRLF split across two reads is one line end, not an empty line after the CR
    r.feed(b"getJointsPositions\r")
    assert r.next_line() == "getJointsPositions"
    assert r.next_line() is None
    r.feed(b"\nEef_pos\r")
    assert r.next_line() == "Eef_pos" and r.next_line() is None
    # two CRs are an empty line between (Scanner does the same)
    r.feed(b"a\r\rb\n")
    assert [r.next_line(), r.next_line(), r.next_line(), r.next_line()] == ["a", "", "b", None]
