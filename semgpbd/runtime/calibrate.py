"""Run the calibration protocol on any EmgSource and fit the synergy model.

Phases advance in *sample time* (samples read / sample rate), so a simulated armband runs as
fast as the CPU allows and a real one is paced by its own stream. ``on_phase`` is called at
each phase start (the CLI prints the prompt and a countdown there); a simulated subject
that can follow the protocol is told to (``follow_protocol``), a person follows the prompts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from semgpbd.drivers.emg import EmgSource
from semgpbd.emg.calibration import Calibration, CalibrationSettings, fit_calibration
from semgpbd.emg.notch_highpass_rms import FilterSpec
from semgpbd.emg.protocol import CalibrationProtocol, Phase
from semgpbd.errors import CalibrationError

__all__ = ["ProtocolRecording", "record_protocol", "calibrate_source"]


@dataclass(frozen=True)
class ProtocolRecording:
    """Raw samples [n, L] (V) of one protocol run and its phases (s from the first sample)."""

    raw: np.ndarray
    sample_rate: float
    phases: list[Phase]
    gaps: int


def record_protocol(emg: EmgSource, protocol: CalibrationProtocol, *,
                    on_phase: Callable[[Phase, int, int], None] | None = None,
                    read_timeout: float = 2.0) -> ProtocolRecording:
    """Stream ``emg`` for the whole protocol; ``on_phase(phase, index, count)`` at each start."""
    phases = protocol.phases()
    follow = getattr(emg, "follow_protocol", None)
    if callable(follow):
        follow(protocol)
    fs = float(emg.sample_rate)
    need = int(np.ceil(protocol.duration * fs))
    gaps_before = emg.health.sequence_gaps
    emg.start()
    chunks: list[np.ndarray] = []
    have = 0
    next_phase = 0
    try:
        while have < need:
            t = have / fs
            while next_phase < len(phases) and phases[next_phase].t0 <= t:
                if on_phase is not None:
                    on_phase(phases[next_phase], next_phase, len(phases))
                next_phase += 1
            chunk = emg.read(timeout=read_timeout)
            chunks.append(np.asarray(chunk.data))
            have += len(chunk)
    finally:
        emg.stop()
    gaps = emg.health.sequence_gaps - gaps_before
    if gaps:
        raise CalibrationError(f"the armband dropped samples {gaps} time(s) during the protocol; "
                               "the phases no longer line up with the recording. Move closer / "
                               "check the link and record again")
    raw = np.concatenate(chunks, axis=0)[:need]
    return ProtocolRecording(raw, fs, phases, gaps)


def calibrate_source(emg: EmgSource, *, protocol: CalibrationProtocol, spec: FilterSpec,
                     settings: CalibrationSettings,
                     on_phase: Callable[[Phase, int, int], None] | None = None
                     ) -> tuple[Calibration, ProtocolRecording]:
    """Record the protocol from ``emg`` and fit it."""
    rec = record_protocol(emg, protocol, on_phase=on_phase)
    cal = fit_calibration(rec.raw, rec.sample_rate, rec.phases, spec=spec,
                          full_scale_v=emg.full_scale_v, settings=settings)
    return cal, rec


def assessment_lines(assessment: dict) -> list[str]:
    """Human-readable lines of a :meth:`CalibrationAssessment.to_dict` (grade, each gate's
    figure against its threshold, then what to do)."""
    out = [f"calibration quality: {str(assessment['grade']).upper()}"]
    for name, g in assessment["gates"].items():
        fig = "n/a" if g["figure"] is None else f"{g['figure']:.3g}"
        if not g["pass"]:
            mark = "FAIL" if g["refuses"] else "WARN"
        else:
            mark = "weak" if g["weak"] else "ok"
        out.append(f"  {name:<15} {fig:>9}  ({g['op']} {g['threshold']:g}"
                   f"{' ' + g['unit'] if g['unit'] in ('µV', 's') else ''})  {mark}")
    for advice in assessment["advice"]:
        out.append(f"  -> {advice}")
    return out


def refusal_doc(exc: CalibrationError) -> dict:
    """The ``--json`` document of a refused calibration: grade, gates, advice and the error."""
    from semgpbd.emg.calibration import CalibrationRefused

    doc: dict = {"grade": "refused", "gates": {}, "advice": [str(exc)]}
    if isinstance(exc, CalibrationRefused):
        doc.update(exc.assessment.to_dict())
    doc["error"] = {"type": type(exc).__name__, "message": str(exc)}
    return doc
