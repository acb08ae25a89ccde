"""Balance of the whole-body controller: a divergent-component-of-motion (DCM) plan and its
tracking law (linear inverted pendulum, Englsberger et al. 2015; Takenaka et al. 2009).

For a centre of mass ``c`` at constant height ``z0`` above the support the horizontal
dynamics are ``c'' = w^2 (c - p)``, ``w = sqrt(g / z0)``, ``p`` the centre of pressure
(ZMP). The DCM ``xi = c + c' / w`` diverges from ``p`` (``xi' = w (xi - p)``) while ``c``
converges to ``xi``: balance is keeping ``xi`` where a ZMP inside the support can hold it.

* **Plan** (once per reference): the reference's own ZMP ``c_ref - c_ref'' / w^2``
  clamped into its support polygon at every step (the stance feet's sole rectangles,
  shrunk), then the DCM integrated backwards from the last instant,
  ``xi_d(k) = p(k) + (xi_d(k+1) - p(k)) exp(-w dt)``: the one bounded DCM that this ZMP
  drives, which anticipates every weight transfer (the DCM moves towards the next stance
  foot before the other lifts). A reference whose ZMP leaves its feet (a kinematic
  retarget) gets the nearest plan the feet can hold; a feasible one is unchanged.
* **Tracking** (every step): ``p_cmd = p_d + (1 + k / w)(xi - xi_d)`` makes the DCM error
  decay at rate ``k``; ``p_cmd`` is clamped into the actual support polygon and the COM
  acceleration the QP is asked for is ``w^2 (c - p_cmd)`` (horizontal): a ZMP the feet
  can produce, so the COM task no longer asks for the impossible when the reference does.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stages.robot.dynamics import GRAVITY_M_S2, closest_point_in_polygon, convex_hull

# the planned ZMP keeps this fraction of each sole half-size (front, back, left, right)
# from the sole's edge, the commanded one (feedback included) this fraction: fractions,
# not metres, so a narrow sole (G1's is 5 cm wide) keeps the same relative authority
PLAN_MARGIN_FRACTION = 0.4
COMMAND_MARGIN_FRACTION = 0.15


class DcmPlan(NamedTuple):
    """The feasible DCM plan at every simulation step (world frame, horizontal)."""

    omega: float  # sqrt(g / z0), 1/s
    zmp: np.ndarray  # (N, 2) planned ZMP p_d
    dcm: np.ndarray  # (N, 2) xi_d
    dcm_rate: np.ndarray  # (N, 2) xi_d' = w (xi_d - p_d)


def pendulum_omega(com_z: np.ndarray, sole_z: np.ndarray, stance: np.ndarray) -> float:
    """``sqrt(g / z0)`` with ``z0`` the reference COM's mean height above its stance soles."""
    z = [com_z[k] - sole_z[k, stance[k]].mean() for k in range(len(com_z)) if stance[k].any()]
    z0 = float(np.mean(z)) if z else float(np.mean(com_z))
    return float(np.sqrt(GRAVITY_M_S2 / max(z0, 0.1)))


def support_hull(
    foot_pos: np.ndarray, foot_rot: np.ndarray, corners: np.ndarray, stance: np.ndarray
) -> np.ndarray:
    """Convex hull (ccw, horizontal) of the stance feet's rectangles ``corners`` (F, 4, 3)
    placed at ``foot_pos`` (F, 3) with ``foot_rot`` (F, 3, 3)."""
    pts = [foot_pos[f] + corners[f] @ foot_rot[f].T for f in np.flatnonzero(stance)]
    return convex_hull(np.concatenate(pts)[:, :2])


