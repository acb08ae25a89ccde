"""Motion -> ROS recordings: an MCAP file Foxglove can show, or a rosbag2 folder.

What is written (ROS 2 CDR messages, ``xyzw`` quaternions as ROS wants):

* ``/tf`` (``tf2_msgs/msg/TFMessage``), one message per frame with one transform per
  joint: the root relative to ``world``, every other joint relative to its parent joint
  (translation = rest offset, rotation = local rotation). Foxglove's 3D panel draws it.
* ``/skeleton`` (``std_msgs/msg/String``, once, latched-style at the first stamp): JSON
  with joint names, parents, offsets (m), fps, the skeleton family and each joint's
  anatomical role (stages/motion/skeleton.py) and the provenance; the MCAP file also gets
  a ``skeleton`` metadata record with the same names/parents.
* ``mode="pose"``: instead of ``/tf``, one ``geometry_msgs/msg/PoseStamped`` topic
  ``/pose/<joint>`` per joint with its world pose.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

import numpy as np

from stages import rosio
from stages.motion import Motion, quat
from stages.motion.skeleton import map_skeleton


def _stamps_ns(motion: Motion) -> np.ndarray:
    return rosio.stamps_ns(motion.n_frames, motion.fps)


def skeleton_json(motion: Motion) -> str:
    """The skeleton description published on ``/skeleton``: joints, offsets, and the
    anatomical role of each joint the skeleton family names (``roles``: role -> joint)."""
    smap = map_skeleton(motion.joint_names, required=())
    return json.dumps(
        {
            "joint_names": list(motion.joint_names),
            "parents": motion.parents.tolist(),
            "offsets_m": motion.offsets.tolist(),
            "fps": motion.fps,
            "skeleton_family": smap.family,
            "roles": smap.joints(motion.joint_names),
            "quaternion_order": "ros xyzw in messages",
            "provenance": motion.provenance,
        },
        default=str,
    )


def motion_messages(motion: Motion, mode: Literal["tf", "pose"] = "tf"):
    """Yield ``(topic, msgtype, t_ns, message)`` for the whole motion, in time order."""
    ts = rosio.typestore()
    stamps = _stamps_ns(motion)
    string = ts.types["std_msgs/msg/String"]
    yield "/skeleton", "std_msgs/msg/String", int(stamps[0]), string(data=skeleton_json(motion))
    names = motion.joint_names
    if mode == "tf":
        tf_t = ts.types["tf2_msgs/msg/TFMessage"]
        trans = np.broadcast_to(motion.offsets, (motion.n_frames, motion.n_joints, 3)).copy()
        trans[:, 0] = motion.root_pos + motion.offsets[0]
        rot = quat.to_xyzw(motion.rotations)
        parents = ["world", *(names[p] for p in motion.parents[1:])]
        for k, t_ns in enumerate(stamps):
            transforms = [
                rosio.transform(ts, int(t_ns), parents[j], name, trans[k, j], rot[k, j])
                for j, name in enumerate(names)
            ]
            yield "/tf", "tf2_msgs/msg/TFMessage", int(t_ns), tf_t(transforms=transforms)
    else:
        pose_t, ps_t = ts.types["geometry_msgs/msg/Pose"], ts.types["geometry_msgs/msg/PoseStamped"]
        q_t = ts.types["geometry_msgs/msg/Quaternion"]
        point_t = ts.types["geometry_msgs/msg/Point"]
        world = motion.world()
        rot = quat.to_xyzw(world.rotations)
        for k, t_ns in enumerate(stamps):
            for j, name in enumerate(names):
                x, y, z = world.positions[k, j]
                qx, qy, qz, qw = rot[k, j]
                msg = ps_t(
                    header=rosio.header(ts, int(t_ns), "world"),
                    pose=pose_t(
                        position=point_t(x=x, y=y, z=z), orientation=q_t(x=qx, y=qy, z=qz, w=qw)
                    ),
                )
                yield f"/pose/{name}", "geometry_msgs/msg/PoseStamped", int(t_ns), msg


def write_mcap(motion: Motion, path: Path | str, mode: Literal["tf", "pose"] = "tf") -> Path:
    """Write a single MCAP file (profile ros2, cdr), with a ``skeleton`` metadata record."""
    skeleton = {
        "joint_names": json.dumps(list(motion.joint_names)),
        "parents": json.dumps(motion.parents.tolist()),
    }
    return rosio.write_mcap(motion_messages(motion, mode), path, {"skeleton": skeleton})


def write_rosbag2(
    motion: Motion,
    folder: Path | str,
    storage: Literal["sqlite3", "mcap"] = "sqlite3",
    mode: Literal["tf", "pose"] = "tf",
) -> Path:
    """Write a rosbag2 folder (metadata.yaml + .db3 or .mcap) with rosbags."""
    return rosio.write_rosbag2(motion_messages(motion, mode), folder, storage)


def write_joint_states(
    path: Path | str,
    times_ns: np.ndarray,
    names: list[str],
    positions: np.ndarray,
    topic: str = "/joint_states",
) -> Path:
    """Write a ``sensor_msgs/msg/JointState`` MCAP file (robot trajectory recordings)."""
    ts = rosio.typestore()
    messages = (
        (topic, "sensor_msgs/msg/JointState", int(t), rosio.joint_state(ts, int(t), names, row))
        for t, row in zip(times_ns, positions)
    )
    return rosio.write_mcap(messages, path)
