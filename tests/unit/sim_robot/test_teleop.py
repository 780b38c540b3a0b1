"""teleop/sim-spacemouse: a virtual operator's SpaceMouse, and teleoperating the sim arm with it."""

from __future__ import annotations

import numpy as np
import pytest

from semgpbd.clock import SimClock
from semgpbd.control.modes import gains_for
from semgpbd.drivers.arm import Pose
from semgpbd.drivers.teleop import TeleopSample
from semgpbd_sim.arm import SimIiwa
from semgpbd_sim.teleop import SimSpaceMouse


def test_set_twist_is_read_back_with_the_clock_time():
    clock = SimClock(5.0)
    with SimSpaceMouse(clock=clock) as mouse:
        s = mouse.read()
        assert isinstance(s, TeleopSample) and s.t == 5.0 and not s.buttons
        np.testing.assert_array_equal(s.linear, [0, 0, 0])
        mouse.set_twist((0.05, 0.0, -0.02), (0.0, 0.0, 0.3), buttons=(1,))
        clock.advance(0.25)
        s = mouse.read()
        assert s.t == 5.25 and s.buttons == frozenset({1})
        np.testing.assert_array_equal(s.linear, [0.05, 0.0, -0.02])
        np.testing.assert_array_equal(s.angular, [0.0, 0.0, 0.3])
        s.linear[0] = 9.0  # a copy: the device's twist is unchanged
        assert mouse.read().linear[0] == 0.05
        assert mouse.health.samples == 3


def test_script_plays_piecewise_constant_twists_in_clock_time():
    clock = SimClock()
    with SimSpaceMouse(clock=clock) as mouse:
        mouse.set_script([(0.5, (0.1, 0, 0), (0, 0, 0)), (1.0, (0, 0.1, 0), (0, 0, 0), (0,)), (1.5, (0, 0, 0), (0, 0, 0))])
        seen = []
        for _ in range(8):
            s = mouse.read()
            seen.append((round(s.t, 2), tuple(s.linear), tuple(sorted(s.buttons))))
            clock.advance(0.25)
        assert seen == [(0.0, (0, 0, 0), ()), (0.25, (0, 0, 0), ()), (0.5, (0.1, 0, 0), ()),
                        (0.75, (0.1, 0, 0), ()), (1.0, (0, 0.1, 0), (0,)), (1.25, (0, 0.1, 0), (0,)),
                        (1.5, (0, 0, 0), ()), (1.75, (0, 0, 0), ())]
        mouse.set_twist((0.0, 0.0, 0.01))  # takes over from the script
        np.testing.assert_array_equal(mouse.read().linear, [0.0, 0.0, 0.01])


def test_twists_are_validated():
    with SimSpaceMouse(max_linear=0.2, max_angular=0.5) as mouse:
        for bad in [((0.3, 0, 0), (0, 0, 0)), ((0, 0, 0), (0, 0, 0.6)), ((np.nan, 0, 0), (0, 0, 0)),
                    ((0, 0), (0, 0, 0))]:
            with pytest.raises(ValueError, match="twist"):
                mouse.set_twist(*bad)
        with pytest.raises(ValueError, match="button"):
            mouse.set_twist((0, 0, 0), (0, 0, 0), buttons=(-1,))
        with pytest.raises(ValueError, match="increase"):
            mouse.set_script([(1.0, (0, 0, 0), (0, 0, 0)), (0.5, (0, 0, 0), (0, 0, 0))])
    with pytest.raises(ValueError, match="max_linear"):
        SimSpaceMouse(max_linear=0.0)


def test_teleoperating_the_arm_by_integrating_the_twist(world_name):
    # the runtime's loop: read the puck, integrate the set-point, command the stiff arm
    arm = SimIiwa(world=world_name)
    mouse = SimSpaceMouse(world=world_name)
    clock = arm.clock
    assert mouse.clock is clock
    with arm, mouse:
        arm.set_mode("teleoperated")
        k, d = gains_for("teleoperated")
        s = arm.state()
        x, q = s.tcp.position.copy(), s.tcp.orientation
        mouse.set_twist((0.05, 0.0, 0.0))
        for _ in range(250):   # 1 s at 250 Hz
            tw = mouse.read()
            x = x + tw.linear * 0.004
            arm.command(Pose(x, q), k, d)
            clock.advance(0.004)
        mouse.set_twist((0.0, 0.0, 0.0))
        for _ in range(100):
            arm.command(Pose(x, q), k, d)
            clock.advance(0.004)
        moved = arm.state().tcp.position - s.tcp.position
        np.testing.assert_allclose(moved, [0.05, 0.0, 0.0], atol=1e-3)
