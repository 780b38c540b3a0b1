"""MCAP export through the Foxglove SDK (``foxglove-sdk``), with its well-known schemas
where one fits and JSON-schema channels for the rest. Topics, schemas and units:
docs/export.md.

Every message's log time (and the ``timestamp`` inside it) is the session time in ns: 0 is
the session start, so Foxglove shows time from the start; the wall-clock start is in the
MCAP metadata record ``semgpbd``. The writer uses its own SDK context, so nothing else
logged in the process (a live server) mixes in.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from semgpbd.export.output import missing_extra
from semgpbd.export.timeline import FB_OF_KIND, Timeline, event_text, to_ns

__all__ = ["write_mcap", "MCAP_TOPICS", "BASE_FRAME", "TCP_FRAME"]

BASE_FRAME, TCP_FRAME = "base", "tcp"

MCAP_TOPICS = ("/tf", "/tcp_pose", "/wrench", "/emg/raw", "/emg/rms", "/cc", "/hand_closure",
               "/robot/program_state", "/fsm/state", "/events", "/feedback")


def _num(unit: str, desc: str) -> dict[str, Any]:
    return {"type": "number", "description": f"{desc} [{unit}]" if unit else desc}


_TS = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}


def _obj(props: dict[str, Any], title: str) -> dict[str, Any]:
    """A JSON schema named ``semgpbd.Name`` (``title`` "semgpbd.Name (description)")."""
    name, _, desc = title.partition(" (")
    return {"title": name, "description": desc.rstrip(")"), "type": "object",
            "properties": {"timestamp": _TS, **props}}


def _ts(ns: int) -> dict[str, int]:
    return {"sec": int(ns // 1_000_000_000), "nsec": int(ns % 1_000_000_000)}


def write_mcap(tl: Timeline, out: Path) -> dict[str, int]:
    try:
        import foxglove
        from foxglove.channels import FrameTransformsChannel, LogChannel, PoseInFrameChannel
        from foxglove.messages import (FrameTransform, FrameTransforms, Log, LogLevel, Pose, PoseInFrame,
                                       Quaternion, Timestamp, Vector3)
    except ImportError as exc:
        raise missing_extra("foxglove-sdk", exc) from None

    ctx = foxglove.Context()
    counts = {t: 0 for t in MCAP_TOPICS}
    ch_names = tl.emg_channels
    vec = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
    arr = {"type": "array", "items": {"type": "number"}}

    def ts(ns: int) -> "Timestamp":
        return Timestamp(sec=int(ns // 1_000_000_000), nsec=int(ns % 1_000_000_000))

    writer = foxglove.open_mcap(str(out), allow_overwrite=True, context=ctx)
    try:
        tf = FrameTransformsChannel("/tf", context=ctx)
        pose = PoseInFrameChannel("/tcp_pose", context=ctx)
        log = LogChannel("/events", context=ctx)
        json_ch = {
            "/wrench": foxglove.Channel("/wrench", context=ctx, schema=_obj(
                {"frame_id": {"type": "string"}, "force": vec, "unit": {"type": "string"}},
                "semgpbd.Wrench (flange force, N; torque not journaled)")),
            "/emg/raw": foxglove.Channel("/emg/raw", context=ctx, metadata={"unit": "V", "channels": ",".join(ch_names)},
                                         schema=_obj({"channels": arr}, "semgpbd.EmgSample (raw, V, one sample of every channel)")),
            "/emg/rms": foxglove.Channel("/emg/rms", context=ctx, metadata={"unit": "V", "channels": ",".join(ch_names)},
                                         schema=_obj({"channels": arr}, "semgpbd.EmgSample (RMS envelope, V: notch, 20 Hz HP, 200 ms RMS)")),
            "/cc": foxglove.Channel("/cc", context=ctx, schema=_obj(
                {"cc": _num("", "co-contraction level CC"), "tau_cc": _num("", "CC threshold tau_CC"),
                 "above": {"type": "boolean"}}, "semgpbd.CoContraction")),
            "/hand_closure": foxglove.Channel("/hand_closure", context=ctx, schema=_obj(
                {"closure": _num("", "hand closure estimate")}, "semgpbd.HandClosure")),
            "/robot/program_state": foxglove.Channel("/robot/program_state", context=ctx, schema=_obj(
                {"mode": {"type": "string"}, "compliance": _num("", "programmed compliance, 0 stiff .. 1 compliant"),
                 "gripper_closed": {"type": "boolean"}, "cc": _num("", "CC-level recorded with the tick")},
                "semgpbd.ProgramState")),
            "/fsm/state": foxglove.Channel("/fsm/state", context=ctx, schema=_obj(
                {"state": {"type": "string"}}, "semgpbd.FsmState")),
            "/feedback": foxglove.Channel("/feedback", context=ctx, schema=_obj(
                {"op": {"type": "string"}, "pattern": {"type": "string"}, "intensity": {"type": "number"}},
                "semgpbd.Feedback (vibrotactile command)")),
        }
        # robot: transforms, pose, wrench, program state
        for i, ns in enumerate(to_ns(tl.robot_t).tolist()):
            p, q, f = tl.position[i], tl.orientation[i], tl.force[i]
            tr = Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2]))
            rot = Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))
            tf.log(FrameTransforms(transforms=[FrameTransform(timestamp=ts(ns), parent_frame_id=BASE_FRAME,
                                                              child_frame_id=TCP_FRAME, translation=tr,
                                                              rotation=rot)]), log_time=ns)
            pose.log(PoseInFrame(timestamp=ts(ns), frame_id=BASE_FRAME,
                                 pose=Pose(position=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                                           orientation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                                                  w=float(q[3])))),
                     log_time=ns)
            json_ch["/wrench"].log({"timestamp": _ts(ns), "frame_id": "flange", "unit": "N",
                                    "force": {"x": float(f[0]), "y": float(f[1]), "z": float(f[2])}}, log_time=ns)
            rc = float(tl.robot_cc[i])
            json_ch["/robot/program_state"].log({"timestamp": _ts(ns), "mode": tl.mode[i],
                                                 "compliance": float(tl.compliance[i]),
                                                 "gripper_closed": bool(tl.gripper_closed[i]),
                                                 "cc": rc if np.isfinite(rc) else None}, log_time=ns)
        counts["/tf"] = counts["/tcp_pose"] = counts["/wrench"] = counts["/robot/program_state"] = len(tl.robot_t)
        for topic, data in (("/emg/raw", tl.emg), ("/emg/rms", tl.emg_rms)):
            c = json_ch[topic]
            for ns, row in zip(to_ns(tl.emg_t).tolist(), data.tolist()):
                c.log({"timestamp": _ts(ns), "channels": row}, log_time=ns)
            counts[topic] = len(tl.emg_t)
        for ns, cc, cl in zip(to_ns(tl.est_t).tolist(), tl.cc.tolist(), tl.closure.tolist()):
            json_ch["/cc"].log({"timestamp": _ts(ns), "cc": cc, "tau_cc": tl.tau_cc, "above": bool(cc > tl.tau_cc)},
                               log_time=ns)
            json_ch["/hand_closure"].log({"timestamp": _ts(ns), "closure": cl}, log_time=ns)
        counts["/cc"] = counts["/hand_closure"] = len(tl.est_t)
        for ns, st in zip(to_ns(tl.fsm_t).tolist(), tl.fsm_state):
            json_ch["/fsm/state"].log({"timestamp": _ts(ns), "state": st}, log_time=ns)
        counts["/fsm/state"] = len(tl.fsm_t)
        for e in tl.events:
            ns = int(to_ns(max(0.0, e["t"])))
            level = LogLevel.Warning if e["kind"] in ("stream_fault", "samples_refused", "stamps_repaired") \
                else LogLevel.Info
            log.log(Log(timestamp=ts(ns), level=level, message=event_text(e),
                        name="semgpbd.fsm" if e["kind"] in FB_OF_KIND else "semgpbd.session"), log_time=ns)
        counts["/events"] = len(tl.events)
        for fb in tl.feedback:
            ns = int(to_ns(max(0.0, fb["t"])))
            json_ch["/feedback"].log({"timestamp": _ts(ns), "op": fb["op"], "pattern": fb["pattern"] or "",
                                      "intensity": float(fb["intensity"] or 0.0)}, log_time=ns)
        counts["/feedback"] = len(tl.feedback)
        writer.write_metadata("semgpbd", tl.metadata())
    finally:
        writer.close()
    return counts
