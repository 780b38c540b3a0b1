"""The simulated armband's real-world conditions (issue 13): options, presets, statistics.

The figures the statistics are checked against are in docs/emg-simulation.md (real surface
EMG measured on the openhdemg recording and the literature named there). Each statistic is
also checked to *differ* on the clean simulator, so the test can fail.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal as ss
import scipy.stats as st

from semgpbd_sim.emg_conditions import (CONDITION_OPTIONS, CONDITIONS, OPTION_SPECS, SEVERITIES,
                                        EmgConditions, condition_options, make_conditions,
                                        preset_options)
from semgpbd_sim.emg_model import FOREARM_RADIUS_MM, ForearmEmgModel
from semgpbd_sim.emg_source import ArmAcceleration, SimEmgSource

FS = 1000.0
CLEAN = make_conditions("none")
TYPICAL = make_conditions("typical")


def only(condition: str, severity: str = "typical", **extra) -> EmgConditions:
    """The clean armband with one condition switched on."""
    return make_conditions("none", **{**condition_options(condition, severity), **extra})


def held(model: ForearmEmgModel, seconds: float, h_ext: float, h_flex: float, accel=None) -> np.ndarray:
    n = int(round(seconds * model.sample_rate))
    return model.generate_from_drives(np.full(n, h_ext), np.full(n, h_flex), accel).astype(np.float64)


def project_filter(y: np.ndarray, fs: float = FS, mains: float = 50.0) -> np.ndarray:
    """The project's chain in front of the envelope: mains notch (Q 30), 20 Hz high-pass."""
    b, a = ss.iirnotch(mains, 30.0, fs=fs)
    y = ss.filtfilt(b, a, y, axis=0)
    return ss.sosfiltfilt(ss.butter(4, 20.0, "highpass", fs=fs, output="sos"), y, axis=0)


def rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(x ** 2, axis=0))


def median_frequency(y: np.ndarray, fs: float = FS, nperseg: int = 512) -> np.ndarray:
    f, p = ss.welch(y, fs=fs, nperseg=nperseg, axis=0)
    cum = np.cumsum(p, axis=0) / p.sum(axis=0)
    return np.array([np.interp(0.5, cum[:, j], f) for j in range(y.shape[1])])


def top_channels(y: np.ndarray, k: int = 3) -> np.ndarray:
    return np.argsort(rms(y))[-k:]


# options and presets -------------------------------------------------------------------------
def test_every_condition_has_physical_options_at_every_severity():
    names = [n for c in CONDITIONS for n in CONDITION_OPTIONS[c]]
    assert sorted(names) == sorted(OPTION_SPECS)  # each option belongs to exactly one condition
    for sev in SEVERITIES:
        opts = preset_options(sev)
        assert set(opts) == set(OPTION_SPECS)
        for name, value in opts.items():
            unit, lo, hi, meaning = OPTION_SPECS[name]
            assert unit and meaning and lo <= value <= hi, name
    for c in CONDITIONS:
        # off (none) and severe differ from typical for every condition
        assert condition_options(c, "typical") != condition_options(c, "none"), c
        assert condition_options(c, "severe") != condition_options(c, "typical"), c


def test_defaults_are_the_typical_session_and_none_switches_everything_off():
    assert EmgConditions() == TYPICAL
    assert set(TYPICAL.active()) == set(CONDITIONS)
    assert CLEAN.active() == ()
    assert only("fatigue").active() == ("fatigue",)
    with SimEmgSource() as emg:
        assert emg.conditions == TYPICAL
    assert SimEmgSource(conditions="none").conditions == CLEAN
    src = SimEmgSource(conditions="none", shift_mm=5.0)
    assert src.conditions.active() == ("shift",) and src.conditions.shift_mm == 5.0


