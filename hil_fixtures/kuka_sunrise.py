"""Emulator of a KUKA Sunrise server (KST style + semgpbd extensions) on a loopback TCP port,
backed by the pybullet iiwa of :mod:`semgpbd_sim`, run in wall-clock real time.

It speaks :mod:`semgpbd_kuka.sunrise_protocol` with the reply and thread rules of the KST 1.7
LTS server (docs/protocols/kuka-sunrise.md): ASCII lines ended by LF, CR or CRLF, ``_``-
separated numbers in Java ``Double.toString`` form, ``done``/``nak``/``interrupted`` acks,
PTP acked twice, no reply to ``jf_``/``DcSeCar_``/``end``/unknown commands. The commands of
KST's socket-reader thread (``jf_``, ``end``, ``jp*``, ``vel*``, ``cArtixanPosition*``,
``stopDirectServoJoints``, ``DcSe*``, ``getJointsPositions``, ``blueOn``/``blueOff``,
``pin*on``/``off``, ``getPin*``) and the ``sg`` extensions are answered in every mode; those of
its main loop (``TFtrans_``, ``startDirectServoJoints``, ``stDcEEf_``, ``handGuiding``,
``doPTP*``, ``jRelVel_``, ``Torques_*``, ``Eef_*``, ``startSmartImpedneceJoints``) are not
answered while the main loop is busy: in a servo mode (joint/Cartesian DirectServo, the
impedance servo, gravity compensation), a PTP or a ``handGuiding`` session (counted in
``main_loop_unanswered``). ``stopDirectServoJoints`` ends every servo mode (joint, Cartesian,
the impedance servo, gravity compensation) and answers ``done``. ``jpEEfP_``/``DcSeCarEEfP_``
answer the 6-value pose of the tool frame, ``jpEEfFrelEEF_``/``DcSeCarEEfFrelEEF_`` and
``Eef_force`` the force in the tool frame; ``legacy_eefp_force=True`` makes ``EEfP`` answer
the 3-value force as KST servers before May 2019 did. The flange I/O (``blueOn``, ``pin1on`` …
``done``; ``getPin*`` ``1`` and an empty line, the flangeless build) and ``cArtixanPosition*``
(``done``) are answered; ``TFtrans_x_y_z_a_b_c_`` attaches a translational tool (``done``;
``nak`` for a rotation, which the emulator does not model, or not six numbers). KST commands the
emulator does not model (``doPTPinCS*``, ``startSmartImpedneceJoints``, ``velJDC*`` …) answer
``nak`` (``unsupported_commands``). The tool frame (``TFtrans_`` or ``sgTcp_``, the flange until
then) is the frame of ``Eef_pos``, the ``DcSeCar`` targets and the end-effector replies, as
KST's default motion frame. One client at a time: a second connection is closed at once (the
KST server would leave it unaccepted); when the client leaves the arm holds position and the
emulator accepts the next one (the KST server ends instead). ``accept_timeout_s=60`` makes it
stop listening when nobody connected in time, like KST.

The simulation: an ``arm/sim-iiwa`` and a ``gripper/sim-wsg50`` of their own
:class:`~semgpbd_sim.world.SimWorld` (named ``kuka-emu-<n>``, optionally with the wiring
test-bed, ``scene="wiring"``), on a SimClock that the emulator thread advances with the wall
clock (the sim runs ~10× faster than real time, so it keeps up; when it falls more than
``max_lag_s`` (5 ms) behind, the lag is dropped, not caught up in a burst, and counted in
``slips`` / ``slipped_s``). The thread owns pybullet:
every look at or change of the world from outside goes through it
(:meth:`sim_state`, :meth:`apply_hand_force`, :meth:`gripper_command`, :meth:`gripper_state`,
:meth:`scene_report`). Server modes: ``idle`` (position hold), ``ci`` (impedance servo),
``gc`` (gravity compensation), ``joint_servo``, ``cart_servo``, ``ptp``, ``hand_guiding``.
The damping ratios ζ of ``sgCi`` become D = 2ζ√(K m) with ``apparent_mass`` (the mass model of
the emulated controller; the backend's default is the same). Joint modes run a joint PD on top of
the sim rig's gravity compensation.

Faults (``inject(kind, count=1, skip=0, match=(...), **params)``; by default they apply to every
command the emulator knows, by the command's name: ``sgCi``, ``sgState``, ``jp``, ``doPTPinJS`` …):

================  ===================================================================
kind              effect on the matching command
================  ===================================================================
``drop``          the connection is closed on receiving it: not executed, no reply
``garble``        executed; the reply is replaced by ``data`` (default a line with
                  non-printable bytes), or preceded by it with ``replace=False``
``delay``         executed; the reply comes ``delay_s`` s late (default 1.0; later replies
                  queue behind it, the physics keeps running)
``nak``           refused: ``nak``, not executed
``interrupted``   a PTP stops half-way and its second ack is ``interrupted``; any other
                  command is executed and answered ``interrupted``
``no_reply``      executed; no reply
``mute``          executed; from then on nothing is answered (:meth:`unmute` ends it)
================  ===================================================================

By hand: ``python -m hil_fixtures.kuka_sunrise [--port 30001] [--scene wiring]`` serves until
Ctrl-C; point the backend at it with ``--set 'devices.arm.backend="kuka-sunrise"' --set
'devices.arm.options.host="127.0.0.1"' --set 'devices.arm.options.port=30001'``.
"""

from __future__ import annotations

import argparse
import itertools
import math
import select
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from semgpbd.clock import SimClock
from semgpbd.errors import DeviceTimeoutError, ProtocolError
from semgpbd_kuka import sunrise_protocol as sp

from hil_fixtures.emulator_base import TcpEmulator
from hil_fixtures.faults import FaultPlan
from hil_fixtures.signals import stop_event_on_signals

__all__ = ["SunriseEvent", "KukaSunriseEmulator", "EmulatorGripper", "FAULTS", "JavaSunriseServer",
           "build_java_server", "JAVA_SERVER_DIR", "main"]

