"""Dynamixel Protocol 1.0 and the RX-24F control table: a pure codec (no I/O).

Wire facts (docs/protocols/dynamixel.md; ROBOTIS DynamixelSDK ``protocol1_packet_handler.py`` /
``robotis_def.py``, dynamixel-workbench ``dynamixel_item.cpp`` items_RX):

- instruction packet ``FF FF ID LEN INST P… CHK``, status packet ``FF FF ID LEN ERR P… CHK``,
  LEN = number of parameters + 2, ``CHK = ~(ID + LEN + INST|ERR + ΣP) & 0xFF``;
- IDs 0–253 answer, 0xFE (254) is the broadcast ID and gets no status;
- instructions PING 0x01, READ 0x02 (address, length), WRITE 0x03 (address, data…),
  REG_WRITE 0x04, ACTION 0x05, FACTORY_RESET 0x06, SYNC_WRITE 0x83
  (``FF FF FE LEN 83 addr n {id, data×n}… CHK``, LEN = (n+1)·N + 4);
- status error bits 0x01 input voltage, 0x02 angle limit, 0x04 overheat, 0x08 out of range,
  0x10 checksum, 0x20 overload, 0x40 instruction; bit 7 is unused and an error byte above
  0x7F is refused (as the SDK's ``rxPacket`` does).

Test vectors (docs/protocols/dynamixel.md): ping ID 1 ``ff ff 01 02 01 fb``; read present position
``ff ff 01 04 02 24 02 d2``; goal position 512 ``ff ff 01 05 03 1e 00 02 d6``; torque on
``ff ff 01 04 03 18 01 de``.

Decoding a byte stream: :class:`StatusDecoder` (servo → host) and
:class:`InstructionDecoder` (host → servo, used by the emulator) hunt for the ``FF FF``
header, check the header's ID / LEN / ERR for sanity before waiting for the rest (a bogus
length must not make them wait for bytes that never come), verify the checksum and hand out
whole packets. A checksum mismatch raises :class:`~semgpbd.errors.ProtocolError` once; the
decoder then resynchronises by itself on the next good packet (the bad packet's first
header byte is dropped and the hunt restarts from the next byte). Garbage between packets
and implausible headers are skipped and counted, not raised.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Mapping, NamedTuple

from semgpbd.errors import ProtocolError

__all__ = [
    "HEADER", "BROADCAST_ID", "MAX_ID", "PING", "READ", "WRITE", "REG_WRITE", "ACTION",
    "FACTORY_RESET", "SYNC_WRITE", "BULK_READ", "INSTRUCTION_NAMES", "ERROR_BITS",
    "checksum", "encode_instruction", "encode_status", "encode_ping", "encode_read",
    "encode_write", "encode_reg_write", "encode_action", "encode_sync_write", "error_names",
    "StatusPacket", "InstructionPacket", "StatusDecoder", "InstructionDecoder",
    "ControlItem", "RX24F_MODEL_NUMBER", "RX24F_TABLE", "RX24F_TABLE_SIZE", "item",
    "encode_value", "decode_value", "POSITION_MAX", "RAD_PER_TICK", "ticks_to_rad",
    "rad_to_ticks", "RPM_PER_UNIT", "speed_units_to_rad_s", "rad_s_to_speed_units",
    "decode_direction_magnitude", "encode_direction_magnitude", "load_fraction",
    "voltage_from_raw", "baud_from_value", "value_from_baud", "COMPLIANCE_SLOPE_STEPS",
]

HEADER = b"\xff\xff"
BROADCAST_ID = 0xFE
MAX_ID = 0xFD  # 253: the highest ID a servo can have (and answer from)

PING = 0x01
READ = 0x02
WRITE = 0x03
REG_WRITE = 0x04
ACTION = 0x05
FACTORY_RESET = 0x06
SYNC_WRITE = 0x83
BULK_READ = 0x92  # MX series only in 1.0 (docs/protocols/dynamixel.md [verify]); not sent by this package

INSTRUCTION_NAMES: dict[int, str] = {PING: "PING", READ: "READ", WRITE: "WRITE", REG_WRITE: "REG_WRITE",
                                     ACTION: "ACTION", FACTORY_RESET: "FACTORY_RESET",
                                     SYNC_WRITE: "SYNC_WRITE", BULK_READ: "BULK_READ"}

#: status error bits → the names the ROBOTIS e-manual / SDK give them (docs/protocols/dynamixel.md)
ERROR_BITS: dict[int, str] = {
    0x01: "input voltage",
    0x02: "angle limit",
    0x04: "overheat",
    0x08: "out of range",
    0x10: "checksum",
    0x20: "overload",
    0x40: "instruction",
}

#: the longest LEN a packet may carry (the SDK's TX/RXPACKET_MAX_LEN)
MAX_LENGTH = 250


def checksum(body: bytes | bytearray | Iterable[int]) -> int:
    """``~(ID + LEN + INST/ERR + ΣP) & 0xFF`` over ``body`` (the bytes after ``FF FF``)."""
    return ~sum(body) & 0xFF


def _check_id(dxl_id: int, *, broadcast: bool) -> int:
    if isinstance(dxl_id, bool) or not isinstance(dxl_id, int):
        raise ValueError(f"servo id must be an integer 0..{MAX_ID}, got {dxl_id!r}")
    top = BROADCAST_ID if broadcast else MAX_ID
    if not 0 <= dxl_id <= top:
        raise ValueError(f"servo id must be in 0..{MAX_ID}" + (" (or 254, broadcast)" if broadcast else "")
                         + f", got {dxl_id}")
    return dxl_id


def _check_byte(name: str, v: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 0xFF:
        raise ValueError(f"{name} must be a byte 0..255, got {v!r}")
    return v


def encode_instruction(dxl_id: int, instruction: int, params: bytes | bytearray = b"") -> bytes:
    """``FF FF ID LEN INST P… CHK`` (LEN = len(params) + 2)."""
    _check_id(dxl_id, broadcast=True)
    _check_byte("instruction", instruction)
    params = bytes(params)
    if len(params) + 2 > MAX_LENGTH:
        raise ValueError(f"a packet carries at most {MAX_LENGTH - 2} parameter bytes, got {len(params)}")
    body = bytes((dxl_id, len(params) + 2, instruction)) + params
    return HEADER + body + bytes((checksum(body),))


def encode_status(dxl_id: int, error: int = 0, params: bytes | bytearray = b"") -> bytes:
    """``FF FF ID LEN ERR P… CHK``: what a servo answers (the emulator's encoder)."""
    _check_id(dxl_id, broadcast=False)
    if isinstance(error, bool) or not isinstance(error, int) or not 0 <= error <= 0x7F:
        raise ValueError(f"status error byte must be 0..0x7F (bit 7 unused), got {error!r}")
    params = bytes(params)
    if len(params) + 2 > MAX_LENGTH:
        raise ValueError(f"a packet carries at most {MAX_LENGTH - 2} parameter bytes, got {len(params)}")
    body = bytes((dxl_id, len(params) + 2, error)) + params
    return HEADER + body + bytes((checksum(body),))


def encode_ping(dxl_id: int) -> bytes:
    """PING (0x01); docs/protocols/dynamixel.md vector: ID 1 → ``ff ff 01 02 01 fb``."""
    return encode_instruction(dxl_id, PING)


def encode_read(dxl_id: int, address: int, length: int) -> bytes:
    """READ (0x02) ``length`` bytes from ``address``; the reply carries them as parameters."""
    _check_id(dxl_id, broadcast=False)
    _check_byte("address", address)
    if isinstance(length, bool) or not isinstance(length, int) or not 1 <= length <= MAX_LENGTH - 2:
        raise ValueError(f"read length must be 1..{MAX_LENGTH - 2} bytes, got {length!r}")
    return encode_instruction(dxl_id, READ, bytes((address, length)))


def _data(data: bytes | bytearray | Iterable[int]) -> bytes:
    try:
        out = bytes(data)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"data must be bytes (values 0..255), got {data!r}: {exc}") from None
    if not out:
        raise ValueError("data must hold at least one byte")
    return out


