"""``emg/sim``: a simulated 8-channel forearm armband worn by a scripted (or driven) subject.

The subject follows a :class:`~semgpbd_sim.subject.SubjectScript` (``idle``, ``calibration``,
``fig2``) in sample time, or a virtual operator drives it live with :meth:`SimEmgSource.set_drive`.
The signal comes from :class:`~semgpbd_sim.emg_model.ForearmEmgModel` (motor-unit model,
seed 000 §II-C2) and is clipped at ``full_scale_v`` like a real ADC.

Timing: sample ``k`` after ``start()`` carries the timestamp ``t_start + k / sample_rate``
(``t_start`` = the clock at ``start()``). With ``realtime`` the read of a chunk waits on the
clock until its last sample is due; otherwise a :class:`~semgpbd.clock.SimClock` is advanced
to that time, so a simulated session runs as fast as the CPU allows.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from semgpbd.clock import Clock, MonotonicClock, SimClock
from semgpbd.drivers.device import DeviceInfo, check_finite
from semgpbd.drivers.emg import EmgChunk, EmgSource
from semgpbd.emg.protocol import CalibrationProtocol
from semgpbd.errors import DeviceTimeoutError

from semgpbd_sim.emg_conditions import OPTION_SPECS, SEVERITIES, EmgConditions, make_conditions
from semgpbd_sim.emg_model import N_CHANNELS, ForearmEmgModel
from semgpbd_sim.subject import SCRIPT_NAMES, SubjectScript, calibration_script, make_script

__all__ = ["SimEmgSource", "FULL_SCALE_V"]

#: ADC range of the simulated armband (V): clear of sEMG (at most 5-10 mV peak-to-peak)
FULL_SCALE_V = 5e-3


class SimEmgSource(EmgSource):
    """Synthetic forearm sEMG armband (8 bipolar channels), backend ``emg/sim``.

    Options (all keyword-only; they are the ``[devices.emg.options]`` of the config):
    ``sample_rate`` Hz in [100, 10000] (200 = Myo-like), ``chunk_size`` samples per read
    in [1, 100000], ``script`` one of ``idle``, ``calibration``, ``fig2`` (or a
    :class:`SubjectScript`), ``realtime`` pace reads to ``clock``, ``seed`` (int >= 0, draws
    the subject), ``electrode_shift_deg`` armband rotation in [-360, 360], ``gain`` EMG
    scale in (0, 1000], ``mains_hz`` 50 or 60. ``clock`` defaults to a SimClock (a
    MonotonicClock when ``realtime``).
    """

    backend = "sim"

    def __init__(self, *, sample_rate: float = 1000.0, chunk_size: int = 10, script: str = "idle",
                 realtime: bool = False, seed: int = 0, electrode_shift_deg: float = 0.0,
                 gain: float = 1.0, mains_hz: float = 50.0, conditions: str = "typical",
                 motion_uv_per_m_s2: float | None = None, cable_uv: float | None = None,
                 cable_events_per_min: float | None = None, motion_band_hz: float | None = None,
                 dc_offset_uv: float | None = None, wander_uv: float | None = None,
                 wander_hz: float | None = None, sweat_gain_pct: float | None = None,
                 sweat_tau_min: float | None = None, shift_mm: float | None = None,
                 shift_time_min: float | None = None, fatigue_mdf_pct_per_s: float | None = None,
                 fatigue_rms_pct_per_s: float | None = None, fatigue_recovery_s: float | None = None,
                 sparse_units_per_channel: int | None = None, cv_spread_m_s: float | None = None,
                 mu_amplitude_cv: float | None = None,
                 crosstalk_depth_mm: float | None = None, mains_uv: float | None = None,
                 mains_harmonics: float | None = None, noise_uv: float | None = None,
                 full_scale_mv: float | None = None, adc_bits: int | None = None,
                 packet_loss_pct: float | None = None, loss_burst_packets: float | None = None,
                 clock: Clock | None = None) -> None:
        if not isinstance(realtime, bool):
            raise ValueError(f"realtime must be true or false, got {realtime!r}")
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) \
                or not 1 <= chunk_size <= 100_000:
            raise ValueError(f"chunk_size must be an integer in [1, 100000] samples, got {chunk_size!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        self._model_options: dict[str, Any] = dict(
            seed=int(seed), sample_rate=check_finite("sample_rate", sample_rate, 100.0, 10000.0),
            electrode_shift_deg=check_finite("electrode_shift_deg", electrode_shift_deg, -360.0, 360.0),
            gain=check_finite("gain", gain, 0.0, 1000.0), mains_hz=check_finite("mains_hz", mains_hz))
        if self._model_options["gain"] <= 0.0:
            raise ValueError(f"gain must be a finite number in (0, 1000], got {gain!r}")
        if self._model_options["mains_hz"] not in (50.0, 60.0):
            raise ValueError(f"mains_hz must be 50 or 60, got {mains_hz!r}")
        if not isinstance(conditions, str):
            raise ValueError(f"conditions must be one of {', '.join(SEVERITIES)}, got {conditions!r}")
        args = dict(locals())
        given = {k: v for k, v in args.items() if k in OPTION_SPECS and v is not None}
        self._conditions = make_conditions(conditions, **given)
        self._model_options["conditions"] = self._conditions
        self._script = self._resolve_script(script)
        if clock is None:
            clock = MonotonicClock() if realtime else SimClock()
        super().__init__(clock=clock)
        self._fs = self._model_options["sample_rate"]
        self._chunk = int(chunk_size)
        self._realtime = realtime
        self._seed = int(seed)
        self._model: ForearmEmgModel | None = None
        self._override: tuple[float, float] | None = None
        self._seq = 0            # samples delivered since start()
        self._script_origin = 0  # sample index at which the current script began
        self._t_start = 0.0

    @staticmethod
    def _resolve_script(script: str | SubjectScript) -> SubjectScript:
        if isinstance(script, SubjectScript):
            return script
        if not isinstance(script, str):
            raise ValueError(f"script must be one of {', '.join(SCRIPT_NAMES)} or a SubjectScript, "
                             f"got {script!r}")
        return make_script(script)

    # description ---------------------------------------------------------------------------
    @property
    def sample_rate(self) -> float:
        """Samples per second per channel (Hz)."""
        return self._fs

    @property
    def channels(self) -> int:
        """8 bipolar channels evenly around the forearm."""
        return N_CHANNELS

    @property
    def full_scale_v(self) -> float:
        """ADC range (V); samples beyond it are clipped to it."""
        return self._conditions.full_scale_mv * 1e-3

    @property
    def chunk_size(self) -> int:
        """Samples per read()."""
        return self._chunk

    @property
    def realtime(self) -> bool:
        """Whether read() waits on the clock until the chunk is due."""
        return self._realtime

    @property
    def seed(self) -> int:
        return self._seed

    @property
    def script(self) -> SubjectScript:
        """What the simulated subject does (``phases`` lists the protocol for ``calibration``)."""
        return self._script

    @property
    def drive(self) -> tuple[float, float] | None:
        """The live ``(closure, cc)`` set by :meth:`set_drive`, or None while the script rules."""
        return self._override

    @property
    def conditions(self) -> EmgConditions:
        """The recording conditions (see :mod:`semgpbd_sim.emg_conditions`)."""
        return self._conditions

    @property
    def model(self) -> ForearmEmgModel | None:
        """The running signal model (None until the first open())."""
        return self._model

    def _info(self) -> DeviceInfo:
        from semgpbd import __version__

        o = self._model_options
        return DeviceInfo(kind=self.kind, backend=self.backend, model="semgpbd synthetic forearm sEMG",
                          firmware=f"semgpbd {__version__}", serial=f"sim-{self._seed}",
                          extra={"sample_rate": self._fs, "channels": N_CHANNELS, "script": self._script.name,
                                 "electrode_shift_deg": o["electrode_shift_deg"], "gain": o["gain"],
                                 "mains_hz": o["mains_hz"], "realtime": self._realtime})

    def _health_extra(self) -> dict[str, Any]:
        return {"script": self._script.name, "driven": self._override is not None,
                "script_time_s": (self._seq - self._script_origin) / self._fs}

    def true_synergies(self) -> np.ndarray:
        """The subject's channel patterns [8, 2] (ext, flex; unit norm), see ForearmEmgModel."""
        model = self._model if self._model is not None else ForearmEmgModel(**self._model_options)
        return model.true_synergies()

    # the subject -----------------------------------------------------------------------------
    def set_drive(self, closure: float, cc: float) -> None:
        """Drive the subject live from the next sample: hand closure and co-contraction in [0, 1]."""
        self._override = (check_finite("closure", closure, 0.0, 1.0), check_finite("cc", cc, 0.0, 1.0))

    def clear_drive(self) -> None:
        """Hand the subject back to its script (which kept running in sample time)."""
        self._override = None

    def set_script(self, script: str | SubjectScript) -> None:
        """Give the subject a new script; it begins with the next sample."""
        self._script = self._resolve_script(script)
        self._script_origin = self._seq

    def follow_protocol(self, protocol: CalibrationProtocol) -> None:
        """Perform ``protocol`` (its timing) as the calibration script, from the next sample."""
        self.set_script(calibration_script(protocol))

    # hooks -------------------------------------------------------------------------------------
    def _open(self) -> None:
        # a fresh subject per open: a session is reproducible from the seed alone
        self._model = ForearmEmgModel(**self._model_options)

    def _start(self) -> None:
        self._seq = 0
        self._script_origin = 0
        self._t_start = self.clock.now()

    def _stop(self) -> None:
        pass

    def _read(self, timeout: float) -> EmgChunk:
        n = self._chunk
        seq = self._seq
        k = seq + np.arange(n)
        t = self._t_start + k / self._fs
        due = float(t[-1])
        if self._realtime:
            wait = due - self.clock.now()
            if wait > timeout:
                self.clock.sleep(timeout)
                raise DeviceTimeoutError(f"emg/sim: the next {n} samples are due in {wait:.3f} s, beyond "
                                         f"the {timeout:g} s timeout; read with a longer timeout or a "
                                         "smaller chunk_size")
            self.clock.sleep_until(due)
        elif isinstance(self.clock, SimClock):
            self.clock.sleep_until(due)
        override = self._override
        if override is not None:
            closure, cc = np.full(n, override[0]), np.full(n, override[1])
        else:
            closure, cc = self._script.trajectory((k - self._script_origin) / self._fs)
        assert self._model is not None
        data = self._model.generate(closure, cc)
        fs_v = self._conditions.full_scale_mv * 1e-3
        np.clip(data, -fs_v, fs_v, out=data)
        self._seq = seq + n
        return EmgChunk(t=t, sequence=seq, data=data)

    def _close_link(self) -> None:
        pass

    def __repr__(self) -> str:
        return (f"<SimEmgSource emg/sim seed={self._seed} script={self._script.name} "
                f"{self._fs:g} Hz {'open' if self.is_open else 'closed'}>")
