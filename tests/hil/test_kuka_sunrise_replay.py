"""Acceptance: ``semgpbd replay PROGRAM`` runs a sim-taught program against the KUKA Sunrise
emulator (wiring test-bed loaded, real time) with the same result as against the sim backend.

The program is taught on the sim rig by the virtual operator, cut at 14 s (grasp at T1 and
gates G1-G3), to keep the real-time replay short. The gripper of the KUKA run is the sim WSG50
inside the emulator's world (:class:`hil_fixtures.kuka_sunrise.EmulatorGripper`, added to the
registry for the test only), so the emulated arm really carries the cable extremity; the
scene report is read on the emulator's side.
"""

from __future__ import annotations

import io
import json
from contextlib import redirect_stdout

import pytest

import semgpbd
from semgpbd.cli import main
from semgpbd.registry import BackendSpec


def _run(*argv: str) -> tuple[int, dict]:
    buf = io.StringIO()
    with redirect_stdout(buf):
        code = main(list(argv))
    return code, json.loads(buf.getvalue())


@pytest.fixture(scope="module")
def program(tmp_path_factory):
    d = tmp_path_factory.mktemp("kuka-replay")
    path = d / "P.json"
    code, doc = _run("teach", "--json", "-q", "--out", str(path), "--calibration", str(d / "cal.json"),
                     "--max-seconds", "14")
    assert code == 0 and doc["scene"]["grasped"] and doc["scene"]["gates_passed"] == ["G1", "G2", "G3"]
    return path


def test_replay_on_the_kuka_emulator_matches_the_sim_replay(program, make_kuka_sunrise, monkeypatch):
    reg = semgpbd.get_registry()
    monkeypatch.setitem(reg._specs, ("gripper", "kuka-emu-wsg50"),
                        BackendSpec("gripper", "kuka-emu-wsg50", "hil_fixtures.kuka_sunrise:EmulatorGripper", "test"))
    _, sim = _run("replay", str(program), "--json", "-q")
    emu = make_kuka_sunrise(scene="wiring")
    code, kuka = _run("replay", str(program), "--json", "-q",
                      "--set", 'devices.arm.backend="kuka-sunrise"',
                      "--set", 'devices.arm.options.host="127.0.0.1"',
                      "--set", f"devices.arm.options.port={emu.port}",
                      "--set", 'devices.gripper.backend="kuka-emu-wsg50"',
                      "--set", f"devices.gripper.options.port={emu.port}")
    scene = emu.scene_report()
    s, k = sim["replay"], kuka["replay"]
    assert code == 0, (kuka["safety_stop"], k)
    assert k["completed"] and s["completed"] and kuka["safety_stop"] is None and sim["safety_stop"] is None
    assert k["ticks"] == s["ticks"] and k["gripper_actions"] == s["gripper_actions"]
    # the emulator's physics runs on the wall clock: on a starved machine it drops time
    # (slips) and the arm lags its set-points; the figures say whether that happened
    assert k["max_tracking_error_m"] < 0.010 and abs(k["max_tracking_error_m"] - s["max_tracking_error_m"]) < 0.005, \
        {"kuka_m": k["max_tracking_error_m"], "sim_m": s["max_tracking_error_m"], "emulator_slips": emu.slips,
         "emulator_slipped_s": emu.slipped_s}
    for key in ("grasped", "gates_passed", "pin_contact", "inserted"):
        assert scene[key] == sim["scene"][key], (key, scene, sim["scene"])
    assert scene["peak_force_n"] < 20.0
    assert emu.errors == [] and emu.faults.injected == 0
