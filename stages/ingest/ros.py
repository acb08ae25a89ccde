"""ROS recordings -> motion (TF or PoseStamped) or robot trajectory (JointState).

Containers: ROS 1 ``.bag``, rosbag2 folders (sqlite3 or MCAP storage) and single
``.mcap`` files, all opened with ``rosbags.highlevel.AnyReader``. ROS data is already in
metres, Z up, X forward (REP 103), so no axis or unit conversion happens; quaternions are
converted from ROS ``x y z w`` to our ``w x y z`` here, at the boundary.

Which frames or topics are which joints is the ``mapping`` (YAML file or inline dict):

    type: tf            # tf | pose | joint_state | auto (default: what the file holds)
    topic: /joint_states   # joint_state only; default the only JointState topic
    joints:             # skeleton joint -> TF child frame, or -> {topic, parent} for pose
      Hips: hips
      Spine: spine
      # pose:  LeftUpLeg: {topic: /mocap/lthigh, parent: Hips}

Without ``joints`` every TF child frame is a joint under its own name (JointState: every
joint name). Samples are put on a uniform grid at ``fps`` (default: the recording's median
rate) by linear interpolation and slerp; intervals longer than 1.5 median steps are
reported in ``provenance["gaps_s"]``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from stages.ingest.errors import input_error
from stages.ingest.resample import find_gaps, interpolate, snap_to_samples, uniform_grid
from stages.motion import Motion, quat
from stages.motion.rate import nominal_rate
from stages.trajectory import RobotTrajectory

TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
POSE_TYPE = "geometry_msgs/msg/PoseStamped"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
STAMP_RESOLUTION_S = 1e-9  # ROS time stamps are integer nanoseconds
MAPPING_KEYS = {"type", "topic", "joints", "fps"}


class Track(NamedTuple):
    """Time-stamped samples of one frame or topic (times in ns, poses in m / wxyz)."""

    parent: str
    times_ns: np.ndarray  # (N,)
    positions: np.ndarray  # (N, 3)
    rotations: np.ndarray  # (N, 4) wxyz


def _stamp_ns(header: Any, fallback_ns: int) -> int:
    ns = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    return ns if ns > 0 else fallback_ns


def _listing(reader: Any) -> str:
    topics: dict[str, list[Any]] = {}
    for c in reader.connections:
        topics.setdefault(c.topic, [c.msgtype, 0])[1] += c.msgcount
    return ", ".join(f"{t} ({m}, {n} msgs)" for t, (m, n) in sorted(topics.items())) or "none"


def _check_mapping(path: Path, mapping: dict[str, Any]) -> dict[str, Any]:
    unknown = set(mapping) - MAPPING_KEYS
    if unknown:
        raise input_error(
            path,
            None,
            f"mapping has unknown keys {sorted(unknown)}; allowed: {sorted(MAPPING_KEYS)}",
        )
    kind = mapping.get("type", "auto")
    if kind not in ("auto", "tf", "pose", "joint_state"):
        raise input_error(path, None, f"mapping type {kind!r}: use tf, pose, joint_state or auto")
    joints = mapping.get("joints") or {}
    if not isinstance(joints, dict):
        raise input_error(path, None, "mapping 'joints' must be a dict: joint name -> frame/topic")
    return mapping


def read_ros(path: Path | str, mapping: dict[str, Any] | None, fps: float | None):
    """Read a bag or MCAP file; returns a Motion (tf, pose) or a RobotTrajectory (joint_state)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    mapping = _check_mapping(path, mapping or {})
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as e:  # noqa: BLE001 -- rosbags raises many unrelated types here
        raise input_error(path, None, f"cannot open as a ROS bag / MCAP file: {e}") from None
    try:
        kind = mapping.get("type", "auto")
        types = {c.msgtype for c in reader.connections if c.msgcount > 0}
        if kind == "auto":
            if types & set(TF_TYPES):
                kind = "tf"
            elif JOINT_STATE_TYPE in types:
                kind = "joint_state"
            elif POSE_TYPE in types:
                kind = "pose"
            else:
                raise input_error(
                    path,
                    None,
                    "no TF, PoseStamped or JointState messages; the file holds: "
                    + _listing(reader),
                )
        if kind == "tf":
            return _read_tf(path, reader, mapping, fps)
        if kind == "pose":
            return _read_pose(path, reader, mapping, fps)
        return _read_joint_state(path, reader, mapping, fps)
    finally:
        reader.close()


