"""Fixtures for the pybullet robot tests: a fresh world per test, straight-line moves, the
grasp of the cable extremity (helpers handed out as fixtures, like tests/unit/emg)."""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest

from semgpbd.clock import SimClock
from semgpbd.control.modes import gains_for
from semgpbd.drivers.arm import Pose

DOWN = np.array([0.0, 1.0, 0.0, 0.0])   # tool pointing straight down
SESSION_DT = 0.004                      # s: commands at 250 Hz, as the session loop

_ids = itertools.count()


@pytest.fixture
def clock() -> SimClock:
    return SimClock()


@pytest.fixture
def world_name(request) -> str:
    """A world of its own for every test (worlds are shared by name within a process)."""
    return f"t{next(_ids)}-{request.node.name[:40]}"


def move_linear(arm, clock, target, speed, stiffness=None, damping=None, *, orientation=DOWN,
                settle_s=0.3):
    """Command a straight line from the current set-point to ``target`` at ``speed`` (m/s),
    one set-point every 4 ms, then hold ``target`` for ``settle_s``."""
    if stiffness is None:
        stiffness, damping = gains_for("replay", "low")
    start = arm.rig.setpoint[0]
    target = np.asarray(target, dtype=float)
    n = max(1, int(np.ceil(np.linalg.norm(target - start) / speed / SESSION_DT)))
    for i in range(1, n + 1):
        arm.command(Pose(start + (target - start) * i / n, orientation), stiffness, damping)
        clock.advance(SESSION_DT)
    for _ in range(int(round(settle_s / SESSION_DT))):
        arm.command(Pose(target, orientation), stiffness, damping)
        clock.advance(SESSION_DT)


def grasp_extremity(arm, gripper, clock):
    """From the start S: open, come down onto the extremity at T1 and grasp it."""
    loc = arm.world.scene.locations
    arm.set_mode("replay")
    gripper.move(0.03, 0.2)
    move_linear(arm, clock, loc["T1"] + [0.0, 0.0, 0.04], 0.2)
    move_linear(arm, clock, loc["T1"], 0.05)
    return gripper.grasp(0.010, 0.05, 30.0)


@pytest.fixture
def move():
    return move_linear


@pytest.fixture
def grasp():
    return grasp_extremity


@pytest.fixture
def robot(request, clock, world_name):
    """An open sim arm (iiwa, or the class given by indirect parametrisation) and WSG50 in a
    world of their own with the wiring scene."""
    from semgpbd_sim.arm import SimIiwa
    from semgpbd_sim.gripper import SimWsg50

    cls = getattr(request, "param", SimIiwa)
    with cls(world=world_name, clock=clock) as arm, SimWsg50(world=world_name, clock=clock) as gripper:
        yield SimpleNamespace(arm=arm, gripper=gripper, clock=clock, scene=arm.world.scene,
                              world=arm.world)
