"""rig export RUN_DIR|LOG --mcap OUT.mcap: a run's LCM log as an MCAP file that
Foxglove and PlotJuggler open.

Every LCM channel becomes the MCAP topic of the same name, one MCAP message per
LCM event, with the logger's receive time as log_time and the message's own
`utime` as publish_time (both in ns). Messages are JSON with JSON schemas:

* camera channels (`image_t`) as `foxglove.RawImage` (rgb8 / mono8, base64);
* `<camera channel>/annotations` (`foxglove.ImageAnnotations`, one per camera
  per VISION_FEATURES, stamped with that camera's source image time so that
  Foxglove overlays it on the right frame): the tracked end-effector LED
  (red circle) and target LED (green circle) with their labels;
* every other channel (joint status and commands, vision features, target,
  simulator truth, controller and process status, CAN frames) as
  `rig.<type>`, a schema generated from the .lcm definition: the LCM fields
  as they are (NaN and infinities as null, byte arrays as integer lists);
  process_status_t also carries its counters and metrics as objects (name →
  value) so that PlotJuggler plots them by name.

Events no rig type decodes stay on their topic as raw bytes (message encoding
`lcm`, no schema), so that counts per topic equal the log's; only liblcm's
own LCM_SELF_TEST (at start-up, not a rig message) is left out.
"""
from __future__ import annotations

import base64
import json
import math
import sys
import time
from pathlib import Path

from mcap.writer import CompressionType, Writer

import rig
from rigcommon.config import load_rig

from .logfile import resolve_log, sidecar
from ..messages import decode
from ..messages import read_log

SCHEMAS = Path(__file__).with_name("foxglove_schemas")
ENCODINGS = {rig.image_t.RGB8: ("rgb8", 3), rig.image_t.GRAY8: ("mono8", 1)}
JSON_TYPES = {"int8_t": "integer", "int16_t": "integer", "int32_t": "integer", "int64_t": "integer",
              "byte": "integer", "boolean": "boolean", "float": ["number", "null"], "double": ["number", "null"],
              "string": "string"}
EE_COLOUR = {"r": 1.0, "g": 0.2, "b": 0.2, "a": 1.0}
TARGET_COLOUR = {"r": 0.2, "g": 1.0, "b": 0.2, "a": 1.0}
CLEAR = {"r": 0.0, "g": 0.0, "b": 0.0, "a": 0.0}


def add_arguments(parser) -> None:
    parser.add_argument("run", help="run folder (runs/<time>) or a log (.lcmlog or .lcmlog.zst)")
    parser.add_argument("--mcap", required=True, metavar="OUT.mcap", help="MCAP file to write")
    parser.add_argument("--rig", help="rig of the log, for camera names (default: from the log)")


def lcm_schema(cls) -> dict:
    """JSON schema of an LCM type from its generated Python class."""
    props = {}
    for slot, typename, dims in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
        node = {"type": JSON_TYPES[typename]}
        if typename == "byte":
            node.update(minimum=0, maximum=255)
        for _ in dims or []:
            node = {"type": "array", "items": node}
        props[slot] = node
    if cls is rig.process_status_t:
        props["counters"] = {"type": "object", "additionalProperties": {"type": "integer"},
                             "description": "counter_name → counter_value"}
        props["metrics"] = {"type": "object", "additionalProperties": {"type": ["number", "null"]},
                            "description": "metric_name → metric_value"}
    return {"title": f"rig.{cls.__name__}", "description": (cls.__doc__ or "").strip() or cls.__name__,
            "type": "object", "properties": props}


