"""The lab-script examples in examples/ run against the simulated devices and the protocol
emulators, and do what their docstrings say (issue 16 item 5). Each is imported from its
file and its main(argv) is called, as `python examples/X.py ...` would."""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"


def load(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def calibration(tmp_path_factory):
    out = tmp_path_factory.mktemp("cal") / "cal.json"
    return out


def test_calibrate_and_watch_cc_writes_a_calibration_and_shows_the_stiffenings(calibration, capsys):
    assert load("calibrate_and_watch_cc").main(["--out", str(calibration), "--seconds", "6"]) == 0
    out = capsys.readouterr().out
    doc = json.loads(calibration.read_text())
    assert doc["quality"]["vaf"] > 0.9 and doc["channels"] == 8
    ccs = [float(line.split("]")[1].split()[0]) for line in out.splitlines() if " CC [" in line]
    assert len(ccs) >= 25 and min(ccs) < 0.1 and max(ccs) > 0.5   # relaxed and stiffened seen
    assert "event request" in out                                   # the scripted subject programs


def test_stream_emg_to_csv_has_every_sample_with_cc(calibration, tmp_path, capsys):
    if not calibration.exists():
        load("calibrate_and_watch_cc").main(["--out", str(calibration), "--seconds", "0.2"])
    out = tmp_path / "emg.csv"
    assert load("stream_emg_to_csv").main(["--calibration", str(calibration), "--seconds", "1",
                                           "--out", str(out)]) == 0
    with open(out, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t_s"] + [f"emg{i}_V" for i in range(8)] + ["cc", "closure"]
    data = np.array(rows[1:], dtype=float)
    assert data.shape[0] >= 1000 and np.all(np.diff(data[:, 0]) > 0)
    assert np.allclose(np.diff(data[:, 0]), 1e-3, atol=1e-9)      # 1 kHz, no sample lost
    assert np.all((data[:, 9] >= 0) & (data[:, 9] <= 1.5)) and np.all(np.isfinite(data))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["emg.csv"]   # no .partial left
    assert f"{data.shape[0]} samples written" in capsys.readouterr().out


def test_wsg50_example_against_the_emulator(capsys):
    from hil_fixtures.wsg50 import Wsg50Emulator

    with Wsg50Emulator(object_width_mm=30.0) as emu:
        assert load("wsg50_gripper").main(["--url", emu.url, "--force", "20"]) == 0
    lines = {ln.split()[0]: ln for ln in capsys.readouterr().out.splitlines()[1:]}
    assert "HOLDING" in lines["grasped"] and "30.0 mm" in lines["grasped"] and "20.0 N" in lines["grasped"]
    assert "60.0 mm" in lines["released"] and "IDLE" in lines["released"]


def test_teach_and_replay_from_a_script(calibration, tmp_path, capsys):
    if not calibration.exists():
        load("calibrate_and_watch_cc").main(["--out", str(calibration), "--seconds", "0.2"])
    prog = tmp_path / "prog.json"
    assert load("teach_and_replay").main(["--calibration", str(calibration), "--seconds", "4",
                                          "--out", str(prog)]) == 0
    out = capsys.readouterr().out
    assert "events: request" in out and "replayed: completed True" in out
    from semgpbd.storage.journal import JournalReader
    from semgpbd.storage.program_file import load_program

    program = load_program(prog)
    assert program.duration == pytest.approx(4.0, abs=0.01)
    with JournalReader(tmp_path / "prog.teach.journal") as r:
        assert [e["kind"] for e in r.events() if e["kind"] == "request"] == ["request"]
        assert len(r.robot()["t"]) == len(program)
    with JournalReader(tmp_path / "prog.replay.journal") as r:
        assert r.end_is_complete and len(r.robot()["t"]) >= len(program)
