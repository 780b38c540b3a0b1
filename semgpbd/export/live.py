"""Live view: the channels of the MCAP export served while a session runs, through the
Foxglove SDK's WebSocket server (issue 16 item 2; docs/export.md "Live view").

``FoxgloveLive("8765")`` serves on **loopback** (127.0.0.1); another interface only when
the endpoint names it (``"0.0.0.0:8765"``). The channels and schemas are the MCAP export's
(:class:`semgpbd.export.mcap.FoxgloveChannels`), so a layout made on a recording works live.
Times are session time in ns (session start = 0). Publishing only hands the message to the
SDK (its server thread sends it; a slow client loses the oldest messages of its backlog),
so a tick does not wait on a client.

Feed it from a session loop: :meth:`on_tick` with each
:class:`~semgpbd.runtime.session.TickResult` (CC, closure, the envelopes, the FSM events),
:meth:`on_raw` with the raw chunk, :meth:`on_robot` with each recorder tick.
"""

from __future__ import annotations

import ipaddress
from typing import Any

import numpy as np

from semgpbd.errors import ConfigError
from semgpbd.export.mcap import FoxgloveChannels, _import_foxglove
from semgpbd.export.timeline import to_ns

__all__ = ["parse_endpoint", "FoxgloveLive", "LOOPBACK"]

LOOPBACK = "127.0.0.1"


def parse_endpoint(text: str, option: str = "--foxglove") -> tuple[str, int]:
    """``"[HOST:]PORT"`` -> (host, port); the host defaults to loopback; port 0 picks a free one."""
    s = str(text).strip()
    host, sep, port_s = s.rpartition(":")
    if not sep:
        host, port_s = LOOPBACK, s
    host = host.strip("[]")
    try:
        port = int(port_s)
    except ValueError:
        raise ConfigError(f"{option} needs [HOST:]PORT (e.g. 8765 or 127.0.0.1:8765), got {text!r}",
                          path=option) from None
    if not 0 <= port <= 65535:
        raise ConfigError(f"{option} port must be in 0..65535, got {port}", path=option)
    if not host:
        raise ConfigError(f"{option} {text!r}: the host before ':' is empty", path=option)
    try:
        ipaddress.ip_address(host)
    except ValueError:
        if host != "localhost":
            raise ConfigError(f"{option} {text!r}: the host must be an IP address (or localhost)",
                              path=option) from None
    return host, port


class FoxgloveLive:
    """A live Foxglove WebSocket server of a session's channels (use as a context manager)."""

    def __init__(self, endpoint: str = "8765", *, emg_channels: int = 8, tau_cc: float = 0.5,
                 name: str = "semgpbd") -> None:
        if not (isinstance(tau_cc, (int, float)) and np.isfinite(tau_cc) and 0.0 <= tau_cc <= 1.0):
            raise ConfigError(f"tau_cc must be finite in [0, 1], got {tau_cc!r}", key="programming.tau_cc")
        self.host, self._port = parse_endpoint(endpoint)
        self._names = [f"emg{i}" for i in range(int(emg_channels))]
        self.tau_cc = float(tau_cc)
        self.name = name
        self._server = None
        self.channels: FoxgloveChannels | None = None
        self._state: str | None = None
        #: messages per topic of the last served session (kept after close)
        self.last_counts: dict[str, int] = {}

    @property
    def port(self) -> int:
        return self._server.port if self._server is not None else self._port

    def start(self) -> "FoxgloveLive":
        fg = _import_foxglove()
        # the context must outlive the channels: a dropped Context closes them
        self._ctx = ctx = fg.Context()
        self.channels = FoxgloveChannels(ctx, self._names)   # advertised from the first client on
        try:
            self._server = fg.start_server(name=self.name, host=self.host, port=self._port, context=ctx)
        except Exception as exc:   # the SDK raises its own error types (port in use, bad host)
            raise ConfigError(f"--foxglove {self.host}:{self._port}: cannot serve: {exc}",
                              path="--foxglove") from None
        return self

    def close(self) -> None:
        if self._server is not None:
            self._server.stop()
            self._server = None
        if self.channels is not None:
            self.last_counts = dict(self.channels.counts)
        self.channels = None
        self._ctx = None

    def __enter__(self) -> "FoxgloveLive":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # -- feeding -----------------------------------------------------------------------------
    def on_tick(self, t0: float, res: Any) -> None:
        """One session tick (a TickResult): CC, closure and envelopes per sample, FSM events."""
        ch = self.channels
        ns = to_ns(np.asarray(res.t, dtype=float) - t0).tolist()
        cc, cl = np.asarray(res.estimate.cc).tolist(), np.asarray(res.estimate.closure).tolist()
        env = np.asarray(res.envelope, dtype=np.float32).tolist()
        for k, n in enumerate(ns):
            ch.estimate(n, cc[k], cl[k], self.tau_cc)
            ch.emg(n, None, env[k])
        for e in getattr(res, "events", []) or []:
            d = dict(e.to_dict(), t=float(e.t) - t0)
            n = int(to_ns(max(0.0, d["t"])))
            ch.event(n, d)
            to = d.get("to")
            if to is not None and to != self._state:
                if self._state is None and d.get("from") is not None:
                    ch.fsm_state(0, str(d["from"]))
                ch.fsm_state(n, str(to))
                self._state = str(to)
        for c in getattr(res, "commands", []) or []:
            pat = getattr(c, "pattern", None)
            ch.feedback(int(to_ns(max(0.0, float(c.t) - t0))), c.op, getattr(pat, "name", None),
                        getattr(c, "intensity", 0.0))

    def on_raw(self, t0: float, t: np.ndarray, data: np.ndarray) -> None:
        """The raw chunk (V), one message per sample."""
        for n, row in zip(to_ns(np.asarray(t, dtype=float) - t0).tolist(),
                          np.asarray(data, dtype=np.float32).tolist()):
            self.channels.emg(n, row, None)

    def on_robot(self, t: float, position, orientation, force, *, mode: str = "", compliance: float = 0.0,
                 gripper_closed: bool = False, cc: float | None = None) -> None:
        """One recorder tick (``t`` s from the session start)."""
        self.channels.robot(int(to_ns(t)), position, orientation, force, mode=mode, compliance=compliance,
                            gripper_closed=gripper_closed, cc=cc)
