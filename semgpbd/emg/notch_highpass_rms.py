"""Causal, stateful sEMG conditioning: mains notch → high-pass → running RMS.

The chain of seed 001 §2.2 and seed 002 §2.2: (i) a 50 Hz notch (60 Hz selectable) against
powerline interference, (ii) a 20 Hz high-pass against baseline/motion artefacts, (iii) the
RMS over a 200 ms running window (Hogan & Mann 1980), which is proportional to muscle
activation (seed 000 eq. 8).

All sections form one SOS cascade (notch + Butterworth). Small chunks — the 10-sample
packets of a 1 kHz armband — go through an exact block state-space form of that cascade
(one small matrix product instead of a per-section loop); larger blocks go through
``scipy.signal.sosfilt``. Both share one state vector (sosfilt's ``zi`` layout), so a
recording fed at once or in chunks of any sizes gives the same output to float tolerance.

Memory and latency are bounded whatever the chunk sizes a source delivers (LSL delivers
variable ones): block matrices exist only for chunks of at most :data:`_BLOCK_MAX` samples,
built once per filter design and shared by every filter of that design (at most
``_BLOCK_MAX`` matrices of (6 + n)² doubles, about 0.2 MiB in all), and a product of that
size stays below the sizes at which a threaded BLAS splits work over threads, so a chunk's
latency does not depend on BLAS threading. Chunks above the bound take ``sosfilt``, whose
cost per sample is already low there.
The RMS keeps the last ``W − 1`` squared samples; before the first ``W`` samples the window
is padded with zeros.

The filter does not start at rest: on the first sample after construction or :meth:`reset`
its state is set to the steady state for that sample held forever
(``scipy.signal.sosfilt_zi`` scaled by the first sample, per channel). A DC offset on the
electrodes is then no step — without this, the Q = 30 notch rings for ~0.2 s time constants
and the RMS reads a large false envelope (a false co-contraction) at stream start. Both the
block and the ``sosfilt`` path prime alike, so chunked == batch still holds.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
import scipy.signal as ss

__all__ = ["FilterSpec", "design_cascade", "StreamingEmgFilter"]

#: chunks up to this many samples use the block state-space matrices (larger: sosfilt). At 32
#: the largest matrix is 38 × 38 and the cache of one design holds at most ~0.2 MiB.
_BLOCK_MAX = 32

#: block matrices by (cascade bytes, n), shared by every filter of the same design; bounded
#: to a few designs so a long-lived process that builds many specs does not grow
_BLOCK_CACHE: dict[tuple[bytes, int], np.ndarray] = {}
_BLOCK_CACHE_DESIGNS = 8
#: the cache is shared by filters in every thread of the process: looked up and changed under it
_BLOCK_CACHE_LOCK = threading.Lock()


@dataclass(frozen=True)
class FilterSpec:
    """Parameters of the chain (Hz, s). Defaults are the seeds' values."""

    sample_rate: float = 1000.0
    mains_hz: float = 50.0
    notch_q: float = 30.0
    highpass_hz: float = 20.0
    highpass_order: int = 4
    rms_window_s: float = 0.2

    def __post_init__(self) -> None:
        nyq = self.sample_rate / 2
        if not (np.isfinite(self.sample_rate) and self.sample_rate > 0):
            raise ValueError(f"sample_rate must be > 0 Hz, got {self.sample_rate}")
        if not 0 < self.mains_hz < nyq:
            raise ValueError(f"mains_hz must be in (0, {nyq}) Hz for fs = {self.sample_rate} Hz, "
                             f"got {self.mains_hz} (use 50 or 60)")
        if not 0 < self.highpass_hz < nyq:
            raise ValueError(f"highpass_hz must be in (0, {nyq}) Hz, got {self.highpass_hz}")
        if not 1 <= self.highpass_order <= 10:
            raise ValueError(f"highpass_order must be in [1, 10], got {self.highpass_order}")
        if not self.notch_q > 0:
            raise ValueError(f"notch_q must be > 0, got {self.notch_q}")
        if not self.rms_window_s * self.sample_rate >= 1:
            raise ValueError(f"rms_window_s must span at least one sample, got {self.rms_window_s} s")

    @classmethod
    def from_config(cls, emg_section: dict, sample_rate: float) -> "FilterSpec":
        return cls(sample_rate=float(sample_rate), mains_hz=float(emg_section.get("mains_hz", 50.0)),
                   notch_q=float(emg_section.get("notch_q", 30.0)),
                   highpass_hz=float(emg_section.get("highpass_hz", 20.0)),
                   highpass_order=int(emg_section.get("highpass_order", 4)),
                   rms_window_s=float(emg_section.get("rms_window_s", 0.2)))

    @property
    def window(self) -> int:
        """RMS window length in samples."""
        return int(round(self.rms_window_s * self.sample_rate))


