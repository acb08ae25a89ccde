"""Retargeting convergence as a result: window statuses and retries, constraint-family
violations, recorded repairs, the failing task, the three solver backends, the stress-set
motion edits. Real data: short slices of the shipped clips."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from runner.errors import StageError
from runner.stage import Inputs
from stages.ingest.stage import IngestStage
from stages.motion import Motion, load_motion, save_motion
from stages.robot import load_robot

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "datasets"


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Motion:
    d = tmp_path_factory.mktemp("131_03")
    IngestStage().run(Inputs(item="c", paths={"c": DATA / "cmu/bvh/131_03.bvh"}, root=ROOT),
                      IngestStage.Params(drop_tpose=True), d)  # fmt: skip
    return load_motion(d)


def _slice(m: Motion, start: int, n: int) -> Motion:
    return m.replace(
        root_pos=m.root_pos[start : start + n], rotations=m.rotations[start : start + n]
    )


def _run_stage(m: Motion, tmp_path: Path, **params) -> tuple[Path, dict]:  # noqa: ANN003
    from stages.retarget.stage import RetargetStage

    src, out = tmp_path / "in", tmp_path / "out"
    save_motion(m, src)
    out.mkdir()
    RetargetStage().run(Inputs(item="c", paths={"c": src}, root=ROOT),
                        RetargetStage.Params(**params), out)  # fmt: skip
    return out, json.loads((out / "metrics.json").read_text())


def test_metrics_report_convergence_per_window(clip: Motion, tmp_path: Path) -> None:
    """The Contract keys; windows overlap so the clip has several; every family's largest
    violation is within its tolerance and the repairs after the solve are below theirs."""
    from stages.retarget.solver.constraints import FAMILIES

    _, m = _run_stage(_slice(clip, 0, 4 * 160), tmp_path, robot="unitree_g1", window=60,
                      overlap=20)  # fmt: skip
    assert m["converged"] is True and m["windows"] == len(m["window_status"]) >= 3
    assert set(m["window_status"]) == {"converged"} and "ipopt_status" not in m
    # window 1 commits 60 - (20 - 3) frames; window 2 starts 3 held frames before that
    assert m["window_frames"][:2] == [[0, 60], [40, 100]]
    assert set(m["max_violation"]) == {"ground_m", "velocity_ratio", "position_rad", "stance_m",
                                       "zmp_m", "self_collision_m"}  # fmt: skip
    assert m["max_violation"]["zmp_m"] == 0.0  # the family is off with dynamics: none
    for f in FAMILIES:
        assert 0.0 <= m["max_violation"][f.key] <= f.tolerance
    assert 0.0 <= m["post_lift_m"] <= 1e-3 and 0.0 <= m["post_clip_rad"] <= 1e-4
    assert m["post_lift_frames"] == 0 and m["post_clip_values"] == 0
    assert m["solver_iterations"] == sum(m["window_iterations"]) > 0


def test_unconverged_window_fails_the_task_in_one_line(clip: Motion, tmp_path: Path) -> None:
    """IPOPT held to 1 iteration cannot converge even with the retries: the task fails with
    one line naming the window frames, the status and the violated families; with
    allow_unconverged the result is written and marked."""
    m = _slice(clip, 200, 4 * 40)
    with pytest.raises(StageError) as err:
        _run_stage(m, tmp_path / "a", robot="unitree_g1", solver="ipopt",
                   ipopt={"ipopt.max_iter": 1})  # fmt: skip
    msg = str(err.value)
    assert "\n" not in msg and "window frames 0-39 ended max_iter" in msg
    assert "more_iterations, reinitialised" in msg and "allow_unconverged: true" in msg
    assert not (tmp_path / "a" / "out" / "trajectory.npz").exists()
    out, met = _run_stage(m, tmp_path / "b", robot="unitree_g1", solver="ipopt",
                          ipopt={"ipopt.max_iter": 1}, allow_unconverged=True)  # fmt: skip
    assert met["converged"] is False and met["window_status"] == ["max_iter"]
    assert met["window_retries"] == [["more_iterations", "reinitialised"]]
    assert (out / "trajectory.npz").is_file()


@pytest.mark.parametrize("robot_name", ["unitree_g1"])
def test_three_backends_solve_the_same_nlp(clip: Motion, robot_name: str) -> None:
    """banded, fatrop and ipopt from the same warm start on a real clip: each converges
    with every constraint family held; the two interior-point solvers reach the same
    solution; the banded objective is within 2 % of theirs."""
    from stages.retarget.solve import retarget_nlp

    robot = load_robot(robot_name)
    m = _slice(clip, 200, 4 * 45)
    res = {s: retarget_nlp(m, robot, 30.0, solver=s) for s in ("banded", "fatrop", "ipopt")}
    for r in res.values():
        assert r.converged, [w.status for w in r.windows]
    q_f, q_i = res["fatrop"].qpos, res["ipopt"].qpos
    assert np.abs(q_f - q_i).max() < 5e-3
    assert abs(res["fatrop"].objective - res["ipopt"].objective) < 1e-3 * res["ipopt"].objective
    assert res["banded"].objective < 1.02 * res["ipopt"].objective


def test_repair_metrics_count_what_exceeds_the_tolerance() -> None:
    from stages.retarget.solve import Repair

    lift = np.array([0.0, 5e-4, 2e-3, 0.0])
    clip = np.zeros((4, 3))
    clip[1, 2], clip[3, 0] = 5e-5, 0.02
    m = Repair(lift, clip).metrics(("a", "b", "c"))
    assert m["post_lift_m"] == 2e-3 and m["post_lift_frames"] == 1
    assert m["post_clip_rad"] == 0.02 and m["post_clip_values"] == 1
    assert m["post_clip_joints"] == {"a": 0.02, "c": 5e-5}


def test_banded_reports_a_stall_apart_from_max_iter() -> None:
    """A window whose merit cannot decrease (NaN targets: every trial step is rejected)
    ends ``stalled`` after one iteration, not ``max_iter`` after 80."""
    from stages.retarget.compiled import compiled_frame_model
    from stages.retarget.solver.banded import Banded
    from stages.retarget.solver.problem import Window

    robot = load_robot("unitree_g1")
    fm = compiled_frame_model(robot)
    w, lim = 8, robot.limits
    X = np.zeros((w, fm.nx))
    X[:, 2], X[:, 6:] = 0.8, robot.rest_pose
    P = np.zeros((w, fm.n_param))
    P[:, 0], P[:, 4:] = 1.0, np.nan
    lower = np.concatenate([np.full(6, -np.inf), lim.lower_rad])
    upper = np.concatenate([np.full(6, np.inf), lim.upper_rad])
    win = Window(P, np.ones(fm.nx), lower, upper, np.full(fm.nx - 6, 0.1), fm.ground_lower_m,
                 np.zeros((w - 1, 2), bool), 0)  # fmt: skip
    _, _, info = Banded(fm).solve(win, X, None)
    assert info.status == "stalled" and info.iterations == 1


def test_motion_edits_are_exact(clip: Motion) -> None:
    """Mirroring: world positions = the partner joints' positions reflected (y -> -y),
    twice = the original; reversal and 2x speed-up index the frames; splicing moves each
    part to start where the last ended."""
    from stages.motion.transforms import mirror, reverse, side_partners, speed_up, splice

    m = _slice(clip, 0, 200)
    p = m.positions()
    partner = side_partners(m.joint_names)
    assert m.joint_names[partner[m.index("LeftWrist")]] == "RightWrist"
    assert partner[m.index("lowerback")] == m.index("lowerback")
    assert np.allclose(mirror(m).positions(), p[:, partner] * [1, -1, 1], atol=1e-12)
    assert np.allclose(mirror(mirror(m)).positions(), p, atol=1e-12)
    assert np.allclose(reverse(m).positions(), p[::-1], atol=1e-12)
    assert np.allclose(speed_up(m, 2).positions(), p[::2], atol=1e-12)
    s = splice([m, reverse(m)])
    assert s.n_frames == 400 and np.allclose(s.root_pos[200, :2], m.root_pos[-1, :2])


@pytest.mark.parametrize("robot_name", ["qinglong", "unitree_g1"])
def test_stress_edits_converge_with_every_constraint_held(
    clip: Motion, tmp_path: Path, robot_name: str
) -> None:
    """A stress-set motion (131_03 mirrored, reversed and sped up 2x, spliced onto itself:
    an abrupt pose change mid-clip) through the stage: converged, no frame more than 1 cm
    under the floor, no velocity or position violation."""
    from stages.motion.transforms import mirror, reverse, speed_up, splice

    a = _slice(clip, 0, 4 * 60)
    m = splice([speed_up(mirror(reverse(a)), 2), a])
    _, met = _run_stage(m, tmp_path, robot=robot_name)
    assert met["converged"] is True and met["frames"] == 90
    assert met["penetration_frames_pct"] == 0.0
    assert met["velocity_violations"] == 0 and met["limit_violations"] == 0
