import numpy as np
import pytest

from semgpbd.pbd.program import Recorder


def make_program(n=500, rate=250.0, kind="binary"):
    rec = Recorder(rate, compliance_kind=kind)
    for i in range(n):
        t = i / rate
        x = 0.4 + 0.1 * np.sin(t)
        ang = 0.2 * t
        q = (0.0, 0.0, np.sin(ang / 2), np.cos(ang / 2))
        comp = (1.0 if i >= n // 2 else 0.0) if kind == "binary" else i / (n - 1)
        rec.add(t, (x, 0.1, 0.3), q, mode="kinesthetic" if i < n * 0.6 else "teleoperated",
                compliance=comp, gripper_closed=n // 5 <= i < 4 * n // 5, cc=0.2, q=[0.1 * i / n] * 7)
    rec.add_event({"t": 0.5, "kind": "request"})
    return rec.to_program({"robot": "test"})


@pytest.fixture
def program():
    return make_program()


@pytest.fixture
def make():
    return make_program
