"""emg/gforcepro and vibrotactile/gforce against the fake gForcePro behind the BLE seam.

Most tests share a :class:`SimClock` between backend and peripheral: the peripheral advances
it packet by packet, so minutes of streaming take seconds and the notification timestamps
(the loss detector's input) are exact. Peripherals with ``loop_s`` repeat a seeded block of
synthetic EMG, so every received sample can be checked against what was sent
(:meth:`GForcePeripheral.expected_codes`). Device calls go through ``hil_guard.call``.
"""

from __future__ import annotations

import numpy as np
import pytest

from semgpbd.clock import SimClock
from semgpbd.drivers.vibrotactile import Pattern, Pulse
from semgpbd.errors import DeviceFaultError, DeviceTimeoutError, NotConnectedError
from semgpbd_gforce import gforce_protocol as gp
from semgpbd_gforce.ble import open_links
from semgpbd_gforce.gforcepro import GForceProEmg
from semgpbd_gforce.vibration import GForceVibrotactile

LIMIT = 5.0  # s, generous bound of one guarded call (a hang beyond it fails the test)


@pytest.fixture
def clock():
    return SimClock(100.0)


@pytest.fixture
def armband(make_gforce_peripheral, clock):
    # at most 50 s of armband time per real second: a reader on a loaded machine keeps up
    return make_gforce_peripheral(clock=clock, seed=2, loop_s=3.0, speed=50.0)


def emg_for(armband, clock, **kw) -> GForceProEmg:
    kw.setdefault("connect_timeout", 2.0)
    kw.setdefault("command_timeout", 0.5)
    kw.setdefault("buffer_s", 60.0)
    return GForceProEmg(address=armband.address, clock=clock, **kw)


def read_samples(hil_guard, emg, n: int, timeout: float = 2.0):
    chunks, got = [], 0
    while got < n:
        c = hil_guard.call(emg.read, timeout, limit_s=LIMIT)
        chunks.append(c)
        got += len(c)
    return chunks


def as_codes(emg, chunk) -> np.ndarray:
    return gp.volts_to_codes(chunk.data, emg.resolution, emg.full_scale_v)


def check_against_sent(armband, emg, chunks) -> None:
    """Every sample equals what the peripheral sent at that sequence number (byte-exact)."""
    for c in chunks:
        assert np.array_equal(as_codes(emg, c), armband.expected_codes(c.sequence, len(c))), \
            f"samples {c.sequence}..{c.sequence + len(c)} differ from what the armband sent"


# -- happy path ------------------------------------------------------------------------------------
def test_open_reads_device_info_and_start_sends_the_documented_bytes(armband, clock, hil_guard):
    emg = emg_for(armband, clock)
    with emg:
        info = emg.info
        assert (info.model, info.firmware, info.serial) == ("gForcePro", "2.1.7-emu", "EMU000002")
        assert info.extra["battery_percent"] == 87 and info.extra["mtu"] == 200
        assert hil_guard.call(emg.battery_percent, limit_s=LIMIT) == 87
        armband_log_before = len(armband.log)
        hil_guard.call(emg.start, limit_s=LIMIT)
        chunks = read_samples(hil_guard, emg, 2000)
        hil_guard.call(emg.stop, limit_s=LIMIT)
    sent = [(e.what, e.data) for e in armband.log[armband_log_before:]
            if e.what in ("set_emg_config", "get_emg_config", "set_notify_switch", "subscribe", "unsubscribe")]
    assert sent == [("set_emg_config", bytes.fromhex("e8 03 ff 00 80 08")), ("get_emg_config", b""),
                    ("set_notify_switch", bytes.fromhex("80 00 00 00")), ("subscribe", gp.DATA_CHAR_UUID.encode()),
                    ("set_notify_switch", bytes.fromhex("00 00 00 00")),
                    ("unsubscribe", gp.DATA_CHAR_UUID.encode())]
    check_against_sent(armband, emg, chunks)
    t = np.concatenate([c.t for c in chunks])
    np.testing.assert_allclose(np.diff(t), 1e-3, rtol=1e-6)
    assert chunks[0].data.dtype == np.float32 and chunks[0].data.shape[1] == 8
    assert open_links() == {}


