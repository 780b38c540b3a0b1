"""The CC scale in absolute terms, and the RMS window against a reference that does not read
the spec under test (issue 13).

The older tracking test is rank-only (Spearman), which a calibration whose ``k`` comes from
the mean over all samples still passes while CC saturates at 1.0 from a commanded 0.5 up; and
the older RMS test took its window length from the spec it checks, so a 100 ms window passed.
"""

import numpy as np
import pytest

from semgpbd.config import default_config
from semgpbd.emg.calibration import fit_calibration
from semgpbd.emg.estimator import EmgPipeline
from semgpbd.emg.notch_highpass_rms import FilterSpec, StreamingEmgFilter

#: seed 001 §2.2 and seed 002 §2.2: "the RMS value over a 200 ms running window" — written
#: here, not read from FilterSpec or the config
SEED_RMS_WINDOW_S = 0.2
FS = 1000.0


def _levels(calibration, levels, closures, *, seconds=2.0, settle_s=0.5, seed=3, conditions="none"):
    """Median estimated CC per (level, closure) held for ``seconds`` (after ``settle_s``)."""
    from semgpbd_sim.emg_source import SimEmgSource

    pipe = EmgPipeline(calibration)
    out = {}
    with SimEmgSource(seed=seed, script="idle", chunk_size=50, conditions=conditions) as emg:
        emg.start()
        for cc in levels:
            for c in closures:
                emg.set_drive(c, cc)
                need, got, est = int(seconds * emg.sample_rate), 0, []
                while got < need:
                    chunk = emg.read()
                    _, e = pipe.update(chunk.data)
                    keep = np.arange(got, got + len(chunk)) >= int(settle_s * emg.sample_rate)
                    est.append(e.cc[keep])
                    got += len(chunk)
                out[(float(cc), float(c))] = float(np.median(np.concatenate(est)))
    return out


def _amplitude_level(model, cc, closure):
    """The commanded co-contraction in EMG amplitude units, from the sim's analytic model.

    Seed 000 §II-C2 / seed 001 eq. 6 take the RMS as proportional to the activation; the sim's
    motor-unit pools are not (recruitment ends at 64 % of the drive, then only rate coding
    grows, so the amplitude is concave in the drive). Each drive's amplitude relative to its
    maximum (mean over channels, Campbell's theorem: ``expected_rms``), the CC-level the
    smaller of the two (seed 000 eq. 5).
    """
    from semgpbd_sim.emg_model import drives

    h_e, h_f = (float(v) for v in drives(closure, cc, a_ext=model.a_ext, a_flex=model.a_flex))
    a_e = model.expected_rms(h_e, 0.0).mean() / model.expected_rms(1.0, 0.0).mean()
    a_f = model.expected_rms(0.0, h_f).mean() / model.expected_rms(0.0, 1.0).mean()
    return float(min(a_e, a_f))


LEVELS = np.round(np.linspace(0.0, 1.0, 11), 2)
CLOSURES = (0.25, 0.75)


@pytest.fixture(scope="module")
def held_levels(make_protocol):
    """Calibrated on the clean sim (``conditions = "none"``), then every level held: this is the
    calibration's scale; what the real-world conditions add to the error is the robustness
    battery's (``semgpbd demo robustness``)."""
    rec = make_protocol(seed=3, conditions="none")
    cal = fit_calibration(rec.raw, rec.sample_rate, rec.phases)
    return _levels(cal, LEVELS, CLOSURES)


def test_cc_scale_matches_the_emg_amplitude_of_the_command(held_levels):
    """The calibration's scale (k of seed 001 eq. 7 over the stiffened phases, eqs. 9–11): the
    estimate equals the commanded level in amplitude units within 0.05 at every level 0..1 and
    three closures. Fails if k is taken from the mean over all samples (CC then reads ~1.0 from
    a commanded 0.5 up)."""
    from semgpbd_sim.emg_model import ForearmEmgModel

    from semgpbd_sim.emg_conditions import make_conditions

    model = ForearmEmgModel(seed=3, conditions=make_conditions("none"))
    err = {k: v - _amplitude_level(model, *k) for k, v in held_levels.items()}
    worst = max(err, key=lambda k: abs(err[k]))
    assert abs(err[worst]) <= 0.05, (f"CC {held_levels[worst]:.3f} at commanded {worst[0]} "
                                     f"(closure {worst[1]}), amplitude level "
                                     f"{_amplitude_level(model, *worst):.3f}")


