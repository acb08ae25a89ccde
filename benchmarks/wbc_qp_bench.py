"""Benchmark: the whole-body controller's QP, solved as the controller does
(``stages/validate/wbc_qp.py``: DAQP) beside proxsuite as it did before (dense, warm-started
from the last step, ``eps_abs`` 1e-6), on the same sequences of QPs.

The QPs are those of the stored reference runs (``tests/fixtures/wbc/*.npz``: G1 and
Qinglong walking) and of G1 standing with both shoulders swinging (``--standing-s``
seconds, the closed loop run here), replayed open loop through the current controller. Per
solver: CPU us per QP (this process, ``time.process_time``, median of ``--repeats``
passes) and the distance of the joint torques from those of the exact optimum, median /
p95 / max in N m. Prints a table and one JSON line.

    OMP_NUM_THREADS=1 nice -n 5 python benchmarks/wbc_qp_bench.py [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from wbc_reference import CASES, FIXTURES, controller_for, record, trajectory_of  # noqa: E402

from stages.robot import load_robot  # noqa: E402
from stages.robot.qp_solver import load_proxsuite  # noqa: E402
from stages.trajectory import RobotTrajectory  # noqa: E402
from stages.validate.placement import standing_trajectory  # noqa: E402
from stages.validate.wbc_qp import WbcQp  # noqa: E402

SHOULDERS = ("left_shoulder_pitch_joint", "right_shoulder_pitch_joint")


def standing_run(seconds: float) -> dict[str, np.ndarray]:
    """A closed-loop G1 run (``wbc_reference.record``): standing, shoulders swinging."""
    robot = load_robot("unitree_g1")
    base = standing_trajectory(robot, seconds, fps=100.0)
    t = np.arange(base.n_frames) / base.fps
    qpos = base.qpos.copy()
    for name in SHOULDERS:
        qpos[:, 7 + robot.joint_index(name)] += 0.6 * np.sin(2 * np.pi * 0.5 * t)
    return record(robot.name, RobotTrajectory(100.0, robot.joint_names, qpos, robot.name))


def qp_sequence(ref: dict[str, np.ndarray]) -> tuple[list[tuple[np.ndarray, ...]], object]:
    """Every step's QP ``(H, g, A, b, C, l, u, h_j)`` of a run replayed open loop."""
    robot = load_robot(str(ref["robot"]))
    _, _, ctrl = controller_for(robot, trajectory_of(ref))
    seq = []
    for k in range(len(ref["tau"])):
        ctrl.step(k, ref["in_qpos"][k], ref["in_qvel"][k], ref["in_touching"][k])
        seq.append((*(a.copy() for a in ctrl.qp_problem()), ctrl.h[6:].copy()))
    return seq, ctrl


def run_proxsuite(seq):
    proxsuite = load_proxsuite()
    H, _, A, _, C, *_ = seq[0]
    qp = proxsuite.proxqp.dense.QP(H.shape[0], A.shape[0], C.shape[0])
    qp.settings.eps_abs = 1e-6  # the controller's settings before wbc_qp.py
    qp.settings.max_iter = 200
    qp.settings.eps_primal_inf = 1e-12
    out = []
    for k, (H, g, A, b, C, l, u, _) in enumerate(seq):
        c0 = time.process_time()
        if k == 0:
            qp.init(H, g, A, b, C, l, u)
            qp.solve()
            qp.settings.initial_guess = (
                proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            )
        else:
            qp.update(H, g, A, b, C, l, u)
            qp.solve()
        dt = time.process_time() - c0
        ok = qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        out.append((dt, qp.results.x.copy() if ok else None))
    return out


def run_wbc_qp(seq):
    H, _, A, _, C, *_ = seq[0]
    solver = WbcQp(H.shape[0], A.shape[0], C.shape[0])
    arrays = solver.problem()
    out = []
    for qp in seq:
        for dst, src in zip(arrays, qp):  # the controller writes these in place
            dst[:] = src
        c0 = time.process_time()
        x = solver.solve()
        out.append((time.process_time() - c0, None if x is None else x.copy()))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None, help="also write the rows to this file")
    ap.add_argument("--repeats", type=int, default=3, help="timed passes per solver (median)")
    ap.add_argument("--standing-s", type=float, default=2.0, help="length of the standing run")
    args = ap.parse_args()
    runs = {}
    for case in sorted(CASES):
        with np.load(FIXTURES / f"{case}.npz") as z:
            runs[case] = {k: z[k] for k in z.files}
    runs["g1_standing_arm_sine"] = standing_run(args.standing_s)
    rows = []
    for case, ref in runs.items():
        seq, ctrl = qp_sequence(ref)
        nj = ctrl.nv - 6
        exact = run_wbc_qp(seq)  # DAQP: the exact optimum

        def torques(k, x, seq=seq, nj=nj):
            return seq[k][4][:nj] @ x + seq[k][7]

        for name, run in (
            ("proxsuite (before)", run_proxsuite),
            ("wbc_qp: daqp (now)", run_wbc_qp),
        ):
            passes = [run(seq) for _ in range(args.repeats)]
            us = float(np.median([1e6 * sum(t for t, _ in p) / len(p) for p in passes]))
            err = np.array(
                [
                    np.abs(torques(k, x) - torques(k, exact[k][1])).max()
                    if x is not None and exact[k][1] is not None
                    else np.nan
                    for k, (_, x) in enumerate(passes[0])
                ]
            )
            rows.append(
                {
                    "case": case,
                    "solver": name,
                    "qps": len(seq),
                    "us_per_qp_cpu": round(us, 1),
                    "failed": int(sum(x is None for _, x in passes[0])),
                    "torque_err_median_nm": float(np.nanmedian(err)),
                    "torque_err_p95_nm": float(np.nanpercentile(err, 95)),
                    "torque_err_max_nm": float(np.nanmax(err)),
                }
            )
    cols = ["case", "solver", "qps", "us_per_qp_cpu", "failed", "torque_err_median_nm", "torque_err_p95_nm", "torque_err_max_nm"]  # fmt: skip
    print(" | ".join(cols))
    for r in rows:
        print(" | ".join(f"{r[c]:.1e}" if c.startswith("torque") else str(r[c]) for c in cols))
    print(json.dumps({"wbc_qp_bench": rows}))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
