"""RobotHand: an anthropomorphic robotic hand (kind ``hand``), e.g. the UB Hand."""

from __future__ import annotations

from abc import abstractmethod

import numpy as np

from semgpbd.drivers.device import Device

__all__ = ["FINGERTIPS", "RobotHand"]

#: Fingers with tactile sensing in seed 002 (thumb, index, middle).
FINGERTIPS = ("thumb", "index", "middle")


class RobotHand(Device):
    """Joint position references (rad) and fingertip normal forces (N)."""

    kind = "hand"

    @property
    @abstractmethod
    def joint_names(self) -> tuple[str, ...]:
        """Joint names in the order of the reference vector."""

    @property
    @abstractmethod
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) joint limits in rad."""

    def set_joint_references(self, q: np.ndarray) -> None:
        """Command joint positions ``q`` (rad), one per ``joint_names``, within the limits."""
        self._require_open()
        q = np.asarray(q, dtype=float)
        lo, hi = self.joint_limits
        if q.shape != (len(self.joint_names),) or not np.all(np.isfinite(q)):
            raise ValueError(f"joint references must be {len(self.joint_names)} finite values, got {q!r}")
        outside = (q < lo - 1e-9) | (q > hi + 1e-9)  # same tolerance to find the culprit
        if np.any(outside):
            bad = int(np.argmax(outside))
            raise ValueError(f"joint {self.joint_names[bad]} reference {q[bad]:.3f} rad outside "
                             f"[{lo[bad]:.3f}, {hi[bad]:.3f}]")
        self._set_joint_references(q)

    def joint_positions(self) -> np.ndarray:
        """Measured joint positions (rad)."""
        self._require_open()
        return self._joint_positions()

    def fingertip_forces(self) -> dict[str, float]:
        """Normal force (N) at each of FINGERTIPS."""
        self._require_open()
        return self._fingertip_forces()

    @abstractmethod
    def _set_joint_references(self, q: np.ndarray) -> None: ...

    @abstractmethod
    def _joint_positions(self) -> np.ndarray: ...

    @abstractmethod
    def _fingertip_forces(self) -> dict[str, float]: ...
