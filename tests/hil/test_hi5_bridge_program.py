"""The Hi5 bridge program (``device_side/hi5_bridge``, C# on Mono) as independent code: its
replies to good and bad lines compared with the Python emulator's, the 1 Hz limit it enforces
itself, the duty cycle and release calls its (simulated) motor gets, and SDK failures.

The program runs on its real monotonic clock here (no relay), except where a test drives it
with ``--external-clock`` to check timing exactly.
"""

from __future__ import annotations

import os
import socket
import subprocess
import time

import pytest

from semgpbd.clock import SimClock
from semgpbd.errors import DeviceFaultError
from semgpbd_vibro import hi5_protocol as hp
from semgpbd_vibro.hi5 import Hi5Vibrotactile

from hil_fixtures.hi5_bridge import Hi5BridgeEmulator, Hi5BridgeProgram, bridge_command, missing_tools
from hil_fixtures.pytest_plugin import _emulators
from hil_fixtures.waiting import wait_for

ID = {"model": "Noitom Hi5 (emulated)", "firmware": "emu-1.0", "serial": "HI5-EMU-0001"}


def _bridge_or_skip() -> list[str]:
    """The bridge program; without Mono the tests that need it are skipped, with the reason,
    unless SEMGPBD_REQUIRE_DEVICE_TOOLS=1 (.ci/run, once every tool is there) makes it a failure."""
    missing = missing_tools()
    if missing:
        if os.environ.get("SEMGPBD_REQUIRE_DEVICE_TOOLS") == "1":
            pytest.fail(f"SEMGPBD_REQUIRE_DEVICE_TOOLS=1 but {missing} is missing")
        pytest.skip(f"the Hi5 bridge program needs {missing} (Debian: mono-mcs mono-runtime)")
    return bridge_command()


@pytest.fixture(scope="module")
def hi5_program() -> list[str]:
    return _bridge_or_skip()


@pytest.fixture
def make_program(request, hi5_program):
    def make(**options):
        return Hi5BridgeProgram(hi5_program, **options)
    yield from _emulators(request, make, "hi5 bridge program")


