"""vibrotactile/coin-serial against its emulator on a real pty pair, with injected faults.

Each test runs twice: against the Python emulator and against the device program, the
bracelet firmware (``device_side/coin_bracelet``, its host build) as a process on its own pty
behind a relay that applies the same faults (:class:`hil_fixtures.coin_serial.CoinDeviceProgram`).

Every device call goes through ``hil_guard.call`` (a call still running after its limit is a
hang; an exception that is not a semgpbd error is unhandled); the run's totals are printed in
the terminal summary ("semgpbd HIL fixtures").
"""

from __future__ import annotations

import os
import random
import time

import pytest

from semgpbd.clock import SimClock
from semgpbd.drivers.vibrotactile import Pattern, Pulse
from semgpbd.errors import (DeviceError, DeviceFaultError, DeviceTimeoutError, NotConnectedError,
                            ProtocolError)
from semgpbd_vibro import coin_protocol as cp
from semgpbd_vibro.coin_serial import CoinSerialVibrotactile

from hil_fixtures.coin_serial import CoinBraceletEmulator, CoinDeviceProgram, firmware_command
from hil_fixtures.pytest_plugin import _emulators

TIMEOUT = 0.3  # s, per reply
SLACK = 0.5    # s allowed beyond a timeout (loaded CI machines)
LIMIT = TIMEOUT + SLACK

FB2 = Pattern("FB#2", (Pulse(0.0, 0.25), Pulse(0.5, 0.25)))
LONG = Pattern("long", (Pulse(0.0, 0.5, 0.8), Pulse(0.6, 0.5, 0.4)))


DEVICES = ("python emulator", "device program")


@pytest.fixture(scope="session")
def firmware_host() -> list[str]:
    """The firmware's host build (built here with make when missing or out of date)."""
    return firmware_command("host")


@pytest.fixture(params=DEVICES)
def make_coin_bracelet(request):
    """The plugin's factory, once per device: the emulator, then the firmware as a process."""
    if request.param == "python emulator":
        cls = CoinBraceletEmulator
    else:
        cmd = request.getfixturevalue("firmware_host")
        def cls(**options):
            return CoinDeviceProgram(cmd, **options)
    yield from _emulators(request, cls, request.param)


@pytest.fixture
def make_coin_emulator(request):
    """The Python emulator alone (for a simulated clock, which a process cannot follow)."""
    yield from _emulators(request, CoinBraceletEmulator, "coin bracelet emulator")


@pytest.fixture
def motor(coin_bracelet):
    dev = CoinSerialVibrotactile(url=coin_bracelet.url, timeout=TIMEOUT)
    yield dev
    dev.close()


def commands(emu) -> list[str]:
    return [r.command for r in emu.received]


def test_happy_path_every_command_reaches_the_motor(coin_bracelet, motor, hil_guard):
    hil_guard.call(motor.open, limit_s=LIMIT)
    info = motor.info
    assert (info.model, info.firmware, info.serial) == ("coin-bracelet-emu", "1.0.0", "EMU-0001")
    assert info.extra["protocol"] == 1 and info.extra["queue_capacity"] == 64

    hil_guard.call(motor.set_intensity, 0.5, limit_s=LIMIT)
    hil_guard.call(motor.play, Pattern("FB#3", (Pulse(0.0, 0.25),)), limit_s=LIMIT)
    hil_guard.call(motor.play, FB2, limit_s=LIMIT)
    many = Pattern("many", tuple(Pulse(i * 0.1, 0.05, (i % 5) / 4) for i in range(40)))
    hil_guard.call(motor.play, many, limit_s=LIMIT)
    hil_guard.call(motor.play, Pattern("nothing", ()), limit_s=LIMIT)
    hil_guard.call(motor.off, limit_s=LIMIT)

    log = coin_bracelet.log
    assert [e.action for e in log] == ["intensity", "pulse", "play", "play", "append", "append", "stop",
                                       "intensity"]
    assert log[0].level == 128 and log[-1].level == 0
    assert log[1].pulses == (cp.WirePulse(0, 250, 255),)  # one pulse at 0 → PULSE
    assert log[2].pulses == (cp.WirePulse(0, 250, 255), cp.WirePulse(500, 250, 255))  # whole FB#2 in one PLAY
    sent = [p for e in log[3:6] for p in e.pulses]  # 40 pulses: 16 + 16 + 8, appended to one list
    assert sent == cp.pattern_to_pulses((p.start, p.duration, p.intensity) for p in many.pulses)
    assert log[4].list_start == log[5].list_start == log[3].t

    assert commands(coin_bracelet) == ["IDENTIFY", "SET_INTENSITY", "PULSE", "PLAY", "PLAY", "PLAY", "PLAY",
                                       "STOP", "SET_INTENSITY"]
    h = motor.health
    assert h.connected and h.errors == 0 and h.extra["acks"] == 9 and h.extra["stale_replies"] == 0
    hil_guard.call(motor.close, limit_s=LIMIT)
    assert coin_bracelet.log[-1].action == "stop"  # closing stops the motor


