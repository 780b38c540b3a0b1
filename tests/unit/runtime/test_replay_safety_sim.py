"""Replay safety on the simulated rig: a replay pressing against a wall stops at the
configured force limit (issue 12, "tests that let regressions through"), and the replay
journal keeps the one peak the limit was checked against (item 11)."""

from __future__ import annotations

import json
import re

import pytest

from semgpbd.errors import SafetyStop
from semgpbd.runtime.replay import SafetyLimits

TOLERANCE = 0.05   # the stop comes within 5 % above the limit


@pytest.mark.parametrize("limit", [15.0, 40.0])
def test_a_replay_against_a_wall_stops_within_5_percent_of_the_force_limit(wall, limit):
    res, stop = wall.replay(SafetyLimits(max_force_n=limit, workspace_min=(-1.0, -1.0, 0.0)))
    assert isinstance(stop, SafetyStop), "the descent into the plate was not stopped"
    assert "contact force" in res.stop_reason
    assert limit <= res.peak_force_n <= limit * (1 + TOLERANCE)
    reported = float(re.search(r"contact force ([\d.]+) N", res.stop_reason).group(1))
    assert reported == pytest.approx(res.peak_force_n, abs=0.05)
    assert res.ticks > 100   # it got into the plate: not a refusal at the start


def test_the_same_descent_without_a_wall_in_reach_completes(wall):
    # the control for the test above: stopping it is the plate, not the path
    res, stop = wall.replay(SafetyLimits(), program=wall.program(z_end=0.13))
    assert stop is None and res.completed and res.peak_force_n < 2.0


@pytest.fixture
def wall_file(tmp_path, wall):
    from semgpbd.storage.program_file import save_program

    path = tmp_path / "wall.json"
    save_program(wall.program(), path)
    return path


def test_the_journal_keeps_the_peak_the_limit_was_checked_against(wall_file, capsys):
    from semgpbd.cli import main
    from semgpbd.storage.journal import JournalReader

    code = main(["replay", str(wall_file), "--json", "-q"])   # the default 30 N limit
    doc = json.loads(capsys.readouterr().out)
    assert code == 1 and "contact force" in doc["safety_stop"]
    peak = doc["replay"]["peak_force_n"]
    assert 30.0 <= peak <= 31.5
    assert doc["peak_force_n"] == peak                     # one peak, the limit's
    with JournalReader(doc["journal"]) as j:
        result = j.meta["result"]
    assert result["peak_force_n"] == peak                  # not overwritten by the scene's
    assert f"{peak:.1f} N" in result["safety_stop"]
    # the test-bed's own figure, under its own name
    assert result["scene_peak_force_n"] == doc["scene"]["peak_force_n"] > 0


def test_a_replay_that_completes_safely_but_misses_the_task_exits_1(tmp_path, wall, capsys):
    """On the simulated wiring test-bed, ``success`` (and the exit code) is the task's: a
    program that runs to its end without a stop but does not do the task (here a descent
    clear of the plate: nothing grasped, nothing inserted) exits 1 with ``completed`` true and
    no safety stop (README "Exit codes", docs/replay-safety.md)."""
    from semgpbd.cli import main
    from semgpbd.storage.program_file import save_program

    path = tmp_path / "partial.json"
    save_program(wall.program(z_end=0.13), path)
    code = main(["replay", str(path), "--json", "-q"])
    doc = json.loads(capsys.readouterr().out)
    assert doc["completed"] is True and doc["safety_stop"] is None
    assert doc["success"] is False and doc["scene"]["success"] is False
    assert code == 1
