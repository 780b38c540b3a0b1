"""Emulator of the WSG 50 gripper: a loopback TCP server speaking :mod:`semgpbd_weiss.wsg50_protocol`.

It binds 127.0.0.1 only (port 0 picks a free one, for tests), serves one client at a time
from one thread, and runs the finger mechanics on the same thread every ``tick_s`` (2 ms).

What it does (docs/protocols/wsg50.md; behaviour marked [verify] is our reading, not the manual's):

- Motion commands (0x20 homing, 0x21 pre-position, 0x25 grasp, 0x26 release) answer
  E_CMD_PENDING at once and a second frame with the final status when the motion ends:
  E_SUCCESS; E_AXIS_BLOCKED for a pre-position/release that runs into the object (with
  stop-on-block the motor stops there, without it keeps pressing at the force limit);
  E_CMD_FAILED for a grasp that found no part (grasping state NO_PART) [verify];
  E_CMD_ABORTED when STOP or FAST STOP ends it. A second motion while one runs is refused
  with E_ALREADY_RUNNING [verify]; moving while HOLDING with E_ACCESS_DENIED; a grasp while
  HOLDING with E_ALREADY_RUNNING (as the sim gripper does).
- Grasp: the jaws close towards ``width − clamp_travel_mm`` with the force limit (0x32); on
  the object (``object_width_mm``) they stall → HOLDING, force = the force limit; no object
  → NO_PART. Release opens → RELEASING → IDLE. :meth:`remove_object` while holding → PART_LOST.
- A motion keeps running when its client goes away (its final reply goes to nobody); the
  next client finds it running (E_ALREADY_RUNNING for a new motion until it ends).
- FAST STOP (0x23): fingers stop at once, system-state bit 12, grasping state ERROR, every
  motion refused with E_ACCESS_DENIED [verify] until ACK (0x24, payload ``ack``).
- Not referenced (``referenced=False``): motion other than homing is refused with
  E_NOT_INITIALIZED until homing (homing opens the jaws fully, bit 0 set). The jaws start
  where ``width_mm`` says, mid-stroke by default (not at the end stop), so homing drives
  there at a quarter of the maximum speed and takes its time, as a real one does.
- Soft limits (0x34/0x35/0x36), force limit, acceleration: targets outside the stroke or the
  soft limits, speeds / accelerations / forces outside the system limits: E_RANGE_ERROR.
- Queries 0x40, 0x41, 0x43-0x45 take the automatic-update payload: flags 0 answers once and
  cancels an update; bit 0 pushes every ``period`` ms, bit 1 only when the value changed
  (bit 1 alone: checked every tick).

Finger mechanics are pluggable (:class:`FingerMechanics`, a small protocol): the default
:class:`KinematicFingers` is a trapezoidal-speed model (finite speed and acceleration) with
a rigid object of configurable width centred between the jaws. Another world (the pybullet
sim gripper inside the KUKA emulator's world) plugs in by passing ``mechanics=``, e.g.
:class:`DelegatedFingers` around a sim gripper's actions and state.

Faults (``inject(kind, count=1, skip=0, match=(...), **params)``; by default every command,
``match=("OPENING",)`` restricts to command names of :class:`~semgpbd_weiss.wsg50_protocol.CMD`):

===============  =========================================================================
kind             effect on the matching command
===============  =========================================================================
``drop``         the connection is closed on receiving it: no reply, not executed
                 (``after_pending=True``: a motion is started, E_CMD_PENDING sent, then
                 the connection drops mid-command)
``corrupt_crc``  executed; the (first) reply frame goes out with a wrong CRC
``delay``        executed; every reply frame of it is sent ``delay_s`` s late (default 1.0)
``error``        refused with status ``status`` (a name like ``"E_AXIS_BLOCKED"`` or a
                 code; default E_CMD_FAILED); not executed
``truncate``     executed; only the first ``keep`` bytes (default 5) of the reply frame are
                 sent, then (``then_reply=True``, default) the whole reply
``malformed``    executed; the reply has a good CRC but a payload of ``data`` (default one
                 byte: no whole status)
``no_reply``     executed; no reply at all
===============  =========================================================================

Any fault but ``delay`` also takes ``delay_s``: its reply frames then go out that late too
(``corrupt_crc`` with ``delay_s``: a corrupted reply that arrives after its caller gave up).

By hand: ``python -m hil_fixtures.wsg50 --port 1000 --object-width-mm 30`` serves until
Ctrl-C and prints each command.
"""

from __future__ import annotations

import argparse
import math
import os
import select
import struct
from dataclasses import dataclass, field
from typing import Callable, Protocol, runtime_checkable

from semgpbd.clock import Clock
from semgpbd.errors import ProtocolError
from semgpbd_weiss import wsg50_protocol as wp
from semgpbd_weiss.wsg50_protocol import CMD, Status, SystemState

