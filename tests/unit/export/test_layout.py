"""The shipped Foxglove layout (docs/foxglove/semgpbd-layout.json) names only topics and
fields the MCAP export (and the live view) writes: every panel path resolves on a real
exported message, every panel in the mosaic is configured and every configured panel placed."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from semgpbd.export import export_journal

LAYOUT = Path(__file__).resolve().parents[3] / "docs" / "foxglove" / "semgpbd-layout.json"


def _leaves(node):
    if isinstance(node, str):
        yield node
    else:
        yield from _leaves(node["first"])
        yield from _leaves(node["second"])


def _paths(cfg: dict) -> list[str]:
    out = [p["value"] for p in cfg.get("paths", [])]
    if "topicToRender" in cfg:
        out.append(cfg["topicToRender"])
    out += list(cfg.get("topics", {}))
    return out


def _resolve(doc, field: str):
    for part in filter(None, field.split(".")):
        m = re.fullmatch(r"(\w+)(?:\[(\d+)\])?", part)
        doc = doc[m.group(1)]
        if m.group(2) is not None:
            doc = doc[int(m.group(2))]
    return doc


@pytest.fixture(scope="module")
def first_messages(journals, tmp_path_factory):
    from mcap.reader import make_reader

    p = tmp_path_factory.mktemp("lay") / "t.mcap"
    export_journal(journals["teach"], "mcap", p)
    first: dict[str, tuple[str, bytes]] = {}
    with open(p, "rb") as fh:
        for schema, ch, msg in make_reader(fh).iter_messages():
            first.setdefault(ch.topic, (ch.message_encoding, msg.data, schema.name))
    return first


def test_the_layout_is_complete_and_its_paths_resolve(first_messages):
    layout = json.loads(LAYOUT.read_text())
    placed = set(_leaves(layout["layout"]))
    assert placed == set(layout["configById"]), "a panel is configured but not placed, or placed unconfigured"
    kinds = {k.split("!")[0] for k in placed}
    assert {"3D", "Plot", "StateTransitions", "RosOut"} <= kinds      # 3D, plots, state, event log
    n = 0
    for panel, cfg in layout["configById"].items():
        for path in _paths(cfg):
            topic, _, field = path.partition(".")
            assert topic in first_messages, f"{panel}: {topic} is not exported"
            enc, data, schema = first_messages[topic]
            if field:
                assert enc == "json", f"{panel}: {path} plots a field of a protobuf topic"
                value = _resolve(json.loads(data), field)
                assert isinstance(value, (int, float, bool, str)), (panel, path, value)
            n += 1
    assert n >= 15
    assert first_messages["/events"][2] == "foxglove.Log" and first_messages["/tcp_pose"][2] == "foxglove.PoseInFrame"
