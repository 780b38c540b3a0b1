"""`semgpbd calibrate` prints the grade with the figures; --json carries every gate."""

import json

from semgpbd.cli import main


def test_calibrate_prints_the_grade_and_every_gate(tmp_path, capsys):
    out = tmp_path / "cal.json"
    assert main(["calibrate", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "calibration quality: GOOD" in text
    for gate in ("relaxed_cc", "extensor_falls", "synergy_cosine", "stiff_ratio", "mains_country"):
        assert gate in text
    assert json.loads(out.read_text())["assessment"]["grade"] == "good"


def test_calibrate_json_carries_grade_figures_thresholds_and_pass(tmp_path, capsys):
    assert main(["--json", "calibrate", "--out", str(tmp_path / "cal.json")]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["grade"] == "good" and doc["failed"] == []
    g = doc["gates"]["relaxed_cc"]
    assert g["pass"] is True and g["threshold"] == 0.15 and 0 <= g["figure"] < 0.15


def test_a_refusal_is_exit_2_with_the_gates_and_what_to_do(tmp_path, capsys):
    out = tmp_path / "cal.json"
    rc = main(["--json", "calibrate", "--out", str(out), "--set", "calibration.max_relaxed_cc=0.001"])
    cap = capsys.readouterr()
    assert rc == 2 and not out.exists()
    doc = json.loads(cap.out)  # one JSON document, not two
    assert doc["grade"] == "refused" and doc["failed"] == ["relaxed_cc"]
    assert doc["gates"]["relaxed_cc"]["pass"] is False
    assert doc["error"]["type"] == "CalibrationRefused"
    assert "relax during the first block" in doc["error"]["message"]
    assert "semgpbd: error: calibration refused" in cap.err and "Traceback" not in cap.err


def test_a_refusal_prints_the_table_to_stderr(tmp_path, capsys):
    rc = main(["calibrate", "--out", str(tmp_path / "cal.json"), "--set", "calibration.max_relaxed_cc=0.001"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "calibration quality: REFUSED" in err and "FAIL" in err
