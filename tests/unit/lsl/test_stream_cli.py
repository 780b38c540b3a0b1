"""``semgpbd stream --to lsl`` in this process."""

from __future__ import annotations

import json

import pytest

from semgpbd.cli import main

from hil_fixtures.lsl import unique_name


def test_stream_sends_the_seconds_asked_and_reports_them(lsl_loopback, capsys):
    name = unique_name("cli")
    assert main(["stream", "--to", "lsl", "--name", name, "--seconds", "0.3", "--json"]) == 0
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert doc["emg_samples"] == 300 and doc["seconds_sent"] == pytest.approx(0.3)
    assert doc["streams"] == {"emg": name} and doc["source"] == "emg/sim" and doc["stopped_by"] == "seconds"
    assert f"publishing emg/sim (8 ch at 1000 Hz) on LSL as '{name}'" in err


def test_stream_refuses_bad_seconds_and_a_mismatched_calibration(lsl_loopback, capsys, tmp_path):
    assert main(["stream", "--seconds", "-1"]) == 2
    assert "argument --seconds: must be in [0.001, 86400], got -1" in capsys.readouterr().err
    assert main(["stream", "--seconds", "0.1", "--calibration", str(tmp_path / "missing.json")]) == 2
    assert "missing.json" in capsys.readouterr().err