from hil_fixtures.emulator_base import TcpEmulator
from hil_fixtures.faults import FaultPlan
from hil_fixtures.signals import stop_event_on_signals

__all__ = ["FingerReading", "FingerMechanics", "KinematicFingers", "DelegatedFingers", "ACTIONS", "Wsg50Event", "Wsg50Emulator",
           "FAULTS", "DEFAULT_LIMITS", "main"]

FAULTS = ("drop", "corrupt_crc", "delay", "error", "truncate", "malformed", "no_reply")

#: WSG 50-110: 110 mm stroke, 5-420 mm/s, 100-5000 mm/s², 5-80 N (overdrive 80 N)
DEFAULT_LIMITS = wp.SystemLimits(stroke=110.0, min_speed=5.0, max_speed=420.0, min_acc=100.0,
                                 max_acc=5000.0, min_force=5.0, nominal_force=80.0, overdrive_force=80.0)

_TOL_MM = 0.05   # a position is reached
_GRASP_STATE = {name: i for i, name in enumerate(wp.GRASP_STATES)}


# -- finger mechanics ----------------------------------------------------------------------------
@dataclass(frozen=True)
class FingerReading:
    """What the mechanics report after :meth:`FingerMechanics.update`: opening (mm), its rate
    (mm/s, + opening), grip force (N), ``contact``: both jaws on a part and stalled there,
    ``blocked``: the jaws cannot get closer to their goal (a part or obstacle in the way),
    ``arrived``: at rest at the goal of the last command."""

    width_mm: float
    speed_mm_s: float
    force_n: float
    contact: bool = False
    blocked: bool = False
    arrived: bool = False


#: what :meth:`FingerMechanics.command` is asked to do
ACTIONS = ("home", "move", "grasp", "release")


@runtime_checkable
class FingerMechanics(Protocol):
    """What moves the jaws. The emulator calls, on its thread, in clock time ``t`` (s):

    - ``reset(width_mm, t)`` once at start: jaws at ``width_mm``, at rest (a world that
      has its own fingers may ignore it and report where they are);
    - ``command(action, target_mm, speed_mm_s, acc_mm_s2, force_n, t)`` with ``action`` one of
      :data:`ACTIONS`: drive the opening towards ``target_mm`` at most at ``speed_mm_s`` /
      ``acc_mm_s2``, pressing with at most ``force_n`` on whatever is in the way. For
      ``"grasp"`` ``target_mm`` is the nominal part width: the goal is that minus the
      mechanics' clamping travel, and a world may tie the part to the jaws once it reports
      ``contact``; ``"release"`` lets go of a held part first;
    - ``halt(t)``: stop where they are (force falls to 0);
    - ``update(t) -> FingerReading``: advance to ``t`` (or read the world at ``t``) and report.

    The emulator keeps the WSG state machine on top (statuses, grasping state, system bits):
    ``contact`` during a grasp → HOLDING, ``arrived`` → NO_PART (grasp) or E_SUCCESS,
    ``blocked`` during a move/release → E_AXIS_BLOCKED, no ``contact`` while HOLDING → PART_LOST.
    A pybullet-backed implementation drives the finger joints in ``command`` and reads the
    joints and contacts in ``update``; it must not block. (With the KUKA emulator's world, its
    sim WSG 50's ``home/move/grasp/release`` started without waiting map onto ``command``, and
    its state onto the reading: HOLDING → contact, IDLE/NO_PART at the goal → arrived, IDLE
    short of it → blocked.)
    """

    def reset(self, width_mm: float, t: float) -> None: ...

    def command(self, action: str, target_mm: float, speed_mm_s: float, acc_mm_s2: float, force_n: float,
                t: float) -> None: ...

    def halt(self, t: float) -> None: ...

    def update(self, t: float) -> FingerReading: ...