@pytest.mark.parametrize("bad", [float("nan"), -1.0, 1e10])
def test_a_bad_battery_timeout_is_refused_before_anything_is_sent(armband, clock, hil_guard, bad):
    emg = emg_for(armband, clock)
    with emg:
        n = len(armband.log)
        with pytest.raises(ValueError, match=r"timeout \(s\)"):
            hil_guard.call(emg.battery_percent, bad, limit_s=LIMIT)
        assert len(armband.log) == n
        assert hil_guard.call(emg.battery_percent, 1.0, limit_s=LIMIT) == 87


def test_12_bit_at_500_hz(armband, clock, hil_guard):
    with emg_for(armband, clock, sample_rate=500, resolution=12) as emg:
        hil_guard.call(emg.start, limit_s=LIMIT)
        chunks = read_samples(hil_guard, emg, 1000)
        assert armband.emg_config == gp.EmgConfig(500, 0xFF, 128, 12)
        assert all(len(c) % 8 == 0 for c in chunks)  # 8 samples per 12-bit packet
        check_against_sent(armband, emg, chunks)
        assert emg.health.sequence_gaps == 0


def test_ten_minutes_at_1_khz_lose_no_sample(make_gforce_peripheral, clock, hil_guard):
    # speed: at most 200 s of armband time per real second (a reader that falls more than
    # buffer_s behind loses samples, reported as "overflow" gaps, as with a real armband)
    armband = make_gforce_peripheral(clock=clock, seed=5, loop_s=2.0, speed=200.0)
    with emg_for(armband, clock, max_read_samples=20_000, buffer_s=120.0) as emg:
        t_start = clock.now()
        hil_guard.call(emg.start, limit_s=LIMIT)
        chunks = read_samples(hil_guard, emg, 600_000)
        h = emg.health
        assert clock.now() - t_start >= 600.0  # ten minutes of armband time went by
        assert h.sequence_gaps == 0 and h.dropped == 0 and h.errors == 0 and emg.gaps == [], (emg.gaps, h.extra)
        assert h.extra["overflow_samples"] == 0 and h.extra["link_drops"] == 0
        assert h.samples >= 600_000
        seqs = [c.sequence for c in chunks]
        assert seqs == list(np.cumsum([0] + [len(c) for c in chunks[:-1]]))
        check_against_sent(armband, emg, chunks)


# -- link drop, malformed packets ---------------------------------------------------------------------
def test_a_300_ms_link_drop_is_one_gap_of_about_300_ms_and_streaming_resumes(armband, clock, hil_guard):
    armband.inject("drop", skip=100, duration_s=0.3)  # at the 101st EMG packet (~1.6 s)
    events = []
    with emg_for(armband, clock, on_event=events.append) as emg:
        hil_guard.call(emg.start, limit_s=LIMIT)
        chunks = read_samples(hil_guard, emg, 5000)
        h = emg.health
    assert armband.faults.applied == [("emg_packet", "drop")]
    assert [g.cause for g in emg.gaps] == ["link_drop"]
    gap = emg.gaps[0]
    assert 0.28 <= gap.duration_s <= 0.40, gap
    assert abs(gap.samples - armband.samples_lost) <= 0, (gap, armband.samples_lost)  # exactly what was lost
    assert h.sequence_gaps == 1 and h.dropped == gap.samples and h.extra["reconnects"] == 1
    assert [e.kind for e in events] == ["dropped", "reconnected", "gap"]
    assert events[2].t - events[0].t == pytest.approx(gap.duration_s, abs=0.02)
    after = [c for c in chunks if c.sequence > gap.sequence]
    assert sum(len(c) for c in after) > 2000  # streaming resumed
    check_against_sent(armband, emg, chunks)  # before and after: nothing stitched, nothing shifted


