"""``semgpbd replay`` pre-flight from the command line (issue 12 item 4): a program that breaks
a limit is refused before any device opens (exit 2, one stderr line naming sample, time,
value and limit, no journal), and ``replay P --check [--json]`` prints the margins without
opening a device."""

from __future__ import annotations

import json

import numpy as np
import pytest

from semgpbd.cli import main
from semgpbd.pbd.program import Recorder
from semgpbd.storage.program_file import save_program

RATE = 250.0


def _save(path, xs):
    rec = Recorder(RATE)
    for i, x in enumerate(xs):
        rec.add(i / RATE, (x, 0.30, 0.25), (0.0, 1.0, 0.0, 0.0), mode="teleoperated", compliance=0.0,
                gripper_closed=False, cc=0.0)
    save_program(rec.to_program(), path)
    return path


@pytest.fixture
def no_devices(monkeypatch):
    """Any attempt to open a device fails the test."""
    import semgpbd.runtime.devices as devices

    opened = []

    def refuse(*a, **kw):
        opened.append(a)
        raise AssertionError("a device was opened")

    monkeypatch.setattr(devices, "open_session_devices", refuse)
    return opened


@pytest.fixture
def step_program(tmp_path):
    return _save(tmp_path / "step.json", [0.45] * 50 + [0.75] * 50)     # 0.3 m in one 4 ms sample


@pytest.fixture
def slow_program(tmp_path):
    # 0.3 m/s cruise along x with 0.1 s ramps (3 m/s²): fine at speed 1, 0.6 m/s at speed 2
    v = np.r_[np.linspace(0, 0.3, 25), np.full(100, 0.3), np.linspace(0.3, 0, 25), np.zeros(10)]
    return _save(tmp_path / "slow.json", 0.45 - np.cumsum(v) / RATE)


def test_a_step_program_is_refused_before_any_device_opens(step_program, no_devices, capsys):
    code = main(["replay", str(step_program)])
    out, err = capsys.readouterr()
    assert code == 2 and not no_devices
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert "refused before moving: TCP speed: 15 m/s at sample 50 (replay t = 0.200 s)" in lines[0]
    assert "limit 0.5 m/s" in lines[0]
    assert not list(step_program.parent.glob("*journal*"))          # nothing written


@pytest.mark.parametrize("how", [["--speed", "2"], ["--set", "replay.speed=2"]])
def test_the_pre_flight_applies_the_replay_speed(slow_program, no_devices, capsys, how):
    assert main(["replay", str(slow_program), "--check"]) == 0
    capsys.readouterr()
    assert main(["replay", str(slow_program), *how]) == 2
    err = capsys.readouterr().err
    assert "TCP speed: " in err and "(worst 0.6 m/s" in err and not no_devices


def test_the_acceleration_limit_is_read_from_the_config(slow_program, no_devices, capsys):
    assert main(["replay", str(slow_program), "--set", "replay.max_accel_m_s2=1"]) == 2
    assert "acceleration: " in capsys.readouterr().err and not no_devices


def test_check_prints_the_margins_without_opening_a_device(slow_program, no_devices, capsys):
    assert main(["replay", str(slow_program), "--check"]) == 0
    out = capsys.readouterr().out
    assert "OK" in out.splitlines()[0]
    for name in ("workspace x_min", "workspace x_max", "workspace y_min", "workspace y_max", "workspace z_min",
                 "workspace z_max", "TCP speed", "acceleration", "stiffness (translation)", "damping (rotation)"):
        assert name in out
    assert main(["replay", str(slow_program), "--check", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    m = {x["check"]: x for x in doc["margins"]}
    assert doc["ok"] is True and doc["violations"] == []
    assert m["TCP speed"]["value"] == pytest.approx(0.3, rel=0.02) and m["TCP speed"]["limit"] == 0.5
    assert m["workspace z_min"]["margin"] == pytest.approx(0.25 - 0.05)   # the embedded default's box
    assert not no_devices and not list(slow_program.parent.glob("*journal*"))


def test_check_of_a_refused_program_exits_2_and_names_the_violation(step_program, no_devices, capsys):
    assert main(["replay", str(step_program), "--check", "--json"]) == 2
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert doc["ok"] is False and doc["violations"][0].startswith("TCP speed: 15 m/s at sample 50")
    assert len(err.strip().splitlines()) == 1 and "refused before moving" in err
    assert not no_devices


@pytest.mark.parametrize("setting, check", [("replay.speed_m_s=0.002", "gripper speed")])
def test_gripper_settings_the_device_cannot_do_are_refused_before_anything_moves(slow_program, setting, check,
                                                                                 monkeypatch, capsys):
    """Settings inside the config's ranges but outside this gripper's own limits (the sim
    WSG 50: 5-420 mm/s; the schema's bounds are the device-independent ones) are refused once the gripper is open and before it or the arm
    moves: exit 2, one line naming the setting and the limit, no journal. (Was: the start's
    gripper.move raised ValueError, a traceback, and a journal ending 'crashed'.)"""
    import semgpbd.runtime.replay as rp

    moved = []
    monkeypatch.setattr(rp, "approach", lambda *a, **kw: moved.append(a))
    code = main(["replay", str(slow_program), "-q", "--set", setting])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "refused before moving" in err and check in err
    assert not moved
    assert not list(slow_program.parent.glob("*.journal*"))


def test_teach_refuses_gripper_settings_the_device_cannot_do_before_anything_moves(tmp_path, monkeypatch, capsys):
    """teach opens the gripper with the [replay] settings at its start: a finger speed below
    the sim WSG 50's 5 mm/s is exit 2 with one line, no program and no journal (was a
    ValueError traceback from gripper.move). ~5 s: teach needs a calibration, made here with
    the sim armband."""
    from semgpbd.cli import main as cli_main

    cal = tmp_path / "cal.json"
    assert cli_main(["calibrate", "-q", "--out", str(cal)]) == 0
    capsys.readouterr()
    out = tmp_path / "T.json"
    code = cli_main(["teach", "-q", "--out", str(out), "--calibration", str(cal), "--max-seconds", "2",
                     "--set", "replay.speed_m_s=0.002"])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "teach refused before moving" in err and "gripper speed" in err
    assert not out.exists() and not list(tmp_path.glob("*.journal*"))
