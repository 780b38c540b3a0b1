"""Emulator of a chain of Dynamixel RX-24F servos (Protocol 1.0) on a pseudo-terminal pair.

It speaks :mod:`semgpbd_dynamixel.protocol1` (docs/protocols/dynamixel.md) on the master side of
``os.openpty()`` in a thread; the backend opens the slave side like a USB2Dynamixel / U2D2
adapter. :attr:`url` is a symlink that stays the same across :meth:`disconnect` /
:meth:`reconnect`.

Every servo keeps the RX-24F control table in memory (:data:`protocol1.RX24F_TABLE`,
EEPROM and RAM, power-on defaults) and answers like the firmware: PING, READ, WRITE,
REG_WRITE / ACTION, SYNC_WRITE (no status), status return level (address 16: 0 → only
PING answered, 1 → PING and READ, 2 → all) and return delay (address 5, × 2 µs, served as
a real delay before the status). Writing a read-only address or a value out of the item's
range sets the "out of range" bit and writes nothing; a goal position outside the CW/CCW
angle limits sets "angle limit"; an unknown instruction "instruction"; an instruction with
a bad checksum gets a status with the "checksum" bit. A partial packet followed by more than
``rx_gap_s`` (50 ms [verify]) of silence is dropped, as UART firmware gives up on a packet
cut short (otherwise a bogus length byte would swallow the next instructions).
Baud rate: each servo hears the host only at its own rate (register 4, 2 Mbps / (v + 1),
1 Mbps by default) within 3 %; the emulator reads the rate the host set on the pty (the
pair shares one termios), so a host at 57600 bit/s gets no status at all from 1 Mbps
servos, as on a real chain (``baud_mismatches`` counts what went unheard). A rate termios
has no constant for (a custom divisor) is taken as matching.

Physics (advanced to the clock each time a packet arrives): with torque enabled, the
present position follows the goal as a first-order lag (time constant ``tau_s``, default
20 ms) whose speed is capped at the moving speed (0 = the no-load maximum, 1023 units ≈
114 rpm [verify]); :meth:`block` puts an obstacle at a position the servo cannot pass.
Present load is the RX compliance model (docs/protocols/dynamixel.md, e-manual compliance figure
[verify]): 0 inside the compliance margin, rising linearly to the torque limit at the
compliance slope — seed 002 eq. 6's τ = K_m (θ_ref − θ) — with bit 10 set for CW (goal
below the present position, pushing towards lower positions). Present speed is the current rate, in the same sign form.

Faults (``inject(kind, count=1, skip=0, match=(...), **params)``); ``match`` names
instructions (``"PING"``, ``"READ"``, ``"WRITE"``, ``"REG_WRITE"``, ``"ACTION"``,
``"SYNC_WRITE"``; default: all) or one servo's (``"READ@3"``: READ to id 3):

==============  ===================================================================
kind            effect on the matching instruction
==============  ===================================================================
``error``       executed; the status carries error ``bits`` (default 0x20 overload)
``no_reply``    executed; no status
``corrupt``     executed; the status's checksum byte is inverted
``garbage``     executed; ``data`` (default ``length`` = 5 seeded bytes, never 0xFF) is
                sent before the status
``delay``       executed; the status comes ``delay_s`` s late (default 1.0)
``disconnect``  the adapter vanishes on receiving it: pty master closed, nothing executed
==============  ===================================================================

Per-servo states that last (counted as faults too): :meth:`set_error_bits` (e.g. an
overheating servo: every status carries the bits until cleared), :meth:`silence` (the
servo stops answering anything), :meth:`disconnect` (the port drops now).

By hand: ``python -m hil_fixtures.dynamixel_chain --ids 1-15`` prints the port to use as
the backend's ``url`` (Ctrl-C stops it).
"""

from __future__ import annotations

import argparse
import termios
import math
import os
import random
import time
from dataclasses import dataclass
from typing import Callable, Iterable

from semgpbd.clock import Clock
from semgpbd.errors import ProtocolError
from semgpbd_dynamixel import protocol1 as p1

from hil_fixtures.emulator_base import PtyEmulator
from hil_fixtures.faults import FaultPlan
from hil_fixtures.signals import stop_event_on_signals

__all__ = ["ServoEvent", "EmulatedServo", "DynamixelChainEmulator", "FAULTS", "parse_ids", "main"]

FAULTS = ("error", "no_reply", "corrupt", "garbage", "delay", "disconnect")
_INSTRUCTIONS = ("PING", "READ", "WRITE", "REG_WRITE", "ACTION", "SYNC_WRITE", "FACTORY_RESET")
#: the RX-24F's no-load speed at 12 V: about 114 rpm [verify], moving speed 0 means it
MAX_SPEED_UNITS = 1023
_ERR_RANGE, _ERR_ANGLE, _ERR_CHECKSUM, _ERR_INSTRUCTION = 0x08, 0x02, 0x10, 0x40


