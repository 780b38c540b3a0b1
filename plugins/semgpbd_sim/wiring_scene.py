"""The wiring test-bed of seed 000 Fig. 4(b) (§III-A3, §III-B3) as a pybullet scene.

On a horizontal plate in front of the arm: the start S; the cable extremity at T1 (a 10 mm x
70 mm rigid cylinder standing in a socket, as pulled from the storage reel); gates G1-G3,
each a pair of metal pins, on the kinesthetic part of the route to T2; gate G4 in the
teleoperated zone (farther from the operator) on the way to T3; and at T4 the insertion
component: a square bore 11.5 mm wide (0.75 mm radial clearance around the extremity),
30 mm deep, with a 45° chamfer 7 mm wide, built from exact boxes (``createCollisionShape``:
URDF cylinders would load as convex hulls 1 mm fatter, notes §6). The component can be
displaced sideways (seed 000 §III-B4: 5 mm) at construction or with :meth:`displace`.

Coordinates are in the arm base frame (= pybullet world frame, base at the origin, x
forward, z up), metres. ``locations`` holds TCP positions for a tool pointing straight down
(quaternion (0, 1, 0, 0)) that holds the extremity as grasped at T1 (grasp centre 15 mm
below its top): ``S`` the start; ``T1`` the grasp point; ``G1``-``G4`` the extremity's tip
between the gate's pins at 12 mm above the plate; ``T2``, ``T3`` the via points (T3 above
the hole, the tip 25 mm above the component); ``T4`` the tip 20 mm deep in the bore. T4
(and T3) follow the displaced component; ``nominal_locations`` does not move.

The monitor runs after every physics step: the extremity grasped (T1), the gates it passed
(its tip crossing the line between a gate's pins, below the pin tops, in the routing
direction), contacts with each gate's pins (onsets counted), the insertion depth at T4 (tip
below the bore's mouth, inside the bore), the peak 10 ms-average contact force between the
robot or the held extremity and the test-bed (plate, pins, insertion component; N, summed
normal forces), and the release.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from semgpbd_sim.world import p

__all__ = ["WiringScene", "Gate", "PLATE_Z", "GATE_ORDER", "TOOL_DOWN"]

#: height of the test-bed plate's top (m)
PLATE_Z = 0.10
#: the order the gates are routed in (seed 000 §III-B3 steps iii-iv)
GATE_ORDER = ("G1", "G2", "G3", "G4")
#: tool pointing straight down: the quaternion (x, y, z, w) the locations assume
TOOL_DOWN = (0.0, 1.0, 0.0, 0.0)

_EXT_RADIUS = 0.005
_EXT_LENGTH = 0.070
_EXT_MASS = 0.02
_GRASP_FROM_TOP = 0.015
_SOCKET_HALF = _EXT_RADIUS + 0.001   # the extremity's socket at T1: 1 mm radial clearance
_SOCKET_DEPTH = 0.020
_TIP_BELOW_TCP = _EXT_LENGTH - _GRASP_FROM_TOP

_PIN_RADIUS = 0.004
_PIN_HEIGHT = 0.030
_PIN_SPACING = 0.040        # centre to centre
_CARRY_TIP_Z = PLATE_Z + 0.012

_BORE_HALF = _EXT_RADIUS + 0.00075
_CHAMFER = 0.007
_BORE_DEPTH = 0.030
_BLOCK_HALF = 0.030
_BLOCK_TOP = PLATE_Z + 0.040
_MOUTH_Z = _BLOCK_TOP - _CHAMFER
_BORE_BOTTOM = _MOUTH_Z - _BORE_DEPTH
_TAUGHT_DEPTH = 0.020

_XY = {"S": (0.45, 0.30), "T1": (0.45, 0.22), "G1": (0.52, 0.14), "G2": (0.56, 0.05),
       "G3": (0.56, -0.05), "T2": (0.54, -0.10), "G4": (0.60, -0.16), "T4": (0.64, -0.25)}
_ROUTE = ("T1", "G1", "G2", "G3", "T2", "G4", "T4")

_FORCE_WINDOW = 10          # steps (10 ms) of the contact-force average


@dataclass(frozen=True)
class Gate:
    """A gate: two pins (axis base points on the plate, m), the centre of the passing line
    at mid pin height, the routing ``direction`` (unit, horizontal) and the pin size."""

    name: str
    pins: tuple[np.ndarray, np.ndarray]
    centre: np.ndarray
    direction: np.ndarray
    pin_radius: float = _PIN_RADIUS
    pin_height: float = _PIN_HEIGHT

    @property
    def half_gap(self) -> float:
        """Half the free width between the pins' surfaces (m)."""
        return float(np.linalg.norm(self.pins[0][:2] - self.pins[1][:2])) / 2 - self.pin_radius


