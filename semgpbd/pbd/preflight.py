"""Pre-flight: check a whole replay before anything moves (pure: no I/O, no devices).

The path a replay will command is known in advance: :class:`~semgpbd.pbd.replay_plan.ReplayPlan`
interpolates the program at the replay's ticks (the program's rate, replay time scaled by
``speed``, positions shifted by ``offset``). :func:`preflight` computes that path on the same
tick grid as :func:`semgpbd.runtime.replay.run_replay` (vectorised) and compares it with the
limits, returning the margins; :func:`check_replay` raises :class:`~semgpbd.errors.PreflightError`
naming the first sample at fault, its replay time, the value and the limit.

Checks (every comparison fails closed: a NaN value or limit is a violation):

* workspace: every set-point inside ``[workspace_min, workspace_max]``; the margin is the
  closest approach to each of the six faces (negative: outside).
* speed: the set-point speed over :data:`~semgpbd.pbd.safety.SPEED_WINDOW` ticks (as the
  run-time check measures the TCP), against ``max_speed_m_s``. A step of d metres in one
  sample shows as d / (5 ticks) at least: a 0.3 m step in 4 ms is 15 m/s.
* acceleration: the change of that windowed velocity over the next window,
  |v(k) − v(k − W)| / (W dt) (a second difference over 20 ms), against ``max_accel_m_s2``;
  the arm is at rest before the first and after the last set-point, so a program that
  starts or ends moving fast counts its start/stop. Speed scaling multiplies speeds by
  ``speed`` and accelerations by ``speed``².
* gains: (K, D) of every programmed compliance level (``stiffness_for``) finite, ≥ 0 and
  within :data:`MAX_STIFFNESS` / :data:`MAX_DAMPING` (KUKA Sunrise's and Franka's Cartesian
  impedance limits for K).
* gripper: when the program has gripper actions, the settings (validated when built, see
  :class:`~semgpbd.pbd.safety.GripperSettings`) within the device's own ``GripperLimits``
  when those are known.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Callable

import numpy as np

from semgpbd.errors import PreflightError
from semgpbd.pbd.program import Program
from semgpbd.pbd.replay_plan import ReplayPlan
from semgpbd.pbd.safety import SPEED_WINDOW, GripperSettings, SafetyLimits

__all__ = ["MAX_STIFFNESS", "MAX_DAMPING", "Margin", "PreflightReport", "planned_path", "preflight",
           "check_replay", "gripper_margins", "check_gripper"]

#: largest Cartesian stiffness a replay may command (N/m x3, N·m/rad x3): the KUKA Sunrise
#: and Franka Cartesian impedance limits
MAX_STIFFNESS = np.array([5000.0, 5000.0, 5000.0, 300.0, 300.0, 300.0])
#: largest Cartesian damping (N·s/m x3, N·m·s/rad x3): the config schema's bound
MAX_DAMPING = np.array([5000.0, 5000.0, 5000.0, 5000.0, 5000.0, 5000.0])

StiffnessFn = Callable[[float], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Margin:
    """One check: ``value`` compared with ``limit`` (``kind`` "max": value ≤ limit, "min":
    value ≥ limit), ``margin`` how far inside (negative or NaN: violated), at program
    ``sample`` / replay time ``t`` (s) where the value is worst; ``first_sample`` /
    ``first_t`` the earliest violation (None when none)."""

    check: str
    value: float
    limit: float
    unit: str
    kind: str
    sample: int | None = None
    t: float | None = None
    first_sample: int | None = None
    first_t: float | None = None
    first_value: float | None = None

    @property
    def margin(self) -> float:
        return float(self.limit - self.value) if self.kind == "max" else float(self.value - self.limit)

    @property
    def ok(self) -> bool:
        return bool(self.margin >= 0.0)  # NaN is not ok

    def message(self) -> str:
        """The violation: the first sample at fault, its value, the limit, and the worst."""
        rel = "above the limit" if self.kind == "max" else "below the limit"
        first = self.first_sample is not None
        s, t = (self.first_sample, self.first_t) if first else (self.sample, self.t)
        v = self.first_value if first and self.first_value is not None else self.value
        where = f" at sample {s} (replay t = {t:.3f} s)" if s is not None else ""
        worst = ""
        if first and self.sample is not None and self.sample != s:
            worst = f" (worst {self.value:.6g} {self.unit} at sample {self.sample}, replay t = {self.t:.3f} s)"
        return f"{self.check}: {v:.6g} {self.unit}{where} is {rel} {self.limit:.6g} {self.unit}{worst}"

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.update(margin=self.margin, ok=self.ok)
        return d


@dataclass
class PreflightReport:
    """The margins of every check (see the module docstring); ``ok`` when none is violated."""

    speed: float
    offset: tuple[float, float, float]
    duration_s: float
    ticks: int
    margins: list[Margin] = field(default_factory=list)

    @property
    def violations(self) -> list[Margin]:
        bad = [m for m in self.margins if not m.ok]
        # the earliest first (a check with no sample, e.g. a setting, before all)
        return sorted(bad, key=lambda m: -1 if m.first_sample is None else m.first_sample)

    @property
    def ok(self) -> bool:
        return not self.violations

    def error(self) -> PreflightError | None:
        """The refusal (the earliest violation, the others counted), or None."""
        bad = self.violations
        if not bad:
            return None
        m = bad[0]
        more = f" (and {len(bad) - 1} more: {'; '.join(b.check for b in bad[1:])})" if len(bad) > 1 else ""
        s, t = (m.first_sample, m.first_t) if m.first_sample is not None else (m.sample, m.t)
        v = m.first_value if m.first_value is not None else m.value
        return PreflightError(f"replay refused before moving: {m.message()}{more}", check=m.check, sample=s, t=t,
                              value=v, limit=m.limit)

    def text(self) -> str:
        """The margins as a table (``semgpbd replay P --check``)."""
        lines = [f"pre-flight at speed {self.speed:g}, offset {list(self.offset)} m: {self.ticks} ticks, "
                 f"{self.duration_s:.2f} s: {'OK' if self.ok else 'REFUSED'}",
                 f"  {'check':<34} {'value':>11} {'limit':>11} {'margin':>11}  unit      where (worst)"]
        for m in self.margins:
            where = "" if m.sample is None else f"sample {m.sample}, t = {m.t:.3f} s"
            flag = "" if m.ok else "   <-- VIOLATED"
            lines.append(f"  {m.check:<34} {m.value:>11.5g} {m.limit:>11.5g} {m.margin:>11.5g}  {m.unit:<9} "
                         f"{where}{flag}")
        for msg in (m.message() for m in self.violations):
            lines.append(f"  refused: {msg}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "speed": self.speed, "offset_m": list(self.offset), "duration_s": self.duration_s,
                "ticks": self.ticks, "margins": [m.to_dict() for m in self.margins],
                "violations": [m.message() for m in self.violations]}


def planned_path(program: Program, *, speed: float = 1.0, offset=(0.0, 0.0, 0.0)):
    """The set-points a replay commands: (replay times [n] s, positions [n, 3] m, program
    sample index [n] each tick moves towards), on the replay's tick grid."""
    plan = ReplayPlan(program, speed=speed, offset=offset)  # validates speed and offset
    dt = 1.0 / program.rate_hz
    n = int(np.ceil(plan.duration / dt)) + 1
    t = np.arange(n) * dt
    rel = program.t - program.t[0]
    tp = np.clip(t * plan.speed, 0.0, float(rel[-1]))
    pos = np.column_stack([np.interp(tp, rel, plan.positions[:, j]) for j in range(3)])
    sample = np.minimum(np.searchsorted(rel, tp - 1e-9), len(rel) - 1)
    return t, pos, sample