FAULTS = ("drop", "garble", "delay", "nak", "interrupted", "no_reply", "mute")
_GARBAGE = b"\x00\xff\x07 garbled reply \x7f\n"
_DEFAULT_MASS = (5.0, 5.0, 5.0, 0.05, 0.05, 0.05)
#: KUKA LBR iiwa 7 R800 joint speed limits (rad/s): 98, 98, 100, 130, 140, 180, 180 deg/s
_VMAX = np.radians([98.0, 98.0, 100.0, 130.0, 140.0, 180.0, 180.0])
_KP = np.array([600.0, 600.0, 400.0, 400.0, 100.0, 50.0, 30.0])    # joint PD (N·m/rad)
_KD = np.array([40.0, 40.0, 25.0, 25.0, 5.0, 3.0, 2.0])            # (N·m·s/rad)
_STIFF_HOLD = (5000.0, 5000.0, 5000.0, 300.0, 300.0, 300.0)
_KST_QUERIES = ("getJointsPositions", "Eef_pos", "Eef_force", "Eef_moment", "Torques_ext_J", "Torques_m_J")
#: modes in which KST's main loop is busy (a servo loop, a blocking PTP or hand-guiding session)
_MAIN_BUSY = ("ci", "gc", "joint_servo", "cart_servo", "hand_guiding", "ptp")
#: modes stopDirectServoJoints ends (every servo flag of the server)
_SERVO_MODES = ("ci", "gc", "joint_servo", "cart_servo")
_FLANGE_OUT = ("blueOn", "blueOff", "pin1on", "pin1off", "pin2on", "pin2off", "pin11on", "pin11off",
               "pin12on", "pin12off")
_FLANGE_IN = ("getPin3", "getPin4", "getPin10", "getPin13", "getPin16")
#: what a servo-mode query answers (KST 1.7: EEfP the pose, EEfFrelEEF the force)
_SERVO_QUERY = {"jpExT": "Torques_ext_J", "jpMT": "Torques_m_J", "jpEEfP": "Eef_pos", "jpJP": "getJointsPositions",
                "jpEEfFrelEEF": "Eef_force", "DcSeCarExT": "Torques_ext_J", "DcSeCarMT": "Torques_m_J",
                "DcSeCarEEfP": "Eef_pos", "DcSeCarJP": "getJointsPositions", "DcSeCarEEfFrelEEF": "Eef_force"}
_SEQ = itertools.count(1)


@dataclass(frozen=True)
class SunriseEvent:
    """A command line at sim time ``t`` (s): ``cmd`` its name, ``values`` its numbers,
    ``mode`` the server mode after it, ``reply`` what was answered (``done``, ``nak``,
    ``state``, ``numbers``, ``none``, or the fault applied)."""

    t: float
    cmd: str
    values: tuple[float, ...]
    mode: str
    reply: str


