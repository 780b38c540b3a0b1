"""The coin-bracelet firmware (``device_side/coin_bracelet``) as independent code: byte-exact
replies compared with the Python emulator's, the motor pin's timing, the host-silence watchdog
and the driver-fault input, on its host build; and the backend against the ATmega328P image
running in simavr.

The simavr tests need avr-gcc, avr-libc and simavr (Debian: gcc-avr avr-libc simavr
libsimavr-dev; ``.ci/run`` installs them). Without them they are skipped with the reason,
unless ``SEMGPBD_REQUIRE_DEVICE_TOOLS=1`` (set by ``.ci/run`` once every tool is there),
which turns the missing toolchain into a failure.
"""

from __future__ import annotations

import os
import select
import shutil
import signal
import subprocess
import time
import tty

import pytest

from semgpbd.drivers.vibrotactile import Pattern, Pulse
from semgpbd.errors import DeviceFaultError, ProtocolError
from semgpbd_vibro import coin_protocol as cp
from semgpbd_vibro.coin_serial import CoinSerialVibrotactile

from hil_fixtures.coin_serial import CoinBraceletEmulator, CoinDeviceProgram, firmware_command
from hil_fixtures.pytest_plugin import _emulators
from hil_fixtures.waiting import wait_for

ID = {"model": "coin-bracelet-emu", "firmware": "1.0.0", "serial": "EMU-0001"}
FB2 = Pattern("FB#2", (Pulse(0.0, 0.25), Pulse(0.5, 0.25)))
TOL = 0.05  # s: the pin's edges against the pattern (the host build wakes by poll(): a loaded 2-core CI machine)


@pytest.fixture(scope="module")
def firmware_host() -> list[str]:
    return firmware_command("host")


@pytest.fixture
def make_device(request, firmware_host):
    def make(**options):
        return CoinDeviceProgram(firmware_host, **options)
    yield from _emulators(request, make, "coin device program")


class RawPort:
    """A raw pty end: write bytes, collect what comes back within a time."""

    def __init__(self, path: str) -> None:
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(self.fd)

    def exchange(self, data: bytes, wait_s: float = 0.3, quiet_s: float = 0.03, expect: int | None = None) -> bytes:
        """Send ``data``; what comes back until ``quiet_s`` passes without a byte once something
        came, or ``expect`` bytes came (and ``quiet_s`` more without one), or ``wait_s`` in all."""
        os.write(self.fd, data)
        out = b""
        deadline = time.monotonic() + wait_s
        while (left := deadline - time.monotonic()) > 0:
            enough = out and (expect is None or len(out) >= expect)
            if select.select([self.fd], [], [], min(left, quiet_s) if enough else left)[0]:
                out += os.read(self.fd, 4096)
            elif enough:
                break
        return out

    def close(self) -> None:
        os.close(self.fd)


def start_program(cmd: list[str]) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    for line in proc.stdout:
        if line.startswith("PTY "):
            return proc, line.split()[1]
    proc.wait(5)
    raise AssertionError(f"{cmd} printed no PTY line (exit {proc.returncode})")


def end_program(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)
        raise AssertionError(f"{proc.args[0]} did not end on SIGTERM within 5 s") from None
    finally:
        proc.stdout.close()


def play_frame(seq: int, flags: int, pulses: list[tuple[int, int, int]]) -> bytes:
    import struct
    payload = bytes((flags, len(pulses))) + b"".join(struct.pack("<HHB", *p) for p in pulses)
    return cp.encode_frame(seq, cp.CMD_PLAY, payload)


