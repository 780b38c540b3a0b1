"""Clocks: the simulated one moves only when told; the real one never goes back."""

from __future__ import annotations

import math
import threading

import pytest

from semgpbd.clock import Clock, MonotonicClock, SimClock


def test_sim_clock_moves_only_when_advanced_or_slept():
    c = SimClock(10.0)
    assert c.now() == 10.0 and c.now() == 10.0
    assert c.advance(0.5) == 10.5
    c.sleep(0.25)
    assert c.now() == 10.75
    c.sleep(-1.0)  # a negative wait is no wait
    assert c.now() == 10.75


def test_sim_clock_sleep_until():
    c = SimClock()
    c.sleep_until(2.0)
    assert c.now() == 2.0
    c.sleep_until(1.0)  # already past: no change, never backwards
    assert c.now() == 2.0


@pytest.mark.parametrize("bad", [-0.001, math.nan, math.inf])
def test_sim_clock_refuses_bad_advances(bad):
    c = SimClock(1.0)
    with pytest.raises(ValueError, match="advance"):
        c.advance(bad)
    assert c.now() == 1.0


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_sim_clock_refuses_a_bad_start(bad):
    with pytest.raises(ValueError):
        SimClock(bad)


def test_sim_clock_advances_from_threads_all_count():
    c = SimClock()

    def work():
        for _ in range(1000):
            c.advance(0.001)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=10)
    assert c.now() == pytest.approx(4.0)


def test_monotonic_clock_goes_forward_and_sleeps():
    c = MonotonicClock()
    t0 = c.now()
    c.sleep(0.01)
    assert c.now() - t0 >= 0.009
    c.sleep(-1)  # returns at once


def test_clocks_share_the_interface():
    assert isinstance(SimClock(), Clock) and isinstance(MonotonicClock(), Clock)
    with pytest.raises(TypeError):
        Clock()