class KukaSunriseEmulator(TcpEmulator[SunriseEvent]):
    """The Sunrise server on ``tcp://127.0.0.1:PORT`` (see the module docstring)."""

    title = "KUKA Sunrise emulator"
    what = "kuka sunrise emulator"
    backlog = 2  # one client at a time (KST); a second is accepted and refused
    thread_name = "kuka-sunrise-emulator"

    def __init__(self, *, port: int = 0, scene: str = "none", model: str = "iiwa", world: str | None = None,
                 start_q=None, apparent_mass=_DEFAULT_MASS, accept_timeout_s: float | None = None,
                 max_lag_s: float = 0.005, hand_guiding_s: float | None = None, build_timeout_s: float = 60.0,
                 legacy_eefp_force: bool = False,
                 on_event: Callable[[SunriseEvent], None] | None = None) -> None:
        if scene not in ("none", "wiring"):
            raise ValueError(f"scene must be 'none' or 'wiring', got {scene!r}")
        self._sim_clock = SimClock()
        super().__init__(port=port, clock=self._sim_clock, faults=FaultPlan(FAULTS, sp.KNOWN_COMMANDS), on_event=on_event)
        self.scene_name, self.model = scene, model
        self.world_name = world or f"kuka-emu-{next(_SEQ)}"
        self._start_q = start_q
        self.apparent_mass = np.asarray(apparent_mass, dtype=float)
        self.accept_timeout_s = accept_timeout_s
        self.max_lag_s = float(max_lag_s)
        self.hand_guiding_s = hand_guiding_s
        self.build_timeout_s = build_timeout_s
        #: jpEEfP_/DcSeCarEEfP_ answer the 3-value force (KST before May 2019), not the pose
        self.legacy_eefp_force = bool(legacy_eefp_force)
        self.main_loop_unanswered = 0
        self.unsupported_commands = 0
        self._eef_target: tuple[float, ...] | None = None     # cArtixanPosition_
        self._reader = sp.LineReader()
        self._out: list[tuple[float, bytes]] = []
        self._calls: list[tuple[Callable[[], Any], dict, threading.Event]] = []
        self._ready = threading.Event()
        self._build_error: BaseException | None = None
        self.arm = None        # the SimIiwa (use only through the thread-safe hooks)
        self.gripper = None
        self.mode = "idle"
        self.muted = False
        self.refused_connections = 0
        self.unknown_commands = 0
        self.bad_lines = 0
        self.slips = 0
        self.accept_timed_out = False
        self._jrelvel = 0.2
        self._jpos: np.ndarray | None = None
        self._joint_target: np.ndarray | None = None
        self._joint_goal: np.ndarray | None = None
        self._ptp: dict | None = None
        self._hg_until: float | None = None
        self._gains: tuple[np.ndarray, np.ndarray] | None = None   # K, ζ of the impedance servo
        self.last_state: dict[str, Any] | None = None

    # lifecycle -------------------------------------------------------------------------
    def _open_transport(self) -> None:
        super()._open_transport()
        with _RUNNING_LOCK:
            _RUNNING[self.port] = self

    def start(self):
        if self._thread is not None:
            return self
        super().start()
        if not self._ready.wait(self.build_timeout_s):
            self.stop()
            raise RuntimeError(f"the {self.title} did not build its simulation within {self.build_timeout_s} s")
        if self._build_error is not None:
            err = self._build_error
            self.stop()
            self.errors.clear()
            raise RuntimeError(f"the {self.title} could not build its simulation: {err}") from err
        return self

    def _close_transport(self) -> None:
        with _RUNNING_LOCK:
            if _RUNNING.get(self.port) is self:
                del _RUNNING[self.port]
        super()._close_transport()

    @property
    def slipped_s(self) -> float:
        """Wall time (s) the physics fell behind and dropped (``slips`` times), in total."""
        return getattr(self, "_slip", 0.0)

    # the thread ------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            self._build()
        except BaseException as exc:
            self._build_error = exc
            self._ready.set()
            return
        self._ready.set()
        try:
            super()._run()
        finally:
            self._teardown()

    def _build(self) -> None:
        from semgpbd_sim.arm import SimIiwa, SimPanda
        from semgpbd_sim.gripper import SimWsg50

        cls = {"iiwa": SimIiwa, "panda": SimPanda}[self.model]
        self.arm = cls(world=self.world_name, scene=self.scene_name, clock=self._sim_clock, start_q=self._start_q)
        self.arm.open()
        try:
            self.gripper = SimWsg50(world=self.world_name, scene=self.scene_name, clock=self._sim_clock,
                                    arm=self.model)
            self.gripper.open()
            self.arm.set_tcp_offset((0.0, 0.0, 0.0))   # KST's frame until sgTcp: the flange
            self._rig = self.arm.rig
            self._friction = (self._rig.friction_nm, self._rig.viscous_nms)
            self.arm.world.add_controller(self)         # after the rig: its pre_step may override
            self._hold()
        except BaseException:
            self.arm.close()
            raise
        self._t0_wall = time.monotonic()
        self._slip = 0.0
        self._accept_deadline = None if self.accept_timeout_s is None else self._t0_wall + self.accept_timeout_s

    def _teardown(self) -> None:
        for dev in (self.gripper, self.arm):
            try:
                if dev is not None:
                    dev.close()
            except Exception as exc:  # pragma: no cover - reported by the fixture
                self.errors.append(exc)

    def _advance(self) -> None:
        wall = time.monotonic() - self._t0_wall - self._slip
        lag = wall - self._sim_clock.now()
        if lag > self.max_lag_s:
            self._slip += lag - self.max_lag_s
            self.slips += 1
            lag = self.max_lag_s
        if lag >= 1e-3:
            self._sim_clock.advance(min(lag, 0.002))   # short chunks: select() lets the client have the GIL in between
            self.arm.world.advance_to(self._sim_clock.now())
            self._after_physics()

    def _step(self) -> None:
        with self._lock:
            controls, self._controls = self._controls, []
            calls, self._calls = self._calls, []
        for action, done in controls:
            self._apply_control(action)
            done.set()
        for fn, box, done in calls:
            try:
                box["value"] = fn()
            except BaseException as exc:  # handed back to the caller
                box["error"] = exc
            done.set()
        self._advance()
        self._flush_out()
        if self._accept_deadline is not None and self._conn is None and self._server is not None \
                and self.connections == 0 and time.monotonic() > self._accept_deadline:
            self._server.close()
            self._server = None
            self.accept_timed_out = True
        watched = [self._wake_r] + [s for s in (self._server, self._conn) if s is not None]
        ready, _, _ = select.select(watched, [], [], 0.001)
        if self._wake_r in ready:
            import os

            os.read(self._wake_r, 1024)
        self._serve(ready)

    def _call(self, fn: Callable[[], Any], timeout: float = 10.0) -> Any:
        if not self.running:
            raise RuntimeError(f"the {self.title} is not running; call start() first")
        box: dict = {}
        done = threading.Event()
        with self._lock:
            self._calls.append((fn, box, done))
        self._poke()
        if not done.wait(timeout):
            raise TimeoutError(f"{self.what} did not run the call within {timeout} s")
        if "error" in box:
            raise box["error"]
        return box.get("value")

    # thread-safe hooks -------------------------------------------------------------------
    def sim_state(self) -> dict[str, Any]:
        """The simulated arm now: ``q``, ``dq``, ``tcp_position`` (m), ``tcp_orientation``
        (x, y, z, w), ``wrench`` (TCP, base frame), ``tau_ext``, ``flange_position``,
        ``flange_orientation``, ``setpoint`` (position, quaternion, K, D), ``sim_mode``, ``mode``."""
        def read():
            st = self.arm.state()
            fl_p, fl_q = self._flange()
            return {"q": st.q, "dq": st.dq, "tcp_position": st.tcp.position, "tcp_orientation": st.tcp.orientation,
                    "wrench": st.wrench, "tau_ext": self._tau_ext(st), "flange_position": fl_p,
                    "flange_orientation": fl_q, "setpoint": self._rig.setpoint, "sim_mode": st.mode.value,
                    "mode": self.mode, "t": self._sim_clock.now()}
        return self._call(read)

    def apply_hand_force(self, force_xyz_N, torque_xyz_Nm=(0.0, 0.0, 0.0)) -> None:
        """A hand pushing the tool at the TCP (N, N·m, base frame) until changed."""
        self._call(lambda: self.arm.apply_hand_force(force_xyz_N, torque_xyz_Nm))

    @property
    def scene(self):
        """The wiring test-bed (:class:`~semgpbd_sim.wiring_scene.WiringScene`) or None; read it
        through :meth:`scene_report` while the emulator runs."""
        w = None if self.arm is None or not self.arm.is_open else self.arm.world
        return None if w is None else w.scene

    def scene_report(self) -> dict[str, Any] | None:
        """The scene monitor's report (inserted, gates_passed, peak_force_n …) or None."""
        return self._call(lambda: None if self.scene is None else self.scene.report())

    def reset_scene(self, dx: float = 0.0, dy: float = 0.0) -> None:
        """Displace the insertion hole T4 (m) and restart the scene monitor."""
        def do():
            if self.scene is None:
                raise RuntimeError("the emulator has no scene; start it with scene='wiring'")
            self.scene.displace(dx, dy)
            self.scene.reset_monitor()
        self._call(do)

    _GRIPPER_ACTIONS = ("home", "move", "grasp", "release", "stop")
    _MOVING = ("grasping", "releasing", "positioning")

    def gripper_command(self, action: str, *args: float, wait: bool = True, timeout: float = 10.0):
        """Run the sim gripper's ``action`` (``home``, ``move(width, speed)``,
        ``grasp(width, speed, force)``, ``release(width, speed)``, ``stop``) in the emulator's
        world. The motion starts on the emulator's thread and runs in real time; with ``wait``
        this waits (wall clock, up to ``timeout`` s) until it ends and returns the gripper state."""
        if action not in self._GRIPPER_ACTIONS:
            raise ValueError(f"gripper action must be one of {self._GRIPPER_ACTIONS}, got {action!r}")

        def begin():
            fn = getattr(self.gripper, action)
            if action == "stop":
                return fn()
            try:
                fn(*args, timeout=0.0)   # starts the motion; the world then runs it in real time
            except DeviceTimeoutError:
                pass
        self._call(begin)
        if not wait:
            return None
        deadline = time.monotonic() + timeout
        while True:
            st = self.gripper_state()
            if st.grasp.value not in self._MOVING:
                return st
            if time.monotonic() > deadline:
                raise DeviceTimeoutError(f"sim gripper {action} did not finish within {timeout} s ({st})")
            time.sleep(0.01)

    def gripper_state(self):
        """The sim gripper's :class:`~semgpbd.drivers.gripper.GripperState`."""
        return self._call(self.gripper.state)

    def drop_connection(self, timeout: float = 1.0) -> None:
        """Close the current client's connection now."""
        self._control("drop", timeout, "drop the connection")

    def end_hand_guiding(self) -> None:
        """End a KST ``handGuiding`` session (the flange button): it is acknowledged ``done``."""
        self._call(self._end_hand_guiding)

    def unmute(self) -> None:
        self._call(lambda: setattr(self, "muted", False))

    def servo_events(self) -> list[SunriseEvent]:
        """The logged ``sgCi`` commands."""
        return [e for e in self.log if e.cmd == "sgCi"]

    # sockets ---------------------------------------------------------------------------
    def _reset_connection(self, *, had_client: bool) -> None:
        self._out.clear()
        self._reader.reset()
        self.muted = False
        if not had_client:
            return
        if self.arm is not None and self.arm.is_open and self.mode != "idle":
            self._hold()   # the client left: stop every motion, hold position

    def _serve(self, ready: list) -> None:
        # the current client first: a client that closed and reconnects has its EOF (and its
        # last commands) handled before the new connection is looked at
        if self._conn is not None and self._conn in ready:
            self._serve_conn()
        if self._server is not None and self._server in ready:
            if self._conn is not None:   # one client only
                conn, _ = self._server.accept()
                self.refused_connections += 1
                conn.close()
            else:
                self._conn = self._accept_client()

    def _serve_conn(self) -> None:
        data = self._receive()
        if not data:
            return
        self._reader.feed(data)
        while self._conn is not None and not self._stop.is_set():
            try:
                line = self._reader.next_line()
            except ProtocolError:
                self.bad_lines += 1
                continue
            if line is None:
                break
            self._handle(line)

    def _reply(self, data: bytes, delay_s: float = 0.0) -> None:
        if self.muted or self._conn is None:
            return
        due = time.monotonic() + delay_s
        if self._out:
            due = max(due, self._out[-1][0])
        if due <= time.monotonic() and not self._out:
            self._send_bytes(data)
        else:
            self._out.append((due, data))

    def _flush_out(self) -> None:
        now = time.monotonic()
        while self._out and self._out[0][0] <= now:
            _, data = self._out.pop(0)
            self._send_bytes(data)

    # commands --------------------------------------------------------------------------
    def _handle(self, line: str) -> None:
        name = sp.command_name(line)
        fault = self.faults.take(name)
        kind = fault.kind if fault else None
        values: tuple[float, ...] = ()
        if kind == "drop":
            self._emit(SunriseEvent(self._sim_clock.now(), name, values, self.mode, "drop"))
            self._close_conn()
            return
        if kind == "nak":
            self._emit(SunriseEvent(self._sim_clock.now(), name, values, self.mode, "nak"))
            self._reply(b"nak\n")
            return
        if kind == "mute":
            self.muted = True
        replies: list[bytes] = []
        try:
            values, replies = self._execute(name, line, interrupted=kind == "interrupted")
            outcome = "none" if not replies else replies[0].decode("ascii", "replace").strip()[:12]
        except _Refuse as exc:
            replies, outcome = [b"nak\n"], f"nak: {exc}"
        except ProtocolError:
            replies, outcome = [b"nak\n"], "nak: malformed"
        self._emit(SunriseEvent(self._sim_clock.now(), name, values, self.mode, kind or outcome))
        if kind in ("no_reply", "mute"):
            return
        if kind == "interrupted" and name != "doPTPinJS":
            replies = [b"interrupted\n"]
        for i, r in enumerate(replies):
            if i == 0 and kind == "garble":
                data = bytes(fault.params.get("data", _GARBAGE))
                if fault.params.get("replace", True):
                    r = data
                else:
                    self._reply(data)
            self._reply(r, float(fault.params.get("delay_s", 1.0)) if kind == "delay" else 0.0)

    def _numbers(self, line: str, n: int) -> tuple[float, ...]:
        body = line.split("_", 1)[1] if "_" in line else ""
        return sp.parse_numbers(body, n, what=f"{sp.command_name(line)} argument list")

    def _execute(self, name: str, line: str, *, interrupted: bool) -> tuple[tuple[float, ...], list[bytes]]:
        done = [b"done\n"]
        thread = sp.kst_thread(line)
        if thread is None:
            self.unknown_commands += 1
            return (), []                           # unknown commands get no reply
        if thread == "main" and self.mode in _MAIN_BUSY:
            self.main_loop_unanswered += 1          # KST's main loop runs the servo: nobody answers
            return (), []
        if name in _KST_QUERIES:
            return (), [self._kst_query(name)]
        if name in _FLANGE_OUT:
            return (), done                         # the flangeless build: nothing to switch
        if name in _FLANGE_IN:
            return (), [b"1\n\n"]                   # '1' and an empty line, as KST's flangeless build
        if name.startswith("cArtixanPosition"):
            try:
                self._eef_target = self._numbers(line, 6)
            except ProtocolError:
                pass                                # KST acks it whatever it parsed
            return self._eef_target or (), done
        if name == "TFtrans":
            v = self._numbers(line, 6)
            if any(abs(a) > 1e-9 for a in v[3:]):
                raise _Refuse("the emulator models a translational tool only (A, B, C must be 0)")
            off = np.array(v[:3]) / 1000.0
            if not np.linalg.norm(off) <= 1.0:
                raise _Refuse("tool farther than 1 m from the flange")
            self.arm.set_tcp_offset(off)
            if self.mode == "idle":
                self._hold()
            return v, done
        if name == "sgVersion":
            return (), [f"{sp.EXTENSION_VERSION}_{sp.DOF}_\n".encode()]
        if name == "sgState":
            return (), [self._state_line()]
        if name == "sgTcp":
            v = self._numbers(line, 3)
            off = np.array(v) / 1000.0
            if not np.linalg.norm(off) <= 1.0:
                raise _Refuse("TCP farther than 1 m from the flange")
            self.arm.set_tcp_offset(off)
            if self.mode == "idle":
                self._hold()
            return v, done
        if name == "sgCiStart":
            v = self._numbers(line, 13)
            k, z = self._check_gains(v[:6], v[6:12])
            self._leave_joint_modes()
            self.arm.set_mode("replay")
            self._gains = (k, z)
            st = self.arm.state()
            self.arm.command(st.tcp, k, self._damping(k, z))
            self.mode = "ci"
            return v, done
        if name == "sgCi":
            v = self._numbers(line, 18)
            if self.mode != "ci":
                raise _Refuse(f"sgCi outside the impedance servo (mode {self.mode}); send sgCiStart first")
            k, z = self._check_gains(v[6:12], v[12:18])
            pose = sp.frame_to_pose(v[:6])
            cur = self.arm.state().tcp.position
            if np.linalg.norm(pose.position - cur) > 0.2:
                raise _Refuse("target more than 200 mm from the TCP")
            self._gains = (k, z)
            self.arm.command(pose, k, self._damping(k, z))
            return v, [self._state_line()]
        if name == "sgCiStop":
            if self.mode == "ci":
                self._hold()
            return (), done
        if name == "sgGcOn":
            self._leave_joint_modes()
            self.arm.set_mode("kinesthetic")
            self.mode = "gc"
            return (), done
        if name == "sgGcOff":
            if self.mode == "gc":
                self._hold()
            return (), done
        if name == "jRelVel":
            v = self._numbers(line, 1)
            if not 0.0 < v[0] <= 1.0:
                raise _Refuse("jRelVel outside (0, 1]")
            self._jrelvel = v[0]
            return v, done
        if name in ("jp", "jf", "jpExT", "jpMT", "jpEEfP", "jpJP", "jpEEfFrelEEF"):
            v = self._numbers(line, 7)
            q = self._check_joints(v)
            if self.mode == "joint_servo":
                self._joint_goal = q
            else:
                self._jpos = q
            reply = done if name == "jp" else [] if name == "jf" else [self._servo_query(name)]
            return v, reply
        if name == "startDirectServoJoints":
            self._enter_joint_mode("joint_servo")
            return (), done
        if name == "stopDirectServoJoints":
            if self.mode in _SERVO_MODES:           # ends every servo mode, joint or Cartesian
                self._hold()
            return (), done
        if name == "doPTPinJS":
            if self._jpos is None:
                raise _Refuse("doPTPinJS without a jp_ target")
            self._start_ptp(self._jpos, interrupted)
            return (), done       # the second ack comes on arrival (_after_physics)
        if name == "stDcEEf":
            self._leave_joint_modes()
            self.arm.set_mode("replay")
            self._gains = (np.array(_STIFF_HOLD), np.full(6, 1.0))
            self.mode = "cart_servo"
            return (), done
        if name in ("DcSeCar", "DcSeCarExT", "DcSeCarMT", "DcSeCarEEfP", "DcSeCarJP", "DcSeCarEEfFrelEEF"):
            v = self._numbers(line, 6)
            if self.mode == "cart_servo":           # the target is the tool frame (KST's default motion frame)
                k, z = self._gains
                self.arm.command(sp.frame_to_pose(v), k, self._damping(k, z))
            return v, [] if name == "DcSeCar" else [self._servo_query(name)]
        if name == "handGuiding":
            self._leave_joint_modes()
            self.arm.set_mode("kinesthetic")
            self.mode = "hand_guiding"
            self._hg_until = None if self.hand_guiding_s is None else self._sim_clock.now() + self.hand_guiding_s
            return (), []         # acked when the session ends (end_hand_guiding / hand_guiding_s)
        if name == "end":
            self._hold()
            self._close_conn()
            return (), []
        if name.startswith(("pin", "getPin", "jp", "DcSe", "Torques", "sg")):
            self.unknown_commands += 1              # a prefix KST takes but no command it answers
            return (), []
        self.unsupported_commands += 1              # a KST command the emulator does not model
        raise _Refuse(f"{name} is not emulated")

    # modes -----------------------------------------------------------------------------
    def _hold(self) -> None:
        """Position hold (no motion running): stiff, at the current pose."""
        self._leave_joint_modes()
        self.arm.set_mode("replay")
        st = self.arm.state()
        k = np.array(_STIFF_HOLD)
        self._gains = (k, np.full(6, 0.7))
        self.arm.command(st.tcp, k, self._damping(*self._gains))
        self.mode = "idle"

    def _leave_joint_modes(self) -> None:
        if self._joint_target is not None:
            self._rig.set_friction(*self._friction)     # the kinesthetic mode's joint friction again
        self._joint_target = self._joint_goal = None
        self._ptp = None
        self._hg_until = None

    def _enter_joint_mode(self, mode: str) -> None:
        self._leave_joint_modes()
        self.arm.set_mode("kinesthetic")   # the rig compensates gravity; pre_step adds the joint PD
        self._rig.set_friction(0.0, 0.0)   # position control: no simulated hand-guiding friction
        q = self.arm.state().q
        self._joint_target = q.copy()
        self._joint_goal = q.copy()
        self.mode = mode

    def _start_ptp(self, goal: np.ndarray, interrupted: bool) -> None:
        self._enter_joint_mode("ptp")
        q0 = self._joint_target.copy()
        dur = max(0.1, float(np.max(np.abs(goal - q0) / (self._jrelvel * _VMAX))))
        self._ptp = {"q0": q0, "q1": goal.copy(), "t0": self._sim_clock.now(), "dur": dur,
                     "stop_at": 0.5 if interrupted else None}

    def _end_hand_guiding(self) -> None:
        if self.mode == "hand_guiding":
            self._hold()
            self._reply(b"done\n")

    def _after_physics(self) -> None:
        t = self._sim_clock.now()
        if self._ptp is not None:
            ptp = self._ptp
            a = min(1.0, (t - ptp["t0"]) / ptp["dur"])
            if ptp["stop_at"] is not None and a >= ptp["stop_at"]:
                self._ptp = None
                self._hold()
                self._reply(b"interrupted\n")
                return
            s = 0.5 - 0.5 * math.cos(math.pi * a)
            self._joint_target = ptp["q0"] + s * (ptp["q1"] - ptp["q0"])
            if a >= 1.0:
                q = self.arm.state().q
                if np.max(np.abs(q - ptp["q1"])) < 0.01 or t - ptp["t0"] > ptp["dur"] + 1.0:
                    self._ptp = None
                    self._enter_joint_mode("idle")   # hold the joints where the PTP ended
                    self._joint_target = ptp["q1"].copy()
                    self._reply(b"done\n")
        elif self.mode == "joint_servo" and self._joint_goal is not None:
            step = _VMAX * 0.01     # DirectServo: the target is reached at most at full joint speed
            self._joint_target = self._joint_target + np.clip(self._joint_goal - self._joint_target, -step, step)
        if self._hg_until is not None and t >= self._hg_until:
            self._end_hand_guiding()

    def pre_step(self) -> None:
        """Joint modes: a joint PD on top of the rig's kinesthetic torques (its gravity and
        Coriolis compensation; pybullet adds up the torques set in one step)."""
        if self._joint_target is None:
            return
        from semgpbd_sim.world import p

        rig, cid = self._rig, self.arm.world.client
        js = p.getJointStates(rig.body, rig.arm_joints, physicsClientId=cid)
        q = np.array([s[0] for s in js])
        dq = np.array([s[1] for s in js])
        tau = np.clip(_KP * (self._joint_target - q) - _KD * dq, -rig.effort, rig.effort)
        p.setJointMotorControlArray(rig.body, rig.arm_joints, p.TORQUE_CONTROL, forces=tau.tolist(),
                                    physicsClientId=cid)

    # values ------------------------------------------------------------------------------
    def _check_gains(self, k, z) -> tuple[np.ndarray, np.ndarray]:
        k, z = np.array(k), np.array(z)
        if np.any(k < 0) or np.any(k[:3] > sp.TRANSLATIONAL_STIFFNESS_MAX) or np.any(k[3:] > sp.ROTATIONAL_STIFFNESS_MAX):
            raise _Refuse(f"stiffness {k.tolist()} outside Sunrise's 0..5000 N/m, 0..300 N·m/rad")
        if np.any(z < sp.DAMPING_RATIO_MIN) or np.any(z > sp.DAMPING_RATIO_MAX):
            raise _Refuse(f"damping ratio {z.tolist()} outside 0.1..1.0")
        return k, z

    def _check_joints(self, v) -> np.ndarray:
        q = np.array(v)
        rig = self._rig
        if np.any(q < rig.lower) or np.any(q > rig.upper):
            raise _Refuse("joint target outside the joint limits")
        return q

    def _damping(self, k: np.ndarray, z: np.ndarray) -> np.ndarray:
        return 2.0 * z * np.sqrt(k * self.apparent_mass)

    def _flange(self) -> tuple[np.ndarray, np.ndarray]:
        from semgpbd_sim.world import p

        ls = p.getLinkState(self._rig.body, self._rig.flange_link, computeForwardKinematics=1,
                            physicsClientId=self.arm.world.client)
        return np.array(ls[4]), np.array(ls[5])

    def _tau_ext(self, st) -> np.ndarray:
        """τ_ext = Jᵀ w: the joint torques the external wrench at the TCP causes."""
        from semgpbd_sim.world import p

        rig = self._rig
        js = p.getJointStates(rig.body, rig._movable, physicsClientId=self.arm.world.client)
        q = [s[0] for s in js]
        z = [0.0] * len(q)
        jl, ja = p.calculateJacobian(rig.body, rig.flange_link, rig.tcp_offset.tolist(), q, z, z,
                                     physicsClientId=self.arm.world.client)
        J = np.array(jl + ja)[:, :7]
        return J.T @ st.wrench

    def _state_line(self) -> bytes:
        st = self.arm.state()
        frame = sp.pose_to_frame(st.tcp)
        tau = self._tau_ext(st)
        #: the sim values the last state line was made of (tests compare the backend's reading)
        self.last_state = {"q": st.q, "tcp_position": st.tcp.position, "tcp_orientation": st.tcp.orientation,
                           "wrench": st.wrench, "tau_ext": tau, "t": self._sim_clock.now()}
        return sp.SunriseState(tuple(st.q), tuple(frame), tuple(tau), tuple(st.wrench[:3]),
                               tuple(st.wrench[3:])).encode()

    def _servo_query(self, name: str) -> bytes:
        q = _SERVO_QUERY[name]
        if q == "Eef_pos" and self.legacy_eefp_force:
            q = "Eef_force"                          # KST before May 2019
        return self._kst_query(q)

    def _kst_query(self, name: str) -> bytes:
        st = self.arm.state()
        if name == "getJointsPositions":
            vals = st.q
        elif name in ("Torques_ext_J",):
            vals = self._tau_ext(st)
        elif name == "Torques_m_J":
            from semgpbd_sim.world import p

            rig = self._rig
            js = p.getJointStates(rig.body, rig._movable, physicsClientId=self.arm.world.client)
            q = [s[0] for s in js]
            dq = [s[1] for s in js]
            bias = p.calculateInverseDynamics(rig.body, q, dq, [0.0] * len(q), physicsClientId=self.arm.world.client)
            vals = np.array(bias[:7]) - self._tau_ext(st)   # joint sensors: the load minus what is pushed
        elif name == "Eef_pos":
            vals = sp.pose_to_frame(st.tcp)          # the tool frame: the flange until a tool is attached
        else:
            # getExternalForceTorque(tool frame): at the TCP, in its (the flange's) orientation
            _, fl_q = self._flange()
            r = _rot(fl_q)
            vals = r.T @ (st.wrench[:3] if name == "Eef_force" else st.wrench[3:])
        return ("".join(sp.format_number(float(v)) + "_" for v in vals) + "\n").encode("ascii")


