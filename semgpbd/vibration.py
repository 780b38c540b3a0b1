"""Vibration patterns as values: what to play, shared by the programming core and the drivers.

Seed 000 §II-D2: the FB#1–FB#4 patterns are timed pulse lists; a ``Vibrotactile`` device
plays them. Living here (not in ``drivers``) keeps the core free of device imports.
"""

from __future__ import annotations

from dataclasses import dataclass

from semgpbd.checks import check_finite

__all__ = ["Pulse", "Pattern"]


@dataclass(frozen=True)
class Pulse:
    """Vibrate at ``intensity`` (0..1) from ``start`` for ``duration`` s (relative to the pattern)."""

    start: float
    duration: float
    intensity: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", check_finite("Pulse.start (s)", self.start, 0.0))
        object.__setattr__(self, "duration", check_finite("Pulse.duration (s)", self.duration, 0.0))
        object.__setattr__(self, "intensity", check_finite("Pulse.intensity", self.intensity, 0.0, 1.0))

    @property
    def end(self) -> float:
        return self.start + self.duration


@dataclass(frozen=True)
class Pattern:
    """A named, timed list of pulses (the seed's FB#1–FB#4 are Patterns).

    ``pulses`` is kept as a tuple sorted by start time; pulses may touch but not overlap
    (one motor has one intensity at a time, so an overlap would be ambiguous).
    """

    name: str
    pulses: tuple[Pulse, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Pattern.name must be a non-empty string, got {self.name!r}")
        try:
            pulses = tuple(self.pulses)
        except TypeError:
            raise TypeError(f"Pattern.pulses must be a sequence of Pulse, got {self.pulses!r}") from None
        for p in pulses:
            if not isinstance(p, Pulse):
                raise TypeError(f"Pattern {self.name!r}: pulses must be Pulse objects, got {p!r}")
        pulses = tuple(sorted(pulses, key=lambda p: p.start))
        for a, b in zip(pulses, pulses[1:]):
            if b.start < a.end - 1e-9:
                raise ValueError(f"Pattern {self.name!r}: pulse at {b.start} s starts before the "
                                 f"previous one ends ({a.end} s); pulses must not overlap")
        object.__setattr__(self, "pulses", pulses)

    @property
    def duration(self) -> float:
        """Time from the pattern start to the end of its last pulse (s)."""
        return max((p.end for p in self.pulses), default=0.0)
