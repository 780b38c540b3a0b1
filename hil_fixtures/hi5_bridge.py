"""Emulator of the Hi5 bridge: a loopback TCP server speaking :mod:`semgpbd_vibro.hi5_protocol`.

It binds 127.0.0.1 only (port 0 picks a free one, for tests), serves one client at a time
in a thread, logs every motor command with its clock time and flags those that came sooner
than ``1 / max_rate_hz`` after the previous one on the same hand (``too_fast``; with
``strict=True`` it also refuses them with ``rate_limited``, as a careful bridge would). When a
client goes away it stops the motor and logs a ``release`` event, as the protocol requires.

Faults (``inject(kind, count=1, skip=0, match=(...), **params)``; by default they apply to
the motor commands ``vibrate``/``duty``/``stop``, ``match=("hello",)`` targets the handshake):

==============  ===================================================================
kind            effect on the matching command
==============  ===================================================================
``drop``        the connection is closed on receiving it: no reply, not executed
                (``skip=1`` drops it mid-pattern, at the second command)
``garbage``     executed; the line ``data`` (default ``b"\\x00\\xffnot json\\n"``) is sent
                before the reply, or instead of it with ``replace=True``
``error``       refused: ``"ok":false`` with ``error`` (default ``hand_not_connected``)
                and its ``code``; not executed
``delay``       executed; the reply comes ``delay_s`` s late (default 1.0)
``no_reply``    executed; no reply
==============  ===================================================================

:meth:`drop_connection` closes the current client's connection at once.

By hand: ``python -m hil_fixtures.hi5_bridge --port 7020`` serves until Ctrl-C and prints
each motor command (``!`` marks one faster than 1 Hz).

:class:`Hi5BridgeProgram` runs the same tests against the bridge program itself
(``device_side/hi5_bridge``, C# on Mono, simulated motor): a relay in between applies the
faults above and drives the program's clock from the test's clock.
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from semgpbd.clock import Clock
from semgpbd.errors import ProtocolError
from semgpbd_vibro import hi5_protocol as hp

from hil_fixtures.emulator_base import TcpEmulator
from hil_fixtures.faults import FaultPlan
from hil_fixtures.signals import stop_event_on_signals

__all__ = ["Hi5Event", "Hi5BridgeEmulator", "Hi5BridgeProgram", "FAULTS", "BRIDGE_DIR", "bridge_command",
           "missing_tools", "main"]

FAULTS = ("drop", "garbage", "error", "delay", "no_reply")


@dataclass(frozen=True)
class Hi5Event:
    """A motor command at clock time ``t`` (s): ``cmd`` ``vibrate`` (``ms``), ``duty``
    (``duty``, ``period_ms``), ``stop``, or ``release`` (the client left; motor stopped).

    ``interval_s``: time since the previous motor command on that hand in this connection
    (None for the first); ``too_fast``: it was shorter than the motor's 1 / max_rate_hz.
    """

    t: float
    hand: str
    cmd: str
    ms: int | None = None
    duty: float | None = None
    period_ms: int | None = None
    interval_s: float | None = None
    too_fast: bool = False
    id: int | None = None


class Hi5BridgeEmulator(TcpEmulator[Hi5Event]):
    """The bridge on ``tcp://127.0.0.1:PORT`` in a thread. Context manager or start()/stop()."""

    title = "Hi5 bridge emulator"
    what = "hi5 bridge emulator"
    thread_name = "hi5-bridge-emulator"

    def __init__(self, *, port: int = 0, clock: Clock | None = None, hands: tuple[str, ...] = hp.HANDS,
                 max_rate_hz: float = 1.0, rate_tolerance_s: float = 0.05, strict: bool = False,
                 protocol: int = hp.PROTOCOL_VERSION, model: str = "Noitom Hi5 (emulated)",
                 firmware: str = "emu-1.0", serial: str = "HI5-EMU-0001",
                 on_event: Callable[[Hi5Event], None] | None = None) -> None:
        if not max_rate_hz > 0:
            raise ValueError(f"max_rate_hz must be > 0, got {max_rate_hz!r}")
        super().__init__(port=port, clock=clock, faults=FaultPlan(FAULTS, hp.MOTOR_COMMANDS), on_event=on_event)
        self.hands = tuple(hands)
        self.max_rate_hz = max_rate_hz
        self.rate_tolerance_s = rate_tolerance_s
        self.strict = strict
        self.protocol = protocol
        self.model, self.firmware, self.serial = model, firmware, serial
        self._decoder = hp.LineDecoder()
        self._last_cmd_t: dict[str, float] = {}
        #: lines that were not valid requests
        self.bad_requests = 0
        self.hellos = 0

    # controls --------------------------------------------------------------------------
    def drop_connection(self, timeout: float = 1.0) -> None:
        """Close the current client's connection now; waits up to ``timeout`` s."""
        self._control("drop", timeout, "drop the connection")

    def motor_commands(self) -> list[Hi5Event]:
        """The logged vibrate/duty/stop commands (``release`` events left out)."""
        return [e for e in self.log if e.cmd in hp.MOTOR_COMMANDS]

    @property
    def rate_violations(self) -> int:
        return sum(1 for e in self.log if e.too_fast)

    # internals -------------------------------------------------------------------------
    def _reset_connection(self, *, had_client: bool) -> None:
        # the bridge releases the hands' motors when its client goes (not when it is stopped)
        if had_client and not self._stop.is_set():
            for hand in sorted(self._last_cmd_t):
                self._emit(Hi5Event(self.clock.now(), hand, "release"))
        self._last_cmd_t.clear()
        self._decoder.reset()

    def _serve(self, ready: list) -> None:
        data = self._client_data(ready, 4096)
        if not data:
            return
        self._decoder.feed(data)
        while self._conn is not None and not self._stop.is_set():
            try:
                line = self._decoder.next_line()
            except ProtocolError as exc:
                self.bad_requests += 1
                self._send_bytes(hp.encode_error(None, "bad_request", str(exc)[:200]))
                continue
            if line is None:
                break
            self._handle(line)

    def _handle(self, line: bytes) -> None:
        try:
            req = hp.decode_request(line)
        except hp.BadRequest as exc:
            self.bad_requests += 1
            self._send_bytes(hp.encode_error(exc.req_id, exc.error, str(exc)[:200]))
            return
        fault = self.faults.take(req.cmd)
        kind = fault.kind if fault else None
        if kind == "drop":
            self._close_conn()
            return
        if kind == "error":
            error = str(fault.params.get("error", "hand_not_connected"))
            code = fault.params.get("code", hp.ERROR_CODES.get(error, 99))
            self._send_bytes(hp.encode_error(req.id, error, str(fault.params.get("message", "injected fault")), code))
            return
        reply = self._execute(req)
        if kind == "no_reply":
            return
        if kind == "garbage":
            self._send_bytes(bytes(fault.params.get("data", b"\x00\xffnot json\n")))
            if fault.params.get("replace", False):
                return
        elif kind == "delay":
            if self._stop.wait(float(fault.params.get("delay_s", 1.0))):
                return
        self._send_bytes(reply)

    def _execute(self, req: hp.Request) -> bytes:
        """Do what the bridge does; returns the reply line."""
        if req.cmd == "hello":
            self.hellos += 1
            return hp.encode_reply(req.id, protocol=self.protocol, bridge="hi5-bridge-emu 1.0", model=self.model,
                                   firmware=self.firmware, serial=self.serial, hands=list(self.hands),
                                   max_rate_hz=self.max_rate_hz)
        assert req.hand is not None
        if req.hand not in self.hands:
            return hp.encode_error(req.id, "hand_not_connected", f"no {req.hand} glove is paired")
        t = self.clock.now()
        last = self._last_cmd_t.get(req.hand)
        interval = None if last is None else t - last
        too_fast = interval is not None and interval < 1.0 / self.max_rate_hz - self.rate_tolerance_s
        if too_fast and self.strict:
            return hp.encode_error(req.id, "rate_limited", f"{req.cmd} came {interval:.3f} s after the "
                                   f"previous command; the motor takes one per {1 / self.max_rate_hz:g} s")
        self._last_cmd_t[req.hand] = t
        self._emit(Hi5Event(t, req.hand, req.cmd, ms=req.ms, duty=req.duty, period_ms=req.period_ms,
                             interval_s=interval, too_fast=too_fast, id=req.id))
        return hp.encode_reply(req.id)