def _pick_fps(fps: float | None, times_ns: np.ndarray) -> float:
    if fps is not None:
        return float(fps)
    step_s = float(np.median(np.diff(times_ns))) * 1e-9 if times_ns.size > 1 else 0.0
    return nominal_rate(round(1.0 / step_s, 3)) if step_s > 0 else 30.0


def _sorted_unique(times_ns: np.ndarray, *arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    order = np.argsort(times_ns, kind="stable")
    t = times_ns[order]
    keep = np.concatenate(([True], np.diff(t) > 0))  # the first sample of a repeated stamp
    return (t[keep], *(a[order][keep] for a in arrays))


def _read_tf(path: Path, reader: Any, mapping: dict[str, Any], fps: float | None) -> Motion:
    conns = [c for c in reader.connections if c.msgtype in TF_TYPES]
    if not conns or sum(c.msgcount for c in conns) == 0:
        raise input_error(path, None, "no TF messages; the file holds: " + _listing(reader))
    raw: dict[str, list[tuple[str, int, tuple[float, ...]]]] = {}
    static: set[str] = set()
    for conn, log_ns, data in reader.messages(connections=conns):
        msg = reader.deserialize(data, conn.msgtype)
        for tr in msg.transforms:
            t, r = tr.transform.translation, tr.transform.rotation
            sample = (t.x, t.y, t.z, r.w, r.x, r.y, r.z)
            raw.setdefault(tr.child_frame_id, []).append(
                (tr.header.frame_id, _stamp_ns(tr.header, log_ns), sample)
            )
            if conn.topic.endswith("tf_static"):
                static.add(tr.child_frame_id)
    tracks: dict[str, Track] = {}
    for child, samples in raw.items():
        parents = {s[0] for s in samples}
        if len(parents) > 1:
            raise input_error(
                path, None, f"TF frame {child!r} has several parents {sorted(parents)}"
            )
        times = np.array([s[1] for s in samples], dtype=np.int64)
        vals = np.array([s[2] for s in samples])
        t, v = _sorted_unique(times, vals)
        tracks[child] = Track(samples[0][0], t, v[:, :3], quat.normalize(v[:, 3:]))
    joints_map: dict[str, str] = mapping.get("joints") or {c: c for c in tracks}
    missing = [f for f in joints_map.values() if f not in tracks]
    if missing:
        raise input_error(
            path,
            None,
            f"mapping names TF frames {missing} that the file does not have; child frames in"
            f" the file: {sorted(tracks)}",
        )
    frame_to_joint = {f: j for j, f in joints_map.items()}
    parent_joint = {j: frame_to_joint.get(tracks[f].parent) for j, f in joints_map.items()}
    return _assemble(path, "tf", joints_map, parent_joint, tracks, static, fps, local=True)


def _read_pose(path: Path, reader: Any, mapping: dict[str, Any], fps: float | None) -> Motion:
    joints = mapping.get("joints") or {}
    pose_topics = sorted({c.topic for c in reader.connections if c.msgtype == POSE_TYPE})
    if not joints:
        raise input_error(
            path,
            None,
            "pose mapping needs 'joints: {name: {topic: ..., parent: ...}}'; PoseStamped topics"
            f" in the file: {pose_topics or 'none'}",
        )
    joints_map, parent_joint = {}, {}
    for name, spec in joints.items():
        spec = {"topic": spec} if isinstance(spec, str) else dict(spec)
        joints_map[name] = spec.get("topic")
        parent_joint[name] = spec.get("parent")
        if parent_joint[name] is not None and parent_joint[name] not in joints:
            raise input_error(
                path, None, f"joint {name!r}: parent {parent_joint[name]!r} is not a mapped joint"
            )
    tracks: dict[str, Track] = {}
    by_topic = {c.topic: c for c in reader.connections}
    for name, topic in joints_map.items():
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            raise input_error(
                path,
                None,
                f"joint {name!r}: no topic {topic!r}; PoseStamped topics in the file: {pose_topics}",
            )
        if conns[0].msgtype != POSE_TYPE:
            raise input_error(
                path,
                None,
                f"topic {topic!r} is {by_topic[topic].msgtype}, expected {POSE_TYPE}",
            )
        times, vals = [], []
        for conn, log_ns, data in reader.messages(connections=conns):
            msg = reader.deserialize(data, conn.msgtype)
            p, r = msg.pose.position, msg.pose.orientation
            times.append(_stamp_ns(msg.header, log_ns))
            vals.append((p.x, p.y, p.z, r.w, r.x, r.y, r.z))
        if not times:
            raise input_error(path, None, f"topic {topic!r} has no messages")
        t, v = _sorted_unique(np.array(times, dtype=np.int64), np.array(vals))
        tracks[topic] = Track("world", t, v[:, :3], quat.normalize(v[:, 3:]))
    return _assemble(path, "pose", joints_map, parent_joint, tracks, set(), fps, local=False)


def _assemble(
    path: Path,
    kind: str,
    joints_map: dict[str, str],
    parent_joint: dict[str, str | None],
    tracks: dict[str, Track],
    static: set[str],
    fps: float | None,
    local: bool,
) -> Motion:
    """Order joints root-first, resample every track, build offsets and local rotations."""
    roots = [j for j, p in parent_joint.items() if p is None]
    if len(roots) != 1:
        raise input_error(
            path,
            None,
            f"{kind}: the mapped joints must form one tree, found roots {roots}"
            + ("" if local else " (give each non-root joint a 'parent')"),
        )
    # Depth-first, children in mapping order: a BVH written to TF comes back in file order.
    kids = {j: [k for k, p in parent_joint.items() if p == j] for j in joints_map}
    order: list[str] = []
    stack = [roots[0]]
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(kids[j]))
    if len(order) != len(joints_map):
        raise input_error(
            path, None, f"{kind}: joints {sorted(set(joints_map) - set(order))} form a cycle"
        )
    moving = [joints_map[j] for j in order if tracks[joints_map[j]].times_ns.size > 1]
    if not moving:
        raise input_error(path, None, f"{kind}: every mapped frame has a single sample; no motion")
    t0 = max(int(tracks[f].times_ns[0]) for f in moving)
    t1 = min(int(tracks[f].times_ns[-1]) for f in moving)
    if t1 <= t0:
        raise input_error(path, None, f"{kind}: the mapped frames' time ranges do not overlap")
    root_times = tracks[joints_map[roots[0]]].times_ns
    rate = _pick_fps(fps, root_times if root_times.size > 1 else tracks[moving[0]].times_ns)
    grid_s = uniform_grid(0.0, (t1 - t0) * 1e-9, rate)
    n, nj = grid_s.size, len(order)
    pos, rot, gaps = np.empty((n, nj, 3)), np.empty((n, nj, 4)), {}
    for k, j in enumerate(order):
        tr = tracks[joints_map[j]]
        ts = (tr.times_ns - t0) * 1e-9
        query = snap_to_samples(grid_s, ts, STAMP_RESOLUTION_S)
        pos[:, k], rot[:, k] = interpolate(ts, tr.positions, tr.rotations, query)
        g = find_gaps(ts)
        if g:
            gaps[j] = g
    parents = np.array([-1] + [order.index(parent_joint[j]) for j in order[1:]])
    if local:  # TF: already parent-relative
        local_rot, trans = rot, pos
    else:  # PoseStamped: world poses -> parent-relative
        par = parents[1:]
        inv = quat.conjugate(rot[:, par])
        local_rot = rot.copy()
        local_rot[:, 1:] = quat.multiply(inv, rot[:, 1:])
        trans = pos.copy()
        trans[:, 1:] = quat.rotate(inv, pos[:, 1:] - pos[:, par])
    offsets = trans.mean(axis=0)
    offsets[0] = 0.0
    deviation = np.abs(trans[:, 1:] - offsets[1:]).max(axis=(0, 2)) if nj > 1 else np.zeros(0)
    provenance = {
        "source": str(path),
        "format": f"ros_{kind}",
        "units": "m",
        "up_axis": "z",
        "forward_axis": "x",
        "fps_file": None,
        "start_time_ns": t0,
        "frames_file": n,
        "frame_range": [0, n],
        "frames": {j: joints_map[j] for j in order},
        "static_frames": sorted(j for j in order if joints_map[j] in static),
        "gaps_s": gaps,
        "translation_dropped_m": {
            order[k + 1]: float(d) for k, d in enumerate(deviation) if d > 1e-9
        },
    }
    return Motion(rate, tuple(order), parents, offsets, pos[:, 0], local_rot, provenance)


