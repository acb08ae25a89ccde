"""Skeleton roles (stages/motion/skeleton.py): one vocabulary and one detection rule for
features, retarget and synthesis, checked on every shipped skeleton."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from runner.stage import Inputs
from stages.ingest.stage import IngestStage
from stages.motion import load_motion
from stages.motion.skeleton import (
    FAMILIES,
    FEATURE_ROLES,
    RETARGET_ROLES,
    ROLES,
    SkeletonError,
    detect_family,
    map_skeleton,
)

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "datasets"
BANDAI = DATA / "bandai" / "dataset-2_wave-left-hand_normal_001.bvh"


def test_every_family_table_uses_the_one_vocabulary_and_detects_itself():
    for fam in FAMILIES:
        assert set(fam.joints) <= set(ROLES), fam.name
        assert set(RETARGET_ROLES) | set(FEATURE_ROLES) <= set(fam.joints), fam.name
        assert detect_family(list(fam.joints.values())).name == fam.name
        # a namespace prefix (Mixamo's ``mixamorig:``) does not change the answer
        prefixed = [f"ns:{j}" for j in fam.joints.values()]
        smap = map_skeleton(prefixed, required=RETARGET_ROLES + FEATURE_ROLES)
        assert smap.joints(prefixed)["l_knee"] == f"ns:{fam.joints['l_knee']}"


def test_ambiguous_names_read_in_the_family_of_the_rest_of_the_skeleton():
    """``LeftShoulder`` is the clavicle in Motionbuilder naming, the upper arm in 3dsMax."""
    mb = next(f for f in FAMILIES if f.name == "cmu_bvh_motionbuilder")
    mx = next(f for f in FAMILIES if f.name == "cmu_bvh_3dsmax")
    names = list(mb.joints.values())
    assert map_skeleton(names).joints(names)["l_shoulder"] == "LeftArm"
    names = list(mx.joints.values())
    assert map_skeleton(names).joints(names)["l_shoulder"] == "LeftShoulder"


def test_overrides_complete_an_unknown_skeleton_and_errors_name_the_fix():
    names = ["pelvis_j", "spine_j", "skull_j"]
    with pytest.raises(SkeletonError) as err:
        map_skeleton(names, required=RETARGET_ROLES)
    msg = str(err.value)
    assert "pelvis_j, spine_j, skull_j" in msg and "params skeleton" in msg
    assert map_skeleton(names, {"head": "skull_j"}, required=("head",)).index["head"] == 2
    with pytest.raises(SkeletonError, match="unknown role 'skul'"):
        map_skeleton(names, {"skul": "skull_j"}, required=())
    with pytest.raises(SkeletonError, match="is not a joint"):
        map_skeleton(names, {"head": "nose"}, required=())


def test_the_old_retarget_role_names_still_work_with_a_warning():
    names = ["a", "b"]
    with pytest.warns(FutureWarning, match="'left_knee' is deprecated"):
        smap = map_skeleton(names, {"left_knee": "b"}, required=("l_knee",))
    assert smap.index["l_knee"] == 1


@pytest.fixture(scope="module")
def bandai_motion_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("bandai")
    IngestStage().run(
        Inputs(item="bandai", paths={"bandai": BANDAI}, root=ROOT), IngestStage.Params(), d
    )
    return d


def test_bandai_bvh_works_in_features_as_in_retarget(bandai_motion_dir: Path, tmp_path: Path):
    """The Bandai Namco clip retarget reads: features finds the same roles and computes."""
    from stages.features.stage import FeaturesStage

    m = load_motion(bandai_motion_dir)
    smap = map_skeleton(m.joint_names, required=RETARGET_ROLES + FEATURE_ROLES)
    assert smap.family == "bandai"
    assert smap.joints(m.joint_names)["l_knee"] == "LowerLeg_L"
    FeaturesStage().run(
        Inputs(item="bandai", paths={"bandai": bandai_motion_dir}, root=ROOT),
        FeaturesStage.Params(plot=False),
        tmp_path,
    )
    with np.load(tmp_path / "features.npz", allow_pickle=False) as z:
        info = json.loads(str(z["info"]))
        vector = z["vector"]
    assert info["skeleton_family"] == "bandai"
    assert vector.shape == (m.n_frames, 69) and np.isfinite(vector).all()
    # a standing wave: the COM stays within a hand's width of its mean, at hip height
    com = vector[:, :3]
    assert np.abs(com[:, :2] - com[:, :2].mean(axis=0)).max() < 0.1
    assert 0.7 < com[:, 2].mean() < 1.2


def test_features_joint_map_is_a_deprecated_alias_of_skeleton():
    from stages.features.stage import FeaturesStage

    with pytest.warns(FutureWarning, match="joint_map is deprecated"):
        p = FeaturesStage.Params(joint_map={"head": "Head"})
    assert p.skeleton == {"head": "Head"}
