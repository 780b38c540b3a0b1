"""Clean shutdown of an emulator started by hand (``python -m hil_fixtures.<device>``)."""

from __future__ import annotations

import signal
import threading

__all__ = ["stop_event_on_signals"]


def stop_event_on_signals() -> threading.Event:
    """An event set by Ctrl-C (SIGINT) or SIGTERM. The emulator's main loop waits on it, so it
    always shuts down through ``stop()`` (a KeyboardInterrupt could land anywhere, even
    inside ``stop()``). Call from the main thread."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop
