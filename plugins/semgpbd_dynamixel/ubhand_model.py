"""The UB Hand's joint ↔ motor mapping and motor stiffness (seed 002 §2.3, eqs. 6–8). Pure numpy.

- eq. 7: θ_m^ref = H θ_J^ref, H ∈ R^{n_m × n_J} the tendon transmission (motor rad per joint
  rad). Joint positions come back through the pseudo-inverse, θ_J = H⁺ θ_m (exact when H
  has full column rank, least squares when there are more motors than joints).
- eq. 6: τ_m = K_m (θ_m^ref − θ_m) with K_m diagonal, and eq. 8: K_J = Hᵀ K_m H.

The seed's refs [15, 16] give the UB Hand's real H; they are not in our copy. The default
here, :func:`default_h_matrix`, is the usual routing of a tendon-driven finger: the tendon of
joint k also wraps every joint proximal to it, so the motor of joint k turns by
``ratio × (θ_1 + … + θ_k)`` (lower-triangular blocks, ``ratio`` = joint pulley radius /
motor pulley radius, 0.5 by default [verify]). Configure the measured H when you have it.

The RX-24F has no torque mode: its stiffness is set by the compliance margin and slope
(RAM 26–29) and the torque limit (34), docs/protocols/dynamixel.md. We model the servo as the RX
e-manual's compliance figure [verify]: no torque within the margin, then rising linearly to
the torque limit over the slope, so near the goal

    K_m ≈ τ_stall · (torque_limit / 1023) / ((slope − margin) · rad_per_tick)

(:func:`compliance_for_stiffness` inverts it; the slope acts in powers of two on the RX
series, so the slope is picked from those steps and the torque limit carries the fine part).
τ_stall = 2.6 N·m at 12 V for the RX-24F [verify].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from semgpbd_dynamixel import protocol1 as p1

__all__ = ["SIM_JOINT_NAMES", "SIM_LOWER", "SIM_UPPER", "SIM_JOINT_STIFFNESS", "default_h_matrix",
           "JointMotorMap", "Compliance", "compliance_for_stiffness", "compliance_stiffness",
           "joint_stiffness", "motor_stiffness_for_joint_stiffness", "STALL_TORQUE_NM"]

#: the 5 × 3 joints of the sim hand (plugins/semgpbd_sim/hand_model.py), thumb first
SIM_JOINT_NAMES: tuple[str, ...] = tuple(
    f"{f}_{j}" for f, js in (("thumb", ("cmc", "mcp", "ip")), ("index", ("mcp", "pip", "dip")),
                              ("middle", ("mcp", "pip", "dip")), ("ring", ("mcp", "pip", "dip")),
                              ("pinkie", ("mcp", "pip", "dip"))) for j in js)
#: joint limits (rad) of the sim hand model, same order
SIM_LOWER: tuple[float, ...] = (-0.6, 0.0, 0.0) + (0.0, 0.0, 0.0) * 4
SIM_UPPER: tuple[float, ...] = (1.2, 1.2, 1.2) + (1.95, 1.75, 1.4) * 4
#: joint stiffness K_J (N·m/rad) of the sim hand's servo loop (plugins/semgpbd_sim/hand_world.py)
SIM_JOINT_STIFFNESS: tuple[float, ...] = (0.20, 0.10, 0.06) + (0.15, 0.08, 0.05) * 4

#: RX-24F stall torque at 12 V (N·m) [verify]
STALL_TORQUE_NM = 2.6


def default_h_matrix(n_fingers: int = 5, joints_per_finger: int = 3, ratio: float = 0.5) -> np.ndarray:
    """Block-diagonal H of lower-triangular ``ratio`` blocks (module docstring) [verify]."""
    if not (np.isfinite(ratio) and ratio > 0):
        raise ValueError(f"pulley ratio must be a finite number > 0, got {ratio!r}")
    block = ratio * np.tril(np.ones((joints_per_finger, joints_per_finger)))
    return np.kron(np.eye(n_fingers), block)


@dataclass(frozen=True)
class JointMotorMap:
    """Joint rad ↔ servo position ticks: ticks = zero + direction · (H q) / rad_per_tick.

    ``zero``: ticks at joint zero, per motor; ``direction``: +1 / −1 per motor (which way
    the horn turns to pull); ``lower``/``upper``: joint limits (rad); ``tick_min``/``tick_max``:
    the servos' CW/CCW angle limits (ticks). The constructor refuses a map that would send a
    reference within the joint limits outside the servo's range.
    """

    H: np.ndarray
    zero: np.ndarray
    direction: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    tick_min: int = 0
    tick_max: int = p1.POSITION_MAX

    def __post_init__(self) -> None:
        H = np.asarray(self.H, dtype=float)
        if H.ndim != 2 or not np.all(np.isfinite(H)):
            raise ValueError(f"H must be a finite n_motors x n_joints matrix, got shape {np.shape(self.H)}")
        n_m, n_j = H.shape
        if np.linalg.matrix_rank(H) < n_j:
            raise ValueError(f"H ({n_m} x {n_j}) must have full column rank {n_j}: every joint must move "
                             "some motor, or joint positions cannot be read back")
        for name, v, n in (("zero_offsets", self.zero, n_m), ("directions", self.direction, n_m),
                           ("joint lower limits", self.lower, n_j), ("joint upper limits", self.upper, n_j)):
            if np.shape(v) != (n,):
                raise ValueError(f"{name} must have {n} entries, got {np.shape(v)}")
        if not set(np.asarray(self.direction).tolist()) <= {1.0, -1.0}:
            raise ValueError(f"directions must be +1 or -1, got {list(self.direction)}")
        if np.any(np.asarray(self.lower) > np.asarray(self.upper)):
            raise ValueError("joint lower limits must not exceed the upper ones")
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "pinv", np.linalg.pinv(H))
        lo, hi = self.motor_range()
        t_lo = np.minimum(self.to_ticks_float(lo), self.to_ticks_float(hi))
        t_hi = np.maximum(self.to_ticks_float(lo), self.to_ticks_float(hi))
        bad = np.flatnonzero((t_lo < self.tick_min - 1e-6) | (t_hi > self.tick_max + 1e-6))
        if bad.size:
            m = int(bad[0])
            raise ValueError(f"motor {m}: the joint limits need ticks {t_lo[m]:.0f}..{t_hi[m]:.0f}, outside the "
                             f"servo's {self.tick_min}..{self.tick_max}; fix zero_offsets, directions or H")

    @classmethod
    def centred(cls, H: np.ndarray, direction: Sequence[float], lower: Sequence[float], upper: Sequence[float],
                tick_min: int = 0, tick_max: int = p1.POSITION_MAX) -> "JointMotorMap":
        """The map whose joint-limit box is centred in the servos' range (default zero offsets)."""
        H = np.asarray(H, dtype=float)
        d = np.asarray(direction, dtype=float)
        lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        m_lo = np.minimum(H * lo, H * hi).sum(axis=1)
        m_hi = np.maximum(H * lo, H * hi).sum(axis=1)
        centre = (tick_min + tick_max) / 2
        zero = np.round(centre - d * (m_lo + m_hi) / 2 / p1.RAD_PER_TICK)
        return cls(H, zero, d, lo, hi, tick_min, tick_max)

    @property
    def n_motors(self) -> int:
        return self.H.shape[0]

    @property
    def n_joints(self) -> int:
        return self.H.shape[1]

    def motor_range(self) -> tuple[np.ndarray, np.ndarray]:
        """The motor angles (rad) the joint-limit box reaches, per motor."""
        lo, hi = np.asarray(self.lower, dtype=float), np.asarray(self.upper, dtype=float)
        return np.minimum(self.H * lo, self.H * hi).sum(axis=1), np.maximum(self.H * lo, self.H * hi).sum(axis=1)

    def motor_angles(self, q: np.ndarray) -> np.ndarray:
        """Seed 002 eq. 7: θ_m = H θ_J (rad)."""
        return self.H @ np.asarray(q, dtype=float)

    def to_ticks_float(self, theta_m: np.ndarray) -> np.ndarray:
        return np.asarray(self.zero, dtype=float) + np.asarray(self.direction, dtype=float) * theta_m / p1.RAD_PER_TICK

    def joints_to_ticks(self, q: np.ndarray) -> np.ndarray:
        """Goal positions (int ticks, clipped to the servo range) for joint references q (rad)."""
        t = np.rint(self.to_ticks_float(self.motor_angles(q)))
        return np.clip(t, self.tick_min, self.tick_max).astype(int)

    def ticks_to_motor_angles(self, ticks: np.ndarray) -> np.ndarray:
        return (np.asarray(ticks, dtype=float) - self.zero) * np.asarray(self.direction, dtype=float) * p1.RAD_PER_TICK

    def ticks_to_joints(self, ticks: np.ndarray) -> np.ndarray:
        """θ_J = H⁺ θ_m from present positions (ticks)."""
        return self.pinv @ self.ticks_to_motor_angles(ticks)