def test_cc_tracks_the_commanded_level_in_absolute_terms(held_levels):
    """|CC − commanded| over 0..1 at two closures: within 0.1 up to a commanded 0.5 and from
    0.9 on; within 0.13 at 0.6–0.8, where the sim's concave amplitude curve alone puts the
    amplitude level 0.09–0.10 above the command (0.69 at 0.6, 0.80 at 0.7, 0.90 at 0.8; see
    the test above and docs/calibration.md), so 0.1 there is out of reach of any linear
    estimator (seed 001 eqs. 8–11). Fails with k from the mean over all samples (~0.4 off
    at 0.5–0.6)."""
    err = {k: v - k[0] for k, v in held_levels.items()}
    for (cc, c), e in err.items():
        tol = 0.1 if cc <= 0.5 or cc >= 0.9 else 0.13
        assert abs(e) <= tol, f"CC {held_levels[(cc, c)]:.3f} at commanded {cc} (closure {c})"
    # and it is a scale, not a rank: the middle of the range reads as the middle
    mid = np.mean([v for (cc, _), v in held_levels.items() if cc == 0.5])
    assert 0.4 <= mid <= 0.6


def _sine_step(n=3000, onset=1000, amp=2e-3, f=120.0):
    t = np.arange(n) / FS
    x = amp * np.sin(2 * np.pi * f * t)
    x[:onset] = 0.0
    return x


def _reference_rms(x, window_s):
    """Running RMS of ``x`` over the last ``window_s`` s (zeros before the start), numpy only."""
    W = int(round(window_s * FS))
    sq = np.concatenate([np.zeros(W - 1), x ** 2])
    c = np.concatenate([[0.0], np.cumsum(sq)])
    return np.sqrt((c[W:] - c[:-W]) / W)


@pytest.mark.parametrize("spec", [FilterSpec(sample_rate=FS),
                                  FilterSpec.from_config(default_config().section("emg"), FS)],
                         ids=["FilterSpec()", "default config"])
def test_rms_window_is_the_seeds_200_ms(spec):
    """A 120 Hz sine switched on at 1 s: the envelope follows the RMS over an explicitly written
    0.2 s window (its rise takes 0.2 s); a 100 ms window reaches full amplitude in half that."""
    onset = 1000
    x = _sine_step(onset=onset)
    env = StreamingEmgFilter(spec, 1).process(x[:, None])[:, 0]
    ref = _reference_rms(x, SEED_RMS_WINDOW_S)
    full = 2e-3 / np.sqrt(2)
    seg = slice(onset + 20, onset + 600)  # the rise and the first plateau, past the filter ring
    np.testing.assert_allclose(env[seg], ref[seg], atol=0.03 * full)
    # rise time read off the envelope itself: 10 % → 90 % of the plateau (of sqrt(t / W))
    rise = np.flatnonzero(env[onset:] >= 0.9 * full)[0] - np.flatnonzero(env[onset:] >= 0.1 * full)[0]
    assert rise / FS == pytest.approx((0.81 - 0.01) * SEED_RMS_WINDOW_S, abs=0.02)


def test_the_rms_reference_tells_a_100_ms_window_apart():
    """The check above is not vacuous: a 100 ms window fails it."""
    onset = 1000
    x = _sine_step(onset=onset)
    env = StreamingEmgFilter(FilterSpec(sample_rate=FS, rms_window_s=0.1), 1).process(x[:, None])[:, 0]
    ref = _reference_rms(x, SEED_RMS_WINDOW_S)
    full = 2e-3 / np.sqrt(2)
    seg = slice(onset + 20, onset + 600)
    assert np.max(np.abs(env[seg] - ref[seg])) > 0.1 * full
