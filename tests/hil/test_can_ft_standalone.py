"""The CAN force-sensor emulators started by hand (``python -m hil_fixtures.can_ft``).

python-can's ``virtual`` bus lives inside one process, so across processes the emulator is
reached through SocketCAN ``vcan0``; that test runs where vcan0 exists (Linux, after
``ip link add dev vcan0 type vcan && ip link set up vcan0``) and is skipped elsewhere.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from hil_fixtures.standalone import start_emulator_process, stop_emulator_process
from semgpbd_can.ati_netcan import AtiNetCanForceSensor
from semgpbd_can.optoforce_can import OptoForceCanForceSensor


@pytest.mark.parametrize("sensor", ["ati", "optoforce"])
def test_standalone_emulator_prints_its_address_and_stops_on_ctrl_c(sensor):
    proc, url = start_emulator_process("hil_fixtures.can_ft", "--sensor", sensor, "--channel", f"standalone-{sensor}")
    try:
        assert url == f"can://virtual/standalone-{sensor}"
    finally:
        assert stop_emulator_process(proc) == 0


def test_standalone_emulator_reports_a_bus_it_cannot_open():
    proc = subprocess.run([sys.executable, "-m", "hil_fixtures.can_ft", "--sensor", "ati", "--interface",
                           "no-such-interface", "--channel", "x"], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2 and "cannot open can://no-such-interface/x" in proc.stdout


def _has_vcan0() -> bool:
    return os.path.exists("/sys/class/net/vcan0")


@pytest.mark.skipif(not _has_vcan0(), reason="needs SocketCAN vcan0 (ip link add dev vcan0 type vcan)")
def test_standalone_emulators_serve_the_backends_across_processes_on_vcan0():
    proc, url = start_emulator_process("hil_fixtures.can_ft", "--sensor", "ati", "--interface", "socketcan",
                                       "--channel", "vcan0", "--base-id", "0x22",
                                       "--force", "0", "0", "10")
    try:
        with AtiNetCanForceSensor(url=url, base_id=0x22, timeout=0.5) as dev:
            assert dev.info.serial == "FT-EMU01"
            assert np.all(np.isfinite(dev.read().force))
    finally:
        assert stop_emulator_process(proc) == 0
    proc, url = start_emulator_process("hil_fixtures.can_ft", "--sensor", "optoforce", "--interface",
                                       "socketcan", "--channel", "vcan0",
                                       "--force", "0", "0", "5")
    try:
        with OptoForceCanForceSensor(url=url, timeout=0.5) as dev:
            assert abs(dev.read().force[2] - 5.0) < 0.01
    finally:
        assert stop_emulator_process(proc) == 0


def test_standalone_emulators_serve_the_backends_across_processes_over_udp_multicast():
    """python-can's udp_multicast interface (needs msgpack, the `can-udp` extra, in the test
    extra too) lets `python -m hil_fixtures.can_ft` and a lab script run as two processes with
    no SocketCAN: the loopback multicast group is the shared bus."""
    group = "239.74.163.2"  # an IPv4 group of the organisation-local scope; nothing else uses it
    proc, url = start_emulator_process("hil_fixtures.can_ft", "--sensor", "optoforce", "--interface",
                                       "udp_multicast", "--channel", group, "--force", "0", "0", "5")
    try:
        assert url == f"can://udp_multicast/{group}"
        with OptoForceCanForceSensor(url=url, timeout=1.0) as dev:
            assert abs(dev.read().force[2] - 5.0) < 0.01
    finally:
        assert stop_emulator_process(proc) == 0
