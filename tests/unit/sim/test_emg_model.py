"""The synthetic forearm sEMG model: streaming, seeding, physiology (Fuglevand 1993), levels."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as ss

from semgpbd_sim.emg_conditions import condition_options, make_conditions
from semgpbd_sim.emg_model import (A_EXT, A_FLEX, MFR_HZ, N_CHANNELS, PFR1_HZ, ForearmEmgModel,
                                   MotorUnitPool, drives, hermite_rodriguez_muap)

FS = 1000.0
#: the clean simulator (every real-world condition off), for tests of the bare model
CLEAN = make_conditions("none")


def held(model: ForearmEmgModel, seconds: float, closure: float, cc: float) -> np.ndarray:
    n = int(round(seconds * model.sample_rate))
    return model.generate(np.full(n, closure), np.full(n, cc)).astype(np.float64)


def rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(x ** 2, axis=0))


def cosine(a: np.ndarray, b: np.ndarray) -> float:
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


@pytest.fixture(scope="module")
def strong() -> np.ndarray:
    """3 s at maximum co-contraction (hand half closed), first 0.2 s dropped."""
    return held(ForearmEmgModel(seed=11), 3.2, 0.5, 1.0)[200:]


@pytest.fixture(scope="module")
def rest() -> np.ndarray:
    """3 s with no drive at all (neutral posture, relaxed)."""
    return held(ForearmEmgModel(seed=11), 3.0, 0.5, 0.0)


# drives ------------------------------------------------------------------------------------
def test_drives_cc_is_the_smaller_drive_everywhere():
    c, k = np.meshgrid(np.linspace(0, 1, 21), np.linspace(0, 1, 21))
    he, hf = drives(c, k)
    np.testing.assert_allclose(np.minimum(he, hf), k, atol=1e-12)
    assert he.min() >= 0 and hf.min() >= 0 and he.max() <= 1 and hf.max() <= 1


def test_drives_relaxed_hand_uses_flexors_to_close_and_extensors_to_open():
    he, hf = drives([1.0, 0.0, 0.5], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(hf, [A_FLEX, 0.0, 0.0])
    np.testing.assert_allclose(he, [0.0, A_EXT, 0.0])
    assert A_EXT < A_FLEX
    he, hf = drives([0.0, 1.0], [1.0, 1.0])
    np.testing.assert_allclose(he, 1.0)
    np.testing.assert_allclose(hf, 1.0)


# streaming and seeding -----------------------------------------------------------------------
@pytest.mark.parametrize("fs", [1000.0, 200.0])
def test_chunked_generation_equals_one_shot(fs):
    n = int(3 * fs)
    t = np.arange(n) / fs
    closure = 0.5 - 0.5 * np.cos(2 * np.pi * t / 1.5)
    cc = np.clip(t - 1.0, 0.0, 1.0)
    one = ForearmEmgModel(seed=3, sample_rate=fs)
    whole = one.generate(closure, cc)
    many = ForearmEmgModel(seed=3, sample_rate=fs)
    rng = np.random.default_rng(0)
    parts, i = [], 0
    while i < n:
        size = int(rng.choice([1, 2, 7, 10, 33, 128, 500, 2500]))
        parts.append(many.generate(closure[i:i + size], cc[i:i + size]))
        i += size
    pieces = np.concatenate(parts)
    assert pieces.shape == whole.shape == (n, N_CHANNELS)
    np.testing.assert_array_equal(many.spike_counts, one.spike_counts)
    np.testing.assert_allclose(pieces, whole, rtol=0, atol=1e-12)
    assert many.samples_generated == n


def test_same_seed_same_signal_other_seed_other_subject():
    a = held(ForearmEmgModel(seed=5), 0.5, 0.5, 0.8)
    b = held(ForearmEmgModel(seed=5), 0.5, 0.5, 0.8)
    c = held(ForearmEmgModel(seed=6), 0.5, 0.5, 0.8)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c, atol=1e-6)
    assert not np.allclose(ForearmEmgModel(seed=5).true_synergies(), ForearmEmgModel(seed=6).true_synergies(),
                           atol=1e-3)


def test_output_is_float32_volts_of_eight_channels():
    y = ForearmEmgModel(seed=0).generate(np.zeros(17), np.zeros(17))
    assert y.dtype == np.float32 and y.shape == (17, 8)
    assert ForearmEmgModel(seed=0).generate(np.zeros(0), np.zeros(0)).shape == (0, 8)


# motor units (Fuglevand 1993) -----------------------------------------------------------------
def test_pool_thresholds_and_peak_rates_follow_fuglevand():
    pool = MotorUnitPool(120)
    assert pool.rte[0] == pytest.approx(np.exp(np.log(30) / 120))
    assert pool.rte[-1] == pytest.approx(30.0)
    assert pool.pfr[0] == pytest.approx(35 - 10 * pool.rte[0] / 30)
    assert pool.pfr[-1] == pytest.approx(25.0)
    assert pool.e_max == pytest.approx(30 + 25 - 8)
    r = pool.rates([5.0, pool.e_max])
    assert np.all(r[0][pool.rte > 5.0] == 0) and np.all(r[0][pool.rte <= 5.0] >= MFR_HZ)
    np.testing.assert_allclose(r[1], pool.pfr)


def test_recruitment_and_rate_coding_rise_with_excitation():
    flex_muscle = 3  # FDS (weight 1): its excitation is h_flex · E_max
    levels = [0.1, 0.3, 0.6, 1.0]
    active, mean_rate_first10 = [], []
    for h in levels:
        m = ForearmEmgModel(seed=2)
        units = np.flatnonzero((m.motor_unit_muscle == flex_muscle) & ~m.motor_unit_is_sparse)
        pool = m.pools[flex_muscle]
        n = int(0.5 * FS)
        m.generate_from_drives(np.zeros(n), np.full(n, h))  # settle
        before = m.spike_counts
        m.generate_from_drives(np.zeros(4 * n), np.full(4 * n, h))
        counts = (m.spike_counts - before)
        rate = counts[units] / 2.0
        on = rate > 0
        expected = pool.rates(h * pool.e_max)
        # every unit the law recruits fires, no other does, at the Fuglevand rate (2 s of ISIs)
        np.testing.assert_array_equal(on, expected > 0)
        np.testing.assert_allclose(rate[on], expected[on], rtol=0.12, atol=1.0)
        assert rate[on].min() >= 0.8 * MFR_HZ
        assert np.all(rate <= 1.08 * pool.pfr + 1.0)
        # the other group's muscles stay silent
        assert counts[np.isin(m.motor_unit_muscle, [0, 1, 2])].sum() == 0
        active.append(int(on.sum()))
        mean_rate_first10.append(rate[:10].mean())
    assert active == sorted(active) and len(set(active)) == len(active)
    # rate coding: the earliest units speed up with excitation until they reach their peak rate
    assert mean_rate_first10[0] + 5 < mean_rate_first10[1] < mean_rate_first10[2] - 5
    assert np.all(np.diff(mean_rate_first10) >= -0.5)
    assert active[-1] == len(units)
    assert mean_rate_first10[-1] == pytest.approx(PFR1_HZ, rel=0.06)


def test_interspike_intervals_vary_with_cv_about_0_2():
    m = ForearmEmgModel(seed=4, record_spikes=True)
    n = int(6 * FS)
    m.generate_from_drives(np.zeros(n), np.full(n, 0.5))
    units = np.flatnonzero(m.motor_unit_muscle == 3)[:60:6]
    cvs = []
    for u in units:
        isi = np.diff(m.spike_times(u))
        cvs.append(isi.std() / isi.mean())
    assert 0.15 <= np.median(cvs) <= 0.25


# signal ------------------------------------------------------------------------------------
def test_rms_grows_with_cocontraction():
    means = []
    for cc in [0.0, 0.25, 0.5, 0.75, 1.0]:
        r = rms(held(ForearmEmgModel(seed=7), 1.2, 0.5, cc)[200:])
        means.append(r)
    means = np.array(means)
    assert np.all(np.diff(means.mean(axis=1)) > 0)
    assert np.all(np.diff(means, axis=0) > 0)  # on every channel


def test_both_groups_are_high_at_full_cocontraction_only():
    model = ForearmEmgModel(seed=8)
    W = model.true_synergies()
    ext_ch = int(np.argmax(W[:, 0] - W[:, 1]))
    flex_ch = int(np.argmax(W[:, 1] - W[:, 0]))
    stiff = rms(held(ForearmEmgModel(seed=8), 1.2, 0.5, 1.0)[200:])
    closed = rms(held(ForearmEmgModel(seed=8), 1.2, 1.0, 0.0)[200:])
    opened = rms(held(ForearmEmgModel(seed=8), 1.2, 0.0, 0.0)[200:])
    assert stiff[ext_ch] > 100e-6 and stiff[flex_ch] > 100e-6
    assert stiff[ext_ch] > 2 * opened[ext_ch] and stiff[flex_ch] > 2 * closed[flex_ch]
    assert closed[flex_ch] > 3 * closed[ext_ch]
    assert opened[ext_ch] > 3 * opened[flex_ch]


def test_spectrum_of_a_strong_contraction_is_physiological(strong):
    f, p = ss.welch(strong, fs=FS, nperseg=512, axis=0)
    band = p[(f >= 20) & (f <= 450)].sum(axis=0) / p.sum(axis=0)
    assert np.all(band >= 0.9)
    cum = np.cumsum(p, axis=0) / p.sum(axis=0)
    median_f = np.array([f[np.searchsorted(cum[:, j], 0.5)] for j in range(N_CHANNELS)])
    assert np.all((median_f >= 50) & (median_f <= 150)), median_f


def test_mains_line_is_visible_at_rest(rest):
    f, p = ss.welch(rest, fs=FS, nperseg=1000, axis=0)
    line = p[np.argmin(np.abs(f - 50.0))]
    floor = np.median(p[(f > 60) & (f < 400)], axis=0)
    assert np.all(line > 20 * floor)
    y60 = held(ForearmEmgModel(seed=11, mains_hz=60.0), 3.0, 0.5, 0.0)
    f, p = ss.welch(y60, fs=FS, nperseg=1000, axis=0)
    assert np.all(p[np.argmin(np.abs(f - 60.0))] > 20 * p[np.argmin(np.abs(f - 50.0))])


def test_levels_are_physiological(strong):
    rest = held(ForearmEmgModel(seed=11, conditions=CLEAN), 3.0, 0.5, 0.0)  # raw: no DC, wander
    r_rest = rms(rest)
    assert np.all(r_rest < 10e-6) and np.all(r_rest > 1e-6)  # noise and mains, no EMG
    r = rms(strong)
    assert 0.1e-3 <= r.max() <= 1e-3
    assert np.abs(strong).max() < 5e-3  # well inside a 5 mV ADC range


def test_gain_scales_the_emg_not_the_noise():
    # clean: the baseline and cable artefacts of the typical conditions are not EMG either
    base = rms(held(ForearmEmgModel(seed=9, conditions=CLEAN), 1.0, 0.5, 1.0)[200:])
    double = rms(held(ForearmEmgModel(seed=9, gain=2.0, conditions=CLEAN), 1.0, 0.5, 1.0)[200:])
    np.testing.assert_allclose(double / base, 2.0, rtol=0.02)
    quiet = rms(held(ForearmEmgModel(seed=9, gain=2.0, conditions=CLEAN), 1.0, 0.5, 0.0)[200:])
    assert np.all(quiet < 10e-6)


def test_myo_like_200hz_mode():
    m = ForearmEmgModel(seed=11, sample_rate=200.0)
    y = held(m, 3.0, 0.5, 1.0)[40:]
    assert y.shape == (560, 8)
    r = rms(y)
    ref = ForearmEmgModel(seed=11).expected_rms(1.0, 1.0)
    np.testing.assert_allclose(r, ref, rtol=0.25)


# synergies -----------------------------------------------------------------------------------
def test_true_synergies_are_unit_nonnegative_and_distinct():
    W = ForearmEmgModel(seed=1).true_synergies()
    assert W.shape == (8, 2)
    assert np.all(W >= 0)
    np.testing.assert_allclose(np.linalg.norm(W, axis=0), 1.0)
    assert cosine(W[:, 0], W[:, 1]) < 0.9


@pytest.mark.parametrize("column, drive", [(0, (1.0, 0.0)), (1, (0.0, 1.0))])
def test_true_synergies_match_simulated_rms_of_each_drive_alone(column, drive):
    # typical motor units, crosstalk, fatigue...; no DC offsets or baseline wander, whose 2 s
    # realisation is not their expected power (a DC of 80 µV times a wander offset of 4 µV
    # is a cross term as large as a 45 µV channel's EMG power)
    m = ForearmEmgModel(seed=1, conditions=make_conditions("typical", **condition_options("baseline", "none")))
    n = int(2.2 * FS)
    y = m.generate_from_drives(np.full(n, drive[0]), np.full(n, drive[1])).astype(np.float64)[200:]
    noise = m.expected_rms(0.0, 0.0, include_interference=True)
    emg = np.sqrt(np.maximum(rms(y) ** 2 - noise ** 2, 0.0))
    assert cosine(emg, m.true_synergies()[:, column]) > 0.99
    expected = m.expected_rms(*drive)
    big = expected > 30e-6
    np.testing.assert_allclose(emg[big], expected[big], rtol=0.15)


def test_synergy_pattern_barely_depends_on_the_drive_level():
    m = ForearmEmgModel(seed=1)
    for col, (lo, hi) in enumerate([((0.25, 0), (1, 0)), ((0, 0.3), (0, 1))]):
        assert cosine(m.expected_rms(*lo), m.expected_rms(*hi)) > 0.98


def test_rotating_the_armband_rotates_the_pattern():
    w0 = ForearmEmgModel(seed=3).true_synergies()
    w45 = ForearmEmgModel(seed=3, electrode_shift_deg=45.0).true_synergies()
    np.testing.assert_allclose(w45, np.roll(w0, -1, axis=0), atol=1e-9)
    w10 = ForearmEmgModel(seed=3, electrode_shift_deg=10.0).true_synergies()
    assert not np.allclose(w10, w0, atol=1e-3)


def test_muap_is_zero_mean_unit_peak_and_10_to_20_ms_long():
    t = np.arange(-30, 31) / FS
    for width in (2.5e-3, 4.0e-3):
        for mix in (0.5, 1.0):
            h = hermite_rodriguez_muap(t, width, mix)
            assert abs(h.sum()) < 1e-12 and np.max(np.abs(h)) == pytest.approx(1.0)
            above = np.flatnonzero(np.abs(h) > 0.05)
            assert 10e-3 <= (above[-1] - above[0]) / FS <= 20e-3


# argument checks -----------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, match", [
    ({"seed": -1}, "seed"), ({"seed": 1.5}, "seed"), ({"sample_rate": 50.0}, r"\[100.0, 10000.0\]"),
    ({"mains_hz": 55.0}, "50 or 60"), ({"gain": 0.0}, "gain"), ({"gain": float("nan")}, "gain"),
    ({"electrode_shift_deg": 400.0}, "electrode_shift_deg"), ({"noise_uv": -1.0}, "noise_uv"),
])
def test_bad_constructor_arguments_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ForearmEmgModel(**kwargs)


@pytest.mark.parametrize("closure, cc, match", [
    ([0.5, 1.2], [0.0, 0.0], "closure"), ([0.5, np.nan], [0.0, 0.0], "closure"),
    ([0.5, 0.5], [0.0, -0.1], "cc"), ([0.5, 0.5], [0.0], "same length"), ([[0.5]], [[0.5]], "1-D"),
])
def test_bad_inputs_are_refused(closure, cc, match):
    with pytest.raises(ValueError, match=match):
        ForearmEmgModel(seed=0).generate(closure, cc)
