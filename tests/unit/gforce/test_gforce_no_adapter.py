"""gForcePro on a machine without BlueZ or a Bluetooth adapter (issue 12 item 11): the scan
failure says what is missing, not "scanning failed: FileNotFoundError"."""

from __future__ import annotations

import pytest

from semgpbd.clock import SimClock
from semgpbd.errors import NotConnectedError

from semgpbd_gforce.ble import BleSeam, GForceLink, LinkOptions


class _Bleak(Exception):
    """Stands for bleak.exc.BleakError (matched by its message, as bleak raises it)."""


def _scanner(exc: BaseException):
    class Scanner:
        @staticmethod
        async def find_device_by_address(device_identifier, timeout=10.0):
            raise exc

        @staticmethod
        async def find_device_by_name(name, timeout=10.0):
            raise exc
    return Scanner


@pytest.mark.parametrize("exc, says", [
    (FileNotFoundError(2, "No such file or directory"), "D-Bus"),
    (_Bleak("No Bluetooth adapters found."), "no Bluetooth adapter"),
    (_Bleak("[org.freedesktop.DBus.Error.ServiceUnknown] The name org.bluez was not provided"), "BlueZ"),
])
def test_a_missing_stack_or_adapter_is_named(exc, says):
    seam = BleSeam(scanner=_scanner(exc), make_client=lambda dev, cb: None, label="test")
    link = GForceLink("AA:BB:CC:DD:EE:FF", SimClock(), LinkOptions(connect_timeout=1.0, reconnect=False),
                      seam=seam)
    with pytest.raises(NotConnectedError) as ei:
        link.open()
    msg = str(ei.value)
    assert says in msg and "BlueZ" in msg, msg
    assert "\n" not in msg
