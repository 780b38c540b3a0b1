"""Reading back is the test (issue 16 item 4): every exported file is opened with a reader we
did not write — the ``mcap`` package's reader, rosbags' ``AnyReader`` (both storages),
``pyedflib`` for EDF+ (the writer is edfio), the csv module — and checked for names, counts
equal to the journal's, strictly increasing and aligned times, units and values."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from semgpbd.export import export_journal
from semgpbd.export.timeline import to_ns

from .conftest import CHUNK, EMG_HZ, EST_EVERY, LSB_V, ROBOT_HZ, SECONDS

N_EMG = int(SECONDS * EMG_HZ)
N_EST = N_EMG // EST_EVERY
N_ROBOT = int(SECONDS * ROBOT_HZ)
EMG_NS = np.arange(N_EMG) * (1_000_000_000 // EMG_HZ)
ROBOT_NS = np.arange(N_ROBOT) * (1_000_000_000 // ROBOT_HZ)
EST_NS = EMG_NS[::EST_EVERY]


@pytest.fixture(scope="module")
def out(journals, tmp_path_factory):
    d = tmp_path_factory.mktemp("out")
    res = {}
    for fmt in ("mcap", "edf", "csv"):
        res[fmt] = export_journal(journals["teach"], fmt, d / f"teach.{fmt}")
    for st in ("sqlite3", "mcap"):
        res[f"rosbag2-{st}"] = export_journal(journals["teach"], "rosbag2", d / f"teach.{st}.rosbag2",
                                              rosbag_storage=st)
        res[f"replay-rosbag2-{st}"] = export_journal(journals["replay"], "rosbag2", d / f"replay.{st}.rosbag2",
                                                     rosbag_storage=st)
    res["replay-mcap"] = export_journal(journals["replay"], "mcap", d / "replay.mcap")
    return res


def _strictly_increasing(ns):
    ns = np.asarray(ns)
    assert ns.size and np.all(np.diff(ns) > 0)


# -- MCAP ---------------------------------------------------------------------------------
def _mcap(path):
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        r = make_reader(fh)
        summary = r.get_summary()
        msgs: dict[str, list] = {}
        for schema, channel, message in r.iter_messages(log_time_order=False):
            msgs.setdefault(channel.topic, []).append((message.log_time, schema, channel, message.data))
        meta = {m.name: m.metadata for m in r.iter_metadata()}
    return summary, msgs, meta


def test_mcap_topics_schemas_counts_and_times(out, journals):
    summary, msgs, meta = _mcap(out["mcap"]["path"])
    topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert topics["/tf"] == "foxglove.FrameTransforms" and topics["/tcp_pose"] == "foxglove.PoseInFrame"
    assert topics["/events"] == "foxglove.Log"
    want = {"/tf": N_ROBOT, "/tcp_pose": N_ROBOT, "/wrench": N_ROBOT, "/robot/program_state": N_ROBOT,
            "/emg/raw": N_EMG, "/emg/rms": N_EMG, "/cc": N_EST, "/hand_closure": N_EST,
            "/fsm/state": 4, "/events": 4, "/feedback": 3}
    assert {t: len(m) for t, m in msgs.items()} == want
    for t, m in msgs.items():
        _strictly_increasing([x[0] for x in m]) if len(m) > 1 else None
    # one clock: every stream starts at the session start (0) and its stamps are the journal's
    np.testing.assert_array_equal([x[0] for x in msgs["/emg/raw"]], EMG_NS)
    np.testing.assert_array_equal([x[0] for x in msgs["/tf"]], ROBOT_NS)
    np.testing.assert_array_equal([x[0] for x in msgs["/cc"]], EST_NS)
    assert meta["semgpbd"]["wall_clock_start_utc"] == "2026-12-21T18:41:02+00:00"
    assert meta["semgpbd"]["time_origin"] == "session start = 0 s"


def test_mcap_values_round_trip(out, journals):
    truth = journals["truth"]
    _, msgs, _ = _mcap(out["mcap"]["path"])
    raw = np.array([json.loads(d)["channels"] for *_, d in msgs["/emg/raw"]])
    np.testing.assert_array_equal(raw.astype(np.float32), truth["emg"])      # exact
    first = json.loads(msgs["/emg/raw"][5][3])
    assert first["timestamp"] == {"sec": 0, "nsec": 5_000_000}
    cc = [json.loads(d) for *_, d in msgs["/cc"]]
    np.testing.assert_allclose([c["cc"] for c in cc], truth["cc"], rtol=0, atol=1e-12)
    assert {c["tau_cc"] for c in cc} == {0.5}
    assert all(c["above"] == (c["cc"] > 0.5) for c in cc)
    rms = np.array([json.loads(d)["channels"] for *_, d in msgs["/emg/rms"]])
    assert rms.shape == (N_EMG, 8) and np.all(rms >= 0) and rms[-1].max() > 0
    states = [json.loads(d)["state"] for *_, d in msgs["/fsm/state"]]
    assert states == ["pbd", "programming_request", "programming_mode", "pbd"]
    prog = [json.loads(d) for *_, d in msgs["/robot/program_state"]]
    assert prog[0]["gripper_closed"] is False and prog[-1]["gripper_closed"] is True
    assert prog[-1]["compliance"] == 1.0
    w = json.loads(msgs["/wrench"][0][3])
    assert w["unit"] == "N" and w["force"] == {"x": 0.5, "y": -1.0, "z": 2.0}
    # the Log messages carry the FB# of each programming event (protobuf text is in the bytes)
    logs = b"".join(d for *_, d in msgs["/events"])
    for fb in (b"FB#1 request", b"FB#2 mode", b"FB#3 gripper"):
        assert fb in logs


def test_mcap_of_a_replay_has_the_robot_streams(out):
    summary, msgs, _ = _mcap(out["replay-mcap"]["path"])
    assert {t: len(m) for t, m in msgs.items()} == {"/tf": N_ROBOT, "/tcp_pose": N_ROBOT, "/wrench": N_ROBOT,
                                                    "/robot/program_state": N_ROBOT}


# -- rosbag2 --------------------------------------------------------------------------------
def _bag(path):
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(path)]) as r:
        types = {c.topic: c.msgtype for c in r.connections}
        counts = {c.topic: c.msgcount for c in r.connections}
        msgs: dict[str, list] = {}
        for c, t, raw in r.messages():
            msgs.setdefault(c.topic, []).append((t, r.deserialize(raw, c.msgtype)))
    return types, counts, msgs


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_rosbag2_types_counts_times_values(out, journals, storage):
    truth = journals["truth"]
    types, counts, msgs = _bag(out[f"rosbag2-{storage}"]["path"])
    assert types["/tf"] == "tf2_msgs/msg/TFMessage" and types["/tcp_pose"] == "geometry_msgs/msg/PoseStamped"
    assert types["/wrench"] == "geometry_msgs/msg/WrenchStamped"
    assert types["/emg/raw"] == "std_msgs/msg/Float32MultiArray" and types["/cc"] == "std_msgs/msg/Float64"
    assert counts["/emg/raw"] == counts["/emg/rms"] == N_EMG
    assert counts["/cc"] == counts["/tau_cc"] == counts["/hand_closure"] == N_EST
    assert counts["/tf"] == counts["/tcp_pose"] == counts["/wrench"] == counts["/gripper_closed"] == N_ROBOT
    assert counts["/events"] == 4 and counts["/fsm_state"] == 4 and counts["/feedback"] == 3
    for topic, m in msgs.items():
        assert len(m) == counts[topic]
        if len(m) > 1:
            _strictly_increasing([t for t, _ in m])
    np.testing.assert_array_equal([t for t, _ in msgs["/emg/raw"]], EMG_NS)
    np.testing.assert_array_equal([t for t, _ in msgs["/tcp_pose"]], ROBOT_NS)
    # header stamps equal the bag times
    for t, m in msgs["/tcp_pose"][:50]:
        assert m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == t
        assert m.header.frame_id == "base"
    emg = np.array([m.data for _, m in msgs["/emg/raw"]])
    np.testing.assert_array_equal(emg, truth["emg"])                           # exact, float32
    dim = msgs["/emg/raw"][0][1].layout.dim[0]
    assert dim.label == "channel" and dim.size == 8
    np.testing.assert_array_equal([m.data for _, m in msgs["/cc"]], truth["cc"])
    assert {m.data for _, m in msgs["/tau_cc"]} == {0.5}
    tf = msgs["/tf"][-1][1].transforms[0]
    assert tf.child_frame_id == "tcp" and tf.header.frame_id == "base"
    assert tf.transform.translation.x == pytest.approx(0.4 + 0.01 * (N_ROBOT - 1) / ROBOT_HZ, abs=1e-12)
    wr = msgs["/wrench"][0][1].wrench
    assert (wr.force.x, wr.force.y, wr.force.z) == (0.5, -1.0, 2.0) and np.isnan(wr.torque.x)
    ev = [m.data for _, m in msgs["/events"]]
    assert ev[0].startswith("phase") and ev[1].startswith("FB#1 request") and ev[3].startswith("FB#3 gripper")


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_rosbag2_of_a_replay(out, storage):
    types, counts, _ = _bag(out[f"replay-rosbag2-{storage}"]["path"])
    assert counts["/tcp_pose"] == N_ROBOT and "/emg/raw" not in counts
    assert {m for t, m in types.items() if t == "/mode"} == {"std_msgs/msg/String"}


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_rosbag2_metadata_has_the_wall_clock_start(out, storage):
    from ruamel.yaml import YAML   # what rosbags itself parses metadata.yaml with

    doc = YAML(typ="safe").load((Path(out[f"rosbag2-{storage}"]["path"]) / "metadata.yaml").read_text())
    info = doc["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == storage
    assert info["custom_data"]["semgpbd.wall_clock_start_utc"] == "2026-12-21T18:41:02+00:00"
    assert info["starting_time"]["nanoseconds_since_epoch"] == 0     # session start = 0


# -- EDF+ --------------------------------------------------------------------------------------
def test_edf_labels_units_counts_and_lossless_emg(out, journals):
    import pyedflib

    truth = journals["truth"]
    f = pyedflib.EdfReader(out["edf"]["path"])
    try:
        labels = f.getSignalLabels()
        assert labels[:8] == [f"EMG emg{i}" for i in range(8)]
        assert labels[8:16] == [f"RMS emg{i}" for i in range(8)] and labels[16:] == ["CC", "Hand closure"]
        for i in range(16):
            assert f.getPhysicalDimension(i) == "uV"
            assert f.getSampleFrequency(i) == EMG_HZ and f.getNSamples()[i] == N_EMG
        assert f.getSampleFrequency(16) == EMG_HZ / EST_EVERY and f.getNSamples()[16] == N_EST
        for i in range(8):
            x = f.readSignal(i)
            # the stored integers are the ADC counts, and the values are the journal's to 2 ulps
            np.testing.assert_array_equal(f.readSignal(i, digital=True), truth["counts"][:, i])
            np.testing.assert_allclose((x * 1e-6).astype(np.float32), truth["emg"][:, i],
                                       rtol=2 * 2.0 ** -23, atol=0)
            assert f.getPhysicalMaximum(i) / f.getDigitalMaximum(i) == pytest.approx(LSB_V * 1e6, rel=1e-9)
        cc = f.readSignal(16)
        step = (f.getPhysicalMaximum(16) - f.getPhysicalMinimum(16)) / 65535
        np.testing.assert_allclose(cc, truth["cc"], rtol=0, atol=step)
        onsets, _, texts = f.readAnnotations()
        by_text = dict(zip(texts, onsets))
        for fb, t in (("FB#1 request", 0.8), ("FB#2 mode", 1.6), ("FB#3 gripper", 2.2)):
            (hit,) = [k for k in by_text if k.startswith(fb)]
            assert by_text[hit] == pytest.approx(t, abs=1e-6)
        start = f.getStartdatetime()
        assert (start.year, start.month, start.day, start.hour, start.minute, start.second) == \
            (2026, 12, 21, 18, 41, 2)
    finally:
        f.close()
    assert out["edf"]["streams"]["emg_lossless"] is True


def test_edf_of_a_replay_is_refused_with_the_reason(journals, tmp_path):
    from semgpbd.export import ExportError

    with pytest.raises(ExportError, match="holds no EMG"):
        export_journal(journals["replay"], "edf", tmp_path / "r.edf")
    assert list(tmp_path.iterdir()) == []


# -- CSV -------------------------------------------------------------------------------------
def test_csv_one_file_per_stream_reads_back(out, journals):
    truth = journals["truth"]
    d = Path(out["csv"]["path"])
    with open(d / "emg_raw.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t_s"] + [f"emg{i}_V" for i in range(8)] and len(rows) - 1 == N_EMG
    vals = np.array(rows[1:], dtype=float)
    np.testing.assert_array_equal(vals[:, 1:].astype(np.float32), truth["emg"])
    np.testing.assert_array_equal(to_ns(vals[:, 0]), EMG_NS)
    with open(d / "robot.csv", newline="") as fh:
        robot = list(csv.DictReader(fh))
    assert len(robot) == N_ROBOT and robot[-1]["gripper_closed"] == "1"
    with open(d / "cc.csv", newline="") as fh:
        cc = list(csv.DictReader(fh))
    np.testing.assert_array_equal([float(r["cc"]) for r in cc], truth["cc"])
    assert {r["tau_cc"] for r in cc} == {"0.5"}
    with open(d / "meta.csv", newline="") as fh:
        meta = dict(list(csv.reader(fh))[1:])
    assert meta["wall_clock_start_utc"] == "2026-12-21T18:41:02+00:00"


def test_streams_are_aligned_within_one_sample(out):
    """The first and last stamps of EMG, CC and the robot agree to one sample of the slower."""
    _, msgs, _ = _mcap(out["mcap"]["path"])
    firsts = {t: m[0][0] for t, m in msgs.items() if t in ("/emg/raw", "/cc", "/tf")}
    lasts = {t: m[-1][0] for t, m in msgs.items() if t in ("/emg/raw", "/cc", "/tf")}
    one = 1_000_000_000 // ROBOT_HZ
    assert max(firsts.values()) - min(firsts.values()) <= one
    assert max(lasts.values()) - min(lasts.values()) <= one
    assert CHUNK  # chunk layout used by the fixture


def test_mcap_foxglove_schemas_decode_with_the_protobuf_decoder(out, journals):
    """The well-known Foxglove messages decode from the descriptors stored in the file
    (mcap-protobuf-support): TCP transforms and poses equal the journal's, Logs carry FB#."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    from semgpbd.storage.journal import JournalReader

    with JournalReader(journals["teach"]) as r:
        rob = r.robot()
    tf, pose, logs = [], [], []
    with open(out["mcap"]["path"], "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, ch, msg, dec in reader.iter_decoded_messages(topics=["/tf", "/tcp_pose", "/events"]):
            {"/tf": tf, "/tcp_pose": pose, "/events": logs}[ch.topic].append((msg.log_time, dec))
    assert len(tf) == len(pose) == len(rob["t"])
    for k in (0, len(tf) // 2, len(tf) - 1):
        t_ns, m = tf[k]
        x = m.transforms[0]
        assert (x.parent_frame_id, x.child_frame_id) == ("base", "tcp")
        assert [x.translation.x, x.translation.y, x.translation.z] == rob["position"][k].tolist()
        assert [x.rotation.x, x.rotation.y, x.rotation.z, x.rotation.w] == rob["orientation"][k].tolist()
        assert x.timestamp.seconds * 1_000_000_000 + x.timestamp.nanos == t_ns == to_ns(rob["t"][k])
        assert pose[k][1].frame_id == "base" and pose[k][1].pose.position.x == rob["position"][k][0]
    msgs = [m.message for _, m in logs]
    assert [s.split(":")[0] for s in msgs if s.startswith("FB#")] == ["FB#1 request", "FB#2 mode", "FB#3 gripper"]


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_rosbag2_carries_its_message_definitions(out, storage):
    """`ros2 bag info`/play and Foxglove decode a bag from the definitions inside it."""
    bag = Path(out[f"rosbag2-{storage}"]["path"])
    if storage == "mcap":
        from mcap.reader import make_reader

        (f,) = bag.glob("*.mcap")
        with open(f, "rb") as fh:
            s = make_reader(fh).get_summary()
        defs = {sc.name: (sc.encoding, sc.data.decode()) for sc in s.schemas.values()}
    else:
        import sqlite3

        (f,) = bag.glob("*.db3")
        db = sqlite3.connect(f)
        try:
            defs = {t: (enc, text) for t, enc, text in
                    db.execute("SELECT topic_type, encoding, encoded_message_definition FROM message_definitions")}
        finally:
            db.close()
    assert set(defs) >= {"tf2_msgs/msg/TFMessage", "geometry_msgs/msg/WrenchStamped",
                         "std_msgs/msg/Float32MultiArray", "std_msgs/msg/Float64"}
    assert all(enc == "ros2msg" for enc, _ in defs.values())
    assert "MultiArrayLayout layout" in defs["std_msgs/msg/Float32MultiArray"][1]
    assert "float64 x" in defs["tf2_msgs/msg/TFMessage"][1]
