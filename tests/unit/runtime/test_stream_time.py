"""Issue 12 item 13: the session layer owns time. An LSL-like source delivering repeated,
backward and non-finite stamps (as the LSL inlet passes them through) has its stamps made
finite and strictly increasing at the ``EmgSource.read`` boundary (counted in health, journaled
as events), and no stream fault (stamps, a bad chunk, NaN samples) ends a teach session.
Item 11: teach says when the time limit ended it (progress line + the journal's end)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semgpbd.clock import SimClock
from semgpbd.control.modes import ControlGains
from semgpbd.drivers.arm import ArmMode, ArmState, Pose
from semgpbd.drivers.emg import EmgChunk, EmgSource
from semgpbd.errors import ProtocolError
from semgpbd.runtime.session import ProgrammingSession
from semgpbd.runtime.teach import TeachSettings, run_teach
from semgpbd.storage.journal import JournalReader, SessionJournal

SECONDS = 5.5   # script "programming": request, mode, gripper at ~4.7 s


@pytest.fixture(scope="module")
def calibration():
    from semgpbd.emg.calibration import fit_calibration
    from semgpbd.emg.protocol import CalibrationProtocol
    from semgpbd.runtime.calibrate import record_protocol
    from semgpbd_sim.emg_source import SimEmgSource

    with SimEmgSource(script="calibration", seed=1) as emg:
        rec = record_protocol(emg, CalibrationProtocol())
    return fit_calibration(rec.raw, rec.sample_rate, rec.phases)


class LslLikeEmg(EmgSource):
    """The simulated armband with its stamps mangled the way an LSL inlet passes them:
    ``mangle(read_no, t) -> t`` per chunk; ``fail_at``: reads that raise ProtocolError;
    ``nan_at``: reads whose samples are NaN."""

    backend = "lsl-like"

    def __init__(self, clock, *, mangle=None, fail_at=(), nan_at=()) -> None:
        from semgpbd_sim.emg_source import SimEmgSource

        super().__init__(clock=clock)
        self.inner = SimEmgSource(script="programming", seed=1, clock=clock)
        self.mangle, self.fail_at, self.nan_at = mangle, set(fail_at), set(nan_at)
        self.reads = 0
        self.sent_t: list[np.ndarray] = []

    sample_rate = property(lambda self: self.inner.sample_rate)
    channels = property(lambda self: self.inner.channels)

    def _open(self):
        self.inner.open()

    def _close(self):
        if self.started:
            self._stop()
        self.inner.close()

    def _start(self):
        self.inner.start()

    def _stop(self):
        self.inner.stop()

    def _read(self, timeout):
        i = self.reads
        self.reads += 1
        c = self.inner.read(timeout)
        if i in self.fail_at:
            raise ProtocolError("emg/lsl-like: a garbled chunk")
        t = c.t if self.mangle is None else self.mangle(i, c.t.copy())
        data = np.full_like(c.data, np.nan) if i in self.nan_at else c.data
        self.sent_t.append(t)
        return EmgChunk(t, c.sequence, data)


def lsl_mangle(i, t):
    if i == 20:
        t[3:6] = t[2]            # repeated stamps
    if i == 40:
        t[:] -= 0.05             # a chunk stamped 50 ms back
    if i == 60:
        t[4] = math.inf
    if i == 61:
        t[0] = math.nan
    if i in (80, 81):
        t[:] = t[0]              # a whole chunk on one stamp, twice
    return t


# -- the boundary ---------------------------------------------------------------------------
def test_read_makes_stamps_finite_and_strictly_increasing_and_counts_the_repairs():
    clock = SimClock()
    with LslLikeEmg(clock, mangle=lsl_mangle) as emg:
        emg.start()
        chunks = [emg.read() for _ in range(100)]
        health = emg.health
    t = np.concatenate([c.t for c in chunks])
    assert np.isfinite(t).all() and (np.diff(t) > 0).all()
    sent = np.concatenate(emg.sent_t)
    assert (~np.isfinite(sent)).sum() == 2
    # 3 repeated, a chunk 50 ms back (10), inf (1), NaN (1), two chunks on one stamp (9 + 9)
    assert {i: c.repaired for i, c in enumerate(chunks) if c.repaired} == {
        20: 3, 40: 10, 60: 1, 61: 1, 80: 9, 81: 9}
    assert health.extra["stamps_repaired"] == emg.stamps_repaired == 33
    # a good stamp is kept as it came
    np.testing.assert_array_equal(chunks[10].t, emg.sent_t[10])
    # repaired stamps are one sample period after the previous one
    c = chunks[20]
    np.testing.assert_allclose(np.diff(c.t[2:7]), 1e-3, rtol=1e-9)


def test_a_clean_stream_is_passed_through_untouched():
    clock = SimClock()
    with LslLikeEmg(clock) as emg:
        emg.start()
        chunks = [emg.read() for _ in range(20)]
    assert all(c.repaired == 0 for c in chunks)
    for c, s in zip(chunks, emg.sent_t):
        assert c.t is s


def test_a_first_chunk_with_a_nan_stamp_is_anchored_on_its_first_good_one():
    clock = SimClock()

    def first_nan(i, t):
        if i == 0:
            t[0] = math.nan
        return t

    with LslLikeEmg(clock, mangle=first_nan) as emg:
        emg.start()
        c = emg.read()
    assert c.repaired == 1
    assert c.t[0] == pytest.approx(c.t[1] - 1e-3)


# -- the session ----------------------------------------------------------------------------
class FakeArm:
    def __init__(self):
        self.mode = ArmMode("kinesthetic")

    def set_mode(self, mode):
        self.mode = mode

    def state(self):
        return ArmState(np.zeros(7), np.zeros(7), Pose([0.4, 0.0, 0.3], [0, 0, 0, 1.0]), np.zeros(6),
                        self.mode)

    def command(self, *a):
        pass

    def flush(self):
        pass


class FakeGripper:
    def __init__(self, clock):
        self.clock, self.calls = clock, []

    def grasp(self, *a):
        self.calls.append("grasp")
        self.clock.sleep(0.5)

    def release(self, *a):
        self.calls.append("release")
        self.clock.sleep(0.5)


def teach(calibration, tmp_path, name, **source):
    clock = SimClock()
    path = tmp_path / f"{name}.journal"
    said: list[str] = []
    with LslLikeEmg(clock, **source) as emg, SessionJournal(path, clock=clock) as journal:
        gripper = FakeGripper(clock)
        res = run_teach(arm=FakeArm(), emg=emg, session=ProgrammingSession(calibration), clock=clock,
                        gains=ControlGains(), gripper=gripper, journal=journal, progress=said.append,
                        settings=TeachSettings(max_seconds=SECONDS))
    with JournalReader(path) as r:
        events, end = r.events(), r.end
    return res, events, end, said, gripper


def test_repeated_and_backward_stamps_do_not_end_or_change_the_session(calibration, tmp_path):
    base, _, _, _, g0 = teach(calibration, tmp_path, "base")
    res, events, end, _, g1 = teach(calibration, tmp_path, "lsl", mangle=lsl_mangle)
    assert res.ended_by == "time limit" and res.duration_s == base.duration_s
    assert [e.kind for e in res.events] == [e.kind for e in base.events] == ["request", "mode", "gripper"]
    assert g1.calls == g0.calls == ["grasp"]
    rep = [e for e in events if e["kind"] == "stamps_repaired"]
    assert rep and sum(e["repaired"] for e in rep) == res.stamps_repaired > 0
    assert end["status"] == "complete"


def test_a_garbled_chunk_and_nan_samples_do_not_end_the_session(calibration, tmp_path):
    res, events, end, said, gripper = teach(calibration, tmp_path, "faults", fail_at=(30, 31), nan_at=(90,))
    assert res.ended_by == "time limit" and res.duration_s == pytest.approx(SECONDS)
    assert res.stream_faults == 3
    faults = [e for e in events if e["kind"] == "stream_fault"]
    assert {e["error"] for e in faults} == {"ProtocolError", "EmgInputError"}
    assert any("stream fault" in m for m in said)
    assert [e.kind for e in res.events][-1] == "gripper" and gripper.calls == ["grasp"]
    assert end["status"] == "complete"


def test_process_keeps_a_chunks_events_when_the_fsm_refuses_one_sample(calibration):
    """The second line behind the boundary: a repeated stamp reaching process() directly is
    skipped and counted; the samples after it in the same chunk still reach the FSM."""
    from semgpbd_sim.emg_source import SimEmgSource

    clock = SimClock()
    with SimEmgSource(script="programming", seed=1, clock=clock) as emg:
        emg.start()
        chunks = [emg.read() for _ in range(600)]
    ref = ProgrammingSession(calibration)
    ses = ProgrammingSession(calibration)
    ref_events, events = [], []
    for i, c in enumerate(chunks):
        ref_events += ref.process(c.t, c.data).events
        t = c.t.copy()
        if i % 7 == 3:
            t[5] = t[4]          # repeated stamp mid-chunk
        events += ses.process(t, c.data).events
    assert ses.refused_samples == len([i for i in range(600) if i % 7 == 3])
    assert [e.kind for e in events] == [e.kind for e in ref_events] == ["request", "mode", "gripper"]


def test_teach_says_the_time_limit_ended_it(calibration, tmp_path):
    res, _, end, said, _ = teach(calibration, tmp_path, "limit")
    assert res.ended_by == "time limit"
    assert [m for m in said if "time limit of 5.5 s ended the demonstration" in m]
    assert end["text"] == "complete (time limit of 5.5 s)"