@dataclass(frozen=True)
class ServoEvent:
    """What arrived at clock time ``t`` (s): instruction ``name`` to ``id``, the fault applied
    (or None) and what was answered (``status``, ``status:<bits>``, ``none``)."""

    t: float
    id: int
    name: str
    params: bytes
    fault: str | None
    reply: str


class EmulatedServo:
    """One RX-24F: its control table (50 bytes) and its motion state."""

    def __init__(self, dxl_id: int, tau_s: float) -> None:
        self.table = bytearray(p1.RX24F_TABLE_SIZE)
        for it in p1.RX24F_TABLE.values():
            self.table[it.address:it.address + it.size] = it.default.to_bytes(it.size, "little")
        self.table[3] = dxl_id
        self.position = float(self.get("present_position"))
        self.velocity = 0.0  # ticks/s
        self.tau_s = tau_s
        self.obstacle: tuple[float, int] | None = None  # (position, direction +1/-1 it blocks)
        self.error_bits = 0
        self.silent = False
        self.registered: tuple[int, bytes] | None = None

    @property
    def id(self) -> int:
        return self.table[3]

    def get(self, name: str) -> int:
        it = p1.RX24F_TABLE[name]
        return int.from_bytes(self.table[it.address:it.address + it.size], "little")

    def put(self, name: str, value: int) -> None:
        it = p1.RX24F_TABLE[name]
        self.table[it.address:it.address + it.size] = int(value).to_bytes(it.size, "little")

    # physics -----------------------------------------------------------------------------------
    def advance(self, dt: float) -> None:
        """First-order lag toward the goal, speed capped at the moving speed (module doc)."""
        if dt <= 0:
            return
        start = self.position
        if self.get("torque_enable"):
            goal = float(self.get("goal_position"))
            speed = self.get("moving_speed") or MAX_SPEED_UNITS
            vmax = p1.speed_units_to_rad_s(speed) / p1.RAD_PER_TICK  # ticks/s
            e = goal - self.position
            t_lin = max(0.0, (abs(e) - vmax * self.tau_s) / vmax)  # capped phase first
            if dt <= t_lin:
                self.position += math.copysign(vmax * dt, e)
            else:
                self.position += math.copysign(vmax * t_lin, e)
                e = goal - self.position
                self.position = goal - e * math.exp(-(dt - t_lin) / self.tau_s)
            if self.obstacle is not None:
                pos, direction = self.obstacle
                if direction > 0 and self.position > pos:
                    self.position = pos
                elif direction < 0 and self.position < pos:
                    self.position = pos
        self.velocity = (self.position - start) / dt
        p = int(round(min(max(self.position, 0.0), p1.POSITION_MAX)))
        self.put("present_position", p)
        speed_units = p1.rad_s_to_speed_units(abs(self.velocity) * p1.RAD_PER_TICK)
        self.put("present_speed", p1.encode_direction_magnitude(int(round(math.copysign(
            min(speed_units, 1023), self.velocity)))))  # bit 10 = CW = decreasing position
        self.put("present_load", p1.encode_direction_magnitude(self.load()))
        self.put("moving", int(abs(self.get("goal_position") - p) > self.get("cw_compliance_margin")
                               and abs(self.velocity) > 1.0))

    def load(self) -> int:
        """Signed load (counts of 1/1023 of max torque; negative = CW): compliance model."""
        if not self.get("torque_enable"):
            return 0
        e = self.get("goal_position") - self.position
        if e >= 0:
            margin, slope = self.get("ccw_compliance_margin"), self.get("ccw_compliance_slope")
        else:
            margin, slope = self.get("cw_compliance_margin"), self.get("cw_compliance_slope")
        width = max(1, slope - margin)
        frac = min(1.0, max(0.0, (abs(e) - margin) / width))
        limit = min(self.get("torque_limit"), self.get("max_torque"))
        return int(round(math.copysign(frac * limit, e)))  # pushing CW (bit 10) when e < 0


#: termios speed constant -> bit/s, for the rates this platform's termios names
_TERMIOS_BAUD = {getattr(termios, f"B{r}"): r for r in (
    9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000,
    1152000, 1500000, 2000000, 2500000, 3000000) if hasattr(termios, f"B{r}")}
#: a UART decodes within a few per cent of its own rate (the RX-24F's table lists rates
#: with up to 3 % error as usable) [verify]
BAUD_TOLERANCE = 0.03


