"""Cartesian impedance law in joint torques (pure numpy, no robot, no clock).

Seed 000 eq. 2: F_c = ĝ(q) + J_Aᵀ K_C⁻¹ x̃ − J_Aᵀ K_D J_A q̇, i.e. with the stiffness
K = K_C⁻¹ and the twist ẋ = J q̇

    τ = Jᵀ (K e − D ẋ) + g(q),        e = x_d − x                                    (eq. 2)

K and D are diagonal (6 entries: x, y, z in N/m and N·s/m, then rotations about x, y, z in
N·m/rad and N·m·s/rad, all in base-frame axes). The seed states x̃ with Euler angles and the
analytic Jacobian J_A for brevity; here the orientation error is the rotation vector of
q_d ⊗ q⁻¹ (unit quaternions, shortest way round), which pairs with the *geometric*
Jacobian's angular rows (base-frame angular velocity) and has no Euler singularities.
In steady state with an external wrench F_e this gives e = −K⁻¹ F_e = −K_C F_e (eq. 3).

``gravity`` is whatever bias the caller compensates: g(q) of eq. 2, or g(q) + C(q, q̇)q̇ as in
seed 001 eq. 2 (Ĉ + ĝ). Quaternions are (x, y, z, w), as :class:`semgpbd.drivers.arm.Pose`.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["quat_multiply", "quat_conjugate", "orientation_error", "pose_error",
           "impedance_wrench", "impedance_torque", "null_space_torque", "operational_mass",
           "damping_from_ratio"]


def _quat(name: str, q) -> tuple[float, float, float, float]:
    # plain floats, not numpy: this runs twice per 1 kHz control step
    try:
        x, y, z, w = (float(v) for v in q)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a quaternion of 4 numbers (x, y, z, w), got {q!r}") from None
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not (math.isfinite(n) and n > 1e-9):
        raise ValueError(f"{name} must be a finite non-zero quaternion (x, y, z, w), got {q!r}")
    return (x / n, y / n, z / n, w / n)


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product a ⊗ b of (x, y, z, w) quaternions (apply b, then a)."""
    x1, y1, z1, w1 = (float(v) for v in a)
    x2, y2, z2, w2 = (float(v) for v in b)
    return np.array([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
                     w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2])


def quat_conjugate(q) -> np.ndarray:
    """q* (the inverse of a unit quaternion)."""
    x, y, z, w = (float(v) for v in q)
    return np.array([-x, -y, -z, w])


def orientation_error(q_desired, q_actual) -> np.ndarray:
    """Rotation vector (axis·angle, rad, base frame) that turns ``q_actual`` into ``q_desired``.

    It is the log of q_e = q_d ⊗ q_a*; q and −q are the same rotation (double cover), so q_e
    is taken with w ≥ 0 and the angle is in [0, π]: the error is always the short way round.
    """
    x1, y1, z1, w1 = _quat("q_desired", q_desired)
    x2, y2, z2, w2 = _quat("q_actual", q_actual)
    x2, y2, z2 = -x2, -y2, -z2  # conjugate of the actual orientation
    x = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
    y = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
    z = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
    w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    if w < 0.0:  # double cover: −q_e is the same rotation the short way
        x, y, z, w = -x, -y, -z, -w
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return np.array([2.0 * x, 2.0 * y, 2.0 * z])
    f = 2.0 * math.atan2(s, w) / s
    return np.array([f * x, f * y, f * z])


def pose_error(position_desired, orientation_desired, position, orientation) -> np.ndarray:
    """e = x_d − x of eq. 2: position error (m) then the orientation error (rad), shape (6,)."""
    pd = np.asarray(position_desired, dtype=float)
    p = np.asarray(position, dtype=float)
    if pd.shape != (3,) or p.shape != (3,):
        raise ValueError(f"positions must have shape (3,), got {pd.shape} and {p.shape}")
    out = np.empty(6)
    out[:3] = pd - p
    out[3:] = orientation_error(orientation_desired, orientation)
    return out


