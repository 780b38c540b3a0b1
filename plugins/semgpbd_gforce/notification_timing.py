"""Sample-loss detection from notification arrival times (the gForce packets carry no
sequence number; docs/protocols/gforcepro.md "Unknowns").

A stream of ``fs`` Hz delivered in packets of ``n`` samples puts the end of the first ``N``
samples at ``t_ref + N / fs`` for some reference ``t_ref``. :class:`ArrivalTiming` keeps that
schedule from the arrival times (s, on the backend's injected clock) and measures each
packet's *lateness* ``L = t_arrival - (t_ref + (N + n) / fs)``:

- ``L < 0`` (early): the schedule was late; ``t_ref`` moves back to this packet (a packet
  can be delayed by the link but never arrive before its samples exist);
- ``0 <= L <= tolerance``: link jitter; ``t_ref`` follows ``L`` slowly (``follow`` per packet),
  which absorbs a clock-rate difference between armband and host without absorbing a loss;
- ``L > tolerance``: either samples were lost, or the link held packets back and will
  deliver them in a burst (BLE retransmits; a busy host thread stalls). The packet is
  *held* with those after it until their arrival times span ``confirm_s``: after a burst the
  later packets are back on schedule (no loss); after a loss they stay late by the same
  amount. The smallest lateness of the held packets decides: ``round(L·fs / n)`` whole
  packets lost before the first held one (mid-stream an armband loses whole notifications).
- After a restart (a reconnect) the missing samples are ``round(L·fs)``, at least one, so a
  restart is never stitched silently.

Pure: no clock of its own, no I/O. Items (the decoded packets, or None for a packet that
could not be read) pass through in order; :meth:`push` returns those that are decided, as
``(sequence, missing_before, n, item)``. :meth:`expire` decides held packets once ``confirm_s``
has passed since the first (a stream that stops right after a late packet counts it lost:
never stitched).
"""

from __future__ import annotations

from typing import Any

__all__ = ["ArrivalTiming"]

Decided = tuple[int, int, int, Any]


class ArrivalTiming:
    """See the module docstring. ``fs`` Hz, ``tolerance_s`` s, ``follow`` in [0, 1],
    ``confirm_s`` s (how long a late packet may be held before the decision)."""

    def __init__(self, fs: float, tolerance_s: float = 0.1, follow: float = 1e-3, confirm_s: float = 0.05) -> None:
        if not fs > 0:
            raise ValueError(f"fs must be > 0 Hz, got {fs!r}")
        if not tolerance_s > 0:
            raise ValueError(f"tolerance_s must be > 0 s, got {tolerance_s!r}")
        if not confirm_s >= 0:
            raise ValueError(f"confirm_s must be >= 0 s, got {confirm_s!r}")
        self.fs = float(fs)
        self.tolerance_s = float(tolerance_s)
        self.follow = float(follow)
        self.confirm_s = float(confirm_s)
        self.reset()

    def reset(self) -> None:
        self.t_ref: float | None = None
        self.samples = 0  # samples accounted for (received + inferred missing)
        self._held: list[tuple[float, int, Any]] = []
        #: packets that were held and turned out to be only late (bursts)
        self.bursts = 0

    @property
    def holding(self) -> int:
        return len(self._held)

    def _account(self, t: float, n: int, missing: int) -> Decided:
        seq = self.samples + missing
        self.samples = seq + n
        assert self.t_ref is not None
        resid = t - (self.t_ref + self.samples / self.fs)
        if resid < 0:
            self.t_ref += resid
        else:
            self.t_ref += self.follow * resid
        return seq, missing, n, None

    def push(self, t_arrival: float, n: int, item: Any = None, restarted: bool = False) -> list[Decided]:
        """A packet of ``n`` samples arrived at ``t_arrival``; returns the decided packets."""
        fs = self.fs
        out: list[Decided] = []
        if self._held:
            if not restarted:
                self._held.append((t_arrival, n, item))
                if t_arrival - self._held[0][0] >= self.confirm_s:
                    out += self._decide()
                return out
            out += self._decide()  # the link dropped meanwhile: settle the held ones first
        if self.t_ref is None:
            self.t_ref = t_arrival - n / fs
            self.samples = n
            return out + [(0, 0, n, item)]
        lateness = t_arrival - (self.t_ref + (self.samples + n) / fs)
        if restarted:
            missing = max(1, round(lateness * fs))
        elif lateness > self.tolerance_s:
            self._held.append((t_arrival, n, item))
            return out
        else:
            missing = 0
        seq, miss, n, _ = self._account(t_arrival, n, missing)
        return out + [(seq, miss, n, item)]

    def _decide(self) -> list[Decided]:
        held, self._held = self._held, []
        assert self.t_ref is not None
        acc, lateness = self.samples, []
        for t, n, _ in held:
            acc += n
            lateness.append(t - (self.t_ref + acc / self.fs))
        least = min(lateness)
        n0 = held[0][1]
        missing = n0 * max(1, round(least * self.fs / n0)) if least > self.tolerance_s else 0
        if not missing:
            self.bursts += 1
        out = []
        for i, (t, n, item) in enumerate(held):
            seq, miss, n, _ = self._account(t, n, missing if i == 0 else 0)
            out.append((seq, miss, n, item))
        return out

    def expire(self, now: float) -> list[Decided]:
        """Decide the held packets when ``confirm_s`` has passed since the first (``now``: s)."""
        if self._held and now - self._held[0][0] >= self.confirm_s:
            return self._decide()
        return []

    def flush(self) -> list[Decided]:
        """Decide the held packets now."""
        return self._decide() if self._held else []
