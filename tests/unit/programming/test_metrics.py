"""Seed 000 §IV-C metrics on a constructed trace with hand-computed values."""

import numpy as np
import pytest

from semgpbd.programming.fsm import ProgrammingFsm
from semgpbd.programming.metrics import compute_metrics

DT = 0.001
HI, LO = 0.8, 0.1
SEGMENTS = [(0.5, LO), (1.3, HI), (1.2, LO), (0.4, HI), (1.0, LO),
            (1.3, HI), (1.1, LO), (1.5, HI), (1.0, LO)]


@pytest.fixture(scope="module")
def session():
    cc = np.concatenate([np.full(int(round(d / DT)), v) for d, v in SEGMENTS])
    t = np.arange(cc.size) * DT
    fsm = ProgrammingFsm()
    events = [e for ti, ci in zip(t, cc) for e in fsm.step(float(ti), float(ci))]
    return t, cc, events


def test_event_sequence(session):
    _, _, events = session
    assert [e.kind for e in events] == ["request", "mode", "gripper", "request", "mode", "compliance"]


def test_hand_computed_times(session):
    t, cc, events = session
    m = compute_metrics(events, t, cc, intended=["gripper", "compliance"])
    # request at 1.5 s, CC drops at 1.8 s; request at 5.4 s, drop at 5.7 s
    assert m.T_P1 == pytest.approx([0.3, 0.3], abs=1e-6)
    # mode at 2.8 s, excursion from 3.0 s; mode at 6.7 s, excursion from 6.8 s
    assert m.T_P2 == pytest.approx([0.2, 0.1], abs=1e-6)
    # gripper excursion 3.0–3.4 s
    assert m.T_G == pytest.approx([0.4], abs=1e-6)
    # compliance at 7.8 s (T_ACK into the 6.8 s excursion), CC drops at 8.3 s
    assert m.T_C == pytest.approx([0.5], abs=1e-6)
    # ∫ γ dt over those windows: 0.8 × (0.3 + 0.4 + 0.3 + 0.5)
    assert m.cumulative_cc == pytest.approx(0.8 * 1.5, abs=1e-3)
    # effort: every stiffening of the trace, 0.8 × (1.3 + 0.4 + 1.3 + 1.5) s
    assert m.effort_cc == pytest.approx(0.8 * 4.5, abs=1e-3)
    assert m.failures == 0 and m.failure_rate == 0.0


def test_failures_against_intended_actions(session):
    t, cc, events = session
    assert compute_metrics(events, t, cc, intended=["gripper", "gripper"]).failures == 1
    assert compute_metrics(events, t, cc, intended=["gripper", "compliance", "gripper"]).failures == 1


def test_timeouts_count_as_failures_without_intentions():
    cc = np.concatenate([np.full(500, LO), np.full(9000, HI)])
    t = np.arange(cc.size) * DT
    fsm = ProgrammingFsm()
    events = [e for ti, ci in zip(t, cc) for e in fsm.step(float(ti), float(ci))]
    m = compute_metrics(events, t, cc)
    assert [e.kind for e in events] == ["request", "request_timeout"]
    assert m.failures == 1 and m.attempts == 1


def test_bad_trace_refused():
    with pytest.raises(ValueError):
        compute_metrics([], np.array([0.0, 0.0]), np.array([0.1, 0.1]))
    with pytest.raises(ValueError):
        compute_metrics([], np.arange(3.0), np.arange(2.0))