@pytest.mark.parametrize("kwargs, match", [
    ({"conditions": "awful"}, "conditions must be one of"), ({"conditions": 3}, "conditions must be one of"),
    ({"shift_mm": float("nan")}, "shift_mm"), ({"packet_loss_pct": 80.0}, r"packet_loss_pct.*\[0, 50\]"),
    ({"sparse_units_per_channel": 2.5}, "integer"), ({"adc_bits": True}, "adc_bits"),
    ({"fatigue_recovery_s": 0.0}, "fatigue_recovery_s"),
])
def test_bad_condition_options_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SimEmgSource(**kwargs)


def test_unknown_names_are_refused():
    with pytest.raises(ValueError, match="unknown condition 'rain'"):
        condition_options("rain", "typical")
    with pytest.raises(ValueError, match="severity must be one of"):
        condition_options("motion", "mild")
    with pytest.raises(ValueError, match="unknown emg/sim condition option 'drift_mm'"):
        make_conditions("typical", drift_mm=1.0)


def test_config_checker_accepts_the_options():
    from semgpbd.config import check_options

    check_options(SimEmgSource, {"conditions": "severe", "shift_mm": 4.0, "adc_bits": 8}, "devices.emg.options",
                  None)


# streaming -----------------------------------------------------------------------------------
@pytest.mark.parametrize("fs", [1000.0, 200.0])
def test_severe_conditions_are_chunk_invariant(fs):
    cond = make_conditions("severe", shift_time_min=0.05, sweat_tau_min=0.1, fatigue_recovery_s=2.0)
    n = int(4 * fs)
    t = np.arange(n) / fs
    closure = 0.5 - 0.5 * np.cos(2 * np.pi * t / 1.5)
    cc = np.clip(t - 1.0, 0.0, 1.0)
    accel = np.stack([np.sin(2 * np.pi * 0.7 * t), np.cos(2 * np.pi * 1.3 * t), 0.3 * t], axis=1) * 3.0
    whole = ForearmEmgModel(seed=3, sample_rate=fs, conditions=cond).generate(closure, cc, accel)
    many = ForearmEmgModel(seed=3, sample_rate=fs, conditions=cond)
    rng = np.random.default_rng(0)
    parts, i = [], 0
    while i < n:
        size = int(rng.choice([1, 2, 7, 10, 33, 128, 500, 2500]))
        parts.append(many.generate(closure[i:i + size], cc[i:i + size], accel[i:i + size]))
        i += size
    np.testing.assert_allclose(np.concatenate(parts), whole, rtol=0, atol=1e-12)
    assert many.fatigue_dose_s[0] > 0.5  # the conditions were really on
    assert abs(many.armband_shift_deg - math.degrees(10.0 / FOREARM_RADIUS_MM)) < 1e-9


def test_same_seed_same_conditions_same_signal():
    a = held(ForearmEmgModel(seed=4, conditions=make_conditions("severe")), 1.0, 0.3, 0.3)
    b = held(ForearmEmgModel(seed=4, conditions=make_conditions("severe")), 1.0, 0.3, 0.3)
    np.testing.assert_array_equal(a, b)


# motor units: sparse firing, spectrum, MDF with force and depth, crosstalk -----------------------
def _stats(cond, seed, level, seconds=4.0):
    m = ForearmEmgModel(seed=seed, conditions=cond)
    y = project_filter(held(m, seconds + 1.0, 0.0, level)[1000:])
    top = top_channels(y)
    f, p = ss.welch(y, fs=FS, nperseg=512, axis=0)
    high = p[(f >= 250) & (f <= 450)].sum(axis=0) / p[f >= 20].sum(axis=0)
    return (float(np.median(st.kurtosis(y, axis=0)[top])), float(np.median(median_frequency(y)[top])),
            float(np.median(high[top])), rms(y))


@pytest.fixture(scope="module")
def stats_typical():
    return {lvl: [_stats(TYPICAL, s, lvl) for s in range(3)] for lvl in (0.05, 0.26, 1.0)}


