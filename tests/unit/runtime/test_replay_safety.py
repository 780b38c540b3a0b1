"""Replay safety at run time (issue 12 item 2): every safety value is validated where it is
built (ConfigError naming the key and the range), and every comparison against a limit
fails closed on NaN, as does a NaN/inf force or pose reading."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semgpbd.errors import ConfigError, SafetyStop
from semgpbd.runtime.replay import GripperSettings, SafetyLimits, approach, run_replay

NAN, INF = math.nan, math.inf
BAD_NUMBERS = [NAN, INF, -INF, 0.0, -1.0, 1e9, "30", True, None, [1.0]]


@pytest.mark.parametrize("key", ["max_force_n", "max_speed_m_s", "max_accel_m_s2"])
@pytest.mark.parametrize("value", BAD_NUMBERS, ids=repr)
def test_a_bad_limit_is_refused_by_the_constructor_and_from_config(key, value):
    with pytest.raises(ConfigError, match=f"replay.{key} must be a finite number in") as ei:
        SafetyLimits(**{key: value})
    assert ei.value.key == f"replay.{key}"
    with pytest.raises(ConfigError, match=f"replay.{key}"):
        SafetyLimits.from_config({key: value})


@pytest.mark.parametrize("box", [
    {"workspace_min": (NAN, -1.0, 0.0)},
    {"workspace_max": (1.0, INF, 1.0)},
    {"workspace_min": (0.0, 0.0)},
    {"workspace_min": "0,0,0"},
    {"workspace_max": (1.0, 1.0, 99.0)},
    {"workspace_min": (0.0, 0.0, 0.5), "workspace_max": (1.0, 1.0, 0.5)},   # empty on z
    {"workspace_min": (0.5, 0.0, 0.0), "workspace_max": (0.4, 1.0, 1.0)},   # inverted on x
], ids=repr)
def test_a_bad_workspace_box_is_refused(box):
    with pytest.raises(ConfigError, match="replay.workspace_m"):
        SafetyLimits(**box)
    with pytest.raises(ConfigError, match="replay.workspace_m"):
        SafetyLimits.from_config(box)


def test_from_config_names_where_the_value_came_from():
    with pytest.raises(ConfigError, match=r"max_force_n .*got nan \(from --set replay.max_force_n=nan\)"):
        SafetyLimits.from_config({"max_force_n": NAN}, source_of=lambda k: f"--set {k}=nan")


def test_good_values_are_kept_as_floats():
    lim = SafetyLimits.from_config({"max_force_n": 12, "max_speed_m_s": 0.25, "workspace_min": [-0.5, -0.5, 0.05],
                                    "workspace_max": [0.9, 0.9, 1.2], "max_accel_m_s2": 5})
    assert (lim.max_force_n, lim.max_speed_m_s, lim.max_accel_m_s2) == (12.0, 0.25, 5.0)
    assert lim.workspace_min == (-0.5, -0.5, 0.05) and lim.workspace_max == (0.9, 0.9, 1.2)


@pytest.mark.parametrize("bad", [
    {"grasp_width_m": NAN}, {"open_width_m": -0.01}, {"speed_m_s": 0.0}, {"force_n": INF},
    {"force_n": 1e6}, {"grasp_width_m": 0.05, "open_width_m": 0.04},
], ids=repr)
def test_bad_gripper_settings_are_refused(bad):
    with pytest.raises(ConfigError, match="replay."):
        GripperSettings(**bad)
    with pytest.raises(ConfigError, match="replay."):
        GripperSettings.from_config(bad)


# -- fail closed: a limit that is NaN anyway (built around the checks) stops, never passes ---
def _forced(limits: SafetyLimits, **values) -> SafetyLimits:
    for k, v in values.items():
        object.__setattr__(limits, k, v)
    return limits


def test_a_nan_force_limit_that_slipped_through_stops_the_replay(rig, doubles):
    with pytest.raises(SafetyStop, match="contact force"):
        run_replay(doubles.descent(), rig.arm, rig.gripper, rig.clock, stiffness_for=doubles.stiffness,
                   limits=_forced(SafetyLimits(), max_force_n=NAN))


def test_a_nan_speed_limit_that_slipped_through_stops_the_replay(rig, doubles):
    with pytest.raises(SafetyStop, match="speed"):
        run_replay(doubles.descent(), rig.arm, rig.gripper, rig.clock, stiffness_for=doubles.stiffness,
                   limits=_forced(SafetyLimits(), max_speed_m_s=NAN), preflight=False)


@pytest.mark.parametrize("which", ["workspace_min", "workspace_max"])
def test_a_nan_workspace_that_slipped_through_stops_the_replay(rig, doubles, which):
    with pytest.raises(SafetyStop, match="workspace"):
        run_replay(doubles.descent(), rig.arm, rig.gripper, rig.clock, stiffness_for=doubles.stiffness,
                   limits=_forced(SafetyLimits(), **{which: (NAN, NAN, NAN)}), preflight=False)


def test_a_nan_limit_stops_the_approach_too(rig, doubles):
    rig.arm.pos = np.array([0.5, 0.0, 0.4])
    with pytest.raises(SafetyStop):
        approach(doubles.descent(), rig.arm, rig.clock, stiffness_for=doubles.stiffness,
                 limits=_forced(SafetyLimits(), max_force_n=NAN))


# -- a non-finite reading is a safety stop --------------------------------------------------
@pytest.mark.parametrize("bad", ["force", "pose"])
def test_a_non_finite_reading_is_a_safety_stop_and_the_arm_holds(rig, doubles, bad):
    rig.arm.bad, rig.arm.bad_after = bad, 40
    with pytest.raises(SafetyStop, match="non-finite") as ei:
        run_replay(doubles.descent(), rig.arm, rig.gripper, rig.clock, stiffness_for=doubles.stiffness)
    res = ei.value.result
    assert not res.completed and 0 < res.ticks < len(doubles.descent())
    assert np.isfinite(res.peak_force_n) and np.isfinite(res.max_speed_m_s)
    _, pose, k = rig.arm.commands[-1]   # the last command is the stiff hold where it was
    assert k[2] == doubles.stiffness(0.0)[0][2]
    np.testing.assert_allclose(pose.position, rig.arm.pos)


def test_a_non_finite_pose_on_the_approach_is_a_safety_stop(rig, doubles):
    rig.arm.pos = np.array([0.5, 0.0, 0.4])
    rig.arm.bad, rig.arm.bad_after = "pose", 5
    with pytest.raises(SafetyStop, match="non-finite"):
        approach(doubles.descent(), rig.arm, rig.clock, stiffness_for=doubles.stiffness)


# -- the other limit checks fail closed too ------------------------------------------------
def _hand(lower, upper):
    from semgpbd.control.hand_synergy import HandSynergyController

    n = 15
    return HandSynergyController(np.zeros(n), np.full(n, 1.0), lower, upper)


@pytest.mark.parametrize("lower, upper", [
    (np.full(15, NAN), np.full(15, 1.5)), (np.full(15, -0.1), np.full(15, NAN)),
    (np.full(15, -INF), np.full(15, 1.5)), (np.full(15, 1.0), np.full(15, 0.5)),
], ids=["nan-lower", "nan-upper", "inf-lower", "inverted"])
def test_hand_joint_limits_that_are_not_finite_or_inverted_are_refused(lower, upper):
    with pytest.raises(ValueError, match="joint limits"):
        _hand(lower, upper)


def test_a_hand_reset_to_a_non_finite_posture_is_refused():
    h = _hand(np.full(15, -0.1), np.full(15, 1.5))
    with pytest.raises(ValueError, match="finite joint angles"):
        h.reset(np.full(15, NAN))
    assert np.isfinite(h.reference).all()


def test_franka_stiffness_check_fails_closed_on_a_nan_limit():
    from types import SimpleNamespace

    from semgpbd_franka.franka import FrankaArm

    fake = SimpleNamespace(_max_k=np.array([NAN, 5000, 5000, 300, 300, 300.0]))
    with pytest.raises(ValueError, match=r"stiffness\[x\]"):
        FrankaArm._check_stiffness(fake, np.array([100.0, 100, 100, 10, 10, 10]))
    FrankaArm._check_stiffness(SimpleNamespace(_max_k=np.full(6, 5000.0)), np.full(6, 100.0))  # a pass


@pytest.mark.parametrize("kw", [{"speed_m_s": NAN}, {"speed_m_s": -0.05}, {"speed_m_s": 0.0}, {"speed_m_s": 5.0},
                                {"rate_hz": NAN}, {"rate_hz": 0.0}, {"settle_s": -1.0}, {"settle_s": INF},
                                {"tolerance_m": NAN}, {"tolerance_m": -0.001}], ids=repr)
def test_approach_refuses_bad_arguments_before_moving(rig, doubles, kw):
    rig.arm.pos = np.array([0.5, 0.0, 0.4])
    with pytest.raises(ValueError, match=next(iter(kw))):
        approach(doubles.descent(), rig.arm, rig.clock, stiffness_for=doubles.stiffness, **kw)
    assert rig.arm.commands == [] and rig.arm.mode.value == "kinesthetic"
