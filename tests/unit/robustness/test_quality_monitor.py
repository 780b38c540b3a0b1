"""The signal-quality monitor (semgpbd.emg.quality) and its hold on the programming FSM."""

import math

import numpy as np
import pytest

from semgpbd.emg.calibration import Calibration
from semgpbd.emg.notch_highpass_rms import FilterSpec
from semgpbd.emg.quality import QualityMonitor, QualitySettings, QualityStatus

FS = 1000.0


def _calibration() -> Calibration:
    # two smooth, distinct channel patterns around an 8-electrode armband (ext dorsal, flex volar)
    ang = np.arange(8) * 2 * np.pi / 8
    ext = np.exp(np.cos(ang) * 2.0)
    flex = np.exp(np.cos(ang - np.pi) * 2.0)
    M = np.stack([ext / np.linalg.norm(ext), flex / np.linalg.norm(flex)], axis=1)
    return Calibration(sample_rate=FS, channels=8, synergies=M, k_ext=1e-4, k_flex=1e-4,
                       closure_a=-1.0, closure_b=0.0, deadzone=0.1,
                       filter={"sample_rate": FS}, quality={"vaf": 0.95})


def _feed(mon, env_row, seconds, t0=0.0, raw=None, chunk=50):
    """Feed a constant envelope (and optional raw generator) for ``seconds``; statuses."""
    out = []
    n = int(round(seconds * FS))
    for a in range(0, n, chunk):
        t = t0 + (a + np.arange(chunk)) / FS
        env = np.tile(env_row, (chunk, 1))
        r = raw(t) if raw is not None else np.random.default_rng(a).normal(0, 1e-5, (chunk, 8))
        out.append(mon.update(t, r, env))
    return out


def test_an_envelope_the_synergies_explain_is_not_degraded():
    cal = _calibration()
    mon = QualityMonitor(cal)
    env = cal.synergies @ np.array([0.6e-4, 0.9e-4])
    st = _feed(mon, env, 5.0)
    assert not any(s.degraded for s in st)
    assert mon.events == [] and mon.recalibrate_count == 0
    assert max(s.residual for s in st) < 1e-9


def test_a_rotated_armband_raises_one_recalibrate_event():
    cal = _calibration()
    mon = QualityMonitor(cal, QualitySettings(shift_after_s=2.0))
    # the same muscles seen two electrodes further round: patterns the synergies do not span
    env = np.roll(cal.synergies @ np.array([0.8e-4, 0.8e-4]), 2)
    st = _feed(mon, env, 6.0)
    assert min(s.residual for s in st) > 0.35
    assert mon.recalibrate_count == 1  # once, not every chunk
    assert [e["kind"] for e in mon.events] == ["recalibrate"]
    first = next(i for i, s in enumerate(st) if s.recalibrate)
    assert 1.9 <= (first + 1) * 0.05 <= 2.1  # after shift_after_s of unexplained activity
    assert "recalibrate" in mon.events[0]["reason"]
    # advice, not a hold: the CC-level degrades gracefully with a rotation
    assert not any(s.degraded for s in st)


def test_a_weak_contraction_is_not_judged_by_its_residual():
    cal = _calibration()
    mon = QualityMonitor(cal, QualitySettings(shift_after_s=1.0))
    # unexplained pattern, but below the activity gate (noise floor, local superficial units)
    env = np.roll(cal.synergies @ np.array([0.3e-4, 0.3e-4]), 2)
    _feed(mon, env, 3.0)
    assert mon.recalibrate_count == 0 and mon.events == []


def test_a_recalibrate_event_plays_its_own_pattern():
    from semgpbd.emg.quality import RECALIBRATE_PATTERN
    from semgpbd.programming.feedback import feedback_patterns

    assert RECALIBRATE_PATTERN.name not in feedback_patterns()
    shapes = {tuple((p.start, p.duration) for p in pat.pulses) for pat in feedback_patterns().values()}
    assert tuple((p.start, p.duration) for p in RECALIBRATE_PATTERN.pulses) not in shapes


def test_clipping_degrades_and_names_the_channel():
    cal = _calibration()
    mon = QualityMonitor(cal, full_scale_v=1e-3)
    env = cal.synergies @ np.array([0.6e-4, 0.6e-4])
    rng = np.random.default_rng(0)

    def raw(t):
        x = rng.normal(0, 2e-4, (t.size, 8))
        x[:, 5] = np.clip(rng.normal(0, 2e-3, t.size), -1e-3, 1e-3)  # channel 5 at its rail
        return x

    st = _feed(mon, env, 1.0, raw=raw)
    assert st[-1].degraded
    assert any("channel(s) 5" in r for r in st[-1].reasons)
    assert not any("channel(s) 0" in r for s in st for r in s.reasons)


