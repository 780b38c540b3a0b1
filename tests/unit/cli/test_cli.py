"""The command line, run in-process (JSON on stdout)."""

import json
import shutil
import subprocess

import pytest

from semgpbd.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_devices_json_lists_sim_backends(capsys):
    code, out, _ = run(capsys, "devices", "--json")
    assert code == 0
    doc = json.loads(out)
    names = {r["backend"]: r for r in doc["backends"]}
    assert names["emg/sim"]["available"] and names["emg/sim"]["plugin"] == "sim"
    assert "vibrotactile/sim" in names
    roles = {r["role"]: r["backend"] for r in doc["roles"]}
    assert roles["emg"] == "sim"


def test_calibrate_then_monitor(capsys, tmp_path):
    cal = tmp_path / "cal.json"
    code, out, err = run(capsys, "calibrate", "--json", "--out", str(cal))
    assert code == 0, err
    doc = json.loads(out)
    assert doc["vaf"] >= 0.9
    assert doc["path"] == str(cal.resolve()) and cal.exists()
    code, out, err = run(capsys, "monitor", "--json", "--seconds", "2", "--calibration", str(cal),
                         "--set", 'devices.emg.options.script="fig2"')
    assert code == 0, err
    lines = [json.loads(x) for x in out.splitlines()]
    assert len(lines) == 40  # 2 s at 20 reports/s
    assert all(0.0 <= x["cc"] <= 1.0 and -0.5 <= x["closure"] <= 0.5 for x in lines)
    assert lines[-1]["t"] > lines[0]["t"]


def test_demo_cc_sim_reproduces_fig2(capsys, tmp_path):
    code, out, err = run(capsys, "demo", "cc-sim", "--json", "--out", str(tmp_path))
    assert code == 0, err
    doc = json.loads(out)
    assert doc["relaxed_cc_mean"] <= 0.15
    assert doc["stiff_cc_mean"] >= 0.7
    png = tmp_path / "cc_sim.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_config_error_is_reported_with_key(capsys, tmp_path):
    bad = tmp_path / "semgpbd.toml"
    bad.write_text("[emg]\nmains_hzz = 60\n")
    code, out, err = run(capsys, "devices", "--config", str(bad))
    assert code == 2
    assert "mains_hzz" in err and "mains_hz" in err and str(bad) in err


def test_missing_calibration_says_run_calibrate(capsys, tmp_path):
    code, _, err = run(capsys, "monitor", "--calibration", str(tmp_path / "none.json"))
    assert code == 2 and "semgpbd calibrate" in err


def test_bench_json_has_the_figures(capsys):
    code, out, err = run(capsys, "bench", "--json", "--quick")
    assert code == 0, err
    doc = json.loads(out)
    for key in ("emg_update_us_median", "baseline_update_us_median", "emg_update_speedup",
                "batch_60s_ms", "calibration_fit_s"):
        assert doc[key] > 0
    assert doc["emg_update_speedup"] == pytest.approx(
        doc["baseline_update_us_median"] / doc["emg_update_us_median"])


def test_console_script_installed():
    exe = shutil.which("semgpbd")
    assert exe, "the semgpbd console script is not on PATH; pip install -e . declares it"
    r = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "calibrate" in r.stdout


def test_monitor_shows_fsm_events_of_a_programming_operator(capsys, tmp_path):
    cal = tmp_path / "cal.json"
    assert run(capsys, "calibrate", "--json", "--out", str(cal))[0] == 0
    code, out, err = run(capsys, "monitor", "--json", "--seconds", "12", "--calibration", str(cal),
                         "--set", 'devices.emg.options.script="programming"')
    assert code == 0, err
    docs = [json.loads(x) for x in out.splitlines()]
    events = [d["event"] for d in docs if "event" in d]
    assert [e["kind"] for e in events] == ["request", "mode", "gripper", "request", "mode", "compliance"]
    assert [e["pattern"] for e in events] == ["FB1", "FB2", "FB3", "FB1", "FB2", "FB4"]
    samples = [d for d in docs if "event" not in d]
    assert samples[-1]["gripper"] == "closed" and samples[-1]["compliance"] == "high"
    assert {s["state"] for s in samples} >= {"pbd", "programming_request", "programming_mode"}