def test_the_emulator_reconstructs_the_motor_intensity(make_coin_emulator):
    clock = SimClock(0.0)
    emu = make_coin_emulator(clock=clock)
    with CoinSerialVibrotactile(url=emu.url, timeout=TIMEOUT) as motor:
        motor.set_intensity(0.25)
        clock.advance(1.0)
        motor.play(LONG)  # at 1.0: 0.8 for 0.5 s, silence, 0.4 from 1.6 to 2.1
        clock.advance(2.0)
    # closed at 3.0
    at = emu.intensity_at
    assert (at(-1.0), at(0.5), at(1.25), at(1.55), at(1.7), at(2.5), at(3.5)) == \
        (0.0, 64 / 255, 204 / 255, 0.0, 102 / 255, 0.0, 0.0)


def test_replies_do_not_wait_out_the_timeout(coin_bracelet, motor):
    with motor:
        t0 = time.monotonic()
        for i in range(20):
            motor.set_intensity(i / 19)
        elapsed = time.monotonic() - t0
    assert elapsed < 20 * TIMEOUT / 4, f"20 commands took {elapsed:.3f} s: replies are read too late"


def test_too_long_a_pattern_is_refused_before_anything_is_sent(coin_bracelet, motor):
    with motor:
        with pytest.raises(ValueError, match="at most 64"):
            motor.play(Pattern("huge", tuple(Pulse(i * 0.01, 0.005) for i in range(65))))
        with pytest.raises(ValueError, match="65.535"):
            motor.play(Pattern("slow", (Pulse(70.0, 1.0),)))
    assert commands(coin_bracelet) == ["IDENTIFY", "STOP"]


# -- faults -----------------------------------------------------------------------------------
def test_disconnect_mid_pattern_then_a_clean_reconnect(coin_bracelet, motor, hil_guard):
    hil_guard.call(motor.open, limit_s=LIMIT)
    hil_guard.call(motor.play, LONG, limit_s=LIMIT)
    coin_bracelet.disconnect()  # unplugged while the pattern plays
    t0 = time.monotonic()
    with pytest.raises(NotConnectedError, match="reconnect"):
        hil_guard.call(motor.off, limit_s=LIMIT)
    assert time.monotonic() - t0 < TIMEOUT + SLACK
    assert not motor.health.connected and motor.health.extra["disconnects"] == 1
    assert coin_bracelet.log[-1].action == "disconnect"
    assert coin_bracelet.intensity_at(coin_bracelet.log[-1].t + 0.1) == 0.0  # the motor stopped with it
    with pytest.raises(NotConnectedError, match="dropped earlier"):  # no port access any more
        hil_guard.call(motor.set_intensity, 0.2, limit_s=LIMIT)

    hil_guard.call(motor.close, limit_s=LIMIT)
    with pytest.raises(NotConnectedError):  # still unplugged
        hil_guard.call(motor.open, limit_s=LIMIT)
    coin_bracelet.reconnect()
    hil_guard.call(motor.open, limit_s=LIMIT)
    assert motor.health.connected
    hil_guard.call(motor.set_intensity, 0.2, limit_s=LIMIT)
    assert coin_bracelet.log[-1].action == "intensity" and coin_bracelet.log[-1].level == 51


def test_disconnect_on_receiving_a_command(coin_bracelet, motor, hil_guard):
    with motor:
        coin_bracelet.inject("disconnect")
        t0 = time.monotonic()
        with pytest.raises(NotConnectedError):
            hil_guard.call(motor.play, FB2, limit_s=LIMIT)
        assert time.monotonic() - t0 < TIMEOUT + SLACK
        assert coin_bracelet.received[-1].fault == "disconnect"


def test_corrupted_checksum_is_a_protocol_error_and_the_stream_resynchronises(coin_bracelet, motor, hil_guard):
    with motor:
        coin_bracelet.inject("corrupt")
        with pytest.raises(ProtocolError, match="CRC"):
            hil_guard.call(motor.set_intensity, 0.3, limit_s=LIMIT)
        hil_guard.call(motor.set_intensity, 0.6, limit_s=LIMIT)  # the next good frame is understood
        hil_guard.call(motor.play, FB2, limit_s=LIMIT)
        h = motor.health
        assert h.extra["protocol_errors"] == 1 and h.errors == 1 and h.connected
    assert [e.level for e in coin_bracelet.log if e.action == "intensity"] == [77, 153]


def test_garbage_before_a_reply_is_a_protocol_error_and_does_not_stick(coin_bracelet, motor, hil_guard):
    with motor:
        coin_bracelet.inject("garbage", data=b"\x00\x01\xfe\x13\x37")
        with pytest.raises(ProtocolError, match="garbage"):
            hil_guard.call(motor.off, limit_s=LIMIT)
        hil_guard.call(motor.off, limit_s=LIMIT)
        hil_guard.call(motor.off, limit_s=LIMIT)
        assert motor.health.extra["stale_replies"] == 1  # the real reply behind the garbage, ignored