def encode_write(dxl_id: int, address: int, data: bytes | bytearray | Iterable[int]) -> bytes:
    """WRITE (0x03) ``data`` at ``address``."""
    _check_byte("address", address)
    return encode_instruction(dxl_id, WRITE, bytes((address,)) + _data(data))


def encode_reg_write(dxl_id: int, address: int, data: bytes | bytearray | Iterable[int]) -> bytes:
    """REG_WRITE (0x04): like WRITE, held until ACTION."""
    _check_byte("address", address)
    return encode_instruction(dxl_id, REG_WRITE, bytes((address,)) + _data(data))


def encode_action(dxl_id: int = BROADCAST_ID) -> bytes:
    """ACTION (0x05): carry out the registered REG_WRITEs (default: every servo)."""
    return encode_instruction(dxl_id, ACTION)


def encode_sync_write(address: int, data_length: int, data: Mapping[int, bytes | bytearray]) -> bytes:
    """SYNC_WRITE (0x83) to broadcast: ``FF FF FE LEN 83 addr n {id, data×n}… CHK``,
    LEN = (n+1)·N + 4 (docs/protocols/dynamixel.md). ``data`` maps servo id → its ``data_length`` bytes."""
    _check_byte("address", address)
    if isinstance(data_length, bool) or not isinstance(data_length, int) or not 1 <= data_length <= 0xFF:
        raise ValueError(f"data_length must be 1..255 bytes per servo, got {data_length!r}")
    if not data:
        raise ValueError("sync write needs at least one servo")
    n = len(data)
    length = (data_length + 1) * n + 4
    if length > MAX_LENGTH:
        raise ValueError(f"sync write of {n} servos x {data_length} bytes needs LEN {length} > {MAX_LENGTH}; "
                         "split it")
    out = bytearray((0xFF, 0xFF, BROADCAST_ID, length, SYNC_WRITE, address, data_length))
    for dxl_id, d in data.items():
        if type(dxl_id) is not int or not 0 <= dxl_id <= MAX_ID:
            _check_id(dxl_id, broadcast=False)  # raises with the full message (bool, > 253, ...)
        if len(d) != data_length:
            raise ValueError(f"sync write: servo {dxl_id} has {len(d)} data bytes, expected {data_length}")
        out.append(dxl_id)
        out += d
    out.append(~sum(out, -0x1FE) & 0xFF)  # the checksum excludes the FF FF header
    return bytes(out)


