"""What to command at each instant of a replay (pure; the executor lives in ``runtime``).

Positions are interpolated linearly and orientations by normalised linear interpolation on
the shorter arc (samples are 4 ms apart, where nlerp and slerp agree to < 1e-6 rad); binary
compliance and the gripper hold their value until the next sample (a programmed switch
happens at its sample, not half-way); continuous compliance (seed 001) is interpolated.
``speed`` scales time: 0.5 replays at half speed. ``offset`` shifts every position (m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semgpbd.pbd.program import MODES, GripperAction, Program

__all__ = ["Setpoint", "ReplayPlan"]


@dataclass(frozen=True)
class Setpoint:
    t: float                 # replay time (s)
    position: np.ndarray     # (3,) m
    orientation: np.ndarray  # (4,) unit quaternion x, y, z, w
    compliance: float        # [0, 1]
    mode: str
    gripper_closed: bool


class ReplayPlan:
    def __init__(self, program: Program, *, speed: float = 1.0, offset=(0.0, 0.0, 0.0)) -> None:
        if not (np.isfinite(speed) and 0.05 <= speed <= 4.0):
            raise ValueError(f"replay speed must be in [0.05, 4], got {speed!r}")
        off = np.asarray(offset, dtype=float)
        if off.shape != (3,) or not np.isfinite(off).all():
            raise ValueError(f"offset must be 3 finite values (m), got {offset!r}")
        self.program = program
        self.speed = float(speed)
        self._t = program.t - program.t[0]
        self._pos = program.position + off
        q = program.orientation.copy()
        # make consecutive quaternions share a hemisphere so interpolation takes the short arc
        for i in range(1, len(q)):
            if q[i] @ q[i - 1] < 0:
                q[i] = -q[i]
        self._quat = q

    @property
    def positions(self) -> np.ndarray:
        """The program's positions with the offset applied (m), one row per sample (read-only)."""
        v = self._pos.view()
        v.setflags(write=False)
        return v

    @property
    def duration(self) -> float:
        """Replay duration (s) at this speed."""
        return float(self._t[-1] / self.speed)

    def at(self, t: float) -> Setpoint:
        """The set-point ``t`` s after the replay started (clamped to the program's ends)."""
        tp = min(max(t * self.speed, 0.0), float(self._t[-1]))
        i = int(np.searchsorted(self._t, tp, side="right") - 1)
        i = min(max(i, 0), len(self._t) - 2)
        t0, t1 = self._t[i], self._t[i + 1]
        a = 0.0 if t1 <= t0 else (tp - t0) / (t1 - t0)
        hold = i + 1 if a >= 1.0 else i
        pos = (1 - a) * self._pos[i] + a * self._pos[i + 1]
        q = (1 - a) * self._quat[i] + a * self._quat[i + 1]
        q = q / np.linalg.norm(q)
        p = self.program
        comp = float((1 - a) * p.compliance[i] + a * p.compliance[i + 1]) \
            if p.compliance_kind == "continuous" else float(p.compliance[hold])
        return Setpoint(t, pos, q, comp, MODES[int(p.mode[hold])], bool(p.gripper_closed[hold]))

    def gripper_actions(self) -> list[GripperAction]:
        """The program's gripper actions in replay time."""
        t0 = float(self.program.t[0])
        return [GripperAction((a.t - t0) / self.speed, a.action) for a in self.program.gripper_actions()]
