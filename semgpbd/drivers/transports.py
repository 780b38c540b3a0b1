"""Byte transports with timeouts: serial (``serial_for_url``) and TCP.

Codecs stay pure and separate; these only move bytes and turn OS-level failures into
:class:`NotConnectedError` / :class:`DeviceTimeoutError`. Addresses are URLs:
``serial:///dev/ttyUSB0?baud=1000000``, ``loop://``, ``socket://host:port``, ``tcp://host:port``.
"""

from __future__ import annotations

import socket
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from urllib.parse import parse_qs, urlsplit

from semgpbd.errors import DeviceTimeoutError, NotConnectedError

__all__ = ["Address", "parse_address", "ByteTransport", "SerialTransport", "TcpTransport",
           "open_transport"]


@dataclass(frozen=True)
class Address:
    """A parsed device URL."""

    scheme: str
    host: str
    port: int | None
    path: str
    query: dict[str, str]
    raw: str


def parse_address(url: str) -> Address:
    """Parse ``scheme://host:port/path?k=v``; ValueError naming the accepted forms."""
    if not isinstance(url, str) or "://" not in url:
        raise ValueError(f"device address must be a URL like tcp://127.0.0.1:1000, "
                         f"serial:///dev/ttyUSB0?baud=115200, ble://AA:BB:CC:DD:EE:FF; got {url!r}")
    scheme = url.split("://", 1)[0].lower()
    if scheme == "ble":  # a MAC address is not host:port
        rest = url.split("://", 1)[1]
        return Address(scheme, rest.split("?")[0], None, "", {}, url)
    parts = urlsplit(url)
    q = {k: v[-1] for k, v in parse_qs(parts.query).items()}
    try:
        port = parts.port
    except ValueError:
        raise ValueError(f"bad port in device address {url!r}") from None
    return Address(scheme, parts.hostname or "", port, parts.path, q, url)


class ByteTransport(ABC):
    """Blocking byte pipe; every wait is bounded by a timeout in s."""

    @abstractmethod
    def write(self, data: bytes, timeout: float = 1.0) -> None: ...

    @abstractmethod
    def read(self, n: int, timeout: float = 1.0) -> bytes:
        """Up to ``n`` bytes, at least one; DeviceTimeoutError when none arrive in time."""

    def read_exact(self, n: int, timeout: float = 1.0) -> bytes:
        """Exactly ``n`` bytes within ``timeout`` s in total."""
        deadline = time.monotonic() + timeout
        buf = bytearray()
        while len(buf) < n:
            left = deadline - time.monotonic()
            if left <= 0:
                raise DeviceTimeoutError(f"wanted {n} bytes within {timeout:.3f} s, got {len(buf)}")
            buf += self.read(n - len(buf), left)
        return bytes(buf)

    @abstractmethod
    def close(self) -> None: ...

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class SerialTransport(ByteTransport):
    """pyserial through ``serial_for_url`` (pty paths, ``loop://``, ``socket://`` all work)."""

    def __init__(self, url: str, baudrate: int = 115200, timeout: float = 1.0) -> None:
        import serial  # pyserial, a declared dependency

        try:
            self._port = serial.serial_for_url(url, baudrate=baudrate, timeout=timeout,
                                               write_timeout=timeout)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise NotConnectedError(f"cannot open serial port {url!r} at {baudrate} baud: {exc}") from exc
        self.url = url
        self._serial = serial

    def write(self, data: bytes, timeout: float = 1.0) -> None:
        try:
            self._port.write_timeout = timeout
            self._port.write(data)
            self._port.flush()
        except self._serial.SerialTimeoutException as exc:
            raise DeviceTimeoutError(f"serial write to {self.url} timed out after {timeout} s") from exc
        except (self._serial.SerialException, OSError) as exc:
            raise NotConnectedError(f"serial port {self.url} failed on write: {exc}") from exc

    def read(self, n: int, timeout: float = 1.0) -> bytes:
        try:
            self._port.timeout = timeout
            data = self._port.read(n)
        except (self._serial.SerialException, OSError, TypeError) as exc:
            raise NotConnectedError(f"serial port {self.url} failed on read: {exc}") from exc
        if not data:
            raise DeviceTimeoutError(f"no bytes from {self.url} within {timeout:.3f} s")
        return data

    def close(self) -> None:
        try:
            self._port.close()
        except Exception:  # closing a dead port must not raise
            pass


class TcpTransport(ByteTransport):
    """A TCP client socket with connect/read/write timeouts."""

    def __init__(self, host: str, port: int, connect_timeout: float = 2.0) -> None:
        self.host, self.port = host, port
        try:
            self._sock = socket.create_connection((host, port), timeout=connect_timeout)
        except socket.timeout as exc:
            raise DeviceTimeoutError(f"connect to tcp://{host}:{port} timed out after {connect_timeout} s") from exc
        except OSError as exc:
            raise NotConnectedError(f"cannot connect to tcp://{host}:{port}: {exc}") from exc
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._closed = False

    def write(self, data: bytes, timeout: float = 1.0) -> None:
        if self._closed:
            raise NotConnectedError(f"tcp://{self.host}:{self.port} is closed")
        try:
            self._sock.settimeout(timeout)
            self._sock.sendall(data)
        except socket.timeout as exc:
            raise DeviceTimeoutError(f"send to tcp://{self.host}:{self.port} timed out") from exc
        except OSError as exc:
            raise NotConnectedError(f"tcp://{self.host}:{self.port} failed on send: {exc}") from exc

    def read(self, n: int, timeout: float = 1.0) -> bytes:
        if self._closed:
            raise NotConnectedError(f"tcp://{self.host}:{self.port} is closed")
        try:
            self._sock.settimeout(max(timeout, 1e-6))
            data = self._sock.recv(n)
        except socket.timeout as exc:
            raise DeviceTimeoutError(f"no bytes from tcp://{self.host}:{self.port} within {timeout:.3f} s") from exc
        except OSError as exc:
            raise NotConnectedError(f"tcp://{self.host}:{self.port} failed on recv: {exc}") from exc
        if not data:
            raise NotConnectedError(f"tcp://{self.host}:{self.port} closed by the peer")
        return data

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            try:
                self._sock.close()
            except OSError:
                pass


def open_transport(url: str, timeout: float = 2.0, default_baud: int = 115200) -> ByteTransport:
    """Open the transport a device URL names (tcp://, serial://, loop://, socket://, a path)."""
    addr = parse_address(url) if "://" in url else None
    if addr is not None and addr.scheme == "tcp":
        if addr.port is None:
            raise ValueError(f"tcp address needs a port, got {url!r}")
        return TcpTransport(addr.host, addr.port, timeout)
    if addr is not None and addr.scheme == "serial":
        baud = int(addr.query.get("baud", default_baud))
        return SerialTransport(addr.path, baud, timeout)
    return SerialTransport(url, default_baud, timeout)  # loop://, socket://, spy://, /dev/pts/N
