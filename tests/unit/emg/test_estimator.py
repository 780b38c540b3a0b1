"""The online estimator: CC tracks the commanded co-contraction; bad input is refused."""

import numpy as np
import pytest
from scipy.stats import spearmanr

from semgpbd.emg.estimator import CoContractionEstimator, EmgPipeline
from semgpbd.errors import EmgInputError


def _run_levels(calibration, levels, closures, seconds=1.5, seed=5):
    """Hold each (closure, cc) pair for ``seconds``; return commanded and estimated CC per sample."""
    from semgpbd_sim.emg_source import SimEmgSource

    pipe = EmgPipeline(calibration)
    cmd, est = [], []
    with SimEmgSource(seed=3, script="idle") as emg:
        emg.start()
        for c, cc in zip(closures, levels):
            emg.set_drive(c, cc)
            need = int(seconds * emg.sample_rate)
            got = 0
            while got < need:
                chunk = emg.read()
                _, e = pipe.update(chunk.data)
                keep = np.arange(got, got + len(chunk)) >= int(0.5 * emg.sample_rate)
                est.append(e.cc[keep])
                cmd.append(np.full(keep.sum(), cc))
                got += len(chunk)
    return np.concatenate(cmd), np.concatenate(est)


def test_cc_tracks_commanded_cocontraction(calibration):
    rng = np.random.default_rng(0)
    levels = rng.permutation(np.linspace(0, 1, 11))
    closures = rng.uniform(0.0, 1.0, len(levels))
    cmd, est = _run_levels(calibration, levels, closures)
    rho = spearmanr(cmd[::20], est[::20]).statistic
    assert rho >= 0.9
    assert est[cmd == 0].mean() < 0.15
    assert est[cmd == 1].mean() > 0.7


def test_pipeline_chunk_invariant(calibration, protocol_recording):
    raw = protocol_recording.raw[:5000]
    _, whole = EmgPipeline(calibration).update(raw)
    pipe = EmgPipeline(calibration)
    rng = np.random.default_rng(2)
    parts, i = [], 0
    while i < len(raw):
        n = int(rng.integers(1, 400))
        parts.append(pipe.update(raw[i:i + n])[1].cc)
        i += n
    np.testing.assert_allclose(np.concatenate(parts), whole.cc, atol=1e-9)


def test_nan_input_names_sample_and_channel(calibration):
    pipe = EmgPipeline(calibration)
    x = np.zeros((10, calibration.channels), np.float32)
    x[4, 6] = np.inf
    with pytest.raises(EmgInputError, match="sample 4, channel 6"):
        pipe.update(x)


def test_wrong_channel_count_names_shape(calibration):
    pipe = EmgPipeline(calibration)
    with pytest.raises(EmgInputError, match=r"\(10, 7\).*\[n, 8\]"):
        pipe.update(np.zeros((10, 7)))


def test_drives_clamped_and_cc_clipped(calibration):
    est = CoContractionEstimator(calibration)
    big = np.tile(calibration.synergies.sum(axis=1) * 100 * max(calibration.k_ext, calibration.k_flex),
                  (3, 1))
    out = est.update(big)
    assert np.all(out.cc == 1.0)
    zero = est.update(np.zeros((2, calibration.channels)))
    assert np.all(zero.u_ext >= 0) and np.all(zero.u_flex >= 0) and np.all(zero.cc == 0)


def test_deadzone_of_seed002_eq10(calibration):
    est = CoContractionEstimator(calibration, deadzone=0.1)
    # drive ρ directly through the estimator's closure map: find envelopes giving chosen ρ
    M = calibration.synergies
    a, b = calibration.closure_a, calibration.closure_b
    rows, want = [], []
    for rho in (-0.4, -0.1, -0.05, 0.0, 0.08, 0.1, 0.3):
        diff = rho / a - b           # u_e − u_f that yields ρ
        u = np.array([max(diff, 0), max(-diff, 0)]) + 0.01
        rows.append(M @ u)
        want.append(rho)
    out = est.update(np.array(rows))
    np.testing.assert_allclose(out.closure, want, atol=1e-9)
    expect = [-0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2]
    np.testing.assert_allclose(out.sigma, expect, atol=1e-9)