@dataclass(frozen=True)
class Compliance:
    """RX compliance settings of one servo and the stiffness they give (N·m/rad at the horn)."""

    margin: int
    slope: int
    torque_limit: int
    stiffness: float


def compliance_stiffness(margin: int, slope: int, torque_limit: int, stall_torque: float = STALL_TORQUE_NM) -> float:
    """K_m (N·m/rad) of the compliance model (module docstring)."""
    if slope <= margin:
        raise ValueError(f"compliance slope ({slope}) must exceed the margin ({margin})")
    return stall_torque * (torque_limit / 1023.0) / ((slope - margin) * p1.RAD_PER_TICK)


def compliance_for_stiffness(k: float, *, margin: int = 1, max_torque_limit: int = 1023,
                             stall_torque: float = STALL_TORQUE_NM) -> Compliance:
    """Margin, slope and torque limit giving motor stiffness ``k`` N·m/rad (seed 002 eq. 6).

    The largest slope step whose torque limit still fits is chosen (the finest torque-limit
    resolution); ValueError when ``k`` is beyond what the servo can do either way.
    """
    if not (np.isfinite(k) and k > 0):
        raise ValueError(f"motor stiffness must be a finite value > 0 N·m/rad, got {k!r}")
    if not 0 <= margin < p1.COMPLIANCE_SLOPE_STEPS[-1]:
        raise ValueError(f"compliance margin must be 0..{p1.COMPLIANCE_SLOPE_STEPS[-1] - 1} ticks, got {margin!r}")
    steps = [s for s in p1.COMPLIANCE_SLOPE_STEPS if s > margin]
    k_min = compliance_stiffness(margin, steps[-1], 1, stall_torque)
    k_max = compliance_stiffness(margin, steps[0], max_torque_limit, stall_torque)
    if k < k_min * 0.5 or k > k_max:
        raise ValueError(f"motor stiffness {k:.4g} N·m/rad is outside what an RX-24F can be set to with "
                         f"compliance margin {margin}: {k_min:.4g}..{k_max:.4g} N·m/rad")
    for s in reversed(steps):
        tl = round(k * (s - margin) * p1.RAD_PER_TICK * 1023.0 / stall_torque)
        if tl <= max_torque_limit:
            tl = max(1, tl)
            return Compliance(margin, s, tl, compliance_stiffness(margin, s, tl, stall_torque))
    raise AssertionError("unreachable: k <= k_max fits the smallest slope")  # pragma: no cover


def joint_stiffness(H: np.ndarray, k_m: Sequence[float]) -> np.ndarray:
    """Seed 002 eq. 8: K_J = Hᵀ K_m H (N·m/rad), K_m = diag(k_m)."""
    H = np.asarray(H, dtype=float)
    return H.T @ np.diag(np.asarray(k_m, dtype=float)) @ H


def motor_stiffness_for_joint_stiffness(H: np.ndarray, k_joint_diag: Sequence[float]) -> np.ndarray:
    """Non-negative k_m whose K_J = Hᵀ diag(k_m) H has the diagonal ``k_joint_diag`` as
    closely as possible (least squares; exact for the default H and the sim's K_J)."""
    from scipy.optimize import nnls

    H = np.asarray(H, dtype=float)
    A = (H ** 2).T  # diag(Hᵀ K H)_j = Σ_m H_mj² k_m
    k, _ = nnls(A, np.asarray(k_joint_diag, dtype=float))
    return k