def error_names(error: int) -> tuple[str, ...]:
    """The names of the bits set in a status error byte (docs/protocols/dynamixel.md), lowest bit first.

    A byte above 0x7F (bit 7 is unused) is not a status error byte: ProtocolError.
    """
    if isinstance(error, bool) or not isinstance(error, int) or not 0 <= error <= 0xFF:
        raise ValueError(f"status error byte must be an integer 0..255, got {error!r}")
    if error > 0x7F:
        raise ProtocolError(f"status error byte 0x{error:02X} has bit 7 set, which Protocol 1.0 "
                            "never uses: the packet is corrupt")
    return tuple(name for bit, name in ERROR_BITS.items() if error & bit)


class StatusPacket(NamedTuple):
    """A status packet: the servo ``id``, its ``error`` byte and the ``params`` (READ data)."""

    id: int
    error: int
    params: bytes

    @property
    def error_names(self) -> tuple[str, ...]:
        return error_names(self.error)


class InstructionPacket(NamedTuple):
    """An instruction packet as a servo receives it."""

    id: int
    instruction: int
    params: bytes

    @property
    def name(self) -> str:
        return INSTRUCTION_NAMES.get(self.instruction, f"0x{self.instruction:02X}")


_tuple_new = tuple.__new__  # a NamedTuple from a ready tuple, without the keyword machinery


