"""A small teach-like and replay-like journal written with the journal writer API (fast):
8-channel EMG at 1 kHz in 10-sample chunks on a 16-bit ADC lattice (as the sim armband
delivers it), estimates on every 5th sample, the recorder at 250 Hz, FSM events FB#1-FB#3
and their feedback, and a replay journal with the robot stream only."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from semgpbd.storage.journal import SessionJournal

LSB_V = 0.005 / 32768          # the ADC step of the samples
SECONDS = 3.0
EMG_HZ, EST_EVERY, ROBOT_HZ, CHUNK = 1000, 5, 250, 10


class _Clock:
    def __init__(self):
        self.t = 0.0

    def now(self) -> float:
        return self.t


def _write(path: Path, kind: str, *, emg: bool, seed: int = 7) -> dict:
    rng = np.random.default_rng(seed)
    n = int(SECONDS * EMG_HZ)
    counts = rng.integers(-3000, 3000, size=(n, 8))
    counts[123, 3] = 32000                       # one sample near the top of the range
    data = (counts * LSB_V).astype(np.float32)   # float32 arithmetic as a driver would
    t = np.arange(n) / EMG_HZ
    cc = np.clip(0.3 + 0.4 * np.sin(2 * np.pi * 0.5 * t), 0, 1)
    closure = np.clip(np.sin(2 * np.pi * 0.2 * t), -1, 1)
    clock = _Clock()
    meta = {"kind": kind, "created": "2026-12-21T18:41:02+00:00"}
    with SessionJournal(path, meta=meta, clock=clock) as j:
        if emg:
            for k in range(0, n, CHUNK):
                sl = slice(k, k + CHUNK)
                j.append_emg(t[sl], k // CHUNK, data[sl])
                j.append_estimates(t[sl], cc[sl], closure[sl], every=EST_EVERY)
            for (et, kind_, frm, to, pat, grip) in [
                    (0.8, "request", "pbd", "programming_request", "FB1", "open"),
                    (1.6, "mode", "programming_request", "programming_mode", "FB2", "open"),
                    (2.2, "gripper", "programming_mode", "pbd", "FB3", "closed")]:
                j.append_event(et, kind_, {"from": frm, "to": to, "pattern": pat, "gripper": grip,
                                           "compliance": "low", "t": et})
                j.append_feedback(et, "play", pat, 0.0)
            j.append_event(0.0, "phase", {"phase": "S->T1"})
        for i in range(int(SECONDS * ROBOT_HZ)):
            tr = i / ROBOT_HZ
            clock.t = tr
            j.append_robot(tr, (0.4 + 0.01 * tr, 0.1, 0.2 - 0.01 * tr), (0.0, 1.0, 0.0, 0.0),
                           (0.5, -1.0, 2.0 + tr), mode="kinesthetic" if kind == "teach" else "replay",
                           compliance=1.0 if tr > 2.0 else 0.0, gripper_closed=tr > 2.2,
                           cc=float(cc[i * 4]) if emg else None)
    return {"emg": data, "t": t, "counts": counts, "cc": cc[::EST_EVERY], "closure": closure[::EST_EVERY]}


@pytest.fixture(scope="session")
def journals(tmp_path_factory):
    d = tmp_path_factory.mktemp("journals")
    teach = d / "p.teach.journal"
    replay = d / "p.replay.journal"
    truth = _write(teach, "teach", emg=True)
    _write(replay, "replay", emg=False)
    return {"teach": teach, "replay": replay, "truth": truth, "dir": d}
