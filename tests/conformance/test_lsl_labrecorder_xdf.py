"""Conformance: LabRecorder (the LSL project's own recorder, PyPI `labrecorder`) records
`semgpbd stream --to lsl` run as its own process to an XDF file, and pyxdf (the XDF
project's reader) loads it: stream name and type, channel labels/units/types in the
meta-data, every sample, increasing stamps at the nominal rate. Neither side is ours."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pylsl
import pyxdf

import labrecorder


def test_labrecorder_records_semgpbd_stream_and_pyxdf_reads_it(tmp_path):
    name = f"conf-xdf-{os.getpid()}"
    proc = subprocess.Popen([sys.executable, "-m", "semgpbd.cli", "stream", "--to", "lsl", "--name", name,
                             "--seconds", "2", "--wait-consumer", "30", "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, MPLBACKEND="Agg"))
    path = tmp_path / "session.xdf"
    try:
        found = pylsl.resolve_byprop("name", name, minimum=1, timeout=30.0)
        assert found, f"no LSL stream named {name} within 30 s"
        rec = labrecorder.Recording(str(path), found)
        try:
            assert proc.wait(60) == 0, proc.stderr.read()
            time.sleep(0.5)  # the recorder's last chunk
        finally:
            rec.stop()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    streams, _header = pyxdf.load_xdf(str(path))
    assert len(streams) == 1
    s = streams[0]
    info = s["info"]
    assert (info["name"], info["type"], info["channel_count"]) == ([name], ["EMG"], ["8"])
    assert float(info["nominal_srate"][0]) == 1000.0 and info["channel_format"] == ["float32"]
    chans = info["desc"][0]["channels"][0]["channel"]
    assert [c["label"][0] for c in chans] == [f"EMG{i}" for i in range(1, 9)]
    assert {c["unit"][0] for c in chans} == {"microvolts"} and {c["type"][0] for c in chans} == {"EMG"}
    x, t = s["time_series"], s["time_stamps"]
    assert x.shape == (2000, 8) and len(t) == 2000  # every sample of the 2 s at 1 kHz
    assert np.all(np.diff(t) > 0)
    np.testing.assert_allclose(np.median(np.diff(t)), 1e-3, rtol=1e-3)
    assert 0.5 < float(np.sqrt(np.mean(x.astype(float) ** 2))) < 500  # microvolts of surface EMG
