"""Pure codec of the OYMotion gForce / gForcePro BLE protocol (no I/O).

Wire facts (docs/protocols/gforcepro.md; public sources: oymotion/gforce_sdk_python lib_gforce/gforce.py,
oymotion/gForceSDKPython sample.py for the 12-bit packing, LibEMG/libemg
_oymotion_streamer.py, zhoukaisspu/gForceSDK for the Android UUIDs):

- GATT: commands are written to ``f000ffe1-…`` and answered by notifications on the same
  characteristic; data notifies on ``f000ffe2-…``. A 129-byte EMG notification needs ATT
  MTU >= 132.
- Command frame ``[cmd, params…]`` with no header, length or checksum. A command longer
  than one ATT write (MTU - 3 bytes) goes in pieces ``[0xFF, k, chunk]`` with ``k`` counting
  down to 0 (:func:`fragment`; :class:`Reassembler` joins them back, for notifications too).
- Response frame ``[code, cmd, data…]``: code 0 success, 1 not supported, 2 bad parameter,
  3 failed, 4 timeout, 0xFF partial (:data:`RESPONSE_NAMES`); a non-zero code becomes a
  :class:`~semgpbd.errors.DeviceFaultError` carrying the code and that name.
- Data notification ``[type, payload]``; type 8 is EMG ADC: 8-bit → 128 bytes = 16 samples ×
  8 channels, interleaved one sample at a time (ch0…ch7, ch0…); 12-bit → little-endian u16
  holding 12 bits each, 8 samples × 8 channels per 128 bytes.
- EMG config 0x3F: ``<u16 fs><u16 channel_mask><u8 bytes_per_packet><u8 resolution>``, e.g.
  ``3f e8 03 ff 00 80 08`` (1 kHz, 8 channels, 128 bytes, 8-bit); 0x46 reads the 6 bytes back.
  Notification switch 0x4F with a u32 LE mask (EMG_RAW 0x80): ``4f 80 00 00 00``.

Volts follow the vendor's own scaling (OYMotion's newest ``examples/sample.py`` and LibEMG's
Windows streamer): a code ``c`` of an ``r``-bit ADC with mid-scale ``m = 2**(r-1)`` is
``(c - m) * 2.5 / 1200 / (m - 1)`` V, i.e. a 2.5 V reference behind a gain of 1200, about
±2.08 mV. :func:`codes_to_volts` computes ``(c - m) / (m - 1) * full_scale_v`` with
``full_scale_v`` = 2.5/1200 V by default (:data:`DEFAULT_FULL_SCALE_V`; configurable, and
[verify] against an armband: the vendor code is the only source). semgpbd used to span
±5 mV over ``m`` codes, an older reading with no source.

Every decoder raises :class:`~semgpbd.errors.ProtocolError` (never anything else) on bad input.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from semgpbd.errors import DeviceFaultError, ProtocolError

__all__ = [
    "SERVICE_UUID", "SERVICE_UUID_ANDROID", "CMD_CHAR_UUID", "DATA_CHAR_UUID", "MIN_MTU",
    "RESPONSE_NAMES", "RESP_SUCCESS", "RESP_PARTIAL", "PARTIAL", "COMMAND_NAMES",
    "CMD_PROTOCOL_VERSION", "CMD_FEATURE_MAP", "CMD_DEVICE_NAME", "CMD_MODEL_NUMBER",
    "CMD_SERIAL_NUMBER", "CMD_HW_REVISION", "CMD_FW_REVISION", "CMD_MANUFACTURER",
    "CMD_BATTERY_LEVEL", "CMD_TEMPERATURE", "CMD_BOOTLOADER_VERSION", "CMD_POWER_OFF",
    "CMD_RESET", "CMD_MOTOR", "CMD_LED", "CMD_SET_EMG_CONFIG", "CMD_GET_EMG_CONFIG",
    "CMD_SET_NOTIFY_SWITCH", "NOTIFY_EMG_RAW", "NOTIFY_NAMES", "NTF_EMG", "NOTIFICATION_NAMES",
    "DEFAULT_FULL_SCALE_V", "EmgConfig", "Response", "Notification", "Reassembler",
    "encode_command", "fragment", "encode_emg_config", "decode_emg_config",
    "encode_notify_switch", "encode_motor", "decode_response", "check_response",
    "decode_notification", "samples_per_packet", "decode_emg", "codes_to_volts", "decode_text",
    "decode_battery", "volts_to_codes", "encode_emg", "decode_emg_volts",
]

#: primary service the Python SDKs scan for; an older Android SDK uses the second one
SERVICE_UUID = "0000ffd0-0000-1000-8000-00805f9b34fb"
SERVICE_UUID_ANDROID = "f000ffd0-0451-4000-b000-000000000000"
#: command characteristic (write; responses notify here)
CMD_CHAR_UUID = "f000ffe1-0451-4000-b000-000000000000"
#: data characteristic (notify)
DATA_CHAR_UUID = "f000ffe2-0451-4000-b000-000000000000"
#: ATT MTU a 129-byte EMG notification needs (129 + 3 bytes of ATT header)
MIN_MTU = 132

RESP_SUCCESS = 0
RESP_PARTIAL = 0xFF
PARTIAL = 0xFF  # first byte of a piece [0xFF, k, chunk], in both directions
#: response codes and the device's names for them (docs/protocols/gforcepro.md)
RESPONSE_NAMES: dict[int, str] = {0: "success", 1: "not supported", 2: "bad parameter", 3: "failed",
                                  4: "timeout", 0xFF: "partial"}

CMD_PROTOCOL_VERSION = 0x00
CMD_FEATURE_MAP = 0x01
CMD_DEVICE_NAME = 0x02
CMD_MODEL_NUMBER = 0x03
CMD_SERIAL_NUMBER = 0x04
CMD_HW_REVISION = 0x05
CMD_FW_REVISION = 0x06
CMD_MANUFACTURER = 0x07
CMD_BATTERY_LEVEL = 0x08
CMD_TEMPERATURE = 0x09
CMD_BOOTLOADER_VERSION = 0x0A
CMD_POWER_OFF = 0x1D
CMD_RESET = 0x1F
CMD_MOTOR = 0x24
CMD_LED = 0x25
CMD_SET_EMG_CONFIG = 0x3F
CMD_GET_EMG_CONFIG = 0x46
CMD_SET_NOTIFY_SWITCH = 0x4F

#: command names (used in messages and as the fake peripheral's fault-match names)
COMMAND_NAMES: dict[int, str] = {
    CMD_PROTOCOL_VERSION: "protocol_version", CMD_FEATURE_MAP: "feature_map",
    CMD_DEVICE_NAME: "device_name", CMD_MODEL_NUMBER: "model_number",
    CMD_SERIAL_NUMBER: "serial_number", CMD_HW_REVISION: "hw_revision",
    CMD_FW_REVISION: "fw_revision", CMD_MANUFACTURER: "manufacturer",
    CMD_BATTERY_LEVEL: "battery_level", CMD_TEMPERATURE: "temperature",
    CMD_BOOTLOADER_VERSION: "bootloader_version", CMD_POWER_OFF: "power_off", CMD_RESET: "reset",
    CMD_MOTOR: "motor", CMD_LED: "led", CMD_SET_EMG_CONFIG: "set_emg_config",
    CMD_GET_EMG_CONFIG: "get_emg_config", CMD_SET_NOTIFY_SWITCH: "set_notify_switch",
}

NOTIFY_EMG_RAW = 0x80
#: bits of the 0x4F notification switch
NOTIFY_NAMES: dict[int, str] = {0x1: "ACC", 0x2: "GYRO", 0x4: "MAG", 0x8: "EULER", 0x10: "QUAT",
                                0x20: "ROTMAT", 0x40: "GESTURE", 0x80: "EMG_RAW", 0x100: "MOUSE",
                                0x200: "JOYSTICK", 0x400: "STATUS", 0x800: "LOG"}

NTF_EMG = 8
#: data-notification types
NOTIFICATION_NAMES: dict[int, str] = {1: "ACC", 2: "GYRO", 3: "MAG", 4: "EULER", 5: "QUAT", 6: "ROTMAT",
                                      7: "GESTURE", 8: "EMG_ADC", 9: "HID_MOUSE", 10: "HID_JOYSTICK",
                                      11: "STATUS", 12: "LOG", 0xFF: "PARTIAL"}

#: default ±range (V) of the codes mid ± (mid - 1): the vendor's 2.5 V reference over a gain of
#: 1200 (its sample.py and LibEMG's streamer); [verify] against an armband
DEFAULT_FULL_SCALE_V = 2.5 / 1200

_MAX_PIECES = 256  # k is one byte


# -- commands ------------------------------------------------------------------------------------
def encode_command(cmd: int, params: bytes = b"") -> bytes:
    """``[cmd, params…]`` (no header, length or checksum)."""
    if isinstance(cmd, bool) or not isinstance(cmd, int) or not 0 <= cmd <= 0xFE:
        raise ValueError(f"command opcode must be an integer in [0, 0xFE], got {cmd!r}")
    return bytes([cmd]) + bytes(params)


def fragment(frame: bytes, mtu: int) -> list[bytes]:
    """Split ``frame`` into ATT writes for ``mtu``: the frame itself when it fits in one
    (``mtu - 3`` bytes), else pieces ``[0xFF, k, chunk]`` with ``k`` counting down to 0."""
    if isinstance(mtu, bool) or not isinstance(mtu, int) or mtu < 6:
        raise ValueError(f"mtu must be an integer >= 6 (ATT header 3 + piece header 2 + 1), got {mtu!r}")
    frame = bytes(frame)
    room = mtu - 3
    if len(frame) <= room:
        return [frame]
    size = room - 2
    chunks = [frame[i:i + size] for i in range(0, len(frame), size)]
    if len(chunks) > _MAX_PIECES:
        raise ValueError(f"a {len(frame)}-byte frame needs {len(chunks)} pieces at MTU {mtu}; "
                         f"the countdown byte allows at most {_MAX_PIECES}")
    n = len(chunks)
    return [bytes([PARTIAL, n - 1 - i]) + c for i, c in enumerate(chunks)]


class Reassembler:
    """Joins pieces ``[0xFF, k, chunk]`` (k counting down to 0) back into one frame.

    :meth:`feed` returns the complete frame (a packet that is not a piece is complete by
    itself), or None while pieces are missing; a countdown that skips or restarts raises
    ProtocolError and drops what was collected.
    """

    def __init__(self, max_len: int = 4096) -> None:
        self.max_len = max_len
        self._parts: list[bytes] = []
        self._next_k: int | None = None

    @property
    def pending(self) -> bool:
        return self._next_k is not None

    def reset(self) -> None:
        self._parts.clear()
        self._next_k = None

    def feed(self, packet: bytes | bytearray) -> bytes | None:
        packet = bytes(packet)
        if not packet:
            self.reset()
            raise ProtocolError("empty notification")
        if packet[0] != PARTIAL:
            if self._next_k is not None:
                self.reset()
                raise ProtocolError(f"a whole frame (first byte 0x{packet[0]:02X}) arrived in the middle "
                                    "of a fragmented one; the pieces so far are dropped")
            return packet
        if len(packet) < 3:
            self.reset()
            raise ProtocolError(f"a piece needs [0xFF, k, chunk…], got {len(packet)} byte(s): {packet.hex()}")
        k = packet[1]
        if self._next_k is not None and k != self._next_k:
            expected = self._next_k
            self.reset()
            raise ProtocolError(f"piece countdown skipped: expected k={expected}, got k={k}")
        self._parts.append(packet[2:])
        if sum(map(len, self._parts)) > self.max_len:
            self.reset()
            raise ProtocolError(f"a fragmented frame grew beyond {self.max_len} bytes")
        if k == 0:
            frame = b"".join(self._parts)
            self.reset()
            if frame and frame[0] == PARTIAL:
                raise ProtocolError("a reassembled frame starts with 0xFF (nested pieces)")
            return frame
        self._next_k = k - 1
        return None


# -- EMG configuration and notification switch ------------------------------------------------------
@dataclass(frozen=True)
class EmgConfig:
    """EMG raw-data configuration (0x3F / 0x46): ``sample_rate`` Hz (u16), ``channel_mask``
    (u16, bit i = channel i), ``packet_bytes`` payload bytes per notification (u8),
    ``resolution`` bits per sample (8 or 12)."""

    sample_rate: int = 1000
    channel_mask: int = 0x00FF
    packet_bytes: int = 128
    resolution: int = 8

    def __post_init__(self) -> None:
        for name, value, hi in (("sample_rate", self.sample_rate, 0xFFFF),
                                ("channel_mask", self.channel_mask, 0xFFFF),
                                ("packet_bytes", self.packet_bytes, 0xFF)):
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= hi:
                raise ValueError(f"EMG config {name} must be an integer in [1, {hi}], got {value!r}")
        if self.resolution not in (8, 12):
            raise ValueError(f"EMG config resolution must be 8 or 12 bits, got {self.resolution!r}")
        sample_bytes = self.channels * (1 if self.resolution == 8 else 2)
        if self.packet_bytes % sample_bytes:
            raise ValueError(f"EMG config packet_bytes={self.packet_bytes} is not a whole number of "
                             f"{self.channels}-channel {self.resolution}-bit samples ({sample_bytes} bytes each)")

    @property
    def channels(self) -> int:
        return bin(self.channel_mask).count("1")

    @property
    def samples_per_packet(self) -> int:
        return samples_per_packet(self.packet_bytes, self.resolution, self.channels)


def encode_emg_config(cfg: EmgConfig) -> bytes:
    """0x3F frame, e.g. ``3f e8 03 ff 00 80 08`` for ``EmgConfig()``."""
    return encode_command(CMD_SET_EMG_CONFIG, struct.pack("<HHBB", cfg.sample_rate, cfg.channel_mask,
                                                          cfg.packet_bytes, cfg.resolution))


def decode_emg_config(data: bytes) -> EmgConfig:
    """The 6 bytes of a 0x46 reply (or of a 0x3F command's parameters)."""
    data = bytes(data)
    if len(data) != 6:
        raise ProtocolError(f"an EMG config is 6 bytes <u16 fs><u16 mask><u8 len><u8 bits>, got "
                            f"{len(data)}: {data.hex()}")
    fs, mask, plen, bits = struct.unpack("<HHBB", data)
    try:
        return EmgConfig(fs, mask, plen, bits)
    except ValueError as exc:
        raise ProtocolError(f"bad EMG config {data.hex()}: {exc}") from None


def encode_notify_switch(mask: int) -> bytes:
    """0x4F frame with a u32 LE mask, e.g. ``4f 80 00 00 00`` for EMG_RAW; 0 turns all off."""
    if isinstance(mask, bool) or not isinstance(mask, int) or not 0 <= mask <= 0xFFFFFFFF:
        raise ValueError(f"notification mask must be a u32, got {mask!r}")
    return encode_command(CMD_SET_NOTIFY_SWITCH, struct.pack("<I", mask))


def encode_motor(on: bool) -> bytes:
    """0x24 vibration motor, 1 byte on/off: ``24 01`` / ``24 00``."""
    return encode_command(CMD_MOTOR, b"\x01" if on else b"\x00")


# -- responses -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Response:
    """``[code, cmd, data…]`` from the command characteristic."""

    code: int
    cmd: int
    data: bytes

    @property
    def name(self) -> str:
        return RESPONSE_NAMES.get(self.code, f"unknown code 0x{self.code:02X}")

    @property
    def ok(self) -> bool:
        return self.code == RESP_SUCCESS


def decode_response(frame: bytes) -> Response:
    """A complete (reassembled) response frame."""
    frame = bytes(frame)
    if len(frame) < 2:
        raise ProtocolError(f"a response is [code, cmd, data…], got {len(frame)} byte(s): {frame.hex()}")
    if frame[0] == RESP_PARTIAL:
        raise ProtocolError("a partial response piece must go through Reassembler first")
    return Response(frame[0], frame[1], frame[2:])


def check_response(resp: Response, cmd: int, where: str = "gForce") -> Response:
    """``resp`` when it answers ``cmd`` with success; DeviceFaultError (code + the device's
    name, e.g. "bad parameter") for an error code; ProtocolError for another command's reply."""
    if resp.cmd != cmd:
        raise ProtocolError(f"{where}: reply to command 0x{resp.cmd:02X} while waiting for 0x{cmd:02X} "
                            f"({COMMAND_NAMES.get(cmd, '?')})")
    if not resp.ok:
        raise DeviceFaultError(f"{where} refused {COMMAND_NAMES.get(cmd, hex(cmd))} (0x{cmd:02X}): "
                               f"code {resp.code} {resp.name}", code=resp.code, name=resp.name)
    return resp


def decode_text(data: bytes) -> str:
    """An ASCII device-info string (trailing NULs stripped)."""
    try:
        return bytes(data).rstrip(b"\x00").decode("ascii")
    except UnicodeDecodeError:
        raise ProtocolError(f"device-info string is not ASCII: {bytes(data).hex()}") from None


def decode_battery(data: bytes) -> int:
    """0x08 battery level: 1 byte, percent (0-100)."""
    data = bytes(data)
    if len(data) != 1 or data[0] > 100:
        raise ProtocolError(f"battery level is 1 byte 0-100 %, got {data.hex() or 'nothing'}")
    return data[0]


# -- data notifications ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Notification:
    """``[type, payload]`` from the data characteristic."""

    type: int
    payload: bytes

    @property
    def name(self) -> str:
        return NOTIFICATION_NAMES.get(self.type, f"unknown type {self.type}")


def decode_notification(frame: bytes) -> Notification:
    """A complete (reassembled) data notification."""
    frame = bytes(frame)
    if len(frame) < 2:
        raise ProtocolError(f"a data notification is [type, payload…], got {len(frame)} byte(s)")
    if frame[0] == PARTIAL:
        raise ProtocolError("a partial notification piece must go through Reassembler first")
    if frame[0] not in NOTIFICATION_NAMES:
        raise ProtocolError(f"unknown data-notification type {frame[0]}")
    return Notification(frame[0], frame[1:])


def samples_per_packet(packet_bytes: int, resolution: int, channels: int = 8) -> int:
    """Samples per channel in one EMG payload: 128 bytes → 16 (8-bit) or 8 (12-bit)."""
    return packet_bytes // (channels * (1 if resolution == 8 else 2))


def decode_emg(payload: bytes, resolution: int, channels: int = 8) -> np.ndarray:
    """EMG ADC payload → codes [samples, channels] (uint16), samples interleaved ch0…chN-1.

    8-bit: one byte per value. 12-bit: a little-endian u16 per value holding 12 bits; a
    value above 4095 is a ProtocolError (the upper nibble must be 0).
    """
    if resolution not in (8, 12):
        raise ValueError(f"resolution must be 8 or 12, got {resolution!r}")
    width = 1 if resolution == 8 else 2
    n = len(payload)
    if n == 0 or n % (channels * width):
        raise ProtocolError(f"a {resolution}-bit EMG payload of {channels} channels is a multiple of "
                            f"{channels * width} bytes, got {n}")
    if width == 1:
        return np.frombuffer(payload, dtype=np.uint8).reshape(-1, channels).astype(np.uint16)
    codes = np.frombuffer(payload, dtype="<u2").reshape(-1, channels)
    if int(codes.max()) > 0x0FFF:
        raise ProtocolError("a 12-bit EMG value has bits above bit 11 set (value > 4095)")
    return codes.astype(np.uint16)


def codes_to_volts(codes: np.ndarray, resolution: int, full_scale_v: float) -> np.ndarray:
    """ADC codes → float32 volts: ``(c - m) / (m - 1) * full_scale_v`` with ``m = 2**(r-1)``
    (the vendor's scaling: see the module docstring)."""
    mid = 128.0 if resolution == 8 else 2048.0
    return ((codes.astype(np.float32) - np.float32(mid)) * np.float32(full_scale_v / (mid - 1))).astype(np.float32)


_LUTS: dict[tuple[int, float], np.ndarray] = {}


def _volts_lut(resolution: int, full_scale_v: float) -> np.ndarray:
    key = (resolution, float(full_scale_v))
    lut = _LUTS.get(key)
    if lut is None:
        lut = codes_to_volts(np.arange(256 if resolution == 8 else 4096, dtype=np.uint16), resolution,
                             full_scale_v)
        if len(_LUTS) > 16:
            _LUTS.clear()
        _LUTS[key] = lut
    return lut


def decode_emg_volts(payload: bytes, resolution: int, full_scale_v: float, channels: int = 8) -> np.ndarray:
    """:func:`decode_emg` then :func:`codes_to_volts` in one step (a table look-up per value):
    float32 volts [samples, channels]; the same checks and ProtocolErrors as decode_emg."""
    if resolution not in (8, 12):
        raise ValueError(f"resolution must be 8 or 12, got {resolution!r}")
    width = 1 if resolution == 8 else 2
    n = len(payload)
    if n == 0 or n % (channels * width):
        raise ProtocolError(f"a {resolution}-bit EMG payload of {channels} channels is a multiple of "
                            f"{channels * width} bytes, got {n}")
    lut = _volts_lut(resolution, full_scale_v)
    if width == 1:
        return lut[np.frombuffer(payload, dtype=np.uint8)].reshape(-1, channels)
    codes = np.frombuffer(payload, dtype="<u2")
    if int(codes.max()) > 0x0FFF:
        raise ProtocolError("a 12-bit EMG value has bits above bit 11 set (value > 4095)")
    return lut[codes].reshape(-1, channels)


def volts_to_codes(volts: np.ndarray, resolution: int, full_scale_v: float) -> np.ndarray:
    """The inverse of :func:`codes_to_volts`, rounded and clipped to the ADC range (used by the
    fake peripheral to digitise the synthetic EMG)."""
    mid = 128 if resolution == 8 else 2048
    top = 255 if resolution == 8 else 4095
    c = np.rint(np.asarray(volts, dtype=np.float64) / full_scale_v * (mid - 1) + mid)
    return np.clip(c, 0, top).astype(np.uint16)


def encode_emg(codes: np.ndarray, resolution: int) -> bytes:
    """Codes [samples, channels] → EMG payload bytes (interleaved; 12-bit as u16 LE)."""
    codes = np.asarray(codes)
    if resolution == 8:
        return codes.astype(np.uint8).tobytes()
    return codes.astype("<u2").tobytes()
