"""``teleop/sim-spacemouse``: a simulated 3Dconnexion SpaceMouse (seed 000 §III-A1).

A virtual operator sets the twist (:meth:`SimSpaceMouse.set_twist`) or gives a script of
piecewise-constant twists in clock time (:meth:`SimSpaceMouse.set_script`); ``read()``
returns the twist in force now, stamped with the clock. Twists are in SI units already
(m/s, rad/s, base-frame axes), bounded by ``max_linear`` / ``max_angular`` like a real
puck's full deflection after the driver's scaling.

The default clock is the one the sim world's devices share (:meth:`SimWorld.shared_clock`),
so teleop samples and the arm's time agree; the device itself needs no physics.
"""

from __future__ import annotations

import bisect

import numpy as np

from semgpbd.clock import Clock
from semgpbd.drivers.device import DeviceInfo, check_finite
from semgpbd.drivers.teleop import TeleopInput, TeleopSample

from semgpbd_sim.world import SimWorld

__all__ = ["SimSpaceMouse"]


class SimSpaceMouse(TeleopInput):
    """Options (``[devices.teleop.options]``): ``world`` whose clock to share by default,
    ``max_linear`` (m/s, (0, 2]) and ``max_angular`` (rad/s, (0, 10]) full-deflection speeds."""

    backend = "sim-spacemouse"

    def __init__(self, *, world: str = "default", max_linear: float = 0.25, max_angular: float = 1.0,
                 clock: Clock | None = None) -> None:
        self._max_lin = check_finite("max_linear (m/s)", max_linear, 0.0, 2.0)
        self._max_ang = check_finite("max_angular (rad/s)", max_angular, 0.0, 10.0)
        if self._max_lin <= 0 or self._max_ang <= 0:
            raise ValueError(f"max_linear and max_angular must be > 0, got {max_linear!r}, {max_angular!r}")
        if not isinstance(world, str) or not world:
            raise ValueError(f"world must be a non-empty name, got {world!r}")
        self._world_name = world
        clock = SimWorld.shared_clock(world) if clock is None else clock
        super().__init__(clock=clock)
        self._twist = (np.zeros(3), np.zeros(3), frozenset())
        self._script_t: list[float] = []
        self._script: list[tuple[np.ndarray, np.ndarray, frozenset]] = []

    @property
    def max_linear(self) -> float:
        return self._max_lin

    @property
    def max_angular(self) -> float:
        return self._max_ang

    def _check(self, linear, angular, buttons) -> tuple[np.ndarray, np.ndarray, frozenset]:
        out = []
        for name, v, lim, unit in (("linear", linear, self._max_lin, "m/s"),
                                   ("angular", angular, self._max_ang, "rad/s")):
            a = np.asarray(v, dtype=float) if not isinstance(v, (str, bytes)) else None
            if a is None or a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(np.abs(a) > lim):
                raise ValueError(f"{name} twist must be 3 finite values within ±{lim:g} {unit}, got {v!r}")
            out.append(a.copy())
        try:
            b = frozenset(int(x) for x in buttons)
        except (TypeError, ValueError):
            raise ValueError(f"buttons must be button numbers, got {buttons!r}") from None
        if any(x < 0 for x in b):
            raise ValueError(f"button numbers must be >= 0, got {sorted(b)}")
        return out[0], out[1], b

    def set_twist(self, linear, angular=(0.0, 0.0, 0.0), buttons=()) -> None:
        """Deflect the puck: ``linear`` (m/s) and ``angular`` (rad/s) from now on, with the
        given buttons pressed; clears a running script."""
        self._twist = self._check(linear, angular, buttons)
        self._script_t, self._script = [], []

    def set_script(self, segments) -> None:
        """Piecewise-constant twists: ``segments`` = [(t, linear, angular[, buttons]), ...]
        with ``t`` (s) from now, increasing; each holds until the next, the last one until
        changed. Before the first ``t`` the puck is at rest."""
        now = self.clock.now()
        ts, vals = [], []
        for seg in segments:
            if len(seg) not in (3, 4):
                raise ValueError(f"a script segment is (t, linear, angular[, buttons]), got {seg!r}")
            t = check_finite("script time (s)", seg[0], 0.0)
            if ts and t <= ts[-1] - now:
                raise ValueError(f"script times must increase, got {t} after {ts[-1] - now}")
            ts.append(now + t)
            vals.append(self._check(seg[1], seg[2], seg[3] if len(seg) == 4 else ()))
        self._twist = (np.zeros(3), np.zeros(3), frozenset())
        self._script_t, self._script = ts, vals

    def clear_script(self) -> None:
        """Back to the puck at rest."""
        self.set_twist((0.0, 0.0, 0.0))

    def _current(self, t: float):
        if self._script_t:
            i = bisect.bisect_right(self._script_t, t) - 1
            if i < 0:
                return np.zeros(3), np.zeros(3), frozenset()
            return self._script[i]
        return self._twist

    # device hooks ----------------------------------------------------------------------------
    def _open(self) -> None:
        pass

    def _close(self) -> None:
        pass

    def _info(self) -> DeviceInfo:
        from semgpbd import __version__

        return DeviceInfo(kind=self.kind, backend=self.backend, model="3Dconnexion SpaceMouse (sim)",
                          firmware=f"semgpbd {__version__}", serial=f"sim-{self._world_name}",
                          extra={"max_linear": self._max_lin, "max_angular": self._max_ang})

    def _read(self, timeout: float) -> TeleopSample:
        t = self.clock.now()
        lin, ang, buttons = self._current(t)
        return TeleopSample(t=t, linear=lin.copy(), angular=ang.copy(), buttons=buttons)
