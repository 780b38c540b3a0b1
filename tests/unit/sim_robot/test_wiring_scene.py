"""The wiring test-bed of seed 000 Fig. 4(b): task locations, gates, compliant insertion at T4."""

from __future__ import annotations

import numpy as np
import pytest

from semgpbd.control.modes import gains_for
from semgpbd_sim.wiring_scene import GATE_ORDER, PLATE_Z

NAMES = ("S", "T1", "G1", "G2", "G3", "T2", "G4", "T3", "T4")


def carry_to_t3(robot, grasp, move):
    """Grasp the extremity at T1, lift it clear of its socket and bring it above T4."""
    arm, clock, loc = robot.arm, robot.clock, robot.scene.locations
    grasp(arm, robot.gripper, clock)
    move(arm, clock, loc["T1"] + [0.0, 0.0, 0.07], 0.1)
    move(arm, clock, loc["T3"], 0.2)


def test_locations_gates_and_displacement(robot):
    scene = robot.scene
    loc = scene.locations
    assert set(loc) == set(NAMES)
    assert all(v.shape == (3,) for v in loc.values())
    assert set(scene.gates) == set(GATE_ORDER)
    for gate in scene.gates.values():
        a, b = gate.pins
        assert np.linalg.norm(a - b) == pytest.approx(0.040)
        assert abs(float((a - b) @ gate.direction)) < 1e-12       # pins across the route
        assert gate.half_gap == pytest.approx(0.016)
        # the extremity's tip passes between the pins, below their tops
        tip = loc[gate.name] - [0.0, 0.0, scene.tip_below_tcp]
        np.testing.assert_allclose(tip[:2], gate.centre[:2])
        assert PLATE_Z < tip[2] < PLATE_Z + gate.pin_height
    mouth = scene.hole_mouth
    assert loc["T4"][2] - scene.tip_below_tcp == pytest.approx(mouth[2] - 0.020)   # 20 mm deep
    np.testing.assert_allclose(loc["T4"][:2], mouth[:2])
    scene.displace(0.005, -0.002)
    assert scene.offset == (0.005, -0.002)
    np.testing.assert_allclose(scene.locations["T4"][:2], loc["T4"][:2] + [0.005, -0.002])
    np.testing.assert_allclose(scene.hole_mouth, mouth + [0.005, -0.002, 0.0])
    np.testing.assert_array_equal(scene.nominal_locations["T4"], loc["T4"])
    scene.displace(0.0, 0.0)  # absolute, not cumulative
    np.testing.assert_allclose(scene.hole_mouth, mouth)
    with pytest.raises(ValueError, match="0.02"):
        scene.displace(0.05, 0.0)


def test_a_gate_passed_through_its_centre_counts_without_contact(robot, grasp, move):
    arm, clock, scene = robot.arm, robot.clock, robot.scene
    loc = scene.locations
    grasp(arm, robot.gripper, clock)
    g1 = scene.gates["G1"]
    move(arm, clock, loc["T1"] + [0.0, 0.0, 0.05], 0.1)
    move(arm, clock, loc["G1"] - 0.04 * g1.direction + [0.0, 0.0, 0.03], 0.2)
    move(arm, clock, loc["G1"] - 0.04 * g1.direction, 0.1)
    move(arm, clock, loc["G1"] + 0.04 * g1.direction, 0.05)
    r = scene.report()
    assert r["gates_passed"] == ["G1"]
    assert r["gate_contacts"] == {"G1": 0, "G2": 0, "G3": 0, "G4": 0} and not r["pin_contact"]
    # into a pin of the next gate: a contact, and no pass
    g2 = scene.gates["G2"]
    pin = g2.pins[0]
    before = loc["G2"] - 0.04 * g2.direction
    move(arm, clock, before, 0.1)
    move(arm, clock, [pin[0], pin[1], before[2]], 0.05)
    r = scene.report()
    assert r["pin_contact"] and r["gate_contacts"]["G2"] >= 1 and r["gate_contacts"]["G1"] == 0
    assert r["gates_passed"] == ["G1"]
    scene.reset_monitor()
    assert scene.report()["gates_passed"] == [] and not scene.report()["pin_contact"]


def descend(robot, move, compliance: str, displacement: float):
    """Replay a straight descent from T3 to the taught T4 with the hole displaced."""
    arm, clock, scene = robot.arm, robot.clock, robot.scene
    taught = scene.nominal_locations
    scene.displace(displacement, 0.0)
    scene.reset_monitor()
    k, d = gains_for("replay", compliance)
    move(arm, clock, taught["T3"], 0.1, k, d)
    move(arm, clock, taught["T4"], 0.02, k, d, settle_s=1.0)
    return scene.report()


def test_high_compliance_inserts_into_a_displaced_hole(robot, grasp, move):
    carry_to_t3(robot, grasp, move)
    r = descend(robot, move, "high", 0.005)
    assert r["inserted"] and r["insertion_depth_mm"] > 18.0
    assert r["peak_force_n"] < 10.0
    # the tool gave way sideways by about the displacement
    assert robot.arm.state().tcp.position[0] - robot.scene.nominal_locations["T4"][0] > 0.003


def test_low_compliance_jams_or_pushes_hard_on_a_displaced_hole(robot, grasp, move):
    carry_to_t3(robot, grasp, move)
    r = descend(robot, move, "low", 0.005)
    assert not r["inserted"] or r["peak_force_n"] > 20.0
    assert r["peak_force_n"] > 20.0


def test_low_compliance_inserts_gently_when_the_hole_is_where_it_was_taught(robot, grasp, move):
    carry_to_t3(robot, grasp, move)
    r = descend(robot, move, "low", 0.0)
    assert r["inserted"] and r["peak_force_n"] < 10.0


def test_the_whole_wiring_task(robot, grasp, move):
    """Seed 000 §III-B3 steps i-vii, then release: the monitor calls it a success."""
    arm, g, clock, scene = robot.arm, robot.gripper, robot.clock, robot.scene
    loc = scene.locations
    scene.displace(0.005, 0.0)       # §III-B4: T4 moved 5 mm
    scene.reset_monitor()
    grasp(arm, g, clock)
    move(arm, clock, loc["T1"] + [0.0, 0.0, 0.05], 0.1)
    g1 = scene.gates["G1"]
    move(arm, clock, loc["G1"] - 0.04 * g1.direction + [0.0, 0.0, 0.05], 0.2)
    move(arm, clock, loc["G1"] - 0.04 * g1.direction, 0.1)
    for name in ("G1", "G2", "G3", "T2", "G4"):
        move(arm, clock, loc[name], 0.1, settle_s=0.05)
    past_g4 = loc["G4"] + 0.04 * scene.gates["G4"].direction
    move(arm, clock, past_g4, 0.1, settle_s=0.05)
    move(arm, clock, past_g4 + [0.0, 0.0, loc["T3"][2] - past_g4[2]], 0.1, settle_s=0.05)  # clear of T4
    k, d = gains_for("replay", "high")
    taught = scene.nominal_locations
    move(arm, clock, taught["T3"], 0.1, k, d)
    move(arm, clock, taught["T4"], 0.02, k, d, settle_s=0.8)
    g.release(0.03, 0.05)
    move(arm, clock, taught["T3"], 0.05, k, d)
    r = scene.report()
    assert r["grasped"] and r["gates_passed"] == list(GATE_ORDER) and not r["pin_contact"]
    assert r["inserted"] and r["released"] and r["peak_force_n"] < 10.0
    assert r["success"] and r["hole_offset_m"] == (0.005, 0.0)
