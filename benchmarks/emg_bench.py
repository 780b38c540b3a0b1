"""EMG core benchmarks: streaming update, the scipy baseline, batch filtering, calibration fit.

Each figure is a median over many repetitions, measured in the same run as its baseline,
so ratios are meaningful on a noisy 2-core machine. Nothing here asserts a time.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np
import scipy.signal as ss

from semgpbd.emg.calibration import Calibration, CalibrationSettings, fit_calibration
from semgpbd.emg.estimator import CoContractionEstimator, EmgPipeline
from semgpbd.emg.notch_highpass_rms import FilterSpec
from semgpbd.emg.protocol import CalibrationProtocol

__all__ = ["median_us", "StraightforwardChain", "bench_emg", "variable_chunks",
           "filter_bytes_after_variable_chunks"]


def median_us(fn: Callable[[], object], repeats: int, warmup: int = 50) -> float:
    """Median wall time of one call of ``fn`` in µs."""
    for _ in range(warmup):
        fn()
    times = np.empty(repeats)
    clock = time.perf_counter_ns
    for i in range(repeats):
        t0 = clock()
        fn()
        times[i] = clock() - t0
    return float(np.median(times) / 1e3)


class StraightforwardChain:
    """The baseline: separate stateful ``sosfilt`` calls for notch and high-pass, then the
    usual running RMS (cumulative sum over the kept W − 1 squares plus the chunk), then the
    same estimator."""

    def __init__(self, spec: FilterSpec, cal: Calibration) -> None:
        b, a = ss.iirnotch(spec.mains_hz, spec.notch_q, fs=spec.sample_rate)
        self.notch = ss.tf2sos(b, a)
        self.hp = ss.butter(spec.highpass_order, spec.highpass_hz, "highpass", fs=spec.sample_rate,
                            output="sos")
        L = cal.channels
        self.zn = np.zeros((self.notch.shape[0], 2, L))
        self.zh = np.zeros((self.hp.shape[0], 2, L))
        self.W = spec.window
        self.buf = np.zeros((self.W - 1, L))
        self.est = CoContractionEstimator(cal)

    def update(self, x: np.ndarray):
        y, self.zn = ss.sosfilt(self.notch, x, axis=0, zi=self.zn)
        y, self.zh = ss.sosfilt(self.hp, y, axis=0, zi=self.zh)
        sq = np.concatenate((self.buf, y * y))
        c = np.cumsum(sq, axis=0)
        s = c[self.W - 1:].copy()
        s[1:] -= c[: -self.W]
        env = np.sqrt(np.maximum(s, 0.0) / self.W)
        self.buf = sq[-(self.W - 1):]
        return env, self.est.update(env)


def filter_bytes_after_variable_chunks(spec: FilterSpec, channels: int = 8,
                                       sizes: range = range(1, 257)) -> int:
    """Bytes one streaming filter keeps (its own arrays plus the block matrices it caused to
    be built, measured with tracemalloc) after one chunk of each size in ``sizes``."""
    import gc
    import tracemalloc

    from semgpbd.emg import notch_highpass_rms as nhr

    getattr(nhr, "_BLOCK_CACHE", {}).clear()  # count the shared block matrices it makes
    gc.collect()
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        filt = nhr.StreamingEmgFilter(spec, channels)
        rng = np.random.default_rng(0)
        for n in sizes:
            filt.process(rng.normal(0.0, 1e-4, (n, channels)))
        gc.collect()
        kept = tracemalloc.get_traced_memory()[0] - before
        del filt
    finally:
        tracemalloc.stop()
    return int(kept)


def variable_chunks(raw: np.ndarray, cal: Calibration, spec: FilterSpec, *, seed: int,
                    rounds: int) -> dict[str, float]:
    """p99 of one update over random chunk sizes 1..256 (ours vs the sosfilt baseline, same
    chunks, interleaved) and the filter's memory after every size once."""
    rng = np.random.default_rng(seed + 1)
    sizes = rng.integers(1, 257, size=rounds)
    starts = rng.integers(0, raw.shape[0] - 256, size=rounds)
    chunks = [np.ascontiguousarray(raw[a:a + n], dtype=np.float32) for a, n in zip(starts, sizes)]
    ours, base = EmgPipeline(cal, spec), StraightforwardChain(spec, cal)
    t_ours, t_base = np.empty(rounds), np.empty(rounds)
    clock = time.perf_counter_ns
    for c in chunks[:50]:  # warm-up
        ours.update(c)
        base.update(c)
    for i, c in enumerate(chunks):
        t0 = clock()
        ours.update(c)
        t1 = clock()
        base.update(c)
        t_base[i] = clock() - t1
        t_ours[i] = t1 - t0
    p99, p99b = float(np.percentile(t_ours, 99) / 1e3), float(np.percentile(t_base, 99) / 1e3)
    return {
        "emg_update_us_p99_variable_chunks": p99,
        "emg_update_us_p99_variable_chunks_baseline": p99b,
        "emg_update_p99_variable_chunks_ratio": p99 / p99b,
        "emg_filter_bytes_after_variable_chunks": float(filter_bytes_after_variable_chunks(spec)),
    }