class KinematicFingers:
    """The default mechanics: a trapezoidal-speed opening (finite speed and acceleration) and a
    rigid object of ``object_width_mm`` (None: nothing) centred between the jaws.

    Closing onto the object stops the jaws at its width; they then press with the commanded
    force (``contact`` and ``blocked``). A grasp closes towards the nominal width minus
    ``clamp_travel_mm``. Integrated in sub-steps of ``dt_max`` s."""

    def __init__(self, object_width_mm: float | None = None, *, clamp_travel_mm: float = 5.0,
                 dt_max: float = 0.001) -> None:
        self.object_width_mm = object_width_mm
        self.clamp_travel_mm = clamp_travel_mm
        self.dt_max = dt_max
        self._w = 0.0
        self._v = 0.0
        self._t = 0.0
        self._target: float | None = None
        self._speed = 0.0
        self._acc = 1.0
        self._force = 0.0

    def reset(self, width_mm: float, t: float) -> None:
        self._w, self._v, self._t, self._target = float(width_mm), 0.0, t, None

    def command(self, action, target_mm, speed_mm_s, acc_mm_s2, force_n, t) -> None:
        if action not in ACTIONS:
            raise ValueError(f"action must be one of {ACTIONS}, got {action!r}")
        self.update(t)
        goal = max(0.0, target_mm - self.clamp_travel_mm) if action == "grasp" else target_mm
        self._target, self._speed, self._acc, self._force = goal, speed_mm_s, max(acc_mm_s2, 1e-6), force_n

    def halt(self, t: float) -> None:
        self.update(t)
        self._target, self._v = None, 0.0

    def update(self, t: float) -> FingerReading:
        dt_total = max(0.0, t - self._t)
        self._t = max(self._t, t)
        while dt_total > 1e-12:
            dt = min(self.dt_max, dt_total)
            dt_total -= dt
            self._substep(dt)
        speed = 0.0 if self._target is None else self._v
        obj = self.object_width_mm
        pressing = (self._target is not None and obj is not None and self._w <= obj + 1e-9
                    and self._target < obj - _TOL_MM)
        arrived = self._target is not None and self._w == self._target and self._v == 0.0
        return FingerReading(self._w, speed, self._force if pressing else 0.0, contact=pressing, blocked=pressing,
                             arrived=arrived)

    def _substep(self, dt: float) -> None:
        if self._target is None:
            self._v = 0.0
            return
        target = self._target
        obj = self.object_width_mm
        if obj is not None and self._w >= obj - 1e-9 and target < obj:
            target = obj  # the object stops the jaws
        dist = target - self._w
        if abs(dist) < 1e-9:
            self._w, self._v = target, 0.0
            return
        direction = 1.0 if dist > 0 else -1.0
        # the fastest speed from which steps of dt, braking at acc, still stop at the target
        adt = self._acc * dt
        v_stop = adt * (math.sqrt(0.25 + 2.0 * abs(dist) / (adt * dt)) - 0.5)
        v_want = direction * min(self._speed, v_stop)
        dv = max(-self._acc * dt, min(self._acc * dt, v_want - self._v))
        self._v += dv
        step = self._v * dt
        if (target - self._w - step) * direction <= 0:  # would pass the target: arrive
            self._w, self._v = target, 0.0
        else:
            self._w += step


class DelegatedFingers:
    """FingerMechanics that hand the fingers to a gripper simulated elsewhere: ``start(action,
    *args)`` begins a :class:`~semgpbd.drivers.gripper.Gripper` action in SI units without
    waiting (``"home"``, ``"move"(width, speed)``, ``"grasp"(width, speed, force)``,
    ``"release"(width, speed)``, ``"stop"``), ``read()`` returns its
    :class:`~semgpbd.drivers.gripper.GripperState`. Both are called on the emulator thread only.

    Made for the sim WSG 50 inside the KUKA emulator's pybullet world::

        DelegatedFingers(start=lambda a, *args: kuka.gripper_command(a, *args, wait=False),
                         read=kuka.gripper_state)

    so a replay against the KUKA and WSG 50 emulators holds the simulated cable (the sim
    gripper ties it to the jaws itself). ``read`` is called at most every ``read_every_s``.
    Reading: HOLDING → ``contact``; a grasp that ends NO_PART, or a motion that ends within
    ``tol_mm`` of its goal → ``arrived``; a motion that ends short of it → ``blocked``.
    """

    _MOVING = frozenset({"grasping", "releasing", "positioning"})

    def __init__(self, start: Callable[..., object], read: Callable[[], object], *, tol_mm: float = 1.0,
                 read_every_s: float = 0.005) -> None:
        self._start, self._read = start, read
        self.tol_mm, self.read_every_s = tol_mm, read_every_s
        self._action: str | None = None
        self._goal = 0.0
        self._last: FingerReading | None = None
        self._last_t = -math.inf

    def reset(self, width_mm: float, t: float) -> None:
        self._action, self._last, self._last_t = None, None, -math.inf  # the world has its own fingers

    def command(self, action, target_mm, speed_mm_s, acc_mm_s2, force_n, t) -> None:
        if action not in ACTIONS:
            raise ValueError(f"action must be one of {ACTIONS}, got {action!r}")
        v = speed_mm_s / 1000.0
        args = {"home": (), "move": (target_mm / 1000.0, v), "grasp": (target_mm / 1000.0, v, force_n),
                "release": (target_mm / 1000.0, v)}[action]
        self._start(action, *args)
        self._action, self._goal, self._last_t = action, target_mm, -math.inf

    def halt(self, t: float) -> None:
        self._start("stop")
        self._action, self._last_t = None, -math.inf

    def update(self, t: float) -> FingerReading:
        if self._last is not None and t - self._last_t < self.read_every_s:
            return self._last
        st = self._read()
        grasp = st.grasp.value
        w = st.width * 1000.0
        moving = grasp in self._MOVING
        a = self._action
        arrived = blocked = False
        if a is not None and not moving:
            if a == "grasp":
                arrived = grasp == "no_part"
            elif a == "home":
                arrived = True
            else:
                arrived = abs(w - self._goal) <= self.tol_mm
                blocked = not arrived
        self._last = FingerReading(w, st.speed * 1000.0, st.force, contact=grasp == "holding",
                                   blocked=blocked or grasp == "holding", arrived=arrived)
        self._last_t = t
        return self._last


