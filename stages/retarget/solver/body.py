"""The robot's links for the dynamics constraint families (``dynamics: zmp |
centroidal``): the contact wrench a window's motion needs, and its Jacobians.

Each Pinocchio body is its mass at its centre of mass (``p_i``) with its rotational inertia
``I_i`` (about that centre, in its joint frame ``R_i``); accelerations are central
differences over frames ``t - 1, t, t + 1``, ``a_i = (p_i(t-1) - 2 p_i(t) + p_i(t+1)) fps^2``,
and the spin momentum's rate ``dH/dt`` their difference over the two half-steps
(``_build_spin``). The floor must supply (Newton-Euler of the links)::

    f = sum_i m_i (a_i + g e_z)                              (contact force)
    n = sum_i m_i (p_i - o) x (a_i + g e_z) + dH/dt          (contact moment about o)
    H = sum_i R_i I_i R_i^T w_i,  w_i(t + 1/2) = log(R_i(t+1) R_i(t)^T) fps

in body weights (``f / (M g)``, ``n / (M g l)`` with ``l`` the standing COM height: a
moment counts as the horizontal force at the floor that would cause it, as in the
``dynamics`` stage). ``o`` is the target pelvis over the floor (a window parameter, so
the rows' scaling does not move between iterations). This is the ``dynamics`` stage's
exact (RNEA) wrench up to the two finite-difference schemes' difference (link positions
and rotations here, joint velocities there; measured in
``tests/test_retarget_dynamics_banded.py`` and ``benchmarks/kinodynamic_bench.py``);
``body_model(..., rotational=False)`` drops ``dH/dt`` (point masses: the IPOPT form's).

The link positions and rotations, the sole points (robot.yaml ``feet``, shrunk by the
margin) and their Jacobians in the frame variables come from one per-frame function
compiled to C (``compiled.compiled_function``), ``dH/dt`` and its Jacobian in the three
frames' rotations from a second one; the wrench Jacobian is assembled from them by
batched products over the window (no per-frame Python).
"""

from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from stages.robot.dynamics import GRAVITY_M_S2, sole_points, standing_com_height_m

#: Second-difference weights of frames t - 1, t, t + 1 (times fps^2).
_SECOND_DIFFERENCE = (1.0, -2.0, 1.0)


class BodyModel(NamedTuple):
    """The numeric body model of one robot, frame rate and sole margin."""

    # (X (W, nx), P (W, n_param)) -> per frame (W, ...): links (3, L), d vec(links)/dx
    # (3L, nx), soles (3, P), d vec(soles)/dx (3P, nx)
    kin: Any
    masses: np.ndarray  # (L,) kg
    point_foot: np.ndarray  # (P,) foot index of each sole point
    lever_m: float  # standing COM height: the moment rows' unit
    pelvis: slice  # the target pelvis position in the per-frame parameters
    fps: float
    margin_m: float
    # (W, 27 L) rotations of frames t - 1, t, t + 1, (W, 1) fps -> per frame the links' spin
    # momentum rate (3, 1) N m and its Jacobian (3, 27 L) (``_build_spin``); None: point masses
    spin: Any = None

    @property
    def mass(self) -> float:
        return float(self.masses.sum())


def shrunk_sole_points(robot: Any, margin_m: float) -> np.ndarray:
    """(P, 3) robot.yaml sole points (foot frames) moved ``margin_m`` towards their foot's
    sole centre along x and y (at most onto it)."""
    soles = sole_points(robot)
    out = soles.local_m.copy()
    for fi in range(len(soles.foot_names)):
        sel = soles.point_foot == fi
        centre = out[sel, :2].mean(axis=0)
        d = out[sel, :2] - centre
        out[sel, :2] = centre + np.sign(d) * np.maximum(np.abs(d) - margin_m, 0.0)
    return out


def mass_links(robot: Any) -> list[int]:
    """Pinocchio joint ids of the bodies with mass."""
    model = robot.pin_model
    return [j for j in range(1, model.njoints) if model.inertias[j].mass > 0]


