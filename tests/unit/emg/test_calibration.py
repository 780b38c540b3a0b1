"""Calibration from the protocol: NMF recovers the generator's synergies; bad recordings refused."""

import itertools

import numpy as np
import pytest

from semgpbd.emg.calibration import CalibrationSettings, fit_calibration
from semgpbd.errors import CalibrationError


def _cos(a, b):
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


def test_fit_explains_the_recording(calibration):
    assert calibration.vaf >= 0.9
    assert calibration.k_ext > 0 and calibration.k_flex > 0
    q = calibration.quality
    assert q["relaxed_cc_mean"] < 0.2
    assert q["stiff_cc_mean"] > 0.7
    assert q["separation"] > 0.1


def test_nmf_recovers_true_synergies_with_correct_labels(calibration):
    from semgpbd_sim.emg_source import SimEmgSource

    with SimEmgSource(seed=3) as emg:
        true = emg.model.true_synergies()  # columns ext, flex
    est = calibration.synergies
    best = max(itertools.permutations(range(2)),
               key=lambda p: sum(_cos(est[:, p[j]], true[:, j]) for j in range(2)))
    for j in range(2):
        assert _cos(est[:, best[j]], true[:, j]) >= 0.9
    # and the protocol-based assignment picked that same matching: column 0 is extension
    assert best == (0, 1)


def test_fit_is_deterministic(protocol_recording):
    rec = protocol_recording
    a = fit_calibration(rec.raw, rec.sample_rate, rec.phases)
    b = fit_calibration(rec.raw, rec.sample_rate, rec.phases)
    np.testing.assert_array_equal(a.synergies, b.synergies)


def test_closure_scaling_maps_relaxed_range_to_half_unit(calibration, protocol_recording):
    from semgpbd.emg.estimator import EmgPipeline

    rec = protocol_recording
    _, est = EmgPipeline(calibration).update(rec.raw)
    t = np.arange(len(est.cc)) / rec.sample_rate
    closed = np.zeros(len(t), bool)
    opened = np.zeros(len(t), bool)
    for p in rec.phases:
        if p.block != "relaxed":
            continue
        late = (t >= p.t0 + p.duration / 2) & (t < p.t1)
        if p.action == "close":
            closed |= late
        elif p.action == "open":
            opened |= late
    assert est.closure[closed].mean() > 0.25   # closed hand → ρ_ref towards +0.5
    assert est.closure[opened].mean() < -0.1   # open hand → towards −0.5
    assert est.closure.min() >= -0.5 and est.closure.max() <= 0.5


def test_refuses_flat_channel(protocol_recording):
    rec = protocol_recording
    raw = rec.raw.copy()
    raw[:, 3] = 1e-3  # DC only: electrode off the skin
    with pytest.raises(CalibrationError, match="channel 3 is flat"):
        fit_calibration(raw, rec.sample_rate, rec.phases)


def test_refuses_saturated_channel(protocol_recording):
    rec = protocol_recording
    raw = rec.raw.copy()
    rail = 0.3 * np.abs(raw[:, 2]).max()
    raw[:, 2] = np.clip(raw[:, 2], -rail, rail)
    with pytest.raises(CalibrationError, match="channel 2 is saturated"):
        fit_calibration(raw, rec.sample_rate, rec.phases)


def test_refuses_saturation_against_known_full_scale(protocol_recording):
    rec = protocol_recording
    raw = rec.raw.copy()
    fs_v = 0.5 * np.abs(raw).max()
    counts = (np.abs(raw) >= 0.999 * fs_v).sum(axis=0)
    worst = int(np.argmax(counts))
    raw = np.clip(raw, -fs_v, fs_v)  # an ADC whose range is too small for this subject
    with pytest.raises(CalibrationError, match=f"channel {worst} is saturated"):
        fit_calibration(raw, rec.sample_rate, rec.phases, full_scale_v=float(fs_v))


def test_refuses_too_short(protocol_recording):
    rec = protocol_recording
    half = rec.raw[: rec.raw.shape[0] // 2]
    with pytest.raises(CalibrationError, match="too short"):
        fit_calibration(half, rec.sample_rate, rec.phases)


def test_refuses_when_relaxed_and_stiff_look_alike(protocol_recording):
    """A subject who never stiffens: the stiff block is a copy of the relaxed one."""
    rec = protocol_recording
    fs = rec.sample_rate
    relaxed_end = max(p.t1 for p in rec.phases if p.block == "relaxed" and p.action != "rest")
    stiff_start = min(p.t0 for p in rec.phases if p.block == "stiff")
    raw = rec.raw.copy()
    a, b = int(stiff_start * fs), int(relaxed_end * fs)
    seg = rec.raw[: b]
    raw[a: a + len(seg)] = seg[: raw.shape[0] - a]
    with pytest.raises(CalibrationError, match="cannot be told apart"):
        fit_calibration(raw, fs, rec.phases)


def test_refuses_non_finite(protocol_recording):
    rec = protocol_recording
    raw = rec.raw.copy()
    raw[100, 4] = np.nan
    with pytest.raises(CalibrationError, match="sample 100, channel 4"):
        fit_calibration(raw, rec.sample_rate, rec.phases)


def test_refuses_below_min_vaf(protocol_recording):
    rec = protocol_recording
    with pytest.raises(CalibrationError, match="VAF"):
        fit_calibration(rec.raw, rec.sample_rate, rec.phases,
                        settings=CalibrationSettings(min_vaf=0.9999))


def test_other_subjects_calibrate_too(make_protocol):
    for seed in (11, 12):
        rec = make_protocol(seed=seed, electrode_shift_deg=20.0 * (seed - 11))
        cal = fit_calibration(rec.raw, rec.sample_rate, rec.phases)
        assert cal.vaf >= 0.9
        assert cal.quality["relaxed_cc_mean"] < 0.2
