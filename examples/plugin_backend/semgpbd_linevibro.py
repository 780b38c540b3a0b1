"""A third-party backend in one file: a vibrotactile "motor" that writes every command as a
line of text to a file or a serial-like stream — the skeleton to copy for a lab's own device.

Register it by an entry point in the plugin's own pyproject.toml (beside this file):

    [project.entry-points.semgpbd]
    linevibro = "semgpbd_linevibro"

After `pip install .` in this directory, `semgpbd devices` lists ``vibrotactile/linevibro``
and a config selects it like any bundled backend:

    [devices.vibrotactile]
    backend = "linevibro"
    options = { path = "/tmp/vibration.log" }

The class subclasses the interface (semgpbd.drivers.vibrotactile.Vibrotactile) and fills in
its hooks; the base class checks arguments (intensity finite in [0, 1], open before use).
"""

from __future__ import annotations

import os

import semgpbd
from semgpbd.drivers.device import DeviceInfo
from semgpbd.drivers.vibrotactile import Vibrotactile


class LineVibrotactile(Vibrotactile):
    """Options: ``path`` (str) — the file each command is appended to, one line each:
    ``T play NAME start:duration:intensity,...`` or ``T intensity VALUE`` (T on the device clock, s)."""

    backend = "linevibro"

    def __init__(self, *, path: str, clock: semgpbd.Clock | None = None) -> None:
        if not isinstance(path, str) or not path:
            raise ValueError(f"linevibro needs options.path (a file name), got {path!r}")
        super().__init__(clock=clock)
        self.path = path
        self._fh = None

    def _write(self, text: str) -> None:
        self._fh.write(f"{self.clock.now():.3f} {text}\n")
        self._fh.flush()
        self._note_samples(1)

    def _open(self) -> None:
        self._fh = open(self.path, "a", encoding="utf-8")

    def _close(self) -> None:
        try:
            self._write("intensity 0")      # a motor left running is a bad surprise
        finally:
            self._fh.close()
            self._fh = None

    def _play(self, pattern, timeout: float) -> None:
        pulses = ",".join(f"{p.start:g}:{p.duration:g}:{p.intensity:g}" for p in pattern.pulses)
        self._write(f"play {pattern.name} {pulses}")

    def _set_intensity(self, intensity: float, timeout: float) -> None:
        self._write(f"intensity {intensity:g}")

    def _info(self) -> DeviceInfo:
        return DeviceInfo(kind=self.kind, backend=self.backend, model="line-per-command vibration log",
                          serial=os.path.basename(self.path))


@semgpbd.hookimpl
def semgpbd_register_backends(registry) -> None:
    # a "module:Class" string: the class is imported only when the backend is opened
    registry.add("vibrotactile", "linevibro", "semgpbd_linevibro:LineVibrotactile",
                 description="writes every vibration command as a line of text (example plugin)")