def _tcp(xy, tip_z: float) -> np.ndarray:
    return np.array([xy[0], xy[1], tip_z + _TIP_BELOW_TCP])


class WiringScene:
    """The test-bed in a :class:`~semgpbd_sim.world.SimWorld` (see the module docstring).

    ``offset`` (dx, dy) m displaces the insertion component T4 from its nominal place;
    ``required_depth_mm`` is the depth that counts as inserted (the taught T4 is 20 mm).
    """

    def __init__(self, world, *, offset=(0.0, 0.0), required_depth_mm: float = 15.0) -> None:
        self.world = world
        self._cid = cid = world.client
        self.required_depth_mm = float(required_depth_mm)
        self.nominal_locations: dict[str, np.ndarray] = {
            "S": np.array([*_XY["S"], 0.25]),
            "T1": np.array([*_XY["T1"], PLATE_Z + _EXT_LENGTH - _GRASP_FROM_TOP]),
            "T2": _tcp(_XY["T2"], _CARRY_TIP_Z),
            "T3": _tcp(_XY["T4"], _BLOCK_TOP + 0.025),
            "T4": _tcp(_XY["T4"], _MOUTH_Z - _TAUGHT_DEPTH),
        }
        self.gates: dict[str, Gate] = {}
        for name in GATE_ORDER:
            i = _ROUTE.index(name)
            a, b = np.array(_XY[_ROUTE[i - 1]]), np.array(_XY[_ROUTE[i + 1]])
            d = (b - a) / np.linalg.norm(b - a)
            side = np.array([-d[1], d[0]])
            c = np.array(_XY[name])
            pins = tuple(np.array([*(c + s * side * _PIN_SPACING / 2), PLATE_Z]) for s in (1.0, -1.0))
            self.gates[name] = Gate(name, pins, np.array([*c, PLATE_Z + _PIN_HEIGHT / 2]),
                                    np.array([d[0], d[1], 0.0]))
            self.nominal_locations[name] = _tcp(_XY[name], _CARRY_TIP_Z)

        # static test-bed --------------------------------------------------------------------
        plate_half = (0.25, 0.42, 0.01)
        self.plate = p.createMultiBody(
            0.0, p.createCollisionShape(p.GEOM_BOX, halfExtents=plate_half, physicsClientId=cid),
            basePosition=(0.55, 0.0, PLATE_Z - plate_half[2]), useMaximalCoordinates=True,
            physicsClientId=cid)
        p.changeDynamics(self.plate, -1, lateralFriction=0.5, physicsClientId=cid)
        self._pin_body: dict[int, str] = {}
        for name, gate in self.gates.items():
            shape = p.createCollisionShapeArray(
                [p.GEOM_CYLINDER] * 2, radii=[_PIN_RADIUS] * 2, lengths=[_PIN_HEIGHT] * 2,
                collisionFramePositions=[[*pin[:2], PLATE_Z + _PIN_HEIGHT / 2] for pin in gate.pins],
                physicsClientId=cid)
            body = p.createMultiBody(0.0, shape, basePosition=(0.0, 0.0, 0.0), useMaximalCoordinates=True,
                                     physicsClientId=cid)
            p.changeDynamics(body, -1, lateralFriction=0.5, physicsClientId=cid)
            self._pin_body[body] = name
        self._offset = np.zeros(2)
        self.hole = self._build_hole()
        self.socket = self._build_socket()
        self.extremity = self._build_extremity()
        # the test-bed the peak force is about (the socket is storage, not part of the task)
        self._bed = {self.plate, self.hole, *self._pin_body}
        self._gate_lines = [(g.name, float(g.centre[0]), float(g.centre[1]), float(g.direction[0]),
                             float(g.direction[1]), g.half_gap, PLATE_Z + g.pin_height)
                            for g in self.gates.values()]
        self.reset_monitor()
        self.displace(*offset)
        world.add_controller(self)

    # geometry ------------------------------------------------------------------------------
    def _build_hole(self) -> int:
        a, c, r = _BORE_HALF, _CHAMFER, _BLOCK_HALF
        z_b, z_m, z_t = _BORE_BOTTOM - PLATE_Z, _MOUTH_Z - PLATE_Z, _BLOCK_TOP - PLATE_Z
        half, pos, orn = [], [], []

        def box(hx, hy, hz, x, y, z, q=(0.0, 0.0, 0.0, 1.0)):
            half.append([hx, hy, hz])
            pos.append([x, y, z])
            orn.append(list(q))

        box(r, r, z_b / 2, 0.0, 0.0, z_b / 2)                                  # floor of the bore
        for s in (1.0, -1.0):
            w = (r - a) / 2                                                    # bore walls, up to the mouth
            box(w, r, (z_m - z_b) / 2, s * (a + w), 0.0, (z_m + z_b) / 2)
            box(r, w, (z_m - z_b) / 2, 0.0, s * (a + w), (z_m + z_b) / 2)
            w = (r - a - c) / 2                                                # outer rim, mouth to top
            box(w, r, (z_t - z_m) / 2, s * (a + c + w), 0.0, (z_t + z_m) / 2)
            box(r, w, (z_t - z_m) / 2, 0.0, s * (a + c + w), (z_t + z_m) / 2)
        # 45° chamfer: a box per side whose inner face is the slope from (a, z_m) to (a+c, z_t);
        # the rest of each box lies inside the walls and rim
        t = 0.004                                                              # box half-thickness
        hl = c * math.sqrt(2) / 2                                              # half slope length
        for s in (1.0, -1.0):
            mid = np.array([a + c / 2, z_m + c / 2])
            n = np.array([1.0, -1.0]) / math.sqrt(2)                           # into the solid
            cx, cz = mid + n * t
            # rotate the box's long (z) axis onto the slope: about y for the ±x sides,
            # about x for the ±y sides
            qy = p.getQuaternionFromEuler([0.0, s * math.pi / 4, 0.0])
            box(t, a + c + 0.002, hl, s * cx, 0.0, cz, qy)
            qx = p.getQuaternionFromEuler([-s * math.pi / 4, 0.0, 0.0])
            box(a + c + 0.002, t, hl, 0.0, s * cx, cz, qx)
        shape = p.createCollisionShapeArray([p.GEOM_BOX] * len(half), halfExtents=half,
                                            collisionFramePositions=pos, collisionFrameOrientations=orn,
                                            physicsClientId=self._cid)
        body = p.createMultiBody(0.0, shape, basePosition=self._hole_base(), useMaximalCoordinates=True,
                                 physicsClientId=self._cid)
        p.changeDynamics(body, -1, lateralFriction=0.3, physicsClientId=self._cid)
        return body

    def _build_socket(self) -> int:
        a, w, h = _SOCKET_HALF, 0.004, _SOCKET_DEPTH
        half = [[w / 2, a + w, h / 2]] * 2 + [[a + w, w / 2, h / 2]] * 2
        pos = [[a + w / 2, 0, h / 2], [-a - w / 2, 0, h / 2], [0, a + w / 2, h / 2], [0, -a - w / 2, h / 2]]
        shape = p.createCollisionShapeArray([p.GEOM_BOX] * 4, halfExtents=half, collisionFramePositions=pos,
                                            physicsClientId=self._cid)
        body = p.createMultiBody(0.0, shape, basePosition=[*_XY["T1"], PLATE_Z], useMaximalCoordinates=True,
                                 physicsClientId=self._cid)
        p.changeDynamics(body, -1, lateralFriction=0.3, physicsClientId=self._cid)
        return body

    def _hole_base(self) -> list[float]:
        x, y = _XY["T4"]
        return [x + float(self._offset[0]), y + float(self._offset[1]), PLATE_Z]

    def _build_extremity(self) -> int:
        cid = self._cid
        shape = p.createCollisionShape(p.GEOM_CYLINDER, radius=_EXT_RADIUS, height=_EXT_LENGTH,
                                       physicsClientId=cid)
        body = p.createMultiBody(_EXT_MASS, shape, basePosition=self._extremity_home(),
                                 useMaximalCoordinates=True, physicsClientId=cid)
        # resting in its socket it may sleep (no solver work); a touch wakes it
        p.changeDynamics(body, -1, lateralFriction=1.0, activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING,
                         physicsClientId=cid)
        return body

    @staticmethod
    def _extremity_home() -> list[float]:
        x, y = _XY["T1"]
        return [x, y, PLATE_Z + _EXT_LENGTH / 2]

    # public geometry -----------------------------------------------------------------------
    @property
    def locations(self) -> dict[str, np.ndarray]:
        """Task locations (TCP positions, m, base frame) with T3/T4 following the component."""
        out = {k: v.copy() for k, v in self.nominal_locations.items()}
        for k in ("T3", "T4"):
            out[k][:2] += self._offset
        return out

    @property
    def offset(self) -> tuple[float, float]:
        """Displacement (m) of the insertion component from its nominal place."""
        return float(self._offset[0]), float(self._offset[1])

    @property
    def hole_mouth(self) -> np.ndarray:
        """Centre of the bore's mouth (bottom of the chamfer), m."""
        x, y, _ = self._hole_base()
        return np.array([x, y, _MOUTH_Z])

    @property
    def extremity_width(self) -> float:
        """Diameter of the cable extremity (m): the nominal width to grasp it with."""
        return 2 * _EXT_RADIUS

    @property
    def tip_below_tcp(self) -> float:
        """Distance (m) from the grasp centre to the extremity's tip, as grasped at T1."""
        return _TIP_BELOW_TCP

    def displace(self, dx: float, dy: float) -> None:
        """Put the insertion component at its nominal place + (dx, dy) m (absolute, not
        cumulative: ``displace(0, 0)`` puts it back). Seed 000 §III-B4 uses 5 mm. At most
        20 mm each way (it must stay on the plate and clear of G4)."""
        d = np.array([float(dx), float(dy)])
        if not np.all(np.isfinite(d)) or np.any(np.abs(d) > 0.02):
            raise ValueError(f"displacement must be finite and within ±0.02 m, got ({dx!r}, {dy!r})")
        self._offset = d
        self._mouth = tuple(float(v) for v in self.hole_mouth)
        if getattr(self, "hole", None) is not None:
            p.resetBasePositionAndOrientation(self.hole, self._hole_base(), [0, 0, 0, 1],
                                              physicsClientId=self._cid)

    def extremity_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Position (m) of the extremity's centre and its quaternion (x, y, z, w)."""
        pos, orn = p.getBasePositionAndOrientation(self.extremity, physicsClientId=self._cid)
        return np.array(pos), np.array(orn)

    def extremity_tip(self) -> np.ndarray:
        """The lower end of the extremity's axis (m)."""
        pos, orn = p.getBasePositionAndOrientation(self.extremity, physicsClientId=self._cid)
        r = p.getMatrixFromQuaternion(orn)
        h = _EXT_LENGTH / 2 if r[8] < 0 else -_EXT_LENGTH / 2   # towards the lower end
        return np.array([pos[0] + r[2] * h, pos[1] + r[5] * h, pos[2] + r[8] * h])

    def reset_extremity(self) -> None:
        """Put the extremity back in its socket at T1 (it must not be held by the gripper)."""
        rig = self.world.rig
        if rig is not None and self.extremity in rig.held:
            raise RuntimeError("the extremity is held by the gripper; release it before resetting it")
        p.resetBasePositionAndOrientation(self.extremity, self._extremity_home(), [0, 0, 0, 1],
                                          physicsClientId=self._cid)
        p.resetBaseVelocity(self.extremity, [0, 0, 0], [0, 0, 0], physicsClientId=self._cid)
        self._last_side = {}

    # monitor -------------------------------------------------------------------------------
    def reset_monitor(self) -> None:
        """Forget what the monitor saw (the physical scene is unchanged)."""
        rig = self.world.rig
        held = rig is not None and self.extremity in rig.held
        self._grasped = held
        self._was_held = held
        self._released = False
        self._gates_passed: list[str] = []
        self._gate_contacts = {name: 0 for name in self.gates}
        self._in_contact: set[str] = set()
        self._pin_contact = False
        self._depth = -math.inf
        self._forces: deque = deque(maxlen=_FORCE_WINDOW)
        self._force_sum = 0.0
        self._peak = 0.0
        self._last_side: dict[str, float] = {}

    def post_step(self) -> None:
        # plain floats: this runs after every 1 ms step
        rig = self.world.rig
        held = rig is not None and self.extremity in rig.held
        if held and not self._was_held:
            self._grasped = True
            self._released = False
        elif self._was_held and not held:
            self._released = True
        self._was_held = held

        robot = rig.body if rig is not None else None
        mine = (robot, self.extremity) if held else (robot,)
        bed = self._bed
        pins = self._pin_body
        touching: set[str] = set()
        total = 0.0
        for c in self.world.contacts():
            a, b = c[1], c[2]
            name = pins.get(a) or pins.get(b)
            if name is not None:
                touching.add(name)
            if (a in bed and b in mine) or (b in bed and a in mine):
                total += c[9]
        if touching:
            for name in touching - self._in_contact:
                self._gate_contacts[name] += 1
            self._pin_contact = True
        self._in_contact = touching
        forces = self._forces
        if len(forces) == forces.maxlen:
            self._force_sum -= forces[0]
        forces.append(total)
        self._force_sum += total
        f10 = self._force_sum / len(forces)
        if f10 > self._peak:
            self._peak = f10

        pos, orn = p.getBasePositionAndOrientation(self.extremity, physicsClientId=self._cid)
        r = p.getMatrixFromQuaternion(orn)
        h = _EXT_LENGTH / 2 if r[8] < 0 else -_EXT_LENGTH / 2   # the lower end of the axis
        tx, ty, tz = pos[0] + r[2] * h, pos[1] + r[5] * h, pos[2] + r[8] * h
        last_side = self._last_side
        for name, cx, cy, dx, dy, half_gap, top in self._gate_lines:
            ex, ey = tx - cx, ty - cy
            side = ex * dx + ey * dy
            last = last_side.get(name)
            last_side[name] = side
            if last is not None and last < 0.0 <= side and abs(ey * dx - ex * dy) < half_gap and tz < top \
                    and name not in self._gates_passed:
                self._gates_passed.append(name)
        mx, my, mz = self._mouth
        if abs(tx - mx) <= _BORE_HALF + 5e-4 and abs(ty - my) <= _BORE_HALF + 5e-4 and mz - tz > self._depth:
            self._depth = mz - tz

    def report(self) -> dict[str, Any]:
        """What the monitor saw since the last :meth:`reset_monitor`.

        ``grasped`` (the extremity was grasped at T1), ``gates_passed`` (names, in the order
        passed), ``gate_contacts`` (name → number of pin contacts), ``pin_contact`` (any),
        ``inserted`` (depth ≥ ``required_depth_mm``), ``insertion_depth_mm`` (deepest the tip
        went inside the bore, None if it never entered it), ``peak_force_n`` (peak 10 ms-average
        contact force between robot/extremity and test-bed), ``released`` (let go after a
        grasp), ``hole_offset_m``, ``success`` (all of: grasped, the four gates in order
        without a pin contact, inserted, released).
        """
        depth_mm = None if self._depth == -math.inf else self._depth * 1000.0
        inserted = depth_mm is not None and depth_mm >= self.required_depth_mm
        in_order = self._gates_passed == list(GATE_ORDER)
        return {"grasped": self._grasped, "gates_passed": list(self._gates_passed),
                "gate_contacts": dict(self._gate_contacts), "pin_contact": self._pin_contact,
                "inserted": inserted, "insertion_depth_mm": depth_mm, "peak_force_n": self._peak,
                "released": self._released, "hole_offset_m": self.offset,
                "success": bool(self._grasped and in_order and not self._pin_contact and inserted
                                and self._released)}
