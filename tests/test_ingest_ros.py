"""ROS / MCAP ingest: round trips through our writers, the real bags, JointState, resampling."""

from pathlib import Path

import numpy as np
import pytest

from runner.errors import StageError
from runner.stage import Inputs
from stages.ingest.bvh_motion import read_bvh
from stages.ingest.resample import find_gaps, resample_samples, snap_to_samples, trim
from stages.ingest.ros import read_ros
from stages.ingest.stage import IngestStage
from stages.motion import quat
from stages.rosio.motion import write_joint_states, write_mcap, write_rosbag2
from stages.trajectory import load_trajectory

DATA = Path(__file__).resolve().parents[1] / "datasets"
BAGS = DATA / "bags"


@pytest.fixture(scope="module")
def clip():
    m = read_bvh(DATA / "cmu/bvh/131_03.bvh", drop_tpose=True)
    return trim(m, end_frame=40)


@pytest.mark.parametrize("container", ["mcap", "sqlite3", "rosbag2_mcap", "pose"])
def test_round_trip_equals_bvh_ingest(tmp_path, clip, container):
    mapping = None
    if container == "mcap":
        path = write_mcap(clip, tmp_path / "clip.mcap")
    elif container == "pose":
        path = write_mcap(clip, tmp_path / "clip.mcap", mode="pose")
        names = clip.joint_names
        mapping = {
            "type": "pose",
            "joints": {
                n: {"topic": f"/pose/{n}", "parent": names[clip.parents[j]] if j else None}
                for j, n in enumerate(names)
            },
        }
    else:
        storage = "sqlite3" if container == "sqlite3" else "mcap"
        path = write_rosbag2(clip, tmp_path / "bag", storage=storage)
    back = read_ros(path, mapping, fps=clip.fps)
    assert back.joint_names == clip.joint_names and back.n_frames == clip.n_frames
    np.testing.assert_array_equal(back.parents, clip.parents)
    np.testing.assert_allclose(back.positions(), clip.positions(), atol=1e-6)
    np.testing.assert_allclose(back.offsets, clip.offsets, atol=1e-9)
    assert back.provenance["gaps_s"] == {}


def test_mcap_has_skeleton_description(tmp_path, clip):
    from mcap.reader import make_reader

    path = write_mcap(clip, tmp_path / "clip.mcap")
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic for c in summary.channels.values()}
        schemas = {s.name: s.encoding for s in summary.schemas.values()}
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert topics == {"/tf", "/skeleton"}
    assert schemas["tf2_msgs/msg/TFMessage"] == "ros2msg"
    assert '"Hips"' in meta["skeleton"]["joint_names"]


def test_real_ros1_legacy_tf_same_across_compressions():
    mapping = {"type": "tf", "joints": {"turtle1": "turtle1", "carrot": "carrot"}}
    ref = read_ros(BAGS / "ros1/rosbagjs_example.bag", mapping, fps=50.0)
    for name in ("rosbagjs_example-lz4.bag", "rosbagjs_example-bz2.bag"):
        other = read_ros(BAGS / "ros1" / name, mapping, fps=50.0)
        np.testing.assert_array_equal(other.root_pos, ref.root_pos)
    assert ref.joint_names == ("turtle1", "carrot")
    assert ref.provenance["static_frames"] == ["carrot"]
    assert ref.root_pos[:, :2].min() > 0 and ref.root_pos[:, :2].max() < 11.1  # turtlesim field


def test_real_evo_ros1_and_ros2_sqlite_agree():
    a = read_ros(BAGS / "ros1/evo_tf_example.bag", None, fps=10.0)
    b = read_ros(BAGS / "ros2_sqlite3/evo_tf_example", None, fps=10.0)
    assert a.joint_names == ("base_footprint", "base_link")
    np.testing.assert_allclose(a.positions(), b.positions(), atol=1e-12)


def test_real_pose_topic_gaps_reported():
    m = read_ros(
        BAGS / "ros1/evo_ROS_example.bag", {"type": "pose", "joints": {"gt": "S-PTAM"}}, fps=10.0
    )
    assert m.joint_names == ("gt",) and m.n_frames > 100
    # Reference: the S-PTAM stamps read with rosbags directly; a gap is a step longer than
    # 1.5 x the median step (docs/ingest.md). S-PTAM drops frames: 115 such steps.
    from rosbags.highlevel import AnyReader

    with AnyReader([BAGS / "ros1/evo_ROS_example.bag"]) as reader:
        conns = [c for c in reader.connections if c.topic == "S-PTAM"]
        stamps = []
        for conn, _, raw in reader.messages(connections=conns):
            stamp = reader.deserialize(raw, conn.msgtype).header.stamp
            stamps.append(stamp.sec * 10**9 + stamp.nanosec)
    steps_s = np.diff(np.sort(stamps)) * 1e-9
    long_steps = np.sort(steps_s[steps_s > 1.5 * np.median(steps_s)])
    gaps = m.provenance["gaps_s"]["gt"]
    assert len(gaps) == long_steps.size == 115
    np.testing.assert_allclose(np.sort([b - a for a, b in gaps]), long_steps, atol=1e-9)


