"""emg/lsl across processes over real liblsl on loopback: the round trip, ``monitor`` on the
received stream, a killed or stalled publisher, and streams with the wrong metadata.

The publisher is another process (:class:`hil_fixtures.lsl.LslPublisherProcess`, or the
``semgpbd stream`` command itself); each test uses its own stream name.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from semgpbd.errors import DeviceTimeoutError, NotConnectedError, ProtocolError

from hil_fixtures.lsl import unique_name

REPO = Path(__file__).resolve().parents[2]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    paths = [str(REPO), str(REPO / "plugins")] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])
    env["PYTHONPATH"] = os.pathsep.join(paths)
    return env


def _semgpbd(*args: str, timeout: float = 60.0, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", "import sys; from semgpbd.cli import main; sys.exit(main())",
                           *args], capture_output=True, text=True, timeout=timeout, env=_env(), **kw)


@pytest.fixture(scope="module")
def calibration(tmp_path_factory) -> Path:
    """A calibration of the simulated armband made by ``semgpbd calibrate`` (once per module)."""
    from hil_fixtures.lsl import use_loopback_config

    use_loopback_config()
    out = tmp_path_factory.mktemp("lsl-cal") / "cal.json"
    r = _semgpbd("calibrate", "--out", str(out), "--json", "-q", cwd=out.parent)
    assert r.returncode == 0, r.stderr
    return out


def test_round_trip_every_sample_and_timestamp(make_lsl_publisher, lsl_source, tmp_path, hil_guard):
    record = tmp_path / "sent.npz"
    pub = make_lsl_publisher(seconds=1.5, seed=4, wait_consumer_s=20.0, record=str(record))
    dev = lsl_source(name=pub.name, clock_sync="off")
    with dev:
        dev.start()
        chunks = []

        def receive_all():
            got = 0
            while got < 1500:
                c = dev.read(timeout=2.0)
                chunks.append(c)
                got += len(c)

        hil_guard.call(receive_all, limit_s=20.0)
        assert pub.wait(10.0) == 0
        h = dev.health
    sent = np.load(record, allow_pickle=False)
    t = np.concatenate([c.t for c in chunks])
    x = np.concatenate([c.data for c in chunks])
    assert pub.summary["emg_samples"] == 1500 == len(t)
    # published in microvolts (float32) and scaled back to volts by the inlet: equal to the
    # float32 volts sent within two float32 roundings
    np.testing.assert_allclose(x, sent["data"], rtol=2.5e-7, atol=0)
    np.testing.assert_array_equal(t, sent["t"])      # the stamps the publisher sent
    assert [c.sequence for c in chunks] == list(np.cumsum([0] + [len(c) for c in chunks[:-1]]))
    assert (h.dropped, h.sequence_gaps, h.errors) == (0, 0, 0)


def test_time_correction_maps_the_stamps_by_one_offset(make_lsl_publisher, lsl_source, tmp_path):
    record = tmp_path / "sent.npz"
    pub = make_lsl_publisher(seconds=0.5, wait_consumer_s=20.0, record=str(record))
    with lsl_source(name=pub.name) as dev:  # clock_sync = "start"
        dev.start()
        chunks, got = [], 0
        while got < 500:
            chunks.append(dev.read(timeout=2.0))
            got += len(chunks[-1])
        offset = dev.time_offset_s
    pub.wait(10.0)
    t = np.concatenate([c.t for c in chunks])
    np.testing.assert_allclose(t - offset, np.load(record)["t"], rtol=0, atol=1e-9)
    assert abs(offset) < 0.05


def test_monitor_runs_on_the_received_stream(lsl_loopback, calibration, tmp_path):
    cal = calibration
    name = unique_name("monitor")
    stream = subprocess.Popen([sys.executable, "-c", "import sys; from semgpbd.cli import main; sys.exit(main())",
                               "stream", "--to", "lsl", "--name", name, "--seconds", "2", "--json",
                               "--wait-consumer", "30",
                               "--calibration", str(cal), "--set", 'devices.emg.options.script="fig2"'],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(), cwd=tmp_path)
    try:
        mon = _semgpbd("monitor", "--seconds", "1.0", "--calibration", str(cal), "--json",
                       "--set", 'devices.emg.backend="lsl"', "--set", f'devices.emg.options.name="{name}"',
                       "--set", "devices.emg.options.resolve_timeout_s=20.0", cwd=tmp_path, timeout=60)
        out, err = stream.communicate(timeout=30)
    finally:
        if stream.poll() is None:
            stream.kill()
            stream.communicate()
    assert mon.returncode == 0, mon.stderr
    lines = [json.loads(x) for x in mon.stdout.splitlines() if x.strip()]
    samples = [x for x in lines if "cc" in x]
    assert len(samples) >= 18  # 1 s at 20 reports/s
    assert all(s["gaps"] == 0 for s in samples)
    t = np.array([s["t"] for s in samples])
    assert np.all(np.diff(t) > 0)
    assert stream.returncode == 0, err
    summary = json.loads(out)
    assert summary["emg_samples"] == 2000 and summary["cc_samples"] == 2000
    assert summary["streams"] == {"emg": name, "cc": f"{name}-cc", "events": f"{name}-events"}


def test_stream_publishes_cc_level_and_fsm_events(lsl_loopback, calibration, tmp_path):
    """``semgpbd stream --calibration``: the CC stream follows the EMG stamps; FSM events are JSON."""
    import pylsl
    import pylsl.util

    from semgpbd_lsl.stream_meta import parse_stream_xml

    cal = calibration
    name = unique_name("cc")
    proc = subprocess.Popen([sys.executable, "-c", "import sys; from semgpbd.cli import main; sys.exit(main())",
                             "stream", "--name", name, "--seconds", "1.5", "--json", "--calibration", str(cal),
                             "--set", 'devices.emg.options.script="fig2"', "--wait-consumer", "20"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(), cwd=tmp_path)
    try:
        found = pylsl.resolve_bypred(f"name='{name}-cc'", 1, 20.0)
        assert found, "no CC stream"
        cc = pylsl.StreamInlet(found[0], recover=False)
        meta = parse_stream_xml(cc.info(5.0).as_xml())
        assert meta.type == "CC" and meta.labels[:3] == ("cc", "closure", "sigma")
        cc.open_stream(5.0)
        ev_info = pylsl.resolve_bypred(f"name='{name}-events'", 1, 10.0)
        ev = pylsl.StreamInlet(ev_info[0], recover=False)
        ev.open_stream(5.0)
        emg = pylsl.StreamInlet(pylsl.resolve_bypred(f"name='{name}'", 1, 10.0)[0], recover=False)
        emg.open_stream(5.0)  # the publisher starts once this consumer is there
        blocks, stamps = [], []
        while sum(map(len, stamps)) < 1500:  # read while it streams (liblsl reports a lost
            try:                              # stream before handing over what it buffered)
                x, ts = cc.pull_chunk(timeout=1.0, max_samples=10_000, min_samples=1, as_numpy=True)
            except pylsl.util.LostError:
                break
            blocks.append(x)
            stamps.append(ts)
        out, err = proc.communicate(timeout=30)
        x, ts = np.concatenate(blocks), np.concatenate(stamps)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert len(ts) >= 1200 and x.shape[1] == 5
    assert np.all((x[:, 0] >= 0) & (x[:, 0] <= 1))          # γ in [0, 1]
    np.testing.assert_allclose(np.diff(ts), 1e-3, rtol=1e-6)  # the EMG samples' stamps
    summary = json.loads(out)
    assert summary["cc_samples"] == 1500
    del ev


def test_publisher_killed_is_not_connected_within_the_timeout(make_lsl_publisher, lsl_source, hil_guard):
    pub = make_lsl_publisher()
    dev = lsl_source(name=pub.name, recover_timeout_s=1.0, resolve_timeout_s=20.0)
    with dev:
        dev.start()
        hil_guard.call(dev.read, timeout=5.0, limit_s=10.0)
        pub.inject("kill")

        def read_until_error():
            while True:
                try:
                    dev.read(timeout=0.2)
                except DeviceTimeoutError:
                    continue

        with pytest.raises(NotConnectedError, match="lost .*did not come back within 1 s"):
            hil_guard.call(read_until_error, limit_s=5.0)
        assert dev.health.extra["losses"] == 1


def test_stalled_publisher_times_out_then_resumes_without_loss(make_lsl_publisher, lsl_source, hil_guard):
    pub = make_lsl_publisher()
    with lsl_source(name=pub.name, resolve_timeout_s=20.0) as dev:
        dev.start()
        hil_guard.call(dev.read, timeout=5.0, limit_s=10.0)
        pub.inject("stall", duration_s=1.0)
        with pytest.raises(DeviceTimeoutError, match="no samples"):
            while True:  # drain what was sent before the stall, then time out
                hil_guard.call(dev.read, timeout=0.3, limit_s=5.0)
        got = 0
        while got < 200:
            got += len(hil_guard.call(dev.read, timeout=3.0, limit_s=6.0))
        h = dev.health
        assert h.dropped == 0 and h.sequence_gaps == 0 and h.extra["losses"] == 0


@pytest.mark.parametrize("options, expect, match", [
    (dict(channels=4), dict(channels=8), "has 4 channels; the configuration expects 8"),
    (dict(channel_format="int16"), {}, "int16 samples"),
    (dict(unit="none"), {}, "declares no channel units"),
    (dict(unit="ohm"), {}, "unit 'ohm'"),
    (dict(rate=0), {}, "irregular rate"),
])
def test_wrong_metadata_is_a_clear_error(make_lsl_publisher, lsl_source, hil_guard, options, expect, match):
    pub = make_lsl_publisher(**options)
    dev = lsl_source(name=pub.name, resolve_timeout_s=20.0, **expect)
    with pytest.raises(ProtocolError, match=match):
        hil_guard.call(dev.open, limit_s=25.0)
    assert not dev.is_open


def test_ctrl_c_stops_the_stream_cleanly_with_a_summary(lsl_loopback, tmp_path):
    import signal
    import time

    name = unique_name("sigint")
    proc = subprocess.Popen([sys.executable, "-c", "import sys; from semgpbd.cli import main; sys.exit(main())",
                             "stream", "--name", name, "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=_env(), cwd=tmp_path)
    try:
        deadline = time.monotonic() + 30
        line = ""
        while "samples sent" not in line and time.monotonic() < deadline:  # streaming has begun
            line = proc.stderr.readline()
        assert "samples sent" in line
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0
    doc = json.loads(out)
    assert doc["stopped_by"] == "interrupt" and doc["emg_samples"] > 0


def test_stalled_publisher_during_start_is_a_timeout_then_starts(make_lsl_publisher, lsl_source, hil_guard):
    # liblsl's timeouts are pylsl.util.TimeoutError (a RuntimeError, not the builtin): start()
    # (time_correction / open_stream) against a stalled outlet must still be DeviceTimeoutError
    pub = make_lsl_publisher()
    dev = lsl_source(name=pub.name, resolve_timeout_s=1.0)
    with dev:
        pub.inject("stall", duration_s=4.0)
        with pytest.raises(DeviceTimeoutError, match="did not connect within 1 s"):
            hil_guard.call(dev.start, limit_s=6.0)
        assert not dev.started
        tries = 0
        while True:  # the stall ends: start() then reads work
            try:
                hil_guard.call(dev.start, limit_s=6.0)
                break
            except DeviceTimeoutError:
                tries += 1
                assert tries < 10
        got = 0
        while got < 50:
            got += len(hil_guard.call(dev.read, timeout=3.0, limit_s=6.0))