class Bridge:
    """The program started directly (real clock unless ``--external-clock``)."""

    def __init__(self, cmd: list[str], *args: str) -> None:
        self.proc = subprocess.Popen(cmd + ["--port", "0", *args], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, text=True, bufsize=1)
        first = self.proc.stdout.readline().split()
        assert first[:1] == ["LISTEN"], first
        self.port = int(first[1])
        self.lines: list[list[str]] = []

    def connect(self) -> "Client":
        return Client(self.port)

    def control(self, line: str, ack: str) -> None:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        self.until(lambda w: w[0] == ack)

    def until(self, pred, timeout: float = 5.0) -> list[str]:
        """Read trace lines until one matches ``pred``; it is returned (all are kept)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            w = self.proc.stdout.readline().split()
            if not w:
                continue
            self.lines.append(w)
            if pred(w):
                return w
        raise AssertionError(f"no such trace line within {timeout} s; got {self.lines[-5:]}")

    def sdk(self) -> list[tuple[float, str, int]]:
        return [(float(w[1]), w[2], int(w[3])) for w in self.lines if w[0] == "SDK"]

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(5)
        self.proc.stdin.close()
        self.proc.stdout.close()


class Client:
    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=3.0)
        self.file = self.sock.makefile("rb")

    def ask(self, line: bytes) -> bytes:
        self.sock.sendall(line if line.endswith(b"\n") else line + b"\n")
        return self.file.readline()

    def close(self) -> None:
        self.file.close()
        self.sock.close()


@pytest.fixture
def program(hi5_program):
    b = Bridge(hi5_program, *[a for k, v in ID.items() for a in (f"--{k}", v)])
    yield b
    b.close()


# lines a client (or a broken client) may send; invalid ones first, then motor commands
LINES = [
    b"nonsense", b"[1, 2]", b'"text"', b"{}", b'{"id":true,"cmd":"hello"}', b'{"id":1.0,"cmd":"hello"}',
    b'{"id":-1,"cmd":"hello"}', b'{"id":2147483648,"cmd":"hello"}', b'{"id":99999999999999999999,"cmd":"hello"}',
    b'{"id":3}', b'{"id":4,"cmd":5}', b'{"id":5,"cmd":"dance"}', b'{"id":6,"cmd":"vibrate"}',
    b'{"id":7,"cmd":"vibrate","hand":"middle","ms":100}', b'{"id":8,"cmd":"vibrate","hand":1,"ms":100}',
    b'{"id":9,"cmd":"vibrate","hand":"left"}', b'{"id":10,"cmd":"vibrate","hand":"left","ms":0}',
    b'{"id":11,"cmd":"vibrate","hand":"left","ms":10001}', b'{"id":12,"cmd":"vibrate","hand":"left","ms":100.0}',
    b'{"id":13,"cmd":"vibrate","hand":"left","ms":true}', b'{"id":14,"cmd":"duty","hand":"left"}',
    b'{"id":15,"cmd":"duty","hand":"left","duty":1.5}', b'{"id":16,"cmd":"duty","hand":"left","duty":true}',
    b'{"id":17,"cmd":"duty","hand":"left","duty":0.5,"period_ms":999}',
    b'{"id":18,"cmd":"duty","hand":"left","duty":0.5,"period_ms":1000.0}',
    b'{"id":19,"cmd":"duty","hand":"left","duty":NaN}', b'{"id":20,"cmd":"duty","hand":"left","duty":1e999}',
    b'{"id":21,"cmd":"hello","protocol":"1"}', b'{"id":22,"cmd":"hello","client":7}',
    b'{"id":23,"cmd":"vibrate","hand":"left","ms":100} trailing', b'\xff\xfe{"id":24}',
    b'{"id":25,"cmd":"stop","hand":"left","id":26}',  # duplicate key: the last wins
    b'{"id":27,"cmd":"hello","protocol":1,"client":"caf\\u00e9"}\r',  # CRLF
    b"x" * 1100,  # over-long
    b'{"id":28,"cmd":"vibrate","hand":"left","ms":100}', b'{"id":29,"cmd":"duty","hand":"left","duty":0.5}',
    b'{"id":30,"cmd":"stop","hand":"right"}', b'{"id":31,"cmd":"vibrate","hand":"right","ms":5}',
    b'{"id":32,"cmd":"duty","hand":"right","duty":0,"period_ms":2000}',
]


def _essence(line: bytes) -> tuple:
    """What a client acts on: the message text and the bridge's own name may differ."""
    r = hp.decode_reply(line)
    return r.id, r.ok, r.error, r.code, {k: v for k, v in r.fields.items() if k != "bridge"}


def test_the_program_answers_every_line_like_the_strict_emulator(program, make_emu):
    emu = make_emu(strict=True)
    ours, theirs = Client(emu.port), program.connect()
    try:
        for line in LINES:
            want, got = ours.ask(line), theirs.ask(line)
            assert _essence(got) == _essence(want), f"{line[:60]!r}: program {got!r} != emulator {want!r}"
        assert b'"bridge":"hi5-bridge 1.0"' in theirs.ask(b'{"id":40,"cmd":"hello"}')
        assert theirs.ask(b"\n  \n" + b'{"id":41,"cmd":"hello"}').startswith(b'{"id":41,')  # blank lines: no reply
    finally:
        ours.close()
        theirs.close()


@pytest.fixture
def make_emu(request):
    def make(**options):
        return Hi5BridgeEmulator(**ID, **options)
    yield from _emulators(request, make, "hi5 bridge emulator")


def test_the_program_enforces_1_hz_per_hand_in_real_time(program):
    c = program.connect()
    try:
        t0 = time.monotonic()
        assert hp.decode_reply(c.ask(hp.encode_vibrate(1, "left", 100))).ok
        assert hp.decode_reply(c.ask(hp.encode_vibrate(2, "right", 100))).ok  # the other hand has its own
        r = hp.decode_reply(c.ask(hp.encode_duty(3, "left", 0.5)))
        assert (r.ok, r.error, r.code) == (False, "rate_limited", 5)
        time.sleep(max(0.0, t0 + 1.1 - time.monotonic()))  # the program stamps command 1 a little after t0
        assert hp.decode_reply(c.ask(hp.encode_stop(4, "left"))).ok
        program.until(lambda w: w[:1] == ["SDK"] and w[2:] == ["left", "0"])
        assert [(h, ms) for _, h, ms in program.sdk()] == [("left", 100), ("right", 100), ("left", 0)]
    finally:
        c.close()


