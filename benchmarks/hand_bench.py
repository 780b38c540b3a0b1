"""Hand benchmark: one myoelectric hand-control tick without physics (seed 002): the EMG
update (10-sample chunk at 1 kHz through filters and estimator: ρ_ref, σ), the synergy
controller (eqs. 9, 11: joint references from σ and the fingertip forces) and the thumb-force
feedback (eq. 12 and its 1 Hz PWM), on prerecorded chunks of a subject closing and opening."""

from __future__ import annotations

import time

import numpy as np

from semgpbd.control.hand_synergy import HandSynergyController, HandSynergyParams, ThumbForceFeedback
from semgpbd.emg.calibration import fit_calibration
from semgpbd.emg.estimator import EmgPipeline
from semgpbd.emg.protocol import CalibrationProtocol
from semgpbd.runtime.calibrate import record_protocol

__all__ = ["bench_hand"]

_CHUNKS = 1000   # 10 s of EMG in 10-sample chunks


def bench_hand(*, seed: int = 0, progress=None) -> dict[str, float]:
    """``hand_tick_us_median`` (and p99): µs per tick, median over 3 passes of 10 s."""
    from semgpbd_sim.emg_source import SimEmgSource
    from semgpbd_sim.hand_model import CLOSED_POSTURE, FINGERS, OPEN_POSTURE

    say = progress or (lambda _m: None)
    say("timing one hand tick (10-sample chunk: EMG update + synergy controller + force feedback)")
    with SimEmgSource(script="calibration", seed=seed) as emg:
        rec = record_protocol(emg, CalibrationProtocol())
    cal = fit_calibration(rec.raw, rec.sample_rate, rec.phases)
    rng = np.random.default_rng(seed)
    closure = np.clip(0.5 + 0.45 * np.sin(np.linspace(0, 6 * np.pi, _CHUNKS)) + rng.normal(0, 0.02, _CHUNKS), 0, 1)
    with SimEmgSource(script="idle", seed=seed) as emg:
        emg.start()
        chunks = []
        for c in closure:
            emg.set_drive(float(c), 0.02)
            chunks.append(emg.read())
    # fingertip forces as a grasp would give them: 0 in free space, rising with closure
    f_t = np.clip(closure - 0.6, 0.0, None) * 2.0
    forces = [{"thumb": float(f), "index": float(f) / 2, "middle": float(f) / 2} for f in f_t]
    lo = np.array([x for f in FINGERS for x in f.lower])
    hi = np.array([x for f in FINGERS for x in f.upper])
    params = HandSynergyParams()
    ticks = np.empty(3 * _CHUNKS)
    k = 0
    for _ in range(3):
        pipe = EmgPipeline(cal)
        ctrl = HandSynergyController(OPEN_POSTURE, CLOSED_POSTURE, lo, hi, params)
        fb = ThumbForceFeedback(params)
        for chunk, f in zip(chunks, forces):
            t0 = time.perf_counter_ns()
            _, est = pipe.update(chunk.data)
            ctrl.update(float(est.sigma.mean()), f, 0.01)
            fb.update(float(chunk.t[-1]), f["thumb"], 0.4)
            ticks[k] = time.perf_counter_ns() - t0
            k += 1
    return {"hand_tick_us_median": float(np.median(ticks) / 1e3),
            "hand_tick_us_p99": float(np.percentile(ticks, 99) / 1e3)}
