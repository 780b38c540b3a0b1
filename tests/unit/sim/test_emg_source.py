"""emg/sim beyond the EmgSource contract: config, scripts, live drive, pacing, clipping."""

from __future__ import annotations

import time

import numpy as np
import pytest

import semgpbd
from semgpbd.clock import Clock, MonotonicClock, SimClock
from semgpbd.emg.protocol import CalibrationProtocol
from semgpbd.errors import ConfigError, DeviceTimeoutError
from semgpbd_sim.emg_model import ForearmEmgModel
from semgpbd_sim.emg_source import FULL_SCALE_V, SimEmgSource


class FakeClock(Clock):
    """Time that moves only when someone sleeps; remembers every sleep."""

    def __init__(self, start: float = 100.0) -> None:
        self.t = start
        self.sleeps: list[float] = []

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.t += max(0.0, seconds)


def read_seconds(dev: SimEmgSource, seconds: float) -> np.ndarray:
    n = int(round(seconds * dev.sample_rate))
    out, got = [], 0
    while got < n:
        c = dev.read(timeout=5.0)
        out.append(c.data)
        got += len(c)
    return np.concatenate(out)[:n].astype(np.float64)


def rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(x ** 2, axis=0))


@pytest.fixture
def no_user_config(tmp_path, monkeypatch):
    monkeypatch.delenv("SEMGPBD_CONFIG", raising=False)
    monkeypatch.delenv("SEMGPBD_PROFILE", raising=False)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_default_config_opens_the_sim(no_user_config):
    with semgpbd.open_device("emg") as emg:
        assert isinstance(emg, SimEmgSource)
        assert emg.sample_rate == 1000.0 and emg.chunk_size == 10 and emg.channels == 8
        assert emg.script.name == "idle" and not emg.realtime
        assert isinstance(emg.clock, SimClock)
        info = emg.info
        assert info.model == "semgpbd synthetic forearm sEMG" and info.serial == "sim-0"


def test_config_options_reach_the_constructor(no_user_config):
    path = no_user_config / "semgpbd.toml"
    path.write_text('[devices.emg]\nbackend = "sim"\n[devices.emg.options]\n'
                    'sample_rate = 200\nchunk_size = 25\nscript = "fig2"\nseed = 7\n'
                    'electrode_shift_deg = 45.0\ngain = 2.0\nmains_hz = 60.0\n')
    with semgpbd.open_device("emg", str(path)) as emg:
        assert emg.sample_rate == 200.0 and emg.chunk_size == 25 and emg.script.name == "fig2"
        assert emg.info.serial == "sim-7"
        assert emg.info.extra["mains_hz"] == 60.0 and emg.info.extra["gain"] == 2.0
        np.testing.assert_allclose(
            emg.true_synergies(),
            ForearmEmgModel(seed=7, sample_rate=200.0, electrode_shift_deg=45.0).true_synergies())
        emg.start()
        assert len(emg.read()) == 25


def test_unknown_option_in_config_is_refused_with_a_suggestion(no_user_config):
    path = no_user_config / "semgpbd.toml"
    path.write_text('[devices.emg]\nbackend = "sim"\n[devices.emg.options]\nsed = 7\n')
    with pytest.raises(ConfigError) as exc:
        semgpbd.open_device("emg", str(path))
    assert "seed" in str(exc.value)


@pytest.mark.parametrize("kwargs, match", [
    ({"sample_rate": 50.0}, r"\[100.0, 10000.0\]"), ({"chunk_size": 0}, r"\[1, 100000\]"),
    ({"chunk_size": 2.5}, "chunk_size"), ({"script": "dance"}, "calibration, fig2, idle"),
    ({"realtime": "yes"}, "realtime"), ({"seed": -3}, "seed"), ({"gain": 0.0}, r"\(0, 1000\]"),
    ({"mains_hz": 55.0}, "50 or 60"), ({"electrode_shift_deg": float("inf")}, "electrode_shift_deg"),
])
def test_bad_options_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SimEmgSource(**kwargs)


def test_default_clocks():
    assert isinstance(SimEmgSource().clock, SimClock)
    assert isinstance(SimEmgSource(realtime=True).clock, MonotonicClock)


def test_timestamps_start_at_the_clock_and_sim_clock_follows_the_stream():
    clock = SimClock(50.0)
    with SimEmgSource(chunk_size=100, clock=clock) as emg:
        emg.start()
        c0 = emg.read()
        assert c0.sequence == 0 and c0.t[0] == 50.0
        assert clock.now() == pytest.approx(c0.t[-1])
        c1 = emg.read()
        assert c1.sequence == 100 and c1.t[0] == pytest.approx(50.1)
        assert emg.health.last_sample_age_s == pytest.approx(0.0, abs=1e-9)
        emg.stop()
        clock.advance(3.0)
        emg.start()  # a new stream: sequence and script time restart, timestamps continue
        c2 = emg.read()
        assert c2.sequence == 0 and c2.t[0] == pytest.approx(clock.now() - 0.099)


