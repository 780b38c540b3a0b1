"""Coin-bracelet codec: byte-exact vectors, round trips, resynchronisation and fuzzing."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semgpbd.errors import ProtocolError
from semgpbd_vibro import coin_protocol as cp


def crc8_bitwise(data: bytes) -> int:
    """CRC-8/SMBUS written out bit by bit, independently of the table in the codec."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


# -- checksum ---------------------------------------------------------------------------------
def test_crc8_check_value_of_the_catalogue():
    assert cp.crc8(b"123456789") == 0xF4  # CRC-8/SMBUS check value
    assert cp.crc8(b"") == 0x00
    assert "crc8(b\"123456789\") == 0xF4" in cp.__doc__


@given(st.binary(max_size=300))
def test_crc8_table_matches_the_bitwise_definition(data):
    assert cp.crc8(data) == crc8_bitwise(data)


# -- byte-exact vectors (the same ones as in the module docstring) ------------------------------
VECTORS = [
    (lambda: cp.encode_set_intensity(seq=1, level=128), "a5 01 01 01 80 e1"),
    (lambda: cp.encode_pulse(seq=2, level=255, duration_ms=250), "a5 02 02 03 ff fa 00 11"),
    (lambda: cp.encode_stop(seq=3), "a5 03 04 00 e9"),
    (lambda: cp.encode_identify(seq=4), "a5 04 05 00 ea"),
    (lambda: cp.encode_play(seq=5, pulses=[(0, 250, 255), (500, 250, 255)]),
     "a5 05 03 0c 00 02 00 00 fa 00 ff f4 01 fa 00 ff 38"),
    (lambda: cp.encode_ack(seq=1, command=0x01), "a5 01 80 01 01 0f"),
    (lambda: cp.encode_nack(seq=2, command=0x02, error=0x06), "a5 02 81 02 02 06 0d"),
]


@pytest.mark.parametrize("encode, expected", VECTORS)
def test_known_commands_encode_to_the_documented_bytes(encode, expected):
    frame = encode()
    assert frame.hex(" ") == expected
    assert frame[-1] == crc8_bitwise(frame[1:-1])  # the CRC covers SEQ..PAYLOAD, not SYNC
    assert expected in " ".join(cp.__doc__.split())  # the docs and the code agree


def test_vectors_decode_back_to_their_commands():
    assert cp.decode_command(cp.decode_frame(bytes.fromhex("a501010180e1"))) == cp.SetIntensity(1, 128)
    assert cp.decode_command(cp.decode_frame(bytes.fromhex("a5020203fffa0011"))) == cp.PulseCommand(2, 255, 250)
    play = cp.decode_command(cp.decode_frame(bytes.fromhex("a505030c00020000fa00fff401fa00ff38")))
    assert play == cp.Play(5, (cp.WirePulse(0, 250, 255), cp.WirePulse(500, 250, 255)), append=False)
    assert cp.decode_reply(cp.decode_frame(bytes.fromhex("a5018001010f"))) == cp.Ack(1, 0x01, b"")
    nack = cp.decode_reply(cp.decode_frame(bytes.fromhex("a50281020206" "0d")))
    assert nack == cp.Nack(2, 0x02, 0x06) and nack.error_name == "MOTOR_FAULT"


def test_decode_frame_refuses_a_flipped_bit_short_frames_and_wrong_length():
    good = cp.encode_set_intensity(1, 128)
    for i in range(1, len(good)):
        bad = bytearray(good)
        bad[i] ^= 0x10
        with pytest.raises(ProtocolError):
            cp.decode_frame(bytes(bad))
    with pytest.raises(ProtocolError, match="too short"):
        cp.decode_frame(b"\xa5\x01")
    with pytest.raises(ProtocolError, match="0xA5"):
        cp.decode_frame(b"\x00" + good[1:])
    with pytest.raises(ProtocolError, match="length"):
        cp.decode_frame(good + b"\x00")


# -- values -----------------------------------------------------------------------------------
def test_intensity_maps_to_levels_half_up_and_back():
    assert [cp.level_from_intensity(x) for x in (0.0, 0.5, 1.0, 1 / 255, 0.999)] == [0, 128, 255, 1, 255]
    levels = [cp.level_from_intensity(i / 1000) for i in range(1001)]
    assert levels == sorted(levels)
    for level in range(256):
        assert cp.level_from_intensity(cp.intensity_from_level(level)) == level
    for bad in (math.nan, -0.01, 1.01, math.inf):
        with pytest.raises(ValueError, match=r"\[0, 1\]"):
            cp.level_from_intensity(bad)


