"""One programming session tick: EMG chunk → filters → estimator → FSM (or continuous
mode) → feedback scheduling → the vibration motor.

The runtime owns the devices; the core objects it drives are pure. Time for the core is the
chunk's sample time; the scheduler is told the same time, so a simulated session is
deterministic and a real one follows its armband's clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from semgpbd.config import Config
from semgpbd.emg.calibration import Calibration
from semgpbd.emg.estimator import EmgPipeline, Estimate
from semgpbd.emg.notch_highpass_rms import FilterSpec
from semgpbd.errors import ConfigError, EmgInputError
from semgpbd.programming.continuous import ContinuousCompliance
from semgpbd.programming.feedback import Command, FeedbackScheduler, feedback_patterns
from semgpbd.programming.fsm import Event, FsmConfig, ProgrammingFsm

__all__ = ["TickResult", "ProgrammingSession", "session_parts_from_config"]


@dataclass
class TickResult:
    t: np.ndarray
    envelope: np.ndarray
    estimate: Estimate
    events: list[Event] = field(default_factory=list)
    commands: list[Command] = field(default_factory=list)
    #: the signal-quality verdict for this chunk (None without a quality monitor)
    quality: Any = None


def session_parts_from_config(cfg: Config) -> dict[str, Any]:
    """FSM/continuous settings and patterns from the ``[programming]``/``[feedback]`` sections."""
    prog = cfg.section("programming")
    fb = cfg.section("feedback")
    mode = prog.get("mode", "fsm")
    if mode not in ("fsm", "continuous"):
        raise ConfigError(f"programming.mode must be \"fsm\" or \"continuous\", got {mode!r} "
                          f"in {cfg.path or '<embedded default>'}", key="programming.mode", path=cfg.path)
    try:
        fsm_cfg = FsmConfig.from_config(prog)
    except ValueError as exc:
        raise ConfigError(f"[programming] in {cfg.path or '<embedded default>'}: {exc}",
                          key="programming", path=cfg.path) from None
    patterns = feedback_patterns(short_s=fb["short_s"], long_s=fb["long_s"], gap_s=fb["gap_s"],
                                 fb4_gap_s=fb["fb4_gap_s"])
    parts = {"mode": mode, "fsm": fsm_cfg, "patterns": patterns, "rho_min": fb["rho_min"],
             "rho_max": fb["rho_max"]}
    qsec = cfg.data.get("quality", {})
    if qsec.get("enabled", False):
        from semgpbd.emg.quality import QualitySettings

        try:
            parts["quality"] = QualitySettings.from_config(qsec)
        except ValueError as exc:
            raise ConfigError(f"[quality] in {cfg.path or '<embedded default>'}: {exc}",
                              key="quality", path=cfg.path) from None
    return parts


class ProgrammingSession:
    """Drives the pure core from chunks; sends feedback to ``vibro`` (any Vibrotactile, or None)."""

    def __init__(self, calibration: Calibration, *, spec: FilterSpec | None = None, vibro=None,
                 mode: str = "fsm", fsm: FsmConfig | None = None, patterns=None,
                 rho_min: float = 0.0, rho_max: float = 1.0, quality=None) -> None:
        self.pipeline = EmgPipeline(calibration, spec)
        #: optional :class:`semgpbd.emg.quality.QualityMonitor` (or its QualitySettings, from
        #: which one is made): while it reports the signal degraded the FSM is held (no sample
        #: reaches it, so it stalls into Hold)
        if quality is not None and not hasattr(quality, "update"):
            from semgpbd.emg.quality import QualityMonitor

            quality = QualityMonitor(calibration, quality)
        self.quality = quality
        self.quality_events: list[dict] = []
        self.mode = mode
        fsm = fsm or FsmConfig()
        self.fsm = ProgrammingFsm(fsm)
        self.continuous = ContinuousCompliance(rho_min=rho_min, rho_max=rho_max,
                                               stall_timeout_s=fsm.stall_timeout_s)
        self.patterns = patterns or feedback_patterns()
        self.vibro = vibro
        rate = vibro.max_update_rate_hz if vibro is not None else math.inf
        self.scheduler = FeedbackScheduler(rate)
        self.events: list[Event] = []
        #: samples the FSM refused (non-finite or non-increasing time), skipped by process()
        self.refused_samples = 0

    def process(self, t: np.ndarray, raw: np.ndarray) -> TickResult:
        """One chunk: sample times ``t`` [n] (s) and raw EMG ``raw`` [n, L] (V)."""
        env, est = self.pipeline.update(raw)
        events: list[Event] = []
        commands: list[Command] = []
        sched = self.scheduler
        status = None
        if self.quality is not None:
            status = self.quality.update(t, raw, env, est)
            self.quality_events.extend(status.events)
            if status.recalibrate:
                from semgpbd.emg.quality import RECALIBRATE_PATTERN

                commands += sched.play(float(t[-1]), RECALIBRATE_PATTERN)
            if status.rescale is not None:
                # renormalised drive scalings from the next chunk on (see semgpbd.emg.quality)
                import dataclasses

                from semgpbd.emg.estimator import CoContractionEstimator

                est_old = self.pipeline.estimator
                cal = dataclasses.replace(est_old.calibration, k_ext=status.rescale[0],
                                          k_flex=status.rescale[1])
                self.pipeline.estimator = CoContractionEstimator(cal, est_old.deadzone)
        if status is not None and status.degraded and self.quality.settings.hold_fsm \
                and self.mode == "fsm" and len(t):
            # hold: the FSM gets no sample, and is told the time so that it stalls into Hold
            now = float(t[-1])
            for e in self.fsm.tick(now + self.fsm.config.stall_timeout_s):
                events.append(e)
                commands += sched.stop(e.t)
        elif self.mode == "fsm":
            step = self.fsm.step
            ts = t.tolist()
            for ti, ci in zip(ts, est.cc.tolist()):
                try:
                    out = step(ti, ci)
                except EmgInputError:
                    # a sample the FSM refuses (time not finite / not increasing; the source
                    # boundary repairs stamps, so this is a second line): skipped and counted,
                    # the rest of the chunk and its events go on (they used to be lost)
                    self.refused_samples += 1
                    continue
                if out:
                    for e in out:
                        events.append(e)
                        if e.kind == "stall":
                            commands += sched.stop(e.t)
                        elif e.pattern is not None:
                            commands += sched.play(e.t, self.patterns[e.pattern])
            now = ts[-1] if ts else 0.0
        else:
            now = float(t[-1]) if len(t) else 0.0
            if len(t):
                out = self.continuous.step(now, float(est.cc[-1]))
                commands += sched.set_intensity(now, out.intensity)
        commands += sched.poll(now)
        self._send(commands)
        self.events.extend(events)
        return TickResult(t, env, est, events, commands, status)

    def idle(self, now: float) -> TickResult | None:
        """No chunk arrived by ``now`` (s on the sample clock): stall detection."""
        events: list[Event] = []
        commands: list[Command] = []
        if self.mode == "fsm":
            for e in self.fsm.tick(now):
                events.append(e)
                commands += self.scheduler.stop(e.t)
        else:
            out = self.continuous.tick(now)
            if out is not None and self.scheduler.intensity > 0:
                commands += self.scheduler.stop(now)
        self._send(commands)
        self.events.extend(events)
        return None if not events and not commands else TickResult(
            np.empty(0), np.empty((0, 0)), None, events, commands)  # type: ignore[arg-type]

    def _send(self, commands: list[Command]) -> None:
        if self.vibro is None:
            return
        for c in commands:
            if c.op == "play":
                self.vibro.play(c.pattern)
            elif c.op == "intensity":
                self.vibro.set_intensity(c.intensity)
            else:
                self.vibro.off()