def test_a_duty_cycle_calls_the_motor_every_period_until_stopped(hi5_program):
    """On the external clock, so each call's time is exact."""
    b = Bridge(hi5_program, "--external-clock")
    c = b.connect()
    try:
        b.control("time 100", "TIME")
        assert hp.decode_reply(c.ask(hp.encode_duty(1, "right", 0.35, period_ms=2000))).ok  # 700 ms each 2 s
        for t in (101, 102, 103.5, 104, 106.2):
            b.control(f"time {t}", "TIME")
        assert hp.decode_reply(c.ask(hp.encode_stop(2, "right"))).ok
        b.control("time 110", "TIME")
        assert hp.decode_reply(c.ask(b'{"id":3,"cmd":"duty","hand":"right","duty":0.0005,"period_ms":1000}')).ok
        b.control("time 112", "TIME")
        c.close()
        b.until(lambda w: w[0] == "DISCONNECT")
        assert b.sdk() == [(100.0, "right", 700), (102.0, "right", 700), (104.0, "right", 700),
                           (106.2, "right", 700), (106.2, "right", 0), (110.0, "right", 0),
                           (112.0, "right", 0)]  # 106.2: the late tick, then stop; 0.5 ms rounds to 0: off
        released = [w for w in b.lines if w[0] == "RELEASE"]
        assert [(float(w[1]), w[2]) for w in released] == [(112.0, "right")]
    finally:
        b.close()


def test_the_program_stops_the_motors_when_its_client_goes(program):
    c = program.connect()
    c.ask(hp.encode_duty(1, "left", 1.0))
    c.ask(hp.encode_vibrate(2, "right", 5000))
    c.close()
    program.until(lambda w: w[0] == "DISCONNECT")
    calls = program.sdk()
    assert [(h, ms) for _, h, ms in calls] == [("left", 1000), ("right", 5000), ("left", 0), ("right", 0)]
    assert [w[2] for w in program.lines if w[0] == "RELEASE"] == ["left", "right"]
    c2 = program.connect()  # the next client is served, its rate history fresh
    try:
        assert hp.decode_reply(c2.ask(hp.encode_vibrate(3, "left", 10))).ok
    finally:
        c2.close()


def test_sdk_failures_and_unpaired_hands_reach_the_backend_by_name(make_program):
    clock = SimClock(50.0)
    bridge = make_program(clock=clock, hands=("left",))
    with Hi5Vibrotactile(url=bridge.url, hand="left", timeout=1.0, clock=clock) as glove:
        bridge.fail_sdk("left", 1)
        with pytest.raises(DeviceFaultError, match="sdk_error") as info:
            glove.set_intensity(0.5)
        assert "simulated SDK failure" in str(info.value)
        clock.advance(1.0)
        glove.set_intensity(0.5)
        wait_for(lambda: bridge.sdk_calls[-1:] == [(51.0, "left", 500)])
    with pytest.raises(DeviceFaultError, match="no right glove"):
        Hi5Vibrotactile(url=bridge.url, hand="right", timeout=1.0, clock=clock).open()


def test_the_vendor_binding_compiles_against_the_sdk_stub(hi5_program):
    from hil_fixtures.hi5_bridge import BRIDGE_DIR
    done = subprocess.run(["make", "-s", "-C", str(BRIDGE_DIR), "vendor-check"], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    exe = BRIDGE_DIR / "build" / "stub" / "hi5-bridge-sdk-stub.exe"
    run = subprocess.run(["mono", str(exe), "--motor", "nonsense"], capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and "--motor must be sim or sdk" in run.stderr