# byte sequences a host (or a broken host) may send; each is answered byte for byte alike
EXCHANGES = {
    "identify": cp.encode_identify(4),
    "set_intensity vector": bytes.fromhex("a5 01 01 01 80 e1"),
    "pulse vector": bytes.fromhex("a5020203fffa0011"),
    "stop vector": bytes.fromhex("a5030400e9"),
    "play vector": bytes.fromhex("a505030c00020000fa00fff401fa00ff38"),
    "play nothing = stop": play_frame(6, 0, []),
    "unknown command": cp.encode_frame(7, 0x42),
    "set_intensity too long": cp.encode_frame(8, cp.CMD_SET_INTENSITY, b"\x01\x02"),
    "stop with payload": cp.encode_frame(9, cp.CMD_STOP, b"\x00"),
    "identify with payload": cp.encode_frame(10, cp.CMD_IDENTIFY, b"\x00"),
    "play flags": play_frame(11, 0x02, [(0, 10, 1)]),
    "play 17 pulses": cp.encode_frame(12, cp.CMD_PLAY, bytes((0, 17))),
    "play short": cp.encode_frame(13, cp.CMD_PLAY, b"\x00"),
    "play count/length mismatch": cp.encode_frame(14, cp.CMD_PLAY, bytes((0, 2)) + bytes(5)),
    "play overlapping": play_frame(15, 0, [(0, 100, 9), (50, 100, 9)]),
    "append after pulse": cp.encode_pulse(16, 200, 50) + play_frame(17, 1, [(100, 10, 1)]),
    "append after stop": cp.encode_stop(18) + play_frame(19, 1, [(100, 10, 1)]),
    "64 pulses then a 65th": b"".join(play_frame(20 + k, 1 if k else 0,
                                                 [((16 * k + i) * 20, 10, 100 + i) for i in range(16)])
                                      for k in range(4)) + play_frame(24, 1, [(5000, 10, 1)]),
    "garbage, false sync, good frame": b"\x00\x13\x37\xa5" + cp.encode_set_intensity(25, 9),
    "bad crc then good": bytes.fromhex("a5030400ea") + cp.encode_stop(26),
    "cut-short frame then good": bytes.fromhex("a5070101") + cp.encode_set_intensity(27, 1),
    "len 255": cp.encode_frame(28, cp.CMD_SET_INTENSITY, bytes(255)),
}


def test_the_firmware_answers_every_exchange_byte_for_byte_like_the_emulator(make_coin_emulator_raw,
                                                                            firmware_host):
    emu = make_coin_emulator_raw(**ID)
    proc, path = start_program(firmware_host + ["--quiet"] + [a for k, v in ID.items() for a in (f"--{k}", v)])
    ours, theirs = RawPort(emu.url), RawPort(path)
    try:
        for name, data in EXCHANGES.items():
            want, got = ours.exchange(data), theirs.exchange(data)
            assert want, f"{name}: the emulator answered nothing (the comparison would be empty)"
            assert got == want, f"{name}: firmware {got.hex(' ')} != emulator {want.hex(' ')}"
    finally:
        ours.close()
        theirs.close()
        end_program(proc)


@pytest.fixture
def make_coin_emulator_raw(request):
    yield from _emulators(request, CoinBraceletEmulator, "coin bracelet emulator")


def test_out_of_order_append_is_refused_by_the_firmware(firmware_host):
    """Stricter than the emulator: the protocol says one list's pulses are sorted; the
    firmware checks that across APPEND frames too (its scheduler relies on it)."""
    proc, path = start_program(firmware_host + ["--quiet"])
    port = RawPort(path)
    try:
        assert port.exchange(play_frame(1, 0, [(500, 100, 9)])) == cp.encode_ack(1, cp.CMD_PLAY)
        assert port.exchange(play_frame(2, 1, [(100, 10, 9)])) == cp.encode_nack(2, cp.CMD_PLAY, 0x04)
        assert port.exchange(play_frame(3, 1, [(600, 10, 9)])) == cp.encode_ack(3, cp.CMD_PLAY)
    finally:
        port.close()
        end_program(proc)


def edges(pwm, t0: float) -> list[tuple[float, int]]:
    return [(round(t - t0, 3), lv) for t, lv in pwm if t >= t0]  # PWM and EV share the firmware's ms


def test_the_motor_pin_follows_the_pattern(make_device):
    dev = make_device(**ID)
    with CoinSerialVibrotactile(url=dev.url, timeout=0.5) as motor:
        motor.play(FB2)
        start = dev.log[-1].t
        time.sleep(0.9)
        motor.set_intensity(0.5)
        t_on = dev.log[-1].t
    got = edges(dev.pwm, start)
    assert [lv for _, lv in got] == [255, 0, 255, 0, 128, 0], got
    for (t, _), want in zip(got, (0.0, 0.25, 0.5, 0.75)):
        assert abs(t - want) <= TOL, f"edge at {t:.3f} s, pattern says {want} s: {got}"
    assert abs(got[4][0] - (t_on - start)) <= TOL
    # the firmware's own report of what it did agrees with its pin
    for t in (start + 0.1, start + 0.3, start + 0.6, start + 0.8, t_on + 0.01):
        assert dev.intensity_at(t) == dev.pwm_at(t), t


