"""The block-matrix cache of the EMG filter is shared by every filter of a design in the
process (semgpbd/emg/notch_highpass_rms.py): filters built and run in several threads at
once (two armbands in one lab script, a reader thread) must not break it. Before the fix a
thread scanning the cache while another added to it raised "dictionary changed size during
iteration" from process()."""

from __future__ import annotations

import sys
import threading

import numpy as np

from semgpbd.emg.notch_highpass_rms import FilterSpec, StreamingEmgFilter


def test_filters_of_many_designs_run_in_threads_without_breaking_the_shared_cache():
    errors: list[str] = []
    results: dict[int, np.ndarray] = {}
    x = np.random.default_rng(3).normal(size=(32 * 33 // 2, 2)) * 1e-4

    def work(i: int) -> None:
        try:
            for r in range(12):
                spec = FilterSpec(sample_rate=1000.0, highpass_hz=10.0 + (i * 12 + r) % 40)  # many designs
                flt = StreamingEmgFilter(spec, 2)
                out, k = [], 0
                for n in range(1, 33):           # every block size: each one a cache entry
                    out.append(flt.process(x[k:k + n]))
                    k += n
                if r == 0:
                    results[i] = np.concatenate(out)
        except Exception as exc:  # noqa: BLE001 - the test reports what broke
            errors.append(repr(exc))

    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)   # switch threads as often as possible: the race shows at once
    try:
        threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(old)
    assert errors == []
    # and the shared matrices gave each thread the same output as a filter run alone
    for i, got in results.items():
        ref = StreamingEmgFilter(FilterSpec(sample_rate=1000.0, highpass_hz=10.0 + (i * 12) % 40), 2)
        np.testing.assert_allclose(got, ref.process(x), rtol=1e-9, atol=1e-12)
