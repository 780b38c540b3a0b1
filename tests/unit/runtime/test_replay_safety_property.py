"""Property (issue 12, "Done when"): whatever floats the safety config holds (NaN, ±inf, 0,
negatives, huge), either loading the config (the file, the schema, then SafetyLimits and the
gains) refuses it with ConfigError naming a key that was drawn bad, or a sim replay against a
wall stops at the configured force limit (within 5 %).

Bounded in time: derandomized, few examples, and most draws carry one or two bad values (refused
at load, milliseconds); the few all-valid draws each run a ~1-3 s sim replay into the plate
(valid values come from narrower ranges in which the descent reaches the limit: force 15-40 N,
stiffness 3000-5000 N/m, replay speed 0.75-1)."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semgpbd.config import load_config
from semgpbd.control.modes import ControlGains
from semgpbd.errors import ConfigError, SafetyStop
from semgpbd.pbd.safety import GripperSettings, SafetyLimits

HOSTILE = [math.nan, math.inf, -math.inf, 0.0, -1.0, -1e-9, 1e9, 1e300, -1e300]

#: key -> a valid value's strategy (narrow: the descent reaches the limit)
VALID = {
    "replay.max_force_n": st.floats(15.0, 40.0),
    "replay.max_speed_m_s": st.floats(0.15, 2.0),
    "replay.max_accel_m_s2": st.floats(10.0, 200.0),
    "replay.speed": st.floats(0.75, 1.0),
    "replay.workspace_min": st.tuples(st.floats(-1.0, 0.4), st.floats(-1.0, 0.25), st.floats(-0.5, 0.05)),
    "replay.workspace_max": st.tuples(st.floats(0.5, 1.5), st.floats(0.35, 1.5), st.floats(0.3, 1.5)),
    "control.stiff": st.floats(3000.0, 5000.0).map(lambda k: (k, k, k, 100.0, 100.0, 100.0)),
}
#: key -> the declared range of one value (lo, hi, lo excluded): outside it a value is bad
RANGE = {
    "replay.max_force_n": (0.0, 200.0, True), "replay.max_speed_m_s": (0.0, 2.0, True),
    "replay.max_accel_m_s2": (0.1, 200.0, False), "replay.speed": (0.05, 4.0, False),
    "replay.workspace_min": (-3.0, 3.0, False), "replay.workspace_max": (-3.0, 3.0, False),
    "control.stiff": (0.0, 20000.0, False),
}
VECTOR = {"replay.workspace_min": 3, "replay.workspace_max": 3, "control.stiff": 6}


def _outside(key, v):
    lo, hi, lo_open = RANGE[key]
    return not (math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi)


def _hostile(key):
    lo, hi, _ = RANGE[key]
    bad = st.one_of(st.sampled_from([v for v in HOSTILE if _outside(key, v)]),
                    st.floats(min_value=hi, exclude_min=True, allow_infinity=True),
                    st.floats(max_value=lo, exclude_max=not RANGE[key][2], allow_infinity=True))
    if key in VECTOR:   # one bad element in an otherwise valid vector
        return st.tuples(VALID[key], st.integers(0, VECTOR[key] - 1), bad).map(
            lambda t: tuple(t[2] if i == t[1] else v for i, v in enumerate(t[0])))
    return bad


@st.composite
def configs(draw, n_bad=(0, 2)):
    bad = draw(st.sets(st.sampled_from(sorted(VALID)), min_size=n_bad[0], max_size=n_bad[1]))
    return {k: draw(_hostile(k) if k in bad else VALID[k]) for k in VALID}, bad


def _toml(values: dict) -> str:
    def f(v):
        return "[" + ", ".join(f(x) for x in v) + "]" if isinstance(v, tuple) else repr(float(v))

    tables: dict[str, list[str]] = {}
    for dotted, v in values.items():
        table, key = dotted.split(".")
        tables.setdefault(table, []).append(f"{key} = {f(v)}")
    return "\n".join(f"[{t}]\n" + "\n".join(rows) for t, rows in tables.items()) + "\n"


def _load(values: dict):
    """The config as the CLI loads it (file + schema), then the replay's own values."""
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "lab.toml"
        path.write_text(_toml(values), encoding="utf-8")
        cfg = load_config(path)
    rp = cfg.section("replay")
    return (cfg, SafetyLimits.from_config(rp, source_of=cfg.source_of), GripperSettings.from_config(rp),
            ControlGains.from_config(cfg.section("control")))


def _check(wall, drawn):
    values, bad = drawn
    try:
        cfg, limits, _, gains = _load(values)
    except ConfigError as exc:
        assert bad, f"a valid config was refused: {exc}"
        assert exc.key in bad or any(k in str(exc) for k in bad), (exc.key, bad, str(exc))
        return "refused"
    assert not bad, f"bad values {({k: values[k] for k in bad})} were accepted"
    assert limits.max_force_n == pytest.approx(values["replay.max_force_n"])
    res, stop = wall.replay(limits, gains, speed=float(cfg.get("replay.speed")))
    assert isinstance(stop, SafetyStop) and "contact force" in res.stop_reason, res.stop_reason
    assert limits.max_force_n <= res.peak_force_n <= 1.05 * limits.max_force_n
    return "stopped"


_FAST = dict(deadline=None, derandomize=True, database=None,
             suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@settings(max_examples=60, **_FAST)
@given(drawn=configs(n_bad=(1, 2)))
def test_a_config_with_a_bad_safety_value_is_refused_at_load(wall, drawn):
    """At least one value outside its range (NaN, ±inf, 0, negative, huge): ConfigError naming
    it, never a replay (milliseconds per example)."""
    assert _check(wall, drawn) == "refused"


@settings(max_examples=3, **_FAST)
@given(drawn=configs(n_bad=(0, 0)))
def test_a_valid_safety_config_replayed_against_a_wall_stops_at_its_force_limit(wall, drawn):
    """All values valid: the sim replay into the plate stops within 5 % above the configured
    force limit (3 examples, a 1-3 s sim replay each)."""
    assert _check(wall, drawn) == "stopped"
