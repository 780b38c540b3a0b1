"""Does a calibration fit the configured armband? Checked before any device opens
(issue 12 item 8), and again on the opened device (a stream's metadata can differ).

A calibration holds one synergy weight per channel and filters designed for one sample
rate; on another armband the estimator is meaningless, so ``monitor``, ``teach`` and
``stream`` refuse it with one message instead of a numpy traceback after the arm has moved.
The configured armband is *built* (its constructor checks the options) but not opened:
every EMG backend reports its configured channel count and rate before ``open()``, or
raises NotConnectedError when only the stream knows (LSL without ``channels`` /
``sample_rate`` options); then only the open-time check applies.
"""

from __future__ import annotations

from semgpbd.config import Config
from semgpbd.errors import CalibrationError, ConfigError, NotConnectedError

__all__ = ["configured_armband", "check_calibration_fits"]


def configured_armband(cfg: Config, role: str = "emg") -> tuple[int, float] | None:
    """(channels, sample rate in Hz) the ``role``'s armband is configured for, without
    opening it; None when only the open stream can tell. Bad options are a ConfigError."""
    import semgpbd

    _, backend, _ = cfg.device(role)
    try:
        dev = semgpbd.create_device(role, cfg)
    except (ValueError, TypeError) as exc:  # the backend's constructor refused an option
        raise ConfigError(f"devices.{role}.options (backend {backend}) from "
                          f"{cfg.source_of(f'devices.{role}.options')}: {exc}",
                          key=f"devices.{role}.options", path=cfg.path) from None
    try:
        return int(dev.channels), float(dev.sample_rate)
    except NotConnectedError:
        return None


def check_calibration_fits(cal, channels: int, sample_rate: float, *, calibration_path: str,
                           armband: str) -> None:
    """CalibrationError when ``cal`` was not made on an armband with ``channels`` channels
    at ``sample_rate`` Hz (``armband`` names it in the message)."""
    if int(cal.channels) == int(channels) and abs(float(cal.sample_rate) - float(sample_rate)) <= 1e-9:
        return
    raise CalibrationError(
        f"the calibration {calibration_path} was made with {cal.channels} channels at "
        f"{float(cal.sample_rate):g} Hz but {armband} streams {channels} channels at "
        f"{float(sample_rate):g} Hz; recalibrate with this armband (semgpbd calibrate --out FILE)")
