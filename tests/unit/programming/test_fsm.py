"""The programming FSM of seed 000 §II-D: transitions and the edges the seed leaves open."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from semgpbd.programming.fsm import FsmConfig, ProgrammingFsm, State

DT = 0.001  # 1 kHz samples


def trace(*segments, t0=0.0):
    """(seconds, level) segments → (t, cc) arrays at 1 kHz."""
    levels = np.concatenate([np.full(int(round(d / DT)), lv) for d, lv in segments])
    return t0 + np.arange(levels.size) * DT, levels


def run(fsm, t, cc):
    events = []
    for ti, ci in zip(t, cc):
        events.extend(fsm.step(float(ti), float(ci)))
    return events


def kinds(events):
    return [e.kind for e in events]


HI, LO = 0.8, 0.1
ENTER_MODE = [(0.5, LO), (1.2, HI), (1.1, LO)]  # request at 1.5 s, mode at 2.7 s


def test_request_after_t_ack_above_with_fb1():
    fsm = ProgrammingFsm()
    ev = run(fsm, *trace((0.5, LO), (1.5, HI)))
    assert kinds(ev) == ["request"]
    assert ev[0].t == pytest.approx(1.5, abs=1e-9) and ev[0].pattern == "FB1"
    assert ev[0].from_state is State.PBD and ev[0].to_state is State.REQUEST


def test_no_request_one_sample_short_of_t_ack():
    fsm = ProgrammingFsm()
    ev = run(fsm, *trace((0.5, LO), (1.0, HI), (1.0, LO)))   # above samples span 0.999 s
    assert ev == []
    fsm = ProgrammingFsm()
    ev = run(fsm, *trace((0.5, LO), (1.001, HI), (1.0, LO)))  # the 1001st sample reaches T_ACK
    assert kinds(ev)[0] == "request"


def test_mode_after_t_ack_below_with_fb2():
    fsm = ProgrammingFsm()
    ev = run(fsm, *trace(*ENTER_MODE))
    assert kinds(ev) == ["request", "mode"]
    assert ev[1].t == pytest.approx(2.7, abs=1e-9) and ev[1].pattern == "FB2"
    assert fsm.state is State.MODE


def test_short_excursion_toggles_gripper_with_fb3():
    fsm = ProgrammingFsm()
    ev = run(fsm, *trace(*ENTER_MODE, (0.4, HI), (0.5, LO)))
    assert kinds(ev) == ["request", "mode", "gripper"]
    g = ev[2]
    assert g.pattern == "FB3" and g.gripper == "closed" and g.compliance == "low"
    # decided when the drop is confirmed: excursion end + debounce
    assert g.t == pytest.approx(2.8 + 0.4 + FsmConfig().min_excursion_s, abs=1e-9)
    assert fsm.state is State.PBD and fsm.gripper == "closed"


def test_long_excursion_programs_compliance_at_t_ack_with_fb4():
    fsm = ProgrammingFsm()
    ev = run(fsm, *trace(*ENTER_MODE, (1.6, HI), (0.5, LO)))
    assert kinds(ev) == ["request", "mode", "compliance"]
    c = ev[2]
    assert c.pattern == "FB4" and c.compliance == "high" and c.gripper == "open"
    assert c.t == pytest.approx(2.8 + 1.0, abs=1e-9)  # at the instant T_ACK is reached


@pytest.mark.parametrize("above_s,expected", [(1.0, "gripper"), (1.001, "compliance")])
def test_excursion_edge_t_ack_minus_one_sample_vs_t_ack(above_s, expected):
    fsm = ProgrammingFsm()
    ev = run(fsm, *trace(*ENTER_MODE, (above_s, HI), (0.5, LO)))
    assert kinds(ev)[-1] == expected


def test_compliance_toggled_twice_returns_to_low():
    fsm = ProgrammingFsm()
    prog = [*ENTER_MODE, (1.5, HI), (0.5, LO)]
    ev = run(fsm, *trace(*prog, *prog[1:]))
    comp = [e for e in ev if e.kind == "compliance"]
    assert [e.compliance for e in comp] == ["high", "low"]
    assert fsm.compliance == "low"


def test_gripper_toggled_twice_returns_to_open():
    fsm = ProgrammingFsm()
    prog = [*ENTER_MODE, (0.3, HI), (0.5, LO)]
    ev = run(fsm, *trace(*prog, *prog[1:]))
    assert [e.gripper for e in ev if e.kind == "gripper"] == ["closed", "open"]


def test_rearm_needs_cc_below_threshold_after_an_action():
    fsm = ProgrammingFsm()
    # compliance fires while still above; staying above 4 s more must not start a new request
    ev = run(fsm, *trace(*ENTER_MODE, (5.0, HI)))
    assert kinds(ev) == ["request", "mode", "compliance"]
    ev2 = run(fsm, *trace((0.2, LO), (1.2, HI), t0=2.7 + 5.0 + 0.1))
    assert kinds(ev2) == ["request"]


def test_chatter_shorter_than_debounce_is_ignored():
    fsm = ProgrammingFsm()
    t = np.arange(5000) * DT
    cc = np.where((np.arange(5000) // 10) % 2 == 0, 0.49, 0.51)  # 10 ms flips around τ
    assert run(fsm, t, cc) == []


def test_dips_inside_a_request_hold_do_not_break_it():
    fsm = ProgrammingFsm()
    t, cc = trace((0.5, LO), (1.5, HI))
    cc[800:810] = LO  # a 10 ms dip below τ half-way
    ev = run(fsm, t, cc)
    assert kinds(ev) == ["request"] and ev[0].t == pytest.approx(1.5, abs=1e-9)


def test_single_sample_spike_in_mode_programs_nothing():
    fsm = ProgrammingFsm()
    t, cc = trace(*ENTER_MODE, (1.0, LO))
    cc[3000] = 1.0
    ev = run(fsm, t, cc)
    assert kinds(ev) == ["request", "mode"]
    assert fsm.gripper == "open"


def test_request_times_out_back_to_pbd_unchanged():
    cfg = FsmConfig(request_timeout_s=3.0)
    fsm = ProgrammingFsm(cfg)
    ev = run(fsm, *trace((0.5, LO), (5.0, HI)))
    assert kinds(ev) == ["request", "request_timeout"]
    assert ev[1].t == pytest.approx(1.5 + 3.0, abs=1e-9)
    assert fsm.state is State.PBD and fsm.gripper == "open" and fsm.compliance == "low"


def test_mode_times_out_back_to_pbd_unchanged():
    fsm = ProgrammingFsm(FsmConfig(mode_timeout_s=2.0))
    ev = run(fsm, *trace(*ENTER_MODE, (3.0, LO)))
    assert kinds(ev) == ["request", "mode", "mode_timeout"]
    assert ev[2].t == pytest.approx(2.7 + 2.0, abs=1e-9)
    assert fsm.gripper == "open"


def test_stall_detected_by_tick_then_resume_abandons_request():
    fsm = ProgrammingFsm()
    run(fsm, *trace((0.5, LO), (1.2, HI)))  # now in Programming Request
    assert fsm.state is State.REQUEST
    last = 1.7 - DT
    assert fsm.tick(last + 0.05) == ()
    stall = fsm.tick(last + 0.2)
    assert kinds(stall) == ["stall"] and stall[0].t == pytest.approx(last + 0.1)
    assert fsm.state is State.HOLD
    assert fsm.tick(last + 0.3) == ()  # one event per stall
    ev = run(fsm, *trace((0.3, LO), t0=last + 0.5))
    assert kinds(ev) == ["resume"]
    assert fsm.state is State.PBD and fsm.gripper == "open"


def test_gap_between_samples_is_a_stall_even_without_tick():
    fsm = ProgrammingFsm()
    run(fsm, *trace((0.5, LO)))
    ev = fsm.step(0.499 + 0.3, 0.1)
    assert kinds(ev) == ["stall", "resume"]
    assert ev[0].t == pytest.approx(0.599) and ev[1].t == pytest.approx(0.799)


def test_nothing_is_programmed_during_hold():
    fsm = ProgrammingFsm()
    run(fsm, *trace(*ENTER_MODE))
    fsm.tick(2.7 + 1.0)
    assert fsm.state is State.HOLD
    # samples return high: resume disarmed, so a 0.4 s excursion is not a gripper command
    ev = run(fsm, *trace((0.4, HI), (0.5, LO), t0=4.0))
    assert kinds(ev) == ["resume"] and fsm.gripper == "open"


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_cc_refused(bad):
    fsm = ProgrammingFsm()
    fsm.step(0.0, 0.1)
    with pytest.raises(ValueError, match="finite"):
        fsm.step(0.001, bad)


def test_time_must_increase():
    fsm = ProgrammingFsm()
    fsm.step(1.0, 0.1)
    with pytest.raises(ValueError, match="increasing"):
        fsm.step(1.0, 0.1)


@pytest.mark.parametrize("kw", [dict(tau_cc=1.5), dict(t_ack=0.0), dict(min_excursion_s=2.0),
                                dict(request_timeout_s=0.5), dict(stall_timeout_s=-1.0),
                                dict(t_ack=math.nan)])
def test_bad_config_refused(kw):
    with pytest.raises(ValueError):
        FsmConfig(**kw)


segments = st.lists(st.tuples(st.integers(1, 2500), st.floats(0.0, 1.0)), min_size=1, max_size=25)


@settings(max_examples=60, deadline=None)
@given(segments)
def test_property_programming_only_through_request_then_mode(segs):
    t = []
    cc = []
    n = 0
    for length, level in segs:
        t.extend((n + np.arange(length)) * DT)
        cc.extend([level] * length)
        n += length
    fsm = ProgrammingFsm()
    ev = []
    gripper, comp = fsm.gripper, fsm.compliance
    for ti, ci in zip(t, cc):
        out = fsm.step(float(ti), float(ci))
        for e in out:
            if e.kind == "gripper":
                assert e.pattern == "FB3" and e.gripper != gripper and e.compliance == comp
            elif e.kind == "compliance":
                assert e.pattern == "FB4" and e.compliance != comp and e.gripper == gripper
            else:
                assert e.gripper == gripper and e.compliance == comp
            gripper, comp = e.gripper, e.compliance
        ev.extend(out)
    assert [e.t for e in ev] == sorted(e.t for e in ev)
    for i, e in enumerate(ev):
        if e.kind in ("gripper", "compliance"):
            assert i >= 2 and ev[i - 1].kind == "mode" and ev[i - 2].kind == "request"
        if e.kind == "mode":
            assert ev[i - 1].kind == "request"