class _PacketDecoder:
    """Header hunting, sanity checks, checksum; subclasses build the packet value."""

    _third = "instruction"

    def __init__(self, *, max_length: int = MAX_LENGTH) -> None:
        if not 2 <= max_length <= 0xFF:
            raise ValueError(f"max_length must be 2..255, got {max_length!r}")
        self.max_length = max_length
        # the bytes received, consumed from ``_pos`` on (a bytes object and an offset: one
        # copy per packet taken, the rest compacted when more bytes are fed)
        self._buf = b""
        self._pos = 0
        #: bytes thrown away (garbage, implausible headers, bad packets)
        self.discarded = 0
        #: packets whose checksum did not match (each raised one ProtocolError)
        self.checksum_errors = 0
        #: times the decoder had to hunt for a header again (garbage or a bad packet before it)
        self.resyncs = 0
        self.packets = 0
        self._hunting = False

    @property
    def buffered(self) -> int:
        """Bytes held, waiting for the rest of a packet."""
        return len(self._buf) - self._pos

    def peek(self, n: int) -> bytes:
        """The first ``n`` bytes held (fewer if fewer are held)."""
        return self._buf[self._pos:self._pos + n]

    def feed(self, data: bytes | bytearray) -> None:
        if self._pos:
            self._buf = self._buf[self._pos:] + bytes(data)
            self._pos = 0
        else:
            self._buf += bytes(data)

    def reset(self) -> None:
        self._buf = b""
        self._pos = 0
        self._hunting = False

    def discard_partial(self) -> None:
        """A packet cut short (a timeout): drop its first header byte and hunt again."""
        self._skip(min(1, self.buffered))

    def wanted(self) -> int:
        """How many more bytes would complete the packet at the front (≥ 1)."""
        buf, p = self._buf, self._pos
        n = len(buf) - p
        if n >= 4 and buf[p] == 0xFF and buf[p + 1] == 0xFF:
            return max(1, buf[p + 3] + 4 - n)
        return max(1, 6 - n)

    #: the highest ID a packet may come from, and whether byte 4 (ERR) must be <= 0x7F
    _max_id = BROADCAST_ID
    _check_err = False

    def _skip(self, n: int) -> None:
        if n <= 0:
            return
        self._pos += n
        self.discarded += n
        if not self._hunting:  # a new stretch of garbage: one resynchronisation
            self._hunting = True
            self.resyncs += 1

    def _next_raw(self) -> tuple[int, int, bytes] | None:
        buf = self._buf
        end = len(buf)
        max_id, max_length, check_err = self._max_id, self.max_length, self._check_err
        while True:
            p = self._pos
            if end - p < 2 or buf[p] != 0xFF or buf[p + 1] != 0xFF:
                i = buf.find(HEADER, p)
                if i < 0:
                    # a header may start with the last byte; anything before it is garbage
                    self._skip(end - p - (1 if end > p and buf[-1] == 0xFF else 0))
                    return None
                self._skip(i - p)
                p = i
            n = end - p
            if n < 4:
                return None
            dxl_id, length = buf[p + 2], buf[p + 3]
            # a bad ID/LEN/ERR (FF FF FF ..., a length no reply has): the header is elsewhere
            if dxl_id > max_id or length < 2 or length > max_length or (check_err and n > 4 and buf[p + 4] > 0x7F):
                self._skip(1)
                continue
            total = length + 4
            if n < total:
                return None
            body = buf[p + 2:p + total]
            want = ~sum(body, -body[-1]) & 0xFF
            if want != body[-1]:
                self._skip(1)
                self.checksum_errors += 1
                raise ProtocolError(f"Dynamixel {self._kind()} packet from id {dxl_id} has checksum "
                                    f"0x{body[-1]:02X}, expected 0x{want:02X} ({(HEADER + body).hex(' ')})")
            self._pos = p + total
            if self._pos == end:
                self._buf, self._pos = b"", 0
            self._hunting = False
            self.packets += 1
            return dxl_id, body[2], body[3:-1]

    def _kind(self) -> str:
        return self._third


class StatusDecoder(_PacketDecoder):
    """Servo → host: ``feed(bytes)``, then :meth:`next_packet` until it returns None.

    A header is plausible when ID ≤ 253, 2 ≤ LEN ≤ ``max_length`` and ERR ≤ 0x7F (the
    SDK's ``rxPacket`` checks the same three).
    """

    _third = "status"
    _max_id = MAX_ID
    _check_err = True

    def next_packet(self) -> StatusPacket | None:
        """The next whole status packet, None when more bytes are needed; ProtocolError for
        a packet with a bad checksum (call again: the decoder has resynchronised)."""
        raw = self._next_raw()
        return None if raw is None else _tuple_new(StatusPacket, raw)


class InstructionDecoder(_PacketDecoder):
    """Host → servo (the emulator's side): ID ≤ 254, 2 ≤ LEN ≤ ``max_length``."""

    def next_packet(self) -> InstructionPacket | None:
        raw = self._next_raw()
        return None if raw is None else _tuple_new(InstructionPacket, raw)


