"""The streaming filter chain: chunk invariance, notch depth, high-pass, RMS."""

import numpy as np
import pytest
import scipy.signal as ss
from hypothesis import given, settings, strategies as st

from semgpbd.emg.notch_highpass_rms import FilterSpec, StreamingEmgFilter, design_cascade


def _signal(n=6000, ch=8, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 1000.0
    x = rng.standard_normal((n, ch)) * 1e-4
    x += 3e-4 * np.sin(2 * np.pi * 50 * t)[:, None]  # mains
    x += 2e-4 * np.sin(2 * np.pi * 3 * t)[:, None]   # baseline wander
    return x


def _reference_band(spec, x):
    """sosfilt of the cascade started at steady state for the first sample (per channel)."""
    sos = design_cascade(spec)
    zi = ss.sosfilt_zi(sos)[:, :, None] * np.asarray(x[0], float)[None, None, :]
    return ss.sosfilt(sos, x, axis=0, zi=zi)[0]


def _chunked(f, x, sizes):
    out, i, k = [], 0, 0
    while i < len(x):
        n = sizes[k % len(sizes)]
        out.append(f.process(x[i:i + n]))
        i += n
        k += 1
    return np.concatenate(out)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.integers(min_value=1, max_value=900), min_size=1, max_size=12))
def test_same_output_for_any_chunking(sizes):
    x = _signal(4000) + 0.02 * np.arange(1, 9)  # with DC offsets: the steady-state start too
    whole = StreamingEmgFilter(FilterSpec(), 8).process(x)
    parts = _chunked(StreamingEmgFilter(FilterSpec(), 8), x, sizes)
    np.testing.assert_allclose(parts, whole, rtol=1e-9, atol=1e-15)


def test_band_output_matches_sosfilt_reference_in_chunks():
    x = _signal(3000)
    f = StreamingEmgFilter(FilterSpec(), 8)
    y = np.concatenate([f.bandpass(x[i:i + 10]) for i in range(0, len(x), 10)])
    np.testing.assert_allclose(y, _reference_band(FilterSpec(), x), rtol=1e-9, atol=1e-15)