def test_realtime_reads_wait_on_the_clock_until_the_chunk_is_due():
    clock = FakeClock(100.0)
    with SimEmgSource(chunk_size=10, realtime=True, clock=clock) as emg:
        emg.start()
        c = emg.read(timeout=1.0)
        assert clock.now() == pytest.approx(100.009) and c.t[-1] == pytest.approx(100.009)
        emg.read(timeout=1.0)
        assert clock.now() == pytest.approx(100.019)
        assert sum(clock.sleeps) == pytest.approx(0.019)
        clock.t += 1.0  # the reader fell behind: the data is already there, no waiting
        n = len(clock.sleeps)
        emg.read(timeout=1.0)
        assert clock.now() == pytest.approx(101.019) and len(clock.sleeps) == n


def test_realtime_read_times_out_without_losing_samples():
    clock = FakeClock(0.0)
    with SimEmgSource(chunk_size=2000, realtime=True, clock=clock) as emg:
        emg.start()
        with pytest.raises(DeviceTimeoutError, match="timeout"):
            emg.read(timeout=0.5)
        assert clock.now() == pytest.approx(0.5)  # it did wait the timeout
        c = emg.read(timeout=5.0)
        assert c.sequence == 0 and clock.now() == pytest.approx(1.999)
        assert emg.health.sequence_gaps == 0


def test_realtime_with_the_real_clock_is_paced():
    with SimEmgSource(chunk_size=10, realtime=True) as emg:
        emg.start()
        t0 = time.monotonic()
        for _ in range(6):
            emg.read(timeout=1.0)
        assert time.monotonic() - t0 >= 0.045


def test_fig2_second_motion_is_much_stronger():
    with SimEmgSource(script="fig2", chunk_size=250, seed=2) as emg:
        emg.start()
        x = read_seconds(emg, emg.script.duration)
    relaxed = rms(x[:5000]).mean()
    stiff = rms(x[5250:9000]).mean()
    assert stiff > 3 * relaxed


def test_set_drive_overrides_the_script_and_clear_drive_returns_to_it():
    def ac_rms(x):  # the electrodes' DC offsets (typical conditions) are not EMG
        return rms(x - x.mean(axis=0))

    with SimEmgSource(script="idle", chunk_size=100, seed=1) as emg:
        emg.start()
        quiet = ac_rms(read_seconds(emg, 0.5)[100:])
        emg.set_drive(0.5, 1.0)
        assert emg.drive == (0.5, 1.0) and emg.health.extra["driven"]
        stiff = ac_rms(read_seconds(emg, 0.5)[100:])
        emg.clear_drive()
        assert emg.drive is None
        after = ac_rms(read_seconds(emg, 0.5)[100:])
    # idle = relaxed open hand: only the extensors hold it open
    assert stiff.mean() > 3 * quiet.mean()
    np.testing.assert_allclose(after, quiet, rtol=0.35)
    for bad in ((1.2, 0.0), (0.5, float("nan")), ("x", 0.0)):
        with pytest.raises(ValueError):
            emg.set_drive(*bad)


def test_calibration_script_exposes_phases_and_follow_protocol_retimes_it():
    emg = SimEmgSource(script="calibration")
    assert list(emg.script.phases) == CalibrationProtocol().phases()
    custom = CalibrationProtocol(rest_s=1.0, close_s=1.0, cycles=1)
    emg.follow_protocol(custom)
    assert list(emg.script.phases) == custom.phases()
    assert emg.script.duration == pytest.approx(custom.duration)


def test_the_same_seed_reproduces_a_session_and_chunking_does_not_matter():
    def session(chunk: int) -> np.ndarray:
        with SimEmgSource(script="fig2", chunk_size=chunk, seed=4) as emg:
            emg.start()
            return read_seconds(emg, 2.0)

    a, b = session(10), session(250)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
    with SimEmgSource(script="fig2", chunk_size=250, seed=5) as emg:
        emg.start()
        assert not np.allclose(read_seconds(emg, 2.0), a, atol=1e-6)


def test_output_is_clipped_at_full_scale_like_an_adc():
    with SimEmgSource(gain=40.0, chunk_size=500, seed=0) as emg:
        assert emg.full_scale_v == FULL_SCALE_V
        emg.set_drive(0.5, 1.0)
        emg.start()
        x = read_seconds(emg, 1.0)
    assert np.abs(x).max() == pytest.approx(FULL_SCALE_V)
    assert np.mean(np.abs(x) >= FULL_SCALE_V * 0.999) > 0.01
