"""The wiring task's ``success`` (seed 000 §III-B3) is the AND of its components: it is false
when any single one fails (issue 12, "tests that let regressions through": ignoring pin
contact or the release passed every test)."""

from __future__ import annotations

import itertools

import pytest

from semgpbd.clock import SimClock
from semgpbd_sim.wiring_scene import GATE_ORDER

_ids = itertools.count()


@pytest.fixture(scope="module")
def scene():
    from semgpbd_sim.arm import SimIiwa

    with SimIiwa(world=f"success-{next(_ids)}", clock=SimClock()) as arm:
        yield arm.world.scene


def _monitor(scene, **changes):
    """Put the scene's monitor in the state of a complete task, then apply ``changes``
    (the monitor's own fields: what the physics would have set)."""
    scene.reset_monitor()
    state = {"_grasped": True, "_gates_passed": list(GATE_ORDER), "_pin_contact": False,
             "_depth": (scene.required_depth_mm + 5.0) / 1000.0, "_released": True}
    state.update(changes)
    for k, v in state.items():
        setattr(scene, k, v)
    return scene.report()


def test_a_complete_task_succeeds(scene):
    r = _monitor(scene)
    assert r["success"] is True and r["inserted"] and r["released"] and not r["pin_contact"]


FAILURES = {
    "not grasped at T1": {"_grasped": False},
    "a gate missed (G3)": {"_gates_passed": ["G1", "G2", "G4"]},
    "no gate passed": {"_gates_passed": []},
    "gates out of order": {"_gates_passed": ["G2", "G1", "G3", "G4"]},
    "a pin touched": {"_pin_contact": True},
    "not inserted deep enough": {"_depth": None},  # filled in below: just short of the depth
    "never entered the bore": {"_depth": float("-inf")},
    "not released": {"_released": False},
}


@pytest.mark.parametrize("what", list(FAILURES))
def test_success_is_false_when_one_component_fails(scene, what):
    change = dict(FAILURES[what])
    if change.get("_depth", 0) is None:
        change["_depth"] = (scene.required_depth_mm - 0.5) / 1000.0
    r = _monitor(scene, **change)
    assert r["success"] is False, f"success ignores: {what}"
    # only that component changed: the others still read as done
    good = _monitor(scene)
    bad = _monitor(scene, **change)
    differs = {k for k in ("grasped", "gates_passed", "pin_contact", "inserted", "released") if good[k] != bad[k]}
    assert len(differs) == 1, differs
