"""Pre-flight (issue 12 item 4): the whole path, offset and speed scaling applied, is checked
against the workspace, speed and acceleration limits, the gains and the gripper settings
before anything moves; a refusal names sample, time, value and limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semgpbd.clock import SimClock
from semgpbd.drivers.arm import ArmMode, ArmState, Pose, RobotArm
from semgpbd.drivers.gripper import GripperLimits
from semgpbd.errors import PreflightError
from semgpbd.pbd.preflight import check_replay, planned_path, preflight
from semgpbd.pbd.program import Recorder
from semgpbd.pbd.safety import GripperSettings, SafetyLimits
from semgpbd.runtime.replay import run_replay

RATE = 250.0
DT = 1 / RATE


def program(points, grip=None, comp=0.0):
    rec = Recorder(RATE)
    for i, p in enumerate(np.asarray(points, float)):
        rec.add(i * DT, p, (0, 0, 0, 1), mode="teleoperated", compliance=comp if np.isscalar(comp) else comp[i],
                gripper_closed=bool(grip[i]) if grip is not None else False, cc=0.0)
    return rec.to_program()


def line(n=500, start=(0.5, 0.0, 0.3), v=(0.1, 0.0, 0.0)):
    """A constant-velocity line (m/s) that starts and ends at rest with a smooth ramp."""
    t = np.arange(n) * DT
    T = t[-1]
    s = T * (10 * (t / T) ** 3 - 15 * (t / T) ** 4 + 6 * (t / T) ** 5)   # min-jerk profile, mean speed |v|
    return np.asarray(start) + np.outer(s, v)


def stiff(c):
    k = 4000.0 - c * 3700.0
    return np.array([k, k, k, 50, 50, 50]), np.full(6, 40.0)


def test_a_0_3_m_step_in_one_sample_is_refused_naming_sample_time_value_and_limit():
    pts = np.tile([0.5, 0.0, 0.3], (100, 1))
    pts[50:, 0] += 0.3                      # 0.3 m in one 4 ms sample
    with pytest.raises(PreflightError, match=r"TCP speed: 15 m/s at sample 50 \(replay t = 0.200 s\) is above "
                                             r"the limit 0.5 m/s") as ei:
        check_replay(program(pts))
    e = ei.value
    assert (e.check, e.sample, e.t, e.limit) == ("TCP speed", 50, pytest.approx(0.2), 0.5)
    assert e.value == pytest.approx(15.0)
    assert "acceleration" in str(e)         # the other check it breaks is named too


def test_a_step_is_refused_by_the_acceleration_limit_alone():
    pts = np.tile([0.5, 0.0, 0.3], (100, 1))
    pts[50:, 0] += 0.03                     # 1.5 m/s over the 20 ms window: under a 2 m/s limit
    with pytest.raises(PreflightError, match=r"^replay refused before moving: acceleration: 75 m/s² at sample 50 ") as ei:
        check_replay(program(pts), limits=SafetyLimits(max_speed_m_s=2.0))
    assert ei.value.sample == 50 and ei.value.value == pytest.approx(0.03 / (5 * DT) / (5 * DT))
    assert ei.value.limit == SafetyLimits().max_accel_m_s2


def test_a_path_leaving_the_workspace_is_refused_at_its_first_sample_outside():
    z = np.linspace(0.3, 0.1, 500)          # down through z = 0.15
    pts = np.column_stack([np.full(500, 0.5), np.zeros(500), z])
    k = int(np.argmax(z < 0.15))
    with pytest.raises(PreflightError, match=f"workspace z_min: .* at sample {k} ") as ei:
        check_replay(program(pts), limits=SafetyLimits(workspace_min=(-1, -1, 0.15)))
    assert ei.value.sample == k and ei.value.t == pytest.approx(k * DT) and ei.value.limit == 0.15
    assert ei.value.value < 0.15
    # at half speed the same sample comes twice as late (the interpolated set-point on the way
    # to it crosses the face already, half a sample earlier)
    with pytest.raises(PreflightError) as ei:
        check_replay(program(pts), speed=0.5, limits=SafetyLimits(workspace_min=(-1, -1, 0.15)))
    assert ei.value.sample == k and 2 * (k - 1) * DT < ei.value.t <= 2 * k * DT


def test_the_offset_is_applied():
    prog = program(line(v=(0.0, 0.0, 0.0)) + [0.0, 0.0, 0.0])  # at rest at (0.5, 0, 0.3)
    lim = SafetyLimits(workspace_max=(0.52, 1.0, 1.0))
    assert check_replay(prog, limits=lim).ok
    assert check_replay(prog, limits=lim, offset=(0.019, 0.0, 0.0)).ok
    with pytest.raises(PreflightError, match="workspace x_max: 0.521 m at sample 0 "):
        check_replay(prog, limits=lim, offset=(0.021, 0.0, 0.0))


def test_speed_scaling_multiplies_speed_and_acceleration():
    prog = program(line(v=(0.3 / (499 * DT), 0.0, 0.0)))     # 0.3 m in 2 s: peak 0.28 m/s
    one = {m.check: m.value for m in preflight(prog).margins}
    two = {m.check: m.value for m in preflight(prog, speed=2.0).margins}
    assert two["TCP speed"] == pytest.approx(2 * one["TCP speed"], rel=0.02)
    assert two["acceleration"] == pytest.approx(4 * one["acceleration"], rel=0.05)
    assert check_replay(prog, speed=1.0).ok
    with pytest.raises(PreflightError, match="TCP speed"):
        check_replay(prog, speed=2.0)


def test_the_margins_name_each_workspace_face_speed_and_acceleration():
    prog = program(line())
    rep = preflight(prog, stiffness_for=stiff)
    m = {x.check: x for x in rep.margins}
    lim = SafetyLimits()
    assert m["workspace x_max"].value == pytest.approx(prog.position[:, 0].max())
    assert m["workspace x_max"].margin == pytest.approx(lim.workspace_max[0] - prog.position[:, 0].max())
    assert m["workspace z_min"].margin == pytest.approx(0.3 - lim.workspace_min[2])
    assert all(f"workspace {a}_{s}" in m for a in "xyz" for s in ("min", "max"))
    assert 0 < m["TCP speed"].value < lim.max_speed_m_s and m["TCP speed"].limit == lim.max_speed_m_s
    assert 0 < m["acceleration"].value < lim.max_accel_m_s2
    assert m["stiffness (translation)"].value == 4000.0 and rep.ok
    d = rep.to_dict()
    assert d["ok"] is True and d["violations"] == [] and len(d["margins"]) == len(rep.margins)


@pytest.mark.parametrize("bad", [math.nan, -1.0, 6000.0])
def test_bad_gains_are_refused(bad):
    def k_of(c):
        k, d = stiff(c)
        if c > 0.5:
            k = k.copy()
            k[1] = bad
        return k, d

    comp = np.r_[np.zeros(250), np.ones(250)]
    with pytest.raises(PreflightError, match=r"stiffness \(translation") as ei:
        check_replay(program(line(), comp=comp), stiffness_for=k_of)
    assert ei.value.sample == 250      # the first sample programmed with that compliance


def test_gripper_settings_beyond_the_devices_limits_are_refused():
    grip = np.r_[np.zeros(100), np.ones(300), np.zeros(100)].astype(bool)
    prog = program(line(), grip=grip)
    dev = GripperLimits(max_width=0.11, max_speed=0.4, max_force=80.0)
    assert check_replay(prog, gripper=GripperSettings(), gripper_limits=dev).ok
    with pytest.raises(PreflightError, match="gripper force: 120 N is above the limit 80 N"):
        check_replay(prog, gripper=GripperSettings(force_n=120.0), gripper_limits=dev)


@pytest.mark.parametrize("key", ["max_speed_m_s", "max_accel_m_s2", "workspace_min", "workspace_max"])
def test_a_nan_limit_fails_closed(key):
    lim = SafetyLimits()
    object.__setattr__(lim, key, (math.nan,) * 3 if key.startswith("workspace") else math.nan)
    with pytest.raises(PreflightError):
        check_replay(program(line()), limits=lim)


def test_the_planned_path_is_the_one_the_replay_commands():
    from semgpbd.pbd.replay_plan import ReplayPlan

    prog = program(line(v=(0.1, 0.05, -0.02)))
    for speed in (0.5, 1.0, 2.5):
        t, pos, _ = planned_path(prog, speed=speed, offset=(0.0, 0.01, 0.0))
        plan = ReplayPlan(prog, speed=speed, offset=(0.0, 0.01, 0.0))
        assert len(t) == int(np.ceil(plan.duration * RATE)) + 1
        for k in (0, 7, len(t) // 2, len(t) - 1):
            np.testing.assert_allclose(pos[k], plan.at(t[k]).position, atol=1e-12)


class _Arm(RobotArm):
    backend = "test-count"
    dof = 7

    def __init__(self, clock):
        super().__init__(clock=clock)
        self.calls = []

    def _open(self):
        pass

    def _close(self):
        pass

    def _state(self):
        self.calls.append("state")
        return ArmState(np.zeros(7), np.zeros(7), Pose(np.array([0.5, 0, 0.3]), np.array([0, 0, 0, 1.0])),
                        np.zeros(6), ArmMode.KINESTHETIC)

    def _set_mode(self, mode):
        self.calls.append("mode")

    def _command(self, pose, k, d):
        self.calls.append("command")


def test_run_replay_refuses_before_anything_moves():
    pts = np.tile([0.5, 0.0, 0.3], (100, 1))
    pts[50:, 0] += 0.3
    clock = SimClock()
    with _Arm(clock) as arm:
        with pytest.raises(PreflightError):
            run_replay(program(pts), arm, None, clock, stiffness_for=stiff)
        assert arm.calls == [] and clock.now() == 0.0
