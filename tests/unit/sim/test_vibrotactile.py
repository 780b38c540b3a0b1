"""vibrotactile/sim: the recording motor."""

from __future__ import annotations

import math

import pytest

import semgpbd
from semgpbd.clock import SimClock
from semgpbd.drivers.vibrotactile import Pattern, Pulse
from semgpbd.errors import NotConnectedError
from semgpbd_sim.vibrotactile import SimVibrotactile

FB1 = Pattern("FB#1", (Pulse(0.0, 0.2, 1.0), Pulse(0.4, 0.2, 0.5)))


def test_records_commands_with_clock_times():
    clock = SimClock(10.0)
    with SimVibrotactile(clock=clock) as motor:
        motor.play(FB1)
        clock.advance(1.0)
        motor.set_intensity(0.3)
        clock.advance(0.5)
        motor.off()
        log = motor.log
    assert [(c.t, c.kind) for c in log] == [(10.0, "play"), (11.0, "intensity"), (11.5, "intensity")]
    assert log[0].pattern == "FB#1" and log[0].pulses == FB1.pulses and log[0].intensity is None
    assert log[1].intensity == 0.3 and log[2].intensity == 0.0
    with pytest.raises(Exception):
        log[0].t = 0.0  # frozen records
    assert motor.health.samples == 3


def test_intensity_at_reconstructs_patterns_and_preemption():
    clock = SimClock(0.0)
    with SimVibrotactile(clock=clock) as motor:
        assert motor.intensity_at(0.0) == 0.0
        motor.set_intensity(0.7)
        clock.advance(2.0)
        motor.play(FB1)  # pre-empts the continuous 0.7
        clock.advance(0.5)
        motor.play(Pattern("long", (Pulse(0.0, 5.0, 0.2),)))  # pre-empts FB#1's second pulse
        clock.advance(10.0)
        motor.set_intensity(0.4)
        assert motor.intensity_at(-1.0) == 0.0
        assert motor.intensity_at(1.0) == 0.7
        assert motor.intensity_at(2.1) == 1.0
        assert motor.intensity_at(2.3) == 0.0   # gap between FB#1's pulses
        assert motor.intensity_at(2.45) == 0.5  # second pulse
        assert motor.intensity_at(2.6) == 0.2   # pre-empted by "long"
        assert motor.intensity_at(7.6) == 0.0   # "long" ended: silence, not the old 0.7
        assert motor.intensity_at(12.5) == 0.4
        clock.advance(1.0)
    assert motor.intensity_at(14.0) == 0.0  # closing stops the motor


def test_max_update_rate_is_reported_and_violations_marked():
    assert SimVibrotactile().max_update_rate_hz == math.inf
    clock = SimClock()
    with SimVibrotactile(max_update_rate_hz=1.0, clock=clock) as motor:
        assert motor.max_update_rate_hz == 1.0
        motor.set_intensity(0.5)
        clock.advance(0.4)
        motor.set_intensity(0.6)   # too soon for a 1 Hz motor
        clock.advance(1.0)
        motor.set_intensity(0.7)
        assert [c.within_rate for c in motor.log] == [True, False, True]
        assert motor.rate_violations == 1 and motor.health.extra["rate_violations"] == 1
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="max_update_rate_hz"):
            SimVibrotactile(max_update_rate_hz=bad)


def test_commands_need_an_open_device_and_valid_values():
    motor = SimVibrotactile()
    with pytest.raises(NotConnectedError):
        motor.play(FB1)
    with motor:
        with pytest.raises(ValueError, match=r"\[0.0, 1.0\]"):
            motor.set_intensity(1.5)
        with pytest.raises(TypeError):
            motor.play("FB#1")
        assert motor.log == ()


def test_default_config_gives_the_recorder(tmp_path, monkeypatch):
    monkeypatch.delenv("SEMGPBD_CONFIG", raising=False)
    monkeypatch.chdir(tmp_path)
    clock = SimClock(3.0)
    with semgpbd.open_device("vibrotactile", clock=clock) as motor:
        assert isinstance(motor, SimVibrotactile)
        motor.play(FB1)
        assert motor.log[0].t == 3.0
        assert motor.info.backend == "sim"
