"""LSL stream metadata for semgpbd's streams: what an outlet writes, what an inlet checks.

Pure (no liblsl, no I/O): the outlet turns a :class:`StreamSpec` into the StreamInfo fields
and the ``<desc>`` tree; the inlet parses the XML header that liblsl hands over
(``StreamInfo.as_xml()``) with :func:`parse_stream_xml` and checks it with
:func:`check_emg_stream`.

The ``<desc>`` layout follows the XDF / LSL meta-data conventions
(sccn/xdf wiki "Meta-Data", the EMG and EEG entries; labstreaminglayer "Channel meta-data")::

    <desc>
      <channels>
        <channel><label>EMG1</label><unit>microvolts</unit><type>EMG</type></channel>
        ...
      </channels>
      <acquisition>
        <manufacturer>semgpbd</manufacturer><model>...</model><serial>...</serial>
        <full_scale_v>0.005</full_scale_v>
      </acquisition>
      <semgpbd><source_id>...</source_id><version>...</version><backend>emg/sim</backend></semgpbd>
    </desc>

Units: the conventions write physical units as words or symbols; an inlet accepts
``V``/``volts``, ``mV``/``millivolts``, ``uV``/``µV``/``microvolts`` (any case) and scales to
volts, because semgpbd's EmgChunk is in V (DESIGN.md, EmgSource).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

from semgpbd.errors import ProtocolError

__all__ = ["UNIT_SCALE", "unit_scale", "EMG_OUT_UNITS", "DEFAULT_EMG_UNIT", "emg_out_unit", "StreamSpec", "StreamMeta", "parse_stream_xml",
           "check_emg_stream", "emg_spec", "cc_spec", "events_spec", "CC_CHANNELS",
           "EMG_TYPE", "CC_TYPE", "EVENTS_TYPE", "FORMATS", "NUMERIC_FORMATS"]

EMG_TYPE = "EMG"
#: the CC-level stream (one sample per EMG sample, the estimator's rate)
CC_TYPE = "CC"
#: the FSM events: LSL's usual type for event marker streams
EVENTS_TYPE = "Markers"

#: channel formats by liblsl's names (StreamInfo.channel_format() codes 1..7)
FORMATS = {1: "float32", 2: "double64", 3: "string", 4: "int32", 5: "int16", 6: "int8", 7: "int64"}
NUMERIC_FORMATS = ("float32", "double64")

#: unit word → factor to volts
UNIT_SCALE: dict[str, float] = {
    "v": 1.0, "volt": 1.0, "volts": 1.0,
    "mv": 1e-3, "millivolt": 1e-3, "millivolts": 1e-3,
    "uv": 1e-6, "µv": 1e-6, "μv": 1e-6, "microvolt": 1e-6, "microvolts": 1e-6,
}

#: the CC-level stream's channels: (label, unit) — seed 000 eqs 5-10, seed 002 eqs 5, 10
CC_CHANNELS: tuple[tuple[str, str], ...] = (
    ("cc", "normalized"),        # γ ∈ [0, 1]
    ("closure", "normalized"),   # ρ_ref ∈ [-0.5, 0.5]
    ("sigma", "normalized"),     # dead-zoned closure command σ
    ("a_ext", "normalized"),     # activation of the extension synergy
    ("a_flex", "normalized"),    # activation of the flexion synergy
)


def unit_scale(unit: str) -> float:
    """Factor from ``unit`` to volts; ValueError naming the accepted units."""
    key = unit.strip().lower() if isinstance(unit, str) else None
    if key not in UNIT_SCALE:
        raise ValueError(f"unknown EMG unit {unit!r}; expected one of V, mV, uV (or volts, "
                         "millivolts, microvolts)")
    return UNIT_SCALE[key]


@dataclass(frozen=True)
class StreamSpec:
    """What an outlet declares: StreamInfo fields plus the ``<desc>`` content."""

    name: str
    type: str
    channel_format: str
    nominal_srate: float              # Hz; 0 = irregular (LSL's IRREGULAR_RATE)
    source_id: str
    channels: tuple[tuple[str, str, str], ...]   # (label, unit, type) per channel
    acquisition: dict[str, str] = field(default_factory=dict)
    semgpbd: dict[str, str] = field(default_factory=dict)

    @property
    def channel_count(self) -> int:
        return len(self.channels)


def _check_name(what: str, value: str) -> str:
    # names go into an XPath predicate of the resolver: no quotes, no control characters
    if not isinstance(value, str) or not value or "'" in value or '"' in value \
            or any(ord(c) < 32 for c in value):
        raise ValueError(f"LSL {what} must be a non-empty string without quotes, got {value!r}")
    return value


#: units an EMG outlet publishes in: (unit word written in the XML, factor from volts)
EMG_OUT_UNITS = {"microvolts": ("microvolts", 1e6), "uV": ("microvolts", 1e6), "µV": ("microvolts", 1e6),
                 "V": ("V", 1.0), "volts": ("V", 1.0)}
#: the default: the XDF meta-data conventions for EEG/EMG write the unit as "microvolts",
#: and recorders' viewers (and MNE through pyxdf) expect microvolt numbers
DEFAULT_EMG_UNIT = "microvolts"


def emg_out_unit(unit: str) -> tuple[str, float]:
    """(unit word for the XML, factor from volts) of an EMG outlet unit; ValueError otherwise."""
    try:
        return EMG_OUT_UNITS[unit]
    except (KeyError, TypeError):
        raise ValueError(f"EMG stream unit must be one of {', '.join(EMG_OUT_UNITS)}; got {unit!r}") from None


def emg_spec(*, name: str, source_id: str, channels: int, sample_rate: float,
             labels: list[str] | None = None, full_scale_v: float | None = None,
             acquisition: dict[str, str] | None = None, semgpbd: dict[str, str] | None = None,
             unit: str = DEFAULT_EMG_UNIT) -> StreamSpec:
    """The raw EMG stream: float32, one channel per electrode, type EMG, in ``unit``
    (microvolts by default, or V)."""
    word, _ = emg_out_unit(unit)
    _check_name("stream name", name)
    _check_name("source_id", source_id)
    if isinstance(channels, bool) or not isinstance(channels, int) or not 1 <= channels <= 1024:
        raise ValueError(f"channels must be an integer in [1, 1024], got {channels!r}")
    if not (isinstance(sample_rate, (int, float)) and math.isfinite(sample_rate) and sample_rate > 0):
        raise ValueError(f"sample_rate must be a finite rate > 0 Hz, got {sample_rate!r}")
    labels = list(labels) if labels is not None else [f"EMG{i + 1}" for i in range(channels)]
    if len(labels) != channels:
        raise ValueError(f"{len(labels)} channel labels for {channels} channels")
    acq = {"manufacturer": "semgpbd"}
    if full_scale_v is not None:
        acq["full_scale_v"] = repr(float(full_scale_v))
    acq.update(acquisition or {})
    return StreamSpec(name=name, type=EMG_TYPE, channel_format="float32", nominal_srate=float(sample_rate),
                      source_id=source_id, channels=tuple((lab, word, EMG_TYPE) for lab in labels),
                      acquisition=acq, semgpbd=dict(semgpbd or {}))


def cc_spec(*, name: str, source_id: str, sample_rate: float, semgpbd: dict[str, str] | None = None) -> StreamSpec:
    """The CC-level stream: γ, ρ_ref, σ, a_ext, a_flex per EMG sample (float32)."""
    _check_name("stream name", name)
    _check_name("source_id", source_id)
    return StreamSpec(name=name, type=CC_TYPE, channel_format="float32", nominal_srate=float(sample_rate),
                      source_id=source_id, channels=tuple((lab, unit, "CC") for lab, unit in CC_CHANNELS),
                      acquisition={"manufacturer": "semgpbd"}, semgpbd=dict(semgpbd or {}))


def events_spec(*, name: str, source_id: str, semgpbd: dict[str, str] | None = None) -> StreamSpec:
    """The programming-FSM events: one string channel, irregular rate, a JSON object per event."""
    _check_name("stream name", name)
    _check_name("source_id", source_id)
    return StreamSpec(name=name, type=EVENTS_TYPE, channel_format="string", nominal_srate=0.0,
                      source_id=source_id, channels=(("event", "json", "Marker"),),
                      acquisition={"manufacturer": "semgpbd"}, semgpbd=dict(semgpbd or {}))


@dataclass(frozen=True)
class StreamMeta:
    """What a resolved stream declares (from its XML header); ``labels``/``units``/``types``
    have one entry per ``<channel>`` in ``<desc><channels>`` (empty when it has none)."""

    name: str
    type: str
    channel_count: int
    channel_format: str
    nominal_srate: float
    source_id: str
    hostname: str
    uid: str
    labels: tuple[str, ...] = ()
    units: tuple[str, ...] = ()
    types: tuple[str, ...] = ()
    acquisition: dict[str, str] = field(default_factory=dict)
    semgpbd: dict[str, str] = field(default_factory=dict)

    def describe(self) -> str:
        return (f"'{self.name}' (type {self.type!r}, {self.channel_count} x {self.channel_format} "
                f"at {self.nominal_srate:g} Hz, source_id {self.source_id!r} on {self.hostname or '?'})")


def _text(node: ET.Element | None, tag: str) -> str:
    child = node.find(tag) if node is not None else None
    return (child.text or "").strip() if child is not None else ""


def parse_stream_xml(xml: str) -> StreamMeta:
    """The header of a stream as liblsl gives it (``StreamInfo.as_xml()``); ProtocolError when
    it is not a well-formed ``<info>`` document with numeric channel count and rate."""
    if not isinstance(xml, str) or not xml.strip():
        raise ProtocolError("LSL stream header is empty; expected an <info> XML document")
    if "<!DOCTYPE" in xml or "<!ENTITY" in xml:  # never expand entities from the network
        raise ProtocolError("LSL stream header declares a DOCTYPE/ENTITY; refusing it")
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise ProtocolError(f"LSL stream header is not well-formed XML: {exc}") from None
    if root.tag != "info":
        raise ProtocolError(f"LSL stream header has root <{root.tag}>; expected <info>")
    try:
        count = int(_text(root, "channel_count"))
        srate = float(_text(root, "nominal_srate"))
    except ValueError:
        raise ProtocolError(f"LSL stream header has a non-numeric channel_count "
                            f"{_text(root, 'channel_count')!r} or nominal_srate "
                            f"{_text(root, 'nominal_srate')!r}") from None
    if count < 1 or not math.isfinite(srate) or srate < 0:
        raise ProtocolError(f"LSL stream header declares {count} channels at {srate} Hz; "
                            "expected >= 1 channel and a rate >= 0")
    desc = root.find("desc")
    chans = desc.findall("channels/channel") if desc is not None else []
    acq = desc.find("acquisition") if desc is not None else None
    own = desc.find("semgpbd") if desc is not None else None
    return StreamMeta(
        name=_text(root, "name"), type=_text(root, "type"), channel_count=count,
        channel_format=_text(root, "channel_format"), nominal_srate=srate,
        source_id=_text(root, "source_id"), hostname=_text(root, "hostname"), uid=_text(root, "uid"),
        labels=tuple(_text(c, "label") for c in chans), units=tuple(_text(c, "unit") for c in chans),
        types=tuple(_text(c, "type") for c in chans),
        acquisition={c.tag: (c.text or "").strip() for c in acq} if acq is not None else {},
        semgpbd={c.tag: (c.text or "").strip() for c in own} if own is not None else {})


def check_emg_stream(meta: StreamMeta, *, channels: int | None = None, sample_rate: float | None = None,
                     unit: str | None = None) -> float:
    """Check a stream can be read as EMG; returns the factor from its unit to volts.

    ``channels``/``sample_rate``: what the configuration expects (None: take the stream's);
    ``unit``: the unit to assume when the stream declares none (an explicit unit always wins
    over none, a declared unit must agree with it). ProtocolError saying what was expected
    and what the stream declares.
    """
    where = meta.describe()
    if meta.channel_format not in NUMERIC_FORMATS:
        raise ProtocolError(f"LSL stream {where} carries {meta.channel_format} samples; emg/lsl reads "
                            f"float32 or double64 EMG in volts. Point it at the EMG stream (name, "
                            "type or source_id)")
    if channels is not None and meta.channel_count != channels:
        raise ProtocolError(f"LSL stream {where} has {meta.channel_count} channels; the configuration "
                            f"expects {channels} (devices.emg.options.channels)")
    if meta.nominal_srate <= 0:
        raise ProtocolError(f"LSL stream {where} has an irregular rate; EMG needs a nominal "
                            "sample rate > 0 Hz")
    if sample_rate is not None and abs(meta.nominal_srate - sample_rate) > 1e-6 * sample_rate:
        raise ProtocolError(f"LSL stream {where} runs at {meta.nominal_srate:g} Hz; the configuration "
                            f"expects {sample_rate:g} Hz (devices.emg.options.sample_rate)")
    declared = {u for u in meta.units if u}
    if meta.units and len(meta.units) != meta.channel_count:
        raise ProtocolError(f"LSL stream {where} describes {len(meta.units)} channels in "
                            f"<desc><channels> but has {meta.channel_count}")
    if len(declared) > 1:
        raise ProtocolError(f"LSL stream {where} mixes channel units {sorted(declared)}; emg/lsl needs "
                            "one unit for all EMG channels")
    if declared:
        (got,) = declared
        try:
            scale = unit_scale(got)
        except ValueError:
            raise ProtocolError(f"LSL stream {where} declares channel unit {got!r}; emg/lsl understands "
                                "V, mV and uV (volts, millivolts, microvolts)") from None
        if unit is not None and unit_scale(unit) != scale:
            raise ProtocolError(f"LSL stream {where} declares unit {got!r} but the configuration says "
                                f"{unit!r} (devices.emg.options.unit); remove the option or fix the outlet")
        return scale
    if unit is None:
        raise ProtocolError(f"LSL stream {where} declares no channel units; say what it sends with "
                            "devices.emg.options.unit = \"V\" (or \"mV\", \"uV\")")
    return unit_scale(unit)
