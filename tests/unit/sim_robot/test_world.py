"""SimWorld: one pybullet client per session, shared by name, lazy stepping on the clock."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import semgpbd
from semgpbd.clock import SimClock
from semgpbd.drivers.arm import Pose
from semgpbd.errors import NotConnectedError
from semgpbd_sim.arm import SimIiwa, SimPanda
from semgpbd_sim.gripper import SimWsg50
from semgpbd_sim.teleop import SimSpaceMouse
from semgpbd_sim.world import DT, SimWorld


def test_devices_share_one_world_and_the_last_one_closes_it(clock, world_name):
    arm = SimIiwa(world=world_name, clock=clock)
    gripper = SimWsg50(world=world_name, clock=clock)
    with arm, gripper:
        w = arm.world
        assert gripper.world is w and SimWorld.get(world_name) is w and world_name in SimWorld.names()
        assert w.owners == 2 and w.dt == DT == 1e-3
        assert w.rig is not None and w.rig.model.name == "iiwa" and w.scene is not None
        arm.close()
        arm.close()  # idempotent
        assert not w.closed and w.owners == 1
        assert gripper.state().width > 0.1  # still running for the gripper
    assert w.closed and SimWorld.find(world_name) is None and world_name not in SimWorld.names()
    gripper.close()
    with pytest.raises(NotConnectedError):
        w.advance_to(1.0)
    with pytest.raises(NotConnectedError):
        arm.state()
    # reopening gets a fresh world on the same clock
    with arm:
        assert arm.world is not w and arm.world.clock is clock
        np.testing.assert_allclose(arm.world.time, clock.now())


def test_default_clock_is_a_simclock_shared_through_the_world(world_name):
    arm = SimIiwa(world=world_name)
    gripper = SimWsg50(world=world_name)
    teleop = SimSpaceMouse(world=world_name)
    assert isinstance(arm.clock, SimClock) and gripper.clock is arm.clock and teleop.clock is arm.clock
    with arm, gripper:
        assert arm.world.clock is arm.clock


def test_a_world_refuses_a_second_clock_or_scene(clock, world_name):
    with SimIiwa(world=world_name, clock=clock) as arm:
        with pytest.raises(ValueError, match="clock"):
            SimWsg50(world=world_name, clock=SimClock()).open()
        with pytest.raises(ValueError, match="scene"):
            SimWsg50(world=world_name, clock=clock, scene="none").open()
        with pytest.raises(ValueError, match="sim-iiwa"):
            SimPanda(world=world_name, clock=clock).open()
        assert arm.world.owners == 1


def test_lazy_stepping_follows_the_clock(clock, world_name):
    with SimIiwa(world=world_name, clock=clock) as arm:
        w = arm.world
        t0, s0 = w.time, w.steps
        clock.advance(0.0405)
        arm.state()
        assert w.steps - s0 == 41 and w.time >= clock.now() and w.time - clock.now() < DT
        arm.state()  # no time passed: no step
        assert w.steps - s0 == 41
        assert w.advance_to(t0) == 0  # never backwards
        with pytest.raises(ValueError):
            w.advance_to(float("nan"))


def _trajectory(name: str) -> np.ndarray:
    clock = SimClock()
    with SimIiwa(world=name, clock=clock) as arm:
        arm.set_mode("teleoperated")
        s = arm.state()
        k, d = np.array([4000.0] * 3 + [80.0] * 3), np.array([100.0] * 3 + [1.0] * 3)
        out = []
        for i in range(150):
            arm.command(Pose(s.tcp.position + [0.0004 * i, 0.0, -0.0002 * i], s.tcp.orientation), k, d)
            clock.advance(0.004)
            out.append(arm.state().q)
        return np.array(out)


def test_runs_are_bit_identical(world_name):
    a = _trajectory(world_name + "a")
    b = _trajectory(world_name + "b")
    assert np.array_equal(a, b)


def test_opening_prints_nothing():
    # a fresh interpreter: pybullet's import banner and loader chatter must not reach stdout/stderr
    code = ("from semgpbd_sim.arm import SimIiwa\n"
            "from semgpbd_sim.gripper import SimWsg50\n"
            "with SimIiwa(world='q') as a, SimWsg50(world='q') as g:\n"
            "    a.state(); g.state()\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and r.stderr == ""


def test_backends_are_registered_and_configured_by_default(tmp_path, monkeypatch):
    monkeypatch.delenv("SEMGPBD_CONFIG", raising=False)
    monkeypatch.delenv("SEMGPBD_PROFILE", raising=False)
    monkeypatch.chdir(tmp_path)
    reg = semgpbd.get_registry()
    for kind, name in (("arm", "sim-iiwa"), ("arm", "sim-panda"), ("gripper", "sim-wsg50"),
                       ("teleop", "sim-spacemouse")):
        spec = reg.get(kind, name)
        assert spec.requires == ("pybullet",) and spec.availability() == (True, "")
    clock = SimClock()
    with semgpbd.open_device("arm", clock=clock, world="cfg") as arm, \
            semgpbd.open_device("gripper", clock=clock, world="cfg") as gripper, \
            semgpbd.open_device("teleop", clock=clock, world="cfg") as teleop:
        assert isinstance(arm, SimIiwa) and isinstance(gripper, SimWsg50) and isinstance(teleop, SimSpaceMouse)
        assert arm.world is gripper.world and arm.clock is clock
    (tmp_path / "semgpbd.toml").write_text('[devices.arm]\nbackend = "sim-panda"\n'
                                           '[devices.arm.options]\nfriction_nm = "high"\n')
    with pytest.raises(semgpbd.ConfigError, match="friction_nm"):
        semgpbd.open_device("arm")
    (tmp_path / "semgpbd.toml").write_text('[devices.arm]\nbackend = "sim-panda"\n'
                                           '[devices.arm.options]\nfriction = 2.0\n')
    with pytest.raises(semgpbd.ConfigError, match="friction_nm"):
        semgpbd.open_device("arm")
