"""Online sEMG signal-quality monitor: is the CC estimate trustworthy right now?

The estimator (seed 001 eqs. 8-11) trusts that the RMS envelope is muscle activity explained
by the two calibrated synergies. Real armbands break that in ways the monitor can see from
the samples alone (pure, clock-free: times are sample times):

- **saturation** — the amplifier/ADC clips: samples pile up at the running extreme of a
  channel (or at the known full scale). A clipped envelope under-reads, and a clipped
  artefact reads as activity, so the FSM is held.
- **unexplained envelope** — the contraction is strong (the envelope at least
  ``min_activity`` of the calibrated stiffened one) but the two synergies do not explain
  it: the relative residual ``‖E − M U‖ / ‖E‖`` of the fit U = max(0, M⁺E) (seed 001
  eq. 8) is above ``max_residual``. Once that has lasted ``shift_after_s`` of such activity
  (within ``shift_window_s``) the armband has moved round the forearm (or the skin contact
  changed): a ``recalibrate`` event, with its own vibration pattern
  (:data:`RECALIBRATE_PATTERN`). The FSM is not held for it: the CC-level (a minimum of two
  activations) degrades gracefully with a rotation — a 20° rotation scales it by 0.7-0.9
  in the battery — so programming still works, but the CC scale (continuous compliance)
  no longer is what was calibrated.

- **over-range co-contraction** — both activations (u / k, seed 001 eqs. 9-10), averaged
  over each chunk, stay above ``rescale_over`` (1.1) for ``rescale_window_s``: the person co-contracts harder than the
  calibrated maximal stiffening, which a rising amplitude explains far better than a
  stronger person (sweat lowers the electrode impedance, fatigue raises the amplitude at a
  given force: Merletti & Parker 2004). Left alone the CC scale drifts up and relaxed
  guiding reaches τ (false programming requests). The drive scalings are raised so that
  this contraction reads 1 (:attr:`QualityStatus.rescale`; the session rebuilds its
  estimator): only ever upward — a lower CC can miss a programming action, never make
  one — and at most ``rescale_max`` times the calibrated ones. Once either scaling has
  grown ``rescale_advise`` times (1.25) the calibration no longer describes this arm: a
  ``recalibrate`` event (once).

Weak contractions are not judged: there the envelope is the noise floor plus the few
superficial motor units right under each electrode, which no two-synergy model explains
(residual 0.3-0.6 on the typical simulated armband at 10-30 % activity, 0.06-0.15 above
50 %).

:class:`QualityMonitor` is fed each chunk after the filters; :meth:`QualityMonitor.update`
returns a :class:`QualityStatus`. The runtime (:mod:`semgpbd.runtime.session`) holds the
programming FSM while ``degraded`` is true (the FSM's own Hold state: nothing is programmed,
a half-done request is abandoned), plays :data:`RECALIBRATE_PATTERN` on a recalibrate event
and reports the events.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from semgpbd.emg.calibration import Calibration
from semgpbd.vibration import Pattern, Pulse

__all__ = ["QualitySettings", "QualityStatus", "QualityMonitor", "RECALIBRATE_PATTERN"]

#: "recalibrate": three short pulses, unlike any of FB#1-FB#4 (seed 000 §II-D2)
RECALIBRATE_PATTERN = Pattern("RECAL", (Pulse(0.0, 0.15, 1.0), Pulse(0.3, 0.15, 1.0), Pulse(0.6, 0.15, 1.0)))


def _finite(name: str, v: Any, lo: float, hi: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ValueError(f"quality.{name} must be a number in [{lo}, {hi}], got {v!r}")
    f = float(v)
    if not (math.isfinite(f) and lo <= f <= hi):  # NaN fails closed here
        raise ValueError(f"quality.{name} must be a finite number in [{lo}, {hi}], got {v!r}")
    return f


@dataclass(frozen=True)
class QualitySettings:
    """Thresholds of the monitor (the ``[quality]`` config section; see docs/robustness.md)."""

    #: hold the FSM while the signal is degraded (false: report only)
    hold_fsm: bool = True
    #: window (s) over which clipping is counted
    clip_window_s: float = 0.2
    #: share of a window's samples at the channel's extreme that counts as clipping
    clip_fraction: float = 0.02
    #: relative synergy residual above which a strong envelope is "unexplained"
    max_residual: float = 0.35
    #: activity (envelope norm / the calibrated stiffened norm) below which the residual is
    #: not judged (weak contractions: noise floor and local superficial units dominate)
    min_activity: float = 0.5
    #: seconds of strong, unexplained envelope (within the last ``shift_window_s``) that
    #: trigger a recalibrate event
    shift_after_s: float = 3.0
    shift_window_s: float = 30.0
    #: degraded state is kept this long (s) after the last bad chunk
    hold_s: float = 0.3
    #: raise the drive scalings when both activations exceed this for ``rescale_window_s``
    #: (0 switches the renormalisation off)
    rescale_over: float = 1.1
    rescale_window_s: float = 0.5
    #: the drive scalings never grow beyond this many times the calibrated ones
    rescale_max: float = 2.0
    #: a recalibrate event once a drive scaling has grown this many times the calibrated one
    rescale_advise: float = 1.25

    def __post_init__(self) -> None:
        if not isinstance(self.hold_fsm, bool):
            raise ValueError(f"quality.hold_fsm must be true or false, got {self.hold_fsm!r}")
        _finite("clip_window_s", self.clip_window_s, 0.01, 10.0)
        _finite("clip_fraction", self.clip_fraction, 1e-4, 1.0)
        _finite("max_residual", self.max_residual, 0.01, 1.0)
        _finite("min_activity", self.min_activity, 0.0, 10.0)
        _finite("shift_after_s", self.shift_after_s, 0.1, 3600.0)
        _finite("shift_window_s", self.shift_window_s, self.shift_after_s, 3600.0)
        _finite("hold_s", self.hold_s, 0.0, 60.0)
        if _finite("rescale_over", self.rescale_over, 0.0, 10.0) and self.rescale_over < 1.0:
            raise ValueError(f"quality.rescale_over must be 0 (off) or >= 1, got {self.rescale_over!r}")
        _finite("rescale_window_s", self.rescale_window_s, 0.05, 60.0)
        _finite("rescale_max", self.rescale_max, 1.0, 100.0)
        _finite("rescale_advise", self.rescale_advise, 1.0, 100.0)

    @classmethod
    def from_config(cls, section: dict | None) -> "QualitySettings":
        section = {k: v for k, v in (section or {}).items() if k != "enabled"}
        names = {f.name for f in fields(cls)}
        unknown = set(section) - names
        if unknown:
            raise ValueError(f"unknown [quality] key(s): {', '.join(sorted(unknown))}")
        return cls(**{k: section[k] for k in names if k in section})


@dataclass
class QualityStatus:
    """The monitor's verdict for one chunk."""

    degraded: bool
    reasons: list[str] = field(default_factory=list)
    residual: float = 0.0
    recalibrate: bool = False  # true on the chunk that raised the recalibrate event
    #: new drive scalings (k_ext, k_flex) to use from the next chunk, or None
    rescale: tuple[float, float] | None = None
    events: list[dict[str, Any]] = field(default_factory=list)


