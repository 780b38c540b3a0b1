"""3Dconnexion SpaceMouse HID reports, pure decode/encode and axis mapping (no I/O).

Wire facts (docs/protocols/spacemouse.md; JakubAndrysek/PySpaceMouse
``pyspacemouse/devices.toml`` and ``pyspacemouse/devices.py``):

- Device IDs: vendor 0x256F (3Dconnexion) products 0xC62E (SpaceMouse Wireless), 0xC63A
  (SpaceMouse Wireless, "new"), 0xC652 (Universal Receiver); older devices use the Logitech
  vendor 0x046D (e.g. SpaceNavigator 0xC626). See :data:`KNOWN_DEVICES`.
- Reports as hidapi returns them: byte 0 is the report ID.

  ==========  ======  ===================================================================
  report ID   length  content
  ==========  ======  ===================================================================
  1           13      all six axes: bytes 1-6 translation x, y, z, bytes 7-12 rotation
                      rx, ry, rz; each int16 little-endian, about ±350 at full deflection
  1           7       split layout (SpaceNavigator, SpaceMouse Compact / Pro): translation
                      x, y, z only
  2           7       split layout: rotation rx, ry, rz
  3           2..64   buttons: bit ``n % 8`` of byte ``1 + n // 8`` is button ``n``
                      (button 0 = left, 1 = right)
  ==========  ======  ===================================================================

  On a six-axis device (layout "13": SpaceMouse Wireless, Pro Wireless, Enterprise, the
  Universal Receiver) a report 2 is not rotation and is ignored; the backend learns the
  layout from the device's vendor/product ID (:data:`DEVICE_LAYOUTS`).
  Any other ID, or another length for IDs 1/2, is a :class:`ProtocolError`. [verify] a
  SpaceMouse Wireless may also send other report IDs (battery); they are counted as
  malformed by the backend and skipped, never fatal.

Device frame and our frame
--------------------------
The device axes (as the HID reports carry them) form a right-handed frame: x to the right,
y towards the user, z down (pushing the cap down is +z), rotations about those axes by the
right-hand rule. We map them into a right-handed frame with x to the right, y away from the
user and z up — the device frame turned 180° about x — so the default mapping is
``("x", "-y", "-z", "rx", "-ry", "-rz")`` for (linear x, y, z, angular x, y, z): a proper
rotation applied alike to the translation and the rotation vector. (pyspacemouse instead
negates y, z, pitch and roll and calls Rx "pitch", Ry "roll": its own convention, not the
wire format; we do not follow it.) [verify] the signs against a device; any mapping can be
configured with ``axes``, e.g. to align the puck with the robot base frame.

Scaling
-------
``v = raw / full_scale`` (default 350 counts), then a dead-band: ``|v| <= deadband`` → 0,
else ``sign(v)·(|v| − deadband)/(1 − deadband)`` (continuous at the band's edge), then clipped
to [−1, 1]. Defaults: ``full_scale`` 350, ``deadband`` 0.05 (about 17 counts: a released cap
rests within a few counts of 0). The backend multiplies by its full-deflection speeds.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from semgpbd.checks import check_finite
from semgpbd.errors import ProtocolError

__all__ = [
    "VENDOR_3DCONNEXION", "VENDOR_LOGITECH", "KNOWN_DEVICES", "REPORT_TRANSLATION", "REPORT_ROTATION",
    "REPORT_BUTTONS", "FULL_SCALE", "DEFAULT_DEADBAND", "DEFAULT_AXES", "DEVICE_AXES", "AxisReport",
    "ButtonReport", "IgnoredReport", "Report", "decode_report", "DEVICE_LAYOUTS", "layout_of",
    "LAYOUT_SIX_AXIS", "LAYOUT_SPLIT", "encode_axes13", "encode_translation7",
    "encode_rotation7", "encode_buttons", "AxisMapping", "ReportState",
]

VENDOR_3DCONNEXION = 0x256F
VENDOR_LOGITECH = 0x046D
#: report layouts: "13" = all six axes in a 13-byte report 1 (a report 2 from such a device
#: is not rotation and is ignored); "7" = split reports 1 (translation) / 2 (rotation)
LAYOUT_SIX_AXIS, LAYOUT_SPLIT = "13", "7"
#: (vendor, product) -> (name, report layout). From pyspacemouse ``devices.toml``: a device
#: whose six axis mappings all read channel 1 is "13", one whose rotations read channel 2 is
#: "7" (docs/protocols/spacemouse.md).
DEVICE_LAYOUTS: dict[tuple[int, int], tuple[str, str]] = {
    (VENDOR_3DCONNEXION, 0xC62E): ("SpaceMouse Wireless", LAYOUT_SIX_AXIS),
    (VENDOR_3DCONNEXION, 0xC63A): ("SpaceMouse Wireless (new)", LAYOUT_SIX_AXIS),
    (VENDOR_3DCONNEXION, 0xC652): ("3Dconnexion Universal Receiver", LAYOUT_SIX_AXIS),
    (VENDOR_3DCONNEXION, 0xC632): ("SpaceMouse Pro Wireless", LAYOUT_SIX_AXIS),
    (VENDOR_3DCONNEXION, 0xC638): ("SpaceMouse Pro Wireless (Bluetooth)", LAYOUT_SIX_AXIS),
    (VENDOR_3DCONNEXION, 0xC633): ("SpaceMouse Enterprise", LAYOUT_SIX_AXIS),
    (VENDOR_3DCONNEXION, 0xC635): ("SpaceMouse Compact", LAYOUT_SPLIT),
    (VENDOR_3DCONNEXION, 0xC641): ("SpaceMouse (USB)", LAYOUT_SPLIT),
    (VENDOR_LOGITECH, 0xC626): ("SpaceNavigator", LAYOUT_SPLIT),
    (VENDOR_LOGITECH, 0xC627): ("SpaceExplorer", LAYOUT_SPLIT),
    (VENDOR_LOGITECH, 0xC62B): ("SpaceMouse Pro", LAYOUT_SPLIT),
    (VENDOR_LOGITECH, 0xC625): ("SpacePilot", LAYOUT_SPLIT),
    (VENDOR_LOGITECH, 0xC629): ("SpacePilot Pro", LAYOUT_SPLIT),
}
#: (vendor, product) -> name, every device found automatically
KNOWN_DEVICES: dict[tuple[int, int], str] = {k: name for k, (name, _) in DEVICE_LAYOUTS.items()}


def layout_of(vendor_id: int | None, product_id: int | None) -> str | None:
    """The report layout of a known device, or None (unknown: both layouts are decoded)."""
    entry = DEVICE_LAYOUTS.get((vendor_id, product_id))  # type: ignore[arg-type]
    return entry[1] if entry else None
REPORT_TRANSLATION, REPORT_ROTATION, REPORT_BUTTONS = 1, 2, 3
#: counts at full deflection (docs/protocols/spacemouse.md: "range about ±350")
FULL_SCALE = 350.0
DEFAULT_DEADBAND = 0.05
DEVICE_AXES = ("x", "y", "z", "rx", "ry", "rz")
#: device frame turned 180° about x (see the module docstring)
DEFAULT_AXES = ("x", "-y", "-z", "rx", "-ry", "-rz")
_MAX_BUTTON_BYTES = 63
_I16 = struct.Struct("<3h")


@dataclass(frozen=True)
class AxisReport:
    """Raw axis counts of a report 1 or 2 (device frame); a None half was not in the report."""

    translation: tuple[int, int, int] | None
    rotation: tuple[int, int, int] | None


@dataclass(frozen=True)
class ButtonReport:
    """Report 3: the buttons held down (button numbers from 0)."""

    buttons: frozenset[int]


@dataclass(frozen=True)
class IgnoredReport:
    """A well-formed report that carries no axes or buttons for this device's layout (a
    report 2 from a six-axis device)."""

    report_id: int
    reason: str


Report = AxisReport | ButtonReport | IgnoredReport


def decode_report(data: bytes | bytearray | Sequence[int], layout: str | None = None) -> Report:
    """One HID input report (report ID first, as hidapi returns it) → AxisReport/ButtonReport
    (or IgnoredReport).

    ``layout`` (:func:`layout_of` the device): with ``"13"`` a report 2 is not rotation (the
    six-axis devices carry all axes in report 1) and comes back as :class:`IgnoredReport`;
    None decodes both layouts. Raises ProtocolError for an empty report, an unknown report
    ID or a wrong length.
    """
    if layout not in (None, LAYOUT_SIX_AXIS, LAYOUT_SPLIT):
        raise ValueError(f"layout must be '13', '7' or None, got {layout!r}")
    try:
        raw = bytes(data)
    except (TypeError, ValueError) as exc:
        raise ProtocolError(f"a SpaceMouse report must be bytes, got {type(data).__name__}: {exc}") from None
    if not raw:
        raise ProtocolError("empty SpaceMouse report (no report ID)")
    rid, n = raw[0], len(raw)
    if rid == REPORT_TRANSLATION:
        if n == 13:
            return AxisReport(_I16.unpack_from(raw, 1), _I16.unpack_from(raw, 7))
        if n == 7:
            return AxisReport(_I16.unpack_from(raw, 1), None)
        raise ProtocolError(f"SpaceMouse report 1 must be 13 bytes (six axes) or 7 (translation), got {n}")
    if rid == REPORT_ROTATION:
        if layout == LAYOUT_SIX_AXIS:
            return IgnoredReport(rid, "report 2 of a six-axis device (its axes are all in report 1)")
        if n == 7:
            return AxisReport(None, _I16.unpack_from(raw, 1))
        raise ProtocolError(f"SpaceMouse report 2 (rotation) must be 7 bytes, got {n}")
    if rid == REPORT_BUTTONS:
        if not 2 <= n <= 1 + _MAX_BUTTON_BYTES:
            raise ProtocolError(f"SpaceMouse report 3 (buttons) must be 2..64 bytes, got {n}")
        return ButtonReport(frozenset(8 * i + b for i, byte in enumerate(raw[1:]) for b in range(8)
                                      if byte >> b & 1))
    raise ProtocolError(f"unknown SpaceMouse report ID {rid} ({n} bytes: {raw[:16].hex(' ')}); "
                        "expected 1 (translation/axes), 2 (rotation) or 3 (buttons)")


def _counts(name: str, values: Sequence[int]) -> tuple[int, int, int]:
    vals = tuple(int(v) for v in values)
    if len(vals) != 3 or any(not -32768 <= v <= 32767 for v in vals):
        raise ValueError(f"{name} must be 3 int16 counts in [-32768, 32767], got {values!r}")
    return vals  # type: ignore[return-value]


def encode_axes13(translation: Sequence[int], rotation: Sequence[int]) -> bytes:
    """Report 1, 13-byte layout (SpaceMouse Wireless): all six axes."""
    return bytes((REPORT_TRANSLATION,)) + _I16.pack(*_counts("translation", translation)) \
        + _I16.pack(*_counts("rotation", rotation))


def encode_translation7(translation: Sequence[int]) -> bytes:
    """Report 1, split layout (7 bytes): translation only."""
    return bytes((REPORT_TRANSLATION,)) + _I16.pack(*_counts("translation", translation))


def encode_rotation7(rotation: Sequence[int]) -> bytes:
    """Report 2, split layout (7 bytes): rotation."""
    return bytes((REPORT_ROTATION,)) + _I16.pack(*_counts("rotation", rotation))


def encode_buttons(buttons, length: int = 3) -> bytes:
    """Report 3 of ``length`` bytes (2..64) with ``buttons`` held."""
    if not 2 <= length <= 1 + _MAX_BUTTON_BYTES:
        raise ValueError(f"a buttons report is 2..64 bytes, got length={length!r}")
    out = bytearray(length)
    out[0] = REPORT_BUTTONS
    for b in buttons:
        b = int(b)
        if not 0 <= b < 8 * (length - 1):
            raise ValueError(f"button {b} does not fit a {length}-byte report (0..{8 * (length - 1) - 1})")
        out[1 + b // 8] |= 1 << (b % 8)
    return bytes(out)


class AxisMapping:
    """Device counts (x, y, z, rx, ry, rz) → our frame, normalised, dead-banded, clipped to ±1.

    ``axes``: for each output (linear x, y, z, angular x, y, z) the device axis it comes from,
    with an optional ``-`` (default :data:`DEFAULT_AXES`); linear outputs take translation axes
    and angular outputs rotation axes, each device axis once. ``full_scale`` (counts, > 0) and
    ``deadband`` ([0, 0.5]) as in the module docstring.
    """

    def __init__(self, axes: Sequence[str] = DEFAULT_AXES, full_scale: float = FULL_SCALE,
                 deadband: float = DEFAULT_DEADBAND) -> None:
        self.full_scale = check_finite("full_scale (counts)", full_scale, 1.0, 32767.0)
        self.deadband = check_finite("deadband", deadband, 0.0, 0.5)
        if isinstance(axes, str) or len(axes) != 6:
            raise ValueError(f"axes must list 6 device axes for linear x,y,z and angular x,y,z, like "
                             f"{list(DEFAULT_AXES)}; got {axes!r}")
        index, sign = [], []
        for i, a in enumerate(axes):
            name = str(a).strip().lower()
            neg = name.startswith("-")
            name = name.lstrip("+-")
            if name not in DEVICE_AXES:
                raise ValueError(f"axes[{i}] = {a!r} is not a device axis; use one of "
                                 f"{', '.join(DEVICE_AXES)} (with '-' to invert)")
            j = DEVICE_AXES.index(name)
            if (i < 3) != (j < 3):
                raise ValueError(f"axes[{i}] = {a!r}: linear outputs come from x/y/z and angular ones "
                                 "from rx/ry/rz")
            index.append(j)
            sign.append(-1.0 if neg else 1.0)
        if len(set(index)) != 6:
            raise ValueError(f"axes must use each device axis once, got {list(axes)!r}")
        self.axes = tuple(str(a).strip().lower() for a in axes)
        self._index = np.array(index)
        self._sign = np.array(sign)
        self._pairs = tuple(zip(index, sign))

    def normalise(self, counts: Sequence[int]) -> np.ndarray:
        """Six device counts → six values in [-1, 1] in our frame (linear, then angular)."""
        # six values: plain floats are several times faster than numpy's per-call overhead
        db, span, fs = self.deadband, 1.0 - self.deadband, self.full_scale
        out = []
        for j, sgn in self._pairs:
            v = sgn * float(counts[j]) / fs
            mag = abs(v)
            if mag <= db:
                out.append(0.0)
            else:
                y = min(1.0, (mag - db) / span)
                out.append(y if v > 0 else -y)
        return np.array(out)

    def counts_for(self, values: Sequence[float]) -> tuple[int, ...]:
        """Inverse (up to rounding and the dead-band's zero band): six values in [-1, 1] in our
        frame → device counts. Emulators and tests use it to deflect the cap."""
        v = np.clip(np.asarray(values, dtype=float), -1.0, 1.0)
        if v.shape != (6,):
            raise ValueError(f"values must be 6 numbers, got {values!r}")
        db = self.deadband
        mag = np.where(v == 0, 0.0, np.abs(v) * (1.0 - db) + db)
        dev = np.zeros(6)
        dev[self._index] = np.sign(v) * mag * self._sign * self.full_scale
        return tuple(int(round(x)) for x in dev)


class ReportState:
    """The device state assembled from reports: a split layout updates half the axes a time.

    ``counts``: the six latest device counts (x, y, z, rx, ry, rz); ``buttons``: held
    buttons. :meth:`apply` takes a decoded report; it returns True when something changed.
    """

    def __init__(self) -> None:
        self.counts: list[int] = [0] * 6
        self.buttons: frozenset[int] = frozenset()
        self.axis_reports = 0
        self.button_reports = 0
        self.ignored_reports = 0

    def apply(self, report: Report) -> bool:
        if isinstance(report, IgnoredReport):
            self.ignored_reports += 1
            return False
        if isinstance(report, ButtonReport):
            self.button_reports += 1
            changed = report.buttons != self.buttons
            self.buttons = report.buttons
            return changed
        self.axis_reports += 1
        before = list(self.counts)
        if report.translation is not None:
            self.counts[0:3] = report.translation
        if report.rotation is not None:
            self.counts[3:6] = report.rotation
        return self.counts != before

    @property
    def at_rest(self) -> bool:
        return not any(self.counts)

    def reset(self) -> None:
        self.counts = [0] * 6
        self.buttons = frozenset()