def plain(value):
    """An LCM field value as JSON: NaN/inf → None, bytes → ints, lists recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (list, tuple)):
        if not value:
            return []
        first = value[0]
        if isinstance(first, float):
            return [v if math.isfinite(v) else None for v in value]
        if isinstance(first, (int, str)):          # ints, booleans, strings: as they are
            return list(value)
        return [plain(v) for v in value]
    return value


def lcm_json(msg) -> dict:
    out = {slot: plain(getattr(msg, slot)) for slot in msg.__slots__}
    if isinstance(msg, rig.process_status_t):
        out["counters"] = dict(zip(msg.counter_name, msg.counter_value))
        out["metrics"] = {k: plain(v) for k, v in zip(msg.metric_name, msg.metric_value)}
    return out


def stamp(utime: int) -> dict:
    utime = max(0, int(utime))
    return {"sec": utime // 1_000_000, "nsec": (utime % 1_000_000) * 1000}


def raw_image(msg, frame_id: str) -> bytes:
    """foxglove.RawImage as JSON text, written directly: json.dumps would scan
    the 300 kB base64 string for characters to escape, and base64 has none."""
    encoding, _ = ENCODINGS.get(msg.pixel_format, ("8UC1", 1))
    head = json.dumps({"timestamp": stamp(msg.utime), "frame_id": frame_id, "width": msg.width,
                       "height": msg.height, "encoding": encoding, "step": msg.row_stride})
    return b"".join((head[:-1].encode(), b', "data": "', base64.b64encode(msg.data), b'"}'))


def annotations(msg, cam: int) -> dict:
    """The tracked LEDs of one camera of a vision_features_t."""
    ts = stamp(msg.source_utime[cam] if msg.source_utime[cam] > 0 else msg.utime)
    circles, texts = [], []
    for name, values, valid, areas, colour in (("end effector", msg.ee, msg.ee_valid, msg.ee_area, EE_COLOUR),
                                               ("target", msg.target, msg.target_valid, msg.target_area,
                                                TARGET_COLOUR)):
        if not valid[cam]:
            continue
        # Feature pixels have their origin at the centre of the top-left pixel; Foxglove's at its corner.
        x, y = values[2 * cam] + 0.5, values[2 * cam + 1] + 0.5
        diameter = max(6.0, 2.0 * math.sqrt(max(float(areas[cam]), 0.0) / math.pi) + 4.0)
        circles.append({"timestamp": ts, "position": {"x": x, "y": y}, "diameter": diameter, "thickness": 1.5,
                        "fill_color": CLEAR, "outline_color": colour})
        texts.append({"timestamp": ts, "position": {"x": x + diameter / 2 + 2, "y": y}, "text": name,
                      "font_size": 10.0, "text_color": colour, "background_color": CLEAR})
    return {"circles": circles, "points": [], "texts": texts}


def guess_rig(log: Path) -> str:
    for event in read_log(log, "ARM_STATUS"):
        msg = decode(event.data)
        if msg is not None:
            return "vertical2" if msg.n == 2 else "powercube7"
    return "powercube7"


class Exporter:
    def __init__(self, writer: Writer, cameras: dict[str, str]):
        self.writer = writer
        self.cameras = cameras              # channel -> camera name (frame_id), in feature order
        self.schemas: dict[str, int] = {}
        self.channels: dict[tuple[str, str], int] = {}
        self.counts: dict[str, int] = {}

    def schema(self, name: str, data: dict | None = None) -> int:
        if name not in self.schemas:
            if data is None:
                data = json.loads((SCHEMAS / f"{name.split('.', 1)[1]}.json").read_text())
            self.schemas[name] = self.writer.register_schema(name, "jsonschema", json.dumps(data).encode())
        return self.schemas[name]

    def channel(self, topic: str, schema_name: str | None, schema: dict | None = None) -> int:
        key = (topic, schema_name or "")
        if key not in self.channels:
            if schema_name is None:
                self.channels[key] = self.writer.register_channel(topic, "lcm", 0)
            else:
                self.channels[key] = self.writer.register_channel(topic, "json", self.schema(schema_name, schema))
        return self.channels[key]

    def write(self, channel_id: int, topic: str, log_us: int, pub_us: int, data: bytes, seq: int = 0) -> None:
        self.writer.add_message(channel_id, log_time=log_us * 1000, publish_time=max(0, pub_us) * 1000,
                                data=data, sequence=max(0, seq) & 0xFFFFFFFF)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def event(self, event) -> None:
        msg = decode(event.data)
        if msg is None:
            self.write(self.channel(event.channel, None), event.channel, event.timestamp, event.timestamp,
                       event.data)
            return
        seq = getattr(msg, "seq", 0)
        if isinstance(msg, rig.image_t):
            data = raw_image(msg, self.cameras.get(event.channel, event.channel))
            cid = self.channel(event.channel, "foxglove.RawImage")
        else:
            cls = type(msg)
            data = json.dumps(lcm_json(msg), allow_nan=False).encode()
            cid = self.channel(event.channel, f"rig.{cls.__name__}", lcm_schema(cls))
        self.write(cid, event.channel, event.timestamp, msg.utime, data, seq)
        if isinstance(msg, rig.vision_features_t):
            for cam, cam_channel in enumerate(list(self.cameras)[:msg.n_cameras]):
                topic = f"{cam_channel}/annotations"
                ann = annotations(msg, cam)
                self.write(self.channel(topic, "foxglove.ImageAnnotations"), topic, event.timestamp,
                           msg.source_utime[cam], json.dumps(ann, allow_nan=False).encode(), seq)


def export(src, out, rig_name: str | None = None) -> dict:
    """Writes the MCAP file; returns {"log", "mcap", "counts" per topic, "seconds"}."""
    t0 = time.monotonic()
    log = resolve_log(src)
    cfg = load_rig(rig_name or guess_rig(log))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD, chunk_size=4 << 20)
        writer.start(profile="", library="rig export")
        meta_file = sidecar(log)
        if meta_file.exists():
            meta = json.loads(meta_file.read_text())
            writer.add_metadata("rig", {k: v if isinstance(v, str) else json.dumps(v) for k, v in meta.items()})
        exporter = Exporter(writer, {c.channel: c.name for c in cfg.cameras})
        for event in read_log(log):
            if event.channel != "LCM_SELF_TEST":
                exporter.event(event)
        writer.finish()
    return {"log": str(log), "mcap": str(out), "counts": exporter.counts, "seconds": time.monotonic() - t0}


def run(args) -> int:
    try:
        result = export(args.run, args.mcap, args.rig)
    except FileNotFoundError as exc:
        print(f"rig export: {exc}", file=sys.stderr)
        return 2
    total = sum(result["counts"].values())
    size = Path(result["mcap"]).stat().st_size
    print(f"rig export: {total} messages on {len(result['counts'])} topics from {result['log']} -> "
          f"{result['mcap']} ({size / 1e6:.1f} MB) in {result['seconds']:.1f} s")
    return 0