class DynamixelChainEmulator(PtyEmulator[ServoEvent]):
    """RX-24F servos ``ids`` on one pty pair, in a thread. Context manager or start()/stop()."""

    title = what = "Dynamixel chain emulator"
    thread_name = "dynamixel-chain"
    link_prefix, link_name = "semgpbd-dxl-", "dynamixel"

    def __init__(self, *, ids: Iterable[int] = range(1, 16), clock: Clock | None = None, seed: int = 0,
                 tau_s: float = 0.02, return_delay: int | None = None, rx_gap_s: float = 0.05,
                 link_path: str | None = None,
                 on_event: Callable[[ServoEvent], None] | None = None) -> None:
        ids = list(ids)
        if not ids or len(set(ids)) != len(ids) or not all(0 <= i <= p1.MAX_ID for i in ids):
            raise ValueError(f"ids must be distinct servo ids 0..253, got {ids!r}")
        super().__init__(link_path=link_path, clock=clock, faults=FaultPlan(FAULTS, _INSTRUCTIONS), on_event=on_event)
        self.servos: dict[int, EmulatedServo] = {i: EmulatedServo(i, tau_s) for i in ids}
        if return_delay is not None:
            for s in self.servos.values():
                s.put("return_delay_time", return_delay)
        self._rng = random.Random(seed)
        self._decoder = p1.InstructionDecoder()
        self._t_last: float | None = None
        #: a partial packet followed by silence longer than this (s) is dropped [verify]
        self.rx_gap_s = rx_gap_s
        self._last_rx = 0.0
        #: instruction packets with a bad checksum (answered with the checksum bit)
        self.rx_errors = 0
        #: partial packets dropped after ``rx_gap_s`` of silence
        self.rx_dropped = 0
        #: instructions a servo could not hear: the host's line speed is not the servo's baud
        self.baud_mismatches = 0
        self._baud_warned: set[int] = set()

    # controls ----------------------------------------------------------------------------
    def servo(self, dxl_id: int) -> EmulatedServo:
        try:
            return self.servos[dxl_id]
        except KeyError:
            raise ValueError(f"no servo {dxl_id} on this chain; ids: {sorted(self.servos)}") from None

    def set_error_bits(self, dxl_id: int, bits: int) -> None:
        """Every status of servo ``dxl_id`` carries ``bits`` (0 clears; e.g. 0x04 overheat)."""
        if not 0 <= bits <= 0x7F:
            raise ValueError(f"error bits must be 0..0x7F, got {bits!r}")
        with self._lock:
            self.servo(dxl_id).error_bits = bits
        if bits:
            self.faults.note("error_bits", f"id {dxl_id}")

    def silence(self, dxl_id: int, silent: bool = True) -> None:
        """Servo ``dxl_id`` stops answering (a broken daisy-chain cable), or answers again."""
        with self._lock:
            self.servo(dxl_id).silent = silent
        if silent:
            self.faults.note("silent", f"id {dxl_id}")

    def block(self, dxl_id: int, position: float | None, direction: int = 1) -> None:
        """An obstacle at ``position`` (ticks) the servo cannot pass going ``direction``
        (+1: increasing positions); None removes it."""
        with self._lock:
            self.servo(dxl_id).obstacle = None if position is None else (float(position), 1 if direction > 0 else -1)

    def advance(self) -> None:
        """Bring every servo's motion up to the clock now."""
        with self._lock:
            self._advance_locked()

    # internals -------------------------------------------------------------------------
    def _advance_locked(self) -> None:
        now = self.clock.now()
        if self._t_last is not None:
            for s in self.servos.values():
                s.advance(now - self._t_last)
        self._t_last = now

    def _serve(self, ready: list) -> None:
        if self._master is None or self._master not in ready:
            return
        try:
            data = os.read(self._master, 4096)
        except OSError:
            return
        now = time.monotonic()
        if self._decoder.buffered and now - self._last_rx > self.rx_gap_s:
            self._decoder.reset()  # a packet cut short long ago: the firmware gave up on it
            self.rx_dropped += 1
        self._last_rx = now
        self._decoder.feed(data)
        while self._master is not None and not self._stop.is_set():
            try:
                pkt = self._decoder.next_packet()
            except ProtocolError:
                self.rx_errors += 1
                self._bad_checksum()
                continue
            if pkt is None:
                break
            self._handle(pkt)

    def host_baud(self) -> int | None:
        """The line speed the host set on its end of the pty (bit/s; the pair shares one
        termios), or None when it cannot be read (a rate termios has no constant for)."""
        if self._master is None:
            return None
        try:
            speed = termios.tcgetattr(self._master)[5]
        except (OSError, termios.error):
            return None
        return _TERMIOS_BAUD.get(speed)

    def _hears(self, s: EmulatedServo) -> bool:
        """A servo decodes the host's bytes only at its own baud rate (register 4: 2 Mbps /
        (v + 1)) within the UART's tolerance; at another rate it sees framing errors and
        never answers, like a real chain behind a wrongly configured adapter."""
        host = self.host_baud()
        if host is None:
            return True
        own = p1.baud_from_value(s.get("baud_rate"))
        if abs(host - own) <= BAUD_TOLERANCE * own:
            return True
        if s.id not in self._baud_warned:
            self._baud_warned.add(s.id)
            self.faults.note("baud_mismatch", f"id {s.id}: host {host} bit/s, servo {own:.0f} bit/s")
        self.baud_mismatches += 1
        return False

    def _bad_checksum(self) -> None:
        # the packet's id is at the front of what the decoder kept after dropping one byte
        # (FF <id> ...); a servo answers a corrupted instruction with the checksum bit
        head = self._decoder.peek(2)
        dxl_id = head[1] if len(head) > 1 and head[0] == 0xFF else None
        s = self.servos.get(dxl_id) if dxl_id is not None else None
        if s is not None and not s.silent and s.get("status_return_level") >= 2:
            self._write(p1.encode_status(s.id, _ERR_CHECKSUM | s.error_bits))

    def _write(self, data: bytes) -> None:
        while data and self._master is not None:
            try:
                n = os.write(self._master, data)
            except OSError:
                return
            data = data[n:]

    def _record(self, t: float, dxl_id: int, name: str, params: bytes, fault: str | None, reply: str) -> None:
        self._emit(ServoEvent(t, dxl_id, name, params, fault, reply))

    def _handle(self, pkt: p1.InstructionPacket) -> None:
        name = pkt.name
        t = self.clock.now()
        fault = self.faults.take(f"{name}@{pkt.id}") or self.faults.take(name)
        kind = fault.kind if fault else None
        if kind == "disconnect":
            self._record(t, pkt.id, name, pkt.params, kind, "none")
            self._unplug()
            return
        with self._lock:
            self._advance_locked()
            if pkt.instruction == p1.SYNC_WRITE:
                self._sync_write(pkt.params)
                s = None
            elif pkt.id == p1.BROADCAST_ID:
                for servo in list(self.servos.values()):
                    if self._hears(servo):
                        self._execute(servo, pkt)
                s = None
            else:
                s = self.servos.get(pkt.id)
                if s is not None and (s.silent or not self._hears(s)):
                    s = None
            if s is not None:
                error, params = self._execute(s, pkt)
                level = s.get("status_return_level")
                answers = pkt.instruction == p1.PING or (pkt.instruction == p1.READ and level >= 1) or level >= 2
                delay = s.get("return_delay_time") * 2e-6
        if s is None:  # broadcast, sync write, no such servo, or a silent one: no status
            self._record(t, pkt.id, name, pkt.params, kind, "none")
            return
        if kind == "error":
            error |= int(fault.params.get("bits", 0x20))
        if not answers or kind == "no_reply":
            self._record(t, pkt.id, name, pkt.params, kind, "none")
            return
        reply = p1.encode_status(s.id, error, params)
        names = ",".join(p1.error_names(error))
        self._record(t, pkt.id, name, pkt.params, kind, f"status:{names}" if names else "status")
        if kind == "corrupt":
            reply = reply[:-1] + bytes((reply[-1] ^ 0xFF,))
        elif kind == "garbage":
            junk = fault.params.get("data")
            if junk is None:
                junk = bytes(self._rng.randrange(0, 0xFF) for _ in range(int(fault.params.get("length", 5))))
            self._write(bytes(junk))
        elif kind == "delay":
            delay += float(fault.params.get("delay_s", 1.0))
        if delay > 0 and self._stop.wait(delay):
            return
        self._write(reply)

    def _sync_write(self, params: bytes) -> None:
        if len(params) < 2:
            return
        address, n = params[0], params[1]
        body = params[2:]
        if n == 0 or len(body) % (n + 1):
            return  # malformed: no servo can tell its part
        for k in range(0, len(body), n + 1):
            s = self.servos.get(body[k])
            if s is not None and self._hears(s):
                self._write_table(s, address, body[k + 1:k + 1 + n])

    def _execute(self, s: EmulatedServo, pkt: p1.InstructionPacket) -> tuple[int, bytes]:
        """Carry out ``pkt`` on ``s``; returns (status error byte, status params)."""
        inst, prm = pkt.instruction, pkt.params
        if inst == p1.PING:
            return s.error_bits, b""
        if inst == p1.READ:
            if len(prm) != 2:
                return s.error_bits | _ERR_INSTRUCTION, b""
            address, n = prm
            if n == 0 or address + n > p1.RX24F_TABLE_SIZE:
                return s.error_bits | _ERR_RANGE, b""
            return s.error_bits, bytes(s.table[address:address + n])
        if inst in (p1.WRITE, p1.REG_WRITE):
            if len(prm) < 2:
                return s.error_bits | _ERR_INSTRUCTION, b""
            if inst == p1.REG_WRITE:
                s.registered = (prm[0], bytes(prm[1:]))
                s.put("registered", 1)
                return s.error_bits, b""
            return s.error_bits | self._write_table(s, prm[0], prm[1:]), b""
        if inst == p1.ACTION:
            if s.registered is None:
                return s.error_bits | _ERR_INSTRUCTION, b""
            address, data = s.registered
            s.registered = None
            s.put("registered", 0)
            return s.error_bits | self._write_table(s, address, data), b""
        if inst == p1.FACTORY_RESET:
            dxl_id = s.id
            fresh = EmulatedServo(dxl_id, s.tau_s)
            s.table[:] = fresh.table
            s.table[3] = 1  # the factory ID
            self.servos.pop(dxl_id, None)
            self.servos.setdefault(1, s)
            return s.error_bits, b""
        return s.error_bits | _ERR_INSTRUCTION, b""

    def _write_table(self, s: EmulatedServo, address: int, data: bytes) -> int:
        """Write ``data`` at ``address`` item by item; returns error bits (nothing written
        if any item is refused)."""
        end = address + len(data)
        if not data or end > p1.RX24F_TABLE_SIZE:
            return _ERR_RANGE
        staged: list[tuple[p1.ControlItem, int]] = []
        a = address
        while a < end:
            it = next((i for i in p1.RX24F_TABLE.values() if i.address <= a < i.address + i.size), None)
            if it is None or it.access != "RW" or it.address != a or a + it.size > end:
                return _ERR_RANGE  # a gap, a read-only item, or half an item
            value = int.from_bytes(data[a - address:a - address + it.size], "little")
            if not it.minimum <= value <= it.maximum:
                return _ERR_RANGE
            staged.append((it, value))
            a += it.size
        for it, value in staged:
            if it.name == "goal_position" and not s.get("cw_angle_limit") <= value <= s.get("ccw_angle_limit"):
                return _ERR_ANGLE
        old_id = s.id
        for it, value in staged:
            s.put(it.name, value)
            if it.name == "max_torque":
                s.put("torque_limit", value)
        if s.id != old_id:
            self.servos.pop(old_id, None)
            self.servos[s.id] = s
        return 0


