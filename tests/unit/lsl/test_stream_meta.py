"""Stream metadata: what the outlet declares (read back through real liblsl) and the inlet's checks."""

from __future__ import annotations

import pytest
from hypothesis import given, settings, strategies as st

from semgpbd.errors import ProtocolError

from semgpbd_lsl.stream_meta import (CC_CHANNELS, check_emg_stream, emg_spec, parse_stream_xml,
                                     unit_scale)


@pytest.fixture(autouse=True)
def _loopback(lsl_loopback):
    return lsl_loopback


def _xml_of(spec) -> str:
    from semgpbd_lsl.outlet import make_outlet

    outlet = make_outlet(spec)
    try:
        return outlet.get_info().as_xml()
    finally:
        del outlet


def test_emg_outlet_header_follows_the_xdf_channel_conventions():
    spec = emg_spec(name="meta-emg", source_id="sid-1", channels=8, sample_rate=1000.0,
                    full_scale_v=5e-3, acquisition={"model": "m"}, semgpbd={"backend": "emg/sim"})
    meta = parse_stream_xml(_xml_of(spec))
    assert (meta.name, meta.type, meta.channel_count, meta.channel_format) == ("meta-emg", "EMG", 8, "float32")
    assert meta.nominal_srate == 1000.0 and meta.source_id == "sid-1"
    assert meta.labels == tuple(f"EMG{i}" for i in range(1, 9))
    assert meta.units == ("microvolts",) * 8 and meta.types == ("EMG",) * 8
    assert meta.acquisition["manufacturer"] == "semgpbd" and meta.acquisition["model"] == "m"
    assert float(meta.acquisition["full_scale_v"]) == 5e-3
    assert meta.semgpbd == {"source_id": "sid-1", "backend": "emg/sim"}
    assert check_emg_stream(meta, channels=8, sample_rate=1000.0) == 1e-6  # microvolts -> V


def test_cc_and_event_outlets_declare_their_channels():
    from semgpbd_lsl.outlet import CcOutlet, EventOutlet

    cc, ev = CcOutlet("meta-cc", sample_rate=500.0), EventOutlet("meta-ev")
    try:
        m = parse_stream_xml(cc.outlet.get_info().as_xml())
        assert m.type == "CC" and m.labels == tuple(c[0] for c in CC_CHANNELS) and m.nominal_srate == 500.0
        e = parse_stream_xml(ev.outlet.get_info().as_xml())
        assert (e.type, e.channel_format, e.nominal_srate, e.channel_count) == ("Markers", "string", 0.0, 1)
    finally:
        cc.close()
        ev.close()


def _meta(**kw):
    base = dict(name="s", type="EMG", channel_count=8, channel_format="float32", nominal_srate=1000.0,
                source_id="x", hostname="h", uid="u", labels=("a",) * 8, units=("V",) * 8)
    base.update(kw)
    from semgpbd_lsl.stream_meta import StreamMeta

    return StreamMeta(**base)


@pytest.mark.parametrize("kw, expect, match", [
    (dict(channel_format="int16"), {}, "int16 samples"),
    (dict(channel_format="string"), {}, "string samples"),
    (dict(channel_count=4, units=("V",) * 4), {"channels": 8}, "has 4 channels; the configuration expects 8"),
    (dict(nominal_srate=0.0), {}, "irregular rate"),
    (dict(nominal_srate=250.0), {"sample_rate": 1000.0}, "250 Hz; the configuration expects 1000 Hz"),
    (dict(units=("ohm",) * 8), {}, "unit 'ohm'"),
    (dict(units=("V",) * 4 + ("mV",) * 4), {}, "mixes channel units"),
    (dict(units=()), {}, "declares no channel units"),
    (dict(units=("V",) * 8), {"unit": "uV"}, "declares unit 'V' but the configuration says 'uV'"),
])
def test_wrong_metadata_is_refused_with_what_differs(kw, expect, match):
    with pytest.raises(ProtocolError, match=match):
        check_emg_stream(_meta(**kw), **expect)


@pytest.mark.parametrize("unit, scale", [("V", 1.0), ("volts", 1.0), ("mV", 1e-3), ("microvolts", 1e-6),
                                         ("uV", 1e-6), ("µV", 1e-6)])
def test_declared_units_scale_to_volts(unit, scale):
    assert check_emg_stream(_meta(units=(unit,) * 8)) == scale
    assert unit_scale(unit) == scale


def test_a_stream_without_units_needs_the_unit_option():
    assert check_emg_stream(_meta(units=()), unit="mV") == 1e-3


def test_bad_spec_arguments_are_refused():
    with pytest.raises(ValueError, match="quotes"):
        emg_spec(name="a'b", source_id="x", channels=8, sample_rate=1000.0)
    with pytest.raises(ValueError, match="channels"):
        emg_spec(name="a", source_id="x", channels=0, sample_rate=1000.0)
    with pytest.raises(ValueError, match="sample_rate"):
        emg_spec(name="a", source_id="x", channels=8, sample_rate=float("nan"))
    with pytest.raises(ValueError, match="unit"):
        unit_scale("furlongs")


@pytest.mark.parametrize("xml, match", [
    ("", "empty"), ("<info><name>", "well-formed"), ("<foo/>", "root <foo>"),
    ("<info><channel_count>x</channel_count><nominal_srate>1</nominal_srate></info>", "non-numeric"),
    ("<info><channel_count>0</channel_count><nominal_srate>1</nominal_srate></info>", "0 channels"),
    ('<!DOCTYPE info [<!ENTITY a "b">]><info/>', "DOCTYPE"),
])
def test_malformed_headers_are_protocol_errors(xml, match):
    with pytest.raises(ProtocolError, match=match):
        parse_stream_xml(xml)


_GOOD = ("<info><name>n</name><type>EMG</type><channel_count>2</channel_count>"
         "<channel_format>float32</channel_format><nominal_srate>100</nominal_srate>"
         "<desc><channels><channel><label>a</label><unit>V</unit></channel>"
         "<channel><label>b</label><unit>V</unit></channel></channels></desc></info>")


@settings(max_examples=250, deadline=None)
@given(st.one_of(st.text(max_size=300),
                 st.tuples(st.integers(0, len(_GOOD)), st.integers(0, len(_GOOD)), st.text(max_size=20))
                 .map(lambda x: _GOOD[:x[0]] + x[2] + _GOOD[x[1]:])))
def test_fuzzed_headers_raise_only_protocol_errors(xml):
    try:
        meta = parse_stream_xml(xml)
    except ProtocolError:
        return
    try:
        check_emg_stream(meta, unit="V")
    except ProtocolError:
        pass


@pytest.mark.parametrize("unit, word", [("microvolts", "microvolts"), ("uV", "microvolts"), ("V", "V")])
def test_the_emg_unit_is_microvolts_by_default_or_volts_on_request(unit, word):
    spec = emg_spec(name="u-emg", source_id="sid-u", channels=2, sample_rate=500.0, unit=unit)
    assert parse_stream_xml(_xml_of(spec)).units == (word, word)
    assert emg_spec(name="d", source_id="sid-d", channels=1, sample_rate=500.0).channels[0][1] == "microvolts"


def test_an_unknown_emg_unit_is_refused():
    with pytest.raises(ValueError, match="unit must be one of"):
        emg_spec(name="u-emg", source_id="sid-u", channels=2, sample_rate=500.0, unit="mV-ish")