def test_pattern_pulses_round_to_ms_without_overlapping():
    wire = cp.pattern_to_pulses([(0.0, 0.2504, 1.0), (0.2504, 0.2502, 0.5), (1.0, 0.0, 0.2)])
    assert wire == [cp.WirePulse(0, 250, 255), cp.WirePulse(250, 251, 128), cp.WirePulse(1000, 0, 51)]
    cp.encode_play(0, wire)  # still a valid, non-overlapping list
    with pytest.raises(ValueError, match="65.535"):
        cp.pattern_to_pulses([(60.0, 6.0, 1.0)])


def test_encoders_refuse_out_of_range_fields():
    with pytest.raises(ValueError, match="level"):
        cp.encode_set_intensity(0, 256)
    with pytest.raises(ValueError, match="seq"):
        cp.encode_stop(-1)
    with pytest.raises(ValueError, match="duration_ms"):
        cp.encode_pulse(0, 10, 70000)
    with pytest.raises(ValueError, match="at most 16"):
        cp.encode_play(0, [(i * 10, 5, 1) for i in range(17)])
    with pytest.raises(ValueError, match="overlap"):
        cp.encode_play(0, [(0, 100, 1), (50, 100, 1)])
    with pytest.raises(ValueError, match="48"):
        cp.encode_identify_data(cp.IdentifyInfo(1, 64, 16, "m" * 40, "f" * 10, "s"))
    with pytest.raises(ValueError, match="ASCII"):
        cp.encode_identify_data(cp.IdentifyInfo(1, 64, 16, "modèle", "1", "s"))


def test_bad_commands_carry_the_nack_code_the_bracelet_answers():
    cases = [
        (cp.Frame(1, 0x7E, b""), 0x02),                      # UNKNOWN_COMMAND
        (cp.Frame(1, cp.CMD_SET_INTENSITY, b""), 0x03),      # BAD_LENGTH
        (cp.Frame(1, cp.CMD_STOP, b"\x00"), 0x03),
        (cp.Frame(1, cp.CMD_PLAY, b"\x02\x00"), 0x04),       # BAD_VALUE: unknown flag bit
        (cp.Frame(1, cp.CMD_PLAY, b"\x00\x11" + bytes(85)), 0x04),  # 17 pulses
        (cp.Frame(1, cp.CMD_PLAY, b"\x00\x02" + bytes(5)), 0x03),   # says 2, carries 1
        (cp.Frame(1, cp.CMD_PLAY, b"\x00\x02" + bytes.fromhex("0000640001") + bytes.fromhex("3200640001")), 0x04),
    ]
    for frame, code in cases:
        with pytest.raises(cp.CommandError) as info:
            cp.decode_command(frame)
        assert isinstance(info.value, ProtocolError) and info.value.code == code, frame
    assert cp.error_name(0x05) == "QUEUE_FULL" and cp.error_name(0x42) == "UNKNOWN_0x42"


def test_replies_that_are_not_replies_are_protocol_errors():
    with pytest.raises(ProtocolError, match="looped back"):
        cp.decode_reply(cp.Frame(1, cp.CMD_STOP, b""))
    with pytest.raises(ProtocolError):
        cp.decode_reply(cp.Frame(1, cp.REPLY_ACK, b""))
    with pytest.raises(ProtocolError):
        cp.decode_reply(cp.Frame(1, cp.REPLY_NACK, b"\x01"))
    with pytest.raises(ProtocolError):
        cp.decode_identify_data(b"\x01\x40\x10model\x00fw")  # two strings, not three
    with pytest.raises(ProtocolError, match="ASCII"):
        cp.decode_identify_data(b"\x01\x40\x10m\xff\x00f\x00s")


def test_identify_data_round_trip():
    info = cp.IdentifyInfo(1, 64, 16, "coin-bracelet", "2.1.0", "SN42")
    data = cp.encode_identify_data(info)
    assert data == b"\x01\x40\x10coin-bracelet\x002.1.0\x00SN42"
    assert cp.decode_identify_data(data) == info
    ack = cp.decode_reply(cp.decode_frame(cp.encode_ack(9, cp.CMD_IDENTIFY, data)))
    assert ack.command == cp.CMD_IDENTIFY and cp.decode_identify_data(ack.data) == info
    assert len(cp.encode_ack(0, cp.CMD_IDENTIFY, cp.encode_identify_data(
        cp.IdentifyInfo(1, 64, 16, "m" * 30, "f" * 10, "s" * 6)))) - 5 <= cp.MAX_REPLY_PAYLOAD


