"""rig export --mcap (issue 15 item 2): a real run's log read back with mcap's
own reader — every schema, and per LCM channel the same number of messages
with the same timestamps as the LCM log."""
import base64
import json
import subprocess

import rig
from mcap.reader import make_reader

from rigcommon.config import REPO_ROOT
from rigtools.messages import decode, read_log

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")
LCM_TOPICS = {"CAMERA_LEFT", "CAMERA_RIGHT", "SIM_TRUTH", "ARM_STATUS", "CAN_TRAFFIC", "VISION_FEATURES",
              "ARM_COMMAND", "CONTROLLER_STATUS", "PROCESS_STATUS", "TARGET"}


def test_export_matches_the_lcm_log(recorded_run, tmp_path):
    out = tmp_path / "run.mcap"
    proc = subprocess.run([RIG, "export", str(recorded_run), "--mcap", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    events = {}
    for e in read_log(recorded_run / "rig.lcmlog.zst"):
        events.setdefault(e.channel, []).append(e)
    assert LCM_TOPICS <= set(events), set(events)
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {s.id: s for s in summary.schemas.values()}
        for s in schemas.values():                      # every schema is a JSON schema of its name
            assert s.encoding == "jsonschema"
            assert json.loads(s.data)["title"] == s.name
        names = {s.name for s in schemas.values()}
        assert {"foxglove.RawImage", "foxglove.ImageAnnotations", "rig.joint_status_t", "rig.joint_command_t",
                "rig.vision_features_t", "rig.controller_status_t", "rig.process_status_t", "rig.can_frame_t",
                "rig.sim_truth_t", "rig.target_t"} <= names
        props = {s.name: json.loads(s.data)["properties"] for s in schemas.values()}
        got = {}
        # in file order: the LCM log's receive stamps of one channel can repeat or step back
        # by a µs across the logger's threads, and mcap's default would sort them
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert channel.message_encoding == "json"
            body = json.loads(message.data)
            assert set(body) <= set(props[schema.name]), (schema.name, set(body) - set(props[schema.name]))
            got.setdefault(channel.topic, []).append((schema.name, message.log_time, body))
    for topic, evs in events.items():
        if topic == "LCM_SELF_TEST":
            continue
        assert [t for _, t, _ in got[topic]] == [e.timestamp * 1000 for e in evs], topic
    # cameras: RawImage, pixel for pixel
    name, _, img = got["CAMERA_LEFT"][0]
    first = rig.image_t.decode(events["CAMERA_LEFT"][0].data)
    assert name == "foxglove.RawImage" and img["encoding"] == "rgb8" and img["step"] == 960
    assert base64.b64decode(img["data"]) == first.data and img["frame_id"] == "left"
    assert img["timestamp"] == {"sec": first.utime // 10**6, "nsec": first.utime % 10**6 * 1000}
    # annotations: one per camera per VISION_FEATURES, the tracked LEDs at the tracker's pixels
    for cam, topic in enumerate(("CAMERA_LEFT/annotations", "CAMERA_RIGHT/annotations")):
        assert len(got[topic]) == len(events["VISION_FEATURES"])
        for (_, _, ann), e in zip(got[topic], events["VISION_FEATURES"]):
            f = decode(e.data)
            assert len(ann["circles"]) == int(f.ee_valid[cam]) + int(f.target_valid[cam])
            if f.ee_valid[cam]:
                c = ann["circles"][0]["position"]
                assert (c["x"], c["y"]) == (f.ee[2 * cam] + 0.5, f.ee[2 * cam + 1] + 0.5)
    assert any(a["circles"] for _, _, a in got["CAMERA_LEFT/annotations"])
    # the rest: the LCM fields, CAN frames included
    _, _, can = got["CAN_TRAFFIC"][0]
    frame = decode(events["CAN_TRAFFIC"][0].data)
    assert can["arbitration_id"] == list(frame.arbitration_id) and can["data"] == [list(d) for d in frame.data]
    status = [m for _, _, m in got["PROCESS_STATUS"] if m["name"] == "arm_bridge"][-1]
    assert status["counters"] == dict(zip(status["counter_name"], status["counter_value"]))
