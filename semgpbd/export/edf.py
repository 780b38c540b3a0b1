"""EDF+ export of the EMG, its RMS envelopes, CC and hand closure (``edfio``), with the
programming events as EDF+ annotations. docs/export.md says how the values are stored.

EDF keeps 16-bit integers per sample and, per signal, a physical range whose ends are written
as 8-character decimals. Lossless EMG: when the journaled samples lie on an ADC lattice
(every sample an integer multiple of one step, as an armband's converter delivers them), the
digital values are those integers and the physical range is chosen as [-A·step, B·step]
over [-A, B], A and B the largest counts (≤ 32768, ≤ 32767) whose ends print in 8
characters (sign included) exactly, so every sample reads
back as its converter count times the step: the journal's float32 value to within 2 ulps
(float32 samples computed as count × step sit up to an ulp off the exact product), the
summary's ``emg_lossless``. Samples on no lattice (or one
wider than 16 bits) are scaled to ±(peak rounded up) over ±32767, an error of at most half
that step (±P over ±32767), which the export summary reports (``emg_max_error_uV``).

One data record holds ``r`` EMG samples and one CC sample (``r`` = EMG rate / estimate rate,
5 for a 1 kHz armband with estimates every 5th sample), so both streams keep their own rate
and their sample counts; the record duration is ``r`` / EMG rate.
"""

from __future__ import annotations

import datetime as _dt
import math
from pathlib import Path

import numpy as np

from semgpbd.export.output import missing_extra
from semgpbd.export.timeline import ExportError, Timeline, event_text

__all__ = ["write_edf", "emg_physical_range"]

_DMAX = 32767


def _dec(v: float, width: int, rnd=round) -> float:
    """``v`` (> 0) rounded (``rnd``: round, math.ceil) to the decimals that print in ``width``
    characters. EDF writes each physical end in 8 characters; a negative end has 7 for its
    digits (edfio rounds an end that does not fit, which would shift every sample)."""
    ip = len(str(int(math.floor(v))))
    dec = max(0, width - 1 - ip) if ip < width else 0
    return rnd(v * 10 ** dec) / 10 ** dec


def _snap(step: float) -> float:
    """An ADC step is a short decimal over a power of two (range / 2**bits: 5 mV / 2**15 is
    625/4096 µV); the least-squares estimate is ~1e-8 off it, the ends must be exact, so the
    estimate is replaced by the nearest such number within 3e-8 (unchanged when none is)."""
    for b in range(0, 33):
        m = step * 2.0 ** b
        for sig in range(1, 7):
            c = float(f"{m:.{sig}g}")
            if abs(c - m) <= 3e-8 * m:
                return c / 2.0 ** b
    return step


def emg_physical_range(x_uv: np.ndarray) -> tuple[float, float, int, int]:
    """(physical min, max in µV, digital min, max) for one channel. On an ADC lattice
    (max - min)/(dmax - dmin) is the lattice step and the digital values are the
    converter's counts; else ±(peak rounded up) over ±32767."""
    x = np.asarray(x_uv, dtype=np.float64)
    nz = np.abs(x[x != 0])
    if nz.size:
        # the lattice step: the smallest gap between distinct values (or the smallest value)
        gaps = np.diff(np.unique(x))
        step = float(min(nz.min(), gaps.min() if gaps.size else np.inf))
        # refine on ever larger values (float32 rounding puts that first guess ~1e-4 off, too
        # far to count thousands of steps): least squares over the samples up to 10, 1000 steps
        for reach in (10.0, 1000.0):
            near = np.abs(x) <= reach * step
            kn = np.rint(x[near] / step)
            if np.dot(kn, kn) > 0:
                step = float(np.dot(kn, x[near]) / np.dot(kn, kn))
        k = np.rint(x / step)
        kmin, kmax = int(min(k.min(), 0)), int(max(k.max(), 0))
        if -32768 <= kmin and kmax <= _DMAX:
            step = _snap(float(np.dot(k, x) / np.dot(k, k)))   # least squares over every sample
            if np.all(np.abs(x - k * step) <= 1e-6 * np.abs(x) + 1e-12):
                def fit(lo: int, hi: int, width: int):
                    for d in range(hi, lo - 1, -1):
                        v = _dec(d * step, width)
                        if abs(v - d * step) <= 1e-12 * d * step:
                            return v, d
                    return None
                top = fit(max(kmax, 1), _DMAX, 8)
                bottom = fit(max(-kmin, 1), 32768, 7)
                if top and bottom:
                    return -bottom[0], top[0], -bottom[1], top[1]
    peak = float(np.max(np.abs(x))) if x.size else 0.0
    p = _dec(peak if peak > 0 else 1.0, 7, math.ceil)
    return -p, p, -_DMAX, _DMAX


def _readback_error(x_uv: np.ndarray, pmin: float, pmax: float, dmin: int, dmax: int) -> tuple[float, bool]:
    """(worst |stored - journal| in µV, every sample within 2 float32 ulps of the journal's):
    float32 samples made as count × step in float32 arithmetic sit up to an ulp off the exact
    lattice point the EDF stores."""
    g = (pmax - pmin) / (dmax - dmin)
    back = (np.clip(np.rint((x_uv - pmin) / g + dmin), dmin, dmax) - dmin) * g + pmin
    same = bool(np.all(np.abs(back - x_uv) <= 2 * np.spacing(np.abs(x_uv).astype(np.float32)).astype(float)))
    return float(np.max(np.abs(back - x_uv))) if x_uv.size else 0.0, same