# -- round trips ------------------------------------------------------------------------------
seqs = st.integers(0, 255)
levels = st.integers(0, 255)


@st.composite
def pulse_lists(draw, max_size=cp.MAX_PULSES_PER_FRAME):
    n = draw(st.integers(0, max_size))
    t, out = 0, []
    for _ in range(n):
        t += draw(st.integers(0, 2000))
        d = draw(st.integers(0, 2000))
        if t + d > 0xFFFF:
            break
        out.append(cp.WirePulse(t, d, draw(levels)))
        t += d
    return tuple(out)


commands = st.one_of(
    st.builds(cp.SetIntensity, seqs, levels),
    st.builds(cp.PulseCommand, seqs, levels, st.integers(0, 0xFFFF)),
    st.builds(cp.Play, seqs, pulse_lists(), st.booleans()),
    st.builds(cp.Stop, seqs),
    st.builds(cp.Identify, seqs),
)


@given(commands)
def test_every_command_round_trips(cmd):
    frame = cp.encode_command(cmd)
    assert cp.decode_command(cp.decode_frame(frame)) == cmd


@given(st.lists(commands, max_size=8), st.integers(1, 7))
def test_the_streaming_decoder_reassembles_frames_fed_in_any_pieces(cmds, step):
    stream = b"".join(cp.encode_command(c) for c in cmds)
    dec = cp.FrameDecoder()
    got = []
    for i in range(0, len(stream), step):
        dec.feed(stream[i:i + step])
        while (f := dec.next_frame()) is not None:
            got.append(cp.decode_command(f))
    assert got == cmds and dec.buffered == 0 and dec.errors == 0


# -- resynchronisation ------------------------------------------------------------------------
def drain(dec: cp.FrameDecoder) -> tuple[list[cp.Frame], int]:
    frames, errors = [], 0
    for _ in range(10_000):  # each call consumes bytes or returns None: this cannot spin
        try:
            f = dec.next_frame()
        except ProtocolError:
            errors += 1
            continue
        if f is None:
            return frames, errors
        frames.append(f)
    raise AssertionError("decoder did not settle")


def test_garbage_before_a_frame_raises_once_then_the_frame_comes_out():
    dec = cp.FrameDecoder()
    dec.feed(b"\x00\x13\x37noise" + cp.encode_ack(7, cp.CMD_STOP))
    with pytest.raises(ProtocolError, match="garbage"):
        dec.next_frame()
    assert dec.next_frame() == cp.Frame(7, cp.REPLY_ACK, bytes((cp.CMD_STOP,)))
    assert dec.next_frame() is None and dec.discarded == 8


def test_a_corrupted_frame_raises_once_and_the_next_good_frame_is_found():
    bad = bytearray(cp.encode_ack(1, cp.CMD_PLAY))
    bad[-1] ^= 0xFF
    dec = cp.FrameDecoder()
    dec.feed(bytes(bad) + cp.encode_ack(2, cp.CMD_PLAY))
    with pytest.raises(ProtocolError, match="CRC"):
        dec.next_frame()
    # the tail of the bad frame is skipped silently (one error per bad stretch)
    assert dec.next_frame() == cp.Frame(2, cp.REPLY_ACK, bytes((cp.CMD_PLAY,)))
    assert dec.errors == 1


def test_a_good_frame_behind_a_false_sync_is_still_found():
    # A5 then a LEN of 40: the decoder first waits for 45 bytes, which swallow the real frame;
    # the CRC then fails, and the rescan from the next byte finds it. The 40 filler bytes
    # after it are a second stretch of garbage (a second error).
    dec = cp.FrameDecoder()
    good = cp.encode_nack(3, cp.CMD_PULSE, 0x07)
    dec.feed(b"\xa5\x00\x00\x28" + good)
    assert dec.next_frame() is None  # still waiting for the false frame's 45 bytes
    dec.feed(bytes(40))
    frames, errors = drain(dec)
    assert errors == 2 and frames == [cp.Frame(3, cp.REPLY_NACK, bytes((cp.CMD_PULSE, 0x07)))]
    assert dec.buffered == 0


