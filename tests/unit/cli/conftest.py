"""Small inputs the CLI tests share: a calibration of any channel count, a short program."""

from __future__ import annotations

import numpy as np
import pytest

from semgpbd.emg.calibration import Calibration
from semgpbd.pbd.program import Recorder


def calibration(channels: int, rate: float = 1000.0) -> Calibration:
    """A valid calibration for ``channels`` channels at ``rate`` Hz (no recording behind it)."""
    M = np.abs(np.random.default_rng(0).normal(size=(channels, 2))) + 0.1
    M /= np.linalg.norm(M, axis=0)
    return Calibration(sample_rate=rate, channels=channels, synergies=M, k_ext=2e-4, k_flex=3e-4,
                       closure_a=-900.0, closure_b=1e-5, deadzone=0.1,
                       filter=dict(sample_rate=rate, mains_hz=50.0, notch_q=30.0, highpass_hz=20.0,
                                   highpass_order=4, rms_window_s=0.2),
                       quality={"vaf": 0.95, "separation": 0.4})


def program():
    """0.2 s standing still at (0.5, 0, 0.4) m, kinesthetic, low compliance, gripper open."""
    rec = Recorder(250.0)
    for i in range(50):
        rec.add(i / 250, (0.5, 0.0, 0.4), (1.0, 0.0, 0.0, 0.0), mode="kinesthetic", compliance=0.0,
                gripper_closed=False, cc=0.1)
    return rec.to_program({"robot": "test"})


@pytest.fixture(scope="session")
def make_calibration():
    """calibration(channels, rate=1000.0) as a fixture."""
    return calibration


@pytest.fixture(scope="session")
def make_program():
    """program() as a fixture."""
    return program