#: the bridge program's sources (``make -C`` this directory builds it)
BRIDGE_DIR = Path(__file__).resolve().parent.parent / "device_side" / "hi5_bridge"


def missing_tools() -> str | None:
    """What the bridge program needs and this machine lacks (None: nothing): ``mcs`` (Debian
    mono-mcs) to build it, ``mono`` (mono-runtime) to run it, ``make``."""
    import shutil
    missing = [t for t in ("make", "mcs", "mono") if shutil.which(t) is None]
    return ", ".join(missing) or None


def bridge_command(*, build: bool = True) -> list[str]:
    """The command that runs the Hi5 bridge program with its simulated motor (``mono
    build/hi5-bridge.exe``), (re)built first with ``make`` when ``build``; RuntimeError with
    the make output when that fails."""
    if build:
        done = subprocess.run(["make", "-s", "-C", str(BRIDGE_DIR)], capture_output=True, text=True, timeout=300)
        if done.returncode != 0:
            raise RuntimeError(f"building the Hi5 bridge failed (needs mcs, Debian mono-mcs):\n"
                               f"{done.stdout}{done.stderr}")
    return ["mono", str(BRIDGE_DIR / "build" / "hi5-bridge.exe")]


class Hi5BridgeProgram(Hi5BridgeEmulator):
    """The bridge program as an external process, behind the emulator's url and faults.

    ``command`` starts the program (:func:`bridge_command`); it is run with its simulated
    motor, ``--external-clock`` (each request is preceded by ``time <clock.now()>`` on its
    stdin, so it shares the test's clock, simulated or not), and the hands, rate, identity
    and protocol options given here. Every request line is relayed verbatim to it over TCP and
    its reply relayed back, with the injected fault applied as the emulator applies it
    (``drop``, ``error`` are the relay's own: the request never reaches the program).

    The program always enforces the rate limit (it is ``strict``). :attr:`log` holds the
    motor commands it accepted, as the emulator logs them; :attr:`sdk_calls` what its
    simulated motor was called with: ``(t, hand, ms)``.
    """

    title = what = "hi5 bridge program"
    thread_name = "hi5-bridge-program"

    def __init__(self, command: Sequence[str], *, port: int = 0, clock: Clock | None = None,
                 hands: tuple[str, ...] = hp.HANDS, max_rate_hz: float = 1.0, rate_tolerance_s: float = 0.05,
                 strict: bool = True, protocol: int = hp.PROTOCOL_VERSION, model: str = "Noitom Hi5 (emulated)",
                 firmware: str = "emu-1.0", serial: str = "HI5-EMU-0001",
                 on_event: Callable[[Hi5Event], None] | None = None, start_timeout: float = 30.0,
                 reply_timeout: float = 2.0) -> None:
        super().__init__(port=port, clock=clock, hands=hands, max_rate_hz=max_rate_hz,
                         rate_tolerance_s=rate_tolerance_s, strict=True, protocol=protocol, model=model,
                         firmware=firmware, serial=serial, on_event=on_event)
        self.command = tuple(command) + (
            "--port", "0", "--external-clock", "--hands", ",".join(hands), "--max-rate-hz", repr(float(max_rate_hz)),
            "--rate-tolerance-ms", repr(rate_tolerance_s * 1000.0), "--model", model, "--firmware", firmware,
            "--serial", serial, "--protocol", str(protocol))
        self.start_timeout = start_timeout
        self.reply_timeout = reply_timeout
        self._proc: subprocess.Popen | None = None
        self._reader: threading.Thread | None = None
        self._bridge_port: int | None = None
        self._up: socket.socket | None = None
        self._up_decoder = hp.LineDecoder()
        self._trace = threading.Condition()
        self._counts = {"TIME": 0, "DISCONNECT": 0, "FAIL": 0}
        self._sdk: list[tuple[float, str, int]] = []
        self._line = b""

    @property
    def sdk_calls(self) -> list[tuple[float, str, int]]:
        with self._trace:
            return list(self._sdk)

    def fail_sdk(self, hand: str, count: int = 1, timeout: float = 2.0) -> None:
        """Make the simulated motor's next ``count`` calls for ``hand`` fail (sdk_error)."""
        self._tell(f"fail {hand} {int(count)}", "FAIL", timeout)

    # the process -----------------------------------------------------------------------
    def _open_transport(self) -> None:
        proc = subprocess.Popen(self.command, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                stderr=subprocess.DEVNULL, text=True, bufsize=1)
        self._proc = proc
        self._reader = threading.Thread(target=self._read_trace, args=(proc,), daemon=True,
                                        name="semgpbd-hi5-bridge-trace")
        self._reader.start()
        with self._trace:
            if not self._trace.wait_for(lambda: self._bridge_port is not None or proc.poll() is not None,
                                        self.start_timeout) or self._bridge_port is None:
                self._end_program()
                raise RuntimeError(f"{' '.join(self.command)} printed no 'LISTEN <port>' within "
                                   f"{self.start_timeout} s (exit code {proc.returncode})")
        super()._open_transport()

    def _close_transport(self) -> None:
        super()._close_transport()
        self._end_program()

    def _end_program(self) -> None:
        proc, self._proc = self._proc, None
        if proc is None:
            return
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=3.0)
        if self._reader is not None:
            self._reader.join(2.0)
            self._reader = None
        for f in (proc.stdin, proc.stdout):
            try:
                f.close()
            except OSError:
                pass

    def _read_trace(self, proc: subprocess.Popen) -> None:
        for line in proc.stdout:
            w = line.split()
            if not w:
                continue
            with self._trace:
                if w[0] == "LISTEN" and len(w) == 2:
                    self._bridge_port = int(w[1])
                elif w[0] == "SDK" and len(w) == 4:
                    self._sdk.append((float(w[1]), w[2], int(w[3])))
                elif w[0] in self._counts:
                    self._counts[w[0]] += 1
                self._trace.notify_all()
        with self._trace:
            self._trace.notify_all()

    def _tell(self, line: str, ack: str, timeout: float) -> None:
        proc = self._proc
        if proc is None or proc.poll() is not None:
            raise RuntimeError("the hi5 bridge program is not running")
        with self._trace:
            n = self._counts[ack]
            proc.stdin.write(line + "\n")
            proc.stdin.flush()
            if not self._trace.wait_for(lambda: self._counts[ack] > n, timeout):
                raise RuntimeError(f"the hi5 bridge program did not acknowledge {line!r} within {timeout} s")

    # relay -----------------------------------------------------------------------------
    def _forward(self, line: bytes) -> bytes:
        """Send one request line to the program (its clock set to ours first); its reply line."""
        self._tell(f"time {self.clock.now()!r}", "TIME", self.reply_timeout)
        if self._up is None:
            self._up = socket.create_connection(("127.0.0.1", self._bridge_port), timeout=self.reply_timeout)
            self._up.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._up_decoder.reset()
        self._up.sendall(line + b"\n")
        deadline = time.monotonic() + self.reply_timeout
        while (reply := self._up_decoder.next_line()) is None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise RuntimeError(f"the hi5 bridge program did not answer {line[:80]!r} within {self.reply_timeout} s")
            self._up.settimeout(left)
            try:
                data = self._up.recv(4096)
            except socket.timeout:
                continue
            if not data:
                raise RuntimeError("the hi5 bridge program closed the connection")
            self._up_decoder.feed(data)
        return reply + b"\n"

    def _reset_connection(self, *, had_client: bool) -> None:
        up, self._up = self._up, None
        if up is not None:
            with self._trace:
                n = self._counts["DISCONNECT"]
            up.close()
            if not self._stop.is_set():  # the program releases the motors when its client goes
                with self._trace:
                    if not self._trace.wait_for(lambda: self._counts["DISCONNECT"] > n, self.reply_timeout):
                        self.errors.append(RuntimeError("the hi5 bridge program did not notice its client leave"))
        super()._reset_connection(had_client=had_client)

    def _handle(self, line: bytes) -> None:
        self._line = line
        try:
            hp.decode_request(line)
        except hp.BadRequest:  # the program decides what a bad line gets
            self.bad_requests += 1
            self._send_bytes(self._forward(line))
            return
        super()._handle(line)

    def _execute(self, req: hp.Request) -> bytes:
        reply = self._forward(self._line)
        if req.cmd == "hello":
            self.hellos += 1
            return reply
        if hp.decode_reply(reply).ok:  # the program did it: log it as the emulator does
            t = self.clock.now()
            last = self._last_cmd_t.get(req.hand)
            interval = None if last is None else t - last
            too_fast = interval is not None and interval < 1.0 / self.max_rate_hz - self.rate_tolerance_s
            self._last_cmd_t[req.hand] = t
            self._emit(Hi5Event(t, req.hand, req.cmd, ms=req.ms, duty=req.duty, period_ms=req.period_ms,
                                 interval_s=interval, too_fast=too_fast, id=req.id))
        return reply