def test_a_length_above_the_limit_is_refused_at_once():
    dec = cp.FrameDecoder(max_payload=cp.MAX_REPLY_PAYLOAD)
    dec.feed(b"\xa5\x01\x80\xff" + cp.encode_ack(4, cp.CMD_STOP))
    with pytest.raises(ProtocolError, match="LEN 255"):
        dec.next_frame()
    assert dec.next_frame() == cp.Frame(4, cp.REPLY_ACK, bytes((cp.CMD_STOP,)))


def test_discard_partial_drops_a_frame_that_never_completed():
    dec = cp.FrameDecoder()
    dec.feed(cp.encode_ack(1, cp.CMD_STOP)[:3])  # truncated reply, then a timeout
    assert dec.next_frame() is None and dec.buffered == 3
    assert dec.discard_partial() == 1
    dec.feed(cp.encode_ack(2, cp.CMD_STOP))
    assert dec.next_frame() == cp.Frame(2, cp.REPLY_ACK, bytes((cp.CMD_STOP,)))  # no error for the tail
    assert dec.discard_partial() == 0


# -- fuzzing: only ProtocolError or nothing; never another exception; never a hang ------------
@settings(max_examples=300)
@given(st.binary(max_size=600), st.integers(1, 64), st.sampled_from([0, cp.MAX_REPLY_PAYLOAD, 255]))
def test_random_bytes_give_only_protocol_errors_or_nothing(data, step, max_payload):
    dec = cp.FrameDecoder(max_payload=max_payload)
    frames = []
    for i in range(0, len(data), step):
        dec.feed(data[i:i + step])
        f, _ = drain(dec)
        frames += f
    for f in frames:  # whatever came out is a frame with a valid CRC
        assert cp.decode_frame(cp.encode_frame(f.seq, f.type, f.payload)) == f
    assert dec.buffered <= 5 + 255


@given(st.lists(st.tuples(commands, st.binary(max_size=12).map(lambda b: b.replace(b"\xa5", b""))),
                min_size=1, max_size=6))
def test_every_frame_survives_garbage_between_frames(items):
    dec = cp.FrameDecoder()
    got, errors = [], 0
    for cmd, junk in items:
        dec.feed(junk + cp.encode_command(cmd))
        frames, e = drain(dec)
        got += [cp.decode_command(f) for f in frames]
        errors += e
    assert got == [c for c, _ in items]
    assert errors == sum(1 for _, junk in items if junk)  # one error per garbage stretch


@st.composite
def mutated_streams(draw):
    cmds = draw(st.lists(commands, min_size=1, max_size=6))
    stream = bytearray(b"".join(cp.encode_command(c) for c in cmds))
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["flip", "insert", "delete", "truncate"]))
        if not stream:
            break
        i = draw(st.integers(0, len(stream) - 1))
        if op == "flip":
            stream[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "insert":
            stream[i:i] = draw(st.binary(min_size=1, max_size=8))
        elif op == "delete":
            del stream[i]
        else:
            del stream[i:]
    return cmds, bytes(stream)


@settings(max_examples=300)
@given(mutated_streams())
def test_mutated_frames_give_only_protocol_errors_and_valid_frames(case):
    _, stream = case
    dec = cp.FrameDecoder()
    dec.feed(stream)
    frames, _ = drain(dec)
    for f in frames:
        try:
            cp.decode_command(f)
        except ProtocolError:
            pass


@settings(max_examples=300)
@given(seqs, st.integers(0, 255), st.binary(max_size=255))
def test_decoding_any_frame_body_raises_only_protocol_errors(seq, type_, payload):
    frame = cp.Frame(seq, type_, payload)
    for decode in (cp.decode_command, cp.decode_reply):
        try:
            decode(frame)
        except ProtocolError:
            pass
    try:
        cp.decode_identify_data(payload)
    except ProtocolError:
        pass
    try:
        cp.decode_frame(payload)
    except ProtocolError:
        pass


@given(commands, st.binary(max_size=4).map(lambda b: b.replace(b"\xa5", b"")))
def test_wanted_reads_never_go_past_the_frame_being_received(cmd, junk):
    # pyserial's read(n) blocks until n bytes: asking for wanted() must never wait for bytes
    # beyond the end of the reply that is coming.
    stream = junk + cp.encode_command(cmd)
    dec = cp.FrameDecoder()
    pos = 0
    while True:
        n = dec.wanted()
        assert n >= 1 and (pos + n <= len(stream) or pos >= len(stream))
        dec.feed(stream[pos:pos + n])
        pos += n
        try:
            frame = dec.next_frame()
        except ProtocolError:
            continue
        if frame is not None:
            break
    assert pos == len(stream) and cp.decode_command(frame) == cmd
