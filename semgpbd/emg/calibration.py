"""Calibration of the synergy model from the protocol recording (NMF, 2 components).

Seed 001 §2.4 (eqs. 5–7) and seed 002 §2.2 (eqs. 1–5): the RMS envelopes of the protocol
(open/close ×2 relaxed, ×2 stiffened) form E_off (samples × L); NMF with two components gives
the synergy matrix M = [s_ext s_flex] and the offline drives U_off. Which component is
extension and which flexion is read off the protocol phases (the flexion drive is the one
higher while the relaxed hand is held closed). The scalings k_ext, k_flex are the mean
drives over the stiffened samples S (seed 001 eq. 7), and a, b scale the closure reference
ρ = a (u_e − u_f + b) into [−0.5, 0.5] (seed 002 eq. 5).

A recording that cannot support this is refused with :class:`CalibrationError` saying why:
a flat channel, a saturated channel, a recording too short, relaxed and stiffened phases
that cannot be told apart, or extension and flexion that cannot be told apart.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass, field
from typing import Any, Sequence

import numpy as np

from semgpbd.emg.notch_highpass_rms import FilterSpec, StreamingEmgFilter
from semgpbd.emg.protocol import Phase
from semgpbd.errors import CalibrationError

__all__ = ["CALIBRATION_VERSION", "CalibrationSettings", "Calibration", "fit_calibration",
           "check_recording"]

CALIBRATION_VERSION = 1

#: samples after the start ignored while the high-pass and RMS window settle (s)
_SETTLE_S = 0.3
#: NMF runs on the envelope decimated to this rate (the 200 ms RMS is smooth far below it)
_NMF_RATE_HZ = 100.0


@dataclass(frozen=True)
class CalibrationSettings:
    """Thresholds of the refusal checks (see the ``[calibration]`` config section)."""

    min_phase_s: float = 0.5
    nmf_restarts: int = 4
    min_vaf: float = 0.6
    min_stiff_ratio: float = 1.5
    flat_v: float = 0.5e-6           # channel std below this (V) counts as flat
    saturation_fraction: float = 0.001  # share of samples at the rail that counts as saturated
    deadzone: float = 0.1
    seed: int = 0

    @classmethod
    def from_config(cls, calibration: dict, estimator: dict | None = None, seed: int = 0) -> "CalibrationSettings":
        return cls(min_phase_s=float(calibration.get("min_phase_s", 0.5)),
                   nmf_restarts=int(calibration.get("nmf_restarts", 4)),
                   min_vaf=float(calibration.get("min_vaf", 0.6)),
                   min_stiff_ratio=float(calibration.get("min_stiff_ratio", 1.5)),
                   deadzone=float((estimator or {}).get("deadzone", 0.1)), seed=int(seed))


@dataclass(frozen=True)
class Calibration:
    """Everything the online estimator needs, plus quality figures.

    ``synergies``: L × 2 (columns s_ext, s_flex, unit norm); ``k_ext``/``k_flex``: drive
    scalings (seed 001 eq. 7); ``closure_a``/``closure_b``: seed 002 eq. 5.
    """

    sample_rate: float
    channels: int
    synergies: np.ndarray
    k_ext: float
    k_flex: float
    closure_a: float
    closure_b: float
    deadzone: float
    filter: dict[str, Any]
    quality: dict[str, float]
    protocol: list[dict[str, Any]] = field(default_factory=list)
    version: int = CALIBRATION_VERSION

    def filter_spec(self) -> FilterSpec:
        return FilterSpec(**self.filter)

    @property
    def vaf(self) -> float:
        return float(self.quality["vaf"])

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["synergies"] = np.asarray(self.synergies).tolist()
        return d


def _mask(t: np.ndarray, phases: Sequence[Phase], pred, tail_only: bool = False) -> np.ndarray:
    m = np.zeros(t.shape, dtype=bool)
    for p in phases:
        if pred(p):
            t0 = p.t0 + (p.duration / 2 if tail_only else 0.0)
            m |= (t >= t0) & (t < p.t1)
    return m


def check_recording(raw: np.ndarray, sample_rate: float, phases: Sequence[Phase], *,
                    full_scale_v: float | None = None,
                    settings: CalibrationSettings = CalibrationSettings()) -> np.ndarray:
    """Refuse recordings that cannot support a calibration; returns the float64 samples."""
    x = np.asarray(raw)
    if x.ndim != 2 or x.shape[1] < 2:
        raise CalibrationError(f"calibration needs a recording of shape [samples, channels>=2], "
                               f"got {x.shape}")
    x = x.astype(np.float64, copy=False)
    if not np.isfinite(x).all():
        s, c = np.argwhere(~np.isfinite(x))[0]
        raise CalibrationError(f"the recording has a non-finite value at sample {s}, channel {c}; "
                               "record again (check the link)")
    if not phases:
        raise CalibrationError("no protocol phases were given; cannot tell relaxed from stiffened samples")
    need = max(p.t1 for p in phases)
    have = x.shape[0] / sample_rate
    if have + 1.0 / sample_rate < need:
        raise CalibrationError(f"recording too short: {have:.2f} s recorded, the protocol needs "
                               f"{need:.2f} s; record the whole protocol")
    for block in ("relaxed", "stiff"):
        dur = sum(p.duration for p in phases if p.block == block and p.action != "rest")
        if dur < 2 * settings.min_phase_s:
            raise CalibrationError(f"recording too short: the {block} open/close phases last "
                                   f"{dur:.2f} s in all, at least {2 * settings.min_phase_s:.2f} s needed")
    std = x.std(axis=0)
    for c in np.flatnonzero(std < settings.flat_v):
        raise CalibrationError(f"channel {c} is flat (std {std[c] * 1e6:.3f} µV < "
                               f"{settings.flat_v * 1e6:.1f} µV): check that electrode's skin contact")
    n = x.shape[0]
    at_rail = np.zeros(x.shape[1], dtype=int)
    for c in range(x.shape[1]):
        col = x[:, c]
        if full_scale_v is not None:
            at_rail[c] = np.count_nonzero(np.abs(col) >= 0.999 * full_scale_v)
        else:  # unknown range: a clipped ADC repeats its extreme value exactly
            hits = max(np.count_nonzero(col == col.max()), np.count_nonzero(col == col.min()))
            at_rail[c] = hits if hits >= 5 else 0
    bad = np.flatnonzero(at_rail > settings.saturation_fraction * n)
    if bad.size:
        c = int(bad[np.argmax(at_rail[bad])])
        others = [int(b) for b in bad if b != c]
        also = f" (also saturated: channel{'s' if len(others) > 1 else ''} " \
               f"{', '.join(map(str, others))})" if others else ""
        raise CalibrationError(f"channel {c} is saturated: {at_rail[c]} of {n} samples "
                               f"({100 * at_rail[c] / n:.2f} %) sit at the ADC limit{also}; lower "
                               "the gain or move the armband, then record again")
    return x


def _nmf(E: np.ndarray, restarts: int, seed: int) -> tuple[np.ndarray, np.ndarray, float]:
    from sklearn.decomposition import NMF
    from sklearn.exceptions import ConvergenceWarning

    best = None
    inits = [("nndsvda", seed)] + [("random", seed + 1 + i) for i in range(max(0, restarts - 1))]
    for init, rs in inits:
        model = NMF(n_components=2, init=init, random_state=rs, max_iter=400, tol=1e-5)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            U = model.fit_transform(E)
        err = float(model.reconstruction_err_)
        if best is None or err < best[2]:
            best = (U, model.components_.T.copy(), err)
    assert best is not None
    return best


def fit_calibration(raw: np.ndarray, sample_rate: float, phases: Sequence[Phase], *,
                    spec: FilterSpec | None = None, full_scale_v: float | None = None,
                    settings: CalibrationSettings = CalibrationSettings()) -> Calibration:
    """Fit the synergy model to a protocol recording ``raw`` [samples, L] (V) at ``sample_rate``.

    ``phases`` are the protocol phases (times from the recording's first sample).
    """
    x = check_recording(raw, sample_rate, phases, full_scale_v=full_scale_v, settings=settings)
    spec = spec if spec is not None else FilterSpec(sample_rate=sample_rate)
    if abs(spec.sample_rate - sample_rate) > 1e-9:
        raise ValueError(f"filter spec is for {spec.sample_rate} Hz but the recording is {sample_rate} Hz")
    L = x.shape[1]
    env = StreamingEmgFilter(spec, L).process(x)
    t = np.arange(x.shape[0]) / sample_rate
    usable = t >= _SETTLE_S
    step = max(1, int(round(sample_rate / _NMF_RATE_HZ)))
    keep = np.zeros_like(usable)
    keep[::step] = True
    sel = usable & keep
    E = env[sel]
    ts = t[sel]

    relaxed = _mask(ts, phases, lambda p: p.block == "relaxed")
    stiff = _mask(ts, phases, lambda p: p.block == "stiff" and p.action != "rest")
    if stiff.sum() < 3 or relaxed.sum() < 3:
        raise CalibrationError("the recording holds too few relaxed or stiffened samples after the "
                               f"first {_SETTLE_S} s; record the whole protocol")
    power = (E ** 2).sum(axis=1)
    ratio = float(power[stiff].mean() / max(power[relaxed].mean(), 1e-30))
    if ratio < settings.min_stiff_ratio:
        raise CalibrationError(
            f"relaxed and stiffened phases cannot be told apart: the stiffened phases carry "
            f"{ratio:.2f}× the EMG power of the relaxed ones, at least {settings.min_stiff_ratio}× "
            "is needed. Stiffen the hand as much as you can during the second block and record again")

    U, M, _ = _nmf(E, settings.nmf_restarts, settings.seed)
    norms = np.linalg.norm(M, axis=0)
    if np.any(norms <= 0):
        raise CalibrationError("NMF found an empty synergy; the recording has too little structure")
    M = M / norms
    U = U * norms
    vaf = float(1.0 - np.sum((E - U @ M.T) ** 2) / np.sum(E ** 2))

    # assignment (seed 002 §2.2): flexion is the drive that is higher with the relaxed hand held
    # closed than held open
    closed = _mask(ts, phases, lambda p: p.block == "relaxed" and p.action == "close", tail_only=True)
    opened = _mask(ts, phases, lambda p: p.block == "relaxed" and p.action in ("open", "rest"),
                   tail_only=True)
    if closed.sum() < 2 or opened.sum() < 2:
        raise CalibrationError("the relaxed block has no usable closed/open samples to tell flexion "
                               "from extension")
    scale = U.mean(axis=0) + 1e-30
    score = (U[closed].mean(axis=0) - U[opened].mean(axis=0)) / scale
    flex = int(np.argmax(score))
    ext = 1 - flex
    if score[flex] - score[ext] < 0.2:
        raise CalibrationError(
            "extension and flexion cannot be told apart: both synergies change alike between the "
            f"open and the closed hand (scores {score[0]:.2f}, {score[1]:.2f}); check the armband "
            "covers flexors and extensors and record again")
    M = M[:, [ext, flex]]
    U = U[:, [ext, flex]]

    k = U[stiff].mean(axis=0)  # seed 001 eq. 7
    if np.any(k <= 0):
        raise CalibrationError("a drive is zero over the stiffened phases; stiffen the whole hand")
    a_ = U / k
    cc = np.clip(np.minimum(a_[:, 0], a_[:, 1]), 0, 1)
    relaxed_moving = _mask(ts, phases, lambda p: p.block == "relaxed" and p.action != "rest")

    # closure scaling (seed 002 eq. 5): the relaxed block's u_e − u_f range maps to [−0.5, 0.5],
    # closed hand (flexion) → +0.5, hence a < 0
    dx = (U[:, 0] - U[:, 1])[relaxed]
    lo, hi = np.percentile(dx, [2.0, 98.0])
    if hi - lo <= 1e-12:
        raise CalibrationError("the relaxed open/close motion does not change the drives; "
                               "open and close the hand fully during the first block")
    closure_a = -1.0 / (hi - lo)
    closure_b = -(hi + lo) / 2.0

    cos = float(M[:, 0] @ M[:, 1])
    quality = {
        "vaf": vaf,
        "separation": 1.0 - cos,
        "synergy_cosine": cos,
        "stiff_ratio": ratio,
        "relaxed_cc_mean": float(cc[relaxed_moving].mean()),
        "stiff_cc_mean": float(cc[stiff].mean()),
        "flex_score": float(score[flex]),
        "ext_score": float(score[ext]),
    }
    if vaf < settings.min_vaf:
        raise CalibrationError(f"the two-synergy model explains only {100 * vaf:.1f} % of the EMG "
                               f"variance (VAF), below the {100 * settings.min_vaf:.0f} % required; "
                               "check the armband placement and record again")
    if quality["relaxed_cc_mean"] >= 0.5:
        raise CalibrationError(
            "relaxed and stiffened phases cannot be told apart: the relaxed motions already read as "
            f"{quality['relaxed_cc_mean']:.2f} co-contraction; relax during the first block and "
            "stiffen hard during the second, then record again")
    return Calibration(
        sample_rate=float(sample_rate), channels=L, synergies=M, k_ext=float(k[0]), k_flex=float(k[1]),
        closure_a=float(closure_a), closure_b=float(closure_b), deadzone=settings.deadzone,
        filter=asdict(spec), quality=quality,
        protocol=[asdict(p) for p in phases])