def impedance_wrench(error, twist, stiffness, damping) -> np.ndarray:
    """Commanded wrench F = K e − D ẋ (N, N·m), diagonal K and D of shape (6,)."""
    return (np.asarray(stiffness, dtype=float) * np.asarray(error, dtype=float)
            - np.asarray(damping, dtype=float) * np.asarray(twist, dtype=float))


def impedance_torque(jacobian, gravity, error, twist, stiffness, damping) -> np.ndarray:
    """Joint torques τ = Jᵀ (K e − D ẋ) + g (seed 000 eq. 2), N·m, shape (n,).

    ``jacobian`` is the 6×n geometric Jacobian of the TCP (linear rows first) in the base
    frame, ``twist`` = J q̇ the TCP's linear and angular velocity, ``gravity`` the n joint
    torques to compensate (see the module docstring).
    """
    J = np.asarray(jacobian, dtype=float)
    g = np.asarray(gravity, dtype=float)
    if J.ndim != 2 or J.shape[0] != 6 or g.shape != (J.shape[1],):
        raise ValueError(f"need a 6×n Jacobian and n gravity torques, got {J.shape} and {g.shape}")
    return J.T @ impedance_wrench(error, twist, stiffness, damping) + g


def null_space_torque(jacobian, torque, *, damping: float = 1e-6) -> np.ndarray:
    """The part of joint ``torque`` that exerts no static wrench at the TCP:
    (I − Jᵀ (J Jᵀ)⁻¹ J) τ, for a redundant arm's posture task (7 joints, 6 Cartesian axes);
    ``damping`` regularises J Jᵀ near singularities. ``torque`` may be an n×m matrix (each
    column projected): with the identity it returns the projector itself."""
    J = np.asarray(jacobian, dtype=float)
    t = np.asarray(torque, dtype=float)
    if J.ndim != 2 or J.shape[0] != 6 or t.shape[:1] != (J.shape[1],) or t.ndim > 2:
        raise ValueError(f"need a 6×n Jacobian and n torques (or n×m), got {J.shape} and {t.shape}")
    jjt = J @ J.T
    jjt[np.diag_indices(6)] += damping
    return t - J.T @ np.linalg.solve(jjt, J @ t)


def operational_mass(jacobian, mass_matrix, *, rcond: float = 1e-6) -> np.ndarray:
    """Λ = (J M⁻¹ Jᵀ)⁻¹, the TCP's 6×6 operational-space inertia (kg, kg·m²); near a
    singularity the pseudo-inverse keeps it finite."""
    J = np.asarray(jacobian, dtype=float)
    M = np.asarray(mass_matrix, dtype=float)
    if J.ndim != 2 or J.shape[0] != 6 or M.shape != (J.shape[1], J.shape[1]):
        raise ValueError(f"need a 6×n Jacobian and an n×n mass matrix, got {J.shape} and {M.shape}")
    inv_lambda = J @ np.linalg.solve(M, J.T)
    return np.linalg.pinv(inv_lambda, rcond=rcond, hermitian=True)


def damping_from_ratio(stiffness, operational_inertia, zeta: float = 1.0) -> np.ndarray:
    """Diagonal damping D = 2ζ√(K Λ) per axis: d_i = 2 ζ √(k_i Λ_ii) (N·s/m, N·m·s/rad).

    ζ = 1 is critical damping of each axis taken alone (the diagonal of Λ; the coupling
    terms are ignored, which is what a diagonal D can express).
    """
    k = np.asarray(stiffness, dtype=float)
    lam = np.asarray(operational_inertia, dtype=float)
    if k.shape != (6,) or lam.shape != (6, 6):
        raise ValueError(f"need 6 stiffness values and a 6×6 inertia, got {k.shape} and {lam.shape}")
    if not (math.isfinite(zeta) and zeta >= 0):
        raise ValueError(f"damping ratio zeta must be a finite number >= 0, got {zeta!r}")
    if np.any(k < 0) or not np.all(np.isfinite(k)):
        raise ValueError(f"stiffness must be 6 finite values >= 0, got {stiffness!r}")
    return 2.0 * zeta * np.sqrt(k * np.clip(np.diag(lam), 0.0, None))
