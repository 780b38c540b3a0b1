"""The Dynamixel chain hears the host only at the servos' own baud rate (the pty pair shares
one termios, so the emulator sees the rate the host set): a lab config at 57600 bit/s in
front of 1 Mbps servos gets no status at all, as on a real chain, instead of working."""

from __future__ import annotations

import pytest

from semgpbd.errors import DeviceTimeoutError
from semgpbd_dynamixel.bus import DynamixelBus

from hil_fixtures.waiting import wait_for

TIMEOUT = 0.2
LIMIT = TIMEOUT + 1.5


def test_a_host_at_the_wrong_baud_gets_no_status(dynamixel_chain, hil_guard):
    with DynamixelBus(dynamixel_chain.url, baudrate=57600, timeout=TIMEOUT) as bus:
        assert dynamixel_chain.host_baud() == 57600
        with pytest.raises(DeviceTimeoutError):
            hil_guard.call(bus.ping, 1, limit_s=LIMIT)
        hil_guard.call(bus.sync_write_item, "goal_position", {1: 900}, limit_s=LIMIT)  # no status to wait for
        hil_guard.call(bus.sync_write_item, "goal_position", {1: 900}, limit_s=LIMIT)
        # the sync writes get no status: the emulator's thread may still be reading them
        wait_for(lambda: dynamixel_chain.baud_mismatches >= 2, what="the sync writes unheard")
    assert dynamixel_chain.servo(1).get("goal_position") == 512  # nothing it could not hear was done


def test_the_right_baud_is_heard_and_a_servo_set_to_another_rate_falls_silent(dynamixel_chain, hil_guard):
    with DynamixelBus(dynamixel_chain.url, baudrate=1_000_000, timeout=TIMEOUT) as bus:
        assert dynamixel_chain.host_baud() == 1_000_000
        assert hil_guard.call(bus.ping, 3, limit_s=LIMIT).id == 3
        # servo 3 moved to 57142 bit/s (register value 34): it answers this write at the old
        # rate, then hears 1 Mbps no more
        hil_guard.call(bus.write_item, 3, "baud_rate", 34, limit_s=LIMIT)
        with pytest.raises(DeviceTimeoutError):
            hil_guard.call(bus.ping, 3, limit_s=LIMIT)
        assert hil_guard.call(bus.ping, 4, limit_s=LIMIT).id == 4  # the others still do
    with DynamixelBus(dynamixel_chain.url, baudrate=57600, timeout=TIMEOUT) as bus:
        assert hil_guard.call(bus.ping, 3, limit_s=LIMIT).id == 3  # 57600 is within 1 % of 57142
