"""The replay's safety values as validated values (pure: no I/O, no devices).

:class:`SafetyLimits` (peak contact force, TCP speed, path acceleration, workspace box) and
:class:`GripperSettings` (how programmed gripper actions are executed) check every value
themselves when built: finite, inside a physical range, the workspace's min below its max on
every axis. A bad value is a :class:`~semgpbd.errors.ConfigError` naming the ``[replay]`` key,
where it came from when known, and the range. This is defence in depth under the config
schema, which refuses the same values when the config loads: a limit that reached the
replay as NaN would otherwise switch its check off (``force > nan`` is never true).

Every comparison against one of these limits elsewhere is written to fail closed on NaN:
``not (value <= limit)``.

The ranges (see docs/replay-safety.md for where they come from):

=================  ===================  ==========================================
key                range                why
=================  ===================  ==========================================
max_force_n        [0.5, 200] N         > 0; the config schema's bound
max_speed_m_s      [0.001, 2.0] m/s     > 0; above the arms' own Cartesian limits
max_accel_m_s2     [0.1, 200] m/s²      > 0; ~20 g is no longer a path to follow
workspace_min/max  3 numbers in [-3, 3] m, min < max on x, y and z (reach < 1 m)
grasp_width_m      [0, 0.25] m          a part the gripper can hold
open_width_m       (grasp, 0.25] m      an opening wider than the part
speed_m_s          [0.001, 1.0] m/s     finger speed
force_n            [0.1, 200] N         grasp force
=================  ===================  ==========================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Callable, Mapping

from semgpbd.errors import ConfigError

__all__ = ["SafetyLimits", "GripperSettings", "RANGES", "SPEED_WINDOW", "SourceOf"]

#: ticks the TCP speed is measured over, at run time and on the planned path before it
#: (5 ticks = 20 ms at 250 Hz)
SPEED_WINDOW = 5

#: dotted config key -> where its value came from (``Config.source_of``)
SourceOf = Callable[[str], str]

#: physical range of every safety value: key -> (lo, hi, unit)
RANGES: dict[str, tuple[float, float, str]] = {
    "max_force_n": (0.5, 200.0, "N"),
    "max_speed_m_s": (0.001, 2.0, "m/s"),
    "max_accel_m_s2": (0.1, 200.0, "m/s²"),
    "workspace": (-3.0, 3.0, "m"),
    "grasp_width_m": (0.0, 0.25, "m"),
    "open_width_m": (0.0, 0.25, "m"),
    "speed_m_s": (0.001, 1.0, "m/s"),
    "force_n": (0.1, 200.0, "N"),
}


def _where(key: str, source_of: SourceOf | None) -> str:
    if source_of is None:
        return ""
    try:
        return f" (from {source_of('replay.' + key)})"
    except Exception:  # noqa: BLE001 - the source is a courtesy in the message, never a second error
        return ""


def _number(key: str, value: Any, source_of: SourceOf | None = None, range_key: str | None = None) -> float:
    lo, hi, unit = RANGES[range_key or key]
    rng = f"[{lo:g}, {hi:g}] {unit}"
    bad = isinstance(value, (bool, str, bytes))  # "30" or true is a mistake, not a number
    v = math.nan
    if not bad:
        try:
            v = float(value)
        except (TypeError, ValueError, OverflowError):
            bad = True
    # written so that NaN fails: "not (lo <= v <= hi)"
    if bad or not math.isfinite(v) or not (lo <= v <= hi):
        raise ConfigError(f"replay.{key} must be a finite number in {rng}, got {value!r}{_where(key, source_of)}",
                          key=f"replay.{key}")
    return v


def _point(key: str, value: Any, source_of: SourceOf | None = None) -> tuple[float, float, float]:
    lo, hi, unit = RANGES["workspace"]
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__") or len(value) != 3:
        raise ConfigError(f"replay.{key} must be 3 numbers (x, y, z) in [{lo:g}, {hi:g}] {unit}, got {value!r}"
                          f"{_where(key, source_of)}", key=f"replay.{key}")
    out = []
    for axis, v in zip("xyz", value):
        try:
            out.append(_number(key, v, None, "workspace"))
        except ConfigError:
            raise ConfigError(f"replay.{key} must be 3 finite numbers in [{lo:g}, {hi:g}] {unit}; its {axis} is "
                              f"{v!r}{_where(key, source_of)}", key=f"replay.{key}") from None
    return tuple(out)  # type: ignore[return-value]


@dataclass(frozen=True)
class SafetyLimits:
    """Peak contact force (N), TCP speed (m/s), path acceleration (m/s², checked before the
    replay on the planned path) and the workspace box (m, arm base frame). Validated when
    built (ConfigError, see the module docstring)."""

    max_force_n: float = 30.0
    max_speed_m_s: float = 0.5
    workspace_min: tuple[float, float, float] = (-1.0, -1.0, 0.0)
    workspace_max: tuple[float, float, float] = (1.0, 1.0, 1.4)
    max_accel_m_s2: float = 20.0

    def __post_init__(self) -> None:
        self._check(None)

    def _check(self, source_of: SourceOf | None) -> None:
        for key in ("max_force_n", "max_speed_m_s", "max_accel_m_s2"):
            object.__setattr__(self, key, _number(key, getattr(self, key), source_of))
        lo = _point("workspace_min", self.workspace_min, source_of)
        hi = _point("workspace_max", self.workspace_max, source_of)
        for axis, a, b in zip("xyz", lo, hi):
            if not a < b:
                raise ConfigError(f"replay.workspace_min must be below replay.workspace_max on every axis; on {axis} "
                                  f"it is {a:g} m against {b:g} m{_where('workspace_min', source_of)}",
                                  key="replay.workspace_min")
        object.__setattr__(self, "workspace_min", lo)
        object.__setattr__(self, "workspace_max", hi)

    @classmethod
    def from_config(cls, section: Mapping[str, Any], source_of: SourceOf | None = None) -> "SafetyLimits":
        """From the ``[replay]`` table; missing keys keep the defaults. ``source_of`` (e.g.
        ``Config.source_of``) names where a refused value came from."""
        d = cls.__dataclass_fields__
        kw = {f: section.get(f, d[f].default) for f in
              ("max_force_n", "max_speed_m_s", "workspace_min", "workspace_max", "max_accel_m_s2")}
        obj = object.__new__(cls)
        for k, v in kw.items():
            object.__setattr__(obj, k, v)
        obj._check(source_of)
        return obj


@dataclass(frozen=True)
class GripperSettings:
    """How programmed gripper actions are executed: part width (m), opening (m), finger
    speed (m/s), grasp force (N). Validated when built (ConfigError)."""

    grasp_width_m: float = 0.01
    open_width_m: float = 0.06
    speed_m_s: float = 0.1
    force_n: float = 20.0

    def __post_init__(self) -> None:
        self._check(None)

    def _check(self, source_of: SourceOf | None) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _number(f.name, getattr(self, f.name), source_of))
        if not self.open_width_m > self.grasp_width_m:
            raise ConfigError(f"replay.open_width_m ({self.open_width_m:g} m) must be wider than replay.grasp_width_m "
                              f"({self.grasp_width_m:g} m): an opening narrower than the part releases nothing"
                              f"{_where('open_width_m', source_of)}", key="replay.open_width_m")

    @classmethod
    def from_config(cls, section: Mapping[str, Any], source_of: SourceOf | None = None) -> "GripperSettings":
        d = cls.__dataclass_fields__
        obj = object.__new__(cls)
        for f in ("grasp_width_m", "open_width_m", "speed_m_s", "force_n"):
            object.__setattr__(obj, f, section.get(f, d[f].default))
        obj._check(source_of)
        return obj
