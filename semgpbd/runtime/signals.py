"""Termination signals as a typed exception, so every long-running command cleans up.

Under ``timeout``, systemd or ``docker stop`` a command gets SIGTERM (or SIGHUP when its
terminal goes); Python's default for both is to die on the spot, skipping every ``with`` /
``finally``: the arm stays in its servo mode, the gripper is left mid-motion and the journal
keeps its WAL sidecars. :func:`handle_termination` installs handlers (main thread only) that
raise :class:`Terminated` where the main thread is, exactly as Ctrl-C raises
``KeyboardInterrupt``: device ``close()`` (the KUKA driver sends ``sgCiStop``/``sgGcOff``),
the gripper's and the journal's cleanup run, and the CLI exits ``128 + signal number`` (130
SIGINT, 129 SIGHUP, 143 SIGTERM), the shell convention.

``Terminated`` derives from ``KeyboardInterrupt`` so code that already cleans up on Ctrl-C
(``except KeyboardInterrupt`` / ``BaseException``) does the same on the other signals, and
``except Exception`` never swallows it. A second signal while the first one's cleanup runs is
ignored (counted), so cleanup is never cut short; SIGKILL cannot be handled (journals say
"unknown end" then, see docs/journal.md).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator

__all__ = ["Terminated", "HANDLED_SIGNALS", "handle_termination", "exit_code_for", "signal_name",
           "gripper_safe_on_interrupt"]

#: the signals turned into :class:`Terminated` (SIGINT too: one exit-code rule for all)
HANDLED_SIGNALS: tuple[signal.Signals, ...] = tuple(
    s for s in (getattr(signal, n, None) for n in ("SIGINT", "SIGTERM", "SIGHUP")) if s is not None)


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class Terminated(KeyboardInterrupt):
    """The process got a termination signal (``signum``, ``name``); ``exit_code`` = 128 + signum."""

    def __init__(self, signum: int) -> None:
        self.signum = int(signum)
        self.name = signal_name(signum)
        super().__init__(f"interrupted by signal {self.name}")

    @property
    def exit_code(self) -> int:
        return 128 + self.signum

    def __reduce__(self):   # picklable (a worker process sends it back to the pool)
        return (type(self), (self.signum,))


def exit_code_for(exc: BaseException) -> int:
    """The process exit code for an interrupt: 128 + signal (a bare KeyboardInterrupt is SIGINT)."""
    if isinstance(exc, Terminated):
        return exc.exit_code
    return 128 + int(signal.SIGINT)


class _State:
    def __init__(self) -> None:
        self.raised: Terminated | None = None
        self.ignored = 0


@contextlib.contextmanager
def handle_termination(signals: tuple[int, ...] = HANDLED_SIGNALS) -> Iterator[_State]:
    """Within the block, each of ``signals`` raises :class:`Terminated` in the main thread
    (once; later ones are ignored while the cleanup runs). Off the main thread (where Python
    cannot install handlers) this is a no-op. The previous handlers come back on exit."""
    state = _State()
    if threading.current_thread() is not threading.main_thread():
        yield state
        return

    def handler(signum, _frame) -> None:
        if state.raised is not None:
            state.ignored += 1      # cleanup of the first signal runs: never cut it short
            return
        state.raised = Terminated(signum)
        raise state.raised

    previous: dict[int, object] = {}
    try:
        for s in signals:
            previous[s] = signal.signal(s, handler)
        yield state
    finally:
        for s, h in previous.items():
            with contextlib.suppress(TypeError, ValueError):
                signal.signal(s, h if h is not None else signal.SIG_DFL)


@contextlib.contextmanager
def gripper_safe_on_interrupt(gripper) -> Iterator[None]:
    """Leave ``gripper`` safe when an interrupt (Ctrl-C, :class:`Terminated`) leaves the block:
    ``stop()`` ends a motion in flight (it would otherwise run on unattended after the client
    goes; a WSG 50 keeps a held part squeezed through a STOP, so a held cable is not dropped).
    Nothing is opened: releasing on a signal could drop what the robot carries. A failing
    stop does not hide the interrupt. ``gripper`` None: no-op."""
    try:
        yield
    except KeyboardInterrupt:
        if gripper is not None:
            with contextlib.suppress(Exception):
                gripper.stop()
        raise
