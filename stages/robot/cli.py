"""``runner robot check NAME [--json]``: print a robot's model agreements and rest-pose check;
``runner robot frames NAME [--json]``: joint origins and axes, collision bounds.

The engine loads this through the ``runner.commands`` entry point (``register``); until
then ``python -m stages.robot.cli check qinglong --json`` runs the same code.
``check`` exits 0 when every agreement is within tolerance and the rest pose is inside the
limits and free of self-collision, 1 when not, 2 when the robot cannot be loaded.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> None:
    """Add the ``robot`` command (with its ``check`` subcommand) to the runner's CLI."""
    robot = subparsers.add_parser("robot", help="robot models: check kinematics agreements")
    sub = robot.add_subparsers(dest="robot_command", required=True)
    check = sub.add_parser(
        "check", help="Pinocchio vs MuJoCo vs CasADi on random in-limit configurations"
    )
    check.add_argument("name", help="robot name under robots/, or a path to a robot.yaml")
    check.add_argument("--json", action="store_true", help="print one JSON object")
    check.add_argument("--configs", type=int, default=100, help="random configurations (>= 100)")
    check.add_argument("--seed", type=int, default=0)
    check.set_defaults(func=run_check)
    frames = sub.add_parser(
        "frames", help="each joint's origin and axis (parent link, base frame); collision bounds"
    )
    frames.add_argument(
        "name",
        help="robot name under robots/, a path to a robot.yaml, or a URDF (no robot.yaml yet)",
    )
    frames.add_argument("--mjcf", type=Path, help="with a URDF: its MJCF, for collision bounds")
    frames.add_argument("--json", action="store_true", help="print one JSON object")
    frames.set_defaults(func=run_frames)


def run_check(args: argparse.Namespace) -> int:
    """Run the cross-checks and print them; the return value is the exit code."""
    from stages.robot import RobotConfigError, load_robot
    from stages.robot.check import run_checks, urdf_mesh_report
    from stages.robot.collision import rest_pose_report

    try:
        robot = load_robot(args.name)
        result = run_checks(robot, n_configs=max(args.configs, 100), seed=args.seed)
        result["rest_pose"] = rest_pose_report(robot)
        result["urdf_meshes"] = urdf_mesh_report(robot)
    except RobotConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result))
    else:
        print(format_table(robot, result))
    return 0 if result["ok"] and result["rest_pose"]["ok"] else 1


def run_frames(args: argparse.Namespace) -> int:
    """Print joint frames and collision bounds; the return value is the exit code."""
    from stages.robot import RobotConfigError, load_robot
    from stages.robot.frames import format_frames, model_frames, robot_frames

    try:
        if args.name.endswith(".urdf"):
            result = model_frames(Path(args.name), args.mjcf)
        else:
            result = robot_frames(load_robot(args.name))
    except (RobotConfigError, ValueError, OSError) as exc:
        print(f"error: {args.name}: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result) if args.json else format_frames(result))
    return 0


def rest_pose_line(rest: dict[str, Any]) -> str:
    """One line: the rest pose against the joint limits and self-collision."""
    limits = (
        "inside the joint limits" if not rest["outside_limits"] else "OUTSIDE the limits: "
        + ", ".join(f"{j} {v:.4f} not in [{lo:.4f}, {hi:.4f}]"
                    for j, (v, lo, hi) in rest["outside_limits"].items())
    )  # fmt: skip
    contacts = (
        "no self-contact"
        if not rest["self_contacts"]
        else "SELF-CONTACT: "
        + ", ".join(f"{p} ({1000 * d:.1f} mm)" for p, d in rest["self_contacts"].items())
    )
    excl = (
        f"; {len(rest['excluded_pairs'])} pair(s) excluded in robot.yaml"
        if rest["excluded_pairs"]
        else ""
    )
    zero = (
        "; touching at q = 0: " + ", ".join(rest["self_contacts_at_zero"])
        if rest["self_contacts_at_zero"] else ""
    )  # fmt: skip
    return f"rest pose: {limits}, {contacts}{excl}{zero}"


def format_table(robot: Any, result: dict[str, Any]) -> str:
    """A readable report: agreements against tolerances, then joints and limits."""
    head = (
        f"robot {result['robot']}: {result['n_joints']} actuated joints,"
        f" {result['n_keypoints']} keypoints, {result['n_configurations']} random configurations,"
        f" {result['n_bodies_compared']} bodies compared with MuJoCo ({result['seconds']} s)"
    )
    lines = [
        head,
        "",
        f"{'agreement':<36}{'max error':>12}{'tolerance':>12}  ok",
    ]
    for key, tol in result["tolerances"].items():
        ok = "yes" if key not in result["failed"] else "NO"
        lines.append(f"{key:<36}{result[key]:>12.2e}{tol:>12.0e}  {ok}")
    lim = robot.limits
    kp, kd = robot.pd_gains
    lines += [
        "",
        f"{'joint':<28}{'lower':>9}{'upper':>9}{'vel':>8}{'torque':>8}{'kp':>7}{'kd':>6}  chain",
    ]
    owner = {j: c for c, js in robot.chain_joints.items() for j in js}
    for i, name in enumerate(robot.joint_names):
        mark = " *" if name in robot.config.limits else ""
        lines.append(
            f"{name + mark:<28}{lim.lower_rad[i]:>9.4f}{lim.upper_rad[i]:>9.4f}"
            f"{lim.velocity_rad_s[i]:>8.2f}{lim.torque_nm[i]:>8.1f}{kp[i]:>7g}{kd[i]:>6g}"
            f"  {owner.get(name, '-')}"
        )
    if robot.config.limits:
        lines.append("* limits overridden in robot.yaml")
    lines.append("")
    rest_ok = result.get("rest_pose", {}).get("ok", True)
    if "rest_pose" in result:
        lines += [rest_pose_line(result["rest_pose"])]
    if "urdf_meshes" in result:
        meshes = result["urdf_meshes"]
        bad = meshes["unresolvable"]
        lines.append(
            f"URDF meshes: {meshes['referenced']} referenced, all found beside the URDF" if not bad
            else f"URDF meshes: {len(bad)} of {meshes['referenced']} not found from the URDF's"
            f" folder (e.g. {bad[0]}): exports and Foxglove will show no meshes; use paths"
            " relative to the URDF (docs/robots.md, 'Adding a robot')"
        )  # fmt: skip
    lines.append("")
    lines.append(
        ("ALL AGREEMENTS WITHIN TOLERANCE" if result["ok"]
         else f"FAILED: {', '.join(result['failed'])}")
        + ("" if rest_ok else "; REST POSE FAILED (see the rest pose line)")
    )  # fmt: skip
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry: ``python -m stages.robot.cli check|frames NAME [--json]``."""
    parser = argparse.ArgumentParser(prog="python -m stages.robot.cli")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(["robot", *argv] if argv[:1] != ["robot"] else argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
