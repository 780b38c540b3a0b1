"""The vibro backends without an emulator: registration, config options, argument checks,
and what happens when there is nothing (or the wrong thing) at the other end."""

from __future__ import annotations

import math
import socket
import time

import pytest

import semgpbd
from semgpbd.config import check_options
from semgpbd.drivers.vibrotactile import Vibrotactile
from semgpbd.errors import ConfigError, DeviceTimeoutError, NotConnectedError, ProtocolError
from semgpbd_vibro.coin_serial import CoinSerialVibrotactile
from semgpbd_vibro.hi5 import Hi5Vibrotactile


def test_both_backends_are_registered_lazily_by_the_vibro_plugin():
    reg = semgpbd.get_registry()
    coin = reg.get("vibrotactile", "coin-serial")
    hi5 = reg.get("vibrotactile", "hi5")
    assert coin.target == "semgpbd_vibro.coin_serial:CoinSerialVibrotactile" and coin.requires == ("serial",)
    assert hi5.target == "semgpbd_vibro.hi5:Hi5Vibrotactile"
    assert coin.plugin == hi5.plugin == "vibro"
    assert coin.availability() == (True, "") and hi5.availability() == (True, "")
    assert reg.load("vibrotactile", "coin-serial") is CoinSerialVibrotactile
    assert reg.load("vibrotactile", "hi5") is Hi5Vibrotactile
    assert issubclass(CoinSerialVibrotactile, Vibrotactile) and issubclass(Hi5Vibrotactile, Vibrotactile)


def test_config_options_match_the_constructors():
    check_options(CoinSerialVibrotactile, {"url": "/dev/ttyUSB0", "baudrate": 9600, "timeout": 1}, "o", None)
    check_options(Hi5Vibrotactile, {"url": "tcp://10.0.0.5:7020", "hand": "left", "timeout": 0.2}, "o", None)
    with pytest.raises(ConfigError, match="baudrate"):
        check_options(CoinSerialVibrotactile, {"baud": 9600}, "o", None)
    with pytest.raises(ConfigError, match="hand"):
        check_options(Hi5Vibrotactile, {"hand": 1}, "o", None)


@pytest.mark.parametrize("kwargs, match", [
    ({"url": ""}, "url"),
    ({"url": "tcp://127.0.0.1:5"}, "serial port"),
    ({"baudrate": 0}, "baudrate"),
    ({"baudrate": 9600.0}, "baudrate"),
    ({"timeout": 0.0}, "timeout"),
    ({"timeout": math.nan}, "timeout"),
    ({"url": "serial:///dev/ttyUSB0?baud=fast"}, "baud"),
])
def test_coin_serial_refuses_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CoinSerialVibrotactile(**kwargs)


def test_coin_serial_url_forms():
    dev = CoinSerialVibrotactile(url="serial:///dev/ttyACM3?baud=57600")
    assert (dev._port, dev.baudrate) == ("/dev/ttyACM3", 57600)
    assert CoinSerialVibrotactile(url="loop://", baudrate=9600)._port == "loop://"
    assert CoinSerialVibrotactile(url="COM4")._port == "COM4"


@pytest.mark.parametrize("kwargs, match", [
    ({"url": "serial:///dev/ttyUSB0"}, "tcp://"),
    ({"url": "tcp://host-without-port"}, "port"),
    ({"hand": "both"}, "hand"),
    ({"timeout": -1.0}, "timeout"),
])
def test_hi5_refuses_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Hi5Vibrotactile(**kwargs)


def test_hi5_declares_one_command_per_second():
    dev = Hi5Vibrotactile()
    assert dev.max_update_rate_hz == 1.0
    assert dev.info.extra["max_update_rate_hz"] == 1.0 and dev.info.model is None  # nothing asked yet


def test_coin_serial_on_a_missing_port_is_not_connected_and_leaves_nothing_open(tmp_path):
    dev = CoinSerialVibrotactile(url=str(tmp_path / "no-such-tty"), timeout=0.2)
    with pytest.raises(NotConnectedError, match="no-such-tty"):
        dev.open()
    assert not dev.is_open


def test_coin_serial_on_a_looped_back_port_sees_its_own_command_as_a_protocol_error():
    dev = CoinSerialVibrotactile(url="loop://", timeout=0.2)
    with pytest.raises(ProtocolError, match="looped back"):
        dev.open()
    assert not dev.is_open
    assert dev.health.errors == 1 and dev.health.extra["protocol_errors"] == 1


def test_hi5_with_no_bridge_listening_is_not_connected():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    dev = Hi5Vibrotactile(url=f"tcp://127.0.0.1:{port}", timeout=0.3)
    with pytest.raises(NotConnectedError, match=str(port)):
        dev.open()
    assert not dev.is_open


def test_hi5_with_a_silent_peer_times_out_in_time():
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)  # accepts (in the backlog) but never answers the hello
    try:
        dev = Hi5Vibrotactile(url=f"tcp://127.0.0.1:{srv.getsockname()[1]}", timeout=0.3)
        t0 = time.monotonic()
        with pytest.raises(DeviceTimeoutError, match="hello"):
            dev.open()
        assert time.monotonic() - t0 < 0.3 + 0.5
        assert not dev.is_open and dev.health.extra["timeouts"] == 1
    finally:
        srv.close()


def test_flush_and_identify_need_an_open_device():
    with pytest.raises(NotConnectedError):
        Hi5Vibrotactile().flush(timeout=0.1)
    with pytest.raises(NotConnectedError):
        CoinSerialVibrotactile().identify(timeout=0.1)