class QualityMonitor:
    """See the module docstring. ``full_scale_v``: the source's ADC range, if known."""

    def __init__(self, calibration: Calibration, settings: QualitySettings | None = None, *,
                 full_scale_v: float | None = None) -> None:
        self.settings = settings or QualitySettings()
        self.cal = calibration
        fs = float(calibration.sample_rate)
        self.fs = fs
        M = np.asarray(calibration.synergies, dtype=float)
        self._M = M
        self._pinv_t = np.linalg.pinv(M).T
        # envelope norm of the calibrated stiffened contraction (both drives at k)
        self._ref = float(np.linalg.norm(M @ np.array([calibration.k_ext, calibration.k_flex])))
        self.full_scale_v = None if full_scale_v is None else float(full_scale_v)
        self._win = max(4, int(round(self.settings.clip_window_s * fs)))
        self._buf = np.zeros((0, calibration.channels))
        self._rail: deque[tuple[int, np.ndarray]] = deque()
        self._step: np.ndarray | None = None
        self._since_step = 0
        self._rail_n = 0
        self._rail_sum = np.zeros(calibration.channels, dtype=np.int64)
        self._bad_until = -math.inf
        self._degraded = False
        # (t, seconds) of unexplained strong activity within the window, and their sum
        self._active_bad: deque[tuple[float, float]] = deque()
        self._active_bad_s = 0.0
        self.degraded_s = 0.0
        self.recalibrate_count = 0
        self._recal_pending = False
        self.events: list[dict[str, Any]] = []
        self.k0 = (float(calibration.k_ext), float(calibration.k_flex))
        self.k = self.k0
        self._rs_n = 0
        self._rs_sum = np.zeros(2)
        self._rs_capped = False
        self.rescale_count = 0

    # ----------------------------------------------------------------------------------------
    def _clipped(self, raw: np.ndarray) -> list[int]:
        if self.full_scale_v is not None:
            # known range: per-chunk counts at the rail, summed over the window
            hits = np.count_nonzero(np.abs(raw) >= 0.999 * self.full_scale_v, axis=0)
            self._rail.append((raw.shape[0], hits))
            self._rail_n += raw.shape[0]
            self._rail_sum = self._rail_sum + hits
            while self._rail_n - self._rail[0][0] >= self._win:
                n0, h0 = self._rail.popleft()
                self._rail_n -= n0
                self._rail_sum = self._rail_sum - h0
            if self._rail_n < self._win // 2 or not self._rail_sum.any():
                return []
            lim = max(3, self.settings.clip_fraction * self._rail_n)
            return [int(c) for c in np.flatnonzero(self._rail_sum >= lim)]
        buf = np.concatenate((self._buf, np.abs(raw)), axis=0)
        self._buf = buf[-self._win:]
        b = self._buf
        if b.shape[0] < self._win // 2:
            return []
        # unknown range: samples pile up at a clipped channel's running extreme. A coarse ADC
        # repeats its extreme code too, so only an extreme far above the smallest step counts
        # (32 codes: 5 bits of signal)
        peak = b.max(axis=0)
        self._since_step += raw.shape[0]
        if self._step is None or self._since_step >= self._win:  # the code step, once a window
            d = np.abs(np.diff(b, axis=0))
            self._step = np.where(d > 0, d, np.inf).min(axis=0)
            self._since_step = 0
        at = np.count_nonzero(b >= 0.999 * peak, axis=0) * (peak >= 32.0 * self._step)
        lim = max(3, self.settings.clip_fraction * b.shape[0])
        return [int(c) for c in np.flatnonzero(at >= lim)]

    def _rescale(self, t_end: float, n: int, estimate, events: list) -> tuple[float, float] | None:
        s = self.settings
        if not s.rescale_over or estimate is None:
            return None
        se = float(np.add.reduce(np.asarray(estimate.a_ext, dtype=float)))
        sf = float(np.add.reduce(np.asarray(estimate.a_flex, dtype=float)))
        if not (se > s.rescale_over * n and sf > s.rescale_over * n):  # both, over the chunk (NaN: no)
            if self._rs_n:
                self._rs_n, self._rs_sum = 0, np.zeros(2)
            return None
        self._rs_n += n
        self._rs_sum += (se, sf)
        if self._rs_n < s.rescale_window_s * self.fs:
            return None
        mean = self._rs_sum / self._rs_n
        self._rs_n, self._rs_sum = 0, np.zeros(2)
        k = np.array(self.k) * mean  # this contraction now reads 1
        cap = np.array(self.k0) * s.rescale_max
        capped = bool((k > cap).any())
        k = np.minimum(k, cap)
        if not (np.isfinite(k).all() and (k > 0).all()):
            return None
        old, self.k = self.k, (float(k[0]), float(k[1]))
        if self.k == old:
            return None
        self.rescale_count += 1
        events.append({"t": t_end, "kind": "rescaled",
                       "reason": f"co-contraction {mean.min():.2f}x the calibrated maximum: drive scalings "
                                 f"x{self.k[0] / self.k0[0]:.2f} / x{self.k[1] / self.k0[1]:.2f} of the "
                                 "calibration"})
        grown = max(self.k[0] / self.k0[0], self.k[1] / self.k0[1])
        if (capped or not grown < s.rescale_advise) and not self._rs_capped:
            self._rs_capped = True
            self.recalibrate_count += 1
            events.append({"t": t_end, "kind": "recalibrate",
                           "reason": f"the EMG amplitude has grown to {grown:.2f}x the calibrated maximal "
                                     "stiffening (sweat, fatigue, gain): the CC scale is off; recalibrate"})
        return self.k

    def update(self, t: np.ndarray, raw: np.ndarray, envelope: np.ndarray,
               estimate=None) -> QualityStatus:
        """Judge one chunk: sample times ``t`` [n] (s), raw [n, L] and envelope [n, L] (V), and
        the estimate made from it (for the over-range renormalisation; optional)."""
        s = self.settings
        n = len(t)
        if n == 0:
            return QualityStatus(self._degraded)
        t_end = float(t[-1])
        dt = n / self.fs
        reasons: list[str] = []
        events: list[dict[str, Any]] = []
        clipped = self._clipped(np.asarray(raw, dtype=float))
        if clipped:
            reasons.append(f"saturation on channel(s) {', '.join(map(str, clipped))}")
        # synergy residual over the chunk (its mean envelope: the RMS is smooth within a chunk)
        e = np.asarray(envelope, dtype=float).mean(axis=0)
        u = np.maximum(e @ self._pinv_t, 0.0)
        norm = float(np.linalg.norm(e))
        residual = float(np.linalg.norm(e - self._M @ u) / norm) if norm > 0 else 0.0
        active = not norm < s.min_activity * self._ref  # NaN fails closed: judged
        bad = self._active_bad
        if active and not residual <= s.max_residual:  # NaN fails closed
            bad.append((t_end, dt))
            self._active_bad_s += dt
        while bad and not bad[0][0] > t_end - s.shift_window_s:
            self._active_bad_s -= bad.popleft()[1]
        if not bad:
            self._active_bad_s = 0.0  # no drift of the running sum
        recal = False
        if self._active_bad_s >= s.shift_after_s - 1e-9 and not self._recal_pending:
            self._recal_pending = recal = True
            self.recalibrate_count += 1
            events.append({"t": t_end, "kind": "recalibrate",
                           "reason": "the envelope has stayed unexplained by the calibrated synergies "
                                     f"for {s.shift_after_s:g} s of activity: the armband moved or the "
                                     "skin contact changed; recalibrate"})
        if not self._active_bad:
            self._recal_pending = False
        rescale = self._rescale(t_end, n, estimate, events)
        if reasons:
            self._bad_until = t_end + s.hold_s
        degraded = t_end < self._bad_until
        if degraded != self._degraded:
            events.append({"t": t_end, "kind": "signal_degraded" if degraded else "signal_ok",
                           "reason": "; ".join(reasons) if degraded else ""})
            self._degraded = degraded
        if degraded:
            self.degraded_s += dt
        self.events.extend(events)
        return QualityStatus(degraded, reasons, residual,
                             recalibrate=recal or any(e["kind"] == "recalibrate" for e in events),
                             rescale=rescale, events=events)