def test_a_malformed_packet_raises_nothing_and_is_counted(armband, clock, hil_guard):
    armband.inject("malformed", skip=20)
    armband.inject("malformed", skip=40, data=b"\x08\x01")
    armband.inject("malformed", skip=60, data=b"\x63" + bytes(40))  # an unknown notification type
    with emg_for(armband, clock) as emg:
        hil_guard.call(emg.start, limit_s=LIMIT)
        chunks = read_samples(hil_guard, emg, 3000)
        h = emg.health
    assert h.extra["malformed"] == 3 and h.errors == 3
    assert [(g.cause, g.samples) for g in emg.gaps] == [("malformed", 16)] * 3
    assert h.sequence_gaps == 3 and h.dropped == 48
    check_against_sent(armband, emg, chunks)


def test_a_malformed_first_packet_does_not_shift_the_timestamps(make_gforce_peripheral, hil_guard):
    """Sample k is stamped the same whether the packet that could not be read was the first
    one or the second (the first packet is sample 0 either way)."""
    stamps = {}
    for skip in (0, 1):
        clock = SimClock(100.0)
        armband = make_gforce_peripheral(clock=clock, seed=2, loop_s=3.0, speed=50.0)
        armband.inject("malformed", skip=skip)
        with emg_for(armband, clock) as emg:
            hil_guard.call(emg.start, limit_s=LIMIT)
            chunks = read_samples(hil_guard, emg, 200)
            assert [g.cause for g in emg.gaps] == ["malformed"]
        t = {c.sequence + i: c.t[i] for c in chunks for i in range(len(c))}
        stamps[skip] = t
    k = 48  # a sample both runs received
    assert stamps[0][k] == pytest.approx(stamps[1][k], abs=1e-6)


def test_notifications_lost_on_a_live_link_are_found_from_their_timing(armband, clock, hil_guard):
    """The armband sends nothing for 250 ms but keeps its link (its buffer overflowed, say):
    no disconnect tells the backend; the timing of the next notification does."""
    armband.inject("stall", skip=60, duration_s=0.25)
    with emg_for(armband, clock) as emg:
        hil_guard.call(emg.start, limit_s=LIMIT)
        chunks = read_samples(hil_guard, emg, 3000)
        h = emg.health
    assert [g.cause for g in emg.gaps] == ["timing"]
    assert emg.gaps[0].samples == armband.samples_lost and 0.25 <= emg.gaps[0].duration_s <= 0.27
    assert h.sequence_gaps == 1 and h.dropped == armband.samples_lost and h.extra["link_drops"] == 0
    check_against_sent(armband, emg, chunks)


def test_a_link_that_never_comes_back_gives_not_connected(armband, clock, hil_guard):
    armband.inject("drop", skip=10, duration_s=1e9)
    with emg_for(armband, clock, reconnect_give_up_s=2.0) as emg:
        hil_guard.call(emg.start, limit_s=LIMIT)
        with pytest.raises(NotConnectedError, match="reconnect"):
            for _ in range(100):
                hil_guard.call(emg.read, 1.0, limit_s=LIMIT)
        assert not emg.health.connected
        assert [e.kind for e in emg.events][:1] == ["dropped"] and emg.events[-1].kind == "gave_up"


# -- errors ---------------------------------------------------------------------------------------------
def test_stall_gives_device_timeout_from_read(armband, clock, hil_guard):
    armband.inject("stall", skip=5)
    with emg_for(armband, clock) as emg:
        hil_guard.call(emg.start, limit_s=LIMIT)
        read_samples(hil_guard, emg, 80)
        with pytest.raises(DeviceTimeoutError, match="no EMG samples within 0.300 s"):
            for _ in range(10):
                hil_guard.call(emg.read, 0.3, limit_s=LIMIT)
        assert emg.health.connected


def test_error_response_is_a_device_fault_with_the_armbands_name(armband, clock, hil_guard):
    armband.inject("error", code=2)
    with emg_for(armband, clock) as emg:
        with pytest.raises(DeviceFaultError, match="bad parameter") as ei:
            hil_guard.call(emg.start, limit_s=LIMIT)
        assert (ei.value.code, ei.value.name) == (2, "bad parameter")
        assert not emg.started
        hil_guard.call(emg.start, limit_s=LIMIT)  # the next try works
        assert len(hil_guard.call(emg.read, 1.0, limit_s=LIMIT)) > 0