def test_the_watchdog_stops_the_motor_when_the_host_goes_silent(make_device):
    dev = make_device(watchdog_ms=300, **ID)
    with CoinSerialVibrotactile(url=dev.url, timeout=0.5, keepalive_s=0) as motor:  # no keep-alive
        motor.set_intensity(0.5)
        t_on = dev.log[-1].t
        for _ in range(6):  # IDENTIFY every 0.1 s keeps it fed, without touching the motor
            time.sleep(0.1)
            motor.identify()
        assert dev.pwm_at(time.monotonic()) == 128 / 255 and dev.log[-1].action == "intensity"
        time.sleep(0.5)  # silence
        assert dev.log[-1].action == "watchdog"
        cut = dev.log[-1].t
        fed = dev.received[-1].t  # the last IDENTIFY reached the firmware just after this
        assert dev.received[-1].command == "IDENTIFY" and fed - t_on >= 0.6 - TOL
        assert 0.3 - TOL <= cut - fed <= 0.3 + TOL
        assert dev.pwm_at(cut + 0.01) == 0.0
        motor.set_intensity(0.2)  # a new command works as before
        assert dev.log[-1].action == "intensity"


def test_a_steady_intensity_is_kept_alive_past_the_watchdog_by_the_backend(make_device):
    """A level held steady for longer than the watchdog stays on: the backend feeds the
    watchdog with IDENTIFY every keepalive_s while a continuous level is on, and stops once
    the level is 0 (then the firmware is left alone)."""
    dev = make_device(watchdog_ms=300, **ID)
    with CoinSerialVibrotactile(url=dev.url, timeout=0.5, keepalive_s=0.1) as motor:
        motor.set_intensity(0.5)
        time.sleep(1.2)  # four watchdog periods
        assert dev.pwm_at(time.monotonic()) == 128 / 255 and dev.log[-1].action == "intensity"
        fed = [r for r in dev.received if r.command == "IDENTIFY"]
        assert len(fed) >= 5  # open's IDENTIFY and the keep-alives
        motor.off()
        n = len([r for r in dev.received if r.command == "IDENTIFY"])
        time.sleep(0.5)
        assert len([r for r in dev.received if r.command == "IDENTIFY"]) <= n + 1  # it stopped


def test_a_driver_fault_stops_the_motor_and_refuses_motor_commands(make_device):
    dev = make_device(**ID)
    with CoinSerialVibrotactile(url=dev.url, timeout=0.5) as motor:
        motor.set_intensity(1.0)
        dev._proc.send_signal(signal.SIGUSR1)  # the host board's simulated MOTOR_FAULT input
        time.sleep(0.1)
        assert dev.pwm_at(time.monotonic()) == 0.0
        with pytest.raises(DeviceFaultError, match="MOTOR_FAULT"):
            motor.play(FB2)
        motor.off()  # switching off is never refused
        dev._proc.send_signal(signal.SIGUSR1)
        time.sleep(0.05)
        motor.play(FB2)
    assert [r.reply for r in dev.received][-4:] == ["nack:MOTOR_FAULT", "ack", "ack", "ack"]


# -- the ATmega328P image in simavr ------------------------------------------------------------
def _avr_tools() -> str | None:
    missing = [t for t in ("avr-gcc", "make") if shutil.which(t) is None]
    if not os.path.exists("/usr/include/simavr/parts/uart_pty.h"):
        missing.append("libsimavr-dev (uart_pty.h)")
    if not os.path.exists("/usr/lib/avr/include/avr/io.h"):
        missing.append("avr-libc")
    return ", ".join(missing) or None


@pytest.fixture(scope="module")
def firmware_simavr() -> list[str]:
    missing = _avr_tools()
    if missing:
        if os.environ.get("SEMGPBD_REQUIRE_DEVICE_TOOLS") == "1":
            pytest.fail(f"SEMGPBD_REQUIRE_DEVICE_TOOLS=1 but {missing} is missing")
        pytest.skip(f"AVR toolchain/simavr not installed: {missing} (Debian: gcc-avr avr-libc simavr libsimavr-dev)")
    return firmware_command("simavr")