_RUNNING: dict[int, KukaSunriseEmulator] = {}
_RUNNING_LOCK = threading.Lock()


def _gripper_base():
    from semgpbd.drivers.gripper import Gripper

    return Gripper


class EmulatorGripper(_gripper_base()):
    """A test double: the sim WSG50 *inside* a running emulator's world (found by ``port``),
    driven through :meth:`KukaSunriseEmulator.gripper_command`, so a replay against the
    emulated arm holds the real simulated cable. It stands in for the WSG50 emulator until
    that one is plugged into the same world. Not registered; a test adds it to the registry."""

    backend = "kuka-emu-wsg50"

    def __init__(self, *, port: int, clock=None) -> None:
        super().__init__(clock=clock)
        self.port = int(port)
        self._emu: KukaSunriseEmulator | None = None

    @property
    def limits(self):
        from semgpbd_sim.gripper import LIMITS

        return LIMITS

    def _open(self) -> None:
        from semgpbd.errors import NotConnectedError

        with _RUNNING_LOCK:
            emu = _RUNNING.get(self.port)
        if emu is None or not emu.running:
            raise NotConnectedError(f"no KUKA Sunrise emulator runs on port {self.port} in this process")
        self._emu = emu

    def _close(self) -> None:
        self._emu = None

    def _run(self, action: str, *args, timeout: float = 10.0):
        from semgpbd.errors import DeviceFaultError

        st = self._emu.gripper_command(action, *args, timeout=timeout)
        if action == "move" and st is not None and abs(st.width - args[0]) > 0.002:
            raise DeviceFaultError(f"emulator gripper move to {args[0] * 1000:.1f} mm ended at "
                                   f"{st.width * 1000:.1f} mm (WSG50 E_AXIS_BLOCKED)", name="E_AXIS_BLOCKED")
        return st

    def _home(self, timeout: float) -> None:
        self._run("home", timeout=timeout)

    def _move(self, width: float, speed: float, timeout: float) -> None:
        self._run("move", width, speed, timeout=timeout)

    def _grasp(self, width: float, speed: float, force: float, timeout: float):
        return self._run("grasp", width, speed, force, timeout=timeout)

    def _release(self, width: float, speed: float, timeout: float) -> None:
        self._run("release", width, speed, timeout=timeout)

    def _stop(self) -> None:
        self._emu.gripper_command("stop")

    def _state(self):
        return self._emu.gripper_state()


