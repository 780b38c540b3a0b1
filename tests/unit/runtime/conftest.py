"""Test doubles for the replay-safety tests: a kinematic arm against a wall, a logging gripper,
and the stiffness map the replay takes (handed out as fixtures: test modules import nothing
from each other)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from semgpbd.clock import SimClock
from semgpbd.drivers.arm import ArmMode, ArmState, Pose, RobotArm
from semgpbd.drivers.gripper import GraspState, Gripper, GripperLimits, GripperState
from semgpbd.pbd.program import Recorder


class WallArm(RobotArm):
    """Kinematic double: the TCP follows the set-point but cannot go below a wall at z_wall;
    pushing into it costs K_z × penetration (the commanded stiffness). ``bad_after`` reads of
    the state, ``bad`` ("force" | "pose") goes non-finite."""

    backend = "test-wall"
    dof = 7

    def __init__(self, clock, z_wall=-1.0):
        super().__init__(clock=clock)
        self.z_wall = z_wall
        self.pos = np.zeros(3)
        self.force = 0.0
        self.mode = ArmMode.KINESTHETIC
        self.commands = []
        self.reads = 0
        self.bad, self.bad_after = None, None

    def _open(self):
        pass

    def _close(self):
        pass

    def _state(self):
        self.reads += 1
        wrench = np.array([0.0, 0.0, self.force, 0, 0, 0])
        if self.bad_after is not None and self.reads > self.bad_after:
            if self.bad == "force":
                wrench[2] = np.nan
            else:  # a backend building a Pose from a non-finite reading: Pose refuses it
                Pose(np.array([np.nan, 0.0, 0.0]), np.array([0, 0, 0, 1.0]))
        return ArmState(np.zeros(7), np.zeros(7), Pose(self.pos.copy(), np.array([0, 0, 0, 1.0])),
                        wrench, self.mode)

    def _set_mode(self, mode):
        self.mode = mode

    def _command(self, pose, stiffness, damping):
        self.commands.append((self.clock.now(), pose, stiffness.copy()))
        p = pose.position.copy()
        pen = max(0.0, self.z_wall - p[2])
        p[2] = max(p[2], self.z_wall)
        self.force = stiffness[2] * pen
        self.pos = p


class LogGripper(Gripper):
    backend = "test-log"
    limits = GripperLimits(max_width=0.11, max_speed=0.4, max_force=80.0)

    def __init__(self, clock):
        super().__init__(clock=clock)
        self.log = []

    def _open(self):
        pass

    def _close(self):
        pass

    def _home(self, timeout):
        pass

    def _move(self, width, speed, timeout):
        pass

    def _grasp(self, width, speed, force, timeout):
        self.log.append((self.clock.now(), "close", width, force))
        return GripperState(width, 0.0, force, GraspState.HOLDING)

    def _release(self, width, speed, timeout):
        self.log.append((self.clock.now(), "open", width))

    def _stop(self):
        pass

    def _state(self):
        return GripperState(0.05, 0.0, 0.0, GraspState.IDLE)


def stiffness(c):
    k = 4000.0 - c * (4000.0 - 300.0)
    return np.array([k, k, k, 50, 50, 50]), np.full(6, 40.0)


def path_program(points, rate=250.0, comp=0.0):
    """A program through ``points`` (N x 3, one per sample), tool fixed, gripper open."""
    rec = Recorder(rate)
    for i, p in enumerate(np.asarray(points, float)):
        rec.add(i / rate, p, (0, 0, 0, 1), mode="teleoperated", compliance=comp, gripper_closed=False, cc=0.0)
    return rec.to_program()


def descent(z_end=0.1, seconds=2.0, rate=250.0, comp=0.0):
    n = int(seconds * rate)
    z = 0.3 + (z_end - 0.3) * np.arange(n) / (n - 1)
    return path_program(np.column_stack([np.full(n, 0.5), np.zeros(n), z]), rate, comp)


@pytest.fixture
def doubles():
    return SimpleNamespace(WallArm=WallArm, LogGripper=LogGripper, stiffness=stiffness,
                           path_program=path_program, descent=descent)


@pytest.fixture
def rig():
    clock = SimClock()
    with WallArm(clock) as arm, LogGripper(clock) as g:
        yield SimpleNamespace(clock=clock, arm=arm, gripper=g)


# -- a sim replay that presses the tool down onto the wiring test-bed's plate ----------------
def wall_points(rate=250.0, z_end=0.06):
    """TCP heights (m) of a descent from the sim's start S (0.45, 0.30, 0.25), tool down, onto
    the plate (first contact near z = 0.116), ending at ``z_end``: 10 cm/s to 1 cm above it, 1
    cm/s into contact (the impact stays under 15 N), then 2 cm/s on into the plate (0.4 N per
    tick at 5000 N/m)."""
    zs, z = [0.25] * 10, 0.25
    for v, z_to in ((0.1, 0.125), (0.01, 0.112), (0.02, z_end)):
        z_to = max(z_to, z_end)
        while z > z_to:
            z = max(z - v / rate, z_to)
            zs.append(z)
    return zs + [z] * 50


def wall_program(rate=250.0, z_end=0.06):
    rec = Recorder(rate)
    for i, z in enumerate(wall_points(rate, z_end)):
        rec.add(i / rate, (0.45, 0.30, z), (0.0, 1.0, 0.0, 0.0), mode="teleoperated", compliance=0.0,
                gripper_closed=False, cc=0.0)
    return rec.to_program()


@pytest.fixture
def wall():
    """``wall.program(z_end)``, and ``wall.replay(limits, gains, speed)`` running it on a fresh
    sim iiwa (a world of its own) to the end or a SafetyStop; returns (result, stop or None)."""
    import itertools

    from semgpbd.control.modes import ControlGains
    from semgpbd.errors import SafetyStop
    from semgpbd.runtime.replay import approach, run_replay

    ids = itertools.count()

    def replay(limits, gains=None, speed=1.0, program=None):
        from semgpbd_sim.arm import SimIiwa

        gains = gains or ControlGains()
        k = lambda c: gains.gains_for("replay", c)  # noqa: E731
        prog = program or wall_program()
        clock = SimClock()
        with SimIiwa(world=f"wall-{id(ids)}-{next(ids)}", clock=clock) as arm:
            approach(prog, arm, clock, stiffness_for=k, limits=limits)
            try:
                return run_replay(prog, arm, None, clock, stiffness_for=k, limits=limits, speed=speed), None
            except SafetyStop as exc:
                return exc.result, exc

    return SimpleNamespace(program=wall_program, replay=replay)