def _uniform_rate(t: np.ndarray, what: str) -> float:
    dt = np.diff(t)
    if not dt.size:
        raise ExportError(f"EDF needs at least two {what} samples")
    med = float(np.median(dt))
    if not (med > 0 and np.all(np.abs(dt - med) <= 0.01 * med)):
        raise ExportError(f"the {what} samples are not evenly spaced (gaps in the session: "
                          f"{int(np.sum(np.abs(dt - med) > 0.01 * med))} irregular steps); EDF+ "
                          "continuous cannot hold them; export --to csv, mcap or rosbag2 instead")
    return 1.0 / med


def write_edf(tl: Timeline, out: Path) -> dict[str, object]:
    try:
        import edfio
    except ImportError as exc:
        raise missing_extra("edfio", exc) from None
    if tl.emg.shape[0] == 0:
        raise ExportError(f"journal {tl.source} ({tl.kind}) holds no EMG; EDF+ exports the EMG and CC "
                          "of a teach session (export a replay with --to mcap, rosbag2 or csv)")
    fs = _uniform_rate(tl.emg_t, "EMG")
    fs = round(fs, 3)
    signals = []
    summary: dict[str, object] = {}
    n_emg = tl.emg.shape[0]
    if tl.est_t.size >= 2:
        fs_cc = _uniform_rate(tl.est_t, "CC estimate")
        ratio = fs / fs_cc
        if abs(ratio - round(ratio)) > 1e-3 or round(ratio) < 1:
            raise ExportError(f"EMG rate {fs:g} Hz is not a whole multiple of the estimate rate "
                              f"{fs_cc:g} Hz; EDF needs whole samples per data record")
        r = int(round(ratio))
    else:
        r = 1
    has_cc = tl.est_t.size >= 2       # one estimate has no rate: EMG only
    n_rec = max(math.ceil(n_emg / r), tl.est_t.size if has_cc else 0)
    pad_emg = n_rec * r - n_emg

    def padded(a: np.ndarray, n: int) -> np.ndarray:
        a = np.asarray(a, dtype=np.float64)
        return a if a.size == n else np.concatenate([a, np.full(n - a.size, a[-1] if a.size else 0.0)])

    worst, lossless = 0.0, True
    for i, name in enumerate(tl.emg_channels):
        x = tl.emg[:, i].astype(np.float64) * 1e6
        pmin, pmax, dmin, dmax = emg_physical_range(x)
        err, same = _readback_error(x, pmin, pmax, dmin, dmax)
        worst, lossless = max(worst, err), lossless and same
        signals.append(edfio.EdfSignal(padded(x, n_rec * r), fs, label=f"EMG {name}", physical_dimension="uV",
                                       transducer_type="sEMG electrode", physical_range=(pmin, pmax),
                                       digital_range=(dmin, dmax)))
    for i, name in enumerate(tl.emg_channels):
        x = tl.emg_rms[:, i].astype(np.float64) * 1e6
        signals.append(edfio.EdfSignal(padded(x, n_rec * r), fs, label=f"RMS {name}", physical_dimension="uV",
                                       prefiltering="N:mains HP:20Hz RMS:200ms"))
    if has_cc:
        fs_cc = fs / r
        signals.append(edfio.EdfSignal(padded(tl.cc, n_rec), fs_cc, label="CC", physical_dimension=""))
        signals.append(edfio.EdfSignal(padded(tl.closure, n_rec), fs_cc, label="Hand closure",
                                       physical_dimension=""))
    ann = [edfio.EdfAnnotation(0.0, None, f"semgpbd {tl.kind} session start; tau_CC={tl.tau_cc:g}")]
    ann += [edfio.EdfAnnotation(max(0.0, float(e["t"])), None, event_text(e)) for e in tl.events]
    if pad_emg or (has_cc and n_rec > tl.est_t.size):
        ann.append(edfio.EdfAnnotation(n_emg / fs, None, f"semgpbd: data end (padding of {pad_emg} EMG "
                                       f"/ {n_rec - tl.est_t.size if has_cc else 0} CC samples follows)"))
    start = None
    if tl.wall_start:
        start = _dt.datetime.fromisoformat(tl.wall_start).astimezone(_dt.timezone.utc)
    edf = edfio.Edf(signals, data_record_duration=r / fs, annotations=ann,
                    recording=edfio.Recording(startdate=start.date() if start else None,
                                              equipment_code="semgpbd"),
                    starttime=start.time().replace(tzinfo=None, microsecond=0) if start else None)
    edf.write(out)
    summary.update({"emg_samples": n_emg, "cc_samples": int(tl.est_t.size) if has_cc else 0, "annotations": len(ann),
                    "emg_rate_hz": fs, "record_s": r / fs, "emg_max_error_uV": worst, "emg_lossless": lossless,
                    "padding_samples": pad_emg})
    return summary