def shrunk_sole_corners(sole_half_m: np.ndarray, margin_fraction: float) -> np.ndarray:
    """(F, 4, 3) corners of each sole rectangle (front, back, left, right half-sizes from
    its centre), each half-size shrunk by ``margin_fraction`` of itself."""
    front, back, left, right = (1.0 - margin_fraction) * np.asarray(sole_half_m).T
    z = np.zeros_like(front)
    return np.stack(
        [
            np.stack([front, left, z], -1),
            np.stack([front, -right, z], -1),
            np.stack([-back, left, z], -1),
            np.stack([-back, -right, z], -1),
        ],
        axis=1,
    )


def ankle_cop_limits(
    half: np.ndarray, axes: np.ndarray, origins: np.ndarray, limits: np.ndarray, weight: float
) -> np.ndarray:
    """The sole rectangle ``half`` (front, back, left, right from its centre) cut to the
    centres of pressure ``p`` at which the joints (``axes``, ``origins`` in the sole frame,
    torque ``limits``) hold a vertical force ``weight``: ``|(z x a) . (p - o)| <= limit /
    weight`` for every joint, a slab across the sole; ankle axes lie along the sole's
    axes, so a slab whose normal is within 25 degrees of x or y cuts that extent (a
    joint along the sole normal, e.g. a hip yaw, takes no moment from a vertical force)."""
    front, back, left, right = (float(h) for h in half)
    for a, o, lim in zip(axes, origins, limits):
        n = np.cross([0.0, 0.0, 1.0], a / np.linalg.norm(a))[:2]
        reach = lim / weight
        if not np.isfinite(reach) or np.linalg.norm(n) < 0.9:
            continue
        if abs(n[0]) > 0.9:  # pitch: a slab along x around the axis
            front, back = min(front, o[0] + reach), min(back, reach - o[0])
        elif abs(n[1]) > 0.9:  # roll: along y
            left, right = min(left, o[1] + reach), min(right, reach - o[1])
    return np.maximum(np.array([front, back, left, right]), 0.005)


def dcm_plan(
    com: np.ndarray,
    com_acc: np.ndarray,
    foot_pos: np.ndarray,
    foot_rot: np.ndarray,
    stance: np.ndarray,
    sole_half_m: np.ndarray,
    dt: float,
) -> DcmPlan:
    """The DCM plan of a reference (module docstring): ``com``, ``com_acc`` (N, 3), the
    sole centres ``foot_pos`` (N, F, 3) and rotations (N, F, 3, 3), the stance schedule
    (N, F), sole half-sizes (F, 4) and the step ``dt``. In flight (no stance foot) the
    reference's ZMP is kept as it is."""
    N = len(com)
    omega = pendulum_omega(com[:, 2], foot_pos[:, :, 2], stance)
    corners = shrunk_sole_corners(sole_half_m, PLAN_MARGIN_FRACTION)
    zmp = com[:, :2] - com_acc[:, :2] / omega**2
    key, hull = None, None
    for k in range(N):
        if not stance[k].any():
            continue
        # the polygon changes with the stance set and (slowly) with the planted feet
        if key != tuple(stance[k]) or k % 10 == 0:
            key = tuple(stance[k])
            hull = support_hull(foot_pos[k], foot_rot[k], corners, stance[k])
        zmp[k] = closest_point_in_polygon(zmp[k], hull)
    decay = np.exp(-omega * dt)
    dcm = np.empty_like(zmp)
    dcm[-1] = zmp[-1]  # at rest over the last ZMP
    for k in range(N - 2, -1, -1):
        dcm[k] = zmp[k] + (dcm[k + 1] - zmp[k]) * decay
    return DcmPlan(omega, zmp, dcm, omega * (dcm - zmp))


def dcm_zmp_command(
    xi: np.ndarray, plan: DcmPlan, k: int, gain: float, offset: np.ndarray
) -> np.ndarray:
    """``p_cmd = p_d + (1 + gain / w)(xi - xi_d)`` at step ``k`` (horizontal), the plan
    shifted by ``offset`` (the stance feet's offset from their reference)."""
    err = xi - (plan.dcm[k] + offset)
    return plan.zmp[k] + offset + (1.0 + gain / plan.omega) * err
