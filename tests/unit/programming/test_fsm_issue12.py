"""Issue 12: a non-finite time on any sample is refused with a typed error and leaves the FSM
usable (item 14); the FSM / feedback checks a mutation run found missing (CC exactly at τ,
a mode timeout during a pending crossing, short_s/long_s wiring, the FB#2 gap)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semgpbd.config import load_config
from semgpbd.errors import EmgInputError
from semgpbd.programming.feedback import feedback_patterns
from semgpbd.programming.fsm import FsmConfig, ProgrammingFsm, State

DT = 0.001


def trace(*segments, t0=0.0):
    levels = np.concatenate([np.full(int(round(d / DT)), lv) for d, lv in segments])
    return t0 + np.arange(levels.size) * DT, levels


def run(fsm, t, cc):
    out = []
    for ti, ci in zip(t, cc):
        out.extend(fsm.step(float(ti), float(ci)))
    return out


HI, LO = 0.8, 0.1


# -- item 14: a non-finite time on any sample ---------------------------------------------
@pytest.mark.parametrize("bad", [math.inf, -math.inf, math.nan])
def test_a_non_finite_time_after_the_first_sample_is_refused_and_the_fsm_goes_on(bad):
    fsm = ProgrammingFsm()
    t, cc = trace((0.5, LO), (0.6, HI))
    run(fsm, t, cc)
    state = (fsm.state, fsm._last_t, fsm._pending, fsm._above)
    with pytest.raises(EmgInputError, match="finite"):
        fsm.step(bad, HI)
    assert (fsm.state, fsm._last_t, fsm._pending, fsm._above) == state   # nothing changed
    # the next finite sample carries on as if the bad one never came: the request is on time
    t2, cc2 = trace((0.6, HI), t0=float(t[-1]) + DT)
    ev = run(fsm, t2, cc2)
    assert [e.kind for e in ev] == ["request"]
    assert ev[0].t == pytest.approx(1.5, abs=1e-9)
    assert all(e.kind != "stall" for e in ev)


@pytest.mark.parametrize("bad", [math.inf, math.nan])
def test_a_non_finite_first_time_is_refused_and_the_next_sample_starts_the_fsm(bad):
    fsm = ProgrammingFsm()
    with pytest.raises(EmgInputError):
        fsm.step(bad, LO)
    assert fsm._last_t is None
    ev = run(fsm, *trace((0.5, LO), (1.2, HI)))
    assert [e.kind for e in ev] == ["request"]


def test_a_repeated_or_backward_time_is_a_typed_error_that_leaves_the_fsm_usable():
    fsm = ProgrammingFsm()
    run(fsm, *trace((0.5, LO)))
    for bad in (0.499, 0.2):
        with pytest.raises(EmgInputError, match="increasing"):
            fsm.step(bad, HI)
    assert isinstance(EmgInputError("x"), ValueError)   # still a ValueError for older callers
    ev = run(fsm, *trace((1.2, HI), t0=0.5))
    assert [e.kind for e in ev] == ["request"]


def test_a_non_finite_cc_is_a_typed_error():
    fsm = ProgrammingFsm()
    fsm.step(0.0, LO)
    with pytest.raises(EmgInputError):
        fsm.step(0.001, math.nan)
    assert list(fsm.step(0.002, LO)) == []      # the next sample is taken
    assert fsm.state is State.PBD


# -- mutation killers ---------------------------------------------------------------------
def test_cc_exactly_at_tau_counts_as_above():
    """seed 000: CC ≥ τ for T_ACK → request. A CC held exactly at τ requests (`>=`, not `>`)."""
    tau = 0.5
    fsm = ProgrammingFsm(FsmConfig(tau_cc=tau))
    ev = run(fsm, *trace((0.5, LO), (1.2, tau)))
    assert [e.kind for e in ev] == ["request"]
    assert ev[0].t == pytest.approx(1.5, abs=1e-9)
    # and just below τ never does
    fsm2 = ProgrammingFsm(FsmConfig(tau_cc=tau))
    assert run(fsm2, *trace((0.5, LO), (3.0, math.nextafter(tau, 0.0)))) == []


def test_a_first_sample_exactly_at_tau_is_above_so_not_armed():
    fsm = ProgrammingFsm(FsmConfig(tau_cc=0.5))
    # starting exactly at τ: above from the start, so disarmed until CC < τ (no request)
    assert run(fsm, *trace((2.0, 0.5))) == []


def _into_mode(fsm):
    t, cc = trace((0.5, LO), (1.2, HI), (1.1, LO))
    ev = run(fsm, t, cc)
    assert [e.kind for e in ev] == ["request", "mode"]
    return float(t[-1]), ev[-1].t


def test_a_mode_timeout_due_while_a_crossing_is_pending_waits_for_it():
    """The mode timeout falls due while a crossing above τ is still being debounced: the
    crossing is confirmed, becomes an excursion and programs the gripper (FB#3); no timeout."""
    cfg = FsmConfig(mode_timeout_s=2.0, min_excursion_s=0.03)
    fsm = ProgrammingFsm(cfg)
    t_last, entered = _into_mode(fsm)
    due = entered + cfg.mode_timeout_s
    # below τ until 10 ms before the timeout, then above for 0.3 s, then below
    t1, cc1 = trace((due - 0.01 - t_last - DT, LO), t0=t_last + DT)
    ev = run(fsm, t1, cc1)
    assert ev == [] and fsm.state is State.MODE
    t2, cc2 = trace((0.3, HI), (0.2, LO), t0=float(t1[-1]) + DT)
    ev = run(fsm, t2, cc2)
    assert [e.kind for e in ev] == ["gripper"], [e.kind for e in ev]
    assert ev[0].pattern == "FB3" and fsm.gripper == "closed"


def test_a_spike_pending_at_the_mode_timeout_delays_it_to_the_first_sample_after_the_spike():
    cfg = FsmConfig(mode_timeout_s=2.0, min_excursion_s=0.03)
    fsm = ProgrammingFsm(cfg)
    t_last, entered = _into_mode(fsm)
    due = entered + cfg.mode_timeout_s
    t1, cc1 = trace((due - 0.005 - t_last - DT, LO), t0=t_last + DT)
    assert run(fsm, t1, cc1) == []
    # a 15 ms spike (shorter than the 30 ms debounce) straddles the due time
    t2, cc2 = trace((0.015, HI), (0.1, LO), t0=float(t1[-1]) + DT)
    ev = run(fsm, t2, cc2)
    assert [e.kind for e in ev] == ["mode_timeout"]
    assert ev[0].t == pytest.approx(float(t2[15]), abs=1e-9)   # first sample after the spike
    assert fsm.gripper == "open" and fsm.state is State.PBD


def test_feedback_patterns_wire_short_and_long_where_the_seed_says():
    p = feedback_patterns(short_s=0.2, long_s=0.9, gap_s=0.3, fb4_gap_s=0.15)
    assert [(x.start, x.duration) for x in p["FB1"].pulses] == [(0.0, 0.9)]
    assert [(x.start, x.duration) for x in p["FB2"].pulses] == [(0.0, 0.2), (pytest.approx(0.5), 0.2)]
    assert [(x.start, x.duration) for x in p["FB3"].pulses] == [(0.0, 0.2)]
    assert [(x.start, x.duration) for x in p["FB4"].pulses] == [(0.0, 0.2), (pytest.approx(0.35), 0.9)]


def test_the_default_fb2_gap_is_a_quarter_second():
    """seed 000 §II-D2: "two consecutive single vibrations of 0.25 s"; we leave 0.25 s between
    them (felt as two): the second pulse starts 0.5 s in, by the function and by the config."""
    second = feedback_patterns()["FB2"].pulses[1]
    assert second.start == pytest.approx(0.5, abs=1e-12) and second.duration == 0.25
    from semgpbd.runtime.session import session_parts_from_config

    pats = session_parts_from_config(load_config(None))["patterns"]
    assert pats["FB2"].pulses[1].start == pytest.approx(0.5, abs=1e-12)


def test_config_short_and_long_reach_the_session_patterns_unswapped():
    from semgpbd.runtime.session import session_parts_from_config

    cfg = load_config(None).with_overrides({"feedback": {"short_s": 0.2, "long_s": 0.8,
                                                         "gap_s": 0.3, "fb4_gap_s": 0.12}})
    p = session_parts_from_config(cfg)["patterns"]
    assert p["FB1"].duration == pytest.approx(0.8)
    assert p["FB3"].duration == pytest.approx(0.2)
    assert [x.duration for x in p["FB2"].pulses] == [pytest.approx(0.2)] * 2
    assert p["FB2"].pulses[1].start == pytest.approx(0.5)
    assert [x.duration for x in p["FB4"].pulses] == [pytest.approx(0.2), pytest.approx(0.8)]
    assert p["FB4"].pulses[1].start == pytest.approx(0.32)
