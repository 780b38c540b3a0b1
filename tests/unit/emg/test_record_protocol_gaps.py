"""Recording the protocol over a link that loses packets (issue 13: dropped packets are part
of a typical session): the samples are placed by their sequence number, so the phases stay
aligned; short losses are filled and counted, heavy losses refuse the recording."""

import numpy as np
import pytest

from semgpbd.emg.calibration import fit_calibration
from semgpbd.emg.protocol import CalibrationProtocol
from semgpbd.errors import CalibrationError
from semgpbd.runtime.calibrate import MAX_LOST_FRACTION, record_protocol


def _lossy_source(drop_every: int, burst: int = 1, seed: int = 3):
    """The sim armband with every ``drop_every``-th read followed by ``burst`` lost packets;
    ``delivered`` keeps (sequence, samples) of every packet that arrived."""
    from semgpbd_sim.emg_source import SimEmgSource

    class Lossy(SimEmgSource):
        def __init__(self, **kw):
            super().__init__(**kw)
            self.reads = 0
            self.delivered = []

        def _read(self, timeout):
            self.reads += 1
            chunk = super()._read(timeout)
            if self.reads % drop_every == 0:
                for _ in range(burst):  # these packets never arrive
                    chunk = super()._read(timeout)
            self.delivered.append((chunk.sequence, np.array(chunk.data, dtype=np.float64)))
            return chunk

    return Lossy(script="calibration", seed=seed, chunk_size=10)


def test_lost_packets_keep_the_phases_aligned_and_are_counted():
    protocol = CalibrationProtocol()
    with _lossy_source(drop_every=200, burst=2) as emg:  # ~1 % of the packets, 20 ms bursts
        rec = record_protocol(emg, protocol)
        delivered = emg.delivered
    need = int(np.ceil(protocol.duration * 1000.0))
    assert rec.raw.shape == (need, 8)
    # every sample that arrived sits at its sequence number (the phases stay aligned) ...
    arrived = np.zeros(need, bool)
    for seq, data in delivered:
        n = min(len(data), need - seq)
        if n > 0:
            np.testing.assert_array_equal(rec.raw[seq:seq + n], data[:n])
            arrived[seq:seq + n] = True
    # ... and the rest is counted as lost and filled
    assert rec.lost == need - arrived.sum() > 0 and rec.gaps >= 8
    assert rec.lost <= MAX_LOST_FRACTION * need and np.isfinite(rec.raw).all()
    cal = fit_calibration(rec.raw, rec.sample_rate, rec.phases)
    assert cal.grade in ("good", "usable")


def test_heavy_packet_loss_is_refused_saying_how_much():
    short = CalibrationProtocol(rest_s=0.5, close_s=0.5, cycles=1)
    with _lossy_source(drop_every=10, burst=1) as emg:  # 10 % of the packets
        with pytest.raises(CalibrationError, match=r"lost .* % of the samples"):
            record_protocol(emg, short)
