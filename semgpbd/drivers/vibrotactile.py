"""Vibrotactile: a vibration motor or bracelet (kind ``vibrotactile``)."""

from __future__ import annotations

import math
from abc import abstractmethod

from semgpbd.drivers.device import Device, check_finite
from semgpbd.vibration import Pattern, Pulse

__all__ = ["Pulse", "Pattern", "Vibrotactile"]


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
