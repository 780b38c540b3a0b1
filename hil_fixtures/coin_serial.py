"""Emulator of the coin-motor bracelet (seeds 000/001) on a pseudo-terminal pair.

It speaks :mod:`semgpbd_vibro.coin_protocol` on the master side of ``os.openpty()`` in a
thread; the backend opens the slave side like a USB-serial port. The URL to give the
backend is a symlink (``url``) that stays the same across :meth:`disconnect` /
:meth:`reconnect`, the way ``/dev/serial/by-id/...`` survives unplugging a real bracelet.

What it keeps: :attr:`log`, what the motor did (``MotorEvent`` with clock times), and
:attr:`received`, every command with the fault applied to it. :meth:`intensity_at`
reconstructs the motor's intensity at any time.

Faults (``inject(kind, count=1, skip=0, match=(...), **params)``; by default they apply to
motor commands, ``match=("IDENTIFY",)`` targets the open handshake):

==============  ===================================================================
kind            effect on the matching command
==============  ===================================================================
``disconnect``  the bracelet vanishes on receiving it: pty master closed, no reply,
                motor stopped (``reconnect()`` brings a new pty behind the same url)
``corrupt``     executed; the reply's CRC byte is inverted
``garbage``     executed; ``data`` (default: ``length`` = 7 seeded random bytes, never
                0xA5) is sent before the reply
``delay``       executed; the reply comes ``delay_s`` s late (default 1.0)
``no_reply``    executed; no reply
``truncate``    executed; only the first half of the reply is sent
``nack``        refused with error ``code`` (default 0x06 MOTOR_FAULT); not executed
==============  ===================================================================

By hand: ``python -m hil_fixtures.coin_serial`` prints the path to use as the backend's
``url`` and the motor events as they happen (Ctrl-C stops it).

:class:`CoinDeviceProgram` runs the same tests against the bracelet firmware itself
(``device_side/coin_bracelet``): its host build as a process on a pty, or its ATmega328P image
in simavr. A relay in between applies the faults above, so every fault test runs unchanged.
"""

from __future__ import annotations

import argparse
import os
import random
import select
import subprocess
import threading
import time
import tty
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from semgpbd.clock import Clock
from semgpbd_vibro import coin_protocol as cp

from hil_fixtures.emulator_base import PtyEmulator
from hil_fixtures.faults import FaultPlan
from hil_fixtures.signals import stop_event_on_signals

__all__ = ["MotorEvent", "ReceivedCommand", "CoinBraceletEmulator", "CoinDeviceProgram", "FAULTS",
           "FIRMWARE_DIR", "firmware_command", "main"]

FAULTS = ("disconnect", "corrupt", "garbage", "delay", "no_reply", "truncate", "nack")
_MOTOR_COMMANDS = ("SET_INTENSITY", "PULSE", "PLAY", "STOP")


@dataclass(frozen=True)
class MotorEvent:
    """What the motor did at clock time ``t`` (s).

    ``action``: ``intensity`` (continuous ``level``), ``pulse`` / ``play`` (a new pulse list,
    ``pulses`` relative to ``t``), ``append`` (more pulses for the list started at
    ``list_start``), ``stop``, ``disconnect`` (the link went and the motor with it), or
    ``watchdog`` (firmware only: the host was silent too long, motor off).
    """

    t: float
    action: str
    level: int = 0
    pulses: tuple[cp.WirePulse, ...] = ()
    list_start: float | None = None
    seq: int | None = None


@dataclass(frozen=True)
class ReceivedCommand:
    """A command frame that arrived at clock time ``t`` (s), the fault applied to it (or None)
    and what was answered (``ack``, ``nack:NAME``, ``none``)."""

    t: float
    seq: int
    command: str
    fault: str | None
    reply: str