def test_low_force_amplitude_is_sparse_and_non_gaussian(stats_typical):
    # real bipolar sEMG: excess kurtosis +8.7 on a low ramp, +2.9 at 26 % MVC, nearly
    # Gaussian when many units fire (notes: openhdemg recording; Farina et al. 2004)
    low = [s[0] for s in stats_typical[0.05]]
    high = [s[0] for s in stats_typical[1.0]]
    assert 3.0 <= np.median(low) <= 9.0, low
    assert np.median(high) < 1.0, high
    clean = [_stats(CLEAN, s, 0.05)[0] for s in range(3)]
    assert np.median(clean) < 1.5, clean  # the clean model is nearly Gaussian at low force


def test_spectrum_mdf_band_and_content_up_to_400_hz(stats_typical):
    for lvl in (0.26, 1.0):
        mdf = [s[1] for s in stats_typical[lvl]]
        assert all(50.0 <= m <= 150.0 for m in mdf), (lvl, mdf)  # De Luca 1997: 50-150 Hz
    # real bipolar: 1.5-2.4 % of the power at 250-450 Hz; the clean model: ~0.1 %
    high = [s[2] for s in stats_typical[0.26]]
    assert 0.003 <= np.median(high) <= 0.05, high
    clean = [_stats(CLEAN, s, 0.26)[2] for s in range(3)]
    assert np.median(clean) < 0.002, clean


def test_mdf_depends_on_force(stats_typical):
    # superficial narrow units dominate at low force, the pool at higher levels
    low = np.array([s[1] for s in stats_typical[0.05]])
    mid = np.array([s[1] for s in stats_typical[0.26]])
    assert np.all(low - mid >= 5.0), (low, mid)


def test_mdf_depends_on_fibre_depth():
    m = ForearmEmgModel(seed=0, conditions=make_conditions("typical", crosstalk_depth_mm=0.0))
    f = np.fft.rfftfreq(4096, 1.0 / FS)
    pw = np.abs(np.fft.rfft(m._templates, 4096, axis=0)) ** 2
    cum = np.cumsum(pw, axis=0) / pw.sum(axis=0)
    mdf = np.array([np.interp(0.5, cum[:, j], f) for j in range(pw.shape[1])])
    first = np.arange(0, 3 * len(m.muscles), 3)  # the first-recruited class of each muscle
    assert np.corrcoef(m._cls_depth_mm[first], mdf[first])[0, 1] < -0.8


def test_rms_levels_are_physiological(stats_typical):
    # forearm RMS at MVC 0.1-1 mV; rest after the filter below 10 µV
    strongest = [s[3].max() for s in stats_typical[1.0]]
    assert all(0.1e-3 <= r <= 1e-3 for r in strongest), strongest
    rest = project_filter(held(ForearmEmgModel(seed=1, conditions=TYPICAL), 4.0, 0.0, 0.0)[1000:])
    assert np.all(rms(rest) < 10e-6) and np.all(rms(rest) > 1e-6)


def _crosstalk_growth(cond, seed):
    m = ForearmEmgModel(seed=seed, conditions=cond)
    w = m.true_synergies()
    flex_ch = w[:, 1] > w[:, 0]
    lo, hi = m.expected_rms(0.2, 0.0) ** 2, m.expected_rms(1.0, 0.0) ** 2
    return (hi[flex_ch].sum() / hi.sum()) / (lo[flex_ch].sum() / lo.sum())


def test_crosstalk_grows_with_the_contraction_level():
    # extensor drive alone: the share of its power on the flexor channels, 100 % vs 20 %
    typical = [_crosstalk_growth(TYPICAL, s) for s in range(4)]
    clean = [_crosstalk_growth(CLEAN, s) for s in range(4)]
    assert np.median(typical) > 1.5 and np.median(typical) > np.median(clean) + 0.5, (typical, clean)


