"""Writing ROS 2 messages to MCAP files and rosbag2 folders, without ROS.

Shared by ingest (reading recordings back in round trips) and the export stages (robot
trajectories -> JointState + TF, human motion -> TF in :mod:`stages.rosio.motion`). A message stream is an iterable of
``(topic, msgtype, t_ns, message)`` in time order, messages built from ``typestore()``.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any, Literal

import numpy as np

T0_NS = 1_000_000_000  # first stamp, 1 s (0 means "no stamp" to many tools)
Message = tuple[str, str, int, Any]


def typestore() -> Any:
    """The ROS 2 Humble message definitions (rosbags' built-in store)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def stamps_ns(n_frames: int, fps: float) -> np.ndarray:
    """Stamps of a uniform grid starting at ``T0_NS``."""
    return T0_NS + np.round(np.arange(n_frames) * 1e9 / fps).astype(np.int64)


def header(ts: Any, t_ns: int, frame: str) -> Any:
    time = ts.types["builtin_interfaces/msg/Time"]
    return ts.types["std_msgs/msg/Header"](
        stamp=time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000)),
        frame_id=frame,
    )


def transform(
    ts: Any, t_ns: int, parent: str, child: str, xyz: np.ndarray, q_xyzw: np.ndarray
) -> Any:
    """A ``geometry_msgs/TransformStamped`` from a translation (m) and an xyzw quaternion."""
    vec, q_t = ts.types["geometry_msgs/msg/Vector3"], ts.types["geometry_msgs/msg/Quaternion"]
    x, y, z = (float(v) for v in xyz)
    qx, qy, qz, qw = (float(v) for v in q_xyzw)
    return ts.types["geometry_msgs/msg/TransformStamped"](
        header=header(ts, t_ns, parent),
        child_frame_id=child,
        transform=ts.types["geometry_msgs/msg/Transform"](
            translation=vec(x=x, y=y, z=z), rotation=q_t(x=qx, y=qy, z=qz, w=qw)
        ),
    )


def joint_state(
    ts: Any, t_ns: int, names: list[str], position: np.ndarray, velocity: np.ndarray | None = None
) -> Any:
    """A ``sensor_msgs/JointState`` (rad, rad/s; velocity may be omitted)."""
    return ts.types["sensor_msgs/msg/JointState"](
        header=header(ts, t_ns, ""),
        name=list(names),
        position=np.ascontiguousarray(position, dtype=np.float64),
        velocity=np.zeros(0)
        if velocity is None
        else np.ascontiguousarray(velocity, dtype=np.float64),
        effort=np.zeros(0),
    )


def write_mcap(
    messages: Iterable[Message], path: Path | str, metadata: dict[str, dict[str, str]] | None = None
) -> Path:
    """Write one MCAP file (profile ros2, CDR encoding) that Foxglove opens directly."""
    from mcap.writer import Writer

    ts = typestore()
    path = Path(path)
    schemas: dict[str, int] = {}
    channels: dict[str, int] = {}
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(profile="ros2", library="motionforge")
        for topic, msgtype, t_ns, msg in messages:
            if msgtype not in schemas:
                text, _ = ts.generate_msgdef(msgtype, ros_version=2)
                schemas[msgtype] = writer.register_schema(msgtype, "ros2msg", text.encode())
            if topic not in channels:
                channels[topic] = writer.register_channel(topic, "cdr", schemas[msgtype])
            data = bytes(ts.serialize_cdr(msg, msgtype))
            writer.add_message(channels[topic], log_time=t_ns, data=data, publish_time=t_ns)
        for name, record in (metadata or {}).items():
            writer.add_metadata(name, record)
        writer.finish()
    return path


def write_rosbag2(
    messages: Iterable[Message], folder: Path | str, storage: Literal["sqlite3", "mcap"] = "sqlite3"
) -> Path:
    """Write a rosbag2 folder (``metadata.yaml`` + ``.db3`` or ``.mcap``) with rosbags."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = typestore()
    folder = Path(folder)
    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    conns: dict[str, Any] = {}
    with Writer(folder, version=8, storage_plugin=plugin) as writer:
        for topic, msgtype, t_ns, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], t_ns, ts.serialize_cdr(msg, msgtype))
    return folder
