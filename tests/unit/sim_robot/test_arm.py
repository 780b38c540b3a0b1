"""arm/sim-iiwa and arm/sim-panda: the modes of seed 000 eq. 4 as a user of the arm feels them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semgpbd.control.modes import gains_for
from semgpbd.drivers.arm import ArmMode, ArmState, Pose
from semgpbd_sim.arm import SimIiwa, SimPanda
from semgpbd_sim.wiring_scene import PLATE_Z
from semgpbd_sim.world import SimWorld

ARMS = [SimIiwa, SimPanda]
DOWN = np.array([0.0, 1.0, 0.0, 0.0])


@pytest.fixture(params=ARMS, ids=["iiwa", "panda"])
def arm(request, clock, world_name):
    with request.param(world=world_name, clock=clock) as a:
        yield a


def speed_after(arm, clock, seconds: float, dt: float = 0.01) -> float:
    """TCP speed (m/s) over the last ``dt`` of ``seconds``."""
    clock.advance(seconds - dt)
    a = arm.state().tcp.position
    clock.advance(dt)
    return float(np.linalg.norm(arm.state().tcp.position - a)) / dt


def test_opens_holding_the_start_pose_at_s(arm, clock):
    s = arm.state()
    assert isinstance(s, ArmState) and s.mode is ArmMode.REPLAY and arm.dof == 7
    assert s.q.shape == (7,) and s.dq.shape == (7,) and s.wrench.shape == (6,)
    np.testing.assert_allclose(s.tcp.position, arm.world.scene.locations["S"], atol=5e-4)
    assert abs(abs(float(s.tcp.orientation @ DOWN)) - 1.0) < 1e-4  # tool straight down
    clock.advance(1.0)
    np.testing.assert_allclose(arm.state().tcp.position, s.tcp.position, atol=1e-4)


def test_gravity_compensation_holds_the_tool_still(arm, clock):
    arm.set_mode("kinesthetic")
    a = arm.state()
    assert a.mode is ArmMode.KINESTHETIC
    clock.advance(1.0)
    b = arm.state()
    assert np.linalg.norm(b.tcp.position - a.tcp.position) < 1e-3
    assert np.linalg.norm(b.dq) < 1e-3


@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)], ids=["x", "y", "z"])
def test_hand_guiding_push_moves_the_arm_which_stops_when_let_go(arm, clock, direction):
    arm.set_mode("kinesthetic")
    start = arm.state().tcp.position
    arm.apply_hand_force(10.0 * np.array(direction))
    clock.advance(0.5)
    pushed = arm.state()
    assert np.linalg.norm(pushed.tcp.position - start) > 0.100
    # the hand force is part of the measured external wrench
    np.testing.assert_allclose(pushed.wrench[:3], 10.0 * np.array(direction), atol=1e-6)
    arm.apply_hand_force((0.0, 0.0, 0.0))
    assert speed_after(arm, clock, 1.0) < 0.005
    # ... and stays stopped
    assert speed_after(arm, clock, 0.5) < 0.005


def test_kinesthetic_ignores_the_commanded_stiffness(arm, clock):
    arm.set_mode("kinesthetic")
    a = arm.state()
    k, d = gains_for("teleoperated")
    arm.command(Pose(a.tcp.position + [0.05, 0.0, 0.0], a.tcp.orientation), k, d)
    clock.advance(0.5)
    assert np.linalg.norm(arm.state().tcp.position - a.tcp.position) < 1e-3


def test_teleoperated_tracks_a_moving_set_point_within_2_mm(arm, clock):
    arm.set_mode("teleoperated")
    k, d = gains_for("teleoperated")
    s = arm.state()
    x0, q0 = s.tcp.position.copy(), s.tcp.orientation
    v = np.array([0.6, -0.64, -0.48]) * 0.05   # 5 cm/s
    errors = []
    for i in range(1, 376):  # 1.5 s at 250 Hz
        t = i * 0.004
        arm.command(Pose(x0 + v * t, q0), k, d)
        clock.advance(0.004)
        if t > 0.5:
            errors.append(np.linalg.norm(arm.state().tcp.position - (x0 + v * t)))
    assert max(errors) < 0.002
    assert abs(abs(float(arm.state().tcp.orientation @ q0)) - 1.0) < 1e-4


def test_stiffness_sets_the_deflection_under_a_steady_force(arm, clock):
    # seed 000 eq. 3: x̃ = −K_C F, i.e. a 10 N push deflects 10/K
    arm.set_mode("replay")
    s = arm.state()
    for k_lat in (500.0, 2000.0):
        k = np.array([k_lat] * 3 + [50.0] * 3)
        d = np.array([60.0] * 3 + [1.0] * 3)
        arm.command(Pose(s.tcp.position, s.tcp.orientation), k, d)
        arm.apply_hand_force((0.0, 10.0, 0.0))
        clock.advance(2.0)
        dy = arm.state().tcp.position[1] - s.tcp.position[1]
        assert dy == pytest.approx(10.0 / k_lat, rel=0.05)
        arm.apply_hand_force((0.0, 0.0, 0.0))
        clock.advance(1.0)


def test_contact_force_shows_in_the_wrench(clock, world_name, move):
    with SimIiwa(world=world_name, clock=clock) as arm:
        arm.set_mode("replay")
        tip = 0.132 - 0.117  # the fingertips are 15 mm past the TCP, along the tool
        k = np.array([2000.0] * 3 + [100.0] * 3)
        d = np.array([80.0] * 3 + [1.5] * 3)
        above = np.array([0.45, 0.35, PLATE_Z + tip + 0.02])  # clear of the extremity at T1
        move(arm, clock, above, 0.2, k, d)
        assert np.linalg.norm(arm.state().wrench[:3]) < 0.1  # free space
        # set-point 5 mm into the plate: the plate pushes back with about K · 5 mm = 10 N
        target = above - [0.0, 0.0, 0.025]
        move(arm, clock, target, 0.05, k, d, settle_s=0.5)
        s = arm.state()
        assert s.wrench[2] == pytest.approx(10.0, rel=0.1)  # upwards, on the tool
        # static balance (seed 000 eq. 3): the external force equals −K (x_d − x), friction
        # on the pads holding the small lateral offset
        np.testing.assert_allclose(s.wrench[:3], -k[:3] * (target - s.tcp.position), atol=0.5)


def test_commands_are_validated_through_the_interface(arm):
    s = arm.state()
    k, d = gains_for("replay")
    with pytest.raises(ValueError):
        arm.command(Pose([np.nan, 0.0, 0.3], DOWN), k, d)
    with pytest.raises(ValueError):
        Pose([0.5, 0.0, 0.3], [0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="stiffness"):
        arm.command(s.tcp, [np.nan] * 6, d)
    with pytest.raises(ValueError, match="damping"):
        arm.command(s.tcp, k, [-1.0] * 6)
    with pytest.raises(ValueError, match="stiffness"):
        arm.command(s.tcp, k[:3], d)
    with pytest.raises(TypeError):
        arm.command((s.tcp.position, s.tcp.orientation), k, d)
    with pytest.raises(ValueError, match="mode"):
        arm.set_mode("gravity")
    with pytest.raises(ValueError, match="hand force"):
        arm.apply_hand_force((math.inf, 0.0, 0.0))
    with pytest.raises(ValueError, match="hand force"):
        arm.apply_hand_force((1.0, 2.0))
    with pytest.raises(ValueError, match="tcp_offset"):
        arm.set_tcp_offset((0.0, 0.0, math.nan))


def test_constructor_options_are_validated():
    with pytest.raises(ValueError, match="friction_nm"):
        SimIiwa(friction_nm=-1.0)
    with pytest.raises(ValueError, match="start_q"):
        SimIiwa(start_q=[0.0] * 6)
    with pytest.raises(ValueError, match="scene"):
        SimIiwa(scene="kitchen")
    with pytest.raises(ValueError, match="damping_ratio"):
        SimIiwa(damping_ratio=math.nan)


def test_start_q_and_tcp_offset(clock, world_name):
    q = [0.0, 0.5, 0.0, -1.5, 0.0, 1.1, 0.0]
    with SimIiwa(world=world_name, clock=clock, start_q=q, tcp_offset=[0.0, 0.0, 0.2]) as arm:
        s = arm.state()
        np.testing.assert_allclose(s.q, q, atol=1e-6)
        np.testing.assert_allclose(arm.tcp_offset, [0.0, 0.0, 0.2])
        arm.set_tcp_offset([0.0, 0.0, 0.1])
        # the tool points down-ish: moving the TCP 10 cm back along the tool raises it about 10 cm
        assert arm.state().tcp.position[2] - s.tcp.position[2] == pytest.approx(0.1, abs=0.02)
    with pytest.raises(ValueError, match="joint limits"):
        SimIiwa(world=world_name, clock=clock, start_q=[3.0] * 7).open()
    assert SimWorld.find(world_name) is None  # the failed open left no world behind


def test_damping_ratio_option_damps_a_step(clock, world_name):
    def overshoot(zeta: float) -> float:
        with SimIiwa(world=f"{world_name}-{zeta}", clock=clock, damping_ratio=zeta) as arm:
            s = arm.state()
            k = np.array([3000.0] * 3 + [80.0] * 3)
            arm.command(Pose(s.tcp.position + [0.0, 0.02, 0.0], s.tcp.orientation), k, np.zeros(6))
            peak = 0.0
            for _ in range(200):
                clock.advance(0.004)
                peak = max(peak, arm.state().tcp.position[1] - s.tcp.position[1])
            return peak - 0.02
    assert overshoot(1.0) < 0.001 < overshoot(0.3)