# fatigue -------------------------------------------------------------------------------------
def _fatigue_slopes(cond, seconds=20):
    m = ForearmEmgModel(seed=11, conditions=cond)
    y = project_filter(held(m, seconds, 1.0, 1.0))
    mdf, amp = [], []
    for k in range(seconds):
        seg = y[int(k * FS):int((k + 1) * FS)]
        mdf.append(np.median(median_frequency(seg, nperseg=256)))
        amp.append(np.sqrt(np.mean(seg ** 2)))
    t = np.arange(seconds) + 0.5
    mdf, amp = np.array(mdf), np.array(amp)
    return (np.polyfit(t, mdf / mdf[:3].mean(), 1)[0] * 100, np.polyfit(t, amp / amp[:3].mean(), 1)[0] * 100, m)


def test_fatigue_mdf_falls_and_amplitude_rises_at_literature_rates():
    # sustained maximal contraction: MDF -0.5 %/s, amplitude +0.5 %/s (typical; Merletti &
    # Parker 2004; Petrofsky & Lind 1980, handgrip: amplitude +~30 % over the endurance time)
    mdf_slope, amp_slope, m = _fatigue_slopes(only("fatigue"))
    assert -0.8 <= mdf_slope <= -0.25, mdf_slope
    assert 0.25 <= amp_slope <= 0.8, amp_slope
    dose = m.fatigue_dose_s[1]
    assert dose == pytest.approx(20.0, rel=1e-6)  # no recovery during a maximal contraction
    # recovery at rest (MDF back within ~1 min, Petrofsky & Lind 1980)
    held(m, 60.0, 0.0, 0.0)
    assert m.fatigue_dose_s[1] < 0.2 * dose
    clean_mdf, clean_amp, _ = _fatigue_slopes(CLEAN)
    assert abs(clean_mdf) < 0.2 and abs(clean_amp) < 0.25, (clean_mdf, clean_amp)


# armband shift, sweat ----------------------------------------------------------------------------
def test_armband_rotates_during_the_session():
    # one electrode pitch (45° = 31.4 mm at the forearm's 40 mm radius) over 3 s
    pitch_mm = math.radians(45.0) * FOREARM_RADIUS_MM
    m = ForearmEmgModel(seed=3, conditions=only("shift", shift_mm=pitch_mm, shift_time_min=0.05))
    start = held(m, 1.2, 1.0, 0.0)[200:]
    held(m, 2.0, 0.0, 0.0)
    end = held(m, 1.2, 1.0, 0.0)[200:]
    assert m.armband_shift_deg == pytest.approx(45.0)
    rotated = ForearmEmgModel(seed=3, conditions=CLEAN, electrode_shift_deg=45.0).expected_rms(1.0, 0.0)
    fresh = ForearmEmgModel(seed=3, conditions=CLEAN).expected_rms(1.0, 0.0)

    def cos(a, b):
        return float(a @ b / np.linalg.norm(a) / np.linalg.norm(b))

    assert cos(rms(start), fresh) > 0.99 and cos(rms(end), rotated) > 0.99
    assert cos(rms(end), fresh) < 0.9


def test_sweat_raises_the_emg_over_minutes():
    cond = only("sweat", sweat_gain_pct=40.0, sweat_tau_min=0.02)  # 1.2 s time constant
    m = ForearmEmgModel(seed=5, conditions=cond)
    early = rms(held(m, 0.5, 1.0, 1.0))
    held(m, 8.0, 0.0, 0.0)
    late = rms(held(m, 3.0, 1.0, 1.0))
    ratio = late / early
    assert np.all(ratio > 1.0) and 1.1 < np.median(ratio) < 1.6, ratio


# baseline, cable and motion artefacts -----------------------------------------------------------
def test_dc_offsets_and_baseline_wander():
    m = ForearmEmgModel(seed=2, sample_rate=200.0, conditions=only("baseline", "severe"))
    y = held(m, 60.0, 0.0, 0.0)
    dc = y.mean(axis=0)
    assert 0.3 * 800e-6 < np.std(dc) * math.sqrt(8 / 7) < 2.0 * 800e-6  # SD of the offsets
    wander = ss.sosfiltfilt(ss.butter(2, 2.0, fs=200.0, output="sos"), y - dc, axis=0)
    assert 0.4 * 80e-6 < np.median(rms(wander)) < 1.6 * 80e-6
    clean = held(ForearmEmgModel(seed=2, sample_rate=200.0, conditions=CLEAN), 10.0, 0.0, 0.0)
    assert np.all(np.abs(clean.mean(axis=0)) < 2e-6)