def design_cascade(spec: FilterSpec) -> np.ndarray:
    """One SOS array: the mains notch section followed by the Butterworth high-pass sections."""
    b, a = ss.iirnotch(spec.mains_hz, spec.notch_q, fs=spec.sample_rate)
    notch = ss.tf2sos(b, a)
    hp = ss.butter(spec.highpass_order, spec.highpass_hz, btype="highpass", fs=spec.sample_rate,
                   output="sos")
    return np.vstack([notch, hp])


def _state_space_of(sos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(A, B, C, D) of the cascade in sosfilt's own state coordinates.

    The one-sample update is linear in (state, input); probing ``sosfilt`` with unit states
    and a unit input reads its matrices off exactly, so both paths share one state vector.
    """
    ns = sos.shape[0]
    n = 2 * ns
    A = np.empty((n, n))
    C = np.empty(n)
    for j in range(n):
        zi = np.zeros(n)
        zi[j] = 1.0
        y, zf = ss.sosfilt(sos, np.zeros(1), zi=zi.reshape(ns, 2))
        A[:, j] = zf.ravel()
        C[j] = y[0]
    y, zf = ss.sosfilt(sos, np.ones(1), zi=np.zeros((ns, 2)))
    return A, zf.ravel().copy(), C, float(y[0])


def _block_matrix(sos: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: float,
                  n: int) -> np.ndarray:
    """The exact block form G of ``n`` steps of (A, B, C, D): [y; s'] = G @ [s; x]."""
    key = (sos.tobytes(), n)
    with _BLOCK_CACHE_LOCK:
        G = _BLOCK_CACHE.get(key)
    if G is not None:
        return G
    k = A.shape[0]
    powers = [np.eye(k)]
    for _ in range(n):
        powers.append(A @ powers[-1])
    obs = np.array([C @ powers[i] for i in range(n)])                  # n × k
    h = np.concatenate(([D], [C @ powers[i] @ B for i in range(n - 1)]))
    toe = np.zeros((n, n))
    for i in range(n):
        toe[i, : i + 1] = h[i::-1]
    ctrl = np.stack([powers[n - 1 - j] @ B for j in range(n)], axis=1)  # k × n
    G = np.block([[obs, toe], [powers[n], ctrl]])
    G.setflags(write=False)
    with _BLOCK_CACHE_LOCK:
        designs = {d for d, _ in _BLOCK_CACHE}
        if key[0] not in designs and len(designs) >= _BLOCK_CACHE_DESIGNS:
            _BLOCK_CACHE.clear()  # rare: many designs in one process; rebuild on demand
        _BLOCK_CACHE[key] = G
    return G


class StreamingEmgFilter:
    """Per-channel notch → high-pass → running RMS with carried state.

    ``process(x)`` takes [n, channels] raw samples (V) and returns the RMS envelope
    [n, channels] (V). ``bandpass(x)`` returns the filtered signal without RMS (and also
    advances the RMS window, so the two can be mixed in one stream).
    """

    def __init__(self, spec: FilterSpec, channels: int) -> None:
        if int(channels) < 1:
            raise ValueError(f"channels must be >= 1, got {channels}")
        self.spec = spec
        self.channels = int(channels)
        self.sos = design_cascade(spec)
        self._ns = self.sos.shape[0]
        self._A, self._B, self._C, self._D = _state_space_of(self.sos)
        self._blocks: dict[int, tuple[np.ndarray, ...]] = {}
        self._W = spec.window
        #: steady-state filter state for a unit input held forever (sosfilt's zi layout, flat)
        self._zi = ss.sosfilt_zi(self.sos).reshape(-1)
        self.reset()

    def reset(self) -> None:
        """Back to the start of a stream: the next sample primes the filter state at its
        steady state, and the RMS window is all zero."""
        self._state = np.zeros((2 * self._ns, self.channels))
        self._primed = False
        # ring of the last W squared samples; _pos is the oldest; _sum their sum
        self._ring = np.zeros((self._W, self.channels))
        self._pos = 0
        self._sum = np.zeros(self.channels)

    # -- filtering -----------------------------------------------------------------------
    def _block(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(G, buffer) for chunks of ``n`` <= _BLOCK_MAX samples: [y; s'] = G @ [s; x]."""
        m = self._blocks.get(n)
        if m is None:
            m = (_block_matrix(self.sos, self._A, self._B, self._C, self._D, n),
                 np.empty((self._A.shape[0] + n, self.channels)))
            self._blocks[n] = m
        return m

    def bandpass(self, x: np.ndarray) -> np.ndarray:
        """Notch + high-pass of ``x`` [n, channels] (V); updates the filter and RMS state."""
        x = np.asarray(x)
        if x.ndim != 2 or x.shape[1] != self.channels:
            raise ValueError(f"expected samples of shape [n, {self.channels}], got {x.shape}")
        return self._bandpass(x)

    def _bandpass(self, x: np.ndarray) -> np.ndarray:
        n = x.shape[0]
        k = self._state.shape[0]
        if n == 0:
            return np.empty((0, self.channels))
        if not self._primed:  # first sample of the stream: start at steady state for it
            self._state = np.multiply.outer(self._zi, np.asarray(x[0], dtype=np.float64))
            self._primed = True
        if n <= _BLOCK_MAX:
            G, buf = self._block(n)
            buf[:k] = self._state
            buf[k:] = x
            r = np.dot(G, buf)
            self._state = r[n:]
            return r[:n]
        y, zf = ss.sosfilt(self.sos, np.asarray(x, dtype=np.float64), axis=0,
                           zi=self._state.reshape(self._ns, 2, self.channels))
        self._state = zf.reshape(k, self.channels)
        return y

    # -- RMS -------------------------------------------------------------------------------
    def _rms(self, y: np.ndarray) -> np.ndarray:
        W, n = self._W, y.shape[0]
        if n == 0:  # an empty chunk (allowed by EmgSource.read): nothing to add, state unchanged
            return np.empty_like(y)
        if n <= W:
            sq = y * y
            # running sum: S_i = S_{i-1} + y_i² − (square leaving the window)
            p, e = self._pos, self._pos + n
            if e <= W:
                d = sq - self._ring[p:e]
                self._ring[p:e] = sq
            else:
                d = sq - np.concatenate((self._ring[p:], self._ring[: e - W]))
                self._ring[p:] = sq[: W - p]
                self._ring[: e - W] = sq[W - p:]
            s = np.add.accumulate(d, axis=0)
            s += self._sum
            np.maximum(s, 0.0, out=s)  # rounding can dip a hair below zero
            self._pos = e % W
            if self._pos < p or e == W:
                # once per window length: re-sum exactly so rounding cannot accumulate
                self._sum = self._ring.sum(axis=0)
            else:
                self._sum = s[-1]  # a view: s itself is not modified below
            out = s * (1.0 / W)
            return np.sqrt(out, out=out)
        else:
            # window sums from per-block prefix and suffix sums: no cumulative sum runs longer
            # than one window, so a loud burst cannot leave rounding residue in later quiet.
            # Blocks of W: the window ending at block k, offset r covers block k-1 from r+1
            # on (its suffix sum) and block k up to r (its prefix sum) - plain slices.
            C = self.channels
            m = -(-(W + n) // W)
            buf = np.empty((m * W, C))
            p = self._pos
            buf[: W - p] = self._ring[p:]
            buf[W - p: W] = self._ring[:p]
            np.multiply(y, y, out=buf[W: W + n])
            buf[W + n:] = 0.0
            self._ring = buf[n: W + n].copy()  # the last W squares, before the sums below
            self._pos = 0
            self._sum = self._ring.sum(axis=0)
            blocks = buf.reshape(m, W, C)
            suffix = np.cumsum(blocks[:-1, ::-1], axis=1)[:, ::-1]
            s3 = np.cumsum(blocks[1:], axis=1)
            s3[:, :-1] += suffix[:, 1:]
            s = s3.reshape(-1, C)[:n]
            # in place: a fresh 60 s array costs more in page faults than the arithmetic
            np.maximum(s, 0.0, out=s)
            s *= 1.0 / W
            return np.sqrt(s, out=s)

    def process(self, x: np.ndarray) -> np.ndarray:
        """RMS envelope [n, channels] (V) of raw samples ``x`` [n, channels] (V)."""
        return self._rms(self.bandpass(x))

    def process_unchecked(self, x: np.ndarray) -> np.ndarray:
        """:meth:`process` for an array already known to be [n, channels] and finite."""
        return self._rms(self._bandpass(x))

    def process_with_band(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(filtered signal, RMS envelope) of ``x``."""
        y = self.bandpass(x)
        return y, self._rms(y)