def link_and_sole_expressions(robot: Any, margin_m: float) -> tuple[Any, Any, Any, Any]:
    """SX ``(x, p, links (3, L), soles (3, P))`` in the frame model's variables."""
    from stages.retarget.frame_model import frame_model
    from stages.robot.casadi_kin import casadi_kinematics

    fm = frame_model(robot)
    ck = casadi_kinematics(robot)
    model = robot.pin_model
    x = ca.SX.sym("x", fm.nx)
    p = ca.SX.sym("p", fm.n_param)
    q = fm.q_full(x, p)
    links = ca.horzcat(*(ck.joint_p[j] + ca.mtimes(ck.joint_R[j], ca.DM(model.inertias[j].lever))
                         for j in mass_links(robot)))  # fmt: skip
    soles = sole_points(robot)
    local = shrunk_sole_points(robot, margin_m)
    pts = []
    for fi, name in enumerate(soles.foot_names):
        pb, Rb = ck.body_pose(robot.config.feet[name].body)(ck.q)
        pts += [pb + ca.mtimes(Rb, ca.DM(pt)) for pt in local[soles.point_foot == fi]]
    return x, p, ca.substitute(links, ck.q, q), ca.substitute(ca.horzcat(*pts), ck.q, q)


def link_rotation_expressions(robot: Any, x: Any, p: Any) -> Any:
    """SX (3, 3 L) in the frame variables ``x, p``: each mass link's world rotation."""
    from stages.retarget.frame_model import frame_model
    from stages.robot.casadi_kin import casadi_kinematics

    ck = casadi_kinematics(robot)
    rots = ca.horzcat(*(ck.joint_R[j] for j in mass_links(robot)))
    return ca.substitute(rots, ck.q, frame_model(robot).q_full(x, p))


def _vee_log(D: Any) -> Any:
    """``log(D)`` as a rotation vector for a rotation D of less than 90 degrees:
    ``asin(s) / s`` times ``s = vee(D - D^T) / 2`` by its series to s^6 (relative error
    < 1e-3 at 60 degrees per frame; smooth at 0, where the plain formula divides by 0)."""
    v = 0.5 * ca.vertcat(D[2, 1] - D[1, 2], D[0, 2] - D[2, 0], D[1, 0] - D[0, 1])
    s2 = ca.dot(v, v)
    return v * (1.0 + s2 / 6.0 + 3.0 * s2**2 / 40.0 + 5.0 * s2**3 / 112.0)


def _build_spin(robot: Any) -> ca.Function:
    """``([vec R(t-1); vec R(t); vec R(t+1)], fps) -> (dH/dt (3,) N m, its Jacobian
    (3, 27 L) in the rotations)``: the rate of the links' spin angular momentum
    ``sum_i R_i I_i R_i^T w_i`` at frame t, ``w_i`` of the half-steps
    ``log(R_i(b) R_i(a)^T) fps`` (world frame, frames a -> b), the inertia at a half-step
    the mean of its two frames', the rate their difference times fps."""
    links = mass_links(robot)
    inertias = [ca.DM(robot.pin_model.inertias[j].inertia) for j in links]
    L = len(links)
    r = ca.SX.sym("r", 27 * L)
    fps = ca.SX.sym("fps")
    R = [ca.reshape(r[9 * L * a : 9 * L * (a + 1)], 3, 3 * L) for a in range(3)]

    def spin(a: int, b: int) -> Any:  # the spin angular momentum over frames a -> b
        h = ca.SX.zeros(3)
        for i, inertia in enumerate(inertias):
            Ra, Rb = R[a][:, 3 * i : 3 * i + 3], R[b][:, 3 * i : 3 * i + 3]
            w = _vee_log(ca.mtimes(Rb, Ra.T)) * fps
            Iw = 0.5 * (ca.mtimes([Ra, inertia, Ra.T]) + ca.mtimes([Rb, inertia, Rb.T]))
            h += ca.mtimes(Iw, w)
        return h

    hdot = (spin(1, 2) - spin(0, 1)) * fps
    jac = ca.densify(ca.jacobian(hdot, r))
    return ca.Function(_SPIN_LIBRARY, [r, fps], [hdot, jac], {"cse": True})


_LIBRARY = "body_kin"  # the compiled function's name and the library's prefix
_SPIN_LIBRARY = "body_spin"


def _build_kin(robot: Any, margin_m: float) -> ca.Function:
    x, p, links, soles = link_and_sole_expressions(robot, margin_m)
    rots = link_rotation_expressions(robot, x, p)
    jl = ca.densify(ca.jacobian(ca.vec(links), x))
    js = ca.densify(ca.jacobian(ca.vec(soles), x))
    jr = ca.densify(ca.jacobian(ca.vec(rots), x))
    return ca.Function(_LIBRARY, [x, p], [links, jl, soles, js, rots, jr], {"cse": True})