class _Refuse(Exception):
    """The server refuses the command (answered ``nak``)."""


def _rot(qxyzw) -> np.ndarray:
    x, y, z, w = qxyzw
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


# -- the device-side Java server -------------------------------------------------------------
#: device_side/kuka_sunrise (the Sunrise application; build.sh builds it)
JAVA_SERVER_DIR = __import__("pathlib").Path(__file__).resolve().parent.parent / "device_side" / "kuka_sunrise"
_JAVA_MODES = {"IDLE": "idle", "JOINT_SERVO": "joint_servo", "CART_SERVO": "cart_servo", "CI": "ci", "GC": "gc",
               "PTP": "ptp", "HAND_GUIDING": "hand_guiding"}


def build_java_server(out_dir, *, timeout_s: float = 240.0):
    """Build device_side/kuka_sunrise into ``out_dir`` with its build.sh (javac: protocol +
    simulated robot, the RoboticsAPI stub, the real robot against it); returns the classes
    directory of the runnable part. RuntimeError with javac's output when the build fails."""
    import pathlib
    import subprocess

    out = pathlib.Path(out_dir)
    r = subprocess.run(["sh", str(JAVA_SERVER_DIR / "build.sh"), str(out)], capture_output=True, text=True,
                       timeout=timeout_s)
    if r.returncode != 0:
        raise RuntimeError(f"device_side/kuka_sunrise/build.sh failed ({r.returncode}):\n{r.stdout}{r.stderr}")
    return out / "classes"


