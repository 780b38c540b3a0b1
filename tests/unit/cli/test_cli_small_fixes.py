"""Small fixes of issue 12 item 11: monitor's t column, -q and liblsl, --json before stream."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import pytest

from semgpbd.cli import main
from semgpbd.storage.calibration_file import save_calibration


def test_monitor_t_column_is_time_since_start_not_the_stream_clock(tmp_path, capsys, monkeypatch,
                                                                     make_calibration):
    """An armband stamped by the host clock (LSL, BLE) starts at the host's uptime."""
    import semgpbd.runtime.monitor as mon

    real = mon.monitor_stream
    uptime = 86400.0 * 3

    def host_stamped(*a, **kw):
        for item in real(*a, **kw):
            yield dataclasses.replace(item, t=item.t + uptime)

    monkeypatch.setattr(mon, "monitor_stream", host_stamped)
    cal = tmp_path / "cal.json"
    save_calibration(make_calibration(8), cal)
    assert main(["-q", "monitor", "--calibration", str(cal), "--seconds", "1", "--no-feedback"]) == 0
    rows = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("t ")]
    ts = [float(r.split()[1]) for r in rows]
    assert ts and ts[0] == pytest.approx(0.0, abs=0.06) and ts[-1] == pytest.approx(1.0, abs=0.1), rows[:3]


def _env():
    env = {**os.environ, "MPLBACKEND": "Agg"}
    for k in ("SEMGPBD_CONFIG", "SEMGPBD_PROFILE", "LSLAPICFG"):
        env.pop(k, None)
    return env


def test_quiet_silences_liblsl_info_lines(tmp_path):
    pytest.importorskip("pylsl")  # an optional dependency (the lsl extra)
    run = lambda *a: subprocess.run([sys.executable, "-m", "semgpbd.cli", *a], cwd=tmp_path, env=_env(),
                                    capture_output=True, text=True, timeout=120)
    loud = run("stream", "--seconds", "0.05")
    assert loud.returncode == 0 and "INFO" in loud.stderr  # liblsl does log by default
    quiet = run("-q", "stream", "--seconds", "0.05")
    assert quiet.returncode == 0 and quiet.stderr == "", quiet.stderr


def test_quiet_keeps_the_operators_liblsl_settings(tmp_path):
    from semgpbd.runtime.liblsl_log import quiet_config_text

    text = quiet_config_text("[multicast]\nResolveScope = link\n[log]\nlevel = 3\n")
    assert "ResolveScope = link" in text and "level = -2" in text and "level = 3" not in text
    assert quiet_config_text("key = 1\n") is None  # not INI (no section): left to liblsl as it is
    assert "level = -2" in quiet_config_text(None)


def test_json_before_stream_prints_one_json_document(tmp_path, capsys):
    pytest.importorskip("pylsl")
    assert main(["--json", "-q", "stream", "--seconds", "0.05"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["to"] == "lsl" and doc["emg_samples"] > 0


def test_an_os_error_mid_run_is_one_line_and_exit_1(monkeypatch, capsys):
    import semgpbd.cli as cli

    def full_disk(args):
        raise OSError(28, "No space left on device", "/data/p.json")

    monkeypatch.setattr(cli, "cmd_devices", full_disk)
    assert main(["devices"]) == 1
    err = capsys.readouterr().err
    assert err == "semgpbd: error: No space left on device (/data/p.json)\n"
