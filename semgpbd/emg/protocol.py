"""The calibration protocol of seed 001 §2.4 / seed 002 §2.2 as data.

Two blocks: the hand is opened and closed ``cycles`` times relaxed, then ``cycles`` times
with maximum voluntary stiffening. Each block starts with a relaxed open-hand rest. The same
phase list drives the prompts shown to a person and the scripted simulated subject, and tells
the calibration which samples are relaxed/stiffened and when the hand was closed.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Phase", "CalibrationProtocol"]


@dataclass(frozen=True)
class Phase:
    """``[t0, t1)`` in s from the protocol start.

    ``block`` is "relaxed" or "stiff"; ``action`` is "rest", "close" or "open"; ``closure``
    is the hand closure the person holds at the end of the phase (0 open, 1 closed).
    """

    t0: float
    t1: float
    block: str
    action: str
    closure: float

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    def prompt(self) -> str:
        stiff = " with your hand as STIFF as you can" if self.block == "stiff" else " relaxed"
        return {"rest": f"rest, hand open{' and relaxed' if self.block == 'relaxed' else ''}",
                "close": f"CLOSE the hand{stiff}",
                "open": f"OPEN the hand{stiff}"}[self.action]


@dataclass(frozen=True)
class CalibrationProtocol:
    """Phase timing (s). Built from the ``[calibration]`` config section by :meth:`from_config`."""

    rest_s: float = 2.0
    close_s: float = 1.5
    cycles: int = 2

    def __post_init__(self) -> None:
        if not (self.rest_s > 0 and self.close_s > 0 and self.cycles >= 1):
            raise ValueError(f"calibration protocol needs rest_s > 0, close_s > 0, cycles >= 1; "
                             f"got {self.rest_s}, {self.close_s}, {self.cycles}")

    @classmethod
    def from_config(cls, section: dict) -> "CalibrationProtocol":
        return cls(rest_s=float(section.get("rest_s", 2.0)), close_s=float(section.get("close_s", 1.5)),
                   cycles=int(section.get("cycles", 2)))

    def phases(self) -> list[Phase]:
        out: list[Phase] = []
        t = 0.0
        for block in ("relaxed", "stiff"):
            out.append(Phase(t, t + self.rest_s, block, "rest", 0.0))
            t += self.rest_s
            for _ in range(self.cycles):
                out.append(Phase(t, t + self.close_s, block, "close", 1.0))
                t += self.close_s
                out.append(Phase(t, t + self.close_s, block, "open", 0.0))
                t += self.close_s
        out.append(Phase(t, t + self.rest_s, "relaxed", "rest", 0.0))
        return out

    @property
    def duration(self) -> float:
        return self.phases()[-1].t1
