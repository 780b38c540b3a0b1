"""Continuous compliance programming (seed 001 §2.4): the compliance level follows γ(t).

Instead of the FSM's binary low/high, every sample's CC-level becomes the compliance level
of that sample of the taught trajectory (the control layer maps it to stiffness, seed 001
eq. 4: γ ≈ 1 → maximum compliance), and the bracelet vibrates at η(t) of seed 001 eq. 12 so
the operator feels how stiff they are. A stalled stream holds the last level and silences
the motor, like the FSM's hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from semgpbd.programming.feedback import intensity_from_cc

__all__ = ["ContinuousOutput", "ContinuousCompliance"]


@dataclass(frozen=True)
class ContinuousOutput:
    compliance: float   # ∈ [0, 1], = γ (clipped)
    intensity: float    # η ∈ [ρmin, ρmax]; 0 while on hold
    hold: bool


class ContinuousCompliance:
    def __init__(self, *, rho_min: float = 0.0, rho_max: float = 1.0, stall_timeout_s: float = 0.1) -> None:
        if not 0.0 <= rho_min <= rho_max <= 1.0:
            raise ValueError(f"need 0 <= rho_min <= rho_max <= 1, got {rho_min}, {rho_max}")
        if not stall_timeout_s > 0:
            raise ValueError(f"stall_timeout_s must be > 0, got {stall_timeout_s}")
        self.rho_min, self.rho_max, self.stall_timeout_s = rho_min, rho_max, stall_timeout_s
        self._last_t: float | None = None
        self.level = 0.0

    def step(self, t: float, cc: float) -> ContinuousOutput:
        if not (math.isfinite(t) and math.isfinite(cc)):
            raise ValueError(f"sample must be finite, got t={t!r}, cc={cc!r}")
        if self._last_t is not None and not t > self._last_t:
            raise ValueError(f"samples must come in increasing time: got t={t!r} after {self._last_t!r}")
        self._last_t = t
        self.level = min(1.0, max(0.0, cc))
        return ContinuousOutput(self.level, intensity_from_cc(self.level, self.rho_min, self.rho_max), False)

    def tick(self, now: float) -> ContinuousOutput | None:
        """On a stall (no sample for ``stall_timeout_s``): hold the level, motor off."""
        if self._last_t is not None and now - self._last_t >= self.stall_timeout_s:
            return ContinuousOutput(self.level, 0.0, True)
        return None