def test_the_backend_drives_the_atmega328p_image_in_simavr(request, firmware_simavr):
    def make(**options):
        return CoinDeviceProgram(firmware_simavr, trace=False, identity=False, reply_timeout=2.0, **options)
    factory = _emulators(request, make, "coin firmware in simavr")
    mk = next(factory)
    try:
        dev = mk()
        with CoinSerialVibrotactile(url=dev.url, timeout=1.0) as motor:
            assert (motor.info.model, motor.info.serial) == ("coin-bracelet-328p", "CB-0001")
            assert motor.info.extra["queue_capacity"] == 64
            motor.set_intensity(0.5)
            motor.play(FB2)
            motor.play(Pattern("many", tuple(Pulse(i * 0.1, 0.05, 0.5) for i in range(40))))  # 3 frames
            dev.inject("corrupt")
            with pytest.raises(ProtocolError, match="CRC"):
                motor.off()
            dev.inject("nack", code=0x07)
            with pytest.raises(DeviceFaultError, match="LOW_BATTERY"):
                motor.play(FB2)
            motor.off()
        assert [r.command for r in dev.received] == ["IDENTIFY", "SET_INTENSITY", "PLAY", "PLAY", "PLAY", "PLAY",
                                                     "SET_INTENSITY", "PLAY", "SET_INTENSITY", "STOP"]
        assert all(r.reply == "ack" for r in dev.received if r.fault != "nack")
    finally:
        next(factory, None)


def test_the_atmega328p_image_answers_like_the_emulator(make_coin_emulator_raw, firmware_simavr):
    """The same exchanges against the emulated MCU (its UART at 115200 baud): every reply
    byte for byte the emulator's, IDENTIFY aside (the image reports its own model/serial)."""
    emu = make_coin_emulator_raw(**ID)
    proc, path = start_program(firmware_simavr)
    ours, theirs = RawPort(emu.url), RawPort(path)
    try:
        for name, data in EXCHANGES.items():
            if name == "identify":
                continue
            want = ours.exchange(data)
            got = theirs.exchange(data, wait_s=2.0, expect=len(want))
            assert want and got == want, f"{name}: simavr {got.hex(' ')} != emulator {want.hex(' ')}"
    finally:
        ours.close()
        theirs.close()
        end_program(proc)


def test_the_atmega328p_image_times_the_pattern_on_its_own_clock(request, firmware_simavr):
    """The motor compare register of the emulated MCU, in simulated time (CPU cycles): FB#2's
    edges within a millisecond of 0, 250, 500, 750 ms (Timer0 millis + the scheduler on the
    real image), then a continuous level."""
    def make(**options):
        return CoinDeviceProgram(firmware_simavr, trace=False, identity=False, reply_timeout=2.0, **options)
    factory = _emulators(request, make, "coin firmware in simavr")
    mk = next(factory)
    try:
        dev = mk()
        with CoinSerialVibrotactile(url=dev.url, timeout=2.0) as motor:
            motor.play(FB2)
            # the emulated MCU may run slower than real time on a loaded machine (simavr
            # emulates every cycle; here it got ~15 % of a core): wait for its clock, not ours
            wait_for(lambda: len([lv for _, lv in dev.pwm if lv == 0]) >= 3, timeout=30.0)
            motor.set_intensity(0.5)
            wait_for(lambda: dev.pwm[-1][1] == 128, timeout=10.0)
        wait_for(lambda: dev.pwm[-1][1] == 0, timeout=10.0)  # closing stops the motor
        pwm = [(t, lv) for t, lv in dev.pwm if lv or t > 0.0][-6:]  # drop the reset's level 0
        assert [lv for _, lv in pwm] == [255, 0, 255, 0, 128, 0], pwm
        t0 = pwm[0][0]
        for (t, _), want in zip(pwm, (0.0, 0.25, 0.5, 0.75)):
            assert abs((t - t0) - want) <= 0.0015, f"edge at {t - t0:.4f} s of simulated time, want {want}: {pwm}"
    finally:
        next(factory, None)
