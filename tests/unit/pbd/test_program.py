"""Programs: recorder, validation, file round trip, refusal of bad files, atomic writes."""

import json
import os

import numpy as np
import pytest

from semgpbd.errors import ProgramFormatError
from semgpbd.pbd.program import Program, Recorder
from semgpbd.pbd.replay_plan import ReplayPlan
from semgpbd.storage.program_file import export_csv, load_program, save_program


def test_recorder_builds_a_consistent_program(program):
    assert len(program) == 500 and program.q.shape == (500, 7)
    assert program.duration == pytest.approx(499 / 250)
    acts = program.gripper_actions()
    assert [(a.action, round(a.t, 3)) for a in acts] == [("close", 0.4), ("open", 1.6)]
    assert program.mode_names()[0] == "kinesthetic" and program.mode_names()[-1] == "teleoperated"


def test_recorder_refuses_time_going_back():
    rec = Recorder()
    rec.add(0.0, (0, 0, 0), (0, 0, 0, 1), mode="kinesthetic", compliance=0, gripper_closed=False, cc=0)
    with pytest.raises(ValueError, match="increasing"):
        rec.add(0.0, (0, 0, 0), (0, 0, 0, 1), mode="kinesthetic", compliance=0, gripper_closed=False, cc=0)
    with pytest.raises(ValueError, match="mode"):
        rec.add(1.0, (0, 0, 0), (0, 0, 0, 1), mode="flying", compliance=0, gripper_closed=False, cc=0)


def test_round_trip(tmp_path, program):
    p = save_program(program, tmp_path / "p.json")
    back = load_program(p)
    for name in ("t", "position", "orientation", "mode", "compliance", "gripper_closed", "cc", "q"):
        np.testing.assert_array_equal(getattr(back, name), getattr(program, name))
    assert back.events == program.events and back.metadata == {"robot": "test"}


def _write(tmp_path, doc):
    p = tmp_path / "p.json"
    p.write_text(json.dumps(doc))
    return p


def _doc(tmp_path, program):
    return json.loads(save_program(program, tmp_path / "orig.json").read_text())


def test_truncated_file_refused(tmp_path, program):
    p = save_program(program, tmp_path / "p.json")
    text = p.read_text()
    p.write_text(text[: int(len(text) * 0.7)])
    with pytest.raises(ProgramFormatError, match="not valid JSON"):
        load_program(p)


def test_wrong_schema_version_refused(tmp_path, program):
    doc = _doc(tmp_path, program)
    doc["version"] = 7
    with pytest.raises(ProgramFormatError, match="version") as ei:
        load_program(_write(tmp_path, doc))
    assert ei.value.field == "version"


def test_nan_pose_refused_naming_field_and_sample(tmp_path, program):
    p = save_program(program, tmp_path / "p.json")
    doc = json.loads(p.read_text())
    doc["samples"]["position"][42][1] = "NaN-placeholder"
    text = json.dumps(doc).replace('"NaN-placeholder"', "NaN")
    p.write_text(text)
    with pytest.raises(ProgramFormatError, match="NaN"):
        load_program(p)
    # and a NaN built in memory names the field and the sample
    pos = program.position.copy()
    pos[42, 1] = np.nan
    with pytest.raises(ProgramFormatError, match="sample 42") as ei:
        Program(**{**program.__dict__, "position": pos})
    assert ei.value.field == "position"


@pytest.mark.parametrize("field,edit", [
    ("samples.position", lambda s: s.__setitem__("position", s["position"][:-1])),
    ("samples.orientation", lambda s: s["orientation"].__setitem__(3, [0, 0, 0, 2.0])),
    ("samples.mode", lambda s: s["mode"].__setitem__(0, "flying")),
    ("samples.t", lambda s: s["t"].__setitem__(5, 0.0)),
    ("samples.compliance", lambda s: s["compliance"].__setitem__(0, 3.0)),
    ("samples.gripper_closed", lambda s: s["gripper_closed"].__setitem__(0, 1)),
    ("samples.cc", lambda s: s.pop("cc")),
])
def test_bad_sample_fields_named(tmp_path, program, field, edit):
    doc = _doc(tmp_path, program)
    edit(doc["samples"])
    p = _write(tmp_path, doc)
    with pytest.raises(ProgramFormatError) as ei:
        load_program(p)
    assert ei.value.field == field and field in str(ei.value) and str(p) in str(ei.value)


def test_interrupted_write_leaves_previous_file(tmp_path, program, monkeypatch, make):
    p = save_program(program, tmp_path / "p.json")
    before = p.read_bytes()

    def crash(*a, **k):
        raise KeyboardInterrupt  # killed between writing the temp file and the rename

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(KeyboardInterrupt):
        save_program(make(n=100), p)
    assert p.read_bytes() == before
    assert sorted(f.name for f in tmp_path.iterdir()) == ["p.json"]
    assert len(load_program(p)) == 500


def test_csv_export(tmp_path, program):
    path = export_csv(program, tmp_path / "p.csv")
    rows = path.read_text().splitlines()
    assert rows[0].startswith("t,x,y,z,qx,qy,qz,qw,mode,compliance,gripper_closed,cc,q0")
    assert len(rows) == 501
    assert rows[-1].split(",")[8] == "teleoperated"


def test_plan_interpolates_and_holds_binary_values(program):
    plan = ReplayPlan(program)
    sp = plan.at(0.5 + 0.002)  # half-way between samples 125 and 126
    np.testing.assert_allclose(sp.position, (program.position[125] + program.position[126]) / 2)
    assert np.linalg.norm(sp.orientation) == pytest.approx(1.0)
    assert plan.at(program.t[249]).compliance == 0.0 and plan.at(program.t[250]).compliance == 1.0
    assert plan.at(program.t[250] - 1e-4).compliance == 0.0  # a switch happens at its sample
    assert plan.at(-1.0).t == -1.0 and np.allclose(plan.at(-1.0).position, program.position[0])
    np.testing.assert_allclose(plan.at(99.0).position, program.position[-1])


def test_plan_speed_and_offset(program):
    plan = ReplayPlan(program, speed=0.5, offset=(0.0, 0.005, 0.0))
    assert plan.duration == pytest.approx(2 * program.duration)
    np.testing.assert_allclose(plan.at(2 * program.t[100]).position,
                               program.position[100] + [0, 0.005, 0], atol=1e-12)
    assert [round(a.t, 3) for a in plan.gripper_actions()] == [0.8, 3.2]
    with pytest.raises(ValueError):
        ReplayPlan(program, speed=0.0)
    with pytest.raises(ValueError):
        ReplayPlan(program, offset=(np.nan, 0, 0))


def test_plan_continuous_compliance_is_interpolated(make):
    p = make(kind="continuous")
    plan = ReplayPlan(p)
    assert plan.at(p.t[10] + 0.002).compliance == pytest.approx((p.compliance[10] + p.compliance[11]) / 2)


def test_with_compliance_ablation(program):
    low = program.with_compliance(0.0)
    assert low.compliance.max() == 0.0 and np.array_equal(low.position, program.position)
