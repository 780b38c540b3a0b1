"""Open the devices of a session from config, on one clock.

When every role asked for is simulated (backend ``sim`` or ``sim-*``), they share one
:class:`SimClock`, so the simulated session runs as fast as the CPU allows and stays
deterministic; as soon as one is real, everything runs on the real monotonic clock.
"""

from __future__ import annotations

import contextlib
from typing import Any

import semgpbd
from semgpbd.clock import Clock, MonotonicClock, SimClock
from semgpbd.config import Config

__all__ = ["is_simulated", "open_session_devices"]


def is_simulated(cfg: Config, role: str) -> bool:
    _, backend, _ = cfg.device(role)
    return backend == "sim" or backend.startswith("sim-")


def open_session_devices(cfg: Config, roles: list[str], *, stack: contextlib.ExitStack,
                         overrides: dict[str, dict[str, Any]] | None = None,
                         clock: Clock | None = None) -> tuple[dict[str, Any], Clock]:
    """Open ``roles`` (those configured) into ``stack``; returns (role → device, clock)."""
    present = [r for r in roles if r in cfg.roles()]
    if clock is None:
        clock = SimClock() if all(is_simulated(cfg, r) for r in present) else MonotonicClock()
    seed = int(cfg.get("session.seed"))
    devices: dict[str, Any] = {}
    for role in present:
        opts = dict((overrides or {}).get(role, {}))
        _, backend, configured = cfg.device(role)
        if backend == "sim" and role == "emg" and "seed" not in configured:
            opts.setdefault("seed", seed)
        if backend == "sim" and role == "emg" and "mains_hz" not in configured:
            opts.setdefault("mains_hz", float(cfg.get("emg.mains_hz")))  # the sim hums at emg.mains_hz
        devices[role] = stack.enter_context(semgpbd.open_device(role, cfg, clock=clock, **opts))
    return devices, clock
