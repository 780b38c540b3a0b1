"""Programming benchmarks: one FSM step, one session tick (EMG update + estimator + FSM +
feedback scheduling, 10-sample chunk at 1 kHz, no robot)."""

from __future__ import annotations

import time

import numpy as np

from semgpbd.emg.calibration import fit_calibration
from semgpbd.emg.protocol import CalibrationProtocol
from semgpbd.programming.fsm import ProgrammingFsm
from semgpbd.runtime.calibrate import record_protocol
from semgpbd.runtime.session import ProgrammingSession

__all__ = ["bench_programming"]


def bench_programming(*, repeats: int = 4000, seed: int = 0, progress=None) -> dict[str, float]:
    from semgpbd_sim.emg_source import SimEmgSource
    from semgpbd_sim.vibrotactile import SimVibrotactile

    say = progress or (lambda _m: None)
    say("timing the FSM step on a programming CC trace")
    # a CC trace with requests, modes and actions, so the step runs through its transitions
    rng = np.random.default_rng(seed)
    levels = np.concatenate([np.full(int(d * 1000), v) for d, v in
                             [(1.0, 0.1), (1.5, 0.9), (1.5, 0.1), (0.4, 0.9), (1.5, 0.1), (1.5, 0.9),
                              (1.5, 0.1), (1.8, 0.9), (1.5, 0.1)]])
    cc = np.clip(levels + rng.normal(0, 0.02, levels.size), 0, 1).tolist()
    t = (np.arange(len(cc)) / 1000.0).tolist()
    per_step = []
    for _ in range(7):
        fsm = ProgrammingFsm()
        step = fsm.step
        t0 = time.perf_counter_ns()
        for ti, ci in zip(t, cc):
            step(ti, ci)
        per_step.append((time.perf_counter_ns() - t0) / len(t) / 1e3)

    say("timing one session tick (10-sample chunk: EMG update + estimator + FSM + feedback)")
    with SimEmgSource(script="calibration", seed=seed) as emg:
        rec = record_protocol(emg, CalibrationProtocol())
    cal = fit_calibration(rec.raw, rec.sample_rate, rec.phases)
    with SimEmgSource(script="programming", seed=seed) as emg:
        emg.start()
        chunks = [emg.read() for _ in range(1250)]  # the whole 12.5 s programming script
    with SimVibrotactile() as vib:
        ticks = np.empty(len(chunks) * 3)
        k = 0
        for _ in range(3):
            sess = ProgrammingSession(cal, vibro=vib)
            for c in chunks:
                t0 = time.perf_counter_ns()
                sess.process(c.t, c.data)
                ticks[k] = time.perf_counter_ns() - t0
                k += 1
        events = len(sess.events)
    return {
        "fsm_step_us_median": float(np.median(per_step)),
        "tick_us_median": float(np.median(ticks) / 1e3),
        "tick_us_p99": float(np.percentile(ticks, 99) / 1e3),
        "tick_events_per_run": events,
    }
