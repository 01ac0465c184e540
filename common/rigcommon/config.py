"""Loading the rig description in config/ (YAML), with errors that name the file.

The YAML side only: the robots, joints and cameras it builds are the data
classes of rigcommon.kinematics, which knows nothing of files. kinematics (and
numpy with its BLAS threads) is imported when a rig is parsed, not with this
module: processes import config for the transport settings alone, and every
thread they start runs at their real-time priority (rigcommon.realtime)."""
from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml
from powercube.ids import MAX_MODULE, MIN_MODULE, MODULE_IDS

if TYPE_CHECKING:
    from .kinematics import Camera, Joint, PowerCube7, Vertical2

REPO_ROOT = Path(__file__).resolve().parents[2]
RIG_NAMES = ("powercube7", "vertical2")


class ConfigError(Exception):
    """A config file is missing, unreadable or inconsistent."""


def config_dir() -> Path:
    return Path(os.environ.get("RIG_CONFIG_DIR", REPO_ROOT / "config"))


def rig_file(rig: str | os.PathLike) -> Path:
    """`powercube7`/`vertical2` name a file in config/rigs/; anything else is a path."""
    text = os.fspath(rig)
    if text.endswith((".yaml", ".yml")) or os.sep in text:
        return Path(text)
    return config_dir() / "rigs" / f"{text}.yaml"


def load_yaml(path: str | os.PathLike) -> dict[str, Any]:
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    return data


def process_config(name: str, rig: str) -> dict[str, Any]:
    """The section for `rig` of a per-process file such as config/bridge.yaml."""
    path = config_dir() / f"{name}.yaml"
    data = load_yaml(path)
    if rig not in data:
        raise ConfigError(f"{path}: no section for rig '{rig}'")
    return data[rig]


def reject_unknown_keys(settings_class, cfg: dict, where: str) -> None:
    """Per-process settings are dataclasses: a key that is not a field is a typo."""
    unknown = set(cfg) - set(settings_class.__dataclass_fields__)
    if unknown:
        raise ConfigError(f"{where}: unknown keys {sorted(unknown)}")