def test_a_rate_the_armband_cannot_do_is_refused_by_it(armband, clock, hil_guard):
    # the vendor's examples run 12-bit at 500 and 1000 Hz; 2 kHz is beyond any of them
    with emg_for(armband, clock, sample_rate=2000, resolution=12) as emg:
        with pytest.raises(DeviceFaultError, match="bad parameter"):
            hil_guard.call(emg.start, limit_s=LIMIT)


def test_a_late_response_is_a_device_timeout(armband, clock, hil_guard):
    armband.inject("delay", delay_s=1.0)
    with emg_for(armband, clock, command_timeout=0.2) as emg:
        with pytest.raises(DeviceTimeoutError, match="set_emg_config"):
            hil_guard.call(emg.start, limit_s=LIMIT)
        assert hil_guard.last_elapsed < 1.0


@pytest.mark.parametrize("fault, match", [("not_found", "not found"), ("refuse", "refused")])
def test_device_not_found_and_connection_refused_are_not_connected(armband, clock, hil_guard, fault, match):
    armband.inject(fault)
    emg = emg_for(armband, clock)
    with pytest.raises(NotConnectedError, match=match):
        hil_guard.call(emg.open, limit_s=LIMIT)
    assert not emg.is_open and open_links() == {}
    with emg:  # the fault was one-shot: the next open connects
        assert emg.info.model == "gForcePro"


# -- one link, two backends ----------------------------------------------------------------------------
def test_emg_and_vibration_share_one_connection(armband, clock, hil_guard):
    emg = emg_for(armband, clock)
    motor = GForceVibrotactile(address=armband.address, clock=clock, timeout=0.5)
    with emg, motor:
        assert open_links() == {armband.address: 2}
        assert [e.what for e in armband.log].count("connect") == 1
        hil_guard.call(emg.start, limit_s=LIMIT)
        read_samples(hil_guard, emg, 500)
        hil_guard.call(motor.play, Pattern("FB#2", (Pulse(0.0, 0.25), Pulse(0.5, 0.25))), limit_s=LIMIT)
        t_play, chunks = clock.now(), []
        while clock.now() < t_play + 1.0:  # the armband moves the clock on while streaming ...
            chunks += read_samples(hil_guard, emg, 100)
        hil_guard.call(motor.poll, limit_s=LIMIT)  # ... and the pattern's edges go out
        assert [e.data for e in armband.motor_log()] == [b"\x01", b"\x00", b"\x01", b"\x00"]
        assert emg.health.sequence_gaps == 0
        check_against_sent(armband, emg, chunks)
        emg.close()
        assert open_links() == {armband.address: 1}
        hil_guard.call(motor.set_intensity, 1.0, limit_s=LIMIT)
        assert armband.motor_on
    assert open_links() == {} and not armband.connected
    assert [e.what for e in armband.log].count("disconnect") == 1


def test_vibration_faults(armband, clock, hil_guard):
    with GForceVibrotactile(address=armband.address, clock=clock, timeout=0.3) as motor:
        armband.inject("error", code=3, match=("motor",))
        with pytest.raises(DeviceFaultError, match="failed") as ei:
            hil_guard.call(motor.set_intensity, 1.0, limit_s=LIMIT)
        assert ei.value.code == 3
        armband.inject("no_reply", match=("motor",))
        with pytest.raises(DeviceTimeoutError):
            hil_guard.call(motor.off, limit_s=LIMIT)
        armband.inject("drop", match=("motor",), duration_s=1e9)
        with pytest.raises(NotConnectedError):
            hil_guard.call(motor.set_intensity, 1.0, limit_s=LIMIT)


