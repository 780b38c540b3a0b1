"""Time sources. The pure core never reads a clock; runtime and backends get one injected.

``MonotonicClock`` is the real one (``time.monotonic``); ``SimClock`` is advanced by
whoever runs the simulation, so simulated sessions run as fast as the CPU allows and are
deterministic.
"""

from __future__ import annotations

import math
import threading
import time
from abc import ABC, abstractmethod

__all__ = ["Clock", "MonotonicClock", "SimClock"]


class Clock(ABC):
    """A source of time in seconds."""

    @abstractmethod
    def now(self) -> float:
        """Current time in s."""

    @abstractmethod
    def sleep(self, seconds: float) -> None:
        """Wait ``seconds`` (s) of this clock's time."""

    def sleep_until(self, t: float) -> None:
        """Wait until ``now() >= t`` (s)."""
        dt = t - self.now()
        if dt > 0:
            self.sleep(dt)


class MonotonicClock(Clock):
    """Wall-independent real time (``time.monotonic``)."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)


class SimClock(Clock):
    """Simulated time: ``sleep`` advances it instantly; ``advance`` moves it explicitly."""

    def __init__(self, start: float = 0.0) -> None:
        if not math.isfinite(float(start)):
            raise ValueError(f"SimClock start must be a finite time in s, got {start!r}")
        self._t = float(start)
        self._lock = threading.Lock()

    def now(self) -> float:
        return self._t

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self.advance(seconds)

    def advance(self, seconds: float) -> float:
        """Move time forward by ``seconds`` (finite, ≥ 0); returns the new time."""
        if not (seconds >= 0 and math.isfinite(seconds)):  # NaN fails both
            raise ValueError(f"SimClock.advance needs a finite seconds >= 0, got {seconds!r}")
        with self._lock:
            self._t += seconds
            return self._t