def main(argv: list[str] | None = None) -> int:
    """Serve on 127.0.0.1 until Ctrl-C, printing each motor command."""
    ap = argparse.ArgumentParser(prog="python -m hil_fixtures.hi5_bridge",
                                 description="Hi5 bridge emulator (JSON lines over TCP, loopback only)")
    ap.add_argument("--port", type=int, default=hp.DEFAULT_PORT, help="TCP port (default 7020; 0 = any free)")
    ap.add_argument("--strict", action="store_true", help="refuse motor commands faster than 1 Hz")
    args = ap.parse_args(argv)

    def show(ev: Hi5Event) -> None:
        what = {"vibrate": f"ms={ev.ms}", "duty": f"duty={ev.duty} period={ev.period_ms}ms"}.get(ev.cmd, "")
        gap = "" if ev.interval_s is None else f"  (+{ev.interval_s:.3f} s)"
        print(f"{ev.t:12.3f} {'!' if ev.too_fast else ' '} {ev.hand:<5} {ev.cmd:<8} {what}{gap}", flush=True)

    stop = stop_event_on_signals()
    with Hi5BridgeEmulator(port=args.port, strict=args.strict, on_event=show) as emu:
        print(f"Hi5 bridge emulator on {emu.url}; use url=\"{emu.url}\" (Ctrl-C to stop)", flush=True)
        while emu.running and not stop.wait(0.5):
            pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