def _first(bad: np.ndarray) -> int | None:
    idx = np.flatnonzero(bad)
    return int(idx[0]) if idx.size else None


def preflight(program: Program, *, speed: float = 1.0, offset=(0.0, 0.0, 0.0),
              limits: SafetyLimits = SafetyLimits(), stiffness_for: StiffnessFn | None = None,
              gripper: GripperSettings | None = None, gripper_limits=None) -> PreflightReport:
    """Every margin of a replay of ``program`` at ``speed`` with ``offset`` (see the module
    docstring). Raises ValueError for a bad ``speed``/``offset`` (as the replay would)."""
    t, pos, sample = planned_path(program, speed=speed, offset=offset)
    dt = 1.0 / program.rate_hz
    n = len(t)
    rep = PreflightReport(speed=float(speed), offset=tuple(float(v) for v in np.asarray(offset, float)),
                          duration_s=float(t[-1]), ticks=n)

    def at(k: int | None):
        return (None, None) if k is None else (int(sample[k]), float(t[k]))

    # workspace: closest approach to each face (value compared with the bound)
    lo, hi = np.asarray(limits.workspace_min, float), np.asarray(limits.workspace_max, float)
    for j, axis in enumerate("xyz"):
        col = pos[:, j]
        k = int(np.argmin(col))
        s, tt = at(k)
        kf = _first(~(col >= lo[j]))
        fs, ft = at(kf)
        rep.margins.append(Margin(f"workspace {axis}_min", float(col[k]), float(lo[j]), "m", "min", s, tt, fs, ft,
                                  None if kf is None else float(col[kf])))
        k = int(np.argmax(col))
        s, tt = at(k)
        kf = _first(~(col <= hi[j]))
        fs, ft = at(kf)
        rep.margins.append(Margin(f"workspace {axis}_max", float(col[k]), float(hi[j]), "m", "max", s, tt, fs, ft,
                                  None if kf is None else float(col[kf])))

    # speed over SPEED_WINDOW ticks, the run-time check's window; the arm rests on the first
    # set-point before the replay (the approach settles there) and on the last one after it
    W = SPEED_WINDOW
    padded = np.vstack([np.repeat(pos[:1], W, axis=0), pos, np.repeat(pos[-1:], 2 * W, axis=0)])
    v = (padded[W:] - padded[:-W]) / (W * dt)                  # v[i]: window ending at padded[i + W]
    sp = np.linalg.norm(v, axis=1)
    # tick k of the path is padded[k + W], its window's velocity v[k]; ticks past the end: the stop
    k_of = np.minimum(np.arange(len(v)), n - 1)
    peak = int(np.nanargmax(sp)) if np.isfinite(sp).any() else 0
    s, tt = at(int(k_of[peak]))
    bad = _first(~(sp <= limits.max_speed_m_s))
    fs, ft = at(None if bad is None else int(k_of[bad]))
    rep.margins.append(Margin("TCP speed", float(sp[peak]), limits.max_speed_m_s, "m/s", "max", s, tt, fs, ft,
                              None if bad is None else float(sp[bad])))

    acc = np.linalg.norm(v[W:] - v[:-W], axis=1) / (W * dt)    # acc[i]: windows ending at v[i + W]
    ka = np.minimum(np.arange(len(acc)) + W, n - 1)
    peak = int(np.nanargmax(acc)) if np.isfinite(acc).any() else 0
    s, tt = at(int(ka[peak]))
    bad = _first(~(acc <= limits.max_accel_m_s2))
    fs, ft = at(None if bad is None else int(ka[bad]))
    rep.margins.append(Margin("acceleration", float(acc[peak]), limits.max_accel_m_s2, "m/s²", "max", s, tt, fs, ft,
                              None if bad is None else float(acc[bad])))

    # gains of every programmed compliance level
    if stiffness_for is not None:
        levels = np.unique(program.compliance)
        ks, ds = [], []
        for c in levels:
            k, d = stiffness_for(float(c))
            ks.append(np.asarray(k, float).reshape(6))
            ds.append(np.asarray(d, float).reshape(6))
        K, D = np.array(ks), np.array(ds)
        for name, arr, cap, units in (("stiffness", K, MAX_STIFFNESS, ("N/m", "N·m/rad")),
                                      ("damping", D, MAX_DAMPING, ("N·s/m", "N·m·s/rad"))):
            for part, sl, unit in (("translation", slice(0, 3), units[0]), ("rotation", slice(3, 6), units[1])):
                a = arr[:, sl]
                cap_v = float(cap[sl].min())
                for kind, val, lim in (("max", float(np.max(a)), cap_v), ("min", float(np.min(a)), 0.0)):
                    rows = ~(a <= lim).all(axis=1) if kind == "max" else ~(a >= lim).all(axis=1)  # NaN fails
                    fs = ft = fv = None
                    if rows.any():
                        r = int(np.argmax(rows))
                        fs = int(np.argmax(program.compliance == levels[r]))
                        ft = float(t[int(np.argmax(sample >= fs))])
                        fv = float(np.max(a[r]) if kind == "max" else np.min(a[r]))
                    label = f"{name} ({part})" if kind == "max" else f"{name} ({part}, lowest)"
                    rep.margins.append(Margin(label, val, lim, unit, kind, None, None, fs, ft, fv))

    # gripper settings against the device's own limits
    actions = program.gripper_actions()
    if gripper is not None and actions and gripper_limits is not None:
        rep.margins.extend(gripper_margins(gripper, gripper_limits))
    return rep