# -- events --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Wsg50Event:
    """A command received at clock time ``t`` (s): its ``name``, decoded ``args``, the status
    it was (first) answered with, and the fault applied to it (or None)."""

    t: float
    name: str
    args: tuple = ()
    status: str = "E_SUCCESS"
    fault: str | None = None


@dataclass
class _Motion:
    kind: CMD
    stop_on_block: bool = True
    fault: object = None  # the Fault applied to its command (delay / corrupt its final reply)
    connection: int = 0   # which connection asked for it: only that one gets the final reply


@dataclass
class _Subscription:
    update: wp.AutoUpdate
    last_sent: float = -math.inf
    last_value: bytes | None = None


@dataclass
class _Outgoing:
    due: float
    data: bytes
    then_drop: bool = False


@dataclass
class _Gripper:
    """The gripper's own state (not the mechanics')."""

    grasp: str = "idle"
    referenced: bool = True
    fast_stop: bool = False
    axis_stopped: bool = False
    target_reached: bool = False
    blocked_minus: bool = False
    blocked_plus: bool = False
    cmd_failure: bool = False
    acc: float = 1000.0
    force_limit: float = 40.0
    soft: tuple[float, float] | None = None
    subs: dict[int, _Subscription] = field(default_factory=dict)


class Wsg50Emulator(TcpEmulator[Wsg50Event]):
    """The WSG 50 on ``tcp://127.0.0.1:PORT`` (``host``/``port`` for the backend) in a thread."""

    title = "WSG 50 emulator"
    what = "wsg50 emulator"
    thread_name = "wsg50-emulator"

    def __init__(self, *, port: int = 0, clock: Clock | None = None, object_width_mm: float | None = None,
                 mechanics: FingerMechanics | None = None, limits: wp.SystemLimits = DEFAULT_LIMITS,
                 width_mm: float | None = None, referenced: bool = True, clamp_travel_mm: float = 5.0,
                 tick_s: float = 0.002, serial: int = 50_000_123, fw_revision: int = 0x0403,
                 on_event: Callable[[Wsg50Event], None] | None = None) -> None:
        if not tick_s > 0:
            raise ValueError(f"tick_s must be > 0, got {tick_s!r}")
        super().__init__(port=port, clock=clock, faults=FaultPlan(FAULTS, tuple(c.name for c in CMD)), on_event=on_event)
        if mechanics is not None and object_width_mm is not None:
            raise ValueError("give object_width_mm to the default mechanics, or your own mechanics=, not both")
        self.mechanics: FingerMechanics = (mechanics if mechanics is not None
                                           else KinematicFingers(object_width_mm, clamp_travel_mm=clamp_travel_mm))
        self.limits = limits
        self.tick_s = tick_s
        self.info = wp.SystemInfo(type=1, hw_revision=1, fw_revision=fw_revision, serial=serial)
        # a referenced gripper starts open (as after its own homing at power-up); an unreferenced
        # one has not been driven anywhere: it stands where it was switched off (mid-stroke by
        # default), so homing has a real distance to drive
        if width_mm is None:
            width_mm = limits.stroke if referenced else limits.stroke / 2
        if not 0.0 <= width_mm <= limits.stroke:  # fails closed on NaN
            raise ValueError(f"width_mm must be a width in [0, {limits.stroke:g}] mm (the stroke), got {width_mm!r}")
        self._initial_width = float(width_mm)
        self._decoder = wp.FrameDecoder()
        self._g = _Gripper(referenced=referenced)
        self._motion: _Motion | None = None
        self._goal = 0.0  # mm: the target of the motion running (or last run)
        self._reading = FingerReading(self._initial_width, 0.0, 0.0)
        self._out: list[_Outgoing] = []
        #: frames that did not decode; automatic updates pushed
        self.bad_frames = 0
        self.pushed = 0

    # lifecycle -------------------------------------------------------------------------------
    def _open_transport(self) -> None:
        super()._open_transport()
        self.mechanics.reset(self._initial_width, self.clock.now())
        self._reading = self.mechanics.update(self.clock.now())

    # controls / inspection -------------------------------------------------------------------
    def inject(self, kind: str, *, count: int = 1, skip: int = 0, match: tuple[str, ...] = (), **params):
        """Queue a fault (module docstring); an ``error`` fault's ``status`` must be a WSG status
        name or code (ValueError here, not on the emulator thread)."""
        if kind == "error":
            st = params.get("status", "E_CMD_FAILED")
            if isinstance(st, str):
                if st not in wp.STATUS_NAMES:
                    raise ValueError(f"status must be one of the WSG status names {wp.STATUS_NAMES} or a "
                                     f"code 0..65535, got {st!r}")
                st = wp.STATUS_NAMES.index(st)
            elif isinstance(st, bool) or not isinstance(st, int) or not 0 <= st <= 0xFFFF:
                raise ValueError(f"status must be a WSG status name or a code 0..65535, got {st!r}")
            params["status"] = st
        unknown = [m for m in match if m not in wp.COMMAND_NAMES.values()]
        if unknown:
            raise ValueError(f"match names unknown commands {unknown}; known: {sorted(wp.COMMAND_NAMES.values())}")
        return super().inject(kind, count=count, skip=skip, match=match, **params)

    def drop_connection(self, timeout: float = 1.0) -> None:
        """Close the current client's connection now; waits up to ``timeout`` s."""
        self._control("drop", timeout, "drop the connection")

    def remove_object(self, timeout: float = 1.0) -> None:
        """Take the object away (a held part is lost: PART_LOST); default mechanics only."""
        self._control("remove_object", timeout, "remove the object")

    @property
    def width_mm(self) -> float:
        return self._reading.width_mm

    @property
    def grasp_state(self) -> str:
        return self._g.grasp

    @property
    def motion_running(self) -> bool:
        """A motion command (homing, pre-position, grasp, release) has not ended yet."""
        return self._motion is not None

    @property
    def in_fast_stop(self) -> bool:
        return self._g.fast_stop

    @property
    def subscriptions(self) -> dict[str, wp.AutoUpdate]:
        return {CMD(k).name: s.update for k, s in dict(self._g.subs).items()}

    def commands(self, name: str | None = None) -> list[Wsg50Event]:
        return [e for e in self.log if name is None or e.name == name]

    # thread ------------------------------------------------------------------------------------
    def _reset_connection(self, *, had_client: bool) -> None:
        self._decoder.reset()
        self._out.clear()
        self._g.subs.clear()

    def _apply_control(self, action: str) -> None:
        if action == "remove_object" and isinstance(self.mechanics, KinematicFingers):
            self.mechanics.object_width_mm = None
        else:
            super()._apply_control(action)

    def _step(self) -> None:
        # as EmulatorBase._step, with a select timeout of one mechanics tick (or the next reply due)
        with self._lock:
            controls, self._controls = self._controls, []
        for action, done in controls:
            self._apply_control(action)
            done.set()
        wait = self.tick_s
        if self._out:
            wait = max(0.0, min(wait, min(o.due for o in self._out) - self.clock.now()))
        ready, _, _ = select.select([self._wake_r] + self._watched(), [], [], wait)
        if self._wake_r in ready:
            os.read(self._wake_r, 1024)
        self._serve(ready)
        self._tick()
        self._flush_out()

    def _serve(self, ready: list) -> None:
        data = self._client_data(ready, 4096)
        if not data:
            return
        self._decoder.feed(data)
        while self._conn is not None and not self._stop.is_set():
            try:
                frame = self._decoder.next_frame()
            except ProtocolError:
                self.bad_frames += 1  # the real gripper answers nothing it cannot frame
                continue
            if frame is None:
                break
            self._handle(frame)

    # sending ---------------------------------------------------------------------------------
    def _queue(self, data: bytes, fault=None, *, first: bool = True) -> None:
        """Queue a reply frame, applying ``fault`` (delay / corrupt_crc / truncate / malformed)."""
        kind = fault.kind if fault is not None else None
        now = self.clock.now()
        due = now
        if kind == "delay":
            due = now + float(fault.params.get("delay_s", 1.0))
        elif fault is not None and "delay_s" in fault.params:
            due = now + float(fault.params["delay_s"])
        if kind == "corrupt_crc" and first:
            data = data[:-2] + bytes((data[-2] ^ 0xFF, data[-1]))
        elif kind == "truncate" and first:
            keep = int(fault.params.get("keep", 5))
            cut = data[:keep]
            self._out.append(_Outgoing(due, cut))
            if not fault.params.get("then_reply", True):
                return
        elif kind == "malformed" and first:
            data = wp.encode_frame(data[3], bytes(fault.params.get("data", b"\x00")))
        self._out.append(_Outgoing(due, data))

    def _flush_out(self) -> None:
        if not self._out or self._conn is None:
            return
        now = self.clock.now()
        # in due order, but never overtaking an earlier frame of the stream
        while self._out and self._out[0].due <= now:
            o = self._out.pop(0)
            if not self._send_bytes(o.data):
                return
            if o.then_drop:
                self._close_conn()
                return

    def _reply(self, cmd: int, status: int, data: bytes = b"", fault=None, *, first: bool = True) -> None:
        self._queue(wp.encode_reply(cmd, status, data), fault, first=first)

    # commands --------------------------------------------------------------------------------
    def _handle(self, frame: wp.Frame) -> None:
        name = wp.COMMAND_NAMES.get(frame.id, f"0x{frame.id:02X}")
        fault = self.faults.take(name) if frame.id in wp.COMMAND_NAMES else None
        kind = fault.kind if fault else None
        now = self.clock.now()
        if kind == "drop" and not fault.params.get("after_pending", False):
            self._emit(Wsg50Event(now, name, (), "-", kind))
            self._close_conn()
            return
        if kind == "error":
            code = int(fault.params["status"])  # resolved by inject()
            self._emit(Wsg50Event(now, name, (), wp.status_name(code), kind))
            self._reply(frame.id, code)
            return
        try:
            status, data, args = self._execute(frame, fault)
        except wp.CommandError as exc:
            status, data, args = exc.status, b"", ()
        self._emit(Wsg50Event(now, name, args, wp.status_name(status), kind))
        if kind == "drop":  # after_pending: the motion runs, its pending reply goes, then the link drops
            self._reply(frame.id, status, data)
            if self._out:
                self._out[-1].then_drop = True
            return
        if kind == "no_reply":
            return
        self._reply(frame.id, status, data, fault)

    def _refuse_motion(self, cmd: CMD) -> int | None:
        g = self._g
        if g.fast_stop:
            return Status.ACCESS_DENIED
        if not g.referenced and cmd is not CMD.HOMING:
            return Status.NOT_INITIALIZED
        if self._motion is not None:
            return Status.ALREADY_RUNNING
        if g.grasp == "holding" and cmd in (CMD.PREPOSITION, CMD.HOMING):
            return Status.ACCESS_DENIED
        if g.grasp == "holding" and cmd is CMD.GRASP:
            return Status.ALREADY_RUNNING
        return None

    def _check_target(self, width: float, speed: float) -> int | None:
        lim = self.limits
        if not 0.0 <= width <= lim.stroke:
            return Status.RANGE_ERROR
        if self._g.soft is not None and not self._g.soft[0] <= width <= self._g.soft[1]:
            return Status.RANGE_ERROR
        if not lim.min_speed <= speed <= lim.max_speed:
            return Status.RANGE_ERROR
        return None

    def _start(self, kind: CMD, target: float, speed: float, force: float, *, stop_on_block: bool = True,
               fault=None) -> None:
        g = self._g
        g.axis_stopped = g.target_reached = g.blocked_minus = g.blocked_plus = g.cmd_failure = False
        g.grasp = {CMD.GRASP: "grasping", CMD.RELEASE: "releasing"}.get(kind, "positioning")
        self._motion = _Motion(kind, stop_on_block, fault, self.connections)
        self._goal = target
        action = {CMD.HOMING: "home", CMD.PREPOSITION: "move", CMD.GRASP: "grasp", CMD.RELEASE: "release"}[kind]
        self.mechanics.command(action, target, speed, g.acc, force, self.clock.now())

    def _execute(self, frame: wp.Frame, fault) -> tuple[int, bytes, tuple]:
        """Carry out ``frame``; returns (status, reply data, decoded args) of the first reply."""
        c, p, g, lim = frame.id, frame.payload, self._g, self.limits
        PENDING = Status.CMD_PENDING
        if c == CMD.HOMING:
            direction = wp.parse_homing(p)
            st = self._refuse_motion(CMD.HOMING)
            if st is not None:
                return st, b"", (direction,)
            target = 0.0 if direction == 2 else lim.stroke
            self._start(CMD.HOMING, target, lim.max_speed / 4, lim.nominal_force, fault=fault)
            return PENDING, b"", (direction,)
        if c == CMD.PREPOSITION:
            relative, sob, w, v = wp.parse_preposition(p)
            args = (relative, sob, w, v)
            st = self._refuse_motion(CMD.PREPOSITION)
            target = self._reading.width_mm + w if relative else w
            st = st if st is not None else self._check_target(target, v)
            if st is not None:
                return st, b"", args
            self._start(CMD.PREPOSITION, target, v, g.force_limit, stop_on_block=sob, fault=fault)
            return PENDING, b"", args
        if c in (CMD.GRASP, CMD.RELEASE):
            w, v = wp.parse_width_speed(p, CMD(c).name)
            st = self._refuse_motion(CMD(c)) if c == CMD.GRASP else (
                Status.ACCESS_DENIED if g.fast_stop else Status.ALREADY_RUNNING if self._motion else None)
            if st is None and c == CMD.RELEASE and not g.referenced:
                st = Status.NOT_INITIALIZED
            st = st if st is not None else self._check_target(w, v)
            if st is not None:
                return st, b"", (w, v)
            if c == CMD.GRASP:
                self._start(CMD.GRASP, w, v, g.force_limit, fault=fault)
            else:
                self._start(CMD.RELEASE, w, v, g.force_limit, fault=fault)
            return PENDING, b"", (w, v)
        if c == CMD.STOP:
            wp._need(p, 0, "STOP")
            self._end_motion(Status.CMD_ABORTED)
            if g.grasp != "holding":  # a held part stays squeezed
                self.mechanics.halt(self.clock.now())
            g.axis_stopped = True
            if g.grasp in ("positioning", "grasping", "releasing"):
                g.grasp = "idle"
            return Status.SUCCESS, b"", ()
        if c == CMD.FAST_STOP:
            wp._need(p, 0, "FAST_STOP")
            self._end_motion(Status.CMD_ABORTED)
            self.mechanics.halt(self.clock.now())
            g.fast_stop = g.axis_stopped = True
            g.grasp = "error"
            return Status.SUCCESS, b"", ()
        if c == CMD.ACK:
            wp.parse_ack(p)
            g.fast_stop = g.cmd_failure = False
            if g.grasp == "error":
                g.grasp = "idle"
            return Status.SUCCESS, b"", ()
        if c == CMD.SET_ACCELERATION:
            a = wp.parse_f32(p, "SET_ACCELERATION")
            if not lim.min_acc <= a <= lim.max_acc:
                return Status.RANGE_ERROR, b"", (a,)
            g.acc = a
            return Status.SUCCESS, b"", (a,)
        if c == CMD.GET_ACCELERATION:
            wp._need(p, 0, "GET_ACCELERATION")
            return Status.SUCCESS, wp.f32_data(g.acc), ()
        if c == CMD.SET_FORCE_LIMIT:
            f = wp.parse_f32(p, "SET_FORCE_LIMIT")
            if not lim.min_force <= f <= lim.overdrive_force:
                return Status.RANGE_ERROR, b"", (f,)
            g.force_limit = f
            return Status.SUCCESS, b"", (f,)
        if c == CMD.GET_FORCE_LIMIT:
            wp._need(p, 0, "GET_FORCE_LIMIT")
            return Status.SUCCESS, wp.f32_data(g.force_limit), ()
        if c == CMD.SET_SOFT_LIMITS:
            lo, hi = wp.parse_soft_limits(p)
            if not 0.0 <= lo < hi <= lim.stroke:
                return Status.RANGE_ERROR, b"", (lo, hi)
            g.soft = (lo, hi)
            return Status.SUCCESS, b"", (lo, hi)
        if c == CMD.GET_SOFT_LIMITS:
            wp._need(p, 0, "GET_SOFT_LIMITS")
            if g.soft is None:
                return Status.NOT_AVAILABLE, b"", ()
            return Status.SUCCESS, struct.pack("<2f", *g.soft), ()
        if c == CMD.CLEAR_SOFT_LIMITS:
            wp._need(p, 0, "CLEAR_SOFT_LIMITS")
            g.soft = None
            return Status.SUCCESS, b"", ()
        if c in wp.AUTO_UPDATE_COMMANDS:
            upd = wp.parse_auto_update(p)
            if upd.periodic or upd.on_change:
                g.subs[c] = _Subscription(upd, self.clock.now(), self._value(c))
            else:
                g.subs.pop(c, None)
            return Status.SUCCESS, self._value(c), (upd.periodic, upd.on_change, upd.period_ms)
        if c == CMD.SYSTEM_INFO:
            wp._need(p, 0, "SYSTEM_INFO")
            return Status.SUCCESS, wp.encode_system_info(self.info), ()
        if c == CMD.SYSTEM_LIMITS:
            wp._need(p, 0, "SYSTEM_LIMITS")
            return Status.SUCCESS, wp.encode_system_limits(lim), ()
        if c == CMD.DISCONNECT:
            return Status.SUCCESS, b"", ()
        return Status.CMD_UNKNOWN, b"", ()

    def _value(self, c: int) -> bytes:
        r = self._reading
        if c == CMD.SYSTEM_STATE:
            return wp.u32_data(int(self.system_state()))
        if c == CMD.GRASPING_STATE:
            return wp.u8_data(_GRASP_STATE[self._g.grasp])
        if c == CMD.OPENING:
            return wp.f32_data(r.width_mm)
        if c == CMD.SPEED:
            return wp.f32_data(r.speed_mm_s)
        return wp.f32_data(r.force_n)

    def system_state(self) -> SystemState:
        """The system-state flags now (bits of docs/protocols/wsg50.md)."""
        g, r = self._g, self._reading
        s = SystemState(0)
        soft = g.soft
        for cond, bit in ((g.referenced, SystemState.REFERENCED),
                          (self._motion is not None or abs(r.speed_mm_s) > 1e-6, SystemState.MOVING),
                          (g.blocked_minus, SystemState.BLOCKED_MINUS), (g.blocked_plus, SystemState.BLOCKED_PLUS),
                          (soft is not None and r.width_mm <= soft[0] + _TOL_MM, SystemState.SOFT_LIMIT_MINUS),
                          (soft is not None and r.width_mm >= soft[1] - _TOL_MM, SystemState.SOFT_LIMIT_PLUS),
                          (g.axis_stopped, SystemState.AXIS_STOPPED),
                          (g.target_reached, SystemState.TARGET_POS_REACHED),
                          (g.grasp == "holding", SystemState.FORCECNTL_MODE),
                          (g.fast_stop, SystemState.FAST_STOP), (g.cmd_failure, SystemState.CMD_FAILURE)):
            if cond:
                s |= bit
        return s

    # mechanics tick ----------------------------------------------------------------------------
    def _end_motion(self, status: int) -> None:
        m, self._motion = self._motion, None
        if m is None:
            return
        if status != Status.SUCCESS:
            self._g.cmd_failure = status != Status.CMD_ABORTED
        if self._conn is not None and m.connection == self.connections:
            self._reply(m.kind, status, b"", m.fault, first=False)

    def _tick(self) -> None:
        now = self.clock.now()
        r = self._reading = self.mechanics.update(now)
        g, m = self._g, self._motion
        if m is not None:
            reached = r.arrived
            if m.kind is CMD.GRASP:
                if r.contact:
                    g.grasp = "holding"
                    self._end_motion(Status.SUCCESS)
                elif reached:
                    g.grasp = "no_part"
                    self._end_motion(Status.CMD_FAILED)
            elif r.blocked:
                closing = self._goal < r.width_mm
                g.blocked_minus, g.blocked_plus = closing, not closing
                if m.stop_on_block:
                    self.mechanics.halt(now)
                    g.axis_stopped = True
                g.grasp = "idle"
                self._end_motion(Status.AXIS_BLOCKED)
            elif reached:
                g.target_reached = True
                if m.kind is CMD.HOMING:
                    g.referenced = True
                g.grasp = "idle"
                self._end_motion(Status.SUCCESS)
        elif g.grasp == "holding" and not r.contact:
            g.grasp = "part_lost"
            self.mechanics.halt(now)
        self._push_updates(now)

    def _push_updates(self, now: float) -> None:
        if self._conn is None:
            return
        for c, sub in list(self._g.subs.items()):
            u = sub.update
            if u.periodic and now - sub.last_sent < u.period_ms / 1000.0:
                continue
            value = self._value(c)
            if u.on_change and value == sub.last_value:
                if u.periodic:
                    sub.last_sent = now
                continue
            sub.last_sent, sub.last_value = now, value
            self.pushed += 1
            self._reply(c, Status.SUCCESS, value)


