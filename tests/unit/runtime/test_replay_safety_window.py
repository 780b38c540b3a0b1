"""The run-time TCP speed is measured over SPEED_WINDOW ticks from the first tick on, as the
pre-flight measures the planned path (the arm rests on the first set-point before the replay):
in the first ticks of a replay a one-tick difference must not stand for the speed. A
position-only arm (the Java server's simulated robot) that takes a 3 mm step in one 4 ms tick
right at the start read 0.75 m/s and stopped a program the pre-flight passes at 0.15 m/s
(tests/hil/test_kuka_java_server.py's gripper-tick test failed whenever the link was fast)."""

from __future__ import annotations

import numpy as np
import pytest

from semgpbd.clock import SimClock
from semgpbd.errors import SafetyStop
from semgpbd.pbd.preflight import preflight
from semgpbd.pbd.safety import SPEED_WINDOW
from semgpbd.runtime.replay import SafetyLimits, run_replay

P0 = np.array([0.5, 0.0, 0.3])


def _program(doubles, steps_mm):
    """Rest at P0, then the x offsets (mm) of ``steps_mm`` one per sample, then 20 samples held."""
    xs = [0.0] + list(np.cumsum(steps_mm)) + [float(np.sum(steps_mm))] * 20
    return doubles.path_program([P0 + np.array([x / 1000.0, 0.0, 0.0]) for x in xs])


def _replay(doubles, program, **kw):
    clock = SimClock()
    with doubles.WallArm(clock) as arm:
        arm.pos = P0.copy()
        return run_replay(program, arm, None, clock, stiffness_for=doubles.stiffness, limits=SafetyLimits(), **kw)


def test_a_step_at_the_start_is_measured_over_the_window_as_the_pre_flight_does(doubles):
    program = _program(doubles, [3.0])
    pre = preflight(program, limits=SafetyLimits())
    assert pre.ok                                              # 3 mm over 5 ticks: 0.15 m/s
    res = _replay(doubles, program)
    assert res.completed
    assert res.max_speed_m_s == pytest.approx(0.003 / (SPEED_WINDOW * 0.004), rel=1e-6)


def test_a_sustained_fast_start_is_still_stopped_within_the_window(doubles):
    # 3 mm every tick (0.75 m/s) from the first tick: the pre-flight refuses it; forced past
    # it, the run-time check stops it by the end of the first window
    program = _program(doubles, [3.0] * 15)
    assert not preflight(program, limits=SafetyLimits()).ok
    with pytest.raises(SafetyStop, match="TCP speed") as exc:
        _replay(doubles, program, preflight=False)
    assert exc.value.result.ticks <= SPEED_WINDOW + 1
