"""robotd telemetry as ROS 2 standard messages, CDR-encoded with ``rosbags``.

Pure: one robotd telemetry message (JSON object) in, ``Ros2Message`` (zenoh key, ROS type, CDR
bytes) out. The keys follow zenoh-bridge-ros2dds: a ROS 2 topic ``/<ns>/<name>`` is the zenoh key
``<ns>/<name>`` and the payload is the plain CDR serialisation (with its 4-byte encapsulation
header), so a ROS 2 system running zenoh-bridge-ros2dds sees the topics as soon as a node
subscribes to them (the bridge creates the DDS writer when it discovers the reader).

=============================  =================================  ==============================
robotd topic                   ROS 2 topic (type)                 mapping
=============================  =================================  ==============================
``state``                      ``odom`` (nav_msgs/Odometry)       pose and body twist; odom -> base_link
``state``                      ``tf`` (tf2_msgs/TFMessage)        the same transform, for tf2
``plan``                       ``plan`` (nav_msgs/Path)           global path waypoints, heading to the next
``plan``                       ``local_plan`` (nav_msgs/Path)     predicted poses of the chosen command
``obstacles``                  ``obstacles`` (visualization_msgs/MarkerArray)  DELETEALL, then a LINE_STRIP outline each
``sensors/ultrasonic``         ``range/<sensor>`` (sensor_msgs/Range)  ULTRASOUND; no echo: +inf (REP-117)
``health``                     ``diagnostics`` (diagnostic_msgs/DiagnosticArray)  a status per component
=============================  =================================  ==============================

Frames: ``odom``, ``base_link`` (REP-105); each ultrasonic sensor's frame is its name (the mount
pose in the robot description gives base_link -> sensor). Times: ``stamp_ns`` as
builtin_interfaces/Time. Message definitions differ between ROS 2 releases (e.g. Marker gained
fields in Iron), so the typestore is chosen by distribution (``Distro``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

from .foxglove_msgs import BASE_FRAME, ODOM_FRAME, superquadric_outline


class Distro(StrEnum):
    HUMBLE = "humble"
    JAZZY = "jazzy"


_STORES = {Distro.HUMBLE: Stores.ROS2_HUMBLE, Distro.JAZZY: Stores.ROS2_JAZZY}

#: robotd component state -> diagnostic_msgs/DiagnosticStatus level
DIAGNOSTIC_LEVEL = {"ok": 0, "stale": 3, "fault": 2, "down": 2}


@dataclass(frozen=True)
class RangeSpec:
    """An ultrasonic sensor's cone and limits: field of view [rad], min and max range [m]."""

    field_of_view: float = math.radians(60.0)
    min_range: float = 0.2
    max_range: float = 4.0


@dataclass(frozen=True)
class Ros2Message:
    """One message to put: zenoh key, ROS 2 type (e.g. nav_msgs/msg/Odometry), CDR bytes."""

    key: str
    msgtype: str
    cdr: bytes


def typestore(distro: Distro = Distro.JAZZY) -> Any:
    return get_typestore(_STORES[Distro(distro)])


