"""gripper/sim-wsg50: the WSG50's semantics on the sim arm's flange."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semgpbd.drivers.gripper import GraspState
from semgpbd.errors import DeviceFaultError, DeviceTimeoutError
from semgpbd_sim.gripper import SimWsg50


def relative_position(robot) -> np.ndarray:
    """The extremity's centre relative to the TCP (m, base frame)."""
    return robot.scene.extremity_pose()[0] - robot.arm.state().tcp.position


def test_limits_and_argument_checks(robot):
    g = robot.gripper
    lim = g.limits
    assert (lim.max_width, lim.max_speed, lim.max_force) == (0.110, 0.42, 80.0)
    for bad in (dict(width=0.2, speed=0.1), dict(width=-0.01, speed=0.1), dict(width=0.05, speed=0.0),
                dict(width=0.05, speed=1.0), dict(width=math.nan, speed=0.1)):
        with pytest.raises(ValueError):
            g.move(**bad)
    with pytest.raises(ValueError, match="force"):
        g.grasp(0.01, 0.05, 100.0)
    with pytest.raises(ValueError, match="force"):
        g.grasp(0.01, 0.05, -1.0)


def test_home_and_move_reach_the_width_at_the_speed(robot):
    g, clock = robot.gripper, robot.clock
    g.home()
    s = g.state()
    assert s.grasp is GraspState.IDLE and s.width == pytest.approx(0.110, abs=5e-4)
    t0 = clock.now()
    g.move(0.030, 0.1)
    s = g.state()
    assert s.grasp is GraspState.IDLE and s.width == pytest.approx(0.030, abs=5e-4)
    assert clock.now() - t0 == pytest.approx(0.08 / 0.1, abs=0.05)   # 80 mm at 100 mm/s
    g.move(0.030, 0.1)  # already there: returns at once
    assert g.state().width == pytest.approx(0.030, abs=5e-4)
    g.move(0.036, 0.005)  # the slowest speed is a move, not a blocked axis
    assert g.state().width == pytest.approx(0.036, abs=5e-4)


def test_grasp_on_nothing_is_no_part(robot):
    g = robot.gripper
    s = g.grasp(0.020, 0.1, 20.0)
    assert s.grasp is GraspState.NO_PART
    assert s.width == pytest.approx(0.015, abs=5e-4)  # closed to the nominal width - 5 mm
    assert g.held_part is None and not robot.scene.report()["grasped"]


def test_grasps_the_extremity_at_t1_and_holds_it_while_moving_20_cm(robot, grasp, move):
    arm, g, clock, scene = robot.arm, robot.gripper, robot.clock, robot.scene
    s = grasp(arm, g, clock)
    assert s.grasp is GraspState.HOLDING and g.held_part == scene.extremity
    assert s.width == pytest.approx(0.010, abs=5e-4)     # the 10 mm extremity between the jaws
    assert s.force == pytest.approx(30.0)
    rel0 = relative_position(robot)
    # the TCP is the grasp centre: the extremity's axis passes through it
    assert np.linalg.norm(rel0[:2]) < 1e-3
    up = scene.locations["T1"] + [0.0, 0.0, 0.05]
    move(arm, clock, up, 0.1)
    move(arm, clock, up + [0.10, -0.17, 0.0], 0.2)      # 20 cm across the test-bed
    travelled = np.linalg.norm(arm.state().tcp.position - scene.locations["T1"])
    assert travelled > 0.2
    np.testing.assert_allclose(relative_position(robot), rel0, atol=1e-3)
    assert g.state().grasp is GraspState.HOLDING
    assert scene.report()["grasped"] and not scene.report()["released"]


def test_grasp_while_holding_and_move_while_holding_are_refused(robot, grasp):
    g = robot.gripper
    grasp(robot.arm, g, robot.clock)
    with pytest.raises(DeviceFaultError, match="release"):
        g.grasp(0.01, 0.05, 30.0)
    with pytest.raises(DeviceFaultError, match="release"):
        g.move(0.05, 0.1)
    assert g.state().grasp is GraspState.HOLDING


def test_release_lets_the_part_go(robot, grasp, move):
    arm, g, clock, scene = robot.arm, robot.gripper, robot.clock, robot.scene
    grasp(arm, g, clock)
    move(arm, clock, scene.locations["T1"] + [0.0, 0.0, 0.03], 0.05)
    g.release(0.030, 0.1)
    s = g.state()
    assert s.grasp is GraspState.IDLE and s.width == pytest.approx(0.030, abs=5e-4) and g.held_part is None
    clock.advance(0.5)
    # no longer carried: it dropped back into its socket at T1 while the tool stayed up
    assert scene.extremity_tip()[2] < scene.locations["T1"][2] - scene.tip_below_tcp + 0.005
    assert scene.report()["released"]


def test_waits_are_bounded_by_the_timeout(robot):
    g = robot.gripper
    with pytest.raises(DeviceTimeoutError, match="timeout"):
        g.move(0.0, 0.01, timeout=0.05)   # 110 mm at 10 mm/s takes 11 s
    g.stop()
    assert g.state().grasp is GraspState.IDLE


def test_a_gripper_alone_builds_the_robot(clock, world_name):
    with SimWsg50(world=world_name, clock=clock) as g:
        s = g.state()
        assert s.grasp is GraspState.IDLE and s.width == pytest.approx(0.110, abs=1e-4)
        assert g.world.rig.model.name == "iiwa"


def test_a_move_blocked_by_a_part_is_a_fault_not_a_grasp(robot, move):
    arm, g, clock, scene = robot.arm, robot.gripper, robot.clock, robot.scene
    arm.set_mode("replay")
    g.move(0.03, 0.2)
    move(arm, clock, scene.locations["T1"] + [0.0, 0.0, 0.04], 0.2)
    move(arm, clock, scene.locations["T1"], 0.05)
    with pytest.raises(DeviceFaultError, match="blocked") as info:
        g.move(0.0, 0.05)
    assert info.value.name == "E_AXIS_BLOCKED"
    s = g.state()
    assert s.grasp is GraspState.IDLE and s.width == pytest.approx(0.010, abs=1e-3)
    assert g.held_part is None
