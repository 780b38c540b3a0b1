"""`semgpbd calibrate` prints the grade with the figures; --json carries every gate.

Two runs of the simulated protocol in all (each ~10 s on the messy sim): one accepted, one
refused by a threshold set above what the recording reaches.
"""

import json

from semgpbd.cli import main


def test_calibrate_prints_the_grade_and_every_gate_and_json_carries_them(tmp_path, capsys):
    out = tmp_path / "cal.json"
    assert main(["calibrate", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "calibration quality: GOOD" in text or "calibration quality: USABLE" in text
    for gate in ("relaxed_cc", "extensor_falls", "synergy_cosine", "stiff_ratio", "mains_country"):
        assert gate in text
    saved = json.loads(out.read_text())["assessment"]
    assert saved["grade"] in ("good", "usable")
    # what --json prints is what the file holds, with each gate's figure, threshold and pass
    assert main(["--json", "calibrate", "--out", str(tmp_path / "again.json")]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["grade"] == saved["grade"] and doc["failed"] == []
    g = doc["gates"]["relaxed_cc"]
    assert g["pass"] is True and g["threshold"] == 0.15 and 0 <= g["figure"] < 0.15
    assert doc["gates"] == saved["gates"]


def test_a_refusal_is_exit_2_with_the_gates_and_what_to_do(tmp_path, capsys):
    out = tmp_path / "cal.json"
    bad = ["--set", "calibration.max_relaxed_cc=0.001"]
    rc = main(["--json", "calibrate", "--out", str(out), *bad])
    cap = capsys.readouterr()
    assert rc == 2 and not out.exists()
    doc = json.loads(cap.out)  # one JSON document, not two
    assert doc["grade"] == "refused" and doc["failed"] == ["relaxed_cc"]
    assert doc["gates"]["relaxed_cc"]["pass"] is False
    assert doc["error"]["type"] == "CalibrationRefused"
    assert "relax during the first block" in doc["error"]["message"]
    assert "semgpbd: error: calibration refused" in cap.err and "Traceback" not in cap.err
    # without --json the table goes to stderr
    assert main(["calibrate", "--out", str(out), *bad]) == 2
    err = capsys.readouterr().err
    assert "calibration quality: REFUSED" in err and "FAIL" in err and not out.exists()
