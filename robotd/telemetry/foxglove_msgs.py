"""robotd telemetry as Foxglove well-known schemas (protobuf, encoded by ``foxglove-sdk``).

Pure functions: one robotd telemetry message (the JSON object of ``robotd.service.messages``) in,
a list of ``FoxgloveMessage`` (topic, message object) out. Topics are ``robot/<id>/foxglove/<name>``:

=====================  ==========================  ==================================================
name                   schema                      from
=====================  ==========================  ==================================================
``tf``                 ``foxglove.FrameTransforms``  state: odom -> base_link (pose, yaw about +z)
``footprint``          ``foxglove.SceneUpdate``    state (1 Hz): the robot's rectangle in base_link
``obstacles``          ``foxglove.SceneUpdate``    obstacles: each superquadric outline in odom
``local_trajectory``   ``foxglove.SceneUpdate``    plan: the chosen command's predicted poses (odom)
``global_path``        ``foxglove.PosesInFrame``   plan: the global path waypoints (odom)
``log``                ``foxglove.Log``            events: one log line per event
``camera``             ``foxglove.CompressedImage``  camera JPEG frames (low rate), frame ``camera``
=====================  ==========================  ==================================================

Frames follow REP-105 (``odom``, ``base_link``); units are SI; timestamps are the messages'
``stamp_ns`` [ns since the Unix epoch]. The Foxglove 3D panel shows tf, footprint, obstacles and
paths with ``odom`` as display frame. (The Map panel needs ``foxglove.LocationFix``, GPS fixes, which
this robot has none of.)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from foxglove import Schema
from foxglove import messages as fm

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"
CAMERA_FRAME = "camera"

#: how often the (constant) footprint entity is re-sent [s]: late joiners see it within this
FOOTPRINT_PERIOD_S = 1.0
#: points per obstacle outline
OUTLINE_POINTS = 48

_LEVELS = {"info": fm.LogLevel.Info, "warning": fm.LogLevel.Warning, "error": fm.LogLevel.Error}
_OBSTACLE_COLOR = fm.Color(r=0.85, g=0.3, b=0.2, a=0.9)
_FOOTPRINT_COLOR = fm.Color(r=0.2, g=0.5, b=0.9, a=0.6)
_TRAJECTORY_COLOR = fm.Color(r=0.1, g=0.8, b=0.3, a=1.0)


@dataclass(frozen=True)
class Footprint:
    """The robot's rectangular body, centred on base_link [m] (length along +x, width along +y)."""

    length: float = 0.75
    width: float = 0.40
    height: float = 0.40


@dataclass(frozen=True)
class FoxgloveMessage:
    """One encoded-to-be message: its topic name (last part), the foxglove message, its time [ns]."""

    name: str
    message: Any
    stamp_ns: int

    def encode(self) -> bytes:
        """The protobuf bytes (what goes into MCAP and over the WebSocket)."""
        return bytes(self.message.encode())

    @property
    def schema(self) -> Schema:
        return self.message.get_schema()


#: name -> foxglove message class of every topic this module produces
TOPICS: dict[str, type] = {
    "tf": fm.FrameTransforms,
    "footprint": fm.SceneUpdate,
    "obstacles": fm.SceneUpdate,
    "local_trajectory": fm.SceneUpdate,
    "global_path": fm.PosesInFrame,
    "log": fm.Log,
    "camera": fm.CompressedImage,
}


def foxglove_topic(robot_id: str, name: str) -> str:
    """``robot/<robot_id>/foxglove/<name>``."""
    return f"robot/{robot_id}/foxglove/{name}"


def timestamp(stamp_ns: int) -> fm.Timestamp:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return fm.Timestamp(sec, nsec)


def yaw_quaternion(yaw: float) -> fm.Quaternion:
    """Rotation by ``yaw`` [rad] about +z (REP-103)."""
    return fm.Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


def _pose(x: float, y: float, yaw: float = 0.0, z: float = 0.0) -> fm.Pose:
    return fm.Pose(position=fm.Vector3(x=x, y=y, z=z), orientation=yaw_quaternion(yaw))


def superquadric_outline(o: Mapping[str, float], points: int = OUTLINE_POINTS) -> np.ndarray:
    """(points, 2) outline of an obstacle message's superquadric (eq 11) in its frame [m]."""
    t = np.linspace(0.0, 2.0 * np.pi, points, endpoint=False)
    c, s = np.cos(t), np.sin(t)
    local = np.stack(
        [o["h1"] * np.sign(c) * np.abs(c) ** (1.0 / o["m"]), o["h2"] * np.sign(s) * np.abs(s) ** (1.0 / o["n"])],
        axis=1,
    )
    cy, sy = math.cos(o["yaw"]), math.sin(o["yaw"])
    return local @ np.array([[cy, sy], [-sy, cy]]) + np.array([o["x"], o["y"]])


def _points(xy: Sequence[Sequence[float]] | np.ndarray, z: float = 0.0) -> list[fm.Point3]:
    return [fm.Point3(x=float(p[0]), y=float(p[1]), z=z) for p in xy]