# -- a real armband (pytest --hardware, SEMGPBD_HW_EMG_GFORCEPRO=ble://AA:BB:CC:DD:EE:FF) ---------------
@pytest.mark.hardware
def test_real_armband_streams_8_bit_at_1_khz(hil_guard):
    import os

    address = os.environ.get("SEMGPBD_HW_EMG_GFORCEPRO")
    if not address:
        pytest.skip("real-hardware test: set SEMGPBD_HW_EMG_GFORCEPRO=ble://AA:BB:CC:DD:EE:FF (or ble://?name=gForcePro)")
    with GForceProEmg(address=address) as emg:
        assert emg.info.model
        hil_guard.call(emg.start, limit_s=15.0)
        chunks = read_samples(hil_guard, emg, 5000)
        t = np.concatenate([c.t for c in chunks])
        assert t[-1] - t[0] == pytest.approx(len(t) / 1000.0, rel=0.05)
        assert emg.health.errors == 0


def test_vibration_patterns_on_the_real_clock(make_gforce_peripheral, hil_guard):
    """The player thread sends the pattern's later edges by itself (loose bounds: a loaded machine)."""
    import time

    armband = make_gforce_peripheral(seed=1)  # real monotonic clock
    with GForceVibrotactile(address=armband.address, timeout=0.5) as motor:
        hil_guard.call(motor.play, Pattern("FB#2", (Pulse(0.0, 0.25), Pulse(0.5, 0.25))), limit_s=LIMIT)
        deadline = time.monotonic() + 3.0
        while len(armband.motor_log()) < 4 and time.monotonic() < deadline:
            time.sleep(0.02)
        log = armband.motor_log()
        assert [e.data for e in log] == [b"\x01", b"\x00", b"\x01", b"\x00"]
        offsets = [e.t - log[0].t for e in log]
        assert offsets == pytest.approx([0.0, 0.25, 0.5, 0.75], abs=0.15)
        hil_guard.call(motor.set_intensity, 0.8, limit_s=LIMIT)   # >= on_threshold: on
        hil_guard.call(motor.set_intensity, 0.3, limit_s=LIMIT)   # below: off
        assert [e.data for e in armband.motor_log()[4:]] == [b"\x01", b"\x00"]
        assert motor.health.errors == 0 and motor.health.extra["writes"] == 6


def test_the_fake_started_by_hand_streams_until_ctrl_c():
    import signal
    import subprocess
    import sys
    import time

    proc = subprocess.Popen([sys.executable, "-u", "-m", "hil_fixtures.gforce_peripheral", "--name", "by-hand"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    try:
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if line.startswith("samples="):
                break
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            rc = proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5.0)
            raise AssertionError("the fake did not stop on Ctrl-C")
    assert lines and lines[0].startswith("fake gForcePro at fake://by-hand?seed=1"), lines
    assert any('backend = "gforcepro"' in x for x in lines)
    assert lines[-1].startswith("samples=") and "errors=0" in lines[-1], (lines, proc.stderr.read())
    assert rc == 0


# -- every configuration the vendor's own code sends ----------------------------------------------
@pytest.mark.parametrize("rate, mask, packet, bits", [
    (1000, 0xFF, 128, 8),   # LibEMG bluepy streamer, gForceSDKPython
    (1000, 0xFF, 16, 8),    # the newest lib_gforce default
    (1000, 0xFF, 32, 8),    # LibEMG's Windows streamer
    (100, 0xFF, 48, 12),    # the glove example, 100 Hz 12-bit
    (500, 0xFF, 128, 12),   # 12-bit at 500 Hz
    (1000, 0xFF, 128, 12),  # 12-bit at 1000 Hz (vendor example)
    (1000, 0x0F, 32, 8),    # four channels
    (1000, 0x01, 16, 8),    # one channel
])
def test_every_configuration_the_vendor_sends_streams_byte_exact(armband, clock, hil_guard, rate, mask, packet, bits):
    with emg_for(armband, clock, sample_rate=rate, channel_mask=mask, packet_bytes=packet, resolution=bits) as emg:
        hil_guard.call(emg.start, limit_s=LIMIT)
        chunks = read_samples(hil_guard, emg, 200)
        assert emg.channels == bin(mask).count("1") and chunks[0].data.shape[1] == emg.channels
        check_against_sent(armband, emg, chunks)
        assert armband.emg_config == gp.EmgConfig(rate, mask, packet, bits)
        spp = packet // (emg.channels * (1 if bits == 8 else 2))
        assert armband.packets_sent >= 200 // spp