def test_resampling_slerp_is_exact_for_constant_rate_turn():
    rng = np.random.default_rng(0)
    times = np.sort(rng.uniform(0, 2.0, 80))
    times[0], times[-1] = 0.0, 2.0
    omega = 1.3  # rad/s about z
    rot = quat.from_axis_angle(np.array([0, 0, 1.0]), omega * times)
    pos = np.stack([times, 2 * times, 0 * times], -1)  # linear motion: exact too
    out = resample_samples(times, pos, rot, fps=25.0)
    assert out.times_s.size == 51
    ref = quat.from_axis_angle(np.array([0, 0, 1.0]), omega * out.times_s)
    np.testing.assert_allclose(quat.canonical(out.rotations), quat.canonical(ref), atol=1e-12)
    np.testing.assert_allclose(out.positions[:, 1], 2 * out.times_s, atol=1e-12)
    assert find_gaps(np.array([0, 0.1, 0.2, 0.6, 0.7])) == [(0.2, 0.6)]


def test_stamps_within_their_resolution_of_the_grid_are_taken_as_recorded():
    """Stamps rounded to whole nanoseconds are the grid times: no interpolation weight;
    a stamp a microsecond off the grid is a different instant and is interpolated."""
    grid = np.arange(500) / 100.0
    stamps_s = np.round(grid * 1e9) * 1e-9
    np.testing.assert_array_equal(snap_to_samples(grid, stamps_s, 1e-9), stamps_s)
    late = stamps_s + 1e-6
    np.testing.assert_array_equal(snap_to_samples(grid, late, 1e-9), grid)


def test_joint_state_becomes_trajectory(tmp_path):
    t_s = np.linspace(0, 2, 201) + np.r_[0, np.full(199, 1e-4), 0]
    q = np.stack([np.sin(t_s), 0.5 * t_s], -1)
    bag = write_joint_states(
        tmp_path / "js.mcap", (1e9 * (1 + t_s)).astype(np.int64), ["knee", "hip"], q
    )
    out = tmp_path / "out"
    params = IngestStage.Params(
        fps=50.0, mapping={"joints": {"hip_pitch": "hip"}}, robot="qinglong"
    )
    IngestStage().run(Inputs(item="js", paths={"js": bag}, root=tmp_path), params, out)
    assert not (out / "motion.npz").exists()
    traj = load_trajectory(out)
    assert traj.joint_names == ("hip_pitch",) and traj.fps == 50.0
    grid = np.arange(traj.n_frames) / 50.0
    np.testing.assert_allclose(traj.qpos[:, 7], 0.5 * grid, atol=1e-9)
    np.testing.assert_array_equal(
        traj.qpos[:, :7], np.tile([0, 0, 0, 1, 0, 0, 0], (traj.n_frames, 1))
    )
    assert traj.robot == "qinglong" and not traj.base_known


def test_mapping_naming_unknown_frame_lists_file_frames():
    with pytest.raises(StageError, match=r"does not have; child frames in the file: \['carrot'"):
        read_ros(BAGS / "ros1/rosbagjs_example-lz4.bag", {"joints": {"hips": "pelvis"}}, None)


def test_wrong_message_type_and_no_motion_topics():
    with pytest.raises(StageError, match="is tf2_msgs/msg/TFMessage, expected geometry_msgs"):
        read_ros(
            BAGS / "ros2_sqlite3/evo_tf_example", {"type": "pose", "joints": {"a": "/tf"}}, None
        )
    with pytest.raises(StageError, match=r"no TF, PoseStamped or JointState.*/topic \(std_msgs"):
        read_ros(BAGS / "ros2_mcap/rosbag2_talker", None, None)


def test_empty_bag_is_an_error(tmp_path):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    with Writer(tmp_path / "empty", version=8) as w:
        w.add_connection(
            "/tf", "tf2_msgs/msg/TFMessage", typestore=get_typestore(Stores.ROS2_HUMBLE)
        )
    with pytest.raises(StageError, match=r"empty: no TF messages; the file holds: /tf \(tf2_msgs"):
        read_ros(tmp_path / "empty", {"type": "tf"}, None)