def test_near_rest_power_is_mostly_below_20_hz_as_on_a_real_armband():
    # real raw sEMG near rest: 60 % of the power below 20 Hz (artefact, baseline); 4.8 % at
    # 26 % MVC. The clean model has almost none.
    def low_share(cond, level):
        y = held(ForearmEmgModel(seed=6, conditions=cond), 20.0, 0.0, level)
        y = y - y.mean(axis=0)
        f, p = ss.welch(y, fs=FS, nperseg=4096, axis=0)
        return float(np.median(p[f < 20].sum(axis=0) / p.sum(axis=0)))

    assert low_share(TYPICAL, 0.0) > 0.3
    assert low_share(TYPICAL, 0.26) < 0.15
    assert low_share(CLEAN, 0.0) < 0.05


def test_cable_transients_are_large_low_frequency_and_sparse():
    cond = only("motion", "severe", motion_uv_per_m_s2=0.0)  # cable only
    y = held(ForearmEmgModel(seed=7, sample_rate=200.0, conditions=cond), 60.0, 0.0, 0.0)
    low = ss.sosfiltfilt(ss.butter(2, 15.0, fs=200.0, output="sos"), y, axis=0)
    env = np.abs(low).max(axis=1)
    assert 100e-6 < env.max() < 1.6 * 400e-6
    busy = env > 20e-6
    assert 0.05 < busy.mean() < 0.6  # non-stationary: bursts with quiet stretches between


def test_motion_artefact_follows_the_arm_acceleration():
    cond = only("motion", motion_uv_per_m_s2=100.0, cable_uv=0.0)
    n = int(4 * FS)
    t = np.arange(n) / FS
    accel = np.zeros((n, 3))
    accel[:, 0] = 4.0 * np.sin(2 * np.pi * 1.0 * t)  # 4 m/s² at 1 Hz: brisk hand-guiding
    still = held(ForearmEmgModel(seed=8, conditions=cond), 4.0, 0.0, 0.0)
    moved = held(ForearmEmgModel(seed=8, conditions=cond), 4.0, 0.0, 0.0, accel)
    art = (moved - still)[1000:]
    # 100 µV per m/s² x 4 m/s² x each electrode's sensitivity along x (0.5-1.5 x a unit direction)
    assert 20e-6 < np.abs(art).max() < 1.6 * 400e-6
    f, p = ss.welch(art, fs=FS, nperseg=2048, axis=0)
    assert np.all(p[f > 30].sum(axis=0) < 0.01 * p.sum(axis=0))  # low-frequency, below the band
    off = held(ForearmEmgModel(seed=8, conditions=CLEAN), 4.0, 0.0, 0.0, accel)
    np.testing.assert_array_equal(off, held(ForearmEmgModel(seed=8, conditions=CLEAN), 4.0, 0.0, 0.0))


class _FakeArm:
    def __init__(self):
        self.position = np.zeros(3)

    def state(self):
        from types import SimpleNamespace

        return SimpleNamespace(tcp=SimpleNamespace(position=self.position.copy()))


