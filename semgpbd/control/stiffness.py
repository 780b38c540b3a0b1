"""Compliance level → Cartesian stiffness (pure numpy).

Seed 000 writes the impedance law with the *compliance* matrix K_C (eq. 2 uses K_C⁻¹): a
"high compliance" is a LOW stiffness, K = K_C⁻¹. The FSM programs a binary level per sample
(seed 000 §II-C1, eq. 4: k_Ci ∈ {k_Ci,min, k_Ci,max}); the continuous mode of seed 001
programs γ(t) ∈ [0, 1].

Stiffness vectors are 6 diagonal entries in base-frame axes: x, y, z (N/m) then rotations
about x, y, z (N·m/rad).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["COMPLIANCE_LEVELS", "stiffness_binary", "stiffness_continuous", "compliance_from_stiffness"]

#: the FSM's binary compliance levels (seed 000 Fig. 3: CL/CH)
COMPLIANCE_LEVELS = ("low", "high")


def _vec6(name: str, v) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (6,) or not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError(f"{name} must be 6 finite values >= 0 (N/m x3, N·m/rad x3), got {v!r}")
    return a


def stiffness_binary(compliance: str, stiff, soft) -> np.ndarray:
    """Stiffness for the binary compliance level of seed 000 eq. 4.

    ``"low"`` compliance → ``stiff`` (K = K_C,min⁻¹); ``"high"`` compliance → ``soft``
    (K = K_C,max⁻¹): high compliance means LOW stiffness.
    """
    if compliance not in COMPLIANCE_LEVELS:
        raise ValueError(f"compliance must be one of {COMPLIANCE_LEVELS}, got {compliance!r}")
    return (_vec6("stiff", stiff) if compliance == "low" else _vec6("soft", soft)).copy()


def stiffness_continuous(gamma: float, stiff, soft) -> np.ndarray:
    """Stiffness for a continuous compliance level γ ∈ [0, 1] (seed 001 eq. 4).

    Seed 001 eq. 4 reads k_online = (k_max − k_min) γ(t) + k_min, which taken literally makes
    the robot *stiffest* at γ = 1; the paper's intent (§2.3-2.4: "γ specifies the level of
    compliance", the operator stiffens the hand to make the robot compliant) is the opposite,
    so it is implemented as

        K(γ) = K_stiff − γ (K_stiff − K_soft),

    i.e. γ = 0 → K_stiff (minimum compliance), γ = 1 → K_soft (maximum compliance), linear in
    between.
    """
    if isinstance(gamma, (bool, str)) or not isinstance(gamma, (int, float, np.floating, np.integer)):
        raise ValueError(f"compliance level gamma must be a number in [0, 1], got {gamma!r}")
    g = float(gamma)
    if not (math.isfinite(g) and 0.0 <= g <= 1.0):
        raise ValueError(f"compliance level gamma must be a finite number in [0, 1], got {gamma!r}")
    k_stiff, k_soft = _vec6("stiff", stiff), _vec6("soft", soft)
    return k_stiff - g * (k_stiff - k_soft)


def compliance_from_stiffness(stiffness) -> np.ndarray:
    """The diagonal of the compliance matrix K_C = K⁻¹ of seed 000 eq. 2 (m/N, rad/(N·m));
    a zero stiffness (free direction) has infinite compliance."""
    k = _vec6("stiffness", stiffness)
    with np.errstate(divide="ignore"):
        return np.where(k > 0, 1.0 / np.where(k > 0, k, 1.0), np.inf)
