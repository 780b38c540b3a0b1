"""publish_emg: what reaches an LSL inlet on each of the three streams (real liblsl, one process)."""

from __future__ import annotations

import json
import threading
from types import SimpleNamespace

import numpy as np
import pylsl

from semgpbd.clock import MonotonicClock
from semgpbd.programming.fsm import Event, State

from hil_fixtures.lsl import unique_name


class _OneEventPerChunk:
    """A session stand-in: per-sample estimates from the data, an FSM event at each chunk's first sample."""

    def process(self, t, raw):
        n = len(t)
        est = SimpleNamespace(cc=np.linspace(0, 1, n), closure=np.zeros(n), sigma=np.zeros(n),
                              a_ext=np.full(n, 0.25), a_flex=np.full(n, 0.5))
        ev = Event(float(t[0]), "request", State.PBD, State.REQUEST, "FB1", "open", "low")
        return SimpleNamespace(estimate=est, events=[ev])


def _inlet(name):
    info = pylsl.resolve_bypred(f"name='{name}'", 1, 5.0)
    assert info, name
    inlet = pylsl.StreamInlet(info[0], recover=False)
    inlet.open_stream(5.0)
    return inlet


def test_emg_cc_and_events_streams_carry_the_same_stamps(lsl_loopback):
    from semgpbd_sim.emg_source import SimEmgSource
    from semgpbd_lsl.outlet import publish_emg

    name = unique_name("outlet")
    inlets = {}
    ready = threading.Event()

    def connect(streams):
        for kind, n in streams.items():
            inlets[kind] = _inlet(n)
        ready.set()

    sent = []
    out = {}

    def publish():
        with SimEmgSource(realtime=True, clock=MonotonicClock(), chunk_size=20, seed=2) as src:
            out["summary"] = publish_emg(src, name=name, seconds=0.2, session=_OneEventPerChunk(),
                                         on_ready=connect, wait_consumer_s=5.0, linger_s=1.0,
                                         on_sent=lambda s, x: sent.append((s.copy(), x.copy())))

    th = threading.Thread(target=publish, daemon=True)
    th.start()
    assert ready.wait(10.0)
    want = {"emg": 200, "cc": 200, "events": 10}
    got = {}
    for kind, inlet in inlets.items():  # read while the outlets exist (they linger 1 s)
        blocks, stamps = [], []
        while sum(len(x) for x in stamps) < want[kind]:
            x, t = inlet.pull_chunk(timeout=2.0, max_samples=10_000, min_samples=1, as_numpy=kind != "events")
            assert len(t), f"{kind}: nothing within 2 s"
            blocks.append(x)
            stamps.append(np.asarray(t))
        got[kind] = (np.concatenate(blocks) if kind != "events" else sum(blocks, []), np.concatenate(stamps))
    th.join(10.0)
    summary = out["summary"]
    assert summary.emg_samples == 200 and summary.cc_samples == 200 and summary.events == 10
    stamps = np.concatenate([s for s, _ in sent])
    x, t = got["emg"]
    np.testing.assert_array_equal(np.asarray(t), stamps)
    # on the wire in microvolts (the default unit): exactly the float32 of volts x 1e6
    np.testing.assert_array_equal(x, (np.concatenate([d for _, d in sent]) * 1e6).astype(np.float32))
    cc, tcc = got["cc"]
    np.testing.assert_array_equal(np.asarray(tcc), stamps)
    np.testing.assert_allclose(cc[:, 3:], np.tile([0.25, 0.5], (200, 1)))
    markers, tev = got["events"]
    docs = [json.loads(m[0]) for m in markers]
    assert [d["kind"] for d in docs] == ["request"] * 10 and docs[0]["pattern"] == "FB1"
    np.testing.assert_array_equal(np.asarray(tev), stamps[::20])  # each event: its sample's stamp
    assert [d["t_lsl"] for d in docs] == list(tev)
    assert summary.clock_offset_s is not None
