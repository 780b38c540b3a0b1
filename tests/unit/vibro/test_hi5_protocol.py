"""Hi5 bridge codec: byte-exact lines, request/reply checks, line framing, pattern plans, fuzzing."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semgpbd.errors import ProtocolError
from semgpbd_vibro import hi5_protocol as hp

# -- byte-exact vectors (the same ones as in the module docstring) ------------------------------
VECTORS = [
    (lambda: hp.encode_vibrate(1, "right", 250), b'{"id":1,"cmd":"vibrate","hand":"right","ms":250}\n'),
    (lambda: hp.encode_duty(3, "left", 0.4), b'{"id":3,"cmd":"duty","hand":"left","duty":0.4,"period_ms":1000}\n'),
    (lambda: hp.encode_stop(4, "right"), b'{"id":4,"cmd":"stop","hand":"right"}\n'),
    (lambda: hp.encode_error(7, "hand_not_connected", "right glove not paired"),
     b'{"id":7,"ok":false,"error":"hand_not_connected","code":4,"message":"right glove not paired"}\n'),
]


@pytest.mark.parametrize("encode, expected", VECTORS)
def test_known_messages_encode_to_the_documented_bytes(encode, expected):
    assert encode() == expected
    assert expected.decode().rstrip("\n") in hp.__doc__.replace("\n  ", "")


def test_hello_and_ok_replies():
    line = hp.encode_hello(1, client="semgpbd 0.1.0")
    assert line == b'{"id":1,"cmd":"hello","protocol":1,"client":"semgpbd 0.1.0"}\n'
    assert hp.decode_request(line) == hp.Request(1, "hello", protocol=1, client="semgpbd 0.1.0")
    assert hp.encode_reply(2) == b'{"id":2,"ok":true}\n'
    r = hp.decode_reply(hp.encode_reply(1, protocol=1, hands=["left", "right"]))
    assert r == hp.Reply(1, True, fields={"protocol": 1, "hands": ["left", "right"]})


def test_encoders_refuse_values_out_of_range():
    for bad in (0, 10_001, 2.5, True):
        with pytest.raises(ValueError, match="ms"):
            hp.encode_vibrate(1, "right", bad)
    with pytest.raises(ValueError, match="hand"):
        hp.encode_vibrate(1, "middle", 100)
    with pytest.raises(ValueError, match="duty"):
        hp.encode_duty(1, "left", 1.5)
    with pytest.raises(ValueError, match="period_ms"):
        hp.encode_duty(1, "left", 0.5, period_ms=500)
    with pytest.raises(ValueError, match="id"):
        hp.encode_stop(-1, "left")
    with pytest.raises(ValueError, match="error name"):
        hp.encode_error(1, "no_such_error")
    with pytest.raises(ValueError, match="1024"):
        hp.encode_request(1, "hello", client="x" * 2000)


# -- requests (what the bridge must accept and refuse) -----------------------------------------
@pytest.mark.parametrize("line, error", [
    (b"not json", "bad_request"),
    (b"[1, 2]", "bad_request"),
    (b'{"cmd":"stop","hand":"left"}', "bad_request"),                   # no id
    (b'{"id":true,"cmd":"stop","hand":"left"}', "bad_request"),         # a bool is not an id
    (b'{"id":1,"cmd":"dance"}', "unknown_command"),
    (b'{"id":1,"cmd":"vibrate","hand":"right"}', "bad_request"),        # ms missing
    (b'{"id":1,"cmd":"vibrate","hand":"right","ms":0}', "bad_value"),
    (b'{"id":1,"cmd":"vibrate","hand":"right","ms":250.5}', "bad_value"),
    (b'{"id":1,"cmd":"vibrate","hand":"foot","ms":250}', "bad_value"),
    (b'{"id":1,"cmd":"duty","hand":"left","duty":NaN}', "bad_request"),  # NaN is not JSON
    (b'{"id":1,"cmd":"duty","hand":"left","duty":1.2}', "bad_value"),
    (b'{"id":1,"cmd":"duty","hand":"left","duty":0.2,"period_ms":100}', "bad_value"),
    (b'\xff\xfe', "bad_request"),
])
def test_bad_requests_are_refused_with_the_documented_error(line, error):
    with pytest.raises(hp.BadRequest) as info:
        hp.decode_request(line)
    assert isinstance(info.value, ProtocolError)
    assert info.value.error == error and info.value.code == hp.ERROR_CODES[error]


def test_a_bad_request_keeps_its_id_when_it_has_one():
    with pytest.raises(hp.BadRequest) as info:
        hp.decode_request(b'{"id":41,"cmd":"vibrate","hand":"right","ms":-3}')
    assert info.value.req_id == 41
    with pytest.raises(hp.BadRequest) as info:
        hp.decode_request(b"garbage")
    assert info.value.req_id is None


hands = st.sampled_from(hp.HANDS)
ids = st.integers(0, 2**31 - 1)


@given(ids, hands, st.integers(1, hp.MAX_VIBRATE_MS))
def test_vibrate_round_trips(req_id, hand, ms):
    assert hp.decode_request(hp.encode_vibrate(req_id, hand, ms)) == hp.Request(req_id, "vibrate", hand=hand, ms=ms)


@given(ids, hands, st.floats(0.0, 1.0), st.integers(1000, 10_000))
def test_duty_round_trips_to_a_millesimal(req_id, hand, duty, period):
    req = hp.decode_request(hp.encode_duty(req_id, hand, duty, period))
    assert req.cmd == "duty" and req.hand == hand and req.period_ms == period
    assert abs(req.duty - duty) <= 0.0005 + 1e-12


# -- replies ----------------------------------------------------------------------------------
@pytest.mark.parametrize("line", [
    b"", b"{}", b'{"id":1}', b'{"ok":true}', b'{"id":"1","ok":true}', b'{"id":1,"ok":"yes"}',
    b'{"id":1,"ok":false}', b'{"id":1,"ok":false,"error":""}', b'{"id":1,"ok":true,"code":"4"}',
    b'{"id":1,"ok":true,"message":5}', b'{"id":1,"ok":true,"x":Infinity}', b"[" * 1000 + b"]" * 1000,
    b'"just a string"', b"\x00\xffnot json",
])
def test_malformed_replies_are_protocol_errors(line):
    with pytest.raises(ProtocolError):
        hp.decode_reply(line)


def test_error_reply_fields_and_a_null_id():
    r = hp.decode_reply(hp.encode_error(None, "bad_request", "line was not JSON"))
    assert r == hp.Reply(None, False, "bad_request", 1, "line was not JSON")
    assert hp.decode_reply(b'{"id":5,"ok":false,"error":"sdk_error"}\r\n').error == "sdk_error"


# -- line framing -----------------------------------------------------------------------------
def drain(dec: hp.LineDecoder) -> tuple[list[bytes], int]:
    lines, errors = [], 0
    for _ in range(10_000):
        try:
            line = dec.next_line()
        except ProtocolError:
            errors += 1
            continue
        if line is None:
            return lines, errors
        lines.append(line)
    raise AssertionError("line decoder did not settle")


@given(st.lists(st.binary(max_size=80).map(lambda b: b.replace(b"\n", b"").rstrip(b"\r")).filter(bytes.strip),
                max_size=8), st.integers(1, 9), st.booleans())
def test_lines_come_out_whole_however_they_are_split(lines, step, crlf):
    stream = b"".join(line + (b"\r\n" if crlf else b"\n") for line in lines)
    dec = hp.LineDecoder()
    got = []
    for i in range(0, len(stream), step):
        dec.feed(stream[i:i + step])
        more, errors = drain(dec)
        assert errors == 0
        got += more
    assert got == lines and dec.buffered == 0


def test_blank_lines_are_skipped_and_an_overlong_line_raises_once_then_resyncs():
    dec = hp.LineDecoder(max_line=32)
    dec.feed(b"\n\r\n" + b"x" * 20)
    assert dec.next_line() is None
    dec.feed(b"y" * 20)  # 40 bytes without a LF
    with pytest.raises(ProtocolError, match="longer than 32"):
        dec.next_line()
    dec.feed(b"zzz still the same long line\n" + hp.encode_reply(3))
    assert dec.next_line() == b'{"id":3,"ok":true}'
    assert dec.errors == 1
    dec.feed(b"q" * 40 + b"\n" + b"ok\n")  # complete but too long: refused, then the next line
    with pytest.raises(ProtocolError, match="exceeds 32"):
        dec.next_line()
    assert dec.next_line() == b"ok"


@settings(max_examples=300)
@given(st.binary(max_size=3000), st.integers(1, 200))
def test_line_decoder_and_reply_decoder_fuzz(data, step):
    dec = hp.LineDecoder()
    for i in range(0, len(data), step):
        dec.feed(data[i:i + step])
        lines, _ = drain(dec)
        for line in lines:
            assert b"\n" not in line and len(line) < hp.MAX_LINE_BYTES
            for decode in (hp.decode_reply, hp.decode_request):
                try:
                    decode(line)
                except ProtocolError:
                    pass
    assert dec.buffered < hp.MAX_LINE_BYTES


json_values = st.one_of(st.none(), st.booleans(), st.integers(-5, 20_000), st.floats(allow_nan=False),
                        st.sampled_from(["left", "right", "vibrate", "duty", "stop", "hello", "bad_value", ""]),
                        st.text(max_size=6), st.lists(st.integers(0, 3), max_size=3))


@settings(max_examples=300)
@given(st.dictionaries(st.sampled_from(["id", "ok", "cmd", "hand", "ms", "duty", "period_ms", "error", "code",
                                        "message", "protocol", "client", "x"]), json_values, max_size=8))
def test_json_objects_of_any_shape_give_a_value_or_a_protocol_error(obj):
    line = json.dumps(obj).encode()
    try:
        r = hp.decode_reply(line)
        assert isinstance(r.ok, bool)
    except ProtocolError:
        pass
    try:
        req = hp.decode_request(line)
        assert req.cmd in hp.COMMANDS
    except ProtocolError:
        pass


# -- patterns at 1 Hz -------------------------------------------------------------------------
def test_a_single_pulse_is_one_vibrate():
    assert hp.plan_pattern([(0.0, 1.0, 1.0)]) == hp.PatternPlan(((0.0, 1000),), True)  # FB#1
    assert hp.plan_pattern([(0.0, 0.25, 1.0)]).vibrations == ((0.0, 250),)                # FB#3


def test_pulses_closer_than_a_second_become_one_vibrate_of_the_total_on_time():
    fb2 = hp.plan_pattern([(0.0, 0.25, 1.0), (0.5, 0.25, 1.0)])
    assert fb2 == hp.PatternPlan(((0.0, 500),), False) and fb2.on_time_ms == 500
    fb4 = hp.plan_pattern([(0.0, 0.25, 1.0), (0.5, 1.0, 1.0)])
    assert fb4.vibrations == ((0.0, 1250),) and not fb4.faithful


def test_pulses_a_second_apart_are_played_faithfully():
    plan = hp.plan_pattern([(0.2, 0.3, 1.0), (1.2, 0.5, 0.4), (3.0, 0.1, 1.0)])
    assert plan == hp.PatternPlan(((0.2, 300), (1.2, 500), (3.0, 100)), True)
    assert not hp.plan_pattern([(0.0, 0.3, 1.0), (0.999, 0.3, 1.0)]).faithful
    # with a faster motor the same pulses keep their own commands
    assert hp.plan_pattern([(0.0, 0.25, 1.0), (0.5, 0.25, 1.0)], max_rate_hz=4.0).faithful


def test_silent_pulses_are_left_out_and_no_sound_means_no_vibration():
    assert hp.plan_pattern([(0.0, 0.2, 0.0), (0.3, 0.0004, 1.0)]).vibrations == ()
    assert hp.plan_pattern([]).vibrations == ()
    assert hp.plan_pattern([(0.0, 0.2, 0.0), (0.5, 0.2, 1.0)]).vibrations == ((0.5, 200),)


def test_too_long_a_vibration_is_refused_with_the_limit():
    with pytest.raises(ValueError, match="10000 ms"):
        hp.plan_pattern([(0.0, 12.0, 1.0)])
    with pytest.raises(ValueError, match="on-time"):
        hp.plan_pattern([(i * 0.5, 0.45, 1.0) for i in range(24)])
    with pytest.raises(ValueError, match="max_rate_hz"):
        hp.plan_pattern([(0.0, 1.0, 1.0)], max_rate_hz=0.0)
