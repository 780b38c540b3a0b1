"""Spliced single-muscle recordings are refused (issue 13).

Real HD-EMG from one muscle, cut into pieces in the protocol's order (near-rest and ramps as
the relaxed open/close, a plateau as the stiffened phases), used to be accepted with VAF
0.999, an "extensor" drive that rises on closing (+0.43), relaxed CC 0.28, and then read CC
0.91 online on a plateau of one muscle working alone. The same is built here from the sim's
motor-unit model with only one muscle pool active (the other group's muscles at zero weight,
or the whole other group's drive at zero), each piece generated in turn.
"""

import dataclasses

import numpy as np
import pytest

from semgpbd.emg.calibration import CalibrationRefused, fit_calibration
from semgpbd.emg.protocol import CalibrationProtocol
from semgpbd.errors import CalibrationError

FS = 1000.0


def _spliced(model, group, *, rest=0.02, top=0.2, plateau=0.3):
    """Pieces in protocol order: near-rest for the rests, a ramp rest→top for each relaxed
    close and back for each relaxed open, a plateau for each stiffened close/open."""
    from semgpbd_sim.emg_source import FULL_SCALE_V

    phases = CalibrationProtocol().phases()
    parts = []
    for p in phases:
        n = int(round(p.t1 * FS)) - int(round(p.t0 * FS))
        if p.block == "stiff" and p.action != "rest":
            h = np.full(n, plateau)
        elif p.action == "close":
            h = np.linspace(rest, top, n)
        elif p.action == "open":
            h = np.linspace(top, rest, n)
        else:
            h = np.full(n, rest)
        zero = np.zeros(n)
        parts.append(model.generate_from_drives(h if group == "ext" else zero,
                                                h if group == "flex" else zero))
    return np.clip(np.concatenate(parts), -FULL_SCALE_V, FULL_SCALE_V), phases


def _one_muscle(name):
    """The forearm with only ``name`` able to fire (every other muscle at zero weight)."""
    from semgpbd_sim.emg_model import FOREARM_MUSCLES

    return tuple(m if m.name == name else dataclasses.replace(m, weight=0.0) for m in FOREARM_MUSCLES)


CASES = [("FDS alone", "FDS", "flex"), ("EDC alone", "EDC", "ext"),
         ("flexor group", None, "flex"), ("extensor group", None, "ext")]


@pytest.mark.parametrize("label,muscle,group", CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("seed,conditions", [(0, "none"), (1, "none"), (0, "typical")])
def test_spliced_single_muscle_recording_is_refused(label, muscle, group, seed, conditions):
    from semgpbd_sim.emg_conditions import make_conditions
    from semgpbd_sim.emg_model import FOREARM_MUSCLES, ForearmEmgModel

    # little mains: the channels away from the one muscle must not be refused as hum-only,
    # the point is the missing antagonist
    model = ForearmEmgModel(seed=seed, sample_rate=FS, mains_uv=0.5, conditions=make_conditions(conditions),
                            muscles=_one_muscle(muscle) if muscle else FOREARM_MUSCLES)
    raw, phases = _spliced(model, group)
    with pytest.raises(CalibrationRefused) as info:
        fit_calibration(raw, FS, phases)
    a = info.value.assessment
    # refused for having no antagonist: relaxed motions read as co-contraction, and/or the
    # "extensor" drive does not fall on closing (not for a channel fault)
    assert "relaxed_cc" in a.failed or "extensor_falls" in a.failed, a.to_dict()["failed"]
    assert not {"flat", "stuck", "clipping"} & set(a.failed)
    assert a.gate("relaxed_cc").figure > 0.15
    msg = str(info.value)
    assert "so electrodes 1-2 (channels 0-1) sit on the extensors" in msg
    assert isinstance(info.value, CalibrationError)


@pytest.mark.parametrize("conditions", ["none", "typical"])
def test_the_same_pieces_from_both_muscle_groups_still_calibrate(conditions):
    """Control: the splice itself (ramps, plateaus, cuts) is not what is refused — the same
    pieces with the flexors ramping on closing and the extensors on opening, both on the
    plateau, calibrate."""
    from semgpbd_sim.emg_conditions import make_conditions
    from semgpbd_sim.emg_model import ForearmEmgModel
    from semgpbd_sim.emg_source import FULL_SCALE_V

    model = ForearmEmgModel(seed=0, sample_rate=FS, mains_uv=0.5, conditions=make_conditions(conditions))
    phases = CalibrationProtocol().phases()
    he, hf = [], []
    for p in phases:
        n = int(round(p.t1 * FS)) - int(round(p.t0 * FS))
        if p.block == "stiff" and p.action != "rest":
            e = f = np.full(n, 0.9)
        elif p.action in ("close", "open"):
            # one muscle group lets go over the first 30 % of the phase, then the other ramps
            # up: antagonists alternate, they do not co-contract mid-motion
            let_go = np.clip(1.0 - np.arange(n) / (0.3 * n), 0.0, 1.0)
            ramp = np.clip((np.arange(n) - 0.3 * n) / (0.7 * n), 0.0, 1.0)
            up, down = 0.02 + ramp * (0.3 - 0.02), 0.02 + let_go * (0.25 - 0.02)
            f, e = (up, down) if p.action == "close" else (0.02 + let_go * 0.28, 0.02 + ramp * 0.23)
        else:
            f, e = np.full(n, 0.02), np.full(n, 0.25)
        he.append(e)
        hf.append(f)
    raw = np.clip(model.generate_from_drives(np.concatenate(he), np.concatenate(hf)),
                  -FULL_SCALE_V, FULL_SCALE_V)
    cal = fit_calibration(raw, FS, phases)
    assert cal.grade in ("good", "usable")
    assert cal.quality["ext_score"] < -0.2 < 0.2 < cal.quality["flex_score"]
