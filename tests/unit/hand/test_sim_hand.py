"""``hand/sim``: the pybullet hand as a RobotHand, its servo loop, fingertip force sensing and
the grasp of seed 002's objects (each test a few seconds of simulated time)."""

import itertools

import numpy as np
import pytest

import semgpbd
from semgpbd.clock import SimClock
from semgpbd.config import default_config
from semgpbd.control.hand_synergy import HandSynergyController, HandSynergyParams
from semgpbd.drivers.hand import FINGERTIPS, RobotHand
from semgpbd.errors import NotConnectedError

_ids = itertools.count()
TICK = 0.02


@pytest.fixture
def hand(request):
    from semgpbd_sim.hand import SimHand

    clock = SimClock()
    with SimHand(world=f"hand-test-{next(_ids)}", clock=clock) as h:
        yield h


def _controller(h):
    lo, hi = h.joint_limits
    return HandSynergyController(h.open_posture, h.closed_posture, lo, hi, HandSynergyParams())


def _run(h, ctrl, seconds, sigma):
    """Drive eq. 9 with a constant σ for ``seconds``; returns the thumb force per tick."""
    out = []
    for _ in range(int(round(seconds / TICK))):
        f = h.fingertip_forces()
        h.set_joint_references(ctrl.update(sigma, f, TICK))
        h.clock.advance(TICK)
        out.append(f["thumb"])
    return np.array(out)


def _grasp(h, ctrl, name):
    """Present ``name``, close until the thumb presses ≥ 0.12 N, let go; thumb forces."""
    h.scene.present(name)
    for _ in range(int(6.0 / TICK)):
        f = _run(h, ctrl, TICK, 0.3)
        forces = h.fingertip_forces()
        if forces["thumb"] >= 0.12 and min(forces["index"], forces["middle"]) >= 0.03:
            break
    else:
        pytest.fail(f"the hand did not close on the {name}")
    h.scene.let_go()
    return f


def test_hand_sim_is_the_configured_hand_and_a_robot_hand():
    cfg = default_config()
    assert cfg.device("hand")[:2] == ("hand", "sim")
    with semgpbd.open_device("hand", cfg, clock=SimClock(), world=f"hand-cfg-{next(_ids)}") as h:
        assert isinstance(h, RobotHand)
        assert len(h.joint_names) == 15 and h.joint_names[:3] == ("thumb_cmc", "thumb_mcp", "thumb_ip")
        lo, hi = h.joint_limits
        assert lo.shape == hi.shape == (15,) and np.all(lo < hi)
        assert set(h.fingertip_forces()) == set(FINGERTIPS)
        assert h.info.extra["joints"] == 15
        with pytest.raises(ValueError, match="outside"):
            h.set_joint_references(hi + 0.1)
        with pytest.raises(ValueError):
            h.set_joint_references(np.zeros(14))
    with pytest.raises(NotConnectedError):
        h.fingertip_forces()


def test_joints_follow_their_references_in_free_space(hand):
    q = (hand.open_posture + hand.closed_posture) / 2
    hand.set_joint_references(q)
    hand.clock.advance(1.0)
    np.testing.assert_allclose(hand.joint_positions(), q, atol=0.01)
    assert max(hand.fingertip_forces().values()) == 0.0   # nothing touched


@pytest.mark.parametrize("name", ["box", "cylinder", "sphere"])
def test_tripod_holds_each_object_and_the_thumb_force_is_the_internal_force(hand, name):
    ctrl = _controller(hand)
    _grasp(hand, ctrl, name)
    _run(hand, ctrl, 2.0, 0.15)                   # squeeze a little more, then hold
    held = _run(hand, ctrl, 1.0, 0.0)
    f = hand.fingertip_forces()
    assert not hand.scene.dropped and hand.scene.displacement() < 0.01
    assert hand.scene.touching() >= {"thumb", "index", "middle"}
    assert 0.15 < f["thumb"] < 0.6
    # precision tripod: the thumb opposes index + middle (seed 002 §2.4), within the object's weight
    assert f["thumb"] == pytest.approx(f["index"] + f["middle"], abs=0.05)
    assert np.ptp(held) < 0.01                    # σ = 0 holds the force


def test_force_rises_with_closure_and_falls_when_opening(hand):
    ctrl = _controller(hand)
    _grasp(hand, ctrl, "sphere")
    up = _run(hand, ctrl, 3.0, 0.2)
    down = _run(hand, ctrl, 1.5, -0.2)
    assert up[-1] > up[0] + 0.15 and np.all(np.diff(up[::25]) > 0)
    assert down[-1] < up[-1] - 0.05
    # release: opening far enough lets the object go and the tips read nothing
    _run(hand, ctrl, 4.0, -0.4)
    hand.scene.take_back()
    hand.clock.advance(0.05)
    assert hand.fingertip_forces() == {"thumb": 0.0, "index": 0.0, "middle": 0.0}


def test_the_2_ms_step_agrees_with_1_ms(monkeypatch):
    """The hand world steps at 2 ms (half the demo's cost); the grasp forces match 1 ms steps,
    and a held grasp at 0.6 N stays still (no contact oscillation, as at 2.5 ms)."""
    import semgpbd_sim.hand_world as hw
    from semgpbd_sim.hand import SimHand

    def forces(dt, iterations):
        monkeypatch.setattr(hw, "HAND_DT", dt)
        monkeypatch.setattr(hw, "HAND_SOLVER_ITERATIONS", iterations)
        with SimHand(world=f"hand-dt-{next(_ids)}", clock=SimClock()) as h:
            ctrl = _controller(h)
            h.scene.present("box")
            _run(h, ctrl, 2.5, 0.3)
            h.scene.let_go()
            _run(h, ctrl, 6.0, 0.3)                   # up to about 0.6 N
            held = _run(h, ctrl, 2.0, 0.0)
            return np.array([held[-1], _run(h, ctrl, 1.5, -0.1)[-1]]), np.ptp(held[25:])

    (fine, _), (used, ripple) = forces(1e-3, 50), forces(hw.HAND_DT, hw.HAND_SOLVER_ITERATIONS)
    assert fine[0] > 0.5
    np.testing.assert_allclose(used, fine, atol=0.01)
    assert ripple < 0.003


def test_a_hand_needs_its_own_world():
    from semgpbd_sim.hand import SimHand
    from semgpbd_sim.world import SimWorld

    name = f"hand-shared-{next(_ids)}"
    with SimWorld.get(name, scene="none"):
        with pytest.raises(ValueError, match="scene"):
            SimHand(world=name, clock=SimWorld.shared_clock(name)).open()
