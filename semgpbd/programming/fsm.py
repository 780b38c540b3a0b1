"""The gripper/compliance programming FSM of seed 000 §II-D (Fig. 3).

A pure, clock-free object: feed it ``step(t, cc)`` with each CC-level sample (t in s of
sample time) and it returns the events that sample caused.

States (seed 000 Fig. 3):

- **PbD** — free demonstration; carries the programmed gripper (open/closed) and compliance
  (low/high). CC ≥ τ continuously for T_ACK → **Programming Request**, FB#1.
- **Programming Request** — CC < τ continuously for T_ACK → **Programming Mode**, FB#2.
- **Programming Mode** — an excursion above τ that ends before T_ACK toggles the gripper (FB#3);
  one that reaches T_ACK toggles compliance, FB#4 at the instant T_ACK is reached. Back to PbD.

Choices where the seed is silent (DESIGN.md "Programming FSM"; all in :class:`FsmConfig`):

- *debounce*: a crossing of τ counts only once it has lasted ``min_excursion_s``; shorter
  spikes (or dips) are ignored and the run they interrupted continues. A run's start is
  back-dated to its first sample, so timings are exact.
- *re-arm*: after an action or a timeout a new request can start only once CC has been < τ.
- *timeouts*: Programming Request and Programming Mode fall back to PbD, unchanged, after
  ``request_timeout_s`` / ``mode_timeout_s`` (an excursion in progress is allowed to finish).
- *stall*: no sample for ``stall_timeout_s`` (seen by :meth:`tick` or by the next sample's
  time) → **Hold**: nothing is programmed, running feedback stops, an event says so. When
  samples return the FSM resumes in PbD (a half-done request or excursion is abandoned), disarmed until
  CC < τ.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Sequence

from semgpbd.errors import EmgInputError

__all__ = ["State", "FsmConfig", "Event", "ProgrammingFsm", "GRIPPER_OPEN", "GRIPPER_CLOSED",
           "COMPLIANCE_LOW", "COMPLIANCE_HIGH"]

GRIPPER_OPEN, GRIPPER_CLOSED = "open", "closed"
COMPLIANCE_LOW, COMPLIANCE_HIGH = "low", "high"


class State(str, enum.Enum):
    PBD = "pbd"
    REQUEST = "programming_request"
    MODE = "programming_mode"
    HOLD = "hold"


@dataclass(frozen=True)
class FsmConfig:
    """Thresholds and timings (s). Defaults: seed 000 (τ_CC = 0.5, T_ACK = 1 s) + our choices."""

    tau_cc: float = 0.5
    t_ack: float = 1.0
    min_excursion_s: float = 0.03
    request_timeout_s: float = 6.0
    mode_timeout_s: float = 6.0
    stall_timeout_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("tau_cc", "t_ack", "min_excursion_s", "request_timeout_s", "mode_timeout_s",
                     "stall_timeout_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"FsmConfig.{name} must be a finite number, got {v!r}")
        if not 0 < self.tau_cc < 1:
            raise ValueError(f"tau_cc must be in (0, 1), got {self.tau_cc}")
        if not self.t_ack > 0:
            raise ValueError(f"t_ack must be > 0 s, got {self.t_ack}")
        if not 0 <= self.min_excursion_s < self.t_ack:
            raise ValueError(f"min_excursion_s must be in [0, t_ack={self.t_ack}), got {self.min_excursion_s}")
        if self.request_timeout_s <= self.t_ack or self.mode_timeout_s <= 0:
            raise ValueError("request_timeout_s must exceed t_ack and mode_timeout_s must be > 0, got "
                             f"{self.request_timeout_s}, {self.mode_timeout_s}")
        if not self.stall_timeout_s > 0:
            raise ValueError(f"stall_timeout_s must be > 0, got {self.stall_timeout_s}")

    @classmethod
    def from_config(cls, section: dict) -> "FsmConfig":
        keys = ("tau_cc", "t_ack", "min_excursion_s", "request_timeout_s", "mode_timeout_s",
                "stall_timeout_s")
        return cls(**{k: float(section[k]) for k in keys if k in section})


@dataclass(frozen=True)
class Event:
    """One FSM transition. ``kind``: request, mode, gripper, compliance, request_timeout,
    mode_timeout, stall, resume. ``pattern``: FB1..FB4 to play, or None. ``gripper`` and
    ``compliance`` are the programmed values after the event."""

    t: float
    kind: str
    from_state: State
    to_state: State
    pattern: str | None
    gripper: str
    compliance: str

    def to_dict(self) -> dict:
        return {"t": self.t, "kind": self.kind, "from": self.from_state.value,
                "to": self.to_state.value, "pattern": self.pattern, "gripper": self.gripper,
                "compliance": self.compliance}


_NONE: tuple = ()


class ProgrammingFsm:
    """See the module docstring. ``step`` costs a few comparisons when nothing happens."""

    def __init__(self, config: FsmConfig | None = None, *, gripper: str = GRIPPER_OPEN,
                 compliance: str = COMPLIANCE_LOW) -> None:
        self.config = config or FsmConfig()
        if gripper not in (GRIPPER_OPEN, GRIPPER_CLOSED):
            raise ValueError(f"gripper must be 'open' or 'closed', got {gripper!r}")
        if compliance not in (COMPLIANCE_LOW, COMPLIANCE_HIGH):
            raise ValueError(f"compliance must be 'low' or 'high', got {compliance!r}")
        c = self.config
        self._tau, self._tack, self._minx = c.tau_cc, c.t_ack, c.min_excursion_s
        self.state = State.PBD
        self.gripper = gripper
        self.compliance = compliance
        self._last_t: float | None = None
        self._above = False          # debounced level (cc ≥ τ)
        self._run_start = 0.0        # first sample of the current debounced run
        self._pending: float | None = None  # first sample of an unconfirmed crossing
        self._match_t = 0.0          # last sample on the debounced level's side of τ
        self._excursion = False      # in Programming Mode: an excursion above τ is under way
        self._armed = True
        self._entered = 0.0          # time the current state was entered
        self._before_hold = State.PBD

    # ------------------------------------------------------------------------------------
    def step(self, t: float, cc: float) -> Sequence[Event]:
        """Feed one sample (time s, CC-level); returns the events it caused (often none).

        A non-finite time or CC-level, or a time not after the previous sample's, raises
        :class:`~semgpbd.errors.EmgInputError` (a ValueError) and leaves the state as it was."""
        last = self._last_t
        if last is None:
            if not (math.isfinite(t) and math.isfinite(cc)):
                raise EmgInputError(f"FSM sample must be finite, got t={t!r}, cc={cc!r}; the "
                                    "sample is refused and the FSM waits for the next one")
            self._last_t = t
            self._above = cc >= self._tau
            self._run_start = t
            self._match_t = t
            self._entered = t
            self._armed = not self._above
            return _NONE
        # every sample's time is checked (not just the first): a +inf taken as a gap would
        # stall, resume at inf and refuse every later sample; NaN fails both comparisons.
        # A refused sample changes nothing, so the FSM goes on with the next good one.
        if not last < t < math.inf:
            if t != t or t in (math.inf, -math.inf):
                raise EmgInputError(f"FSM sample time must be finite, got t={t!r} after {last!r}; "
                                    "the sample is refused, the FSM state is unchanged")
            raise EmgInputError(f"FSM samples must come in increasing time: got t={t!r} after {last!r}; "
                                "the sample is refused, the FSM state is unchanged")
        if not cc == cc or cc in (math.inf, -math.inf):
            raise EmgInputError(f"FSM CC-level must be finite, got {cc!r} at t={t}; the sample is "
                                "refused, the FSM state is unchanged")
        out: list[Event] | tuple = _NONE
        if t - last > self.config.stall_timeout_s or self.state is State.HOLD:
            out = self._stall_and_resume(last, t, cc)
            self._last_t = t
            return out
        self._last_t = t

        # debounce the threshold crossing
        raw = cc >= self._tau
        if raw == self._above:
            self._pending = None
            self._match_t = t
        else:
            if self._pending is None:
                self._pending = t
            if t - self._pending >= self._minx - 1e-9:
                self._above = raw
                self._run_start = self._pending
                self._pending = None
                self._match_t = t
                out = self._on_flip(t)
                if out:
                    return out
        return self._on_time(t)

    def tick(self, now: float) -> Sequence[Event]:
        """Tell the FSM the time without a sample (runtime clock, s); detects a stall."""
        last = self._last_t
        if last is None or self.state is State.HOLD:
            return _NONE
        if now - last >= self.config.stall_timeout_s:
            return [self._go(last + self.config.stall_timeout_s, "stall", State.HOLD, None,
                             keep_before=True)]
        return _NONE

    # ------------------------------------------------------------------------------------
    def _go(self, t: float, kind: str, to: State, pattern: str | None, *, keep_before: bool = False) -> Event:
        ev = Event(t, kind, self.state, to, pattern, self.gripper, self.compliance)
        if keep_before:
            self._before_hold = self.state
        self.state = to
        self._entered = t
        if to is State.MODE:
            # Programming Mode starts with no excursion: only one that begins in it counts
            self._excursion = False
        return ev

    def _stall_and_resume(self, last: float, t: float, cc: float) -> list[Event]:
        events: list[Event] = []
        if self.state is not State.HOLD:
            events.append(self._go(last + self.config.stall_timeout_s, "stall", State.HOLD, None,
                                   keep_before=True))
        # a sample stamped before the stall was declared (delivered late, after tick() saw the
        # silence) resumes at the stall: the event log never goes back in time
        events.append(self._go(max(t, self._entered), "resume", State.PBD, None))
        self._above = cc >= self._tau
        self._run_start = t
        self._match_t = t
        self._pending = None
        self._excursion = False  # an excursion cut by the stall is abandoned, like a request
        self._armed = not self._above
        return events

    def _on_flip(self, t: float) -> Sequence[Event]:
        """The debounced level just changed at ``t`` (the run started at ``_run_start``)."""
        st = self.state
        if not self._above:
            self._armed = True
            if st is State.MODE and self._excursion:
                # the excursion ended before T_ACK: program the gripper (FB#3)
                self._excursion = False
                self.gripper = GRIPPER_CLOSED if self.gripper == GRIPPER_OPEN else GRIPPER_OPEN
                self._armed = True
                return [self._go(t, "gripper", State.PBD, "FB3")]
        elif st is State.MODE:
            self._excursion = True
        return _NONE

    def _on_time(self, t: float) -> Sequence[Event]:
        st = self.state
        # the current run lasts up to its last sample on its side of τ: samples of a crossing
        # still being debounced do not lengthen it (so T_ACK − 1 sample never counts as T_ACK)
        run = self._match_t - self._run_start + 1e-9
        if st is State.PBD:
            if self._above and self._armed and run >= self._tack:
                self._armed = False
                return [self._go(t, "request", State.REQUEST, "FB1")]
        elif st is State.REQUEST:
            if not self._above and run >= self._tack and self._run_start >= self._entered:
                return [self._go(t, "mode", State.MODE, "FB2")]
            if t - self._entered >= self.config.request_timeout_s - 1e-9:
                self._armed = not self._above
                return [self._go(t, "request_timeout", State.PBD, None)]
        elif st is State.MODE:
            if self._excursion:
                if run >= self._tack:
                    # the excursion reached T_ACK: program compliance now (FB#4)
                    self._excursion = False
                    self.compliance = COMPLIANCE_HIGH if self.compliance == COMPLIANCE_LOW else COMPLIANCE_LOW
                    self._armed = False
                    return [self._go(t, "compliance", State.PBD, "FB4")]
            elif t - self._entered >= self.config.mode_timeout_s - 1e-9 and self._pending is None:
                self._armed = True
                return [self._go(t, "mode_timeout", State.PBD, None)]
        return _NONE