def test_arm_acceleration_feeds_the_source():
    arm = _FakeArm()
    feed = ArmAcceleration(arm)
    given = []

    def drive(t):
        given.append(feed(t))
        return given[-1]

    with SimEmgSource(conditions="none", motion_uv_per_m_s2=200.0, chunk_size=10, seed=1) as emg, \
            SimEmgSource(conditions="none", chunk_size=10, seed=1) as ref:
        emg.set_artefact_drive(drive)
        emg.start()
        ref.start()
        diff = []
        for i in range(300):
            t_last = (10 * i + 9) / FS  # the arm moves on a parabola: x = 1.5 t² (a = 3 m/s²)
            arm.position = np.array([1.5 * t_last ** 2, 0.0, 0.0])
            c, r = emg.read(), ref.read()
            diff.append(np.abs(c.data - r.data).max())
    np.testing.assert_allclose(given[-1], [3.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_array_equal(given[0], 0.0)  # unknown until three positions
    assert max(diff) > 50e-6  # 3 m/s² x 200 µV per m/s² x the electrode sensitivity
    with pytest.raises(ValueError, match="callable"):
        SimEmgSource().set_artefact_drive(3.0)


# mains, clipping, packets ----------------------------------------------------------------------
def test_mains_follows_emg_mains_hz_from_the_config(tmp_path):
    import contextlib

    from semgpbd.config import load_config
    from semgpbd.runtime.devices import open_session_devices

    path = tmp_path / "semgpbd.toml"
    # no lost packets here: a gap is a phase jump of the hum, which smears its line
    path.write_text("[emg]\nmains_hz = 60.0\n[devices.emg.options]\npacket_loss_pct = 0.0\n")
    cfg = load_config(path)
    with contextlib.ExitStack() as stack:
        devices, _ = open_session_devices(cfg, ["emg"], stack=stack)
        emg = devices["emg"]
        assert emg.model.mains_hz == 60.0
        emg.set_drive(0.5, 0.0)  # hand half closed and relaxed: no EMG over the hum
        emg.start()
        y = np.concatenate([emg.read().data for _ in range(300)]).astype(np.float64)
    f, p = ss.welch(y - y.mean(axis=0), fs=FS, nperseg=1000, axis=0)

    def peak(hz):  # the bin at hz over its neighbourhood (3-8 Hz either side)
        near = (np.abs(f - hz) >= 3) & (np.abs(f - hz) <= 8)
        return p[np.argmin(np.abs(f - hz))] / np.median(p[near], axis=0)

    assert np.all(peak(60.0) > 20) and np.all(peak(50.0) < 3)
    assert np.median(peak(180.0)) > 5  # the 3rd harmonic


def test_amplifier_clipping_and_quantisation():
    with SimEmgSource(conditions="none", full_scale_mv=0.3, adc_bits=8, chunk_size=500, seed=2) as emg:
        emg.set_drive(0.5, 1.0)
        emg.start()
        y = np.concatenate([emg.read().data for _ in range(6)])[500:]
    assert np.abs(y).max() == pytest.approx(0.3e-3, rel=1e-6)
    assert 0.001 < np.mean(np.abs(y) >= 0.3e-3 * (1 - 1e-6)) < 0.5
    step = 2 * 0.3e-3 / 256
    np.testing.assert_allclose(y / step, np.round(y / step), atol=1e-3)
    assert SimEmgSource(full_scale_mv=2.0).full_scale_v == pytest.approx(2e-3)


def test_lost_packets_are_sequence_gaps():
    with SimEmgSource(conditions="none", packet_loss_pct=5.0, loss_burst_packets=3.0, chunk_size=10,
                      seed=3) as emg:
        emg.start()
        chunks = [emg.read() for _ in range(4000)]
        h = emg.health
    seqs = np.array([c.sequence for c in chunks])
    jumps = np.diff(seqs) // 10 - 1
    lost = int(jumps.sum()) + seqs[0] // 10
    share = lost / (lost + len(chunks))
    assert 0.03 < share < 0.075, share
    bursts = jumps[jumps > 0]
    assert 2.0 < bursts.mean() < 4.5, bursts.mean()
    assert h.sequence_gaps == int((jumps > 0).sum()) + int(seqs[0] > 0)
    assert h.dropped == 10 * lost and h.extra["packets_lost"] == lost
    for c in chunks[:50]:  # timestamps follow the sequence numbers
        np.testing.assert_allclose(c.t, emg._t_start + (c.sequence + np.arange(10)) / FS)
    with SimEmgSource(conditions="none", chunk_size=10) as emg:
        emg.start()
        [emg.read() for _ in range(500)]
        assert emg.health.sequence_gaps == 0
