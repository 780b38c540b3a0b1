"""The lifecycle every device shares: open/close, context manager, info, health.

Like python-can's ``BusABC``: the public methods here validate, count and enforce; a
backend implements only the protected hooks (``_open``, ``_close``, ``_info``).
"""

from __future__ import annotations

import threading
import warnings
import weakref
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar

from semgpbd.clock import Clock, MonotonicClock
from semgpbd.checks import check_finite
from semgpbd.errors import NotConnectedError, UnclosedDeviceWarning

__all__ = ["DeviceInfo", "Health", "Device", "open_devices", "check_finite"]

_OPEN: "weakref.WeakSet[Device]" = weakref.WeakSet()


def open_devices() -> list["Device"]:
    """Devices currently open in this process (tests use it to catch leaks)."""
    return [d for d in list(_OPEN) if d.is_open]


@dataclass(frozen=True)
class DeviceInfo:
    """What a device says about itself (fields it does not report are None)."""

    kind: str
    backend: str
    model: str | None = None
    firmware: str | None = None
    serial: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Health:
    """Link health. ``last_sample_age_s``: time (s, by the device's ``clock``) since the last
    sample arrived, None before the first; ``dropped``: samples missing from the sequence
    numbering; ``sequence_gaps``: how many times it jumped; ``errors``: bad chunks/frames."""

    connected: bool
    last_sample_age_s: float | None
    samples: int
    dropped: int
    sequence_gaps: int
    errors: int
    extra: dict[str, Any] = field(default_factory=dict)


class Device(ABC):
    """Base of every device interface. Subclasses set ``kind``; backends set ``backend``."""

    kind: ClassVar[str] = "device"
    backend: ClassVar[str] = "?"

    def __init__(self, *, clock: Clock | None = None) -> None:
        self.clock: Clock = clock if clock is not None else MonotonicClock()
        self._is_open = False
        self._lock = threading.RLock()
        self._samples = 0
        self._dropped = 0
        self._gaps = 0
        self._errors = 0
        self._last_sample_t: float | None = None

    # lifecycle -------------------------------------------------------------------------
    def open(self) -> "Device":
        """Connect to the device (no-op when already open); returns self."""
        with self._lock:
            if not self._is_open:
                self._open()
                self._is_open = True
                _OPEN.add(self)
        return self

    def close(self) -> None:
        """Disconnect; safe to call any number of times."""
        with self._lock:
            if self._is_open:
                self._is_open = False
                _OPEN.discard(self)
                self._close()

    @property
    def is_open(self) -> bool:
        return self._is_open

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        if getattr(self, "_is_open", False):
            warnings.warn(f"{type(self).__name__} ({self.kind}/{self.backend}) was never closed; "
                          "use 'with semgpbd.open_device(...)' or call close()",
                          UnclosedDeviceWarning, stacklevel=2)
            try:
                self.close()
            except Exception:  # pragma: no cover - best effort in a finaliser
                pass

    # description -----------------------------------------------------------------------
    @property
    def info(self) -> DeviceInfo:
        """Model, firmware and serial where the device reports them."""
        return self._info()

    def _info(self) -> DeviceInfo:
        return DeviceInfo(kind=self.kind, backend=self.backend)

    @property
    def health(self) -> Health:
        """Connected flag, age of the last sample (s) and drop/gap/error counters."""
        age = None if self._last_sample_t is None else max(0.0, self.clock.now() - self._last_sample_t)
        return Health(connected=self._is_open, last_sample_age_s=age, samples=self._samples,
                      dropped=self._dropped, sequence_gaps=self._gaps, errors=self._errors,
                      extra=self._health_extra())

    def _health_extra(self) -> dict[str, Any]:
        return {}

    # bookkeeping helpers for subclasses ----------------------------------------------------
    def _require_open(self) -> None:
        if not self._is_open:
            raise NotConnectedError(f"{self.kind}/{self.backend} is not open; call open() first "
                                    "or use it as a context manager")

    def _note_samples(self, n: int, t: float | None = None) -> None:
        """Count ``n`` samples that arrived at ``t`` (s, by ``self.clock``; default now).

        Pass ``t`` only when it is on ``self.clock``'s time base: device timestamps (time
        since the armband powered on, a sim's own time) would make the age meaningless.
        """
        self._samples += n
        self._last_sample_t = self.clock.now() if t is None else t

    # hooks -----------------------------------------------------------------------------
    @abstractmethod
    def _open(self) -> None:
        """Connect (backend hook)."""

    @abstractmethod
    def _close(self) -> None:
        """Disconnect (backend hook); called at most once per open."""

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.kind}/{self.backend} {'open' if self._is_open else 'closed'}>"
