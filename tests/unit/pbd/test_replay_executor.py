"""The replay executor against test doubles: timing, gripper actions, safety stops."""

import numpy as np
import pytest

from semgpbd.clock import SimClock
from semgpbd.drivers.arm import ArmMode, ArmState, Pose, RobotArm
from semgpbd.drivers.gripper import GraspState, Gripper, GripperLimits, GripperState
from semgpbd.errors import SafetyStop
from semgpbd.pbd.program import Recorder
from semgpbd.runtime.replay import SafetyLimits, approach, run_replay


class WallArm(RobotArm):
    """Kinematic double: the TCP follows the set-point but cannot go below a wall at z_wall;
    pushing into it costs K_z × penetration (the commanded stiffness)."""

    backend = "test-wall"

    def __init__(self, clock, z_wall=-1.0):
        super().__init__(clock=clock)
        self.z_wall = z_wall
        self.pos = np.zeros(3)
        self.force = 0.0
        self.mode = ArmMode.KINESTHETIC
        self.commands = []

    dof = 7

    def _open(self):
        pass

    def _close(self):
        pass

    def _state(self):
        return ArmState(np.zeros(7), np.zeros(7), Pose(self.pos.copy(), np.array([0, 0, 0, 1.0])),
                        np.array([0.0, 0.0, self.force, 0, 0, 0]), self.mode)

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

    def __init__(self, clock):
        super().__init__(clock=clock)
        self.log = []

    limits = GripperLimits(max_width=0.11, max_speed=0.4, max_force=80.0)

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