def main(argv: list[str] | None = None) -> int:
    """Serve on 127.0.0.1 until Ctrl-C, printing each command."""
    ap = argparse.ArgumentParser(prog="python -m hil_fixtures.wsg50",
                                 description="WSG 50 gripper emulator (binary frames over TCP, loopback only)")
    ap.add_argument("--port", type=int, default=wp.DEFAULT_PORT, help="TCP port (default 1000; 0 = any free)")
    ap.add_argument("--object-width-mm", type=float, default=None,
                    help="width of a rigid object between the jaws (default: none, grasps find no part)")
    ap.add_argument("--not-referenced", action="store_true", help="start unreferenced: motion needs homing first")
    ap.add_argument("--width-mm", type=float, default=None,
                    help="where the jaws start (default: open when referenced, mid-stroke when not)")
    args = ap.parse_args(argv)
    if args.width_mm is not None and not 0.0 <= args.width_mm <= DEFAULT_LIMITS.stroke:  # NaN too
        ap.error(f"--width-mm must be in [0, {DEFAULT_LIMITS.stroke:g}] mm (the stroke), got {args.width_mm}")

    def show(ev: Wsg50Event) -> None:
        if ev.name in ("OPENING", "SPEED", "FORCE", "GRASPING_STATE", "SYSTEM_STATE") and ev.args == (False, False, 0):
            return  # plain queries would flood the terminal
        print(f"{ev.t:12.3f} {ev.name:<18} {ev.args!s:<36} {ev.status}{' [' + ev.fault + ']' if ev.fault else ''}",
              flush=True)

    stop = stop_event_on_signals()
    with Wsg50Emulator(port=args.port, object_width_mm=args.object_width_mm, referenced=not args.not_referenced,
                       width_mm=args.width_mm, on_event=show) as emu:
        print(f"WSG 50 emulator on {emu.url}; use url=\"{emu.url}\" (or host=\"127.0.0.1\" port={emu.port}); "
              "Ctrl-C stops it", flush=True)
        while emu.running and not stop.wait(0.5):
            pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