def _gain_db(spec, freq, n=8000):
    """Steady-state gain of the streaming chain for a sine, measured on its output."""
    t = np.arange(n) / spec.sample_rate
    x = np.sin(2 * np.pi * freq * t)[:, None]
    f = StreamingEmgFilter(spec, 1)
    y = np.concatenate([f.bandpass(x[i:i + 10]) for i in range(0, n, 10)])
    tail = y[n // 2:, 0]
    return 20 * np.log10(np.sqrt(np.mean(tail ** 2)) / np.sqrt(0.5))


@pytest.mark.parametrize("mains", [50.0, 60.0])
def test_notch_removes_mains_by_30_db(mains):
    spec = FilterSpec(mains_hz=mains)
    assert _gain_db(spec, mains) <= -30.0
    # and barely touches EMG band power away from it
    assert _gain_db(spec, 100.0) > -1.0


def test_60hz_notch_leaves_50hz():
    assert _gain_db(FilterSpec(mains_hz=60.0), 50.0) > -6.0


@pytest.mark.parametrize("freq,max_db", [(10.0, -20.0), (5.0, -40.0), (2.0, -60.0)])
def test_highpass_attenuates_below_20hz(freq, max_db):
    assert _gain_db(FilterSpec(), freq) <= max_db


def test_highpass_corner_near_minus_3db():
    assert -4.0 < _gain_db(FilterSpec(), 20.0) < -2.0


def test_rms_matches_direct_window_mean():
    x = _signal(2500, ch=3, seed=4)
    spec = FilterSpec()
    f = StreamingEmgFilter(spec, 3)
    env = np.concatenate([f.process(x[i:i + 7]) for i in range(0, len(x), 7)])
    y = _reference_band(spec, x)
    W = spec.window
    padded = np.concatenate([np.zeros((W - 1, 3)), y ** 2])
    direct = np.sqrt(np.array([padded[i:i + W].mean(axis=0) for i in range(len(x))]))
    np.testing.assert_allclose(env, direct, rtol=1e-9, atol=1e-15)


def test_rms_of_a_sine_is_amplitude_over_root_two():
    t = np.arange(4000) / 1000.0
    x = (2e-3 * np.sin(2 * np.pi * 120 * t))[:, None]
    env = StreamingEmgFilter(FilterSpec(), 1).process(x)
    assert env[-1, 0] == pytest.approx(2e-3 / np.sqrt(2), rel=0.01)


def test_long_stream_does_not_drift():
    """A loud burst followed by quiet: the running sum must not carry rounding residue."""
    rng = np.random.default_rng(1)
    loud = rng.standard_normal((5000, 2)) * 1e-2
    quiet = rng.standard_normal((200000, 2)) * 1e-6
    x = np.concatenate([loud, quiet])
    spec = FilterSpec()
    f = StreamingEmgFilter(spec, 2)
    env = np.concatenate([f.process(x[i:i + 10]) for i in range(0, len(x), 10)])
    ref = StreamingEmgFilter(spec, 2).process(x)
    np.testing.assert_allclose(env[-1000:], ref[-1000:], rtol=1e-6)


def test_reset_returns_to_rest():
    x = _signal(1000)
    f = StreamingEmgFilter(FilterSpec(), 8)
    a = f.process(x)
    f.reset()
    np.testing.assert_array_equal(f.process(x), a)


@pytest.mark.parametrize("kw", [dict(mains_hz=700.0), dict(highpass_hz=0.0), dict(sample_rate=-1.0),
                                dict(notch_q=0.0), dict(rms_window_s=0.0), dict(highpass_order=0)])
def test_bad_spec_is_refused_with_range(kw):
    with pytest.raises(ValueError, match="must"):
        FilterSpec(**kw)


def test_wrong_shape_refused():
    f = StreamingEmgFilter(FilterSpec(), 8)
    with pytest.raises(ValueError, match=r"\[n, 8\]"):
        f.process(np.zeros((10, 7)))


def test_an_empty_chunk_gives_an_empty_envelope_and_leaves_the_filter_state_alone():
    rng = np.random.default_rng(7)
    x = rng.normal(0.0, 1e-4, (400, 8))
    a, b = StreamingEmgFilter(FilterSpec(), 8), StreamingEmgFilter(FilterSpec(), 8)
    ya = np.concatenate([a.process(x[:150]), a.process(x[150:])])
    first = b.process(x[:150])
    empty = b.process(np.empty((0, 8)))
    yb = np.concatenate([first, empty, b.process(x[150:])])
    assert empty.shape == (0, 8)
    np.testing.assert_array_equal(ya, yb)


def test_memory_stays_bounded_whatever_the_chunk_sizes():
    """One chunk of every size 1..256 (LSL delivers variable sizes): the filter and the block
    matrices it caused to be built stay under 1 MiB (they were 48 MiB, one dense matrix kept
    per size)."""
    from benchmarks.emg_bench import filter_bytes_after_variable_chunks

    kept = filter_bytes_after_variable_chunks(FilterSpec(), 8)
    assert 0 < kept <= 1 << 20, kept


def test_block_matrices_are_shared_and_small_enough_not_to_be_split_over_blas_threads():
    """The per-chunk product is at most (6 + 32)² × channels: below the sizes at which a
    threaded BLAS parallelises, so latency does not depend on BLAS threading; and filters of
    one design share the matrices instead of each building its own."""
    from semgpbd.emg import notch_highpass_rms as nhr

    a, b = StreamingEmgFilter(FilterSpec(), 8), StreamingEmgFilter(FilterSpec(), 8)
    x = _signal(64)
    for f in (a, b):
        for n in (1, 10, nhr._BLOCK_MAX, nhr._BLOCK_MAX + 1, 256):
            f.process(x[:n])
    assert set(a._blocks) == {1, 10, nhr._BLOCK_MAX}  # larger chunks take sosfilt
    assert all(a._blocks[n][0] is b._blocks[n][0] for n in a._blocks)
    assert max(G.shape[0] for G, _ in a._blocks.values()) <= 6 + 32


@pytest.mark.parametrize("n", [201, 399, 400, 401, 4000])
def test_big_blocks_match_a_direct_window_mean(n):
    """The big-block RMS path (chunks longer than the window) against np.convolve of the
    squares over an explicit 200-sample window, with the stream's earlier samples carried."""
    x = _signal(300 + n, ch=3, seed=n)
    spec = FilterSpec()
    f = StreamingEmgFilter(spec, 3)
    f.process(x[:300])
    got = f.process(x[300:])
    y = _reference_band(spec, x)
    sq = np.vstack([np.zeros((199, 3)), y * y])
    want = np.sqrt(np.stack([np.convolve(sq[:, c], np.ones(200), "valid") for c in range(3)], 1) / 200)
    np.testing.assert_allclose(got, want[300:], rtol=1e-9, atol=1e-15)
