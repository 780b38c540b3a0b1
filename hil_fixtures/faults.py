"""Fault injection shared by the emulators: faults as data, applied one command at a time.

A test says what should go wrong with which upcoming command::

    emu.inject("delay", delay_s=1.0)          # the next command's reply comes 1 s late
    emu.inject("disconnect", skip=1)          # the command after the next one: link drops
    emu.inject("nack", code=0x06, count=2)    # the next two commands are refused

Each emulator documents the kinds it understands; :attr:`FaultPlan.injected` counts faults
actually applied (what the HIL report calls "faults injected").
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Fault", "FaultPlan"]


@dataclass
class Fault:
    """``kind`` applies to ``count`` matching commands after ``skip`` matching ones.

    ``match`` names the commands it applies to (empty: the emulator's default, its motor
    commands); ``params`` are kind-specific (``delay_s``, ``code``, ``error``, ``data`` ...).
    """

    kind: str
    count: int = 1
    skip: int = 0
    match: tuple[str, ...] = ()
    params: dict[str, Any] = field(default_factory=dict)


class FaultPlan:
    """A thread-safe list of pending faults; the emulator thread calls :meth:`take`."""

    def __init__(self, kinds: tuple[str, ...], default_match: tuple[str, ...]) -> None:
        self.kinds = kinds
        self.default_match = default_match
        self._faults: list[Fault] = []
        self._lock = threading.Lock()
        self.injected = 0
        #: (command name, fault kind) of every fault applied, in order
        self.applied: list[tuple[str, str]] = []

    def inject(self, kind: str, *, count: int = 1, skip: int = 0, match: tuple[str, ...] | list[str] = (),
               **params: Any) -> Fault:
        if kind not in self.kinds:
            raise ValueError(f"unknown fault {kind!r}; this emulator injects {', '.join(self.kinds)}")
        if count < 1 or skip < 0:
            raise ValueError(f"count must be >= 1 and skip >= 0, got count={count}, skip={skip}")
        fault = Fault(kind, count, skip, tuple(match) or self.default_match, dict(params))
        with self._lock:
            self._faults.append(fault)
        return fault

    def clear(self) -> None:
        with self._lock:
            self._faults.clear()

    @property
    def pending(self) -> int:
        with self._lock:
            return len(self._faults)

    def note(self, kind: str, command: str = "-") -> None:
        """Count a fault applied directly (``emu.disconnect()``), not through the plan."""
        with self._lock:
            self.injected += 1
            self.applied.append((command, kind))

    def take(self, command: str) -> Fault | None:
        """The fault to apply to ``command`` now (the first pending one matching), or None."""
        with self._lock:
            chosen = None
            for f in self._faults:  # every matching fault counts this command against its skip
                if command not in f.match:
                    continue
                if f.skip > 0:
                    f.skip -= 1
                elif chosen is None:
                    chosen = f
            if chosen is None:
                return None
            chosen.count -= 1
            if chosen.count <= 0:
                self._faults.remove(chosen)
            self.injected += 1
            self.applied.append((command, chosen.kind))
            return chosen