# -- the RX-24F control table ------------------------------------------------------------------
@dataclass(frozen=True)
class ControlItem:
    """One control-table entry: ``address``, ``size`` (bytes, little-endian), ``access``
    ("R" or "RW"), ``area`` ("EEPROM" or "RAM"), ``default`` (the emulator's power-on value;
    [verify] where docs/protocols/dynamixel.md has none) and ``unit`` (what one count means)."""

    name: str
    address: int
    size: int
    access: str
    area: str
    default: int
    unit: str = ""
    minimum: int = 0
    maximum: int = 0xFF


RX24F_MODEL_NUMBER = 24

#: RX-24F control table (docs/protocols/dynamixel.md; dynamixel_item.cpp items_RX). Defaults marked
#: [verify] in docs/drivers/ubhand.md: return delay 250 (500 µs), baud value 1 (1 Mbps).
RX24F_TABLE: dict[str, ControlItem] = {i.name: i for i in (
    ControlItem("model_number", 0, 2, "R", "EEPROM", RX24F_MODEL_NUMBER, maximum=0xFFFF),
    ControlItem("firmware_version", 2, 1, "R", "EEPROM", 0x24),
    ControlItem("id", 3, 1, "RW", "EEPROM", 1, maximum=MAX_ID),
    ControlItem("baud_rate", 4, 1, "RW", "EEPROM", 1, "2e6/(v+1) bit/s", maximum=254),
    ControlItem("return_delay_time", 5, 1, "RW", "EEPROM", 250, "2 µs", maximum=254),
    ControlItem("cw_angle_limit", 6, 2, "RW", "EEPROM", 0, "position", maximum=1023),
    ControlItem("ccw_angle_limit", 8, 2, "RW", "EEPROM", 1023, "position", maximum=1023),
    ControlItem("temperature_limit", 11, 1, "RW", "EEPROM", 80, "°C", maximum=150),
    ControlItem("min_voltage_limit", 12, 1, "RW", "EEPROM", 60, "0.1 V", 50, 250),
    ControlItem("max_voltage_limit", 13, 1, "RW", "EEPROM", 140, "0.1 V", 50, 250),
    ControlItem("max_torque", 14, 2, "RW", "EEPROM", 1023, "1/1023 of stall torque", maximum=1023),
    ControlItem("status_return_level", 16, 1, "RW", "EEPROM", 2, "0 ping, 1 +read, 2 all", maximum=2),
    ControlItem("alarm_led", 17, 1, "RW", "EEPROM", 36, "error bits", maximum=0x7F),
    ControlItem("alarm_shutdown", 18, 1, "RW", "EEPROM", 36, "error bits", maximum=0x7F),
    ControlItem("torque_enable", 24, 1, "RW", "RAM", 0, "0/1", maximum=1),
    ControlItem("led", 25, 1, "RW", "RAM", 0, "0/1", maximum=1),
    ControlItem("cw_compliance_margin", 26, 1, "RW", "RAM", 1, "position"),
    ControlItem("ccw_compliance_margin", 27, 1, "RW", "RAM", 1, "position"),
    ControlItem("cw_compliance_slope", 28, 1, "RW", "RAM", 32, "position", 1, 254),
    ControlItem("ccw_compliance_slope", 29, 1, "RW", "RAM", 32, "position", 1, 254),
    ControlItem("goal_position", 30, 2, "RW", "RAM", 512, "position", maximum=1023),
    ControlItem("moving_speed", 32, 2, "RW", "RAM", 0, "0.111 rpm (0 = max)", maximum=1023),
    ControlItem("torque_limit", 34, 2, "RW", "RAM", 1023, "1/1023 of stall torque", maximum=1023),
    ControlItem("present_position", 36, 2, "R", "RAM", 512, "position", maximum=1023),
    ControlItem("present_speed", 38, 2, "R", "RAM", 0, "0.111 rpm, bit 10 direction", maximum=2047),
    ControlItem("present_load", 40, 2, "R", "RAM", 0, "0.1 % of max, bit 10 direction", maximum=2047),
    ControlItem("present_voltage", 42, 1, "R", "RAM", 120, "0.1 V"),
    ControlItem("present_temperature", 43, 1, "R", "RAM", 32, "°C"),
    ControlItem("registered", 44, 1, "R", "RAM", 0, "0/1", maximum=1),
    ControlItem("moving", 46, 1, "R", "RAM", 0, "0/1", maximum=1),
    ControlItem("lock", 47, 1, "RW", "RAM", 0, "0/1", maximum=1),
    ControlItem("punch", 48, 2, "RW", "RAM", 32, "1/1023 of stall torque", maximum=1023),
)}
#: bytes of the RX-24F control table (addresses 0..49)
RX24F_TABLE_SIZE = 50
_BY_ADDRESS = {i.address: i for i in RX24F_TABLE.values()}


