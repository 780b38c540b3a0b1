"""An impedance target far from the TCP is refused by the robot side, not only by our backend
(whose ``max_step_m`` any other client skips): the KUKA Sunrise emulator answers ``sgCi`` with
a target more than 200 mm from the measured TCP with ``nak`` and keeps its target, and the
device-side Java server (the program that runs on the real cabinet) must do the same. Before
the fix the Java server took a 300 mm jump at 5000 N/m (about 1500 N commanded)."""

from __future__ import annotations

import importlib.util
import pathlib
import sys

import numpy as np
import pytest

from semgpbd_kuka import sunrise_protocol as sp

K = [5000.0] * 3 + [300.0] * 3
Z = [0.7] * 6


def _wire_module():
    name = "test_kuka_kst17_for_target_distance"
    if name not in sys.modules:
        path = pathlib.Path(__file__).resolve().parent / "test_kuka_kst17.py"
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


@pytest.fixture(params=["emulator", "java"])
def server(request):
    if request.param == "emulator":
        return request.getfixturevalue("make_kuka_sunrise")()
    return request.getfixturevalue("kuka_java_server")


def test_a_target_far_from_the_tcp_is_refused_by_the_server(server):
    w = _wire_module().Wire(server.port)
    try:
        start = sp.parse_state(w.ask(sp.SG_STATE))
        assert w.ask(sp.encode_ci_start(K, Z)) == "done"
        far = list(start.frame)
        far[0] += 300.0                                           # 300 mm away
        assert w.ask(sp.encode_ci(far, K, Z)) == "nak"
        near = list(start.frame)
        near[0] += 10.0                                           # 10 mm: taken
        st = sp.parse_state(w.ask(sp.encode_ci(near, K, Z)))
        assert st is not sp.Ack.NAK
        now = sp.parse_state(w.ask(sp.SG_STATE))
        assert abs(now.frame[0] - start.frame[0]) < 20.0          # never went for the far one
        assert w.ask(sp.SG_CI_STOP) == "done"
    finally:
        w.close()