@dataclass
class Ros2Encoder:
    """robotd telemetry -> ROS 2 CDR messages under ``<namespace>/<topic>`` keys."""

    namespace: str
    distro: Distro = Distro.JAZZY
    ranges: Mapping[str, RangeSpec] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.store = typestore(self.distro)
        t = self.store.types
        self._t = t
        self.prefix = self.namespace.strip("/")

    # ---------------------------------------------------------------- building blocks
    def key(self, name: str) -> str:
        """The zenoh key of ROS 2 topic ``/<namespace>/<name>`` (zenoh-bridge-ros2dds: no leading /)."""
        return f"{self.prefix}/{name}" if self.prefix else name

    def _time(self, stamp_ns: int) -> Any:
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        return self._t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)

    def _header(self, stamp_ns: int, frame: str) -> Any:
        return self._t["std_msgs/msg/Header"](stamp=self._time(stamp_ns), frame_id=frame)

    def _quat(self, yaw: float) -> Any:
        return self._t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))

    def _point(self, x: float, y: float, z: float = 0.0) -> Any:
        return self._t["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z))

    def _pose(self, x: float, y: float, yaw: float) -> Any:
        return self._t["geometry_msgs/msg/Pose"](position=self._point(x, y), orientation=self._quat(yaw))

    def _vec(self, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
        return self._t["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def _cov(self) -> np.ndarray:
        return np.zeros(36, dtype=np.float64)

    def _out(self, name: str, msg: Any) -> Ros2Message:
        return Ros2Message(self.key(name), msg.__msgtype__, bytes(self.store.serialize_cdr(msg, msg.__msgtype__)))

    # ---------------------------------------------------------------- messages
    def odometry(self, state: Mapping[str, Any]) -> Any:
        t = self._t
        p, v = state["pose"], state["velocity"]
        return t["nav_msgs/msg/Odometry"](
            header=self._header(state["stamp_ns"], state.get("frame", ODOM_FRAME)), child_frame_id=BASE_FRAME,
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=self._pose(p["x"], p["y"], p["yaw"]), covariance=self._cov()),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](
                twist=t["geometry_msgs/msg/Twist"](linear=self._vec(v["v"]), angular=self._vec(z=v["omega"])),
                covariance=self._cov(),
            ),
        )

    def tf(self, state: Mapping[str, Any]) -> Any:
        t = self._t
        p = state["pose"]
        transform = t["geometry_msgs/msg/TransformStamped"](
            header=self._header(state["stamp_ns"], state.get("frame", ODOM_FRAME)), child_frame_id=BASE_FRAME,
            transform=t["geometry_msgs/msg/Transform"](translation=self._vec(p["x"], p["y"]), rotation=self._quat(p["yaw"])),
        )
        return t["tf2_msgs/msg/TFMessage"](transforms=[transform])

    def path(self, stamp_ns: int, frame: str, poses: Sequence[tuple[float, float, float]]) -> Any:
        t = self._t
        header = self._header(stamp_ns, frame)
        return t["nav_msgs/msg/Path"](header=header, poses=[
            t["geometry_msgs/msg/PoseStamped"](header=header, pose=self._pose(x, y, yaw)) for x, y, yaw in poses
        ])

    @staticmethod
    def _headings(points: Sequence[Sequence[float]]) -> list[tuple[float, float, float]]:
        out = []
        yaw = 0.0
        for i, (x, y) in enumerate(points):
            if i + 1 < len(points):
                yaw = math.atan2(points[i + 1][1] - y, points[i + 1][0] - x)
            out.append((float(x), float(y), yaw))
        return out

    def markers(self, msg: Mapping[str, Any]) -> Any:
        t = self._t
        M = t["visualization_msgs/msg/Marker"]
        frame = msg.get("frame", ODOM_FRAME)
        header = self._header(msg["stamp_ns"], frame)
        color = t["std_msgs/msg/ColorRGBA"](r=0.85, g=0.3, b=0.2, a=0.9)
        markers = [self._marker(header, "obstacles", 0, M.DELETEALL, [], color)]
        for i, o in enumerate(msg["obstacles"]):
            outline = superquadric_outline(o)
            pts = [self._point(x, y) for x, y in np.vstack([outline, outline[:1]])]
            markers.append(self._marker(header, "obstacles", i + 1, M.ADD, pts, color, kind=M.LINE_STRIP))
        return t["visualization_msgs/msg/MarkerArray"](markers=markers)

    def _marker(self, header: Any, ns: str, ident: int, action: int, points: list[Any], color: Any,
                kind: int = 4) -> Any:
        t = self._t
        M = t["visualization_msgs/msg/Marker"]
        fields: dict[str, Any] = dict(
            header=header, ns=ns, id=ident, type=kind, action=action, pose=self._pose(0.0, 0.0, 0.0),
            scale=self._vec(0.04, 0.0, 0.0), color=color,
            lifetime=t["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=False, points=points,
            colors=[], text="", mesh_resource="", mesh_use_embedded_materials=False,
        )
        extra = set(M.__dataclass_fields__) - set(fields)  # Iron and later: texture and mesh_file fields
        if "texture_resource" in extra:
            fields.update(
                texture_resource="", uv_coordinates=[],
                texture=t["sensor_msgs/msg/CompressedImage"](header=header, format="", data=np.zeros(0, dtype=np.uint8)),
                mesh_file=t["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, dtype=np.uint8)),
            )
        return M(**fields)

    def range(self, stamp_ns: int, reading: Mapping[str, Any]) -> Any:
        spec = self.ranges.get(reading["name"], RangeSpec())
        value = reading.get("range_m")
        R = self._t["sensor_msgs/msg/Range"]
        fields: dict[str, Any] = dict(
            header=self._header(stamp_ns, reading["name"]), radiation_type=R.ULTRASOUND, field_of_view=spec.field_of_view,
            min_range=spec.min_range, max_range=spec.max_range, range=math.inf if value is None else float(value),
        )
        if "variance" in R.__dataclass_fields__:  # Jazzy and later; 0: unknown
            fields["variance"] = 0.0
        return R(**fields)

    def diagnostics(self, health: Mapping[str, Any]) -> Any:
        t = self._t
        KV = t["diagnostic_msgs/msg/KeyValue"]
        statuses = []
        for c in health["components"]:
            values = [KV(key="state", value=c["state"])]
            if c.get("age_s") is not None:
                values.append(KV(key="age_s", value=f"{c['age_s']:.3f}"))
            values += [KV(key=k, value=str(v)) for k, v in sorted(c["counters"].items())]
            statuses.append(t["diagnostic_msgs/msg/DiagnosticStatus"](
                level=DIAGNOSTIC_LEVEL.get(c["state"], 2), name=f"robotd/{health['robot_id']}/{c['name']}",
                message=c.get("fault") or c["state"], hardware_id=health["robot_id"], values=values,
            ))
        loop = health["loop"]
        statuses.append(t["diagnostic_msgs/msg/DiagnosticStatus"](
            level=0 if loop["overruns"] == 0 else 1, name=f"robotd/{health['robot_id']}/loop",
            message=f"{loop['cycles']} cycles, {loop['overruns']} overruns", hardware_id=health["robot_id"],
            values=[KV(key=k, value=str(v)) for k, v in sorted(loop.items())],
        ))
        return t["diagnostic_msgs/msg/DiagnosticArray"](header=self._header(health["stamp_ns"], ""), status=statuses)

    # ---------------------------------------------------------------- dispatch
    def encode(self, topic: str, msg: Mapping[str, Any]) -> list[Ros2Message]:
        """The ROS 2 messages that follow from one telemetry message of ``topic`` (maybe none)."""
        stamp = int(msg["stamp_ns"])
        if topic == "state":
            return [self._out("odom", self.odometry(msg)), self._out("tf", self.tf(msg))]
        if topic == "plan":
            frame = msg.get("frame", ODOM_FRAME)
            return [
                self._out("plan", self.path(stamp, frame, self._headings(msg["global_path"]))),
                self._out("local_plan", self.path(stamp, frame, [tuple(p) for p in msg["local_trajectory"]])),
            ]
        if topic == "obstacles":
            return [self._out("obstacles", self.markers(msg))]
        if topic == "sensors/ultrasonic":
            return [self._out(f"range/{r['name']}", self.range(stamp, r)) for r in msg["readings"]]
        if topic == "health":
            return [self._out("diagnostics", self.diagnostics(msg))]
        return []