def descent(z_end=0.1, seconds=2.0, rate=250.0, comp=0.0, grip=True):
    rec = Recorder(rate)
    n = int(seconds * rate)
    for i in range(n):
        z = 0.3 + (z_end - 0.3) * i / (n - 1)
        rec.add(i / rate, (0.5, 0.0, z), (0, 0, 0, 1), mode="kinesthetic", compliance=comp,
                gripper_closed=grip and n // 4 <= i < 3 * n // 4, cc=0.0)
    return rec.to_program()


@pytest.fixture
def devices():
    clock = SimClock()
    with WallArm(clock) as arm, LogGripper(clock) as g:
        yield clock, arm, g


def test_replay_runs_the_whole_program_on_the_clock(devices):
    clock, arm, g = devices
    prog = descent()
    res = run_replay(prog, arm, g, clock, stiffness_for=stiffness)
    assert res.completed and res.stop_reason is None
    assert res.ticks == len(prog)
    assert clock.now() == pytest.approx(prog.duration, abs=1e-9)
    assert arm.mode is ArmMode.REPLAY
    np.testing.assert_allclose(arm.pos, prog.position[-1])
    assert [(round(t, 3), a) for t, a, *_ in g.log] == [(0.5, "close"), (1.5, "open")]


def test_replay_speed_scales_time(devices):
    clock, arm, g = devices
    res = run_replay(descent(), arm, g, clock, stiffness_for=stiffness, speed=0.5)
    assert res.completed and clock.now() == pytest.approx(2 * descent().duration, abs=1e-9)
    assert [round(t, 2) for t, *_ in g.log] == [1.0, 3.0]


def test_force_limit_stops_and_holds(devices):
    clock, arm, g = devices
    arm.z_wall = 0.15
    with pytest.raises(SafetyStop, match="contact force") as ei:
        run_replay(descent(comp=0.0), arm, g, clock, stiffness_for=stiffness,
                   limits=SafetyLimits(max_force_n=20.0))
    res = ei.value.result
    assert not res.completed and res.peak_force_n > 20.0
    _, pose, k = arm.commands[-1]
    assert pose.position[2] == pytest.approx(arm.pos[2])  # holding where it is
    assert k[2] == stiffness(0.0)[0][2]


def test_compliant_program_passes_the_same_wall(devices):
    clock, arm, g = devices
    arm.z_wall = 0.15
    res = run_replay(descent(comp=1.0), arm, g, clock, stiffness_for=stiffness,
                     limits=SafetyLimits(max_force_n=20.0))
    assert res.completed and 0 < res.peak_force_n < 20.0


def test_speed_limit(devices):
    clock, arm, g = devices
    rec = Recorder(250.0)
    for i in range(100):
        x = 0.5 if i < 50 else 0.7  # a 20 cm jump in one sample
        rec.add(i / 250, (x, 0, 0.2), (0, 0, 0, 1), mode="teleoperated", compliance=0,
                gripper_closed=False, cc=0)
    # the run-time check (the pre-flight refuses this path before it moves, see
    # tests/unit/pbd/test_preflight.py)
    with pytest.raises(SafetyStop, match="speed"):
        run_replay(rec.to_program(), arm, g, clock, stiffness_for=stiffness, preflight=False)


def test_workspace_box(devices):
    clock, arm, g = devices
    with pytest.raises(SafetyStop, match="workspace"):
        run_replay(descent(), arm, g, clock, stiffness_for=stiffness,
                   limits=SafetyLimits(workspace_min=(-1, -1, 0.15)), preflight=False)  # the run-time check
    assert arm.commands  # it commanded up to the boundary, then held


# -- from the review: the approach is under the same limits; a NaN force is a violation -------
class NanForceArm(WallArm):
    """Reports a non-finite contact force once ``after`` states have been read."""

    def __init__(self, clock, after=10):
        super().__init__(clock)
        self.after, self.reads = after, 0

    def _state(self):
        st = super()._state()
        self.reads += 1
        if self.reads > self.after:
            st.wrench[0] = float("nan")
        return st


def test_a_non_finite_force_reading_stops_the_replay_instead_of_passing_every_limit():
    clock = SimClock()
    with NanForceArm(clock, after=50) as arm, LogGripper(clock) as g:
        with pytest.raises(SafetyStop, match="non-finite contact force") as ei:
            run_replay(descent(), arm, g, clock, stiffness_for=stiffness)
    res = ei.value.result
    assert not res.completed and np.isfinite(res.peak_force_n) and 0 < res.ticks < len(descent())


def test_approach_refuses_a_start_outside_the_workspace_before_moving(devices):
    clock, arm, g = devices
    prog = descent()  # starts at z = 0.3
    arm.pos = np.array([0.5, 0.0, 0.5])
    with pytest.raises(SafetyStop, match="workspace: the program's start"):
        approach(prog, arm, clock, stiffness_for=stiffness, limits=SafetyLimits(workspace_min=(-1, -1, 0.35)))
    # nothing but the hold where it is was commanded
    assert len(arm.commands) == 1 and np.allclose(arm.commands[0][1].position, [0.5, 0.0, 0.5])


def test_approach_stops_on_contact_force_on_the_way(devices):
    clock, arm, g = devices
    prog = descent()  # starts at (0.5, 0, 0.3); the way there from z = 0.6 crosses a wall at z = 0.4
    arm.pos = np.array([0.5, 0.0, 0.6])
    arm.z_wall = 0.4
    with pytest.raises(SafetyStop, match="contact force .* on the way to the program's start"):
        approach(prog, arm, clock, stiffness_for=stiffness, limits=SafetyLimits(max_force_n=20.0))
    assert arm.pos[2] >= 0.4


def test_approach_goes_to_the_replays_first_set_point_with_the_offset(devices):
    clock, arm, g = devices
    prog = descent()
    arm.pos = prog.position[0].copy()
    dist = approach(prog, arm, clock, stiffness_for=stiffness, offset=(0.0, 0.005, 0.0))
    assert dist == pytest.approx(0.005)
    np.testing.assert_allclose(arm.pos, prog.position[0] + [0.0, 0.005, 0.0], atol=1e-12)


class _Journal:
    """Records appends and commits in order (the SessionJournal calls the replay makes)."""

    def __init__(self):
        self.log = []

    def append_robot(self, t, *args, **kw):
        self.log.append(("robot", round(t, 3)))

    def maybe_commit(self):
        pass

    def commit(self):
        self.log.append(("commit", None))


class _CheckingGripper(LogGripper):
    """Notes, at each action, whether every journal row before it was committed."""

    def __init__(self, clock, journal):
        super().__init__(clock)
        self.journal, self.committed_before = journal, []

    def _grasp(self, width, speed, force, timeout):
        log = self.journal.log
        last_robot = max((i for i, e in enumerate(log) if e[0] == "robot"), default=-1)
        self.committed_before.append(any(e[0] == "commit" for e in log[last_robot + 1:]))
        return super()._grasp(width, speed, force, timeout)


def test_the_journal_is_committed_before_a_gripper_action_blocks():
    clock = SimClock()
    j = _Journal()
    with WallArm(clock) as arm, _CheckingGripper(clock, j) as g:
        run_replay(descent(), arm, g, clock, stiffness_for=stiffness, journal=j)
    assert g.committed_before == [True]


def test_a_program_that_starts_with_the_gripper_closed_closes_it_at_the_start(devices):
    clock, arm, g = devices
    rec = Recorder(250.0)
    for i in range(250):
        rec.add(i / 250, (0.5, 0.0, 0.3), (0, 0, 0, 1), mode="teleoperated", compliance=0.0,
                gripper_closed=i < 125, cc=0.0)
    res = run_replay(rec.to_program(), arm, g, clock, stiffness_for=stiffness)
    assert res.completed
    assert [(round(t, 3), a) for t, a, *_ in g.log] == [(0.0, "close"), (0.5, "open")]
