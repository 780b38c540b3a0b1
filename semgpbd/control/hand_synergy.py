"""Synergy-based myoelectric control of a robotic hand (seed 002 §2.3–2.4, eqs. 5 and 9–12).

The chain, per control tick:

1. closure reference ρ_ref = a (u_e − u_f + b) ∈ [−0.5, 0.5] (eq. 5; the estimator computes
   it, :func:`closure_reference` is the same formula for one sample);
2. dead-zone σ (eq. 10): ρ_ref − ρ̄₁ below ρ̄₁, 0 inside (ρ̄₁, ρ̄₂), ρ_ref − ρ̄₂ above ρ̄₂,
   with ρ̄₁ = −0.1, ρ̄₂ = 0.1 in the seed (:func:`deadzone`);
3. joint velocity references θ̇_ref = K_gain S_P α_v σ (eq. 9): S_P (n_J × n_S, n_S = 3) the
   hand's postural synergy matrix, α_v = (α_closed − α_open)/‖α_closed − α_open‖ the unit
   closure direction in the synergy subspace (α_open, α_closed: the synergy coordinates
   closest to the totally open and totally closed hand, :func:`synergy_coordinates`,
   :func:`synergy_versor`), K_gain = diag(K_T…K_T, K_I…, K_M…, K_R…, K_P…) with each
   finger's gain repeated once per joint of that finger (the seed's UB Hand lists 4 entries
   per finger; our hands have 3 joints per finger);
4. force-dependent finger gains (eq. 11, :func:`finger_gain`): for thumb, index and middle
   K_i = K̄ ((1 − γ)/γ · |f_i|/f̄ + 1) while |f_i| < f̄ and K̄/γ once |f_i| ≥ f̄ (contact):
   K̄ in free space, falling linearly to K̄/γ at the contact threshold f̄; K_R = K_P = 0
   (only thumb, index and middle have tactile sensors: tripodal grasps);
5. thumb-force feedback (eq. 12): ν = e / c_norm for the error e = ||f_T| − f̄_T| up to
   c_norm, 1 beyond, and 0 inside the band e ≤ β (β = 0.03 N in the seed), played as the
   duty cycle of a vibration motor updated once per second (the Hi5 glove's motor takes at
   most 1 Hz), :class:`ThumbForceFeedback` over
   :func:`semgpbd.programming.feedback.normalized_force_feedback` and
   :class:`~semgpbd.programming.feedback.PwmFeedback`; the display cue shows only the sign of
   the error (:func:`error_sign`).

The seed gives ρ̄₁, ρ̄₂, β, the 1 Hz motor limit and the force levels; it does not give K̄, γ,
f̄ or c_norm. :class:`HandSynergyParams` holds our choices (see its docstring).

Pure numpy, clock-free: time enters only as the ``dt`` and ``t`` arguments.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from semgpbd.programming.feedback import PwmFeedback, normalized_force_feedback
from semgpbd.vibration import Pattern

__all__ = ["FINGER_ORDER", "SENSED_FINGERS", "HandSynergyParams", "closure_reference", "deadzone",
           "synergy_coordinates", "synergy_versor", "default_synergy_matrix", "finger_gain",
           "finger_gains", "gain_diagonal", "synergy_velocity", "HandSynergyController",
           "error_sign", "ThumbForceFeedback"]


#: the order of fingers in the joint vector and in K_gain (seed 002 eq. 9)
FINGER_ORDER = ("thumb", "index", "middle", "ring", "pinkie")
#: fingers with a force sensor: their gains follow eq. 11, the others are 0
SENSED_FINGERS = ("thumb", "index", "middle")


@dataclass(frozen=True)
class HandSynergyParams:
    """Constants of eqs. 9–12.

    From the seed: ``rho1``/``rho2`` = ∓0.1 (eq. 10), ``beta`` = 0.03 N (eq. 12, the ±5 % of
    0.6 N tracking band), ``feedback_rate_hz`` = 1 (the Hi5 motor's limit). Ours (the seed
    gives no values): ``k_bar`` = 4 s⁻¹ (free-space gain: at σ = 0.3 our hand closes from
    open onto a 45 mm object in about 2 s), ``gamma`` = 10 (K drops tenfold in contact: the
    "drastic" slow-down of §2.3), ``f_bar`` = 0.05 N (contact threshold: well above the
    sensor's noise, and low enough that index and middle, which share the thumb's force,
    are past it too before the lowest regulated level, 0.2 N on the thumb), ``c_norm`` = 0.2 N (an error of one
    level step, 0.2 N, or more vibrates continuously; the band edge gives a 15 % duty).
    ``min_pulse_s``: shorter PWM pulses are not played (a coin motor does not spin up).
    """

    k_bar: float = 4.0
    gamma: float = 10.0
    f_bar: float = 0.05
    rho1: float = -0.1
    rho2: float = 0.1
    c_norm: float = 0.2
    beta: float = 0.03
    feedback_rate_hz: float = 1.0
    min_pulse_s: float = 0.02

    def __post_init__(self) -> None:
        if not (self.k_bar > 0 and np.isfinite(self.k_bar)):
            raise ValueError(f"k_bar must be a finite gain > 0 (1/s), got {self.k_bar!r}")
        if not (self.gamma >= 1 and np.isfinite(self.gamma)):
            # eq. 11: the gain falls from K̄ in free space to its minimum K̄/γ in contact, so
            # γ >= 1 (γ < 1 would speed the finger up on contact)
            raise ValueError(f"gamma must be a finite scale factor >= 1 (K̄/γ is the minimum gain, "
                             f"seed 002 eq. 11), got {self.gamma!r}")
        if not (self.f_bar > 0 and np.isfinite(self.f_bar)):
            raise ValueError(f"f_bar must be a contact threshold > 0 N, got {self.f_bar!r}")
        if not (-0.5 <= self.rho1 < self.rho2 <= 0.5):
            raise ValueError(f"need -0.5 <= rho1 < rho2 <= 0.5, got {self.rho1!r}, {self.rho2!r}")
        if not (self.c_norm > 0 and 0 <= self.beta < self.c_norm):
            raise ValueError(f"need c_norm > 0 and 0 <= beta < c_norm (N), got {self.c_norm!r}, {self.beta!r}")
        if not self.feedback_rate_hz > 0:
            raise ValueError(f"feedback_rate_hz must be > 0, got {self.feedback_rate_hz!r}")

    @property
    def k_contact(self) -> float:
        """K̄/γ: the gain of a finger in contact (eq. 11, case 2)."""
        return self.k_bar / self.gamma


# -- eqs. 5 and 10 ---------------------------------------------------------------------------
def closure_reference(u_ext, u_flex, a: float, b: float, *, clip: bool = True):
    """Seed 002 eq. 5: ρ_ref = a (u_e − u_f + b), clipped to [−0.5, 0.5] with ``clip``."""
    rho = a * (np.asarray(u_ext, dtype=float) - np.asarray(u_flex, dtype=float) + b)
    return np.clip(rho, -0.5, 0.5) if clip else rho


def deadzone(rho, rho1: float = -0.1, rho2: float = 0.1):
    """Seed 002 eq. 10: σ = ρ − ρ̄₁ for ρ ≤ ρ̄₁, 0 for ρ̄₁ < ρ < ρ̄₂, ρ − ρ̄₂ for ρ ≥ ρ̄₂.

    Scalar in, float out; array in, array out (same as the estimator's ``sigma``).
    """
    if not rho1 < rho2:
        raise ValueError(f"the dead-zone needs rho1 < rho2, got {rho1!r}, {rho2!r}")
    r = np.asarray(rho, dtype=float)
    s = r - np.clip(r, rho1, rho2)
    return float(s) if s.ndim == 0 else s


# -- eq. 9: the postural synergy -----------------------------------------------------------
def default_synergy_matrix(q_open: Sequence[float], q_closed: Sequence[float], *,
                           joints_per_finger: int = 3) -> np.ndarray:
    """A postural synergy matrix S_P (n_J × 3, orthonormal columns) for a hand whose own
    eigenpostures (seed 002 ref. [19], from grasp data) are not available.

    Three eigenpostures: (1) the whole hand closing, each joint by its open→closed travel;
    (2) thumb opposition against the fingers (thumb joints one way, the rest the other);
    (3) curl, proximal joints against distal ones. Orthonormalised in that order. The first
    column is the open→closed difference itself, so α_v = (1, 0, 0) and eq. 9 closes the
    hand straight from the open to the closed posture; a measured S_P (from grasp data)
    spans it only approximately, and eq. 9 then moves along its projection (same code).
    """
    qo = np.asarray(q_open, dtype=float)
    qc = np.asarray(q_closed, dtype=float)
    if qo.shape != qc.shape or qo.ndim != 1 or qo.size % joints_per_finger:
        raise ValueError(f"open and closed postures must be vectors of one length, a multiple of "
                         f"{joints_per_finger}; got shapes {qo.shape}, {qc.shape}")
    travel = np.abs(qc - qo)
    if not np.any(travel > 0):
        raise ValueError("the open and closed postures are the same; no closure direction")
    n = qo.size
    k = np.arange(n) % joints_per_finger
    thumb = np.arange(n) < joints_per_finger
    e1 = travel * np.sign(qc - qo)
    e2 = np.where(thumb, 1.0, -0.5) * travel * np.sign(qc - qo)
    e3 = np.where(k == 0, 1.0, np.where(k == joints_per_finger - 1, -1.0, 0.0)) * travel
    Q, R = np.linalg.qr(np.column_stack([e1, e2, e3]))
    Q = Q * np.sign(np.diag(R))  # keep each column pointing like its eigenposture
    return Q


def synergy_coordinates(S_P: np.ndarray, q: Sequence[float], q_mean: Sequence[float] | None = None) -> np.ndarray:
    """α: the synergy coordinates of the posture closest to ``q`` (least squares),
    ``q ≈ q_mean + S_P α`` (``q_mean`` default 0)."""
    S = np.asarray(S_P, dtype=float)
    d = np.asarray(q, dtype=float) - (0.0 if q_mean is None else np.asarray(q_mean, dtype=float))
    if S.ndim != 2 or d.shape != (S.shape[0],):
        raise ValueError(f"posture of shape {d.shape} does not fit S_P of shape {S.shape}")
    return np.linalg.lstsq(S, d, rcond=None)[0]


def synergy_versor(alpha_open: Sequence[float], alpha_closed: Sequence[float]) -> np.ndarray:
    """Seed 002 §2.3: α_v = (α_closed − α_open) / ‖α_closed − α_open‖."""
    d = np.asarray(alpha_closed, dtype=float) - np.asarray(alpha_open, dtype=float)
    norm = float(np.linalg.norm(d))
    if not norm > 0:
        raise ValueError("α_open and α_closed coincide: the synergy subspace cannot tell the "
                         "open from the closed hand")
    return d / norm


# -- eq. 11: force-dependent gains -----------------------------------------------------------
def finger_gain(f_norm: float, k_bar: float, gamma: float, f_bar: float) -> float:
    """Seed 002 eq. 11 for a sensed finger: K̄ ((1 − γ)/γ · |f|/f̄ + 1) if |f| < f̄, else K̄/γ."""
    f = abs(float(f_norm))
    if not np.isfinite(f):
        raise ValueError(f"finger force must be finite, got {f_norm!r}")
    if f < f_bar:
        return k_bar * ((1.0 - gamma) / gamma * f / f_bar + 1.0)
    return k_bar / gamma


def finger_gains(forces: Mapping[str, float], params: HandSynergyParams) -> np.ndarray:
    """[K_T, K_I, K_M, K_R, K_P] from the fingertip force norms (N) of thumb, index and
    middle (eq. 11); ring and pinkie are 0. A sensed finger missing from ``forces`` raises."""
    out = np.zeros(len(FINGER_ORDER))
    for i, name in enumerate(SENSED_FINGERS):
        if name not in forces:
            raise ValueError(f"finger_gains needs the {name} force; got {sorted(forces)}")
        out[i] = finger_gain(forces[name], params.k_bar, params.gamma, params.f_bar)
    return out


def gain_diagonal(gains: Sequence[float], joints_per_finger: int = 3) -> np.ndarray:
    """The diagonal of K_gain: each finger's gain repeated for each of its joints."""
    return np.repeat(np.asarray(gains, dtype=float), joints_per_finger)


def synergy_velocity(sigma: float, gains: Sequence[float], S_P: np.ndarray, alpha_v: Sequence[float],
                     joints_per_finger: int = 3) -> np.ndarray:
    """Seed 002 eq. 9: θ̇_ref = K_gain S_P α_v σ (rad/s), K_gain from the 5 finger gains."""
    direction = np.asarray(S_P, dtype=float) @ np.asarray(alpha_v, dtype=float)
    return gain_diagonal(gains, joints_per_finger) * direction * float(sigma)


class HandSynergyController:
    """Integrates eq. 9 into joint references for a RobotHand, with the gains of eq. 11.

    ``q_open``/``q_closed``: the totally open and closed postures (rad); ``lower``/``upper``:
    joint limits the references are kept within; ``S_P``: the hand's synergy matrix (default
    :func:`default_synergy_matrix`). α_open and α_closed are the synergy coordinates of the
    two postures about their mean, α_v their versor. The references start at ``q_open``.
    """

    def __init__(self, q_open: Sequence[float], q_closed: Sequence[float], lower: Sequence[float],
                 upper: Sequence[float], params: HandSynergyParams = HandSynergyParams(), *,
                 S_P: np.ndarray | None = None, joints_per_finger: int = 3) -> None:
        self.q_open = np.asarray(q_open, dtype=float)
        self.q_closed = np.asarray(q_closed, dtype=float)
        n = self.q_open.size
        if self.q_closed.shape != (n,) or n != joints_per_finger * len(FINGER_ORDER):
            raise ValueError(f"postures must have {joints_per_finger * len(FINGER_ORDER)} joints "
                             f"({len(FINGER_ORDER)} fingers x {joints_per_finger}); got {self.q_open.shape}, "
                             f"{self.q_closed.shape}")
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        # written so that a NaN limit fails (NaN compares false): finite, and lower <= upper
        if self.lower.shape != (n,) or self.upper.shape != (n,) or not (
                np.isfinite(self.lower).all() and np.isfinite(self.upper).all() and (self.lower <= self.upper).all()):
            raise ValueError("joint limits must be two vectors of finite values of the postures' length with "
                             "lower <= upper")
        self.params = params
        self.joints_per_finger = joints_per_finger
        self.S_P = default_synergy_matrix(self.q_open, self.q_closed, joints_per_finger=joints_per_finger) \
            if S_P is None else np.asarray(S_P, dtype=float)
        if self.S_P.ndim != 2 or self.S_P.shape[0] != n:
            raise ValueError(f"S_P must be {n} x n_S, got {self.S_P.shape}")
        mean = (self.q_open + self.q_closed) / 2
        self.alpha_open = synergy_coordinates(self.S_P, self.q_open, mean)
        self.alpha_closed = synergy_coordinates(self.S_P, self.q_closed, mean)
        self.alpha_v = synergy_versor(self.alpha_open, self.alpha_closed)
        self.direction = self.S_P @ self.alpha_v  # S_P α_v: joint-space closure direction
        self.gains = np.array([params.k_bar] * 3 + [0.0, 0.0])
        self.velocity = np.zeros(n)
        self.reference = np.clip(self.q_open, self.lower, self.upper)

    def reset(self, q: Sequence[float] | None = None) -> None:
        """References back to ``q`` (default: the open posture), gains to free space."""
        q = self.q_open if q is None else np.asarray(q, dtype=float)
        if q.shape != self.lower.shape or not np.isfinite(q).all():
            raise ValueError(f"reset() needs {self.lower.shape[0]} finite joint angles (rad), got {q!r}")
        self.reference = np.clip(q, self.lower, self.upper)
        self.velocity = np.zeros_like(self.reference)
        self.gains = np.array([self.params.k_bar] * 3 + [0.0, 0.0])

    def update(self, sigma: float, forces: Mapping[str, float], dt: float) -> np.ndarray:
        """Advance the references by ``dt`` s with σ and the fingertip forces (N); returns
        θ_ref (rad, a copy). σ is held over ``dt`` (pass the chunk's mean σ)."""
        if not (dt >= 0 and np.isfinite(dt)):
            raise ValueError(f"dt must be a finite time >= 0 s, got {dt!r}")
        if not np.isfinite(sigma):
            raise ValueError(f"sigma must be finite, got {sigma!r}")
        self.gains = finger_gains(forces, self.params)
        self.velocity = gain_diagonal(self.gains, self.joints_per_finger) * self.direction * float(sigma)
        ref = self.reference + self.velocity * dt
        np.clip(ref, self.lower, self.upper, out=ref)
        self.reference = ref
        return ref.copy()


# -- eq. 12: feedback ------------------------------------------------------------------------
def error_sign(f_thumb: float, f_target: float) -> int:
    """The display cue (seed 002 §2.4): +1 when the grasp must get stronger (|f_T| < f̄_T),
    −1 when weaker, 0 exactly on target. The size of the error is only felt (ν)."""
    e = float(f_target) - abs(float(f_thumb))
    return 1 if e > 0 else (-1 if e < 0 else 0)


class ThumbForceFeedback:
    """ν of eq. 12 as a PWM duty cycle on a motor that takes one command per period.

    ``update(t, f_thumb, f_target)`` returns (ν, pattern): ν now, and the pattern to send
    when a new period starts (None otherwise): one pulse of ν·period at full intensity, or
    an empty pattern (silence) when ν = 0 or the pulse would be shorter than ``min_pulse_s``.
    Calls more than a period apart (the feedback was paused, e.g. between trials) start a
    new period grid, never sooner than a period after the last command sent (see
    :class:`semgpbd.programming.feedback.PwmFeedback`).
    """

    def __init__(self, params: HandSynergyParams = HandSynergyParams()) -> None:
        self.params = params
        self.pwm = PwmFeedback(params.feedback_rate_hz, params.min_pulse_s)
        self.nu = 0.0

    @property
    def period(self) -> float:
        return self.pwm.period

    def update(self, t: float, f_thumb: float, f_target: float) -> tuple[float, Pattern | None]:
        p = self.params
        self.nu = normalized_force_feedback(f_thumb, f_target, p.c_norm, p.beta)
        return self.nu, self.pwm.update(t, self.nu)
