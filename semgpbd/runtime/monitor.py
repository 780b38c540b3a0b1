"""Live CC-level and hand closure from any EmgSource and a calibration."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

from semgpbd.drivers.emg import EmgSource
from semgpbd.emg.calibration import Calibration
from semgpbd.emg.estimator import EmgPipeline
from semgpbd.emg.notch_highpass_rms import FilterSpec

__all__ = ["MonitorSample", "monitor_stream"]


@dataclass(frozen=True)
class MonitorSample:
    """One reported instant: sample time (s), CC-level γ, closure ρ_ref, dead-zoned σ,
    mean RMS over channels (V), sequence gaps so far."""

    t: float
    cc: float
    closure: float
    sigma: float
    rms_mean: float
    gaps: int

    def to_dict(self) -> dict:
        return {"t": round(self.t, 4), "cc": self.cc, "closure": self.closure, "sigma": self.sigma,
                "rms_mean_v": self.rms_mean, "gaps": self.gaps}


def monitor_stream(emg: EmgSource, cal: Calibration, *, seconds: float, report_hz: float = 20.0,
                   spec: FilterSpec | None = None, read_timeout: float = 2.0) -> Iterator[MonitorSample]:
    """Stream for ``seconds`` of sample time, yielding ``report_hz`` samples per second."""
    if emg.channels != cal.channels:
        raise ValueError(f"the armband has {emg.channels} channels but the calibration was made "
                         f"with {cal.channels}; recalibrate with this armband")
    if abs(emg.sample_rate - cal.sample_rate) > 1e-9:
        raise ValueError(f"the armband streams at {emg.sample_rate} Hz but the calibration was "
                         f"made at {cal.sample_rate} Hz; recalibrate at this rate")
    if not report_hz > 0:
        raise ValueError(f"report_hz must be > 0, got {report_hz}")
    pipe = EmgPipeline(cal, spec)
    fs = emg.sample_rate
    every = max(1, int(round(fs / report_hz)))
    total = int(round(seconds * fs))
    emg.start()
    seen = 0
    try:
        while seen < total:
            chunk = emg.read(timeout=read_timeout)
            env, est = pipe.update(chunk.data)
            n = len(chunk)
            # report at the samples whose index is a multiple of ``every``
            first = (-seen) % every
            for i in range(first, min(n, total - seen), every):
                yield MonitorSample(t=float(chunk.t[i]), cc=float(est.cc[i]),
                                    closure=float(est.closure[i]), sigma=float(est.sigma[i]),
                                    rms_mean=float(np.mean(env[i])),
                                    gaps=emg.health.sequence_gaps)
            seen += n
    finally:
        emg.stop()