def parse_ids(text: str) -> list[int]:
    """``"1-15"``, ``"1,2,5-7"`` → ids."""
    ids: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if "-" in part:
            a, b = part.split("-", 1)
            ids += range(int(a), int(b) + 1)
        elif part:
            ids.append(int(part))
    return ids


def main(argv: list[str] | None = None) -> int:
    """Run the emulator until Ctrl-C, printing the port and each instruction."""
    ap = argparse.ArgumentParser(prog="python -m hil_fixtures.dynamixel_chain",
                                 description="chain of Dynamixel RX-24F servos (protocol 1.0) on a pty pair")
    ap.add_argument("--ids", default="1-15", help="servo ids, like 1-15 or 1,2,5-7 (default 1-15)")
    ap.add_argument("--link", help="path of the stable symlink to create (default: a temp dir)")
    ap.add_argument("--return-delay", type=int, default=None, help="return delay register (x 2 us)")
    ap.add_argument("--quiet", action="store_true", help="do not print each instruction")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    def show(ev: ServoEvent) -> None:
        print(f"{ev.t:12.3f}  id {ev.id:<3} {ev.name:<10} {ev.params.hex(' '):<24} -> {ev.reply}", flush=True)

    stop = stop_event_on_signals()
    emu = DynamixelChainEmulator(ids=parse_ids(args.ids), link_path=args.link, seed=args.seed,
                                 return_delay=args.return_delay, on_event=None if args.quiet else show)
    with emu:
        print(f"Dynamixel RX-24F chain (ids {args.ids}) on {emu.pty_path}", flush=True)
        print(f"use url={emu.url}  (e.g. [devices.hand] backend = \"ubhand\", options.url = \"{emu.url}\"); "
              "Ctrl-C to stop", flush=True)
        while emu.running and not stop.wait(0.5):
            pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
