"""Small hand-made journals for the report tests (no simulator: the numbers are known)."""

import numpy as np
import pytest

from semgpbd.storage.journal import SessionJournal

LOCATIONS = {"S": [0.45, 0.30, 0.25], "T1": [0.45, 0.22, 0.155], "G1": [0.52, 0.14, 0.167],
             "G2": [0.56, 0.05, 0.167], "G3": [0.56, -0.05, 0.167], "T2": [0.54, -0.10, 0.167],
             "G4": [0.60, -0.16, 0.167], "T3": [0.64, -0.25, 0.22], "T4": [0.64, -0.25, 0.168]}

#: phase events, offset by half an estimate period so no sample sits on a boundary
PHASES = [(0.5025, "S->T1"), (2.0025, "T1 program"), (6.0025, "T1->T2"), (8.0025, "T2->T3"),
          (12.0025, "end")]
EST_HZ, ROBOT_HZ, DURATION = 200.0, 250.0, 12.5


def teach_cc(t):
    """CC-level of the hand-made teach session: 0.99 before the first phase, 0.1 in S->T1,
    linspace(0, 1, 800) in "T1 program", 0.2 in T1->T2, 0.05 in T2->T3, 0.9 after "end"."""
    cc = np.full(len(t), 0.99)
    for (a, name), (b, _) in zip(PHASES, PHASES[1:]):
        sel = (t >= a) & (t < b)
        cc[sel] = {"S->T1": 0.1, "T1->T2": 0.2, "T2->T3": 0.05}.get(name, 0.0)
        if name == "T1 program":
            cc[sel] = np.linspace(0.0, 1.0, int(sel.sum()))
    cc[t >= PHASES[-1][0]] = 0.9
    return cc


#: FSM events of the hand-made session: (t, kind, pattern, gripper, compliance)
EVENTS = [(2.5, "request", "FB1", "open", "low"), (4.0, "mode", "FB2", "open", "low"),
          (5.0, "gripper", "FB3", "closed", "low"), (8.5, "request", "FB1", "closed", "low"),
          (9.0, "mode", "FB2", "closed", "low"), (9.6, "compliance", "FB4", "closed", "high"),
          (10.4, "request_timeout", None, "closed", "high")]


def _path_at(t):
    """A TCP path S -> T1 -> G1 -> G2 -> G3 -> T2 -> G4 -> T3 -> T4 over the session."""
    names = ["S", "T1", "T1", "G1", "G2", "G3", "T2", "G4", "T3", "T3", "T4", "T4"]
    knots = np.array([0.0, 2.0, 6.0, 6.5, 7.0, 7.5, 8.0, 9.0, 9.5, 11.0, 11.8, DURATION])
    pts = np.array([LOCATIONS[n] for n in names])
    return np.stack([np.interp(t, knots, pts[:, i]) for i in range(3)], axis=1)


def write_teach(path, *, subject=1, robot=True, cc_offset=0.0, meta_extra=None, phases=True):
    te = np.arange(int(DURATION * EST_HZ)) / EST_HZ
    meta = {"kind": "teach", "task": "wiring", "seed": 0, "subject": subject, "feedback": True,
            "created": "2026-01-01T00:00:00+00:00", "locations": LOCATIONS, **(meta_extra or {})}
    with SessionJournal(path, meta=meta) as j:
        j.append_estimates(te, np.clip(teach_cc(te) + cc_offset, 0, 1), np.zeros(len(te)))
        if phases:
            for t, name in PHASES:
                j.append_event(t, "phase", {"phase": name})
        for t, kind, pat, g, c in EVENTS:
            j.append_event(t, kind, {"t": t, "kind": kind, "pattern": pat, "gripper": g, "compliance": c})
            if pat:
                j.append_feedback(t, "play", pat, 0.0)
        if robot:
            tr = np.arange(int(DURATION * ROBOT_HZ)) / ROBOT_HZ
            pos = _path_at(tr)
            for t, p in zip(tr, pos):
                j.append_robot(t, p, (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                               mode="teleoperated" if t >= PHASES[3][0] else "kinesthetic",
                               compliance=1.0 if t >= 9.6 else 0.0, gripper_closed=5.0 <= t < 12.0)
    return path


def write_replay(path, *, subject=1, displaced_mm=(5.0, 0.0), compliance="program", inserted=True,
                 result=True):
    """A replay journal: T3 -> down into the hole -> release -> up, the tool pulled sideways
    towards the displaced hole when compliant."""
    t4 = np.array(LOCATIONS["T4"])
    t3 = np.array(LOCATIONS["T3"])
    tr = np.arange(int(6.0 * ROBOT_HZ)) / ROBOT_HZ
    depth = np.interp(tr, [0.0, 1.0, 3.0, 4.5, 6.0], [t3[2], t3[2], t4[2] + 0.002, t4[2] + 0.002, t3[2]])
    shift = np.array(displaced_mm) / 1000 * (0.85 if compliance != "low" else 0.0)
    pull = np.interp(tr, [0.0, 2.0, 3.0, 4.5, 4.6], [0, 0, 1, 1, 0])[:, None] * shift
    meta = {"kind": "replay", "task": "wiring", "subject": subject, "displaced_mm": list(displaced_mm),
            "compliance": compliance, "locations": LOCATIONS}
    with SessionJournal(path, meta=meta) as j:
        for k, t in enumerate(tr):
            xy = t4[:2] + pull[k]
            f = 2.0 if 2.0 <= t < 4.5 else 0.0
            j.append_robot(t, (xy[0], xy[1], depth[k]), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, f), mode="replay",
                           compliance=1.0, gripper_closed=t < 4.5)
        if result:
            j.set_meta("result", {"success": inserted, "inserted": inserted, "peak_force_n": 2.0})
    return path


@pytest.fixture(scope="session")
def jr():
    """The journal writers and the known numbers (conftest is not importable under importlib)."""
    import types

    return types.SimpleNamespace(write_teach=write_teach, write_replay=write_replay, PHASES=PHASES,
                                 EVENTS=EVENTS, LOCATIONS=LOCATIONS, teach_cc=teach_cc, EST_HZ=EST_HZ)