_SOURCE = Path(__file__).read_bytes()  # the code this process runs (read at import)


def _key(robot: Any, margin_m: float) -> str:
    from stages.retarget.compiled import model_key

    h = hashlib.sha256(model_key(robot).encode() + _SOURCE + repr(margin_m).encode())
    return h.hexdigest()[:16]  # changes with this module


def _library_key(robot: Any, margin_m: float) -> str:
    return f"{robot.name}-{_key(robot, margin_m)}"


def _spin_key(robot: Any) -> str:
    return f"{robot.name}-{_key(robot, 0.0)}"  # no soles in it: one per robot


def library_files(robot: Any, margin_m: float) -> set[str]:
    """Names of the compiled body-model files in the retarget cache (kept by ``runner clean``)."""
    from stages.retarget.compiled import loop_library_path

    libs = (loop_library_path(_LIBRARY, _library_key(robot, margin_m)),
            loop_library_path(_SPIN_LIBRARY, _spin_key(robot)))  # fmt: skip
    return {f.name for lib in libs for f in (lib, lib.with_suffix(".json"))}


@lru_cache(maxsize=8)
def _cached(robot: Any, fps: float, margin_m: float, rotational: bool) -> BodyModel:
    from stages.retarget.compiled import compiled_loop
    from stages.retarget.frame_model import param_layout

    build = lambda: _build_kin(robot, margin_m)  # noqa: E731
    kin = compiled_loop(build, _LIBRARY, _library_key(robot, margin_m)) or _Mapped(build())
    spin = None
    if rotational:
        build_spin = lambda: _build_spin(robot)  # noqa: E731
        spin = compiled_loop(build_spin, _SPIN_LIBRARY, _spin_key(robot)) or _Mapped(build_spin())
    masses = np.array([robot.pin_model.inertias[j].mass for j in mass_links(robot)])
    k = list(robot.keypoint_names).index("pelvis")
    pos = param_layout(len(robot.keypoint_names))["pos"]
    return BodyModel(kin, masses, sole_points(robot).point_foot, standing_com_height_m(robot),
                     slice(pos.start + 3 * k, pos.start + 3 * k + 3), fps, margin_m,
                     spin)  # fmt: skip


def body_model(robot: Any, fps: float, margin_m: float, rotational: bool = True) -> BodyModel:
    """The (cached) body model, with the links' rotational inertia unless ``rotational`` is
    False (point masses); the first call per robot and margin compiles it (seconds)."""
    return _cached(robot, float(fps), float(margin_m), bool(rotational))


class Kinematics(NamedTuple):
    """Link and sole positions of a window and their Jacobians (frame-major)."""

    links: np.ndarray  # (W, L, 3)
    J_links: np.ndarray  # (W, L, 3, nx)
    soles: np.ndarray  # (W, P, 3)
    J_soles: np.ndarray  # (W, P, 3, nx)
    rots: np.ndarray  # (W, 9 L) the links' rotations, column-major vec of (3, 3 L)
    J_rots: np.ndarray  # (W, 9 L, nx)


def kinematics(bm: BodyModel, X: np.ndarray, P: np.ndarray) -> Kinematics:
    """``Kinematics`` of X (W, nx) with parameters P (W, n_param)."""
    w, nx = X.shape
    pl, jl, ps, js, pr, jr = bm.kin(X, P)
    L, n_p = len(bm.masses), len(bm.point_foot)
    return Kinematics(pl.transpose(0, 2, 1), jl.reshape(w, L, 3, nx), ps.transpose(0, 2, 1),
                      js.reshape(w, n_p, 3, nx), pr.transpose(0, 2, 1).reshape(w, 9 * L),
                      jr.reshape(w, 9 * L, nx))  # fmt: skip


