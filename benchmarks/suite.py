"""All benchmarks ``semgpbd bench`` runs, merged into one JSON document."""

from __future__ import annotations

import os
import platform

from benchmarks.emg_bench import bench_emg
from benchmarks.hand_bench import bench_hand
from benchmarks.programming_bench import bench_programming
from benchmarks.robot_bench import bench_robot

__all__ = ["run_all"]


def run_all(*, quick: bool = False, seed: int = 0, progress=None) -> dict:
    out: dict = {"machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                             "platform": platform.platform()}}
    out.update(bench_emg(repeats=1000 if quick else 8000, seed=seed, progress=progress))
    out.update(bench_programming(seed=seed, progress=progress))
    out.update(bench_robot(seed=seed, progress=progress))
    out.update(bench_hand(seed=seed, progress=progress))
    return out
