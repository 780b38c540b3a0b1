"""A programming session tick drives FSM events to the vibration motor."""

import numpy as np
import pytest

from semgpbd.clock import SimClock
from semgpbd.programming.fsm import FsmConfig
from semgpbd.runtime.session import ProgrammingSession


@pytest.fixture(scope="module")
def calibration():
    from semgpbd.emg.calibration import fit_calibration
    from semgpbd.emg.protocol import CalibrationProtocol
    from semgpbd.runtime.calibrate import record_protocol
    from semgpbd_sim.emg_source import SimEmgSource

    with SimEmgSource(script="calibration", seed=1) as emg:
        rec = record_protocol(emg, CalibrationProtocol())
    return fit_calibration(rec.raw, rec.sample_rate, rec.phases)


def _drive(session, emg, seconds):
    emg.start()
    n = int(seconds * emg.sample_rate)
    got = 0
    while got < n:
        c = emg.read()
        session.process(c.t, c.data)
        got += len(c)


def test_fsm_patterns_reach_the_motor(calibration):
    from semgpbd_sim.emg_source import SimEmgSource
    from semgpbd_sim.vibrotactile import SimVibrotactile

    clock = SimClock()
    with SimEmgSource(script="programming", seed=1, clock=clock) as emg, \
            SimVibrotactile(clock=clock) as vib:
        s = ProgrammingSession(calibration, vibro=vib)
        _drive(s, emg, 12.5)
        played = [c.pattern for c in vib.log if c.kind == "play"]
    assert played == ["FB1", "FB2", "FB3", "FB1", "FB2", "FB4"]
    assert [e.kind for e in s.events][-1] == "compliance"


def test_stall_switches_the_motor_off_and_holds(calibration):
    from semgpbd_sim.vibrotactile import SimVibrotactile

    with SimVibrotactile(clock=SimClock()) as vib:
        s = ProgrammingSession(calibration, vibro=vib, fsm=FsmConfig(stall_timeout_s=0.1))
        t = np.arange(10) / 1000.0
        s.process(t, np.zeros((10, calibration.channels)))
        res = s.idle(0.2)
        assert [e.kind for e in res.events] == ["stall"]
        assert vib.log[-1].kind in ("off", "intensity") and vib.intensity_at(1e9) == 0.0
        assert s.fsm.state.value == "hold"


def test_continuous_mode_follows_cc(calibration):
    from semgpbd_sim.emg_source import SimEmgSource
    from semgpbd_sim.vibrotactile import SimVibrotactile

    clock = SimClock()
    with SimEmgSource(script="idle", seed=1, clock=clock) as emg, SimVibrotactile(clock=clock) as vib:
        s = ProgrammingSession(calibration, vibro=vib, mode="continuous", rho_min=0.1, rho_max=0.9)
        emg.set_drive(0.5, 0.0)
        _drive(s, emg, 1.0)
        relaxed = vib.intensity_at(clock.now())
        emg.set_drive(0.5, 1.0)
        _drive(s, emg, 1.0)
        stiff = vib.intensity_at(clock.now())
    assert relaxed == pytest.approx(0.9, abs=0.05)   # η = ρmax when γ ≈ 0 (seed 001 eq. 12)
    assert stiff < 0.3
    assert s.events == []  # no FSM in continuous mode
