"""Programming metrics of seed 000 §IV-C (Fig. 10) from an FSM event log and the CC trace.

For each programming action:

- **T_P1** — after entering Programming Request (FB#1): how long CC is kept ≥ τ;
- **T_P2** — after entering Programming Mode (FB#2): how long CC is kept < τ;
- **T_G** — the gripper-programming excursion: how long CC was kept ≥ τ for it (the FSM
  acts when the excursion ends, so "kept over the threshold once activated" is the excursion);
- **T_C** — after compliance was programmed (FB#4 at T_ACK): how long CC is kept ≥ τ;
- **failures** — intended actions not achieved (or, without a list of intentions, request and
  mode time-outs);
- **cumulative CC** — ∫ γ dt over the samples with γ ≥ τ inside those windows (the seed
  normalises it to the no-feedback condition = 100 %);
- **effort** — the same integral over the whole trace. Comparing conditions we use this one:
  a failed attempt opens no window, so the windowed sum would count failing as saving effort.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from semgpbd.programming.fsm import Event

__all__ = ["ProgrammingMetrics", "compute_metrics"]


@dataclass(frozen=True)
class ProgrammingMetrics:
    T_P1: list[float] = field(default_factory=list)
    T_P2: list[float] = field(default_factory=list)
    T_G: list[float] = field(default_factory=list)
    T_C: list[float] = field(default_factory=list)
    failures: int = 0
    attempts: int = 0
    cumulative_cc: float = 0.0  # s (∫ γ dt over the windows, γ ≥ τ)
    effort_cc: float = 0.0      # s (∫ γ dt over the whole trace, γ ≥ τ)
    actions: list[str] = field(default_factory=list)

    def mean(self, name: str) -> float:
        v = getattr(self, name)
        return float(np.mean(v)) if v else float("nan")

    @property
    def failure_rate(self) -> float:
        return self.failures / self.attempts if self.attempts else 0.0

    def to_dict(self) -> dict:
        return {"T_P1": self.mean("T_P1"), "T_P2": self.mean("T_P2"), "T_G": self.mean("T_G"),
                "T_C": self.mean("T_C"), "failures": self.failures, "attempts": self.attempts,
                "failure_rate": self.failure_rate, "cumulative_cc": self.cumulative_cc,
                "effort_cc": self.effort_cc,
                "actions": list(self.actions)}


def _first_index(mask: np.ndarray, start: int) -> int:
    """First index ≥ start where mask holds, or len(mask)."""
    hit = np.flatnonzero(mask[start:])
    return start + int(hit[0]) if hit.size else mask.shape[0]


def compute_metrics(events: Sequence[Event], t: np.ndarray, cc: np.ndarray, *, tau: float = 0.5,
                    intended: Sequence[str] | None = None) -> ProgrammingMetrics:
    """Metrics from ``events`` and the CC trace (``t`` s increasing, ``cc`` same length).

    ``intended``: the actions asked for, in order ("gripper" / "compliance"); failures are
    the positions where the achieved action differs or is missing, plus extra actions.
    """
    t = np.asarray(t, dtype=float)
    cc = np.asarray(cc, dtype=float)
    if t.shape != cc.shape or t.ndim != 1:
        raise ValueError(f"t and cc must be 1-D and the same length, got {t.shape} and {cc.shape}")
    if t.size and np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    above = cc >= tau
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2] if t.size > 1 else 0.0)) if t.size else t
    windows: list[tuple[int, int]] = []
    out = {"T_P1": [], "T_P2": [], "T_G": [], "T_C": []}
    actions: list[str] = []

    def idx(time: float) -> int:
        return int(np.searchsorted(t, time, side="left"))

    def t_at(i: int) -> float:
        return float(t[i]) if i < t.size else float(t[-1] + dt[-1]) if t.size else 0.0

    for ev in events:
        i = idx(ev.t)
        if ev.kind == "request":
            j = _first_index(~above, i)
            out["T_P1"].append(t_at(j) - ev.t)
            windows.append((i, j))
        elif ev.kind == "mode":
            j = _first_index(above, i)
            out["T_P2"].append(t_at(j) - ev.t)
        elif ev.kind == "compliance":
            j = _first_index(~above, i)
            out["T_C"].append(t_at(j) - ev.t)
            windows.append((i, j))
            actions.append("compliance")
        elif ev.kind == "gripper":
            # the excursion that ended at this event: back from the event to its start
            k = i
            while k > 0 and not above[k - 1]:
                k -= 1  # skip the debounce samples below τ just before the event
            j = k
            while j > 0 and above[j - 1]:
                j -= 1
            out["T_G"].append(t_at(k) - t_at(j))
            windows.append((j, k))
            actions.append("gripper")
    cum = 0.0
    for a, b in windows:
        seg = slice(a, b)
        cum += float(np.sum(cc[seg] * dt[seg] * above[seg]))
    timeouts = sum(1 for e in events if e.kind in ("request_timeout", "mode_timeout"))
    if intended is not None:
        intended = list(intended)
        wrong = sum(1 for a, b in zip(actions, intended) if a != b)
        failures = wrong + abs(len(intended) - len(actions))
        attempts = len(intended)
    else:
        failures = timeouts
        attempts = len(actions) + timeouts
    return ProgrammingMetrics(T_P1=out["T_P1"], T_P2=out["T_P2"], T_G=out["T_G"], T_C=out["T_C"],
                              failures=failures, attempts=attempts, cumulative_cc=cum,
                              effort_cc=float(np.sum(cc * dt * above)), actions=actions)
