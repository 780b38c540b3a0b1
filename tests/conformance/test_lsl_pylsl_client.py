"""Conformance: liblsl through pylsl (a client we did not write, the one LabRecorder and most
lab tools are built on) receives `semgpbd stream --to lsl` run as its own process: stream
info, channel labels/units/types in <desc>, sample counts and timestamps."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pylsl
import pytest


def _stream(name: str, *extra: str, seconds: float = 1.0) -> subprocess.Popen:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.Popen([sys.executable, "-m", "semgpbd.cli", "stream", "--to", "lsl", "--name", name,
                             "--seconds", str(seconds), "--wait-consumer", "30", "-q", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def _receive(name: str, n: int):
    found = pylsl.resolve_byprop("name", name, minimum=1, timeout=30.0)
    assert found, f"no LSL stream named {name} within 30 s"
    inlet = pylsl.StreamInlet(found[0], max_buflen=60, processing_flags=0)
    info = inlet.info(timeout=10.0)
    data, stamps = [], []
    while sum(len(t) for t in stamps) < n:
        x, t = inlet.pull_chunk(timeout=5.0, max_samples=n)
        assert t, "nothing within 5 s"
        data.append(np.asarray(x, dtype=np.float64))
        stamps.append(np.asarray(t))
    inlet.close_stream()
    return info, np.concatenate(data)[:n], np.concatenate(stamps)[:n]


@pytest.mark.parametrize("unit, word, scale", [("microvolts", "microvolts", 1e6), ("V", "V", 1.0)])
def test_pylsl_reads_what_semgpbd_stream_publishes(unit, word, scale):
    name = f"conf-{unit}-{os.getpid()}"
    proc = _stream(name, "--unit", unit)
    try:
        info, x, t = _receive(name, 1000)
        assert proc.wait(60) == 0, proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert (info.name(), info.type(), info.channel_count(), info.nominal_srate()) == (name, "EMG", 8, 1000.0)
    assert info.channel_format() == pylsl.cf_float32 and info.source_id()
    desc = ET.fromstring(info.as_xml()).find("desc")
    chans = desc.find("channels").findall("channel")
    assert [c.findtext("label") for c in chans] == [f"EMG{i}" for i in range(1, 9)]
    assert {c.findtext("unit") for c in chans} == {word} and {c.findtext("type") for c in chans} == {"EMG"}
    assert desc.find("acquisition").findtext("manufacturer") == "semgpbd"
    # every sample, stamped strictly increasing at the nominal rate (one source clock)
    assert len(t) == 1000 and np.all(np.diff(t) > 0)
    np.testing.assert_allclose(np.diff(t), 1e-3, rtol=1e-6)
    # surface EMG of the simulated armband, idle: tens of microvolts, not volts
    rms_uv = np.sqrt(np.mean(x ** 2)) / scale * 1e6
    assert 0.5 < rms_uv < 500, rms_uv