def _calibration_recording(seed: int, fs: float):
    from semgpbd_sim.emg_source import SimEmgSource

    protocol = CalibrationProtocol(rest_s=8.0 / 3.0)  # 3 rests + 12 s of motions = 20 s
    with SimEmgSource(script="calibration", seed=seed, sample_rate=fs) as emg:
        from semgpbd.runtime.calibrate import record_protocol

        rec = record_protocol(emg, protocol)
    return rec


def bench_emg(*, repeats: int = 4000, seed: int = 0, progress=None) -> dict[str, float]:
    say = progress or (lambda _m: None)
    fs = 1000.0
    spec = FilterSpec(sample_rate=fs)
    say("recording a simulated calibration protocol")
    rec = _calibration_recording(seed, fs)
    rec20 = rec.raw
    say(f"fitting the calibration ({rec20.shape[0] / fs:.1f} s, {rec20.shape[1]} channels)")
    t_fit = []
    for i in range(5):
        t0 = time.perf_counter()
        cal = fit_calibration(rec20, fs, rec.phases, spec=spec, settings=CalibrationSettings(seed=seed))
        t_fit.append(time.perf_counter() - t0)

    chunks = [np.ascontiguousarray(rec20[i:i + 10], dtype=np.float32)
              for i in range(0, rec20.shape[0] - 10, 10)]
    ours = EmgPipeline(cal, spec)
    base = StraightforwardChain(spec, cal)
    # same inputs give the same outputs: the comparison is like for like
    for c in chunks[:300]:
        e1, s1 = ours.update(c)
        e2, s2 = base.update(c)
    if not (np.allclose(e1, e2, rtol=1e-7, atol=1e-12) and np.allclose(s1.cc, s2.cc, atol=1e-9)):
        raise RuntimeError("benchmark baseline and pipeline disagree; the comparison is void")

    say("timing the streaming update (8 ch, 10-sample chunks)")
    it = iter(range(10**9))
    n = len(chunks)

    def step_ours():
        ours.update(chunks[next(it) % n])

    def step_base():
        base.update(chunks[next(it) % n])

    # interleave rounds so drift in machine load hits both alike
    ours_t, base_t = [], []
    for _ in range(4):
        ours_t.append(median_us(step_ours, repeats // 4))
        base_t.append(median_us(step_base, repeats // 4))
    ours_us = float(np.median(ours_t))
    base_us = float(np.median(base_t))

    say("timing variable chunk sizes (1..256 samples, as LSL delivers them)")
    var = variable_chunks(rec20, cal, spec, seed=seed, rounds=max(200, repeats // 8))

    say("timing 60 s of 8-channel data in one block")
    rng = np.random.default_rng(seed)
    block = np.tile(rec20, (int(np.ceil(60 * fs / rec20.shape[0])), 1))[: int(60 * fs)]
    block = (block + rng.normal(0, 1e-6, block.shape)).astype(np.float32)
    batch, batch_base = [], []
    for _ in range(7):  # interleaved, fresh pipelines, so both pay the same start-up
        pipe, ref = EmgPipeline(cal, spec), StraightforwardChain(spec, cal)
        t0 = time.perf_counter()
        pipe.update(block)
        batch.append((time.perf_counter() - t0) * 1e3)
        t0 = time.perf_counter()
        ref.update(block)
        batch_base.append((time.perf_counter() - t0) * 1e3)
    say("timing the synthetic armband (motor-unit model) at full co-contraction")
    from semgpbd_sim.emg_source import SimEmgSource

    with SimEmgSource(seed=seed) as emg:
        emg.set_drive(0.5, 1.0)
        emg.start()
        t0 = time.perf_counter()
        for _ in range(300):  # 3 s of 10-sample packets
            emg.read()
        sim_rt = 3.0 / (time.perf_counter() - t0)
    return {
        "sim_emg_realtime_factor": sim_rt,
        "emg_update_us_median": ours_us,
        "baseline_update_us_median": base_us,
        "emg_update_speedup": base_us / ours_us,
        "batch_60s_ms": float(np.median(batch)),
        "batch_60s_ms_baseline": float(np.median(batch_base)),
        "batch_speedup_vs_scipy": float(np.median(batch_base) / np.median(batch)),
        **var,
        "calibration_fit_s": float(np.median(t_fit)),
        "calibration_recording_s": float(rec20.shape[0] / fs),
    }