def _read_joint_state(
    path: Path, reader: Any, mapping: dict[str, Any], fps: float | None
) -> RobotTrajectory:
    topics = sorted({c.topic for c in reader.connections if c.msgtype == JOINT_STATE_TYPE})
    topic = mapping.get("topic")
    if topic is None:
        if len(topics) != 1:
            raise input_error(
                path,
                None,
                f"need mapping 'topic:' to pick a JointState topic; found {topics or 'none'};"
                f" the file holds: {_listing(reader)}",
            )
        topic = topics[0]
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        raise input_error(path, None, f"no topic {topic!r}; the file holds: {_listing(reader)}")
    if conns[0].msgtype != JOINT_STATE_TYPE:
        raise input_error(
            path, None, f"topic {topic!r} is {conns[0].msgtype}, expected {JOINT_STATE_TYPE}"
        )
    times, rows, names = [], [], None
    for conn, log_ns, data in reader.messages(connections=conns):
        msg = reader.deserialize(data, conn.msgtype)
        if names is None:
            names = list(msg.name)
        if len(msg.position) != len(msg.name):
            raise input_error(
                path,
                None,
                f"{topic}: a JointState has {len(msg.name)} names and"
                f" {len(msg.position)} positions",
            )
        index = {n: i for i, n in enumerate(msg.name)}
        if any(n not in index for n in names):
            raise input_error(path, None, f"{topic}: joint names change between messages")
        times.append(_stamp_ns(msg.header, log_ns))
        rows.append([msg.position[index[n]] for n in names])
    if not times or not names:
        raise input_error(path, None, f"topic {topic!r} has no JointState messages")
    wanted: dict[str, str] = mapping.get("joints") or {n: n for n in names}
    missing = [b for b in wanted.values() if b not in names]
    if missing:
        raise input_error(
            path, None, f"mapping names joints {missing} not in {topic}; it has {names}"
        )
    t, q = _sorted_unique(np.array(times, dtype=np.int64), np.array(rows, dtype=float))
    if not np.all(np.isfinite(q)):
        raise input_error(path, None, f"{topic}: non-finite joint positions")
    rate = _pick_fps(fps, t)
    ts = (t - t[0]) * 1e-9
    grid = snap_to_samples(uniform_grid(0.0, float(ts[-1]), rate), ts, STAMP_RESOLUTION_S)
    cols = [names.index(b) for b in wanted.values()]
    qj = (
        np.stack([np.interp(grid, ts, q[:, c]) for c in cols], axis=1)
        if t.size > 1
        else q[:1, cols]
    )
    base = np.zeros((qj.shape[0], 7))
    base[:, 3] = 1.0  # base pose unknown: origin, identity orientation (wxyz)
    return RobotTrajectory(
        fps=rate,
        joint_names=tuple(wanted),
        qpos=np.concatenate((base, qj), axis=1),
        base_known=False,
        provenance={
            "source": str(path),
            "format": "ros_joint_state",
            "topic": topic,
            "start_time_ns": int(t[0]),
            "gaps_s": find_gaps(ts),
            "frame_range": [0, int(qj.shape[0])],
        },
    )