def gripper_margins(gripper: GripperSettings, gripper_limits) -> list[Margin]:
    """The gripper settings against a device's own ``GripperLimits`` (widths, speed range,
    force)."""
    gl = gripper_limits
    return [Margin(name, float(val), float(lim), unit, kind) for name, val, lim, unit, kind in (
        ("gripper grasp width", gripper.grasp_width_m, gl.max_width, "m", "max"),
        ("gripper open width", gripper.open_width_m, gl.max_width, "m", "max"),
        ("gripper speed", gripper.speed_m_s, gl.max_speed, "m/s", "max"),
        ("gripper speed", gripper.speed_m_s, getattr(gl, "min_speed", 0.0), "m/s", "min"),
        ("gripper force", gripper.force_n, gl.max_force, "N", "max"))]


def check_gripper(gripper: GripperSettings, gripper_limits, *, what: str = "replay") -> None:
    """Raise :class:`PreflightError` when the settings break the device's limits (nothing
    to check when its limits are unknown). For the gripper moves a replay (or a teach,
    ``what``) makes whether or not the program has gripper actions (the opening at its start)."""
    if gripper_limits is None:
        return
    rep = PreflightReport(speed=1.0, offset=(0.0, 0.0, 0.0), duration_s=0.0, ticks=0,
                          margins=gripper_margins(gripper, gripper_limits))
    bad = rep.violations
    if bad:
        m = bad[0]
        more = f" (and {len(bad) - 1} more: {'; '.join(b.check for b in bad[1:])})" if len(bad) > 1 else ""
        raise PreflightError(f"{what} refused before moving: {m.message()}{more} (the [replay] gripper settings)",
                             check=m.check, value=m.value, limit=m.limit)


def check_replay(program: Program, **kw) -> PreflightReport:
    """:func:`preflight`, raising :class:`PreflightError` for the earliest violation (the
    message counts the others); returns the report when every check passes."""
    rep = preflight(program, **kw)
    exc = rep.error()
    if exc is not None:
        raise exc
    return rep