def fnv1a64(data: bytes) -> int:
    """FNV-1a, 64 bit: the config hash both C++ and Python compute."""
    h = 0xCBF29CE484222325
    for b in data:
        h ^= b
        h = (h * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def config_hash(rig: str | os.PathLike) -> str:
    return f"{fnv1a64(rig_file(rig).read_bytes()):016x}"


def replayed_config_hash(rig: str | os.PathLike) -> str:
    """The rig file with the settings of the processes `rig replay` re-runs (the controller and
    vision_proc): a recorded fixture is void when any of them changes."""
    data = rig_file(rig).read_bytes() + b"".join((config_dir() / f).read_bytes()
                                                 for f in ("controller.yaml", "vision.yaml"))
    return f"{fnv1a64(data):016x}"


def transport() -> dict[str, Any]:
    path = config_dir() / "transport.yaml"
    try:
        stamp = path.stat().st_mtime_ns
    except OSError:
        stamp = None
    return _transport(str(path), stamp)


@functools.lru_cache(maxsize=8)
def _transport(path: str, _stamp) -> dict[str, Any]:
    """Parsed once per file version: channel() runs in message handlers, and
    PyYAML takes ~10 ms a parse (it was a third of a core in the launcher)."""
    return load_yaml(path)


def lcm_url(override: str | None = None) -> str:
    """--lcm-url, else LCM_DEFAULT_URL, else config/transport.yaml."""
    return override or os.environ.get("LCM_DEFAULT_URL") or transport()["lcm_url"]


def channel(key: str) -> str:
    return transport()["channels"][key]


def _require(d: dict, key: str, where: str):
    if key not in d:
        raise ConfigError(f"{where}: missing key '{key}'")
    return d[key]


def parse_joints(items: list[dict], where: str) -> list[Joint]:
    from .kinematics import Joint
    joints = []
    for i, j in enumerate(items):
        w = f"{where}: joints[{i}]"
        try:
            joints.append(Joint(
                name=str(_require(j, "name", w)),
                module_id=int(_require(j, "module_id", w)),
                min=math.radians(float(_require(j, "min_deg", w))),
                max=math.radians(float(_require(j, "max_deg", w))),
                max_velocity=float(_require(j, "max_velocity", w)),
                max_acceleration=float(_require(j, "max_acceleration", w)),
                max_current=float(_require(j, "max_current", w)),
                torque_constant=float(_require(j, "torque_constant", w)),
                mass=float(j.get("mass", 0.0)),
                viscous_friction=float(j.get("viscous_friction", 0.0)),
            ))
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{w}: {exc}") from None
        if not joints[-1].min < joints[-1].max:
            raise ConfigError(f"{w}: min_deg must be below max_deg")
        if joints[-1].module_id not in MODULE_IDS:
            raise ConfigError(f"{w}: module_id must be {MIN_MODULE}..{MAX_MODULE}")
    return joints


def parse_powercube7(cfg: dict, where: str) -> PowerCube7:
    import numpy as np

    from .kinematics import PowerCube7
    joints = parse_joints(_require(cfg, "joints", f"{where}: robot"), f"{where}: robot")
    if len(joints) != 7:
        raise ConfigError(f"{where}: robot.joints must list 7 joints, has {len(joints)}")
    home = np.radians(np.asarray(cfg.get("home_deg", [0.0] * 7), dtype=float))
    return PowerCube7(d1=float(cfg["d1"]), d3=float(cfg["d3"]), d5=float(cfg["d5"]),
                      d7=float(cfg["d7"]),
                      led_offset=np.asarray(cfg.get("led_offset", [0, 0, 0]), dtype=float),
                      joints=joints, home=home,
                      led_radius=float(cfg.get("led_radius", PowerCube7.led_radius)))


def parse_vertical2(cfg: dict, where: str) -> Vertical2:
    from .kinematics import Vertical2
    joints = parse_joints(_require(cfg, "joints", f"{where}: robot"), f"{where}: robot")
    links = _require(cfg, "links", f"{where}: robot")
    if len(joints) != 2 or len(links) != 2:
        raise ConfigError(f"{where}: vertical2 needs 2 joints and 2 links")
    return Vertical2(l1=float(cfg["l1"]), l2=float(cfg["l2"]),
                     gravity=float(cfg.get("gravity", 9.81)),
                     masses=tuple(float(l["mass"]) for l in links),
                     coms=tuple(float(l["com"]) for l in links),
                     inertias=tuple(float(l["inertia"]) for l in links),
                     joints=joints, elbow=str(cfg.get("elbow", Vertical2.elbow)),
                     led_radius=float(cfg.get("led_radius", Vertical2.led_radius)))


def parse_camera(cfg: dict, where: str) -> Camera:
    """A camera section of a rig file (or of vision_proc's calibration output)."""
    import numpy as np

    from .kinematics import Camera, look_at, rotation_from_rvec
    ext = _require(cfg, "extrinsics", where)
    if "rvec" in ext:
        rot = rotation_from_rvec(ext["rvec"])
        trans = np.asarray(_require(ext, "tvec", where), dtype=float)
    else:
        rot, trans = look_at(_require(ext, "position", where), _require(ext, "look_at", where),
                             ext.get("up", [0, 0, 1]))
    dist = np.zeros(5)
    given = np.asarray(cfg.get("distortion", []), dtype=float)
    if given.size > 5:
        raise ConfigError(f"{where}: distortion takes at most 5 values (k1 k2 p1 p2 k3)")
    dist[:given.size] = given
    fmt = str(cfg.get("pixel_format", Camera.pixel_format))
    if fmt not in ("GRAY8", "RGB8"):
        raise ConfigError(f"{where}: pixel_format must be GRAY8 or RGB8, not {fmt}")
    return Camera(name=str(_require(cfg, "name", where)),
                  channel=str(cfg.get("channel", "CAMERA")),
                  width=int(_require(cfg, "width", where)), height=int(_require(cfg, "height", where)),
                  fx=float(_require(cfg, "fx", where)), fy=float(_require(cfg, "fy", where)),
                  cx=float(_require(cfg, "cx", where)), cy=float(_require(cfg, "cy", where)),
                  distortion=dist, rotation=rot, translation=trans,
                  rate_hz=float(cfg.get("rate_hz", Camera.rate_hz)), pixel_format=fmt)


@dataclass
class Rig:
    name: str
    path: Path
    kind: str                  # robot.kind in the rig file: what code branches on, never the rig's name
    robot: PowerCube7 | Vertical2
    cameras: list[Camera]      # in config order
    tasks: dict[str, Any]
    leds: dict[str, Any]
    workspace: dict[str, tuple[float, float]] = field(default_factory=dict)
    image_frame: dict[str, Any] = field(default_factory=dict)
    raw: dict[str, Any] = field(default_factory=dict)

    @property
    def joints(self) -> list[Joint]:
        return self.robot.joints

    def camera(self, name: str):
        for cam in self.cameras:
            if cam.name == name:
                return cam
        raise ConfigError(f"{self.path}: no camera named '{name}' "
                          f"(have: {', '.join(c.name for c in self.cameras)})")

    @property
    def hash(self) -> str:
        return f"{fnv1a64(self.path.read_bytes()):016x}"


def load_rig(rig: str | os.PathLike) -> Rig:
    path = rig_file(rig)
    data = load_yaml(path)
    where = str(path)
    name = str(_require(data, "rig", where))
    robot_cfg = _require(data, "robot", where)
    kind = _require(robot_cfg, "kind", f"{where}: robot")
    if kind == "powercube7":
        robot = parse_powercube7(robot_cfg, where)
    elif kind == "vertical2":
        robot = parse_vertical2(robot_cfg, where)
    else:
        raise ConfigError(f"{where}: robot.kind '{kind}' is not one of {RIG_NAMES}")
    cameras = [parse_camera(c, f"{where}: cameras[{i}]")
               for i, c in enumerate(_require(data, "cameras", where))]
    workspace = {k: (float(v[0]), float(v[1])) for k, v in data.get("workspace", {}).items()}
    return Rig(name=name, path=path, kind=kind, robot=robot, cameras=cameras,
               tasks=data.get("tasks", {}), leds=data.get("leds", {}),
               workspace=workspace, image_frame=data.get("image_frame", {}), raw=data)
