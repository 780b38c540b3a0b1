"""Vibrotactile: a vibration motor or bracelet (kind ``vibrotactile``)."""

from __future__ import annotations

import math
from abc import abstractmethod
from dataclasses import dataclass

from semgpbd.drivers.device import Device, check_finite

__all__ = ["Pulse", "Pattern", "Vibrotactile"]


@dataclass(frozen=True)
class Pulse:
    """Vibrate at ``intensity`` (0..1) from ``start`` for ``duration`` s (relative to the pattern)."""

    start: float
    duration: float
    intensity: float = 1.0

    def __post_init__(self) -> None:
        check_finite("Pulse.start", self.start, 0.0)
        check_finite("Pulse.duration", self.duration, 0.0)
        check_finite("Pulse.intensity", self.intensity, 0.0, 1.0)

    @property
    def end(self) -> float:
        return self.start + self.duration


@dataclass(frozen=True)
class Pattern:
    """A named, timed list of pulses (the seed's FB#1–FB#4 are Patterns)."""

    name: str
    pulses: tuple[Pulse, ...]

    @property
    def duration(self) -> float:
        """Time from the pattern start to the end of its last pulse (s)."""
        return max((p.end for p in self.pulses), default=0.0)


class Vibrotactile(Device):
    """A vibration motor. ``max_update_rate_hz`` is how often it accepts a new command."""

    kind = "vibrotactile"

    @property
    def max_update_rate_hz(self) -> float:
        """Commands per second the device can take (inf when unlimited; Hi5 motor: 1 Hz)."""
        return math.inf

    def play(self, pattern: Pattern) -> None:
        """Start playing ``pattern`` now, pre-empting whatever is playing."""
        self._require_open()
        if not isinstance(pattern, Pattern):
            raise TypeError(f"play() needs a Pattern, got {type(pattern).__name__}")
        self._play(pattern)

    def set_intensity(self, intensity: float) -> None:
        """Vibrate continuously at ``intensity`` in [0, 1] (0 = off)."""
        self._require_open()
        self._set_intensity(check_finite("intensity", intensity, 0.0, 1.0))

    def off(self) -> None:
        """Stop vibrating."""
        self._require_open()
        self._set_intensity(0.0)

    @abstractmethod
    def _play(self, pattern: Pattern) -> None: ...

    @abstractmethod
    def _set_intensity(self, intensity: float) -> None: ...