def test_clipping_without_a_known_range_is_found_by_the_pile_up():
    cal = _calibration()
    mon = QualityMonitor(cal)
    env = cal.synergies @ np.array([0.6e-4, 0.6e-4])
    rng = np.random.default_rng(1)
    clean = _feed(mon, env, 1.0, raw=lambda t: rng.normal(0, 2e-4, (t.size, 8)))
    assert not any(s.degraded for s in clean)
    clipped = _feed(mon, env, 1.0, t0=1.0,
                    raw=lambda t: np.clip(rng.normal(0, 2e-4, (t.size, 8)), -1.5e-4, 1.5e-4))
    assert clipped[-1].degraded


def test_degraded_state_ends_after_hold_s():
    cal = _calibration()
    mon = QualityMonitor(cal, QualitySettings(hold_s=0.3, clip_window_s=0.1), full_scale_v=1e-3)
    env = cal.synergies @ np.array([0.8e-4, 0.8e-4])
    rng = np.random.default_rng(2)
    _feed(mon, env, 0.5, raw=lambda t: np.clip(rng.normal(0, 2e-3, (t.size, 8)), -1e-3, 1e-3))
    st = _feed(mon, env, 1.0, t0=0.5, raw=lambda t: rng.normal(0, 1e-4, (t.size, 8)))
    assert st[0].degraded and not st[-1].degraded
    # the clip window empties after 0.1 s, then hold_s = 0.3 s more
    back = next(i for i, s in enumerate(st) if not s.degraded)
    assert 0.3 <= (back + 1) * 0.05 <= 0.5
    assert [e["kind"] for e in mon.events] == ["signal_degraded", "signal_ok"]


def test_a_coarse_adc_at_rest_is_not_clipping():
    cal = _calibration()
    mon = QualityMonitor(cal)  # range unknown: the pile-up test
    env = cal.synergies @ np.array([0.1e-5, 0.1e-5])
    rng = np.random.default_rng(3)
    step = 12e-6  # an 8-bit ADC over +-1.5 mV: rest noise spans a few codes only
    st = _feed(mon, env, 1.0, raw=lambda t: np.round(rng.normal(0, 5e-6, (t.size, 8)) / step) * step)
    assert not any(s.degraded for s in st)


@pytest.mark.parametrize("field,value", [("max_residual", math.nan), ("min_activity", -1.0),
                                         ("clip_fraction", math.inf), ("hold_fsm", 1),
                                         ("shift_window_s", 0.5)])
def test_settings_are_validated(field, value):
    with pytest.raises(ValueError, match=field):
        QualitySettings(**{field: value})


def test_settings_from_config_refuse_unknown_keys():
    with pytest.raises(ValueError, match="max_resid"):
        QualitySettings.from_config({"max_resid": 0.3})
    assert QualitySettings.from_config({"max_residual": 0.3}).max_residual == 0.3


class _StubMonitor:
    """Degraded over [t0, t1) of sample time."""

    def __init__(self, t0, t1):
        self.t0, self.t1 = t0, t1
        self.settings = QualitySettings()

    def update(self, t, raw, env, estimate=None):
        bad = self.t0 <= float(t[-1]) < self.t1
        return QualityStatus(bad, ["stub"] if bad else [], events=[])


@pytest.fixture(scope="module")
def sim_calibration():
    from semgpbd.emg.calibration import fit_calibration
    from semgpbd.emg.protocol import CalibrationProtocol
    from semgpbd.runtime.calibrate import record_protocol
    from semgpbd_sim.emg_source import SimEmgSource

    with SimEmgSource(script="calibration", seed=1, conditions="none", chunk_size=50) as emg:
        rec = record_protocol(emg, CalibrationProtocol())
    return fit_calibration(rec.raw, rec.sample_rate, rec.phases)


def _session_events(cal, quality, seconds=12.5):
    from semgpbd.runtime.session import ProgrammingSession
    from semgpbd_sim.emg_source import SimEmgSource

    s = ProgrammingSession(cal, spec=FilterSpec(sample_rate=FS), quality=quality)
    with SimEmgSource(script="programming", seed=1, conditions="none", chunk_size=10) as emg:
        emg.start()
        got = 0
        while got < seconds * FS:
            c = emg.read()
            t = (c.sequence + np.arange(len(c))) / FS
            s.process(t, c.data)
            got += len(c)
    return [e.kind for e in s.events]


def test_a_degraded_signal_holds_the_fsm(sim_calibration):
    # the programming script: request at ~2 s, mode ~3.5 s, gripper ~4.3 s, then compliance
    clean = _session_events(sim_calibration, None)
    assert [k for k in clean if k in ("gripper", "compliance")] == ["gripper", "compliance"]
    held = _session_events(sim_calibration, _StubMonitor(1.5, 5.5))
    # nothing is programmed while degraded: the first action is lost, the FSM stalls into Hold
    # and resumes afterwards; the second action still happens
    assert "stall" in held and "resume" in held
    assert held.index("stall") < held.index("resume")
    assert [k for k in held if k in ("gripper", "compliance")] == ["compliance"]


