"""Robot simulation benchmark: simulated seconds per wall second of the pybullet arms running
the impedance law at 1 kHz (target ≥ 8×), in replay mode tracking a moving set-point
commanded at the session rate (250 Hz), in the default world with the wiring test-bed."""

from __future__ import annotations

import math
import time

import numpy as np

__all__ = ["bench_robot"]

_SESSION_DT = 0.004   # s: commands at 250 Hz, like the recorder/replay loop
_SIM_S = 2.0          # s of simulated time per run


def _run_arm(cls, seed: int) -> tuple[float, float]:
    from semgpbd.clock import SimClock
    from semgpbd.control.modes import gains_for
    from semgpbd.drivers.arm import Pose

    clock = SimClock()
    # a circle of 5 cm radius at 10 cm/s, phase chosen by the seed, over the test-bed
    phase = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi)
    with cls(world=f"bench-{cls.backend}-{seed}", clock=clock) as arm:
        arm.set_mode("replay")
        k, d = gains_for("replay", "low")
        s0 = arm.state()
        centre, orn = s0.tcp.position.copy(), s0.tcp.orientation
        r, w = 0.05, 0.1 / 0.05
        start = centre + r * np.array([math.cos(phase), math.sin(phase), 0.0])
        for _ in range(100):  # glide onto the circle before timing
            arm.command(Pose(centre + (start - centre) * min(1.0, _ / 80), orn), k, d)
            clock.advance(_SESSION_DT)
        errs = []
        n = int(_SIM_S / _SESSION_DT)
        t0 = time.perf_counter()
        for i in range(n):
            a = phase + w * i * _SESSION_DT
            target = centre + r * np.array([math.cos(a), math.sin(a), 0.0])
            arm.command(Pose(target, orn), k, d)
            clock.advance(_SESSION_DT)
            errs.append(float(np.linalg.norm(arm.state().tcp.position - target)))
        wall = time.perf_counter() - t0
    return _SIM_S / wall, float(np.median(errs)) * 1e3


def bench_robot(*, seed: int = 0, progress=None) -> dict[str, float]:
    """``sim_realtime_factor`` (iiwa) and ``sim_realtime_factor_panda``: simulated s per wall s
    (best of 5 runs, the least disturbed by machine load), and the median tracking error (mm)
    of the 10 cm/s circle with the stiff replay gains."""
    from semgpbd_sim.arm import SimIiwa, SimPanda

    say = progress or (lambda _m: None)
    out: dict[str, float] = {}
    for key, cls in (("", SimIiwa), ("_panda", SimPanda)):
        say(f"timing {cls.backend}: impedance law at 1 kHz, replay tracking a circle, {_SIM_S:g} s x5")
        runs = [_run_arm(cls, seed + i) for i in range(5)]
        out[f"sim_realtime_factor{key}"] = max(rt for rt, _ in runs)
        out[f"sim_tracking_error_mm{key}"] = float(np.median([e for _, e in runs]))
    return out