def transforms(state: Mapping[str, Any]) -> fm.FrameTransforms:
    """odom -> base_link from a state message's pose."""
    p = state["pose"]
    return fm.FrameTransforms(transforms=[fm.FrameTransform(
        timestamp=timestamp(state["stamp_ns"]), parent_frame_id=ODOM_FRAME, child_frame_id=BASE_FRAME,
        translation=fm.Vector3(x=p["x"], y=p["y"], z=0.0), rotation=yaw_quaternion(p["yaw"]),
    )])


def footprint_scene(stamp_ns: int, footprint: Footprint) -> fm.SceneUpdate:
    """The robot body as a box in base_link (frame-locked: it follows the transform)."""
    cube = fm.CubePrimitive(
        pose=_pose(0.0, 0.0, z=0.5 * footprint.height),
        size=fm.Vector3(x=footprint.length, y=footprint.width, z=footprint.height),
        color=_FOOTPRINT_COLOR,
    )
    return fm.SceneUpdate(entities=[fm.SceneEntity(
        timestamp=timestamp(stamp_ns), frame_id=BASE_FRAME, id="footprint", frame_locked=True, cubes=[cube],
    )])


def obstacles_scene(msg: Mapping[str, Any]) -> fm.SceneUpdate:
    """Every perceived obstacle as a closed outline; the previous set is deleted first."""
    stamp = timestamp(msg["stamp_ns"])
    lines = [
        fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineLoop, thickness=0.04, points=_points(superquadric_outline(o)),
                         color=_OBSTACLE_COLOR)
        for o in msg["obstacles"]
    ]
    return fm.SceneUpdate(
        deletions=[fm.SceneEntityDeletion(timestamp=stamp, type=fm.SceneEntityDeletionType.MatchingId, id="obstacles")],
        entities=[fm.SceneEntity(timestamp=stamp, frame_id=msg.get("frame", ODOM_FRAME), id="obstacles", lines=lines)],
    )


def local_trajectory_scene(plan: Mapping[str, Any]) -> fm.SceneUpdate:
    """The local trajectory (x, y of each predicted pose) as a line strip."""
    stamp = timestamp(plan["stamp_ns"])
    traj = plan["local_trajectory"]
    lines = [] if len(traj) < 2 else [fm.LinePrimitive(
        type=fm.LinePrimitiveLineType.LineStrip, thickness=0.05, points=_points(traj, z=0.02), color=_TRAJECTORY_COLOR,
    )]
    return fm.SceneUpdate(entities=[fm.SceneEntity(
        timestamp=stamp, frame_id=plan.get("frame", ODOM_FRAME), id="local_trajectory", lines=lines,
    )])


def global_path(plan: Mapping[str, Any]) -> fm.PosesInFrame:
    """The global path: each waypoint, heading towards the next (the last keeps the previous heading)."""
    pts = [tuple(map(float, p)) for p in plan["global_path"]]
    poses = []
    yaw = 0.0
    for i, (x, y) in enumerate(pts):
        if i + 1 < len(pts):
            yaw = math.atan2(pts[i + 1][1] - y, pts[i + 1][0] - x)
        poses.append(_pose(x, y, yaw))
    return fm.PosesInFrame(timestamp=timestamp(plan["stamp_ns"]), frame_id=plan.get("frame", ODOM_FRAME), poses=poses)


def log_entry(event: Mapping[str, Any]) -> fm.Log:
    data = event.get("data") or {}
    details = " ".join(f"{k}={v}" for k, v in sorted(data.items()))
    return fm.Log(
        timestamp=timestamp(event["stamp_ns"]), level=_LEVELS.get(event.get("severity", "info"), fm.LogLevel.Info),
        message=f"{event['kind']}: {event['message']}" + (f" ({details})" if details else ""),
        name=f"robotd/{event['robot_id']}", file="", line=0,
    )


def camera_image(jpeg: bytes, stamp_ns: int) -> fm.CompressedImage:
    """A JPEG frame of the camera, in the ``camera`` frame."""
    return fm.CompressedImage(timestamp=timestamp(stamp_ns), frame_id=CAMERA_FRAME, data=jpeg, format="jpeg")


@dataclass
class FoxgloveEncoder:
    """Turns a stream of robotd telemetry messages into Foxglove messages (keeps the footprint's pace)."""

    footprint: Footprint = field(default_factory=Footprint)
    _last_footprint_ns: int | None = None

    def encode(self, topic: str, msg: Mapping[str, Any]) -> list[FoxgloveMessage]:
        """The Foxglove messages that follow from one telemetry message of ``topic`` (maybe none)."""
        stamp = int(msg["stamp_ns"])
        out: list[FoxgloveMessage] = []
        if topic == "state":
            out.append(FoxgloveMessage("tf", transforms(msg), stamp))
            last = self._last_footprint_ns
            if last is None or stamp - last >= FOOTPRINT_PERIOD_S * 1e9 or stamp < last:
                self._last_footprint_ns = stamp
                out.append(FoxgloveMessage("footprint", footprint_scene(stamp, self.footprint), stamp))
        elif topic == "obstacles":
            out.append(FoxgloveMessage("obstacles", obstacles_scene(msg), stamp))
        elif topic == "plan":
            out.append(FoxgloveMessage("local_trajectory", local_trajectory_scene(msg), stamp))
            out.append(FoxgloveMessage("global_path", global_path(msg), stamp))
        elif topic == "events":
            out.append(FoxgloveMessage("log", log_entry(msg), stamp))
        return out