class _Est:
    def __init__(self, a_ext, a_flex, n):
        self.a_ext = np.full(n, a_ext)
        self.a_flex = np.full(n, a_flex)


def _feed_est(mon, a_ext, a_flex, seconds, t0=0.0, chunk=50):
    cal = mon.cal
    out = []
    for a in range(0, int(round(seconds * FS)), chunk):
        t = t0 + (a + np.arange(chunk)) / FS
        env = np.tile(cal.synergies @ np.array([0.5e-4, 0.5e-4]), (chunk, 1))
        out.append(mon.update(t, np.zeros((chunk, 8)), env, _Est(a_ext, a_flex, chunk)))
    return out


def test_co_contraction_beyond_the_calibrated_maximum_raises_the_scalings():
    mon = QualityMonitor(_calibration())
    st = _feed_est(mon, 1.3, 1.25, 0.5)
    new = [s.rescale for s in st if s.rescale is not None]
    assert len(new) == 1
    assert new[0] == pytest.approx((1.3e-4, 1.25e-4))
    # grown 1.3x: past rescale_advise (1.25), so the person is also told to recalibrate
    assert [e["kind"] for e in mon.events] == ["rescaled", "recalibrate"]
    # within the calibrated range, or only one drive high (a hard grasp, not co-contraction)
    mon2 = QualityMonitor(_calibration())
    _feed_est(mon2, 1.05, 1.05, 2.0)
    _feed_est(mon2, 2.0, 0.3, 2.0, t0=2.0)
    assert mon2.rescale_count == 0 and mon2.k == mon2.k0


def test_rescaling_is_bounded_and_then_asks_for_recalibration():
    mon = QualityMonitor(_calibration(), QualitySettings(rescale_max=1.5))
    _feed_est(mon, 3.0, 3.0, 0.5)
    assert mon.k == pytest.approx((1.5e-4, 1.5e-4))
    assert [e["kind"] for e in mon.events] == ["rescaled", "recalibrate"]
    assert QualityMonitor(_calibration(), QualitySettings(rescale_over=0.0)).update(
        np.arange(50) / FS, np.zeros((50, 8)), np.zeros((50, 8)), _Est(3.0, 3.0, 50)).rescale is None


def test_the_session_uses_the_rescaled_scalings(sim_calibration):
    from semgpbd.runtime.session import ProgrammingSession

    mon = QualityMonitor(sim_calibration, QualitySettings(rescale_window_s=0.05))
    s = ProgrammingSession(sim_calibration, spec=FilterSpec(sample_rate=FS), quality=mon)
    k0 = s.pipeline.estimator.calibration.k_ext
    rng = np.random.default_rng(4)
    big = rng.normal(0, 1e-3, (2000, sim_calibration.channels))  # far beyond the calibrated stiffening
    for a in range(0, 2000, 50):
        s.process((a + np.arange(50)) / FS, big[a:a + 50])
    assert mon.rescale_count >= 1
    assert s.pipeline.estimator.calibration.k_ext == pytest.approx(mon.k[0]) and mon.k[0] > k0


def test_quality_enabled_in_the_config_puts_a_monitor_in_the_session(sim_calibration):
    from semgpbd.config import default_config
    from semgpbd.errors import ConfigError
    from semgpbd.runtime.session import ProgrammingSession, session_parts_from_config

    on = default_config().with_overrides({"quality": {"enabled": True, "max_residual": 0.3}})
    s = ProgrammingSession(sim_calibration, **session_parts_from_config(on))
    assert isinstance(s.quality, QualityMonitor) and s.quality.settings.max_residual == 0.3
    off = default_config().with_overrides({"quality": {"enabled": False}})
    assert ProgrammingSession(sim_calibration, **session_parts_from_config(off)).quality is None
    with pytest.raises(ConfigError, match="shift_after_s"):
        default_config().with_overrides({"quality": {"shift_after_s": 60.0, "shift_window_s": 30.0}})


def test_a_grown_scaling_asks_for_recalibration_once():
    mon = QualityMonitor(_calibration(), QualitySettings(rescale_advise=1.25))
    _feed_est(mon, 1.15, 1.15, 0.5)          # x1.15: rescaled, no advice yet
    assert [e["kind"] for e in mon.events] == ["rescaled"]
    st = _feed_est(mon, 1.15, 1.15, 0.5, t0=1.0)  # now x1.32 in all
    assert [e["kind"] for e in mon.events] == ["rescaled", "rescaled", "recalibrate"]
    assert any(s.recalibrate for s in st) and mon.recalibrate_count == 1
    _feed_est(mon, 1.15, 1.15, 0.5, t0=2.0)
    assert mon.recalibrate_count == 1  # once