class JavaSunriseServer:
    """The device-side Java Sunrise server (``org.semgpbd.sunrise.sim.SimMain``: the protocol
    layer over the simulated robot, positions only) as a subprocess on a free loopback port.

    ``port``/``url`` for the backend; ``log`` the commands it handled (:class:`SunriseEvent`,
    read from the server's event lines, which it writes before each reply: every command whose
    reply a client holds is in the log); :meth:`sim_state` the simulated robot after the last
    command (``q``, ``tcp_position`` m, ``tcp_orientation``, ``setpoint`` (position, orientation),
    ``mode``). Stopped by :meth:`stop` (stdin closed: the server holds and exits)."""

    what = "kuka sunrise java server"

    def __init__(self, classes_dir, *, hand_guiding_s: float = 5.0, start_timeout_s: float = 30.0) -> None:
        self.classes_dir = str(classes_dir)
        self.hand_guiding_s = float(hand_guiding_s)
        self.start_timeout_s = float(start_timeout_s)
        self.port: int | None = None
        self._proc = None
        self._buf = bytearray()
        self._events: list[SunriseEvent] = []
        self._last: dict[str, Any] | None = None
        self._lock = threading.Lock()
        self._drainer: threading.Thread | None = None
        self._t0 = time.monotonic()
        self.errors: list[BaseException] = []

    @property
    def url(self) -> str:
        return f"tcp://127.0.0.1:{self.port}"

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def start(self) -> "JavaSunriseServer":
        import os
        import subprocess

        self._proc = subprocess.Popen(
            ["java", "-cp", self.classes_dir, "org.semgpbd.sunrise.sim.SimMain", "--port", "0", "--events",
             "--hand-guiding-s", repr(self.hand_guiding_s)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        os.set_blocking(self._proc.stdout.fileno(), False)
        deadline = time.monotonic() + self.start_timeout_s
        while self.port is None:
            if self._proc.poll() is not None or time.monotonic() > deadline:
                err = self._proc.stderr.read().decode(errors="replace") if self._proc.poll() is not None else ""
                self.stop()
                raise RuntimeError(f"the Java Sunrise server did not start within {self.start_timeout_s} s: {err}")
            select.select([self._proc.stdout], [], [], 0.05)
            with self._lock:
                self._drain()
        self._drainer = threading.Thread(target=self._drain_loop, name="kuka-java-drain", daemon=True)
        self._drainer.start()
        return self

    def __enter__(self) -> "JavaSunriseServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def stop(self) -> None:
        p, self._proc = self._proc, None
        if p is None:
            return
        try:
            p.stdin.close()               # SimMain stops the server when stdin closes
            p.wait(5.0)
        except Exception:                 # pragma: no cover - a stuck JVM
            p.kill()
            p.wait(5.0)
        finally:
            for f in (p.stdout, p.stderr):
                try:
                    f.close()
                except Exception:  # pragma: no cover
                    pass

    # the event lines ----------------------------------------------------------------------
    def _drain_loop(self) -> None:
        while True:
            p = self._proc
            if p is None:
                return
            try:
                select.select([p.stdout], [], [], 0.05)
                with self._lock:
                    self._drain()
            except (OSError, ValueError):
                return

    def _drain(self) -> None:
        import os

        p = self._proc
        if p is None:
            return
        while True:
            try:
                chunk = os.read(p.stdout.fileno(), 65536)
            except BlockingIOError:
                break
            if not chunk:
                break
            self._buf += chunk
        while (i := self._buf.find(b"\n")) >= 0:
            line = self._buf[:i].decode("ascii", "replace")
            del self._buf[:i + 1]
            self._line(line)

    def _line(self, line: str) -> None:
        if line.startswith("semgpbd-sunrise listening on "):
            self.port = int(line.rsplit(":", 1)[1])
            return
        parts = line.split("\t")
        if len(parts) != 7 or parts[0] != "EV":
            return
        _, name, reply, mode, values, tool, q = parts

        def nums(text: str) -> tuple[float, ...]:
            return tuple(float(t) for t in text.split("_") if t)
        mode = _JAVA_MODES.get(mode, mode.lower())
        self._events.append(SunriseEvent(time.monotonic() - self._t0, name, nums(values), mode, reply))
        pose = sp.frame_to_pose(nums(tool))
        self._last = {"q": np.array(nums(q)), "tcp_position": pose.position, "tcp_orientation": pose.orientation,
                      "setpoint": (pose.position, pose.orientation, None, None), "mode": mode}

    @property
    def log(self) -> list[SunriseEvent]:
        with self._lock:
            self._drain()
            return list(self._events)

    def servo_events(self) -> list[SunriseEvent]:
        return [e for e in self.log if e.cmd == "sgCi"]

    def sim_state(self) -> dict[str, Any]:
        with self._lock:
            self._drain()
            if self._last is None:
                raise RuntimeError("the Java Sunrise server has handled no command yet")
            return dict(self._last)


def main(argv: list[str] | None = None) -> int:
    """Serve on 127.0.0.1 until Ctrl-C."""
    ap = argparse.ArgumentParser(prog="python -m hil_fixtures.kuka_sunrise",
                                 description="KUKA Sunrise (KST + semgpbd extensions) emulator on the pybullet iiwa")
    ap.add_argument("--port", type=int, default=sp.DEFAULT_PORT, help="TCP port (default 30001; 0 = any free)")
    ap.add_argument("--scene", choices=("none", "wiring"), default="none", help="load the wiring test-bed")
    ap.add_argument("--wsg50-port", type=int, default=None,
                    help="also serve a WSG 50 emulator on this port (0 = any free) whose fingers are the "
                         "sim gripper in this world, so a replay over both wire protocols holds the cable")
    ap.add_argument("--verbose", action="store_true", help="print every command")
    args = ap.parse_args(argv)

    def show(ev: SunriseEvent) -> None:
        if args.verbose or ev.cmd not in ("sgCi", "sgState"):
            print(f"{ev.t:10.3f}  {ev.cmd:<22} -> {ev.reply:<10} mode {ev.mode}", flush=True)

    stop = stop_event_on_signals()
    with KukaSunriseEmulator(port=args.port, scene=args.scene, on_event=show) as emu:
        print(f"KUKA Sunrise emulator on {emu.url} (scene {args.scene}); use --set "
              f"'devices.arm.backend=\"kuka-sunrise\"' --set 'devices.arm.options.host=\"127.0.0.1\"' "
              f"--set 'devices.arm.options.port={emu.port}' (Ctrl-C to stop)", flush=True)
        wsg = None
        if args.wsg50_port is not None:
            from hil_fixtures.wsg50 import DelegatedFingers, Wsg50Emulator

            wsg = Wsg50Emulator(port=args.wsg50_port, mechanics=DelegatedFingers(
                start=lambda a, *xs: emu.gripper_command(a, *xs, wait=False), read=emu.gripper_state)).start()
            print(f"WSG 50 emulator on {wsg.url} (the sim gripper's fingers); use --set "
                  f"'devices.gripper.backend=\"wsg50\"' --set 'devices.gripper.options.host=\"127.0.0.1\"' "
                  f"--set 'devices.gripper.options.port={wsg.port}'", flush=True)
        try:
            while emu.running and not stop.wait(0.5):
                pass
        finally:
            if wsg is not None:
                wsg.stop()  # first: its thread reads this emulator's world
        if emu.scene is not None:
            print(f"scene report: {emu.scene_report()}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
