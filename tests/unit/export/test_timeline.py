"""The export timeline: per-sample EMG times rebuilt from each chunk's first/last stamp and
size (JournalReader.emg_chunk_times), chunks of any size; refusals of what cannot be
exported truthfully."""

from __future__ import annotations

import numpy as np
import pytest

from semgpbd.export import ExportError, export_journal
from semgpbd.export.timeline import load_timeline, to_ns
from semgpbd.storage.journal import JournalReader, SessionJournal


def _journal(path, chunks, robot_t=(0.0, 0.004, 0.008)):
    with SessionJournal(path, meta={"kind": "teach"}) as j:
        t = 0.0
        for i, n in enumerate(chunks):
            ts = t + np.arange(n) / 1000.0
            j.append_emg(ts, i, np.full((n, 2), i, np.float32))
            t = ts[-1] + 0.001
        for tr in robot_t:
            j.append_robot(tr, (0, 0, 0), (0, 0, 0, 1))


def test_chunk_times_and_per_sample_times_for_uneven_chunks(tmp_path):
    p = tmp_path / "a.journal"
    _journal(p, [7, 10, 3, 1])
    with JournalReader(p) as r:
        c = r.emg_chunk_times()
    assert c["n"].tolist() == [7, 10, 3, 1]
    np.testing.assert_allclose(c["t0"], [0.0, 0.007, 0.017, 0.020])
    np.testing.assert_allclose(c["t1"], [0.006, 0.016, 0.019, 0.020])
    tl = load_timeline(p, tau_cc=0.5, emg_section={})
    assert to_ns(tl.emg_t).tolist() == [k * 1_000_000 for k in range(21)]
    assert tl.emg[:, 0].tolist() == [0] * 7 + [1] * 10 + [2] * 3 + [3]
    assert tl.emg_rate_hz == 1000.0


def test_times_that_go_back_are_refused(tmp_path):
    p = tmp_path / "b.journal"
    _journal(p, [10], robot_t=(0.0, 0.008, 0.004))
    with pytest.raises(ExportError, match="robot times are not finite and strictly increasing"):
        export_journal(p, "csv", tmp_path / "b.csv.d")
    assert not (tmp_path / "b.csv.d").exists()


@pytest.mark.parametrize("tau", [float("nan"), -0.1, 1.5, float("inf")])
def test_a_tau_cc_out_of_range_is_refused(tmp_path, tau):
    p = tmp_path / "c.journal"
    _journal(p, [10])
    with pytest.raises(ExportError, match="tau_cc"):
        load_timeline(p, tau_cc=tau, emg_section={})


def test_edf_refuses_a_gap_in_the_emg(tmp_path):
    p = tmp_path / "d.journal"
    with SessionJournal(p, meta={"kind": "teach"}) as j:
        for i, t0 in enumerate([0.0, 0.010, 0.050]):   # a dropped stretch before the third chunk
            j.append_emg(t0 + np.arange(10) / 1000.0, i, np.ones((10, 2), np.float32))
            j.append_estimates(t0 + np.arange(10) / 1000.0, np.zeros(10), np.zeros(10), every=5)
    with pytest.raises(ExportError, match="not evenly spaced"):
        export_journal(p, "edf", tmp_path / "d.edf")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["d.journal"]


def test_edf_of_emg_with_a_single_estimate_has_the_emg_only(tmp_path):
    import pyedflib

    p = tmp_path / "e.journal"
    with SessionJournal(p, meta={"kind": "teach"}) as j:
        j.append_emg(np.arange(10) / 1000.0, 0, (np.arange(20).reshape(10, 2) * 1e-6).astype(np.float32))
        j.append_estimates(np.array([0.0]), np.array([0.2]), np.array([0.0]))
    doc = export_journal(p, "edf", tmp_path / "e.edf")
    assert doc["streams"]["cc_samples"] == 0
    f = pyedflib.EdfReader(str(tmp_path / "e.edf"))
    try:
        assert f.getSignalLabels() == ["EMG emg0", "EMG emg1", "RMS emg0", "RMS emg1"]
        assert list(f.getNSamples()) == [10] * 4 and f.getSampleFrequency(0) == 1000.0
    finally:
        f.close()