class CoinBraceletEmulator(PtyEmulator[MotorEvent]):
    """The bracelet on a pty pair, in a thread. Use as a context manager or start()/stop()."""

    title = what = "coin emulator"
    thread_name = "coin-emulator"
    link_prefix, link_name = "semgpbd-coin-", "bracelet"

    def __init__(self, *, model: str = "coin-bracelet-emu", firmware: str = "1.0.0",
                 serial: str = "EMU-0001", clock: Clock | None = None, seed: int = 0,
                 link_path: str | None = None, on_event: Callable[[MotorEvent], None] | None = None) -> None:
        self.identity = cp.IdentifyInfo(cp.PROTOCOL_VERSION, cp.QUEUE_CAPACITY, cp.MAX_PULSES_PER_FRAME,
                                        model, firmware, serial)
        cp.encode_identify_data(self.identity)  # refuse strings the protocol cannot carry, now
        super().__init__(link_path=link_path, clock=clock, faults=FaultPlan(FAULTS, _MOTOR_COMMANDS), on_event=on_event)
        self._rng = random.Random(seed)
        self._decoder = cp.FrameDecoder()
        self._received: list[ReceivedCommand] = []
        self._list_count = 0
        self._list_start: float | None = None

    @property
    def received(self) -> tuple[ReceivedCommand, ...]:
        with self._lock:
            return tuple(self._received)

    def clear_log(self) -> None:
        with self._lock:
            self._log.clear()
            self._received.clear()

    def intensity_at(self, t: float) -> float:
        """The motor's intensity in [0, 1] at clock time ``t`` (s), from :attr:`log`."""
        log = [e for e in self.log if e.t <= t]
        if not log:
            return 0.0
        i = len(log) - 1
        last = log[i]
        if last.action == "intensity":
            return cp.intensity_from_level(last.level)
        if last.action in ("stop", "disconnect", "watchdog"):
            return 0.0
        start = last.list_start if last.list_start is not None else last.t
        pulses: list[cp.WirePulse] = []
        while i >= 0 and log[i].action in ("append", "pulse", "play"):
            pulses = list(log[i].pulses) + pulses
            if log[i].action != "append":
                break
            i -= 1
        tau_ms = (t - start) * 1000.0
        for p in pulses:
            if p.start_ms <= tau_ms < p.start_ms + p.duration_ms:
                return cp.intensity_from_level(p.level)
        return 0.0

    # internals -------------------------------------------------------------------------
    def _event(self, action: str, t: float | None = None, **kw) -> None:
        self._emit(MotorEvent(self.clock.now() if t is None else t, action, **kw))

    def _unplugged(self) -> None:
        self._list_count = 0
        self._event("disconnect")

    def _write(self, data: bytes) -> None:
        while data and self._master is not None:
            try:
                n = os.write(self._master, data)
            except OSError:
                return
            data = data[n:]

    def _handle(self, frame: cp.Frame) -> None:
        name = cp.COMMAND_NAMES.get(frame.type, f"0x{frame.type:02X}")
        t = self.clock.now()
        try:
            cmd = cp.decode_command(frame)
        except cp.CommandError as exc:
            self._record(t, frame.seq, name, None, f"nack:{cp.error_name(exc.code)}")
            self._write(cp.encode_nack(frame.seq, frame.type, exc.code))
            return
        fault = self.faults.take(name)
        kind = fault.kind if fault else None
        if kind == "disconnect":
            self._record(t, frame.seq, name, kind, "none")
            self._unplug()
            return
        if kind == "nack":
            code = int(fault.params.get("code", 0x06))
            self._record(t, frame.seq, name, kind, f"nack:{cp.error_name(code)}")
            self._write(cp.encode_nack(frame.seq, frame.type, code))
            return
        reply = self._execute(cmd)
        answer = "ack" if reply[2] == cp.REPLY_ACK else f"nack:{cp.error_name(reply[5])}"
        self._record(t, frame.seq, name, kind, "none" if kind == "no_reply" else answer)
        if kind == "no_reply":
            return
        if kind == "corrupt":
            reply = reply[:-1] + bytes((reply[-1] ^ 0xFF,))
        elif kind == "garbage":
            junk = fault.params.get("data")
            if junk is None:
                junk = bytes(self._rng.choice([b for b in range(256) if b != cp.SYNC])
                             for _ in range(int(fault.params.get("length", 7))))
            self._write(bytes(junk))
        elif kind == "delay":
            if self._stop.wait(float(fault.params.get("delay_s", 1.0))):
                return
        elif kind == "truncate":
            reply = reply[:max(1, len(reply) // 2)]
        self._write(reply)

    def _record(self, t: float, seq: int, name: str, fault: str | None, reply: str) -> None:
        with self._lock:
            self._received.append(ReceivedCommand(t, seq, name, fault, reply))

    def _execute(self, cmd: cp.Command) -> bytes:
        """Do what the firmware does; returns the reply frame."""
        if isinstance(cmd, cp.Identify):
            return cp.encode_ack(cmd.seq, cp.CMD_IDENTIFY, cp.encode_identify_data(self.identity))
        if isinstance(cmd, cp.SetIntensity):
            self._list_count = 0
            self._event("intensity", level=cmd.level, seq=cmd.seq)
            return cp.encode_ack(cmd.seq, cp.CMD_SET_INTENSITY)
        if isinstance(cmd, cp.PulseCommand):
            self._list_count = 0
            self._event("pulse", pulses=(cp.WirePulse(0, cmd.duration_ms, cmd.level),), seq=cmd.seq)
            return cp.encode_ack(cmd.seq, cp.CMD_PULSE)
        if isinstance(cmd, cp.Stop):
            self._list_count = 0
            self._event("stop", seq=cmd.seq)
            return cp.encode_ack(cmd.seq, cp.CMD_STOP)
        assert isinstance(cmd, cp.Play)
        if cmd.append:
            if self._list_start is None or self._list_count == 0:
                return cp.encode_nack(cmd.seq, cp.CMD_PLAY, 0x04)  # BAD_VALUE: nothing to append to
            if self._list_count + len(cmd.pulses) > self.identity.queue_capacity:
                return cp.encode_nack(cmd.seq, cp.CMD_PLAY, 0x05)  # QUEUE_FULL
            self._list_count += len(cmd.pulses)
            self._event("append", pulses=cmd.pulses, list_start=self._list_start, seq=cmd.seq)
            return cp.encode_ack(cmd.seq, cp.CMD_PLAY)
        if not cmd.pulses:
            self._list_count = 0
            self._event("stop", seq=cmd.seq)
            return cp.encode_ack(cmd.seq, cp.CMD_PLAY)
        self._list_count = len(cmd.pulses)
        self._list_start = self.clock.now()
        self._event("play", t=self._list_start, pulses=cmd.pulses, list_start=self._list_start, seq=cmd.seq)
        return cp.encode_ack(cmd.seq, cp.CMD_PLAY)


#: the bracelet firmware's sources (``make -C`` this directory builds it)
FIRMWARE_DIR = Path(__file__).resolve().parent.parent / "device_side" / "coin_bracelet"


def firmware_command(board: str = "host", *, build: bool = True) -> list[str]:
    """The command that runs the bracelet firmware on a pty: ``board`` ``host`` (the portable
    core as a POSIX process) or ``simavr`` (the ATmega328P image in simavr). With ``build``
    it is (re)built first with ``make`` (incremental: nothing to do when up to date);
    RuntimeError naming the make output when that fails."""
    if board == "host":
        targets, cmd = ["host"], [str(FIRMWARE_DIR / "build" / "host" / "coin_bracelet")]
    elif board == "simavr":
        targets = ["avr", "simavr"]
        cmd = [str(FIRMWARE_DIR / "build" / "sim" / "coin_simavr"),
               str(FIRMWARE_DIR / "build" / "avr" / "coin_bracelet.elf")]
    else:
        raise ValueError(f"board must be 'host' or 'simavr', got {board!r}")
    if build:
        done = subprocess.run(["make", "-s", "-C", str(FIRMWARE_DIR), *targets], capture_output=True,
                              text=True, timeout=300)
        if done.returncode != 0:
            raise RuntimeError(f"building the coin-bracelet firmware ({board}) failed:\n"
                               f"{done.stdout}{done.stderr}")
    return cmd


class CoinDeviceProgram(CoinBraceletEmulator):
    """The bracelet firmware as an external process, behind the emulator's url and faults.

    ``command`` starts a program that opens a pty, prints ``PTY <path>`` on stdout and serves
    the protocol there (:func:`firmware_command`). Every command the backend sends is relayed
    byte for byte to the program and its reply relayed back, with the injected fault applied
    as the emulator applies it (``nack`` and ``disconnect`` are the relay's own: the refused
    command never reaches the firmware; a disconnect ends the program, as unplugging ends a
    bracelet's power, and ``reconnect()`` starts it again).

    With ``trace=True`` (the host build) :attr:`log` is what the firmware reports it did
    (its ``EV`` lines, times on the same monotonic clock) and :attr:`pwm` the level on its
    motor pin over time; without (simavr) only :attr:`received` is kept. ``identity=True``
    passes model/firmware/serial to the program (the host build takes them as options).
    :attr:`device_rx_errors` counts the bad stretches the firmware dropped.
    """

    title = what = "coin device program"
    thread_name = "coin-device-program"

    def __init__(self, command: Sequence[str], *, trace: bool = True, identity: bool = True,
                 watchdog_ms: int | None = None, model: str = "coin-bracelet-emu", firmware: str = "1.0.0",
                 serial: str = "EMU-0001", seed: int = 0, link_path: str | None = None,
                 on_event: Callable[[MotorEvent], None] | None = None, start_timeout: float = 10.0,
                 reply_timeout: float = 1.0) -> None:
        super().__init__(model=model, firmware=firmware, serial=serial, seed=seed, link_path=link_path,
                         on_event=on_event)
        args = list(command)
        if identity:
            args += ["--model", model, "--firmware", firmware, "--serial", serial]
        if watchdog_ms is not None:
            args += ["--watchdog-ms", str(int(watchdog_ms))]
        self.command = tuple(args)
        self.trace = trace
        self.start_timeout = start_timeout
        self.reply_timeout = reply_timeout
        self._proc: subprocess.Popen | None = None
        self._reader: threading.Thread | None = None
        self._dev: int | None = None
        self._dev_decoder = cp.FrameDecoder(max_payload=cp.MAX_REPLY_PAYLOAD)
        self._sent = threading.Condition(self._lock)
        self._tx_seen: list[int] = []
        self._pwm: list[tuple[float, int]] = []
        self._raw = b""
        #: bad stretches of received bytes the firmware reported dropping (RXERR lines)
        self.device_rx_errors = 0
        #: processes started (1 + reconnects)
        self.starts = 0

    @property
    def pwm(self) -> tuple[tuple[float, int], ...]:
        """``(t, level)`` each time the firmware changed its motor pin's PWM level."""
        with self._lock:
            return tuple(self._pwm)

    def pwm_at(self, t: float) -> float:
        """The pin's level at clock time ``t`` (s) as an intensity in [0, 1]."""
        level = 0
        for ti, lv in self.pwm:
            if ti > t:
                break
            level = lv
        return cp.intensity_from_level(level)

    # the process -----------------------------------------------------------------------
    def _start_program(self) -> None:
        proc = subprocess.Popen(self.command, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                                bufsize=1)
        found: dict[str, str] = {}
        ready = threading.Event()
        reader = threading.Thread(target=self._read_trace, args=(proc, found, ready), daemon=True,
                                  name="semgpbd-coin-device-trace")
        reader.start()
        if not ready.wait(self.start_timeout) or "path" not in found:
            self._end(proc)
            reader.join(2.0)
            proc.stdout.close()
            raise RuntimeError(f"{' '.join(self.command)} printed no 'PTY <path>' within "
                               f"{self.start_timeout} s (exit code {proc.returncode})")
        try:
            fd = os.open(found["path"], os.O_RDWR | os.O_NOCTTY)
            tty.setraw(fd)
        except OSError:
            self._end(proc)
            reader.join(2.0)
            proc.stdout.close()
            raise
        self._proc, self._dev, self._reader = proc, fd, reader
        self._dev_decoder.reset()
        self.starts += 1

    @staticmethod
    def _end(proc: subprocess.Popen) -> None:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=2.0)

    def _stop_program(self) -> None:
        if self._dev is not None:
            os.close(self._dev)
            self._dev = None
        proc, self._proc = self._proc, None
        if proc is None:
            return
        self._end(proc)
        if self._reader is not None:  # the program has ended: its stdout reaches EOF
            self._reader.join(2.0)
            self._reader = None
        proc.stdout.close()

    def _read_trace(self, proc: subprocess.Popen, found: dict[str, str], ready: threading.Event) -> None:
        for line in proc.stdout:
            if not ready.is_set():
                if line.startswith("PTY "):
                    found["path"] = line.split(None, 1)[1].strip()
                    ready.set()
                continue  # what a program prints before its port (simavr's loader) is not trace
            try:
                self._trace_line(line.split())
            except (ValueError, KeyError) as exc:  # a trace line we cannot read fails the test
                self.errors.append(RuntimeError(f"unreadable trace line {line!r} from the coin device "
                                                f"program: {exc}"))
        ready.set()  # ended before printing its port: the start fails at once

    def _trace_line(self, w: list[str]) -> None:
        if not w:
            return
        if w[0] == "TX" and len(w) >= 3:
            with self._sent:
                self._tx_seen.append(int(w[2]))
                self._sent.notify_all()
        elif w[0] == "PWM" and len(w) == 3:
            with self._lock:
                self._pwm.append((float(w[1]), int(w[2])))
        elif w[0] == "RXERR":
            self.device_rx_errors += 1
        elif w[0] == "EV" and len(w) >= 3 and self.trace:
            kv = dict(x.split("=", 1) for x in w[3:] if "=" in x)
            pulses = tuple(cp.WirePulse(*(int(v) for v in p.split(":")))
                           for p in kv.get("pulses", "").split(",") if p)
            action, t = w[2], float(w[1])
            start = float(kv["start"]) if action in ("play", "append") and "start" in kv else None
            self._emit(MotorEvent(t, action, level=int(kv.get("level", 0)), pulses=pulses, list_start=start,
                                  seq=int(kv["seq"]) if action not in ("watchdog",) and "seq" in kv else None))

    # hooks -----------------------------------------------------------------------------
    def _open_pty(self) -> None:
        if self._proc is None:
            self._start_program()
        super()._open_pty()

    def _unplugged(self) -> None:
        self._stop_program()  # the bracelet's power goes with its cable
        super()._unplugged()

    def _close_transport(self) -> None:
        super()._close_transport()
        self._stop_program()

    def _handle(self, frame: cp.Frame) -> None:
        self._raw = cp.encode_frame(frame.seq, frame.type, frame.payload)
        try:
            cp.decode_command(frame)
        except cp.CommandError:  # the firmware decides what a bad command gets
            reply = self._execute(None)
            answer = "ack" if reply[2] == cp.REPLY_ACK else f"nack:{cp.error_name(reply[5])}"
            name = cp.COMMAND_NAMES.get(frame.type, f"0x{frame.type:02X}")
            self._record(self.clock.now(), frame.seq, name, None, answer)
            self._write(reply)
            return
        super()._handle(frame)

    def _execute(self, cmd: cp.Command | None) -> bytes:
        """Relay the frame being handled to the firmware; its reply frame (RuntimeError, which
        fails the test, when the firmware does not answer within ``reply_timeout``)."""
        seq = self._raw[1]
        with self._lock:
            self._tx_seen.clear()
        fd = self._dev
        if fd is None:
            raise RuntimeError("the coin device program is not running")
        os.write(fd, self._raw)
        deadline = time.monotonic() + self.reply_timeout
        reply = None
        while reply is None:
            while (f := self._dev_decoder.next_frame()) is not None:
                if f.seq == seq:
                    reply = cp.encode_frame(f.seq, f.type, f.payload)
                    break
            if reply is not None:
                break
            left = deadline - time.monotonic()
            if left <= 0:
                raise RuntimeError(f"the coin device program did not answer seq {seq} "
                                   f"({self._raw.hex(' ')}) within {self.reply_timeout} s")
            if select.select([fd], [], [], left)[0]:
                self._dev_decoder.feed(os.read(fd, 256))
        if self.trace:  # its EV lines come before its TX line: the log is complete when we answer
            with self._sent:
                if not self._sent.wait_for(lambda: seq in self._tx_seen, timeout=max(0.0, deadline - time.monotonic())):
                    raise RuntimeError(f"the coin device program traced no reply to seq {seq}")
        return reply


def main(argv: list[str] | None = None) -> int:
    """Run the emulator until Ctrl-C, printing the port path and each motor event."""
    ap = argparse.ArgumentParser(prog="python -m hil_fixtures.coin_serial",
                                 description="coin-motor bracelet emulator on a pty pair")
    ap.add_argument("--link", help="path of the stable symlink to create (default: a temp dir)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the garbage-byte generator")
    args = ap.parse_args(argv)

    def show(ev: MotorEvent) -> None:
        pulses = " ".join(f"[{p.start_ms}+{p.duration_ms}ms @{p.level}]" for p in ev.pulses)
        print(f"{ev.t:12.3f}  {ev.action:<10} level={ev.level:<3} {pulses}", flush=True)

    stop = stop_event_on_signals()
    emu = CoinBraceletEmulator(link_path=args.link, seed=args.seed, on_event=show)
    with emu:
        print(f"coin bracelet emulator on {emu.pty_path}", flush=True)
        print(f"use url={emu.url}  (e.g. [devices.vibrotactile] backend = \"coin-serial\", "
              f"options.url = \"{emu.url}\"); Ctrl-C to stop", flush=True)
        while emu.running and not stop.wait(0.5):
            pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
