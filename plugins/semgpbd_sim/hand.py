"""``hand/sim``: an anthropomorphic 5 × 3-joint hand in pybullet (seed 002 §2.3's UB Hand).

The hand of :mod:`semgpbd_sim.hand_model` in a :class:`~semgpbd_sim.hand_world.HandWorld`
(its own world, default name ``"hand"``), joints position-referenced through the
joint-stiffness servo loop of seed 002 eq. 8, fingertip force norms of thumb, index and
middle from their contacts (10 ms average). The world's grasp scene (``scene``) has the
objects of the seed's Table 1 and the experimenter who hands them over.

Extras beyond :class:`~semgpbd.drivers.hand.RobotHand`: ``open_posture`` and
``closed_posture`` (the totally open/closed hand for the synergy control), ``scene``,
``world``, ``object_touching``.

Time: every hook first advances the world to ``self.clock.now()`` (the SimClock its
devices share, :meth:`SimWorld.shared_clock`), like the sim arm.
"""

from __future__ import annotations

import numpy as np

from semgpbd.clock import Clock
from semgpbd.drivers.device import DeviceInfo
from semgpbd.drivers.hand import RobotHand

from semgpbd_sim.hand_model import CLOSED_POSTURE, FINGERS, JOINT_NAMES, OBJECT_NAMES, OPEN_POSTURE
from semgpbd_sim.hand_world import HAND_DT, HandWorld

__all__ = ["SimHand"]


class SimHand(RobotHand):
    """Simulated anthropomorphic hand (see the module docstring). Option
    (``[devices.hand.options]``): ``world``, the name of its HandWorld."""

    backend = "sim"

    def __init__(self, *, world: str = "hand", clock: Clock | None = None) -> None:
        if not isinstance(world, str) or not world:
            raise ValueError(f"world must be a non-empty name, got {world!r}")
        self._world_name = world
        clock = HandWorld.shared_clock(world) if clock is None else clock
        HandWorld.shared_clock(world, prefer=clock)
        super().__init__(clock=clock)
        self._w: HandWorld | None = None
        self._lower = np.array([lo for f in FINGERS for lo in f.lower])
        self._upper = np.array([hi for f in FINGERS for hi in f.upper])

    # lifecycle -----------------------------------------------------------------------------
    def _open(self) -> None:
        w = HandWorld.get(self._world_name, clock=self.clock, scene="grasp")
        if not isinstance(w, HandWorld):
            raise ValueError(f"sim world {self._world_name!r} is not a hand world; give the hand "
                             "its own world name (option 'world')")
        w.attach(self)
        self._w = w

    def _close(self) -> None:
        w, self._w = self._w, None
        if w is not None and not w.closed:
            w.detach(self)

    def _info(self) -> DeviceInfo:
        from semgpbd import __version__

        return DeviceInfo(kind=self.kind, backend=self.backend,
                          model="semgpbd anthropomorphic hand, 5 fingers x 3 joints (pybullet sim)",
                          firmware=f"semgpbd {__version__} (pybullet)", serial=f"sim-{self._world_name}",
                          extra={"world": self._world_name, "joints": len(JOINT_NAMES),
                                 "sensed": ["thumb", "index", "middle"], "objects": list(OBJECT_NAMES),
                                 "physics_dt_s": HAND_DT})

    # description ---------------------------------------------------------------------------
    @property
    def joint_names(self) -> tuple[str, ...]:
        return JOINT_NAMES

    @property
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return self._lower.copy(), self._upper.copy()

    @property
    def open_posture(self) -> np.ndarray:
        """The totally open hand (rad, joint_names order)."""
        return np.array(OPEN_POSTURE)

    @property
    def closed_posture(self) -> np.ndarray:
        """The totally closed hand (rad): thumb, index and middle tips together."""
        return np.array(CLOSED_POSTURE)

    @property
    def world(self) -> HandWorld:
        self._require_open()
        return self._w

    @property
    def scene(self):
        """The :class:`~semgpbd_sim.hand_world.GraspScene` (objects and experimenter)."""
        self._require_open()
        return self._w.scene

    def object_touching(self) -> set[str]:
        """Fingers touching the presented object now."""
        self._sync()
        return self._w.scene.touching()

    # hooks ---------------------------------------------------------------------------------
    def _sync(self) -> None:
        self._w.advance_to(self.clock.now())

    def _set_joint_references(self, q: np.ndarray) -> None:
        self._sync()
        self._w.hand.set_references(q)

    def _joint_positions(self) -> np.ndarray:
        self._sync()
        return self._w.hand.joint_positions()

    def _fingertip_forces(self) -> dict[str, float]:
        self._sync()
        self._note_samples(1)
        return self._w.hand.tip_forces()