def test_delayed_reply_past_the_timeout_is_a_timeout_and_the_late_reply_is_ignored(coin_bracelet, motor,
                                                                                   hil_guard):
    with motor:
        coin_bracelet.inject("delay", delay_s=TIMEOUT + 0.2)
        t0 = time.monotonic()
        with pytest.raises(DeviceTimeoutError, match="no reply to SET_INTENSITY") as info:
            hil_guard.call(motor.set_intensity, 0.9, limit_s=LIMIT)
        elapsed = time.monotonic() - t0
        assert TIMEOUT - 0.01 <= elapsed < TIMEOUT + SLACK
        assert isinstance(info.value, TimeoutError)
        time.sleep(0.3)  # the late reply arrives
        hil_guard.call(motor.set_intensity, 0.1, limit_s=LIMIT)
        assert motor.health.extra["stale_replies"] == 1 and motor.health.extra["timeouts"] == 1


def test_missing_and_truncated_replies_time_out(coin_bracelet, motor, hil_guard):
    with motor:
        for kind in ("no_reply", "truncate"):
            coin_bracelet.inject(kind)
            with pytest.raises(DeviceTimeoutError):
                hil_guard.call(motor.off, limit_s=LIMIT)
            hil_guard.call(motor.off, limit_s=LIMIT)
        assert motor.health.extra["timeouts"] == 2


@pytest.mark.parametrize("code, name", [(0x06, "MOTOR_FAULT"), (0x05, "QUEUE_FULL"), (0x07, "LOW_BATTERY"),
                                        (0x99, "UNKNOWN_0x99")])
def test_device_reported_error_is_a_fault_with_the_devices_name(coin_bracelet, motor, hil_guard, code, name):
    with motor:
        coin_bracelet.inject("nack", code=code)
        with pytest.raises(DeviceFaultError, match=name) as info:
            hil_guard.call(motor.play, FB2, limit_s=LIMIT)
        assert (info.value.code, info.value.name) == (code, name)
        assert motor.health.extra["nacks"] == 1
        hil_guard.call(motor.play, FB2, limit_s=LIMIT)
    assert [e.action for e in coin_bracelet.log] == ["play", "stop"]  # the refused one did nothing


def test_no_answer_to_identify_fails_the_open_and_leaves_nothing_open(coin_bracelet, motor, hil_guard):
    coin_bracelet.inject("no_reply", match=("IDENTIFY",))
    with pytest.raises(DeviceTimeoutError, match="IDENTIFY"):
        hil_guard.call(motor.open, limit_s=LIMIT)
    assert not motor.is_open
    hil_guard.call(motor.open, limit_s=LIMIT)  # and the next try works
    assert motor.info.model == "coin-bracelet-emu"


def test_a_storm_of_random_faults(coin_bracelet, hil_guard):
    """Seeded random faults on 30 commands: each call returns or raises the documented error
    for its fault, and the next call after it works (after a reconnect for a disconnect)."""
    rng = random.Random(7)
    quick = 0.2  # s: shorter than TIMEOUT to keep the storm's many timeouts fast
    motor = CoinSerialVibrotactile(url=coin_bracelet.url, timeout=quick)
    expect = {"corrupt": ProtocolError, "garbage": ProtocolError, "delay": DeviceTimeoutError,
              "no_reply": DeviceTimeoutError, "truncate": DeviceTimeoutError, "nack": DeviceFaultError,
              "disconnect": NotConnectedError, None: None}
    hil_guard.call(motor.open, limit_s=LIMIT)
    outcomes = []
    for i in range(30):
        kind = rng.choice(list(expect))
        if kind is not None:
            coin_bracelet.inject(kind, **({"delay_s": quick + 0.1} if kind == "delay" else {}))
        call = rng.choice([lambda: motor.set_intensity(rng.random()), lambda: motor.play(FB2), motor.off])
        try:
            hil_guard.call(call, limit_s=LIMIT)
            outcomes.append(None)
        except DeviceError as exc:
            outcomes.append(type(exc))
        assert outcomes[-1] is expect[kind], f"command {i}: fault {kind} gave {outcomes[-1]}"
        if kind == "disconnect":
            coin_bracelet.reconnect()
            hil_guard.call(motor.close, limit_s=LIMIT)
            hil_guard.call(motor.open, limit_s=LIMIT)
        if kind == "delay":
            time.sleep(0.15)  # let the late reply arrive (it is then told apart by its SEQ)
        hil_guard.call(motor.off, limit_s=LIMIT)  # the link is usable again
    hil_guard.call(motor.close, limit_s=LIMIT)
    assert coin_bracelet.errors == [] and len(set(outcomes)) >= 4
    assert motor.health.errors == sum(o is not None for o in outcomes)


def test_the_emulator_closes_its_pty_and_link_when_stopped(make_coin_bracelet):
    emu = make_coin_bracelet()
    link, pty = emu.url, emu.pty_path
    assert os.path.islink(link) and os.readlink(link) == pty
    emu.stop()
    assert not os.path.lexists(link) and not emu.running and not emu.connected