def item(name: str) -> ControlItem:
    """The RX-24F control-table entry ``name``; ValueError listing the names otherwise."""
    try:
        return RX24F_TABLE[name]
    except KeyError:
        raise ValueError(f"no RX-24F control-table item {name!r}; items: {', '.join(RX24F_TABLE)}") from None


def encode_value(it: ControlItem, value: int) -> bytes:
    """``value`` as ``it``'s little-endian bytes; ValueError outside its range."""
    if isinstance(value, bool) or not isinstance(value, int) or not it.minimum <= value <= it.maximum:
        raise ValueError(f"{it.name} must be an integer {it.minimum}..{it.maximum} ({it.unit or 'counts'}), "
                         f"got {value!r}")
    return value.to_bytes(it.size, "little")


def decode_value(data: bytes | bytearray) -> int:
    """Little-endian bytes (1 or 2) → int (docs/protocols/dynamixel.md: all 2-byte values are LE)."""
    return int.from_bytes(bytes(data), "little")


# -- units -------------------------------------------------------------------------------------
POSITION_MAX = 1023
#: 0–1023 spans 0–300° (docs/protocols/dynamixel.md): about 0.293°/tick
RAD_PER_TICK = math.radians(300.0) / POSITION_MAX
#: speed: about 0.111 rpm per unit (docs/protocols/dynamixel.md)
RPM_PER_UNIT = 0.111
#: the compliance slope acts in these steps on the RX series [verify] (e-manual figure)
COMPLIANCE_SLOPE_STEPS = (2, 4, 8, 16, 32, 64, 128)


def ticks_to_rad(ticks: float, centre: float = 0.0) -> float:
    """Position counts → rad from ``centre`` (counts)."""
    return (ticks - centre) * RAD_PER_TICK


def rad_to_ticks(rad: float, centre: float = 0.0) -> float:
    """rad from ``centre`` → position counts (not rounded)."""
    return centre + rad / RAD_PER_TICK


def speed_units_to_rad_s(units: float) -> float:
    return units * RPM_PER_UNIT * 2.0 * math.pi / 60.0


def rad_s_to_speed_units(rad_s: float) -> float:
    return rad_s * 60.0 / (2.0 * math.pi * RPM_PER_UNIT)


def decode_direction_magnitude(raw: int) -> int:
    """Present speed / load: bit 10 gives the direction (set = CW, returned negative), bits
    0–9 the magnitude 0–1023 (docs/protocols/dynamixel.md)."""
    if not 0 <= raw <= 0x7FF:
        raise ProtocolError(f"speed/load value 0x{raw:04X} uses bits above bit 10")
    mag = raw & 0x3FF
    return -mag if raw & 0x400 else mag


def encode_direction_magnitude(value: int) -> int:
    """Inverse of :func:`decode_direction_magnitude` (|value| ≤ 1023)."""
    mag = min(abs(int(value)), 0x3FF)
    return mag | (0x400 if value < 0 else 0)


def load_fraction(raw: int) -> float:
    """Present load → signed fraction of the maximum torque (about 0.1 %/unit)."""
    return decode_direction_magnitude(raw) / 1023.0


def voltage_from_raw(raw: int) -> float:
    """Present voltage counts → V (×0.1 V)."""
    return raw * 0.1


def baud_from_value(value: int) -> float:
    """Baud-rate register → bit/s: 2,000,000 / (value + 1) (1 → 1 Mbps, 34 → 57.1 k)."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 254:
        raise ValueError(f"baud value must be 0..254, got {value!r}")
    return 2_000_000 / (value + 1)


def value_from_baud(baud: float) -> int:
    """The baud-rate register value nearest ``baud`` bit/s."""
    if not (isinstance(baud, (int, float)) and math.isfinite(baud) and 2_000_000 / 255 <= baud <= 2_000_000):
        raise ValueError(f"baud must be {2_000_000 / 255:.0f}..2000000 bit/s, got {baud!r}")
    return max(0, min(254, round(2_000_000 / baud - 1)))