def spin_rate(bm: BodyModel, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """The links' spin momentum rate at frames 1 .. W - 2 (``_build_spin``): (W - 2, 3) N m
    and its Jacobian (W - 2, 3, 3, nx) in x(t - 1), x(t), x(t + 1); zeros without ``spin``."""
    w, nx = kin.J_rots.shape[0], kin.J_rots.shape[2]
    n, r = w - 2, kin.rots.shape[1]
    if bm.spin is None or n < 1:
        return np.zeros((max(n, 0), 3)), np.zeros((max(n, 0), 3, 3, nx))
    R = kin.rots
    hdot, jac = bm.spin(np.concatenate([R[:-2], R[1:-1], R[2:]], axis=1), np.full((n, 1), bm.fps))
    jac = jac.reshape(n, 3, 3, r)  # columns: vec R(t - 1), vec R(t), vec R(t + 1)
    J = np.stack([jac[:, :, a] @ kin.J_rots[a : n + a] for a in range(3)], axis=2)
    return hdot[..., 0], J


class _Mapped:
    """The SX function over a window, outputs as the compiled loop's (no C compiler)."""

    def __init__(self, f: ca.Function) -> None:
        self.f = f

    def __call__(self, X: np.ndarray, P: np.ndarray) -> list[np.ndarray]:
        w = len(X)
        out = self.f.map(w)(X.T, P.T)
        return [
            np.asarray(o).reshape(r, w, c, order="F").transpose(1, 0, 2)
            for o, (r, c) in zip(out, (self.f.size_out(i) for i in range(self.f.n_out())))
        ]


class Wrench(NamedTuple):
    """The contact wrench frames 1 .. W - 2 of a window need, in body weights."""

    w: np.ndarray  # (W - 2, 6): force (f / M g) and moment about the pelvis target (n / M g l)
    J: np.ndarray  # (W - 2, 6, 3, nx): its Jacobian in x(t - 1), x(t), x(t + 1)
    origin: np.ndarray  # (W - 2, 3) the moment's reference point o
    kin: Kinematics


def _cross_rows(Q: np.ndarray) -> np.ndarray:
    """``sum_i a_i x J_i`` from ``Q[r, k] = sum_i a_ir J_ik`` (..., 3, 3, n) -> (..., 3, n)."""
    return np.stack([Q[..., 1, 2, :] - Q[..., 2, 1, :], Q[..., 2, 0, :] - Q[..., 0, 2, :],
                     Q[..., 0, 1, :] - Q[..., 1, 0, :]], axis=-2)  # fmt: skip


def needed_wrench(bm: BodyModel, X: np.ndarray, P: np.ndarray) -> Wrench:
    """``Wrench`` of X (W >= 3, nx) with parameters P (the module docstring's formulas)."""
    kin = kinematics(bm, X, P)
    w, nx = X.shape
    pl, jl, m = kin.links, kin.J_links, bm.masses
    M, g, fps2 = bm.mass, GRAVITY_M_S2, bm.fps**2
    o = P[1:-1, bm.pelvis].copy()
    o[:, 2] = 0.0
    acc = (pl[:-2] - 2.0 * pl[1:-1] + pl[2:]) * fps2  # (W-2, L, 3)
    b = acc.copy()
    b[..., 2] += g
    rel = pl[1:-1] - o[:, None, :]
    f = np.einsum("l,tlk->tk", m, b)
    n = np.einsum("l,tlk->tk", m, np.cross(rel, b))
    A = m[None, :, None] * rel  # (W-2, L, 3)
    B = m[None, :, None] * b
    J = np.zeros((w - 2, 6, 3, nx))
    L = len(m)
    jf = jl.reshape(w, L, 3 * nx)
    MJ = (m @ jf).reshape(w, 3, nx)  # M dc/dx
    At, Bt = A.transpose(0, 2, 1), B.transpose(0, 2, 1)  # (W-2, 3, L)
    for a, c in enumerate(_SECOND_DIFFERENCE):
        Js = jf[a : w - 2 + a]  # (W-2, L, 3 nx) at frame t - 1 + a
        J[:, :3, a] = c * fps2 * MJ[a : w - 2 + a]
        J[:, 3:, a] = c * fps2 * _cross_rows((At @ Js).reshape(w - 2, 3, 3, nx))
        if a == 1:  # the lever arm itself moves: - sum_i m_i b_i x J_i
            J[:, 3:, a] -= _cross_rows((Bt @ Js).reshape(w - 2, 3, 3, nx))
    spin, J_spin = spin_rate(bm, kin)
    n += spin
    J[:, 3:] += J_spin
    wr = np.concatenate([f / (M * g), n / (M * g * bm.lever_m)], axis=1)
    J[:, :3] /= M * g
    J[:, 3:] /= M * g * bm.lever_m
    return Wrench(wr, J, o, kin)
